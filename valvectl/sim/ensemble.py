"""Public API of the simulator: ensembles of waiting times and a few sample paths.

The ensemble is split into independent *chunks* ``(U0 index, block of runs)``; an
*executor* runs a picklable function on each chunk and yields the results in any order.
Each trajectory's noise depends only on ``(seed, U0 stream, run index)``, so the result
is bit-identical for any chunking, executor or number of workers. The U0 stream is the
U0's index in the sweep (the default), or, with ``streams=value_streams(u0)``, a key of
the U0 *value*: then a sub-sweep reproduces the runs of a larger grid
(``simulate --seed-by value``). A later Dask /
checkpointing layer can plan the same chunks, run :func:`run_chunk` where it likes and
assemble with :func:`assemble`.

Example
-------
>>> import numpy as np
>>> from valvectl.sim import Params, Noise, simulate_ensemble
>>> tw = simulate_ensemble(np.array([0.29, 0.3]), 1000, Params(), Noise("ou", 0.1, 1.33),
...                        t_max=40 * np.pi, dt=0.05)            # doctest: +SKIP
>>> tw.shape                                                    # doctest: +SKIP
(2, 1000)
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from valvectl.sim.methods import METHOD_CODE, METHOD_ORDER, METHODS
from valvectl.sim.model import Params
from valvectl.sim.noise import Noise
from valvectl.sim.stepcheck import check_dt

#: default step (tau), chosen from the work-precision measurement (docs/model.md):
#: rk4 + OU at dt = 0.05 keeps the bias of the waiting-time statistics (mean, quantiles,
#: divergence fraction) below the Monte Carlo error of 5000 runs.
DEFAULT_DT = 0.05
DEFAULT_METHOD = "rk4"
LANES = 32


@dataclass(frozen=True)
class Chunk:
    """Runs ``r0 <= run < r1`` at U0 index ``iu``."""

    iu: int
    r0: int
    r1: int


@dataclass(frozen=True)
class EnsembleJob:
    """Everything a chunk needs (picklable; arrays as tuples)."""

    u0: tuple[float, ...]
    params: Params
    noise: Noise
    t_max: float
    dt: float
    x_div: float
    seed: int
    method: str
    #: pulsatile mean flow (issue 15; :class:`valvectl.sim.pulse.Pulse`), None: steady
    pulse: Any = None
    #: per U0, the stream id of its runs' noise (None: the U0 index)
    streams: tuple[int, ...] | None = None

    def stream(self, iu: int) -> int:
        return iu if self.streams is None else int(self.streams[iu])

    @property
    def n_steps(self) -> int:
        return int(math.ceil(self.t_max / self.dt - 1e-9))


def plan_chunks(n_u0: int, n_runs: int, chunk_runs: int = 5000) -> list[Chunk]:
    """Chunks covering ``n_u0 x n_runs``, U0-major."""
    out = []
    for iu in range(n_u0):
        for r0 in range(0, n_runs, chunk_runs):
            out.append(Chunk(iu, r0, min(n_runs, r0 + chunk_runs)))
    return out


def run_chunk(job: EnsembleJob, chunk: Chunk) -> tuple[np.ndarray, np.ndarray]:
    """Run one chunk: waiting times (tau, ``inf`` = censored) and steps taken.

    Steady runs take the ahead-of-time kernel (:mod:`valvectl.sim.aot`, no numba import)
    when it can be had, else the njit kernel; the pulsatile drive always the njit one.
    Same numbers either way."""
    n = chunk.r1 - chunk.r0
    threads = kernel_threads()
    # big blocks keep the 32 lanes busy (a block's tail drains lanes); one block per
    # thread and chunk is balanced since runs are i.i.d.
    block = max(4 * LANES, -(-n // threads))
    nz = job.noise
    sigma, sigma_q = nz.kernel_amplitudes()
    p = job.params
    noise = (
        nz.code,
        METHOD_CODE[job.method],
        sigma,
        nz.tau_c,
        nz.spike_amp,
        nz.spike_t,
        nz.spike_width,
    )
    model = (p.abar, p.zeta, p.lam, job.dt, job.n_steps, job.t_max, job.x_div)
    runs = (float(job.u0[chunk.iu]), job.stream(chunk.iu), chunk.r0, chunk.r1, job.seed)
    if job.pulse is None:
        from valvectl.sim import aot

        k = aot.kernel()
        if k is not None:
            return k.run_chunk_lanes(*runs, *noise, *model, LANES, block, sigma_q, threads=threads)
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        if job.pulse is not None:  # issue 15: the separate pulsatile code path
            from valvectl.sim.kernel import run_chunk_pulse

            pc, ps = job.pulse.arrays()
            return run_chunk_pulse(
                *runs, *noise, job.pulse.omega, job.pulse.phase, pc, ps, *model, sigma_q
            )
        from valvectl.sim.kernel import run_chunk_lanes

        return run_chunk_lanes(*runs, *noise, *model, LANES, block, sigma_q)
    finally:
        numba.set_num_threads(old)


Executor = Callable[
    [Callable, EnsembleJob, Sequence[Chunk]], Iterable[tuple[Chunk, tuple[np.ndarray, np.ndarray]]]
]


def serial_executor(
    func: Callable, job: EnsembleJob, chunks: Sequence[Chunk]
) -> Iterator[tuple[Chunk, tuple[np.ndarray, np.ndarray]]]:
    """Run chunks one after the other in this process (the kernel itself is parallel
    over trajectories with numba threads)."""
    for c in chunks:
        yield c, func(job, c)


#: the kernel threads :func:`numba_threads` set (None: all)
_THREADS: list[int | None] = [None]


def kernel_threads() -> int:
    """The threads a chunk runs on: those of the enclosing :func:`numba_threads`, else
    numba's default (``NUMBA_NUM_THREADS``, else the usable cores)."""
    from valvectl.sim.aot import default_threads

    return _THREADS[0] or default_threads()


