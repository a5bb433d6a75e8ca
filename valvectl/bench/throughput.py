"""Throughput of the simulator against the alternatives, in the same run, same workload.

Unit: *useful trajectory-steps per second*: the sum over runs of the steps each run
needed (until it diverged, or all ``t_max / dt`` steps when censored), divided by wall
time. Work that an implementation does after a run diverged is not useful and is not
counted (the NumPy baseline's masked lanes, for example).

Contenders (rk4 + OU, default dt, the paper's parameters):

- ``simulate_ensemble``: the production kernel (numba, lane-interleaved, all threads);
- ``numba one-trajectory kernel``: :func:`valvectl.sim.kernel.run_chunk` (one loop per
  trajectory, ``prange``; our streams and ziggurat, no lanes);
- ``straightforward numba kernel``: :func:`valvectl.bench.straightforward.waits`, an
  independent plain ``prange``-over-trajectories rk4 + OU kernel with numba's
  ``np.random`` normals (what a competent scientist writes without tuning);
- ``numpy``: :func:`valvectl.bench.baselines.numpy_ensemble` (all runs of a U0 advance
  together, one array operation per term);
- ``pure Python``: :func:`valvectl.sim.reference.waiting_time` (the plain-Python twin) on
  a few trajectories;
- ``solve_ivp``: :func:`scipy.integrate.solve_ivp` (RK45, rtol 1e-6, a terminal event at
  ``x = x_div``) per trajectory, the OU path pre-drawn on the rk4 sub-grid and
  interpolated linearly; its "steps" are counted as ``t_wait / dt`` (the same useful work
  in units of the default step), not its own adaptive steps.

The *ceiling* is the flop bound of this CPU (see :func:`ceiling`).
"""

from __future__ import annotations

import math
import os
import platform
import time

import numpy as np

#: floating-point operations of one rk4 + OU step as the kernel writes it (no FMA
#: contraction, no fastmath): accel = 12 (u - 2z, *y, x*x, *1/lam, +, u*u, 1 -, *x, -,
#: u*u, *abar, +) x 4 stages = 48; stage states 3 x 2 x (mul, add) = 12; the combination
#: 2 x (3 add, 2 mul, 1 mul by h/6, 1 add) = 14; the exact OU update 2 x (mul, mul, add)
#: + 3 adds of U0 = 9; the divergence check 1.  Total 84.
FLOPS_PER_RK4_STEP = 84
#: the other vector operations of the two ziggurat normals per step: one SplitMix64 word
#: (Weyl add, 3 x (shift, xor), 2 x mul = 9) and per normal (select the half, shift,
#: convert, + 1/2, x 2**-22, x 2, - 1, layer mask, abs, compare, u x X[i] = 11): 31. They
#: issue on the same vector ports as the flops.
INT_OPS_PER_RK4_STEP = 31
#: table gathers per step (X[i] and ratio[i] for each of the two normals): each element
#: of a gather is one load, on the load ports, not the vector ALU ports
GATHER_LOADS_PER_RK4_STEP = 4


def cpu_info() -> dict:
    """Model, logical cores, clock (GHz) and SIMD width from /proc/cpuinfo / lscpu."""
    info = {
        "model": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "ghz": float("nan"),
        "flags": "",
    }
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                k, _, v = line.partition(":")
                k = k.strip()
                if k == "model name":
                    info["model"] = v.strip()
                elif k == "cpu MHz" and not math.isfinite(info["ghz"]):
                    info["ghz"] = float(v) / 1000.0
                elif k == "flags" and not info["flags"]:
                    info["flags"] = v.strip()
    except OSError:
        pass
    flags = set(info.pop("flags").split())
    info["simd"] = "avx512f" if "avx512f" in flags else "avx2" if "avx2" in flags else "sse2"
    info["fma"] = "fma" in flags
    return info


