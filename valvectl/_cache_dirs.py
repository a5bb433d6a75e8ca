"""Where compiled kernels are cached, and which sources they are compiled from (no numba
import here: the ahead-of-time kernel, :mod:`valvectl.sim.aot`, is found and keyed
without loading numba; :mod:`valvectl._numba_cache` keys numba's own cache with the
same lists)."""

from __future__ import annotations

import os
import re
from pathlib import Path

#: every file whose numba functions are compiled with cache=True or inlined into them
#: (tests/test_numba_cache.py checks that no other file in the package uses cache=True)
SOURCES = (
    "sim/rng.py",
    "sim/kernel.py",
    "video/sources/_unpack_nb.py",
    "sim/pulse.py",
    "fit/kalman_kernel.py",
    "bench/straightforward.py",
)
#: plain-Python files whose functions the cached kernels compile and inline (no numba
#: import there): sim/model.py (accel), sim/noise.py (ou_coefficients)
INLINED = ("sim/model.py", "sim/noise.py")

PKG = Path(__file__).resolve().parent

#: the name of a keyed numba cache folder (``valvectl-<16 hex digits>``)
KEYED = re.compile(r"valvectl-[0-9a-f]{16}")


def cache_base() -> Path:
    """``NUMBA_CACHE_DIR`` when set (a child process's keyed folder: its parent), else
    ``$XDG_CACHE_HOME/valvectl/numba`` (``~/.cache/valvectl/numba``)."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        p = Path(env)
        # a child process inherits the keyed folder: its parent is the base
        return p.parent if KEYED.fullmatch(p.name) else p
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(xdg) / "valvectl" / "numba"
