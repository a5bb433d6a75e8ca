"""A seeded synthetic waiting-time experiment (Fig. 4c's red and salmon markers).

The paper measures, for two cones (alpha = 10 deg, omega = 2.66 /s; alpha = 20 deg,
omega = 6.45 /s) and several flow rates, the time from flow start to buckling/closure,
and plots ``omega t_wait`` against ``d = (U0 - U0*)/U0*``. We have no such recordings, so
this module makes them: per trial

1. the flow rate ``Q`` (mL/s, rounded to the pump's ``flow_step_mL_s``) of a nominal
   distance ``d`` through the cone's calibration ``U0 = Q/(pi r_b^2)/(omega L)``
   (:func:`u0_from_flow`; the true ``d`` is recomputed from the rounded ``Q``);
2. the waiting time ``tau_wait`` of one run of the paper's noisy oscillator at that
   ``U0`` (:func:`valvectl.sim.simulate_ensemble`, OU noise, the ``waits`` scene's
   parameters), and that run's own path ``x(tau)`` (:func:`valvectl.sim.simulate_paths`,
   the same noise), converted to seconds with the cone's ``omega``;
3. a small closure video whose orifice follows ``x(t)``: radius ``r0 (1 - 0.5 x)`` with a
   mode-3 modulation ``0.25 x cos 3 theta`` and, once ``x`` is past the saddle, one lobe
   buckling inwards; at ``x = x_div`` (the model's divergence: the displacement equals
   the orifice radius) the shell snaps into a three-armed coaptation slit, which is
   drawn from the first frame at or after ``t_wait`` on. The orifice area stays above
   20 % of its rest value before the snap and is below 7 % after it, so a closure
   detector with threshold 10 % sees the snap in the first frame at or after ``t_wait``.

The camera's frame rate is chosen per trial from a ladder of usual settings, the lowest
that puts at least ``min_frames`` frames before the closure (so a closure time is
resolved to ``<= 1/min_frames`` of itself), as an experimenter sets a high-speed camera
so that a run fills its buffer; the analysis reads the rate from the file and never
sees the truth. A run that does not diverge by ``t_max`` is recorded for ``t_max`` and
never closes (its measured time is NaN).

Pure: arrays in, arrays out (:func:`valvectl.app.video.synth_waits` writes the files).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from valvectl.synth.video import (
    _TH,
    Rendered,
    _slit_r,
    _smoothstep,
    closure_scene,
    polar_polygon,
    rasterise,
)

#: usual high-speed camera frame rates (frames/s)
FPS_LADDER = (
    1,
    2,
    5,
    10,
    12,
    15,
    20,
    25,
    30,
    40,
    50,
    60,
    80,
    100,
    120,
    150,
    200,
    250,
    300,
    400,
    500,
    600,
    800,
    1000,
)


@dataclass(frozen=True)
class WaitsCone:
    """What the generator needs of one cone (from its cone file, see
    :func:`valvectl.app.video.synth_waits`)."""

    name: str  # e.g. "a10" (file names, scene keys)
    omega_per_s: float
    velocity_scale_mm_s: float  # omega L: U = u / (omega L)
    r_b_mm: float  # base (= tube) radius: u = Q / (pi r_b^2)
    alpha_deg: float
    distances: tuple[float, ...]  # nominal (U0 - U0*)/U0* of its flows


@dataclass(frozen=True)
class WaitsDesign:
    """The oscillator (defaults: configs/scenes/waits.toml), trials and camera."""

    abar: float = 0.67
    zeta: float = 0.28
    lam: float = 0.311
    x_div: float = 1.0
    sigma: float = 0.1
    tau_c: float = 1.33
    dt: float = 0.05
    periods: float = 20.0  # t_max = 2 pi periods (tau)
    trials_per_flow: int = 2
    flow_step_mL_s: float = 0.01  # the pump's setting resolution
    min_frames: int = 30  # frames before the closure, at least
    tail_frames: int = 6  # closed frames recorded after it (detector: 3)
    size_px: int = 64
    r0_px: float = 16.0
    tube_radius_px: float = 29.0
    slit_half_width_px: float = 0.4
    supersample: int = 4

    @property
    def t_max(self) -> float:
        return 2.0 * math.pi * self.periods


@dataclass(frozen=True)
class Trial:
    """One synthetic measurement and its truth."""

    name: str
    cone: str
    flow_mL_s: float
    U0: float
    distance: float  # (U0 - U0*)/U0* of the rounded flow
    distance_nominal: float
    iu: int  # U0 index in the ensemble
    run: int  # run index at that U0 (its noise stream)
    t_wait_tau: float  # inf: no divergence by t_max
    t_wait_s: float
    fps: int
    n_frames: int
    closure_frame: int  # first frame drawn closed (-1: never)
    seed: int  # rendering seed

    def to_dict(self) -> dict:
        return asdict(self)


def u0_from_flow(flow_mL_s, velocity_scale_mm_s: float, r_b_mm: float):
    """``U0 = Q / (pi r_b^2) / (omega L)`` (the experimentalist's route)."""
    u_mm_s = np.asarray(flow_mL_s, float) * 1e3 / (math.pi * r_b_mm**2)
    return u_mm_s / velocity_scale_mm_s


def flow_from_u0(u0, velocity_scale_mm_s: float, r_b_mm: float):
    """Inverse of :func:`u0_from_flow` (mL/s)."""
    return np.asarray(u0, float) * velocity_scale_mm_s * math.pi * r_b_mm**2 * 1e-3


def choose_fps(t_wait_s: float, min_frames: int, t_max_s: float) -> int:
    """Lowest ladder rate with ``>= min_frames`` frames before ``t_wait_s``."""
    t = t_wait_s if math.isfinite(t_wait_s) else t_max_s
    for f in FPS_LADDER:
        if t * f >= min_frames:
            return f
    return FPS_LADDER[-1]


@dataclass
class Drawn:
    """The plan and the model's draws (before rendering)."""

    trials: list[Trial]
    u0: np.ndarray  # (nU,) one per (cone, flow)
    u0_star: float
    paths: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


def draw(design: WaitsDesign, cones: list[WaitsCone], u0_star: float, seed: int) -> Drawn:
    """Plan the flows, draw each trial's waiting time and path from the model."""
    from valvectl.sim import Noise, Params, simulate_ensemble, simulate_paths

    params = Params(abar=design.abar, zeta=design.zeta, lam=design.lam)
    noise = Noise("ou", design.sigma, design.tau_c)
    flows, owner, d_nom = [], [], []
    for c in cones:
        q = flow_from_u0(
            u0_star * (1.0 + np.asarray(c.distances, float)), c.velocity_scale_mm_s, c.r_b_mm
        )
        q = np.round(q / design.flow_step_mL_s) * design.flow_step_mL_s
        flows.extend(float(round(v, 6)) for v in q)
        owner.extend([c] * q.size)
        d_nom.extend(float(v) for v in c.distances)
    u0 = np.array(
        [
            float(u0_from_flow(q, c.velocity_scale_mm_s, c.r_b_mm))
            for q, c in zip(flows, owner, strict=True)
        ]
    )
    n = design.trials_per_flow
    tw = simulate_ensemble(
        u0, n, params, noise, t_max=design.t_max, dt=design.dt, x_div=design.x_div, seed=seed
    )
    out = Drawn(trials=[], u0=u0, u0_star=u0_star)
    for iu, (q, c, dn) in enumerate(zip(flows, owner, d_nom, strict=True)):
        pa = simulate_paths(
            float(u0[iu]),
            list(range(n)),
            params,
            noise,
            t_max=design.t_max,
            dt=design.dt,
            x_div=design.x_div,
            seed=seed,
            iu=iu,
        )
        for run in range(n):
            t_tau = float(tw[iu, run])
            t_s = t_tau / c.omega_per_s
            fps = choose_fps(t_s, design.min_frames, design.t_max / c.omega_per_s)
            if math.isfinite(t_s):
                k = int(math.ceil(t_s * fps))
                if k / fps < t_s:  # floating point: the first frame at or after t_wait
                    k += 1
                n_frames, k_close = k + design.tail_frames, k
            else:
                n_frames, k_close = int(math.floor(design.t_max / c.omega_per_s * fps)) + 1, -1
            name = f"{c.name}_q{q:06.2f}_r{run}".replace(".", "p")
            out.trials.append(
                Trial(
                    name=name,
                    cone=c.name,
                    flow_mL_s=q,
                    U0=float(u0[iu]),
                    distance=float(u0[iu] / u0_star - 1.0),
                    distance_nominal=dn,
                    iu=iu,
                    run=run,
                    t_wait_tau=t_tau,
                    t_wait_s=t_s,
                    fps=fps,
                    n_frames=n_frames,
                    closure_frame=k_close,
                    seed=seed * 1000 + len(out.trials),
                )
            )
            out.paths[name] = (pa["t"], pa["x"][run])
    return out


def orifice_radius(x: float, design: WaitsDesign, theta0: float) -> np.ndarray:
    """Polar radius (px) of the open orifice at displacement ``x`` (before the snap)."""
    xc = min(max(x, 0.0), design.x_div) / design.x_div
    buckle = _smoothstep((xc - 0.3) / 0.7)
    lobe = np.clip(np.cos(_TH - theta0 - np.pi / 3), 0, None) ** 4
    return design.r0_px * (
        (1.0 - 0.5 * xc) * (1.0 + 0.25 * xc * np.cos(3 * (_TH - theta0))) - 0.12 * buckle * lobe
    )


def render_trial(
    trial: Trial, path: tuple[np.ndarray, np.ndarray], design: WaitsDesign, omega_per_s: float
) -> Rendered:
    """The trial's video: flow starts at frame 0, closes at ``trial.closure_frame``."""
    rng = np.random.default_rng(trial.seed)
    theta0 = float(rng.uniform(0, 2 * np.pi / 3))
    sc = closure_scene(
        design,
        n_frames=trial.n_frames,
        fps=float(trial.fps),
        seed=trial.seed,
        n_tracers=2,
        tracer_radius_px=1.0,
        slit_width_px=2 * design.slit_half_width_px,
        theta0=theta0,
    )
    t = np.arange(trial.n_frames) / trial.fps
    tau_grid, x_path = path
    x_filled = np.where(np.isfinite(x_path), x_path, design.x_div)
    x_t = np.interp(omega_per_s * t, tau_grid, x_filled)
    cx, cy = sc.centre_px
    shapes = []
    for i in range(trial.n_frames):
        if 0 <= trial.closure_frame <= i:
            r = _slit_r(_TH, theta0 + np.pi / 3, 0.9 * design.r0_px, design.slit_half_width_px)
        else:
            r = orifice_radius(float(x_t[i]), design, theta0)
        shapes.append([polar_polygon(cx, cy, r)])
    return rasterise(sc, shapes, t, rng)


#: nominal distances of the two cones' flows (spread over 0.01..1, interleaved)
DEFAULT_DISTANCES = {"a10": (0.01, 0.05, 0.2, 1.0), "a20": (0.02, 0.1, 0.4, 0.8)}

TRIAL_COLUMNS = (
    "name",
    "video",
    "cone",
    "flow_mL_s",
    "U0",
    "distance",
    "distance_nominal",
    "t_wait_tau",
    "t_wait_s",
    "fps",
    "n_frames",
    "closure_frame",
    "iu",
    "run",
    "seed",
)


def _cell(v) -> str:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "nan")
    return str(v)


