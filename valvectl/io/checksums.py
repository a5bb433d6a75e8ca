"""``SHA256SUMS`` of a generated data folder (``sha256sum -c`` format)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def write_sha256sums(folder: str | os.PathLike, name: str = "SHA256SUMS") -> Path:
    """Write ``folder/SHA256SUMS`` (atomically): ``<sha256>  <file>`` for every file of
    ``folder`` (not sub-folders, not the sums file itself), sorted by name."""
    from valvectl.io.atomic import write_text_atomic

    folder = Path(folder)
    sums = [
        f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.name}"
        for p in sorted(folder.iterdir())
        if p.is_file() and p.name != name
    ]
    write_text_atomic(folder / name, "\n".join(sums) + "\n")
    return folder / name
