"""A reader for the plain numeric CSV files the project ships (cycles, component maps), without pandas.

Why: pandas costs ~0.3 s of CPU to import, a fifth of a whole `hev dp cycle=udds`, and the shipped
standard cycles and maps are all a header line plus rows of decimal numbers. `read_numeric_csv`
parses exactly that shape with Python's `float` (correctly rounded, as pandas' parser is for these
files: tests/integration/test_startup.py compares every shipped CSV with `pandas.read_csv` bit for bit) and
returns None for anything else (quotes, empty cells, text, ragged rows), so that the caller falls
back to pandas, which handles (and reports) the general case.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def read_numeric_csv(path: Path, comment: str | None = None) -> tuple[list[str], np.ndarray] | None:
    """(header names, float64 array [rows, columns]) of a header + all-numeric CSV, else None.

    `comment`: lines starting with it are skipped (pandas' `comment=` also cuts a comment off the
    end of a line: such a line, like any other odd line, makes this return None)."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError):
        return None
    lines = [ln for ln in text.splitlines() if ln.strip() and not (comment and ln.lstrip().startswith(comment))]
    if len(lines) < 2 or any('"' in ln or "'" in ln or (comment and comment in ln) for ln in lines):
        return None  # quoting, a comment after a value
    header = [h.strip() for h in lines[0].split(",")]
    width = len(header)
    if width < 1 or any(not h for h in header) or len(set(header)) != width:
        return None
    rows = []
    for ln in lines[1:]:
        cells = ln.split(",")
        if len(cells) != width or "_" in ln:  # `float` reads "1_000", pandas does not
            return None
        try:
            rows.append([float(c) for c in cells])
        except ValueError:  # text, an empty cell: not ours to interpret
            return None
    data = np.array(rows, dtype=np.float64)
    if not np.all(np.isfinite(data)):  # "nan"/"inf" spelled out: leave NA semantics to pandas
        return None
    return header, data