def ceiling(cpu: dict | None = None, *, threads: int | None = None) -> dict:
    """Upper bound of rk4 + OU trajectory-steps/s on this CPU (an estimate, see below).

    Assumptions (written into the result): every operation is a double-precision vector
    instruction at full SIMD width (8 lanes AVX-512: the kernels are compiled with
    512-bit vectors, valvectl._numba_cache; 4 AVX2, 2 SSE2), two vector ALU ports per
    core (Sapphire Rapids-class server cores have two 512-bit FMA units), one instruction
    per port per cycle, no FMA contraction although the CPU has FMA (the kernel keeps
    mul and add separate so that results are bit-identical to the Python twin and across
    machines with and without FMA), the nominal clock of /proc/cpuinfo on every core
    (a KVM guest does not show its turbo clock: the noise-free step reaches ~14 vector
    ops per nominal cycle, close to the 16 of this bound, so the real clock is at least
    nominal), no memory stalls (the state is a few registers per lane), the ziggurat's
    table gathers (4 loads per step) on 2 load ports in parallel with the arithmetic.
    The bound is ``cores x GHz x lanes x 2 / (flops + int ops per step)``; a flop-only
    bound (as if the normals were free) is given too.
    """
    cpu = cpu or cpu_info()
    lanes = {"avx512f": 8, "avx2": 4, "sse2": 2}[cpu["simd"]]
    cores = threads or cpu["cores"]
    ops_per_s = cores * cpu["ghz"] * 1e9 * lanes * 2
    loads_per_s = cores * cpu["ghz"] * 1e9 * 2
    alu = ops_per_s / (FLOPS_PER_RK4_STEP + INT_OPS_PER_RK4_STEP)
    return {
        "steps_per_s": min(alu, loads_per_s / GATHER_LOADS_PER_RK4_STEP),
        "steps_per_s_flops_only": ops_per_s / FLOPS_PER_RK4_STEP,
        "flops_per_step": FLOPS_PER_RK4_STEP,
        "int_ops_per_step": INT_OPS_PER_RK4_STEP,
        "gather_loads_per_step": GATHER_LOADS_PER_RK4_STEP,
        "cores": cores,
        "ghz": cpu["ghz"],
        "simd_lanes_f64": lanes,
        "vector_ports": 2,
        "fma_in_cpu": cpu.get("fma", False),
        "assumptions": (
            "all ops double-precision SIMD at full width "
            f"({lanes} lanes, {cpu['simd']}; the kernels are built for 512-bit vectors), "
            "2 vector ALU ports/core, 1 op per port per cycle, "
            f"FMA {'present in the CPU but ' if cpu.get('fma') else ''}not used (no "
            "contraction: bit-identical to the Python twin and across machines), "
            f"{cpu['ghz']:.2f} GHz (nominal, /proc/cpuinfo) on {cores} cores, "
            "no memory stalls, the 4 table-gather loads per step on 2 load ports "
            "(not the bottleneck)"
        ),
    }


def _ou_grid(rng, n: int, sd: float, tau_c: float, h: float) -> np.ndarray:
    a = math.exp(-h / tau_c)
    b = sd * math.sqrt(-math.expm1(-2 * h / tau_c))
    z = rng.standard_normal(n + 1)
    xi = np.empty(n + 1)
    xi[0] = sd * z[0]
    for k in range(n):
        xi[k + 1] = a * xi[k] + b * z[k + 1]
    return xi


