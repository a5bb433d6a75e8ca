"""Reading sensor log files (the only file access of the sensor layer)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

from valvectl.errors import DataError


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
