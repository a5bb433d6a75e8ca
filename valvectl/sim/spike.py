"""Critical spike amplitude ``Delta_c(U0)`` (converge below, diverge above).

A single Gaussian pulse ``Xi = Delta U0 exp(-(tau - spike_t)^2/(2 Sigma^2))`` on top of
``U0 < U0_star``. "Diverges" means ``x >= x_div`` before ``t_max`` (rk4 at ``dt``).
``Delta_c`` is found by bisection per ``U0`` (all ``U0`` in parallel, compiled), to an
absolute tolerance ``tol`` in ``Delta/U0``; the grid mode evaluates a ``(U0, Delta)``
map for the paper's dotted figure.
"""

from __future__ import annotations

import math

import numpy as np

from valvectl.sim.model import Params
from valvectl.sim.noise import DEFAULT_SPIKE_T, DEFAULT_SPIKE_WIDTH, Noise
from valvectl.sim.stepcheck import check_dt


def critical_amplitude(u0: np.ndarray, params: Params, *, spike_t: float = DEFAULT_SPIKE_T,
                       spike_width: float = DEFAULT_SPIKE_WIDTH, t_max: float = 40 * math.pi,
                       dt: float = 0.02, x_div: float = 1.0, d_max: float = 5.0,
                       tol: float = 1e-4) -> np.ndarray:
    """``Delta_c / U0`` per ``U0`` (shape (nU,)).

    0 where the noise-free run already diverges; ``inf`` where even ``d_max`` does not
    make it diverge. Accuracy: ``tol`` (bisection) plus the rk4 error at ``dt`` (4th
    order; at dt = 0.02 far below 1e-4, see tests).
    """
    from valvectl.sim.kernel import spike_critical

    u0 = np.atleast_1d(np.asarray(u0, dtype=float))
    if not (tol > 0 and d_max > 0):
        raise ValueError("tol and d_max must be > 0")
    check_dt("rk4", dt, params, float(np.max(u0)) * (1 + d_max), x_div)
    n_steps = int(math.ceil(t_max / dt - 1e-9))
    return spike_critical(u0, float(spike_t), float(spike_width), params.abar, params.zeta,
                          params.lam, float(dt), n_steps, float(t_max), float(x_div),
                          float(d_max), float(tol))


def diverge_map(u0: np.ndarray, deltas: np.ndarray, params: Params, *,
                spike_t: float = DEFAULT_SPIKE_T, spike_width: float = DEFAULT_SPIKE_WIDTH,
                t_max: float = 40 * math.pi, dt: float = 0.02, x_div: float = 1.0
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
        nz = Noise(kind="spike", sigma=0.0, spike_amp=float(d), spike_t=spike_t,
                   spike_width=spike_width)
        out[i] = simulate_ensemble(u0, 1, params, nz, t_max=t_max, dt=dt, x_div=x_div,
                                   method="rk4", chunk_runs=1)[:, 0]
    return out