def solve_ivp_waits(
    u0: float,
    n_runs: int,
    *,
    dt: float,
    t_max: float,
    sigma: float,
    tau_c: float,
    seed: int = 0,
    rtol: float = 1e-6,
) -> tuple[np.ndarray, int]:
    """Waiting times of ``n_runs`` OU-driven runs with ``solve_ivp`` (RK45), one per call.

    Returns ``(t_wait, useful_steps)`` with ``useful_steps = sum(ceil(t_wait / dt))``.
    """
    from scipy.integrate import solve_ivp

    from valvectl.sim import Params

    p = Params()
    tz, il, ab = 2 * p.zeta, 1 / p.lam, p.abar
    rng = np.random.default_rng(seed)
    h = dt / 2
    n = int(math.ceil(t_max / h)) + 1
    out = np.empty(n_runs)
    steps = 0
    for r in range(n_runs):
        xi = _ou_grid(rng, n, sigma * u0, tau_c, h)

        def f(t, s, xi=xi):
            k = min(int(t / h), n - 1)
            w = t / h - k
            u = u0 + (1 - w) * xi[k] + w * xi[k + 1]
            x, y = s
            return (y, (u - tz) * y + x * x * il - (1 - u * u) * x + u * u * ab)

        def hit(t, s):
            return s[0] - 1.0

        hit.terminal = True
        hit.direction = 1
        sol = solve_ivp(
            f,
            (0.0, t_max),
            (0.0, 0.0),
            method="RK45",
            rtol=rtol,
            atol=1e-9,
            events=hit,
            max_step=0.5,
        )
        t = float(sol.t_events[0][0]) if sol.t_events[0].size else math.inf
        out[r] = t
        steps += int(math.ceil(min(t, t_max) / dt - 1e-9))
    return out, steps


def python_waits(
    u0s, n_runs: int, *, dt: float, t_max: float, sigma: float, tau_c: float
) -> tuple[np.ndarray, int]:
    """The plain-Python twin on ``n_runs`` trajectories per U0."""
    from valvectl.sim import Noise, Params
    from valvectl.sim.reference import waiting_time

    p, nz = Params(), Noise("ou", sigma, tau_c)
    n_all = int(math.ceil(t_max / dt - 1e-9))
    out, steps = [], 0
    for iu, u in enumerate(u0s):
        for r in range(n_runs):
            t = waiting_time(float(u), iu, r, p, nz, t_max=t_max, dt=dt)
            out.append(t)
            steps += n_all if not math.isfinite(t) else int(math.ceil(t / dt - 1e-9))
    return np.array(out), steps