@contextlib.contextmanager
def numba_threads(workers: int | None):
    """Temporarily run kernels on ``workers`` threads (None: all): the ahead-of-time
    kernel's Python threads and, if numba is loaded, numba's."""
    from valvectl.sim.aot import default_threads

    n_max = default_threads()
    n = n_max if workers is None else int(workers)
    if n < 1:
        raise ValueError(f"workers must be >= 1 (got {workers})")
    old = _THREADS[0]
    _THREADS[0] = min(n, n_max)
    nb = sys.modules.get("numba")
    old_nb = None
    if nb is not None:
        old_nb = nb.get_num_threads()
        nb.set_num_threads(min(n, nb.config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        _THREADS[0] = old
        if old_nb is not None:
            nb.set_num_threads(old_nb)


#: significant digits of U0 that the value keying uses (sweeps' grids differ in the last
#: bits: ``linspace(0.27, 0.31, 5)[2]`` is 0.29 + 1 ulp)
VALUE_DIGITS = 12


def snap_values(u0: np.ndarray) -> np.ndarray:
    """U0 rounded to :data:`VALUE_DIGITS` significant digits (``--seed-by value`` runs
    these, so that 0.29 and ``linspace(0.27, 0.31, 5)[2]`` are the same runs)."""
    return np.array(
        [float(f"{float(v):.{VALUE_DIGITS}g}") for v in np.atleast_1d(np.asarray(u0, dtype=float))]
    )


def value_streams(u0: np.ndarray) -> np.ndarray:
    """Stream ids keyed by the U0 values (``simulate --seed-by value``): the first 63
    bits of SHA-256 of ``U0`` written with :data:`VALUE_DIGITS` significant digits, so
    U0 = 0.29 has the same runs in any sweep that contains it."""
    import hashlib

    out = []
    for v in snap_values(u0):
        text = repr(float(v))
        out.append(int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") >> 1)
    return np.asarray(out, dtype=np.int64)


def validate(
    u0: np.ndarray,
    n_runs: int,
    params: Params,
    noise: Noise,
    *,
    t_max: float,
    dt: float,
    x_div: float,
    seed: int,
    method: str,
    pulse: Any = None,
) -> None:
    """Raise ``ValueError`` (with the option's name) for unusable inputs."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)} (got {method!r})")
    if u0.ndim != 1 or u0.size == 0 or not np.all(np.isfinite(u0)):
        raise ValueError("u0 must be a non-empty 1-D array of finite numbers")
    if np.any(u0 < 0):
        raise ValueError("u0 must be >= 0 (impinging flow)")
    if int(n_runs) < 1:
        raise ValueError(f"n_runs must be >= 1 (got {n_runs})")
    if not (math.isfinite(t_max) and t_max > 0):
        raise ValueError(f"t_max must be > 0 (got {t_max})")
    if not (math.isfinite(x_div) and x_div > 0):
        raise ValueError(f"x_div must be > 0 (got {x_div})")
    if not 0 <= int(seed) < 2**63:
        raise ValueError(f"seed must be in [0, 2**63) (got {seed})")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number (got {dt})")
    if t_max / dt > 5e7:
        raise ValueError(f"t_max / dt = {t_max / dt:.3g} steps per run is too many")
    u_max = float(np.max(u0)) * noise.u_max_factor()
    if pulse is not None:  # issue 15: the peak of the pulse on top of the noise bound
        from valvectl.sim.pulse import check_pulse_dt

        u_max += float(np.max(u0)) * (pulse.peak_factor() - 1.0)
        check_pulse_dt(method, dt, params, u_max, x_div, pulse.top_omega())
    ou = noise.ou_sigma > 0 and float(np.max(u0)) > 0
    check_dt(
        method,
        dt,
        params,
        u_max,
        x_div,
        tau_c=noise.tau_c if ou else None,
        u0=u0,
        t_max=t_max,
        u0_spread=3.0 * noise.sigma if noise.quenched else 0.0,
    )


def simulate_ensemble(
    u0: np.ndarray,
    n_runs: int,
    params: Params,
    noise: Noise,
    *,
    t_max: float,
    dt: float = DEFAULT_DT,
    x_div: float = 1.0,
    seed: int = 0,
    method: str = DEFAULT_METHOD,
    workers: int | None = None,
    chunk_runs: int = 5000,
    executor: Executor | None = None,
    progress: Callable[[int], None] | None = None,
    return_steps: bool = False,
    pulse: Any = None,
    streams: Sequence[int] | None = None,
):
    """Waiting times of an ensemble started from rest.

    Parameters
    ----------
    u0 : ndarray, shape (nU,)
        Mean flows ``U0`` (dimensionless, >= 0).
    n_runs : int
        Runs per ``U0``.
    params, noise : Params, Noise
    t_max : float
        Duration (tau). Runs not diverged by then are censored (``inf``).
    dt : float
        Step (tau); refused (``ValueError``) if too large for ``method``.
    x_div : float
        Divergence threshold on ``x``.
    seed : int
    method : {"euler", "heun", "rk4"}
    workers : int or None
        numba threads (None: all cores). Results do not depend on it.
    chunk_runs : int
        Runs per chunk (progress granularity). Results do not depend on it.
    executor : callable, optional
        ``executor(run_chunk, job, chunks)`` yielding ``(chunk, result)``.
    progress : callable, optional
        Called with the number of runs finished after each chunk.
    return_steps : bool
        Also return the steps taken per run (benchmarks).
    pulse : valvectl.sim.pulse.Pulse, optional
        Pulsatile mean flow ``U0 (1 + P(Omega tau + phase))`` (issue 15); None: steady.
    streams : sequence of int, optional
        Per U0, the stream id of its runs' noise (default: the U0 index;
        :func:`value_streams`: keyed by the U0 value).

    Returns
    -------
    t_wait : ndarray, shape (nU, n_runs)
        First tau with ``x >= x_div``, located inside the step by cubic Hermite
        interpolation; ``inf`` if the run did not diverge by ``t_max``.
    steps : ndarray of int64, shape (nU, n_runs)
        Only with ``return_steps``.
    """
    u0 = np.atleast_1d(np.asarray(u0, dtype=float))
    validate(
        u0,
        n_runs,
        params,
        noise,
        t_max=t_max,
        dt=dt,
        x_div=x_div,
        seed=seed,
        method=method,
        pulse=pulse,
    )
    if streams is not None and len(streams) != u0.size:
        raise ValueError(f"streams: {len(streams)} ids for {u0.size} U0 values")
    job = EnsembleJob(
        tuple(float(v) for v in u0),
        params,
        noise,
        float(t_max),
        float(dt),
        float(x_div),
        int(seed),
        method,
        pulse=pulse,
        streams=None if streams is None else tuple(int(s) for s in streams),
    )
    chunks = plan_chunks(u0.size, int(n_runs), int(chunk_runs))
    ex = executor or serial_executor
    t_wait = np.empty((u0.size, int(n_runs)))
    steps = np.empty((u0.size, int(n_runs)), dtype=np.int64)
    with numba_threads(workers):
        for c, (tw, st) in ex(run_chunk, job, chunks):
            t_wait[c.iu, c.r0 : c.r1] = tw
            steps[c.iu, c.r0 : c.r1] = st
            if progress is not None:
                progress(c.r1 - c.r0)
    return (t_wait, steps) if return_steps else t_wait


def assemble(
    n_u0: int, n_runs: int, results: Iterable[tuple[Chunk, tuple[np.ndarray, np.ndarray]]]
) -> np.ndarray:
    """Put chunk results (any order) into the ``(nU, n_runs)`` waiting-time array."""
    out = np.full((n_u0, n_runs), np.nan)
    for c, (tw, _) in results:
        out[c.iu, c.r0 : c.r1] = tw
    return out


def laminar_wait(
    u0: np.ndarray,
    params: Params,
    *,
    t_max: float,
    dt: float = DEFAULT_DT,
    x_div: float = 1.0,
    method: str = DEFAULT_METHOD,
    pulse: Any = None,
) -> np.ndarray:
    """Noise-free waiting time per ``U0`` (tau; ``inf`` if no divergence by ``t_max``)."""
    u0 = np.atleast_1d(np.asarray(u0, dtype=float))
    return simulate_ensemble(
        u0,
        1,
        params,
        Noise.none(),
        t_max=t_max,
        dt=dt,
        x_div=x_div,
        method=method,
        chunk_runs=1,
        pulse=pulse,
    )[:, 0]


def simulate_paths(
    u0: float,
    runs: Sequence[int] | int,
    params: Params,
    noise: Noise,
    *,
    t_max: float,
    dt: float = DEFAULT_DT,
    x_div: float = 1.0,
    seed: int = 0,
    method: str = DEFAULT_METHOD,
    iu: int = 0,
) -> dict[str, np.ndarray]:
    """x(tau), y(tau), U(tau) of a few trajectories (for plots).

    ``runs`` are run indices (or a count: ``range(runs)``) of U0 index ``iu``: the same
    noise as those runs of :func:`simulate_ensemble` with this ``u0`` at index ``iu``
    (with ``streams``: give ``iu=streams[i]``, the stream id).

    The grid: the integrator's step ends ``tau_n = n dt``, ``n = 0 .. ceil(t_max/dt)``
    (the states the ensemble computes, not interpolated).

    Returns
    -------
    dict with ``t`` (n_steps + 1,), ``x``, ``y``, ``u`` (n_paths, n_steps + 1); entries
    after a run diverged are NaN (so a plot stops there).
    """
    from valvectl.sim.kernel import record_paths

    runs_arr = np.arange(runs) if isinstance(runs, int) else np.asarray(runs, dtype=np.int64)
    validate(
        np.array([u0], dtype=float),
        1,
        params,
        noise,
        t_max=t_max,
        dt=dt,
        x_div=x_div,
        seed=seed,
        method=method,
    )
    n_steps = int(math.ceil(t_max / dt - 1e-9))
    nz = noise
    sigma, sigma_q = nz.kernel_amplitudes()
    x, y, u = record_paths(
        float(u0),
        runs_arr.astype(np.int64),
        int(iu),
        int(seed),
        nz.code,
        METHOD_CODE[method],
        sigma,
        nz.tau_c,
        nz.spike_amp,
        nz.spike_t,
        nz.spike_width,
        params.abar,
        params.zeta,
        params.lam,
        float(dt),
        n_steps,
        float(x_div),
        sigma_q,
    )
    return {"t": np.arange(n_steps + 1) * dt, "x": x, "y": y, "u": u}


def quenched_offsets(
    u0: float, runs: Sequence[int] | int, noise: Noise, *, seed: int = 0, iu: int = 0
) -> np.ndarray:
    """The per-run offsets ``Xi`` (absolute, same unit as ``U0``) that ``quenched`` /
    ``quenched+ou`` noise adds to ``U0`` for runs ``runs`` of U0 index ``iu``: run ``r``
    of :func:`simulate_ensemble` is the noise-free (``quenched``) run at ``U0 + Xi[r]``.
    Zeros for the other kinds."""
    from valvectl.sim.kernel import quenched_offsets as _offsets

    runs_arr = np.arange(runs) if isinstance(runs, int) else np.asarray(runs, dtype=np.int64)
    _, sigma_q = noise.kernel_amplitudes()
    if not noise.quenched or sigma_q == 0.0:
        return np.zeros(runs_arr.size)
    return _offsets(int(seed), int(iu), runs_arr.astype(np.int64), sigma_q * abs(float(u0)))


__all__ = [
    "Chunk",
    "EnsembleJob",
    "plan_chunks",
    "run_chunk",
    "serial_executor",
    "simulate_ensemble",
    "simulate_paths",
    "laminar_wait",
    "assemble",
    "quenched_offsets",
    "kernel_threads",
    "value_streams",
    "snap_values",
    "DEFAULT_DT",
    "DEFAULT_METHOD",
    "METHODS",
    "METHOD_ORDER",
]
