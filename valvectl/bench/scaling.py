"""Scaling of :func:`valvectl.sim.simulate_ensemble`: run time against the number of runs,
the number of U0 values and the number of worker threads (rk4 + OU, default dt).

Each time is the best of ``repeats`` warm calls. The exponent is the least-squares slope
of log(seconds) against log(size) (1 = linear).
"""

from __future__ import annotations

import math
import time

import numpy as np


def _best(fn, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def slope(x, y) -> float:
    """Least-squares slope of log y against log x."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(lx, ly, 1)[0])


def run(*, quick: bool = False, repeats: int | None = None) -> dict:
    import numba

    from valvectl.sim import Noise, Params, simulate_ensemble

    p, nz, tmax = Params(), Noise(), 40 * math.pi
    repeats = repeats or (2 if quick else 3)
    simulate_ensemble(np.array([0.3]), 8, p, nz, t_max=tmax)  # warm
    n_list = [1000, 2000, 4000, 8000] if quick else [1000, 2000, 4000, 8000, 16000, 32000]
    # a single U0 so that the runs differ only in number (same waiting-time law)
    t_n = [
        _best(lambda n=n: simulate_ensemble(np.array([0.3]), n, p, nz, t_max=tmax), repeats)
        for n in n_list
    ]
    k_list = [1, 2, 4, 8] if quick else [1, 2, 4, 8, 16]
    n_k = 1000 if quick else 4000
    # U0 values all on the same law (repeated 0.3): isolates the cost of more U0 values
    # from the dependence of the waiting time on U0
    t_k = [
        _best(lambda k=k: simulate_ensemble(np.full(k, 0.3), n_k, p, nz, t_max=tmax), repeats)
        for k in k_list
    ]
    # and a realistic sweep (different U0): steps per run change with U0
    sweep = np.linspace(0.28, 0.34, 8 if quick else 16)
    w_list = [1, 2] if numba.config.NUMBA_NUM_THREADS >= 2 else [1]
    u_w = np.array([0.28, 0.29, 0.3, 0.31])
    n_w = 2000 if quick else 8000
    t_w = []
    steps_w = 0
    for w in w_list:
        t_w.append(
            _best(lambda w=w: simulate_ensemble(u_w, n_w, p, nz, t_max=tmax, workers=w), repeats)
        )
    _, st = simulate_ensemble(u_w, n_w, p, nz, t_max=tmax, return_steps=True)
    steps_w = int(st.sum())
    t_sweep = _best(lambda: simulate_ensemble(sweep, n_k, p, nz, t_max=tmax), repeats)
    out = {
        "n_runs": {"n": n_list, "seconds": t_n, "exponent": slope(n_list, t_n), "u0": 0.3},
        "n_u0": {
            "k": k_list,
            "seconds": t_k,
            "exponent": slope(k_list, t_k),
            "n_runs": n_k,
            "u0": 0.3,
        },
        "sweep": {"u0": sweep.tolist(), "n_runs": n_k, "seconds": t_sweep},
        "workers": {
            "workers": w_list,
            "seconds": t_w,
            "n_runs": n_w,
            "u0": u_w.tolist(),
            "useful_steps": steps_w,
            "speedup": [t_w[0] / t for t in t_w],
            "cores": numba.config.NUMBA_NUM_THREADS,
        },
    }
    return out