def run(
    *,
    quick: bool = False,
    u0=(0.28, 0.29, 0.3, 0.31),
    dt: float | None = None,
    sigma: float = 0.1,
    tau_c: float = 1.33,
    repeats: int | None = None,
) -> dict:
    """Measure every contender; returns rows ``{name, runs, useful_steps, seconds,
    steps_per_s, ratio}`` (``ratio`` = simulate_ensemble's steps/s over this row's)."""
    import numba

    from valvectl.bench.baselines import numpy_ensemble
    from valvectl.sim import Noise, Params, simulate_ensemble
    from valvectl.sim.ensemble import DEFAULT_DT
    from valvectl.sim.kernel import run_chunk as scalar_chunk

    dt = DEFAULT_DT if dt is None else dt
    t_max = 40 * math.pi
    p, nz = Params(), Noise("ou", sigma, tau_c)
    u0 = np.asarray(u0, dtype=float)
    n_main = 2000 if quick else 10000
    n_np = 200 if quick else 2000
    n_py = 1 if quick else 10
    n_ivp = 1 if quick else 6
    ivp_u0 = u0[-2:] if quick else u0  # solve_ivp: ~1 s per run
    # best of 5 (full): on a shared machine a single pass can be 2x slow
    repeats = repeats or (2 if quick else 5)
    n_steps = int(math.ceil(t_max / dt - 1e-9))
    rows = []

    simulate_ensemble(u0[:1], 8, p, nz, t_max=t_max, dt=dt)  # load / compile
    best, steps = math.inf, 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        _, st = simulate_ensemble(u0, n_main, p, nz, t_max=t_max, dt=dt, return_steps=True)
        best = min(best, time.perf_counter() - t0)
        steps = int(st.sum())
    rows.append(
        {
            "name": "simulate_ensemble (numba, lanes, all threads)",
            "runs": u0.size * n_main,
            "useful_steps": steps,
            "seconds": best,
        }
    )

    if not quick:  # (its compilation alone would take ~8 s of a cold --quick run)
        args = (
            nz.code,
            2,
            sigma,
            tau_c,
            0.0,
            16.0,
            1.33,
            p.abar,
            p.zeta,
            p.lam,
            dt,
            n_steps,
            t_max,
            1.0,
        )
        scalar_chunk(0.3, 0, 0, 4, 0, *args)
        best, steps = math.inf, 0
        for _ in range(repeats):
            t0 = time.perf_counter()
            st = 0
            for iu, u in enumerate(u0):
                st += int(scalar_chunk(float(u), iu, 0, n_main, 0, *args)[1].sum())
            best = min(best, time.perf_counter() - t0)
            steps = st
        rows.append(
            {
                "name": "numba one-trajectory kernel (run_chunk, all threads)",
                "runs": u0.size * n_main,
                "useful_steps": steps,
                "seconds": best,
            }
        )

    from valvectl.bench import straightforward as sf

    sf.run(u0[:1], 8, sigma=sigma, tau_c=tau_c, dt=dt, t_max=t_max)  # load / compile
    best, steps = math.inf, 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        _, st = sf.run(u0, n_main, sigma=sigma, tau_c=tau_c, dt=dt, t_max=t_max)
        best = min(best, time.perf_counter() - t0)
        steps = int(st.sum())
    rows.append(
        {
            "name": "straightforward numba kernel (bench/straightforward.py, all threads)",
            "runs": u0.size * n_main,
            "useful_steps": steps,
            "seconds": best,
        }
    )

    t0 = time.perf_counter()
    st = 0
    for iu, u in enumerate(u0):
        st += numpy_ensemble(float(u), n_np, sigma=sigma, tau_c=tau_c, dt=dt, t_max=t_max, seed=iu)[
            1
        ]
    rows.append(
        {
            "name": "numpy vectorised ensemble (bench/baselines.py)",
            "runs": u0.size * n_np,
            "useful_steps": st,
            "seconds": time.perf_counter() - t0,
        }
    )

    t0 = time.perf_counter()
    _, st = python_waits(u0, n_py, dt=dt, t_max=t_max, sigma=sigma, tau_c=tau_c)
    rows.append(
        {
            "name": "pure Python loop (sim/reference.py twin)",
            "runs": u0.size * n_py,
            "useful_steps": st,
            "seconds": time.perf_counter() - t0,
        }
    )

    t0 = time.perf_counter()
    st = 0
    for iu, u in enumerate(ivp_u0):
        st += solve_ivp_waits(
            float(u), n_ivp, dt=dt, t_max=t_max, sigma=sigma, tau_c=tau_c, seed=iu
        )[1]
    rows.append(
        {
            "name": "scipy solve_ivp RK45 per trajectory (rtol 1e-6)",
            "runs": len(ivp_u0) * n_ivp,
            "useful_steps": st,
            "seconds": time.perf_counter() - t0,
        }
    )

    for r in rows:
        r["steps_per_s"] = r["useful_steps"] / r["seconds"]
    main = rows[0]["steps_per_s"]
    for r in rows:
        r["ratio"] = main / r["steps_per_s"]
    cpu = cpu_info()
    ceil = ceiling(cpu, threads=numba.get_num_threads())
    # the per-core rate on CPU time (robust to other jobs: a loaded machine stretches
    # wall time, not the CPU time a step needs), one thread, best of the repeats
    from valvectl.sim.ensemble import numba_threads

    cpu1 = math.inf
    with numba_threads(1):
        for _ in range(repeats):
            c0 = time.process_time()
            simulate_ensemble(u0, n_main, p, nz, t_max=t_max, dt=dt)
            cpu1 = min(cpu1, time.process_time() - c0)
    return {
        "rows": rows,
        "dt": dt,
        "u0": u0.tolist(),
        "sigma": sigma,
        "tau_c": tau_c,
        "t_max": t_max,
        "threads": numba.get_num_threads(),
        "cpu": cpu,
        "ceiling": ceil,
        "fraction_of_ceiling": main / ceil["steps_per_s"],
        "fraction_of_flop_ceiling": main / ceil["steps_per_s_flops_only"],
        "one_thread_cpu_seconds": cpu1,
        "one_thread_steps_per_cpu_s": rows[0]["useful_steps"] / cpu1,
        "loadavg": list(os.getloadavg()),
    }
