"""Simulator benchmarks: throughput vs a NumPy ensemble, cold/warm start, end to end.

(Work-precision lives in :mod:`valvectl.bench.work_precision`, ``valvectl bench``.)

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

WORKLOAD = {
    "u0": [0.28, 0.29, 0.3, 0.31],
    "n_runs": 5000,
    "t_max": 40 * math.pi,
    "dt": 0.05,
    "sigma": 0.1,
    "tau_c": 1.33,
}


def throughput(
    n_runs: int = 5000,
    u0=(0.28, 0.29, 0.3, 0.31),
    dt: float = 0.05,
    repeats: int = 3,
    numpy_runs: int | None = None,
) -> dict:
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
    scalar_chunk(
        0.3,
        0,
        0,
        4,
        0,
        1,
        2,
        0.1,
        1.33,
        0.0,
        16.0,
        1.33,
        p.abar,
        p.zeta,
        p.lam,
        dt,
        n_steps,
        tmax,
        1.0,
    )
    sbest = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for iu, u in enumerate(u0):
            scalar_chunk(
                float(u),
                iu,
                0,
                n_runs,
                0,
                1,
                2,
                0.1,
                1.33,
                0.0,
                16.0,
                1.33,
                p.abar,
                p.zeta,
                p.lam,
                dt,
                n_steps,
                tmax,
                1.0,
            )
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
    return {
        "threads": numba.get_num_threads(),
        "n_runs": n_runs,
        "u0": u0.tolist(),
        "dt": dt,
        "useful_steps": steps,
        "kernel_seconds": best,
        "kernel_steps_per_s": kern,
        "scalar_kernel_seconds": sbest,
        "scalar_kernel_steps_per_s": steps / sbest,
        "numpy_runs": nr,
        "numpy_seconds": tn,
        "numpy_steps_per_s": nump,
        "ratio_vs_numpy": kern / nump,
        "ratio_lanes_vs_scalar": sbest / best,
        "one_thread_cpu_seconds": cpu1,
        "one_thread_steps_per_cpu_s": steps / cpu1,
        "loadavg_1min": os.getloadavg()[0],
    }


#: end-to-end workloads: a sweep across the threshold, and the paper's Fig. S ensemble
#: (11 distances d, U0 = U0* (1 + d), 5000 runs each, the waits scene's distances)
E2E_WORKLOADS = {
    "sweep": "0.27,0.28,0.29,0.3,0.31,0.32,0.33,0.34",
    "paper_figS": ",".join(
        f"{0.2935993495953 * (1 + d):.6f}"
        for d in (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.8, 1.5)
    ),
}


def end_to_end(n_runs: int = 5000, u0: str = E2E_WORKLOADS["sweep"], *, repeats: int = 3) -> dict:
    """Whole-process ``valvectl simulate`` wall time (warm cache, best of ``repeats``)
    vs the NumPy ensemble in a fresh process (once: it is the slow side, and other
    jobs only ever slow it down, which favours the baseline), same workload."""
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "s.h5")
        cmd = [
            sys.executable,
            "-m",
            "valvectl.cli.app",
            "--quiet",
            "simulate",
            "--u0",
            u0,
            "--n-runs",
            str(n_runs),
            "--out",
            out,
        ]
        subprocess.run(cmd, check=True, capture_output=True)  # warm the cache
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            times.append(time.perf_counter() - t0)
    t_cli = min(times)
    code = (
        "import math; from valvectl.bench.baselines import numpy_ensemble\n"
        f"for u in [{u0}]: numpy_ensemble(u, {n_runs})\n"
    )
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
    t_np = time.perf_counter() - t0
    return {
        "u0": [float(v) for v in u0.split(",")],
        "n_runs": n_runs,
        "cli_seconds": t_cli,
        "cli_seconds_all": times,
        "numpy_process_seconds": t_np,
        "ratio": t_np / t_cli,
        "loadavg_1min": os.getloadavg()[0],
    }


#: issue 17's end-to-end comparison workload: 4 U0 x 20,000 runs, rk4 + OU, dt 0.05
SF_WORKLOAD = {"u0": "0.28,0.29,0.3,0.31", "n_runs": 20000}


def straightforward_e2e(
    n_runs: int = SF_WORKLOAD["n_runs"], u0: str = SF_WORKLOAD["u0"], *, repeats: int = 3
) -> dict:
    """Whole-process ``valvectl simulate`` against a whole process running the
    independent straightforward numba kernel (:mod:`valvectl.bench.straightforward`,
    imports numpy + numba, loads its cached kernel, runs, saves the waits with
    ``np.save``) on the same workload, both warm (one untimed run each first), timed
    alternately in the same run (best of ``repeats`` each); then both in-process (the
    computation alone, after a warm-up call, best of ``repeats``)."""
    from valvectl.bench import straightforward as sf
    from valvectl.sim import Noise, Params, simulate_ensemble

    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as d:
        sim_cmd = [
            sys.executable, "-m", "valvectl.cli.app", "--quiet", "simulate", "--u0", u0,
            "--n-runs", str(n_runs), "--out", os.path.join(d, "s.h5"),
        ]  # fmt: skip
        sf_cmd = [
            sys.executable, "-m", "valvectl.bench.straightforward", u0, str(n_runs),
            os.path.join(d, "w.npy"),
        ]  # fmt: skip
        for cmd in (sim_cmd, sf_cmd):  # warm both caches
            subprocess.run(cmd, check=True, capture_output=True)
        import resource

        def cpu() -> float:
            ru = resource.getrusage(resource.RUSAGE_CHILDREN)
            return ru.ru_utime + ru.ru_stime

        t_sim, t_sf, c_sim, c_sf = [], [], [], []
        for _ in range(repeats):
            for cmd, acc, cacc in ((sim_cmd, t_sim, c_sim), (sf_cmd, t_sf, c_sf)):
                t0, c0 = time.perf_counter(), cpu()
                subprocess.run(cmd, check=True, capture_output=True)
                acc.append(time.perf_counter() - t0)
                cacc.append(cpu() - c0)
        loads.append(os.getloadavg()[0])
    u = np.array([float(v) for v in u0.split(",")])
    p, nz, tmax = Params(), Noise(), 40 * math.pi
    simulate_ensemble(u[:1], 8, p, nz, t_max=tmax)
    sf.run(u[:1], 8)
    ip_sim, ip_sf, steps_sim, steps_sf = math.inf, math.inf, 0, 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        _, st = simulate_ensemble(u, n_runs, p, nz, t_max=tmax, return_steps=True)
        ip_sim = min(ip_sim, time.perf_counter() - t0)
        steps_sim = int(st.sum())
        t0 = time.perf_counter()
        _, st = sf.run(u, n_runs)
        ip_sf = min(ip_sf, time.perf_counter() - t0)
        steps_sf = int(st.sum())
    loads.append(os.getloadavg()[0])
    return {
        "u0": u.tolist(),
        "n_runs": n_runs,
        "cli_seconds": min(t_sim),
        "cli_seconds_all": t_sim,
        "straightforward_process_seconds": min(t_sf),
        "straightforward_process_seconds_all": t_sf,
        "ratio": min(t_sf) / min(t_sim),
        # CPU time (user + sys) of the processes: less inflated by other load than wall
        "cli_cpu_seconds": min(c_sim),
        "straightforward_process_cpu_seconds": min(c_sf),
        "cpu_ratio": min(c_sf) / min(c_sim),
        "in_process_seconds": ip_sim,
        "in_process_straightforward_seconds": ip_sf,
        "in_process_ratio": ip_sf / ip_sim,
        "useful_steps": steps_sim,
        "useful_steps_straightforward": steps_sf,
        "in_process_steps_per_s": steps_sim / ip_sim,
        "in_process_straightforward_steps_per_s": steps_sf / ip_sf,
        "loadavg_1min": loads,
    }


def cold_warm() -> dict:
    """Process wall time of a tiny ``simulate`` with an empty numba cache (cold: compiles)
    and again (warm: loads the cache), plus the import+cache-load part alone."""
    res = {}
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(d, "cache"))
        out = os.path.join(d, "s.h5")
        cmd = [
            sys.executable,
            "-m",
            "valvectl.cli.app",
            "--quiet",
            "simulate",
            "--u0",
            "0.3",
            "--n-runs",
            "10",
            "--out",
            out,
        ]
        for label in ("cold", "warm", "warm2"):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True, env=env)
            res[f"{label}_seconds"] = time.perf_counter() - t0
        probe = (
            "import time; t=time.perf_counter(); import numpy as np; "
            "from valvectl.sim import simulate_ensemble, Params, Noise; "
            "simulate_ensemble(np.array([0.3]), 1, Params(), Noise(), t_max=1.0); "
            "print(time.perf_counter()-t)"
        )
        r = subprocess.run(
            [sys.executable, "-c", probe], check=True, capture_output=True, env=env, text=True
        )
        res["warm_import_to_first_result_seconds"] = float(r.stdout.strip())
        res.update(first_step(env))
    return res


_FIRST_STEP_PROBE = """
import sys, time
t_spawn = float(sys.argv[1])
import valvectl.sim.ensemble as E
orig, seen = E.run_chunk, []
def run_chunk(job, chunk):
    if not seen:
        seen.append(time.time())
    r = orig(job, chunk)
    if len(seen) == 1:
        seen.append(time.time())
    return r
