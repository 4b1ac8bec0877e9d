"""Read the package's CSV data tables (``# comment`` lines allowed)."""

from __future__ import annotations

import csv
import io
from importlib import resources


def read_table(package: str, name: str) -> list[dict[str, str]]:
    """Rows of ``<package>/data/<name>`` as dicts, skipping ``#`` comment lines.

    Each row also carries ``_line``: its 1-based line number in the file, so a
    validator can say where a bad value stands.
    """
    text = resources.files(package).joinpath("data", name).read_text(encoding="utf-8")
    lines = text.splitlines()
    body = [(i + 1, line) for i, line in enumerate(lines) if line.strip() and not line.lstrip().startswith("#")]
    reader = csv.reader(io.StringIO("\n".join(line for _, line in body)))
    header = next(reader)
    rows = []
    for (lineno, _), values in zip(body[1:], reader):
        if len(values) != len(header):
            raise ValueError(f"{package}/data/{name}, line {lineno}: {len(values)} columns, expected {len(header)} ({', '.join(header)})")
        row = dict(zip(header, (v.strip() for v in values)))
        row["_line"] = str(lineno)
        rows.append(row)
    return rows
