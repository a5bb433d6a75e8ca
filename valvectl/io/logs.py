"""Reading sensor log files (the only file access of the sensor layer)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

from valvectl.errors import DataError


def read_log_bytes(path: str | os.PathLike) -> bytes:
    """Whole file as bytes; missing/folder/unreadable -> DataError (exit 1) naming it."""
    p = Path(path)
    if not p.exists():
        raise DataError("log file not found", path=p)
    if p.is_dir():
        raise DataError("is a folder, expected a log file", path=p)
    try:
        return p.read_bytes()
    except OSError as exc:
        raise DataError(f"cannot read log file ({exc.strerror or exc})", path=p) from None


def open_log(path: str | os.PathLike) -> BinaryIO:
    """The log opened for reading in binary (a seekable stream the parser reads in
    blocks); missing/folder/unreadable -> DataError (exit 1) naming it."""
    p = Path(path)
    if not p.exists():
        raise DataError("log file not found", path=p)
    if p.is_dir():
        raise DataError("is a folder, expected a log file", path=p)
    try:
        return open(p, "rb")  # noqa: SIM115 - the caller closes it
    except OSError as exc:
        raise DataError(f"cannot read log file ({exc.strerror or exc})", path=p) from None


def read_logs(paths: list[str | os.PathLike]) -> list[tuple[str, bytes]]:
    """``[(path as given, bytes), ...]`` in the order given."""
    return [(os.fspath(p), read_log_bytes(p)) for p in paths]