E.run_chunk = run_chunk
sys.argv = ["valvectl", "--quiet", "simulate", "--u0", "0.3", "--n-runs", "10", "--out",
            sys.argv[2]]
from valvectl.cli.app import main
try:
    main()
except SystemExit as e:
    if e.code:
        raise
print(seen[0] - t_spawn, seen[1] - t_spawn)
"""


def first_step(env: dict | None = None, repeats: int = 3) -> dict:
    """Wall time from spawning a warm ``valvectl simulate --u0 0.3 --n-runs 10`` to the
    start and the end of its first chunk (wall clock of the parent at the spawn against
    the child's at the kernel call; the first chunk's 10 runs take ~1 ms), best of
    ``repeats``: when "the first step" happens. Importing ``valvectl.sim.ensemble``
    before the CLI (to wrap ``run_chunk``) moves no work: the command imports it anyway."""
    starts, ends = [], []
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "s.h5")
        for _ in range(repeats + 1):  # (the first run warms the cache)
            t = time.time()
            r = subprocess.run(
                [sys.executable, "-c", _FIRST_STEP_PROBE, repr(t), out],
                check=True,
                capture_output=True,
                text=True,
                env=env,
            )
            a, b = (float(v) for v in r.stdout.split())
            starts.append(a)
            ends.append(b)
    return {
        "warm_spawn_to_first_chunk_seconds": min(starts[1:]),
        "warm_spawn_to_first_chunk_done_seconds": min(ends[1:]),
    }


def main(argv=None) -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--only", default="throughput,end_to_end,straightforward,cold_warm")
    a = ap.parse_args(argv)
    only = a.only.split(",")
    res = {}
    if "throughput" in only:
        res["throughput"] = throughput(n_runs=1000 if a.quick else 5000)
        print(json.dumps(res["throughput"], indent=1), flush=True)
    if "end_to_end" in only:
        res["end_to_end"] = end_to_end(n_runs=1000 if a.quick else 5000)
        print(json.dumps(res["end_to_end"], indent=1), flush=True)
    if "straightforward" in only:
        res["straightforward"] = straightforward_e2e(n_runs=5000 if a.quick else 20000)
        print(json.dumps(res["straightforward"], indent=1), flush=True)
    if "cold_warm" in only:
        res["cold_warm"] = cold_warm()
        print(json.dumps(res["cold_warm"], indent=1), flush=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
