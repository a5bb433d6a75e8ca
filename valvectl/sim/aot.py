"""The ahead-of-time simulator kernel: the lanes kernel as a shared library, loaded with
ctypes, so that a warm ``simulate`` never imports numba (~0.35-0.45 s of a ~1 s run:
numba's import and its first cached call, which loads the typing registries).

What it is. :mod:`valvectl.sim.aot_build` compiles, with numba's own code generator and
the same CPU and features as the njit kernels, one C-ABI function that runs lane blocks
``[g0, g1)`` of a chunk, each by :func:`valvectl.sim.kernel.lanes_body` (the body of the
prange loop of :func:`valvectl.sim.kernel.run_chunk_lanes`, which calls the same
function); the object code is linked by the system C compiler into
``<cache>/valvectl-aot/lanes-<key>.so`` (``<cache>``: :func:`valvectl._cache_dirs.cache_base`,
the numba cache base). :func:`run_chunk_lanes` here splits a chunk's blocks into one
contiguous group per thread, as numba's prange does, and runs the groups on Python
threads (ctypes releases the GIL). A run's numbers depend only on its stream, never on
its block or thread, and the arithmetic is the same IEEE sequence (no fastmath, no FMA
contraction), so results are bit-identical to the njit kernel (tests/test_sim_aot.py).

The key: SHA-256 of the numba and llvmlite versions, the kernels' sources
(:data:`valvectl._cache_dirs.SOURCES`, ``INLINED``, this module and the builder), the
machine (``/proc/cpuinfo`` model name and flags, the architecture) and the variables that
change what numba compiles (``NUMBA_CPU_NAME``, ``NUMBA_CPU_FEATURES``, ``NUMBA_OPT``,
``VALVECTL_VECTOR_BITS``): anything that changes the code gives a new file. It is
computed without numba (numba's version is read from its ``_version.py``).

Built when: at the first use (``simulate`` says "compiling the simulator kernel
(once)"; ~1-2 s when numba's cache is warm, ~10-20 s cold), or ahead by ``python -m
valvectl.sim.aot``. Built in a temporary folder beside it and renamed into place, so
concurrent first uses (test workers, figure steps) are safe: each builds, the last
rename wins, every one loads a complete library.

Fallback: no C compiler, a failed build (the reason is kept in ``lanes-<key>.failed``
so later runs do not recompile in vain; delete it to retry) or load, a non-Linux system,
``VALVECTL_KERNEL=numba``, or an option without an AOT variant (``--pulse*``, the
recorded paths of ``--save-paths``): the njit kernels, same numbers. Which one ran is the
``kernel_backend`` attribute of ``simulate``'s output (``aot`` | ``numba``).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import re
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

from valvectl._cache_dirs import INLINED, PKG, SOURCES, cache_base
from valvectl.errors import ConfigError

#: ``VALVECTL_KERNEL=numba`` forces the njit kernels (``aot``/unset: the library when
#: it can be had)
BACKEND_ENV = "VALVECTL_KERNEL"
#: the note before a build
BUILD_NOTE = "compiling the simulator kernel (once; cached in {dir})"
#: bump to rebuild every library (a change of the build itself)
FORMAT = "1"
#: rows of the scratch of valvectl.sim.kernel.lanes_body (checked by the tests)
N_SCRATCH_F, N_SCRATCH_U, N_SCRATCH_I, N_SCRATCH_B = 11, 3, 2, 3

_ENV_KEYS = ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "NUMBA_OPT", "VALVECTL_VECTOR_BITS")


def _dist_version(module: str) -> str:
    """A package's version without importing it (its ``_version.py``, else metadata)."""
    import importlib.util

    try:
        spec = importlib.util.find_spec(module)
        if spec is not None and spec.origin:
            text = (Path(spec.origin).parent / "_version.py").read_text()
            # numba: '"version": "0.68.1"' (JSON); llvmlite: "version_version = '0.50.0'"
            m = re.search(r"""["']?version(?:_version)?["']?\s*[:=]\s*["']([^"']+)["']""", text)
            if m:
                return m.group(1)
    except (OSError, ImportError, ValueError):
        pass
    try:
        from importlib.metadata import version

        return version(module)
    except Exception:  # noqa: BLE001 - not installed: the key says so
        return "?"


