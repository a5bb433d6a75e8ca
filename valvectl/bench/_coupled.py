"""Coupled (same noise path) runs for the work-precision benchmark (numba).

Each path's OU noise is generated once on a fine grid ``h_fine`` with the exact
transition (:func:`valvectl.sim.kernel.ou_path`) and *subsampled* for every
``(method, dt)``: since the OU process is Markov, the subsampled path is an exact sample
of the OU process on the coarser grid, so every method sees the same realisation and the
differences between their results are discretisation error only (no Monte Carlo noise in
the comparison). The step formulas and the divergence location are the simulator's own
(:func:`valvectl.sim.kernel.step`, :func:`valvectl.sim.kernel.locate`).

Not cached on disk (``cache=False``, ~10 s of compilation per benchmark run): numba's
cache is invalidated only by changes to *this* file, so a cached copy would silently keep
an old step formula or random-number generator after ``sim/kernel.py`` or ``sim/rng.py``
change, and the benchmark would measure code that no longer exists.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from valvectl.sim.kernel import locate, ou_path, step


@njit(cache=False)
def run_given_noise(u0, xi, method, abar, zeta, lam, dt, n_steps, t_max, x_div, k_strong):
    """One run from rest with a prescribed noise path on the method's sub-grid.

    ``xi[k]`` is ``Xi`` at ``k * dt / sub`` (``sub = 2`` for rk4, 1 otherwise), as in
    :func:`valvectl.sim.kernel.integrate_given_noise`.

    Returns
    -------
    t_wait : float
        First tau with ``x >= x_div`` (``inf`` if none by ``t_max``).
    x_strong : float
        ``x`` after ``k_strong`` steps (NaN if the run diverged before).
    """
    two_zeta = 2.0 * zeta
    inv_lam = 1.0 / lam
    sub = 2 if method == 2 else 1
    x = 0.0
    y = 0.0
    xs = 0.0 if k_strong == 0 else np.nan
    for n in range(n_steps):
        ua = u0 + xi[sub * n]
        ub = u0 + xi[sub * n + sub]
        um = u0 + xi[sub * n + 1] if sub == 2 else ub
        x1, y1 = step(method, x, y, ua, um, ub, dt, two_zeta, inv_lam, abar)
        if not (x1 < x_div):
            t = n * dt + dt * locate(x, y, x1, y1, dt, x_div)
            return (t if t <= t_max else np.inf), xs
        x = x1
        y = y1
        if n + 1 == k_strong:
            xs = x
    return np.inf, xs


@njit(cache=False, parallel=True)
def coupled_runs(
    u0,
    seed,
    iu,
    n_paths,
    sd,
    tau_c,
    h_fine,
    n_fine,
    methods,
    strides,
    dts,
    n_steps,
    k_strong,
    abar,
    zeta,
    lam,
    t_max,
    x_div,
):
    """Waiting times and strong-time states of ``n_paths`` OU paths for several
    ``(method, dt)`` pairs (column ``j``: ``methods[j]``, ``dts[j]``, the fine path
    subsampled by ``strides[j]``).

    Returns
    -------
    t_wait, x_strong : ndarray, shape (n_paths, len(methods))
    """
    m = methods.shape[0]
    tw = np.empty((n_paths, m))
    xs = np.empty((n_paths, m))
    for r in prange(n_paths):
        xi = ou_path(seed, iu, r, sd, tau_c, h_fine, n_fine)
        for j in range(m):
            tw[r, j], xs[r, j] = run_given_noise(
                u0,
                xi[:: strides[j]],
                methods[j],
                abar,
                zeta,
                lam,
                dts[j],
                n_steps[j],
                t_max,
                x_div,
                k_strong[j],
            )
    return tw, xs


def fine_grid(dts, methods, dt_ref: float, t_max: float) -> tuple[float, int, list[int]]:
    """Fine noise step, its number of steps and the stride of each ``(method, dt)``.

    Every ``dt / sub`` must be an integer multiple of ``h_fine = dt_ref / 2``.
    """
    h_fine = dt_ref / 2.0
    strides = []
    n_fine = 0
    for m, dt in zip(methods, dts, strict=True):
        sub = 2 if m == "rk4" else 1
        s = dt / sub / h_fine
        if abs(s - round(s)) > 1e-9 or round(s) < 1:
            raise ValueError(f"dt = {dt} ({m}) is not a multiple of the fine noise step")
        strides.append(int(round(s)))
        n_steps = int(math.ceil(t_max / dt - 1e-9))
        n_fine = max(n_fine, n_steps * sub * int(round(s)))
    return h_fine, n_fine, strides
