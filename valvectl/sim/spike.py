"""Critical spike amplitude ``Delta_c(U0)`` (converge below, diverge above).

A single Gaussian pulse ``Xi = Delta U0 exp(-(tau - spike_t)^2/(2 Sigma^2))`` on top of
``U0 < U0_star``. "Diverges" means ``x >= x_div`` before ``t_max`` (rk4 at ``dt``).
``Delta_c`` is found by bisection per ``U0`` (all ``U0`` in parallel, compiled), to an
absolute tolerance ``tol`` in ``Delta/U0``; the grid mode evaluates a ``(U0, Delta)``
map for the paper's dotted figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from valvectl.sim.model import Params
from valvectl.sim.noise import DEFAULT_SPIKE_T, DEFAULT_SPIKE_WIDTH, Noise
from valvectl.sim.stepcheck import check_dt

#: the bisection on ``[0, d_max]`` stops at ``hi - lo < tol``; below ~1e-16 d_max the
#: midpoint stops changing (float64) and it would never end. 1e-12 d_max keeps ~4 digits
#: of margin (and is far below the rk4 error of the trajectories anyway).
TOL_FLOOR_REL = 1e-12


def check_bisection(tol: float, d_max: float, *, names=("tol", "d_max")) -> None:
    """``ValueError`` unless ``0 < d_max < inf`` and ``tol >= TOL_FLOOR_REL * d_max``."""
    nt, nd = names
    if not (math.isfinite(d_max) and d_max > 0):
        raise ValueError(f"{nd} = {d_max}: expected a finite number > 0")
    floor = TOL_FLOOR_REL * d_max
    if not (math.isfinite(tol) and tol >= floor):
        raise ValueError(
            f"{nt} = {tol:g}: expected a finite number >= {floor:g} "
            f"({TOL_FLOOR_REL:g} x {nd}: a bisection on [0, {nd}] cannot "
            "resolve Delta/U0 finer than float64 rounding)"
        )


def critical_amplitude(
    u0: np.ndarray,
    params: Params,
    *,
    spike_t: float = DEFAULT_SPIKE_T,
    spike_width: float = DEFAULT_SPIKE_WIDTH,
    t_max: float = 40 * math.pi,
    dt: float = 0.02,
    x_div: float = 1.0,
    d_max: float = 5.0,
    tol: float = 1e-4,
) -> np.ndarray:
    """``Delta_c / U0`` per ``U0`` (shape (nU,)).

    0 where the noise-free run already diverges; ``inf`` where even ``d_max`` does not
    make it diverge. Accuracy: ``tol`` (bisection) plus the rk4 error at ``dt`` (4th
    order; at dt = 0.02 far below 1e-4, see tests).
    """
    from valvectl.sim.kernel import spike_critical

    u0 = np.atleast_1d(np.asarray(u0, dtype=float))
    check_bisection(tol, d_max)
    check_dt("rk4", dt, params, float(np.max(u0)) * (1 + d_max), x_div)
    n_steps = int(math.ceil(t_max / dt - 1e-9))
    return spike_critical(
        u0,
        float(spike_t),
        float(spike_width),
        params.abar,
        params.zeta,
        params.lam,
        float(dt),
        n_steps,
        float(t_max),
        float(x_div),
        float(d_max),
        float(tol),
    )


def diverge_map(
    u0: np.ndarray,
    deltas: np.ndarray,
    params: Params,
    *,
    spike_t: float = DEFAULT_SPIKE_T,
    spike_width: float = DEFAULT_SPIKE_WIDTH,
    t_max: float = 40 * math.pi,
    dt: float = 0.02,
    x_div: float = 1.0,
) -> np.ndarray:
    """Grid mode: waiting time (tau, ``inf`` = converged) for each ``(Delta, U0)``.

    Returns
    -------
    ndarray, shape (len(deltas), len(u0))
    """
    from valvectl.sim.ensemble import simulate_ensemble

    u0 = np.atleast_1d(np.asarray(u0, dtype=float))
    out = np.empty((len(deltas), u0.size))
    for i, d in enumerate(deltas):
        nz = Noise(
            kind="spike", sigma=0.0, spike_amp=float(d), spike_t=spike_t, spike_width=spike_width
        )
        out[i] = simulate_ensemble(
            u0, 1, params, nz, t_max=t_max, dt=dt, x_div=x_div, method="rk4", chunk_runs=1
        )[:, 0]
    return out


# ------------------------------------------------------------- chunked (scale-out)
@dataclass(frozen=True)
class SpikeScanJob:
    """Everything a block of a spike scan needs (picklable; arrays as tuples)."""

    u0: tuple[float, ...]
    params: Params
    spike_t: float
    spike_width: float
    t_max: float
    dt: float
    x_div: float
    d_max: float
    tol: float
    deltas: tuple[float, ...] | None = None


def plan_u0_blocks(n_u0: int, block: int):
    """``Chunk(0, i0, i1)`` blocks of U0 *indices* ``i0 <= i < i1`` covering ``n_u0``."""
    from valvectl.sim.ensemble import Chunk

    block = max(1, int(block))
    return [Chunk(0, i, min(n_u0, i + block)) for i in range(0, n_u0, block)]


def run_spike_block(job: SpikeScanJob, chunk) -> tuple[np.ndarray, ...]:
    """``(delta_c,)`` or ``(delta_c, t_wait)`` for U0 indices ``chunk.r0 .. chunk.r1 - 1``.

    Every U0 is computed independently (the spike is deterministic: no random stream),
    so any blocking gives the same numbers as one call on all U0.
    """
    u0 = np.asarray(job.u0[chunk.r0 : chunk.r1], dtype=float)
    dc = critical_amplitude(
        u0,
        job.params,
        spike_t=job.spike_t,
        spike_width=job.spike_width,
        t_max=job.t_max,
        dt=job.dt,
        x_div=job.x_div,
        d_max=job.d_max,
        tol=job.tol,
    )
    if job.deltas is None:
        return (dc,)
    tw = diverge_map(
        u0,
        np.asarray(job.deltas, dtype=float),
        job.params,
        spike_t=job.spike_t,
        spike_width=job.spike_width,
        t_max=job.t_max,
        dt=job.dt,
        x_div=job.x_div,
    )
    return dc, tw
