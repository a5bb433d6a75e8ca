"""Synthetic identification trials with known truth (``valvectl synth trials``).

Per trial: a mean flow ``Q`` (a fraction of the threshold flow ``Q*``, rounded to the
pump's 0.01 mL/s), one run of the paper's oscillator (Eq. 3, from rest at the flow start
``t0``, OU flow noise ``sigma`` with correlation time ``tau_c_s``; the same noisy-path
function the identification's bootstrap uses, :func:`valvectl.fit.identify.noisy_paths`,
i.e. :func:`valvectl.sim.simulate_paths`), and a video of the orifice contracting
*uniformly* by ``h = r_o x(omega (t - t0))``: a disc of radius ``r0 (1 - x)`` (the
observation model ``x = 1 - sqrt(S/S_ref)`` is exact for it). After the run diverges
(``x >= 1``) the orifice is closed (area 0). Rendering: :func:`valvectl.synth.video.rasterise`
(the imaging effects of ``synth video``: tilted vignetted backlight, glare, tube wall,
LED flicker, tracers, optical blur, sensor noise, 8-bit MJPG).

Frames before ``t0`` show the orifice at rest (the analysis takes its reference area
there). Truth: the parameters, ``U0*``, each trial's ``U0``, the true ``x`` at every
frame, the model's crossing time of the closure level and the first frame whose rendered
area is below ``closed_frac`` of the rest area (what the closure detector should find).

Pure: arrays in, arrays out (the CLI writes the files).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from valvectl.synth.video import Rendered, closure_scene, polar_polygon, rasterise


@dataclass(frozen=True)
class TrialsDesign:
    """Truth, flows and camera of a synthetic identification experiment."""

    omega: float = 3.0  # 1/s (the cone formula gives 2.664 for cone_alpha10)
    zeta: float = 0.28
    lam: float = 0.311
    abar: float = 0.67  # (geometry of cone_alpha10: 0.709)
    sigma: float = 0.02  # OU flow noise, RMS / U0
    tau_c_s: float = 0.5  # OU correlation time, s
    fractions: tuple[float, ...] = (0.5, 0.7, 0.85, 0.95, 1.05, 1.25, 1.6)  # Q / Q*
    flow_step_mL_s: float = 0.01
    fps: float = 16.0
    n_frames: int = 500
    rest_frames: int = 8  # frames before the flow start
    size_px: int = 240
    r0_px: float = 60.0
    tube_radius_px: float = 110.0
    supersample: int = 4
    closed_frac: float = 0.1  # the analysis' closure level (S < closed_frac S_ref)
    jpeg_quality: int = 95  # MJPG quality of the written AVI
    measure_noise_px: float = 1.5  # sensor noise, grey levels

    @property
    def t0_s(self) -> float:
        return self.rest_frames / self.fps


PRESETS = {
    # 7 trials x 500 frames, 240 x 240 (the benchmark of issue 14)
    "bench": TrialsDesign(),
    # small enough for git (sample_data/trials): 6 trials x 120 frames, 80 x 80
    "sample": TrialsDesign(
        fractions=(0.5, 0.75, 0.92, 1.08, 1.3, 1.6),
        fps=10.0,
        n_frames=120,
        rest_frames=5,
        size_px=80,
        r0_px=25.0,
        tube_radius_px=38.0,
        jpeg_quality=75,
    ),
}


@dataclass(frozen=True)
class SynthTrial:
    name: str
    flow_mL_s: float
    U0: float
    fraction: float  # U0 / U0*
    t0_s: float
    tau_close: float  # model: first tau with x >= x_cap (inf: never)
    t_close_s: float  # tau_close / omega (from t0), inf: never
    closure_frame: int  # first frame with rendered area < closed_frac S_ref
    closure_frame_t_s: float  # its time from t0 (NaN: never)
    seed: int

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class DrawnTrials:
    design: TrialsDesign
    u0_star: float
    q_star_mL_s: float
    trials: list[SynthTrial]
    x_true: list[np.ndarray]  # per trial, per frame
    t_s: np.ndarray  # frame times (s, video clock)


def flow_scale(r_b_mm: float, length_mm: float) -> float:
    """``k`` with ``U0 = k Q / omega`` (Q in mL/s): ``1 / (pi r_b^2 L)`` in 1/(mL)."""
    return 1e3 / (math.pi * r_b_mm**2 * length_mm)


def draw(design: TrialsDesign, r_b_mm: float, length_mm: float, seed: int) -> DrawnTrials:
    """Flows and model runs (no rendering)."""
    from valvectl.fit.identify import noisy_paths, theta_u0_star, x_cap

    theta = (design.omega, design.zeta, design.lam, design.abar)
    us = theta_u0_star(theta)
    k = flow_scale(r_b_mm, length_mm)
    q_star = us * design.omega / k
    t = np.arange(design.n_frames) / design.fps
    t_rel = t - design.t0_s
    cap = x_cap("sqrt", design.closed_frac)
    trials, xs = [], []
    for i, f in enumerate(design.fractions):
        q = round(round(f * q_star / design.flow_step_mL_s) * design.flow_step_mL_s, 6)
        u0 = k * q / design.omega
        tt = np.clip(t_rel, 0.0, None)
        # x itself (not clipped at the closure level): cap = 1 = the orifice radius
        x = noisy_paths(
            tt, k * q, theta, design.sigma, design.tau_c_s, 1, cap=1.0, seed=seed, iu=i
        )[0]
        x[t_rel < 0] = 0.0
        above = np.flatnonzero((x >= cap) & (t_rel >= 0))
        # the model's crossing of the closure level, on a fine grid (continuous time)
        tf = np.arange(0.0, float(t_rel[-1]) + 1e-9, 0.002)
        xf = noisy_paths(
            tf, k * q, theta, design.sigma, design.tau_c_s, 1, cap=1.0, seed=seed, iu=i
        )[0]
        hit = np.flatnonzero(xf >= cap)
        tc = float(tf[hit[0]]) if hit.size else math.inf
        # frames: area = pi r0^2 (1 - x)^2 < closed_frac S_ref  <=>  x > cap
        cf = int(above[0]) if above.size else -1
        trials.append(
            SynthTrial(
                name=f"trial{i:02d}_q{q:06.2f}".replace(".", "p"),
                flow_mL_s=q,
                U0=u0,
                fraction=u0 / us,
                t0_s=design.t0_s,
                tau_close=tc * design.omega,
                t_close_s=tc,
                closure_frame=cf,
                closure_frame_t_s=float(t_rel[cf]) if cf >= 0 else float("nan"),
                seed=seed * 1000 + i,
            )
        )
        xs.append(x)
    return DrawnTrials(design, us, q_star, trials, xs, t)


def render(trial: SynthTrial, x: np.ndarray, design: TrialsDesign) -> Rendered:
    """The trial's video (uniform contraction ``r0 (1 - x)``; closed once ``x >= 1``)."""
    rng = np.random.default_rng(trial.seed)
    sc = closure_scene(
        design,
        n_frames=design.n_frames,
        fps=float(design.fps),
        seed=trial.seed,
        n_tracers=3,
        tracer_radius_px=max(1.0, design.r0_px / 30),
        noise=design.measure_noise_px,
    )
    cx, cy = sc.centre_px
    shapes = []
    for xi in x:
        r = design.r0_px * (1.0 - min(max(float(xi), 0.0), 1.0))
        shapes.append([] if r < 0.05 else [polar_polygon(cx, cy, r)])
    return rasterise(sc, shapes, np.arange(design.n_frames) / design.fps, rng)


