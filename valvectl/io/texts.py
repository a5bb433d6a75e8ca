"""Small text inputs: a file given by the user, and the package's own data files
(``valvectl/data/``, shipped in the wheel: an installed package cannot rely on the
repository's configs/)."""

from __future__ import annotations

import os
from pathlib import Path

from valvectl.errors import ConfigError


def read_package_text(name: str) -> str:
    """The text of ``valvectl/data/NAME`` (UTF-8)."""
    from importlib.resources import files

    return files("valvectl").joinpath("data", name).read_text(encoding="utf-8")


def read_text(path: str | os.PathLike) -> str:
    """A UTF-8 text file given by the user; unreadable -> ``ConfigError`` naming it."""
    p = Path(path)
    try:
        return p.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read ({exc.__class__.__name__}: {exc})", path=p) from None
