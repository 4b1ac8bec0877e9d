"""``emoface words``: the emotion lexicon (Table 6)."""

from __future__ import annotations

import argparse

from server.cli._output import fmt_number, print_json, print_table


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "words",
        help="list the emotion words (Table 6)",
        description="List the emotion words emoface knows: Whissell's activation and evaluation, "
        "Plutchik's angle on the emotion wheel (Raouzaiou et al. 2002, Table 6), and the archetype family a word belongs to.",
    )
    p.add_argument("--json", action="store_true", help='print a JSON list of {"word", "activation", "evaluation", "angle", "family"}')
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from profiles.tables import table6

    words = table6()
    if args.json:
        print_json([w.to_json() for w in words])
        return 0
    print_table(
        ("word", "activation", "evaluation", "angle", "family"),
        ((w.word, fmt_number(w.activation), fmt_number(w.evaluation), fmt_number(w.angle), w.family or "-") for w in words),
    )
    return 0
