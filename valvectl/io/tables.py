"""Small CSV tables with a header row (e.g. a generator's ``trials.csv`` truth)."""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

import numpy as np

from valvectl.errors import DataError


def read_csv_rows(path: str | os.PathLike, *, what: str = "file") -> list[list[str]]:
    """The rows of a comma-separated text file (UTF-8; a leading byte-order mark, as
    spreadsheets write, dropped). ``DataError`` naming the file when it is missing or
    not UTF-8 text; ``what`` names the file in the message ("file not found")."""
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{what} not found", path=p)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(
            f"cannot read the {what} as text ({exc.__class__.__name__})", path=p
        ) from None
    return list(csv.reader(io.StringIO(text)))


def read_csv_columns(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Columns of a comma-separated file with a header: float arrays where every cell
    parses as a number (``inf``/``nan`` included), else string arrays."""
    p = Path(path)
    rows = read_csv_rows(p)
    if not rows or not rows[0]:
        raise DataError("empty table (no header row)", path=p)
    head, body = rows[0], [r for r in rows[1:] if r]
    if any(len(r) != len(head) for r in body):
        raise DataError(f"every row needs {len(head)} cells (the header's)", path=p)
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(head):
        cells = [r[j] for r in body]
        try:
            out[name] = np.array([float(c) for c in cells], float)
        except ValueError:
            out[name] = np.array(cells, dtype=str)
    return out
