"""``BENCHMARKS.md``: every benchmark's tables in one Markdown page, with the machine, the
exact command and the date (pure text building; the CLI writes the file).

Sections of the other subsystems come from their own benchmark modules when they are
installed (``valvectl.bench.ingest``, ``video_decode``, ``video_analyze``; the
simulator's ``valvectl.bench.sim`` for cold/warm start and end-to-end time); an absent
module or a failed measurement gives "not measured" and the reason, never a crash.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import re
import subprocess


def machine() -> dict:
    """CPU (lscpu), cores, OS, Python and the numeric libraries' versions."""
    info: dict = {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cores": os.cpu_count(),
    }
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        for line in out.splitlines():
            k, _, v = line.partition(":")
            k, v = k.strip(), v.strip()
            if k in (
                "Model name",
                "CPU(s)",
                "Thread(s) per core",
                "Core(s) per socket",
                "L2 cache",
                "L3 cache",
                "Hypervisor vendor",
                "CPU max MHz",
            ):
                info[k] = v
    except (OSError, subprocess.SubprocessError):
        pass
    from valvectl.bench.throughput import cpu_info

    c = cpu_info()
    info.setdefault("Model name", c["model"])
    info["GHz"] = c["ghz"]
    info["simd"] = c["simd"]
    import numba
    import numpy
    import scipy

    info["versions"] = (
        f"numpy {numpy.__version__}, scipy {scipy.__version__}, numba {numba.__version__}"
    )
    return info


def now_utc() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")


def _g(v, fmt=".3g"):
    if v is None:
        return "-"
    try:
        return format(v, fmt)
    except (TypeError, ValueError):
        return str(v)


def _demote(md: str, levels: int = 2) -> str:
    """Push Markdown headings down ``levels`` levels (to embed another page)."""
    return re.sub(r"^(#+) ", lambda m: "#" * (len(m.group(1)) + levels) + " ", md, flags=re.M)


def section_work_precision(wp: dict, png: str | None) -> list[str]:
    from valvectl.bench.work_precision import verdict_text

    cfg, fl = wp["config"], wp["floors"]
    lines = [
        "## Work-precision (error against run time)",
        "",
        f"OU noise sigma = {cfg['sigma']:g}, tau_c = {cfg['tau_c']:g}, U0 = {cfg['u0']}, "
        f"t_max = {cfg['t_max']:.4g}, {cfg['n_paths']} coupled noise paths per U0, "
        f"reference rk4 at dt = {cfg['dt_ref']:g} on the same paths (OU drawn on the grid "
        f"{fl['h_fine']:g} with its exact transition and subsampled); run time = "
        f"`simulate_ensemble` for {len(cfg['u0'])} x {cfg['timing_runs']} runs (best of "
        f"{cfg['timing_repeats']}).",
        "",
        f"**Metric** (`work_precision.json`): {wp['metric']}",
        "",
        f"Monte Carlo floors for a {cfg['n_ensemble']}-run ensemble: KS "
        f"{fl['ks_floor']:.3g} (95 %, measured from two independent halves of the "
        f"reference: {fl['ks_floor_measured']:.3g}); relative mean "
        f"{fl['mean_floor']:.3g}. Reference divergence fraction per U0: "
        + ", ".join(f"{v:.3f}" for v in fl["fraction_diverged_ref"])
        + "; mean t_wait (censored at t_max): "
        + ", ".join(f"{v:.3g}" for v in fl["mean_t_wait_ref"])
        + ".",
        "",
        "| method | dt | KS (error) | rel. mean err | strong RMS x(t_s) | strong mean "
        "abs t_wait | seconds | useful steps/s | Pareto | within noise | default |",
        "|---|---:|---:|---:|---:|---:|---:|---:|:-:|:-:|:-:|",
    ]
    for r in wp["runs"]:
        lines.append(
            f"| {r['method']} | {r['dt']:g} | {r['error']:.3g} | {r['mean_rel_err']:.3g} | "
            f"{r['strong_x']:.3g} | {r['strong_t']:.3g} | {r['seconds']:.3g} | "
            f"{r['steps_per_s']:.3g} | {'yes' if r['pareto'] else ''} | "
            f"{'yes' if r['pareto_within_noise'] else ''} | "
            f"{'**default**' if r['default'] else ''} |"
        )
    if wp["refused"]:
        lines += [
            "",
            "Refused by the simulator's step check for this workload (not "
            "measured): " + ", ".join(f"{x['method']} dt={x['dt']:g}" for x in wp["refused"]) + ".",
        ]
    lines += ["", f"**Verdict.** {verdict_text(wp['verdict'])}", ""]
    if "auto" in wp:  # simulate --dt auto on this workload (valvectl/sim/autostep.py)
        from valvectl.bench.work_precision import auto_text

        lines += [auto_text(wp["auto"]), ""]
    lines += _default_note(wp)
    if "slopes" in wp:
        lines += [
            "Strong-error slopes (least squares of log RMS x against log dt; OU "
            "noise makes every scheme strong order 1): "
            + ", ".join(f"{m} {s:.2f}" for m, s in wp["slopes"].items())
            + ".",
            "",
        ]
    if png:
        lines += [f"![work-precision]({png})", ""]
    return lines


