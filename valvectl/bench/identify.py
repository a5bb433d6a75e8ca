"""Benchmark of ``valvectl identify`` on the issue's workload: 7 synthetic trials x 500
frames, 240 x 240 px (``synth trials --preset bench``), default options (60 bootstrap
replicates; method kalman): wall and CPU time of the video analysis, the fit and the SI
route, and the identified parameters against the truth."""

from __future__ import annotations

import os
import resource
import tempfile
import time
from pathlib import Path


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def run(seed: int = 5, cone: str | Path | None = None) -> dict:
    from valvectl.app.identify import IdentifyConfig, run_identify
    from valvectl.config import load_cone
    from valvectl.io.atomic import write_text_atomic
    from valvectl.io.images import write_avi_mjpg
    from valvectl.synth.trials import PRESETS, draw, render, table_csv

    cone = (
        Path(cone)
        if cone
        else Path(__file__).resolve().parents[2] / "configs" / "cone_alpha10.toml"
    )
    design = PRESETS["bench"]
    c = load_cone(cone)
    drawn = draw(design, c.geometry.r_b_mm, c.geometry.length_mm, seed)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for tr, x in zip(drawn.trials, drawn.x_true, strict=True):
            write_avi_mjpg(d / f"{tr.name}.avi", render(tr, x, design).frames, design.fps)
        write_text_atomic(d / "trials.csv", table_csv(drawn.trials))
        load0 = os.getloadavg()[0]
        w0, c0 = time.perf_counter(), _cpu()
        res = run_identify(d / "trials.csv", cone, IdentifyConfig())
        wall, cpu = time.perf_counter() - w0, _cpu() - c0
        load1 = os.getloadavg()[0]
    f = res.fit
    truth = {
        "omega": design.omega,
        "zeta": design.zeta,
        "lam": design.lam,
        "abar": design.abar,
        "U0_star": drawn.u0_star,
        "Q_star": drawn.q_star_mL_s,
    }
    est = dict(f.theta, U0_star=f.u0_star, Q_star=res.q_star_mL_s)
    lo = dict(f.lo, U0_star=f.u0_star_lo, Q_star=res.q_star_lo)
    hi = dict(f.hi, U0_star=f.u0_star_hi, Q_star=res.q_star_hi)
    closes = [
        (t.t_close_s, s.closure_frame_t_s)
        for t, s in zip(f.trials, drawn.trials, strict=True)
        if t.closed
    ]
    return {
        "n_trials": len(drawn.trials),
        "n_frames": design.n_frames,
        "size_px": design.size_px,
        "n_boot": f.n_boot,
        "method": f.method,
        "wall_s": wall,
        "cpu_s": cpu,
        "split_wall_s": res.timing_s,
        "load": (load0, load1),
        "truth": truth,
        "estimate": est,
        "lo": lo,
        "hi": hi,
        "misfit": f.misfit,
        "closure_errors_frames": [abs(a - b) * design.fps for a, b in closes],
    }


def _fit_label(method: str, n_boot: int) -> str:
    if method == "kalman":
        return (
            "deterministic start, Kalman-likelihood maximisation, observed information, "
            f"one-noise test, {n_boot} draws for the figures"
        )
    return f"3 starts, flow-noise weights, {n_boot} bootstrap refits"


def markdown(r: dict) -> str:
    s = r["split_wall_s"]
    lines = [
        f"`identify` on {r['n_trials']} synthetic trials x {r['n_frames']} frames "
        f"({r['size_px']} x {r['size_px']} px, `synth trials --preset bench`), "
        f"method {r.get('method', 'kalman')}: **{r['wall_s']:.1f} s wall, "
        f"{r['cpu_s']:.1f} s CPU** (load average {r['load'][0]:.1f} / {r['load'][1]:.1f} "
        "before / after).",
        "",
        "| phase | wall (s) |",
        "|---|---|",
        f"| video analysis (analyze-video's code path) | {s['analysis']:.2f} |",
        f"| fit ({_fit_label(r.get('method', 'kalman'), r['n_boot'])}) | {s['fit']:.2f} |",
        f"| SI route (calibrate) | {s['si_route']:.2f} |",
        "",
        "| parameter | truth | identified | 95 % interval |",
        "|---|---|---|---|",
    ]
    for k in ("omega", "zeta", "lam", "abar", "U0_star", "Q_star"):
        lines.append(
            f"| {k} | {r['truth'][k]:.4g} | {r['estimate'][k]:.4g} | "
            f"[{r['lo'][k]:.4g}, {r['hi'][k]:.4g}] |"
        )
    ce = r["closure_errors_frames"]
    lines += [
        "",
        f"Misfit flagged: {r['misfit']}; closure times against the truth's "
        f"closure frames: max {max(ce) if ce else 0:.2f} frames.",
    ]
    return "\n".join(lines) + "\n"
