"""Benchmark of ``pulse-scan`` (issue 15): a 20 x 20 (A, Omega) map of the critical mean
flow (the issue's target: under 30 s on the 2-core machine). Wall time of the
application call (kernels compiled and cached beforehand), best of ``repeat``."""

from __future__ import annotations

import math
import os
import time

import numpy as np


def pulse_map(n_amp: int = 20, n_omega: int = 20, repeat: int = 2) -> dict:
    from valvectl.app.pulse import PulseScanConfig, pulse_scan

    amps = tuple(float(a) for a in np.linspace(0.02, 0.4, n_amp))
    omegas = tuple(float(w) for w in np.linspace(0.25, 4.0, n_omega))
    pulse_scan(PulseScanConfig(amp=amps[:1], omega=omegas[:1]))  # compile / load cache
    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        res = pulse_scan(PulseScanConfig(amp=amps, omega=omegas))
        best = min(best, time.perf_counter() - t)
    return {
        "points": n_amp * n_omega,
        "seconds": best,
        "dt": res.dt,
        "n_scan": res.config["n_scan"],
        "tol": res.config["tol"],
        "non_monotone": int(np.sum(~res.monotone)),
        "load": os.getloadavg()[0],
    }


def pulse_md(r: dict) -> str:
    return "\n".join(
        [
            "`valvectl pulse-scan --amp 0.02:0.4:20 --omega 0.25:4:20` (the app call; "
            f"rk4 dt = {r['dt']:g}, {r['n_scan']} scan points + bisection to tol "
            f"{r['tol']:g} per point; best of 2, cache warm).",
            "",
            "| points | seconds | seconds per point | non-monotone | load (1 min) |",
            "|---:|---:|---:|---:|---:|",
            f"| {r['points']} | {r['seconds']:.3g} | {r['seconds'] / r['points']:.3g} | "
            f"{r['non_monotone']} | {r['load']:.2f} |",
            "",
        ]
    )
