"""Point numba's on-disk cache at a folder keyed by the sources of our compiled code.

numba keys a cached function on the timestamp of *its own* file only. The kernels in
``sim/kernel.py`` inline the random-number functions of ``sim/rng.py`` and the model's
right-hand side from ``sim/model.py``, so after a change to one of those alone (an edit,
a ``git pull``, an upgrade) the cache would keep serving kernels with the old code:
silently different numbers under a new version string.

Every module that compiles with ``cache=True`` imports this module before its first
decorator; it sets ``numba.config.CACHE_DIR`` to ``BASE/valvectl-<key>`` where ``key`` is
a hash of :data:`SOURCES` and :data:`INLINED` (and the numba version) and ``BASE`` is
``NUMBA_CACHE_DIR`` when set (the Makefile sets ``.numba_cache``), else
``$XDG_CACHE_HOME/valvectl/numba`` (``~/.cache/valvectl/numba``). A changed source gives a
new folder and one recompilation (~10-20 s); old folders are left in place (a few MB
each; delete them at will). If the folder cannot be created, numba falls back to its own
locations (unkeyed: give a writable NUMBA_CACHE_DIR).
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import numba

#: every file whose numba functions are compiled with cache=True or inlined into them
#: (tests/test_numba_cache.py checks that no other file in the package uses cache=True)
SOURCES = ("sim/rng.py", "sim/kernel.py", "video/sources/_unpack_nb.py", "sim/pulse.py")
#: plain-Python files whose functions the cached kernels compile and inline (no numba
#: import there): sim/model.py (accel), sim/noise.py (ou_coefficients)
INLINED = ("sim/model.py", "sim/noise.py")

_PKG = Path(__file__).resolve().parent


def cache_key() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for rel in SOURCES + INLINED:
        h.update(rel.encode())
        h.update((_PKG / rel).read_bytes())
    return h.hexdigest()[:16]


_KEYED = re.compile(r"valvectl-[0-9a-f]{16}")


def cache_base() -> Path:
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        p = Path(env)
        # a child process inherits the keyed folder (set below): its parent is the base
        return p.parent if _KEYED.fullmatch(p.name) else p
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(xdg) / "valvectl" / "numba"


def configure() -> str:
    """Set ``numba.config.CACHE_DIR`` (and ``NUMBA_CACHE_DIR``, which numba re-reads
    whenever a ``NUMBA_*`` variable changes, and which child processes inherit) to the
    keyed folder; return it."""
    path = str(cache_base() / f"valvectl-{cache_key()}")
    os.environ["NUMBA_CACHE_DIR"] = path
    numba.config.CACHE_DIR = path
    return path


CACHE_DIR = configure()

#: the note the commands print before a first (cold-cache) compilation
COMPILING_NOTE = "compiling kernels (once, ~10-20 s; cached in {dir})"


def is_cold(module: str = "kernel") -> bool:
    """True when no compiled function of ``sim/<module>.py`` is in the keyed cache folder
    yet (the next call compiles for ~10-20 s)."""
    return not any(Path(CACHE_DIR).glob(f"*/{module}.*.nbi"))
