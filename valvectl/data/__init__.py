"""Data files shipped inside the package (so that commands work from any folder and
from an installed wheel, not only from a checkout).

``cones/``: copies of the repository's ``configs/cone_alpha10.toml`` and
``configs/cone_alpha20_fig4c.toml``, the default cones of ``valvectl synth waits``
(tests/test_video_hostile.py checks that they are identical to ``configs/``).
"""

from __future__ import annotations

from importlib.resources import as_file, files

__all__ = ["as_file", "packaged"]


def packaged(relpath: str):
    """A packaged data file (an ``importlib.resources`` Traversable; use
    :func:`as_file` for a real path)."""
    return files(__name__).joinpath(relpath)