def table_csv(trials: list[SynthTrial]) -> str:
    """The trial table ``valvectl identify`` reads (video, Q_mL_s, t0_s)."""
    lines = ["video,Q_mL_s,t0_s"]
    lines += [f"{t.name}.avi,{t.flow_mL_s!r},{t.t0_s!r}" for t in trials]
    return "\n".join(lines) + "\n"


def _finite(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_finite(v) for v in o]
    return o


def truth_json(drawn: DrawnTrials, cone_file: str, seed: int) -> str:
    import json

    d = drawn.design
    doc = {
        "seed": seed,
        "cone": cone_file,
        "parameters": {
            "omega": d.omega,
            "zeta": d.zeta,
            "lam": d.lam,
            "abar": d.abar,
            "sigma": d.sigma,
            "tau_c_s": d.tau_c_s,
        },
        "U0_star": drawn.u0_star,
        "Q_star_mL_s": drawn.q_star_mL_s,
        "design": asdict(d),
        "trials": [
            dict(t.to_dict(), x_true=[round(float(v), 7) for v in x])
            for t, x in zip(drawn.trials, drawn.x_true, strict=True)
        ],
        "frame_t_s": [round(float(v), 9) for v in drawn.t_s],
        "definitions": {
            "x_true": "h/r_o at each frame (0 before t0; 1 after divergence)",
            "t_close_s": "model: first time from t0 with x >= 1 - sqrt(closed_frac) (null: never)",
            "closure_frame": "first frame whose orifice area is below closed_frac of the "
            "rest area (-1: never)",
        },
    }
    return json.dumps(_finite(doc), indent=1, sort_keys=True, allow_nan=False) + "\n"


def readme_text(drawn: DrawnTrials, seed: int, preset: str) -> str:
    """``README.md`` of the folder."""
    d = drawn.design
    rows = "\n".join(
        f"| `{t.name}.avi` | {t.flow_mL_s:.2f} | {t.U0:.4f} | {t.fraction:.3f} | "
        f"{f'{t.closure_frame_t_s:.3f}' if t.closure_frame >= 0 else 'open'} |"
        for t in drawn.trials
    )
    return f"""# Synthetic identification trials (`valvectl identify`)

Regenerate (byte-identical): `valvectl synth trials --out DIR --seed {seed} --preset
{preset}` (`make sample-data`). Generator: `valvectl/synth/trials.py`; docs/identify.md
has the worked example.

**Not a measurement.** Each trial is one run of Eq. 3 from rest at the flow start
t0 = {d.t0_s:g} s (OU flow noise sigma = {d.sigma:g}, tau_c = {d.tau_c_s:g} s), rendered
as an orifice contracting uniformly by h = r_o x ({d.size_px} x {d.size_px} px, r0 =
{d.r0_px:g} px, {d.n_frames} frames at {d.fps:g} frames/s, 8-bit MJPG). Truth: omega =
{d.omega:g} /s (the cone formula gives 2.664 /s for configs/cone_alpha10.toml), zeta =
{d.zeta:g}, lambda = {d.lam:g}, abar = {d.abar:g} (geometry: 0.709); U0* =
{drawn.u0_star:.6f}, Q* = {drawn.q_star_mL_s:.4f} mL/s with the cone's r_b and L.

Files: `trialNN_qQQQpQQ.avi`, `trials.csv` (the trial table: video, Q_mL_s, t0_s),
`truth.json` (parameters, U0*, per trial U0, x at every frame, closure frame and time),
`SHA256SUMS`.

| video | Q (mL/s) | U0 | U0/U0* | closed at (s from t0) |
|---|---|---|---|---|
{rows}
"""
