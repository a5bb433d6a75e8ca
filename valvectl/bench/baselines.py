"""A straightforward NumPy-vectorised ensemble (the baseline the kernel is measured
against): all runs of one U0 advance together, one array operation per term, RK4 with the
exact OU update at half steps (numpy's ``default_rng``), diverged runs frozen by a mask,
the loop stops when every run has diverged. Same model, same divergence location.
"""

from __future__ import annotations

import math

import numpy as np


def numpy_ensemble(
    u0: float,
    n_runs: int,
    *,
    abar: float = 0.67,
    zeta: float = 0.28,
    lam: float = 0.311,
    sigma: float = 0.1,
    tau_c: float = 1.33,
    t_max: float = 40 * math.pi,
    dt: float = 0.05,
    x_div: float = 1.0,
    seed: int = 0,
) -> tuple[np.ndarray, int]:
    """Waiting times (tau, inf = censored) of ``n_runs`` runs and the useful steps taken.

    Returns
    -------
    t_wait : ndarray, shape (n_runs,)
    steps : int
        Sum over runs of the steps each run needed (its divergence step or all).
    """
    rng = np.random.default_rng(seed)
    sd = sigma * u0
    a = math.exp(-0.5 * dt / tau_c)
    b = sd * math.sqrt(-math.expm1(-dt / tau_c))
    two_zeta, inv_lam = 2 * zeta, 1 / lam
    x = np.zeros(n_runs)
    y = np.zeros(n_runs)
    xi = sd * rng.standard_normal(n_runs)
    t_wait = np.full(n_runs, np.inf)
    active = np.ones(n_runs, dtype=bool)
    n_steps = int(math.ceil(t_max / dt - 1e-9))
    steps = 0

    def acc(x, y, u):
        return (u - two_zeta) * y + x * x * inv_lam - (1 - u * u) * x + u * u * abar

    for n in range(n_steps):
        steps += int(active.sum())
        ua = u0 + xi
        xm = a * xi + b * rng.standard_normal(n_runs)
        xi = a * xm + b * rng.standard_normal(n_runs)
        um, ub = u0 + xm, u0 + xi
        k1x, k1y = y, acc(x, y, ua)
        k2x, k2y = y + 0.5 * dt * k1y, acc(x + 0.5 * dt * k1x, y + 0.5 * dt * k1y, um)
        k3x, k3y = y + 0.5 * dt * k2y, acc(x + 0.5 * dt * k2x, y + 0.5 * dt * k2y, um)
        k4x, k4y = y + dt * k3y, acc(x + dt * k3x, y + dt * k3y, ub)
        x1 = x + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        y1 = y + dt / 6 * (k1y + 2 * k2y + 2 * k3y + k4y)
        hit = active & ~(x1 < x_div)
        if hit.any():
            idx = np.flatnonzero(hit)
            t_wait[idx] = n * dt + dt * _locate(x[idx], y[idx], x1[idx], y1[idx], dt, x_div)
            active[idx] = False
            if not active.any():
                break
        x = np.where(active, x1, 0.0)
        y = np.where(active, y1, 0.0)
    t_wait[t_wait > t_max] = np.inf
    return t_wait, steps


def _locate(x0, y0, x1, y1, h, x_div):
    lo = np.zeros_like(x0)
    hi = np.ones_like(x0)
    for _ in range(50):
        s = 0.5 * (lo + hi)
        s2, s3 = s * s, s * s * s
        hv = (
            (2 * s3 - 3 * s2 + 1) * x0
            + (s3 - 2 * s2 + s) * h * y0
            + (-2 * s3 + 3 * s2) * x1
            + (s3 - s2) * h * y1
        )
        up = hv >= x_div
        hi = np.where(up, s, hi)
        lo = np.where(up, lo, s)
    return hi
