"""Simulator benchmarks: throughput vs a NumPy ensemble, cold/warm start, work-precision.

Run ``python -m valvectl.bench.sim [--quick] [--json OUT.json]``; results go to
docs/bench-sim.md (by hand). Benchmarks are not tests: no assertions on timings here.

Throughput unit: *useful trajectory-steps per second* = sum over runs of the steps each
run needed until it diverged (or reached t_max), divided by wall time.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

WORKLOAD = {"u0": [0.28, 0.29, 0.3, 0.31], "n_runs": 5000, "t_max": 40 * math.pi,
            "dt": 0.05, "sigma": 0.1, "tau_c": 1.33}


def throughput(n_runs: int = 5000, u0=(0.28, 0.29, 0.3, 0.31), dt: float = 0.05,
               repeats: int = 3, numpy_runs: int | None = None) -> dict:
    """Useful trajectory-steps/s of ``simulate_ensemble`` (rk4 + OU), of the
    one-trajectory-per-thread kernel, and of the NumPy baseline, on the same workload."""
    import numba

    from valvectl.bench.baselines import numpy_ensemble
    from valvectl.sim import Noise, Params, simulate_ensemble
    from valvectl.sim.ensemble import numba_threads
    from valvectl.sim.kernel import run_chunk as scalar_chunk

    p, nz, tmax = Params(), Noise(), 40 * math.pi
    u0 = np.asarray(u0, dtype=float)
    simulate_ensemble(u0[:1], 8, p, nz, t_max=tmax, dt=dt)  # compile / load cache
    best, steps = np.inf, 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        tw, st = simulate_ensemble(u0, n_runs, p, nz, t_max=tmax, dt=dt, return_steps=True)
        best = min(best, time.perf_counter() - t0)
        steps = int(st.sum())
    # one thread, CPU time: the per-core rate, robust to other load on the machine
    cpu1 = np.inf
    with numba_threads(1):
        for _ in range(repeats):
            c0 = time.process_time()
            simulate_ensemble(u0, n_runs, p, nz, t_max=tmax, dt=dt)
            cpu1 = min(cpu1, time.process_time() - c0)
    n_steps = int(math.ceil(tmax / dt - 1e-9))
    scalar_chunk(0.3, 0, 0, 4, 0, 1, 2, 0.1, 1.33, 0.0, 16.0, 1.33, p.abar, p.zeta, p.lam,
                 dt, n_steps, tmax, 1.0)
    sbest = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for iu, u in enumerate(u0):
            scalar_chunk(float(u), iu, 0, n_runs, 0, 1, 2, 0.1, 1.33, 0.0, 16.0, 1.33,
                         p.abar, p.zeta, p.lam, dt, n_steps, tmax, 1.0)
        sbest = min(sbest, time.perf_counter() - t0)
    nr = numpy_runs or n_runs
    t0 = time.perf_counter()
    nsteps = 0
    for u in u0:
        _, s = numpy_ensemble(float(u), nr, dt=dt, t_max=tmax)
        nsteps += s
    tn = time.perf_counter() - t0
    kern = steps / best
    nump = nsteps / tn
    return {"threads": numba.get_num_threads(), "n_runs": n_runs, "u0": u0.tolist(),
            "dt": dt, "useful_steps": steps, "kernel_seconds": best,
            "kernel_steps_per_s": kern, "scalar_kernel_seconds": sbest,
            "scalar_kernel_steps_per_s": steps / sbest,
            "numpy_runs": nr, "numpy_seconds": tn, "numpy_steps_per_s": nump,
            "ratio_vs_numpy": kern / nump, "ratio_lanes_vs_scalar": sbest / best,
            "one_thread_cpu_seconds": cpu1, "one_thread_steps_per_cpu_s": steps / cpu1,
            "loadavg_1min": os.getloadavg()[0]}


def end_to_end(n_runs: int = 5000, u0: str = "0.27,0.28,0.29,0.3,0.31,0.32,0.33,0.34") -> dict:
    """Whole-process ``valvectl simulate`` wall time (warm cache) vs the NumPy ensemble
    in a fresh process, same workload."""
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "s.h5")
        cmd = [sys.executable, "-m", "valvectl.cli.app", "--quiet", "simulate", "--u0", u0,
               "--n-runs", str(n_runs), "--out", out]
        subprocess.run(cmd, check=True, capture_output=True)  # warm the cache
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        t_cli = time.perf_counter() - t0
    code = ("import math; from valvectl.bench.baselines import numpy_ensemble\n"
            f"for u in [{u0}]: numpy_ensemble(u, {n_runs})\n")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
    t_np = time.perf_counter() - t0
    return {"cli_seconds": t_cli, "numpy_process_seconds": t_np, "ratio": t_np / t_cli}


def cold_warm() -> dict:
    """Process wall time of a tiny ``simulate`` with an empty numba cache (cold: compiles)
    and again (warm: loads the cache), plus the import+cache-load part alone."""
    res = {}
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(d, "cache"))
        out = os.path.join(d, "s.h5")
        cmd = [sys.executable, "-m", "valvectl.cli.app", "--quiet", "simulate", "--u0",
               "0.3", "--n-runs", "10", "--out", out]
        for label in ("cold", "warm", "warm2"):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True, env=env)
            res[f"{label}_seconds"] = time.perf_counter() - t0
        probe = ("import time; t=time.perf_counter(); import numpy as np; "
                 "from valvectl.sim import simulate_ensemble, Params, Noise; "
                 "simulate_ensemble(np.array([0.3]), 1, Params(), Noise(), t_max=1.0); "
                 "print(time.perf_counter()-t)")
        r = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True,
                           env=env, text=True)
        res["warm_import_to_first_result_seconds"] = float(r.stdout.strip())
    return res


def work_precision(n_paths: int = 4000, u0=(0.285, 0.29, 0.3, 0.31), dt_ref: float = 0.00625,
                   dts=(0.2, 0.1, 0.05, 0.025, 0.0125), methods=("rk4", "heun", "euler"),
                   timing_runs: int = 2000, sigma: float = 0.1) -> list[dict]:
    """Error of waiting-time statistics against rk4 at ``dt_ref`` on the *same* OU paths
    (generated on the finest grid and subsampled: exact, OU is Markov), against the
    seconds ``simulate_ensemble`` needs for ``len(u0) x timing_runs`` runs at that dt.

    Error measures per (method, dt), maximised over U0:
    ``error`` = |median t_wait - reference| / reference median (the statistic the
    Frechet fit's mode follows); ``frac_err`` = |fraction diverged - reference|;
    ``mean_abs_path_err`` = mean over runs of |t_wait - t_wait_ref| (pathwise, censored
    pairs skipped); ``ks`` = sup |F_dt - F_ref| of the empirical distributions (censored
    runs at +inf); ``q10_err``, ``q90_err`` = relative error of those quantiles;
    ``ks_mc`` = 0.87/sqrt(5000), the typical KS distance of a 5000-run sample from its
    law (sampling noise of the paper's ensembles); ``mc_se_median`` = Monte Carlo s.e.
    of the median of 5000 runs (below it a bias is invisible in the paper's ensembles).
    """
    from valvectl.sim import Noise, Params, simulate_ensemble
    from valvectl.sim.kernel import METHOD_CODE, coupled_waits
    from valvectl.sim.stepcheck import max_dt

    p, tmax = Params(), 40 * math.pi
    pairs = [(m, dt) for m in methods for dt in dts
             if dt <= max_dt(m, p, max(u0) * (1 + 3 * sigma), 1.0)]
    h_fine = dt_ref / 2  # rk4 reference needs half steps
    n_fine = int(math.ceil(tmax / h_fine))
    meth = np.array([METHOD_CODE["rk4"]] + [METHOD_CODE[m] for m, _ in pairs])
    dtv = np.array([dt_ref] + [dt for _, dt in pairs])
    strides = np.array([1] + [int(round(dt / (2 if m == "rk4" else 1) / h_fine))
                              for m, dt in pairs])
    stats = {pr: {"error": 0.0, "frac_err": 0.0, "mean_abs_path_err": 0.0, "ks": 0.0,
                  "q10_err": 0.0, "q90_err": 0.0} for pr in pairs}
    mc = 0.0
    for iu, u in enumerate(u0):
        tw = coupled_waits(float(u), 0, iu, n_paths, sigma * u, 1.33, h_fine, n_fine, meth,
                           strides, dtv, p.abar, p.zeta, p.lam, tmax, 1.0)
        ref = tw[:, 0]
        med_ref = np.median(ref)
        fin = np.isfinite(ref)
        # s.e. of a median of 5000 runs: sqrt(q(1-q)/n) / density, density from the IQR
        q1, q3 = np.percentile(ref, [25, 75], method="inverted_cdf")
        dens = 0.5 / max(q3 - q1, 1e-12)
        if np.isfinite(med_ref) and np.isfinite(q3):
            mc = max(mc, math.sqrt(0.25 / 5000) / dens / med_ref)
        for j, pr in enumerate(pairs, start=1):
            t = tw[:, j]
            both = fin & np.isfinite(t)
            s = stats[pr]
            med = np.median(t)
            if np.isfinite(med_ref) and np.isfinite(med):
                s["error"] = max(s["error"], abs(med - med_ref) / med_ref)
            s["frac_err"] = max(s["frac_err"], abs(np.isfinite(t).mean() - fin.mean()))
            s["mean_abs_path_err"] = max(s["mean_abs_path_err"],
                                         float(np.mean(np.abs(t[both] - ref[both]))))
            s["ks"] = max(s["ks"], _ks(t, ref))
            for q in (10, 90):
                a = np.percentile(t, q, method="inverted_cdf")
                b = np.percentile(ref, q, method="inverted_cdf")
                if np.isfinite(b) and np.isfinite(a):
                    s[f"q{q}_err"] = max(s[f"q{q}_err"], abs(a - b) / b)
    runs = []
    ua = np.asarray(u0, dtype=float)
    for m, dt in pairs:
        nz = Noise(sigma=sigma)
        simulate_ensemble(ua, 4, p, nz, t_max=tmax, dt=dt, method=m)
        t0 = time.perf_counter()
        simulate_ensemble(ua, timing_runs, p, nz, t_max=tmax, dt=dt, method=m)
        sec = time.perf_counter() - t0
        runs.append({"method": m, "dt": dt, "seconds": sec, **stats[(m, dt)],
                     "mc_se_median": mc, "ks_mc": 0.8687 / math.sqrt(5000),
                     "n_paths": n_paths, "dt_ref": dt_ref, "sigma": sigma,
                     "default": (m == "rk4" and dt == 0.05)})
    return runs


def _ks(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sample KS statistic (inf allowed: censored runs sit at +inf)."""
    grid = np.sort(np.concatenate([a[np.isfinite(a)], b[np.isfinite(b)]]))
    if grid.size == 0:
        return 0.0
    fa = np.searchsorted(np.sort(a), grid, side="right") / a.size
    fb = np.searchsorted(np.sort(b), grid, side="right") / b.size
    return float(np.max(np.abs(fa - fb)))


def main(argv=None) -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--only", default="throughput,end_to_end,cold_warm,work_precision")
    a = ap.parse_args(argv)
    only = a.only.split(",")
    res = {}
    if "throughput" in only:
        res["throughput"] = throughput(n_runs=1000 if a.quick else 5000)
        print(json.dumps(res["throughput"], indent=1), flush=True)
    if "end_to_end" in only:
        res["end_to_end"] = end_to_end(n_runs=1000 if a.quick else 5000)
        print(json.dumps(res["end_to_end"], indent=1), flush=True)
    if "cold_warm" in only:
        res["cold_warm"] = cold_warm()
        print(json.dumps(res["cold_warm"], indent=1), flush=True)
    if "work_precision" in only:
        res["work_precision"] = work_precision(n_paths=500 if a.quick else 4000)
        for r in res["work_precision"]:
            print(json.dumps(r), flush=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