def _machine() -> str:
    """The CPU's identity as the kernel sees it: /proc/cpuinfo's model name and flags of
    the first processor (Linux), and the architecture."""
    text = ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if not line.strip():
                    break  # the first processor only
                k = line.split(":", 1)[0].strip()
                if k in ("vendor_id", "model name", "flags", "Features", "CPU part"):
                    text += line
    except OSError:
        pass
    return platform.machine() + "\n" + text


def key_info() -> dict:
    """What the library is keyed by (also written to its ``.json``)."""
    return {
        "format": FORMAT,
        "numba": _dist_version("numba"),
        "llvmlite": _dist_version("llvmlite"),
        "env": {k: os.environ[k] for k in _ENV_KEYS if os.environ.get(k)},
    }


def library_key() -> str:
    h = hashlib.sha256(repr(sorted(key_info().items())).encode())
    for rel in SOURCES + INLINED + ("sim/aot.py", "sim/aot_build.py"):
        h.update(rel.encode())
        h.update((PKG / rel).read_bytes())
    h.update(_machine().encode())
    return h.hexdigest()[:16]


def library_path() -> Path:
    return cache_base() / "valvectl-aot" / f"lanes-{library_key()}.so"


def default_threads() -> int:
    """numba's default thread count (``NUMBA_NUM_THREADS``, else the usable cores)."""
    env = os.environ.get("NUMBA_NUM_THREADS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            pass
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


class AotKernel:
    """The loaded library."""

    def __init__(self, path: Path):
        self.path = path
        lib = ctypes.CDLL(str(path))
        fn = lib.valvectl_lanes_blocks
        d, i, p = ctypes.c_double, ctypes.c_int64, ctypes.c_void_p
        fn.argtypes = [d, *[i] * 9, *[d] * 9, i, d, d, i, d, *[p] * 6]
        fn.restype = ctypes.c_int64
        self._fn = fn

    def run_chunk_lanes(
        self, u0, iu, r0, r1, seed, kind, method, sigma, tau_c, spike_amp, spike_t,
        spike_w, abar, zeta, lam, dt, n_steps, t_max, x_div, lanes, block, sigma_q=0.0,
        *, threads: int = 1,
    ):  # fmt: skip
        """As :func:`valvectl.sim.kernel.run_chunk_lanes` (same arguments, same numbers),
        on ``threads`` Python threads: blocks split into contiguous groups, one per
        thread."""
        n = r1 - r0
        out = np.empty(n)
        steps = np.empty(n, dtype=np.int64)
        lanes = int(lanes)
        nb = (n + block - 1) // block
        head = (float(u0), int(iu), int(r0), int(r1))
        tail = (
            int(block), int(seed), int(kind), int(method), float(sigma), float(tau_c),
            float(spike_amp), float(spike_t), float(spike_w), float(abar), float(zeta),
            float(lam), float(dt), int(n_steps), float(t_max), float(x_div), lanes,
            float(sigma_q),
        )  # fmt: skip
        nt = max(1, min(int(threads), nb))
        bounds = [nb * k // nt for k in range(nt + 1)]
        status = [0] * nt

        def work(k: int) -> None:
            f = np.empty((N_SCRATCH_F, lanes))
            u = np.empty((N_SCRATCH_U, lanes), dtype=np.uint64)
            i = np.empty((N_SCRATCH_I, lanes), dtype=np.int64)
            b = np.empty((N_SCRATCH_B, lanes), dtype=np.bool_)
            # (the closure holds out and steps: alive while a thread writes them)
            status[k] = self._fn(
                *head, bounds[k], bounds[k + 1], *tail, out.ctypes.data, steps.ctypes.data,
                f.ctypes.data, u.ctypes.data, i.ctypes.data, b.ctypes.data,
            )  # fmt: skip

        tasks = _run_on_helpers(work, range(1, nt))
        interrupted = False
        try:
            work(0)
        finally:  # the other groups end within the chunk's time, also on Ctrl-C
            for t in tasks:
                # (an Event: waiting again after an interrupt loses nothing)
                while not t.done.is_set():
                    try:
                        t.done.wait()
                    except KeyboardInterrupt:
                        interrupted = True
        if interrupted:
            raise KeyboardInterrupt
        for t in tasks:
            if t.error is not None:
                raise t.error
        if any(status):
            raise RuntimeError(f"ahead-of-time kernel {self.path} failed (status {status})")
        return out, steps


#: helper threads (persistent: starting a thread per chunk cost ~1-5 ms), their queues
_HELPERS: list = []
_HELPERS_LOCK = threading.Lock()


class _Task:
    """``fn(k)`` for a helper thread: ``done`` is set when it has run (``error``: what it
    raised, else None)."""

    def __init__(self, fn, k):
        self.fn, self.k = fn, k
        self.done = threading.Event()
        self.error: BaseException | None = None


def _helper(q) -> None:
    while True:
        t = q.get()
        try:
            t.fn(t.k)
        except BaseException as exc:  # noqa: BLE001 - handed to the caller
            t.error = exc
        t.done.set()


def _run_on_helpers(fn, ks) -> list[_Task]:
    """Start ``fn(k)`` for each ``k``, each on its own helper thread; the tasks."""
    import queue

    tasks = [_Task(fn, k) for k in ks]
    with _HELPERS_LOCK:
        while len(_HELPERS) < len(tasks):
            q = queue.SimpleQueue()
            threading.Thread(target=_helper, args=(q,), daemon=True).start()
            _HELPERS.append(q)
        qs = list(_HELPERS)
    for q, t in zip(qs, tasks, strict=False):
        q.put(t)
    return tasks


_STATE: dict = {}


def _failed_path(path: Path) -> Path:
    return path.with_suffix(".failed")


def kernel(note=None) -> AotKernel | None:
    """The loaded library (built first if missing; ``note(msg)`` is told before a build),
    or None when it cannot be had (:func:`reason` says why). Once per process."""
    if "kernel" in _STATE:
        return _STATE["kernel"]
    k = None
    try:
        k = _load(note)
    except ConfigError:  # a bad VALVECTL_KERNEL: the user's to fix (exit 2)
        raise
    except Exception as exc:  # noqa: BLE001 - any other failure: the njit kernels
        _STATE["reason"] = f"{type(exc).__name__}: {exc}"
    _STATE["kernel"] = k
    return k


def reason() -> str | None:
    """Why :func:`kernel` gave None (None if it did not)."""
    return _STATE.get("reason")


def reset() -> None:
    """Forget the loaded library (tests)."""
    _STATE.clear()


def _load(note) -> AotKernel | None:
    backend = os.environ.get(BACKEND_ENV, "").strip().lower()
    if backend not in ("", "aot", "numba"):
        raise ConfigError(
            f"environment variable {BACKEND_ENV}={os.environ[BACKEND_ENV]!r}: expected "
            "'aot' or 'numba' (or unset)"
        )
    if backend == "numba":
        _STATE["reason"] = f"{BACKEND_ENV}=numba"
        return None
    if not sys.platform.startswith("linux"):
        _STATE["reason"] = f"no ahead-of-time kernel on {sys.platform}"
        return None
    path = library_path()
    failed = _failed_path(path)
    if not path.exists() and failed.exists():  # (another process may have built it since)
        _STATE["reason"] = f"an earlier build failed ({failed}): {failed.read_text().strip()}"
        return None
    if not path.exists():
        if note is not None:
            note(BUILD_NOTE.format(dir=path.parent))
        from valvectl.sim import aot_build

        if aot_build.compiler() is None:  # (not remembered: cheap to check again)
            _STATE["reason"] = "no C compiler (cc, gcc or clang; or CC) on PATH"
            return None
        try:
            aot_build.build(path, key_info())
        except subprocess.TimeoutExpired as exc:  # a loaded machine: not remembered
            _STATE["reason"] = f"building {path} timed out after {exc.timeout:.0f} s"
            return None
        except Exception as exc:  # noqa: BLE001 - remembered, then the njit kernels
            msg = f"{type(exc).__name__}: {exc}"
            try:
                failed.parent.mkdir(parents=True, exist_ok=True)
                failed.write_text(msg + "\n")
            except OSError:
                pass
            _STATE["reason"] = f"building {path} failed: {msg}"
            return None
    return AotKernel(path)


def main() -> None:
    """``python -m valvectl.sim.aot``: build the library if missing; print where it is
    (or why there is none) as JSON. Exit 1 without one."""
    import json

    k = kernel(note=lambda m: print(m, file=sys.stderr))
    print(json.dumps({"library": None if k is None else str(k.path), "reason": reason()}))
    raise SystemExit(0 if k is not None else 1)


if __name__ == "__main__":
    main()