def trials_csv(trials: list[Trial]) -> str:
    """``trials.csv``: one row per trial, the truth (floats as ``repr``: exact)."""
    lines = [",".join(TRIAL_COLUMNS)]
    for t in trials:
        row = dict(t.to_dict(), video=f"{t.name}.avi")
        lines.append(",".join(_cell(row[c]) for c in TRIAL_COLUMNS))
    return "\n".join(lines) + "\n"


def _finite_or_none(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _finite_or_none(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_finite_or_none(v) for v in o]
    return o


def truth_json(
    drawn: Drawn, design: WaitsDesign, cones: list[WaitsCone], files: dict[str, str], seed: int
) -> str:
    """``truth.json``: seed, design, cones, U0*, every trial (null: inf/NaN)."""
    import json

    doc = {
        "seed": seed,
        "U0_star": drawn.u0_star,
        "design": asdict(design),
        "cones": [dict(asdict(c), file=files.get(c.name, "")) for c in cones],
        "trials": [t.to_dict() for t in drawn.trials],
        "definitions": {
            "U0": "Q / (pi r_b^2) / (omega L), Q = flow_mL_s",
            "distance": "(U0 - U0_star)/U0_star of the rounded flow rate",
            "t_wait_tau": "first tau with x >= x_div of run `run` at U0 index `iu` of "
            "valvectl.sim.simulate_ensemble(seed); null: no divergence by "
            "t_max (trials.csv: inf)",
            "t_wait_s": "t_wait_tau / omega",
            "closure_frame": "first frame drawn closed: first k with k / fps >= "
            "t_wait_s (-1: never)",
        },
    }
    return json.dumps(_finite_or_none(doc), indent=1, sort_keys=True, allow_nan=False) + "\n"


def readme_text(trials: list[Trial], cones: list[WaitsCone], seed: int) -> str:
    """``README.md`` of the folder."""
    rows = "\n".join(
        f"| `{t.name}.avi` | {t.cone} | {t.flow_mL_s:.2f} | {t.distance:.4f} | "
        f"{_cell(round(t.t_wait_tau, 3)) if math.isfinite(t.t_wait_tau) else 'no closure'}"
        f" | {t.fps} | {t.n_frames} |"
        for t in trials
    )
    cl = "\n".join(
        f"- `{c.name}`: alpha = {c.alpha_deg:g} deg, omega = "
        f"{c.omega_per_s:.3f} /s, omega L = {c.velocity_scale_mm_s:.2f} mm/s, "
        f"r_b = {c.r_b_mm:g} mm"
        for c in cones
    )
    return f"""# Synthetic waiting-time experiment (Fig. 4c, red and salmon markers)

Regenerate (byte-identical): `valvectl synth waits --out sample_data/waits --seed {seed}`
(`make sample-data`). Generator: `valvectl/synth/waits.py`; analysed by the
`waits_experiment/closure` figure step (configs/scenes/waits_experiment.toml); see
docs/figures.md.

**Not a measurement.** Each trial's waiting time is one run of the paper's noisy
oscillator (OU noise 0.1, the waits scene's parameters) at the trial's flow, turned into
seconds with the cone's omega and rendered as a closure video (flow starts at frame 0; the
orifice follows the run's x(t) and snaps into a coaptation slit at t_wait). Both cones
obey the same dimensionless model, so their collapse in omega t_wait is built in: what the
figure tests is the pipeline (closure detection in the videos, the frame rate, Q -> U0 ->
d through the cone files, the omega normalisation), not the physics.

Cones:
{cl}

Files: `NAME.avi` (64 x 64 px, 8-bit MJPG, frame rate per trial: the lowest usual camera
rate with >= 30 frames before the closure), `trials.csv` (truth, one row per trial: flow,
U0, d, t_wait in tau and s, fps, closure frame, noise stream), `truth.json` (the same plus
the design, the cones and U0*), `SHA256SUMS`.

| video | cone | Q (mL/s) | d | omega t_wait | fps | frames |
|---|---|---|---|---|---|---|
{rows}
"""
