"""An independent, straightforward numba kernel of the same model (the baseline of
issue 17's end-to-end comparison).

What a competent scientist writes without tuning: one loop per trajectory, ``prange``
over all trajectories, classical rk4 with the OU noise advanced exactly at the half
steps (two normals per step from numba's ``np.random.standard_normal``, i.e. a per-thread
Mersenne Twister with the polar Box-Muller method), the divergence located by linear
interpolation inside the step. Same model, parameters and step as ``simulate``'s
default (rk4 + OU). Compiled with ``cache=True`` like the production kernels, so a
warm process only loads it. Not reproducible across thread counts (numba's random
state is per thread); it is only timed.

Run as a process: ``python -m valvectl.bench.straightforward U0,U0,... N_RUNS OUT.npy``.
"""

# numba compiles only the legacy np.random functions (no Generator in njit code)
# ruff: noqa: NPY002

from __future__ import annotations

import math
import sys

import numpy as np
from numba import njit, prange

import valvectl._numba_cache  # noqa: F401  (keyed cache folder; before any cache=True)


@njit(cache=True)
def seed_all(seed):
    np.random.seed(seed)


@njit(cache=True, parallel=True)
def waits(u0s, n_runs, abar, zeta, lam, sigma, tau_c, dt, t_max, x_div):
    """Waiting times ``(len(u0s), n_runs)`` (inf: censored) and the useful steps."""
    n_u = u0s.shape[0]
    out = np.full((n_u, n_runs), np.inf)
    steps = np.zeros((n_u, n_runs), dtype=np.int64)
    n_steps = int(math.ceil(t_max / dt - 1e-9))
    h = 0.5 * dt
    a = math.exp(-h / tau_c)
    c = math.sqrt(1.0 - math.exp(-2.0 * h / tau_c))
    for j in prange(n_u * n_runs):
        iu = j // n_runs
        r = j % n_runs
        u0 = u0s[iu]
        sd = sigma * u0
        b = sd * c
        xi = sd * np.random.standard_normal()
        x = 0.0
        y = 0.0
        for n in range(n_steps):
            ua = u0 + xi
            xm = a * xi + b * np.random.standard_normal()
            xi = a * xm + b * np.random.standard_normal()
            um = u0 + xm
            ub = u0 + xi
            k1x = y
            k1y = (ua - 2 * zeta) * y + x * x / lam - (1 - ua * ua) * x + ua * ua * abar
            x2 = x + 0.5 * dt * k1x
            y2 = y + 0.5 * dt * k1y
            k2x = y2
            k2y = (um - 2 * zeta) * y2 + x2 * x2 / lam - (1 - um * um) * x2 + um * um * abar
            x3 = x + 0.5 * dt * k2x
            y3 = y + 0.5 * dt * k2y
            k3x = y3
            k3y = (um - 2 * zeta) * y3 + x3 * x3 / lam - (1 - um * um) * x3 + um * um * abar
            x4 = x + dt * k3x
            y4 = y + dt * k3y
            k4x = y4
            k4y = (ub - 2 * zeta) * y4 + x4 * x4 / lam - (1 - ub * ub) * x4 + ub * ub * abar
            x1 = x + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
            y1 = y + dt / 6 * (k1y + 2 * k2y + 2 * k3y + k4y)
            steps[iu, r] = n + 1
            if x1 >= x_div:
                t = (n + (x_div - x) / (x1 - x)) * dt
                if t <= t_max:
                    out[iu, r] = t
                break
            x = x1
            y = y1
    return out, steps


def run(u0s, n_runs: int, *, sigma=0.1, tau_c=1.33, dt=0.05, t_max=40 * math.pi, seed=0):
    seed_all(seed)
    return waits(
        np.asarray(u0s, dtype=float), n_runs, 0.67, 0.28, 0.311, sigma, tau_c, dt, t_max, 1.0
    )


if __name__ == "__main__":
    u0 = [float(v) for v in sys.argv[1].split(",")]
    tw, _ = run(u0, int(sys.argv[2]))
    np.save(sys.argv[3], tw)
