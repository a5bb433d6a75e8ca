"""Point numba's on-disk cache at a folder keyed by the sources of our compiled code.

numba keys a cached function on the timestamp of *its own* file only. The kernels in
``sim/kernel.py`` inline the random-number functions of ``sim/rng.py`` and the model's
right-hand side from ``sim/model.py``, so after a change to one of those alone (an edit,
a ``git pull``, an upgrade) the cache would keep serving kernels with the old code:
silently different numbers under a new version string.

Every module that compiles with ``cache=True`` imports this module before its first
decorator; it sets ``numba.config.CACHE_DIR`` to ``BASE/valvectl-<key>`` where ``key`` is
a hash of :data:`SOURCES` and :data:`INLINED` (and the numba version and the vector
width choice of :func:`cpu_features`) and ``BASE`` is
``NUMBA_CACHE_DIR`` when set (the Makefile sets ``.numba_cache``), else
``$XDG_CACHE_HOME/valvectl/numba`` (``~/.cache/valvectl/numba``). A changed source gives a
new folder and one recompilation (~10-20 s); old folders are left in place (a few MB
each; delete them at will). If the folder cannot be created, numba falls back to its own
locations (unkeyed: give a writable NUMBA_CACHE_DIR).

The process environment is not changed: numba re-reads its ``NUMBA_*`` variables (and so
resets ``CACHE_DIR``) whenever one of them changes, so the keyed folder is re-applied
after each such reload (a hook on numba's reloader). Child processes that compile or
load kernels get the folder explicitly: :func:`child_env` (the process pool and Dask
LocalCluster workers of :mod:`valvectl.scale.executors`); a child without it computes
the same folder itself from the same sources.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

import numba

from valvectl._cache_dirs import INLINED, KEYED, SOURCES, cache_base  # noqa: F401
from valvectl._cache_dirs import PKG as _PKG


def cache_key() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for rel in SOURCES + INLINED:
        h.update(rel.encode())
        h.update((_PKG / rel).read_bytes())
    # the vector width chosen below: a 256-bit run (VALVECTL_VECTOR_BITS=256) gets its
    # own folder, so is_cold() tells the truth when the width changes
    h.update((cpu_features() or "default").encode())
    return h.hexdigest()[:16]


_KEYED = KEYED


def _keep_after_reloads(path: str, features: str | None) -> None:
    """Re-apply ``CACHE_DIR = path`` (and ``CPU_FEATURES``) whenever numba re-reads its
    environment."""
    from numba.core import config

    reloader = getattr(config, "_env_reloader", None)
    if reloader is None or not hasattr(reloader, "process_environ"):  # pragma: no cover
        return
    orig = getattr(reloader.process_environ, "_valvectl_orig", reloader.process_environ)

    def process_environ(environ):
        orig(environ)
        config.CACHE_DIR = path
        if features is not None and config.CPU_FEATURES is None:
            config.CPU_FEATURES = features

    process_environ._valvectl_orig = orig  # type: ignore[attr-defined]
    reloader.process_environ = process_environ


#: ``VALVECTL_VECTOR_BITS=256`` keeps LLVM's default vector width (see cpu_features)
VECTOR_BITS_ENV = "VALVECTL_VECTOR_BITS"


def cpu_features() -> str | None:
    """The CPU features numba compiles for: the host's, plus ``-prefer-256-bit`` on an
    AVX-512 host (None: leave numba's default).

    LLVM's tuning for this host class (``rocketlake``/``icelake``) prefers 256-bit
    vectors even where 512-bit ones exist; the rk4 + OU lanes kernel is throughput-bound
    and runs ~13-15 % faster per core with 512-bit vectors (docs/bench-sim.md). The width
    changes no result: without fastmath LLVM vectorises across lanes only, each lane's
    arithmetic is the same IEEE sequence (tests/test_sim_kernel.py compares the widths).
    Left alone when the user sets ``NUMBA_CPU_NAME``/``NUMBA_CPU_FEATURES`` or
    ``VALVECTL_VECTOR_BITS=256``. The choice is part of the cache folder's key (and
    numba's index keys compiled code by the features too), so a change recompiles
    instead of loading the other width's code.
    """
    if os.environ.get("NUMBA_CPU_NAME") or os.environ.get("NUMBA_CPU_FEATURES"):
        return None
    if os.environ.get(VECTOR_BITS_ENV, "").strip() == "256":
        return None
    from numba.core.codegen import get_host_cpu_features

    feats = get_host_cpu_features()
    if "+avx512f" not in feats.split(","):
        return None
    return feats + ",-prefer-256-bit"


def configure() -> str:
    """Set ``numba.config.CACHE_DIR`` to the keyed folder and ``CPU_FEATURES`` to
    :func:`cpu_features` (kept across numba's config reloads; ``os.environ``
    untouched); return the folder."""
    path = str(cache_base() / f"valvectl-{cache_key()}")
    numba.config.CACHE_DIR = path
    feats = cpu_features()
    if feats is not None:
        numba.config.CPU_FEATURES = feats
    _keep_after_reloads(path, feats)
    return path


def child_env() -> dict[str, str]:
    """Environment variables for a child process that compiles or loads the cached
    kernels: ``NUMBA_CACHE_DIR`` = the keyed folder (the child keeps it, unkeyed)."""
    return {"NUMBA_CACHE_DIR": CACHE_DIR}


class _HideScipyLinalg:
    """A meta-path finder under which ``scipy.linalg`` cannot be imported."""

    def find_spec(self, name, path=None, target=None):
        if name == "scipy.linalg" or name.startswith("scipy.linalg."):
            raise ImportError(f"{name} hidden while numba loads (valvectl._numba_cache)")
        return None


def load_numba_without_blas_probe() -> None:
    """Import ``numba.np.arraymath`` (which numba's CPU target loads before the first
    cached kernel runs) without its start-up probe for a BLAS.

    That module calls ``ensure_blas()`` at import, i.e. ``import
    scipy.linalg.cython_blas``, which loads all of scipy.linalg: ~0.2 s CPU on every
    ``simulate``, for nothing (our kernels call no BLAS). With scipy.linalg hidden the
    probe answers "no BLAS", which changes one thing: ``np.correlate``/``np.convolve`` in
    jitted code take numba's plain loop instead of BLAS (no compiled code of ours uses
    them). The linear-algebra functions (``np.dot``, ``np.linalg.*``) are untouched:
    they import scipy.linalg themselves when a function using them is compiled (after
    this, with nothing hidden). No-op if scipy.linalg or numba.np.arraymath is already
    loaded (nothing to save).
    """
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return
    hide = _HideScipyLinalg()
    sys.meta_path.insert(0, hide)
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        sys.meta_path.remove(hide)


CACHE_DIR = configure()
load_numba_without_blas_probe()

#: the note the commands print before a first (cold-cache) compilation
COMPILING_NOTE = "compiling kernels (once, ~10-20 s; cached in {dir})"


def is_cold(module: str = "kernel") -> bool:
    """True when no compiled function of ``sim/<module>.py`` is in the keyed cache folder
    yet (the next call compiles for ~10-20 s)."""
    return not any(Path(CACHE_DIR).glob(f"*/{module}.*.nbi"))
