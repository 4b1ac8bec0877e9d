"""``emoface profiles``: the archetypal profiles of Table 5."""

from __future__ import annotations

import argparse

from server.cli._output import fmt_number, print_json, print_table


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "profiles",
        help="list the archetypal profiles (Table 5)",
        description="List the 25 archetypal expression profiles of Raouzaiou et al. 2002, Table 5: "
        "for each, the FAPs it moves and their ranges of variation.",
    )
    p.add_argument("--json", action="store_true", help='print a JSON list of {"emotion", "index", "ranges": {"F3": [lo, hi], ...}}')
    p.add_argument("--emotion", help="only the profiles of this archetype (anger, sadness, joy, disgust, fear, surprise)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from profiles.profile import EMOTIONS
    from profiles.tables import archetypal_profiles
    from server.cli import UsageError

    found = archetypal_profiles()
    if args.emotion:
        emotion = args.emotion.strip().lower()
        if emotion not in EMOTIONS:
            raise UsageError(f"unknown emotion {args.emotion!r}; choose one of {', '.join(EMOTIONS)}")
        found = tuple(p for p in found if p.emotion == emotion)
    if args.json:
        print_json([p.to_json() for p in found])
        return 0
    rows = []
    for p in found:
        ranges = ", ".join(f"{k} [{fmt_number(lo)}, {fmt_number(hi)}]" for k, (lo, hi) in p.ranges_json().items())
        rows.append((p.emotion, f"P({p.index})", len(p.ranges), ranges))
    print_table(("emotion", "profile", "faps", "ranges of variation"), rows)
    return 0