def _default_note(wp: dict) -> list[str]:
    """Why the default dt is what it is: the step check's limits here and at the corner."""
    from valvectl.sim import Params
    from valvectl.sim.ensemble import DEFAULT_DT, DEFAULT_METHOD
    from valvectl.sim.stepcheck import max_dt

    cfg = wp["config"]
    here = max_dt(DEFAULT_METHOD, Params(), max(cfg["u0"]) * (1 + 3 * cfg["sigma"]), cfg["x_div"])
    corner = max_dt(DEFAULT_METHOD, Params(), 3.0 * (1 + 3 * 1.0), cfg["x_div"])
    return [
        f"Context: the simulator's step check accepts {DEFAULT_METHOD} up to dt = "
        f"{here:.3g} for this workload but only up to {corner:.3g} at the contract's "
        f"corner (U0 = 3, sigma = 1); the default dt = {DEFAULT_DT:g} is accepted "
        "everywhere in that range. Where a larger dt is accepted and the table shows "
        "it below the floor, it would be as good for these statistics and cheaper.",
        "",
    ]


def section_throughput(tp: dict) -> list[str]:
    c = tp["ceiling"]
    lines = [
        "## Throughput (useful trajectory-steps per second)",
        "",
        f"rk4 + OU at dt = {tp['dt']:g}, U0 = {tp['u0']}, sigma = {tp['sigma']:g}, "
        f"tau_c = {tp['tau_c']:g}, t_max = {tp['t_max']:.4g}, {tp['threads']} threads. "
        "Useful steps = sum over runs of the steps until divergence (or all steps when "
        "censored); every contender runs the same model on the same workload in this "
        "run. solve_ivp's steps are counted as t_wait / dt (the same useful work).",
        "",
        "| implementation | runs | useful steps | seconds | steps/s | simulate_ensemble "
        "is x faster |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in tp["rows"]:
        lines.append(
            f"| {r['name']} | {r['runs']} | {r['useful_steps']:,} | "
            f"{r['seconds']:.3g} | {r['steps_per_s']:.3g} | {r['ratio']:.3g} |"
        )
    lines += [""]
    if "one_thread_steps_per_cpu_s" in tp:
        la = tp.get("loadavg") or [float("nan")]
        lines += [
            f"Per core: {tp['one_thread_steps_per_cpu_s']:.3g} useful steps per CPU-second "
            f"(`simulate_ensemble` on one thread, CPU time, best of the repeats: robust to "
            f"the other jobs on the machine, which stretch wall time; load average "
            f"{la[0]:.2f} at the end of the measurement). On {tp['threads']} idle cores "
            f"that is up to {tp['threads'] * tp['one_thread_steps_per_cpu_s']:.3g} steps/s.",
            "",
        ]
    lines += [
        f"**Ceiling.** {c['steps_per_s']:.3g} steps/s ({c['steps_per_s_flops_only']:.3g} "
        f"counting only the {c['flops_per_step']} flops of a step, as if the normals were "
        f"free; the two normals add {c['int_ops_per_step']} other vector ops and "
        f"{c.get('gather_loads_per_step', 4)} table gathers). Assumptions: "
        f"{c['assumptions']}. `simulate_ensemble` reaches "
        f"{100 * tp['fraction_of_ceiling']:.2g} % of it"
        + (
            f" (per core on CPU time: "
            f"{100 * tp['one_thread_steps_per_cpu_s'] * tp['threads'] / c['steps_per_s']:.2g}"
            " %)"
            if "one_thread_steps_per_cpu_s" in tp
            else ""
        )
        + ". The flop count of one rk4 + OU step: 4 evaluations of the acceleration x 12 = "
        "48, 3 stage states x 2 x 2 = 12, the combination 14, the exact OU update 9, the "
        "divergence check 1 (84).",
        "",
    ]
    return lines


def section_scaling(sc: dict, png: str | None) -> list[str]:
    n, k, w = sc["n_runs"], sc["n_u0"], sc["workers"]
    lines = [
        "## Scaling",
        "",
        "Run time of `simulate_ensemble` (rk4 + OU, default dt), best of the repeats. "
        "Exponent = slope of log time against log size (1 = linear).",
        "",
        f"- against n_runs (U0 = {n['u0']}): exponent {n['exponent']:.2f}; "
        + ", ".join(f"{a}: {b:.3g} s" for a, b in zip(n["n"], n["seconds"], strict=True)),
        f"- against the number of U0 values ({k['n_runs']} runs each, all U0 = {k['u0']} so "
        f"that only the count changes): exponent {k['exponent']:.2f}; "
        + ", ".join(f"{a}: {b:.3g} s" for a, b in zip(k["k"], k["seconds"], strict=True)),
        f"- a realistic sweep of {len(sc['sweep']['u0'])} U0 in "
        f"[{sc['sweep']['u0'][0]:g}, {sc['sweep']['u0'][-1]:g}] x {sc['sweep']['n_runs']} "
        f"runs: {sc['sweep']['seconds']:.3g} s",
        f"- against workers ({len(w['u0'])} U0 x {w['n_runs']} runs, "
        f"{w['useful_steps']:,} useful steps, {w['cores']} cores): "
        + ", ".join(
            f"{a} worker(s): {b:.3g} s (speed-up {s:.2f})"
            for a, b, s in zip(w["workers"], w["seconds"], w["speedup"], strict=True)
        ),
        "",
    ]
    if png:
        lines += [f"![scaling]({png})", ""]
    return lines


def section_other(title: str, body: str | None, reason: str | None) -> list[str]:
    if body is None:
        return [f"## {title}", "", f"not measured ({reason})", ""]
    return [f"## {title}", "", _demote(body).strip(), ""]


def sim_extra_md(extra: dict) -> str:
    lines = []
    cw = extra.get("cold_warm")
    if cw:
        lines += [
            "Whole-process `valvectl simulate --u0 0.3 --n-runs 10` (fresh numba cache "
            "= cold, then warm):",
            "",
            "| cold (compiles) | warm | warm again | import to first result (warm) | "
            "spawn to first step (warm) |",
            "|---:|---:|---:|---:|---:|",
            f"| {cw['cold_seconds']:.3g} s | {cw['warm_seconds']:.3g} s | "
            f"{cw['warm2_seconds']:.3g} s | {cw['warm_import_to_first_result_seconds']:.3g} s | "
            + (
                f"{cw['warm_spawn_to_first_chunk_seconds']:.3g} s (first chunk done "
                f"{cw['warm_spawn_to_first_chunk_done_seconds']:.3g} s) |"
                if "warm_spawn_to_first_chunk_seconds" in cw
                else "not measured |"
            ),
            "",
            "Spawn to first step: wall time from starting the process to the call of the "
            "first chunk's kernel (and to its return; issue 17's target: <= 0.8 s warm).",
            "",
        ]
    ee = extra.get("end_to_end")
    if ee:
        names = {
            "sweep": "a sweep across the threshold",
            "paper_figS": "the paper's Fig. S ensemble, U0 = U0* (1 + d) at its 11 distances",
        }
        lines += [
            "End to end: whole-process `valvectl simulate` (warm cache, best of "
            f"{len(next(iter(ee.values()))['cli_seconds_all'])}) against a fresh "
            "process running the NumPy ensemble (bench/baselines.py) on the same "
            "workload, rk4 + OU at dt = 0.05, t_max = 40 pi:",
            "",
            "| workload | U0 values x runs | valvectl simulate | NumPy ensemble | "
            "ratio | load (1 min) |",
            "|---|---|---:|---:|---:|---:|",
        ]
        for k, r in ee.items():
            lines.append(
                f"| {names.get(k, k)} | {len(r['u0'])} x {r['n_runs']} | "
                f"{r['cli_seconds']:.3g} s | {r['numpy_process_seconds']:.3g} s | "
                f"**{r['ratio']:.3g}x** | {r['loadavg_1min']:.2f} |"
            )
        lines += [""]
    sf = extra.get("straightforward")
    if sf:
        la = sf["loadavg_1min"]
        lines += [
            "Against an independent straightforward numba kernel of the same model "
            "(bench/straightforward.py: `prange` over trajectories, rk4, exact OU with "
            "numba's `np.random.standard_normal`, linear location of the crossing; cached "
            "like ours), rk4 + OU at dt = 0.05, timed alternately in the same run, best of "
            f"{len(sf['cli_seconds_all'])} each:",
            "",
            "| workload | measured | valvectl | straightforward kernel | ratio | load (1 min) |",
            "|---|---|---:|---:|---:|---:|",
            f"| {len(sf['u0'])} U0 x {sf['n_runs']:,} | whole process (warm caches) | "
            f"{sf['cli_seconds']:.3g} s | {sf['straightforward_process_seconds']:.3g} s | "
            f"**{sf['ratio']:.3g}x** | {la[0]:.2f} -> {la[1]:.2f} |",
            *(
                [
                    f"| {len(sf['u0'])} U0 x {sf['n_runs']:,} | whole process, CPU time "
                    f"(user + sys) | {sf['cli_cpu_seconds']:.3g} s | "
                    f"{sf['straightforward_process_cpu_seconds']:.3g} s | "
                    f"**{sf['cpu_ratio']:.3g}x** | {la[0]:.2f} -> {la[1]:.2f} |"
                ]
                if "cpu_ratio" in sf
                else []
            ),
            f"| {len(sf['u0'])} U0 x {sf['n_runs']:,} | in process (computation only: "
            f"{sf['in_process_steps_per_s']:.3g} vs "
            f"{sf['in_process_straightforward_steps_per_s']:.3g} useful steps/s) | "
            f"{sf['in_process_seconds']:.3g} s | "
            f"{sf['in_process_straightforward_seconds']:.3g} s | "
            f"**{sf['in_process_ratio']:.3g}x** | {la[1]:.2f} -> {la[2]:.2f} |",
            "",
            "The whole-process `simulate` includes its start-up (interpreter, numpy, "
            "Typer, the ahead-of-time kernel loaded with ctypes: no numba, "
            "docs/bench-sim.md), the option checks, the checkpoint folder (chunk files "
            "only after 3 s) and the HDF5 output; the straightforward "
            "process only imports numpy and numba, loads its one kernel and `np.save`s "
            "the waits.",
            "",
        ]
    if ee:
        lines += [
            "`simulate` pays a fixed start-up before its first step (interpreter, "
            "numpy, Typer, loading the ahead-of-time kernel; numba and its first "
            "dispatch only where the njit kernels run: the warm rows of the first "
            "table), so its ratios grow with the workload.",
            "",
        ]
    return "\n".join(lines) if lines else ""


def build(
    results: dict,
    *,
    command: str,
    date: str,
    load: tuple[float, float],
    wp_png: str | None = None,
    scaling_png: str | None = None,
) -> str:
    """The whole BENCHMARKS.md text."""
    m = results.get("machine") or machine()
    lines = [
        "# valvectl benchmarks",
        "",
        "Generated by `valvectl bench` (`make bench`); do not edit by hand. Benchmarks are "
        "not tests: nothing here is asserted in the test suite.",
        "",
        f"- date: {date}",
        f"- command: `{command}`",
        f"- machine: {m.get('Model name', '?')}, {m.get('CPU(s)', m.get('cores'))} CPUs "
        f"({m.get('Core(s) per socket', '?')} cores/socket, "
        f"{m.get('Thread(s) per core', '?')} thread/core), {m.get('GHz', float('nan')):.2f} "
        f"GHz, {m.get('simd')}, L2 {m.get('L2 cache', '?')}, L3 {m.get('L3 cache', '?')}"
        + (f", hypervisor {m['Hypervisor vendor']}" if m.get("Hypervisor vendor") else ""),
        f"- software: Python {m['python']}, {m['versions']}, {m['platform']}",
        f"- load average (1 min) before / after: {load[0]:.2f} / {load[1]:.2f} (other jobs "
        "on a shared machine slow single timings by up to ~2x; compare rows of one run)",
        f"- mode: {'quick' if results.get('quick') else 'full'}",
        "",
    ]
    if "work_precision" in results:
        lines += section_work_precision(results["work_precision"], wp_png)
    if "throughput" in results:
        lines += section_throughput(results["throughput"])
    if "scaling" in results:
        lines += section_scaling(results["scaling"], scaling_png)
    for key, title in (
        ("startup", "Start-up per command and whole-process ingest (valvectl/bench/startup.py)"),
        ("sim_extra", "Simulator start-up and end to end (valvectl/bench/sim.py)"),
        ("ingest", "Sensor ingest against a plain pandas read (valvectl/bench/ingest.py)"),
        ("video_decode", "Video decoding against bare OpenCV (valvectl/bench/video_decode.py)"),
        ("video_analyze", "Video analysis throughput (valvectl/bench/video_analyze.py)"),
        ("pulse", "Pulse-scan: a 20 x 20 (A, Omega) map (valvectl/bench/pulse.py)"),
        (
            "identify",
            "Identification: `identify` on 7 trials x 500 frames (valvectl/bench/identify.py)",
        ),
        ("video_battery", "Video condition battery (valvectl/bench/video_battery.py)"),
    ):
        body, reason = results.get(key, (None, "not run"))
        lines += section_other(title, body, reason)
    return "\n".join(lines).rstrip() + "\n"
