"""``identify``: trial table + cone file -> the oscillator's parameters with intervals.

Reads the trial table (:mod:`valvectl.io.trial_table`), analyses each trial's video with
analyze-video's defaults (:func:`valvectl.video.analyze.analyze`) or reads an
analyze-video HDF5, turns areas into ``x`` (observation model), flows into
``q = Q/(pi r_b^2 L)`` (so ``U0 = q/omega`` exactly as ``simulate --cone`` converts flows,
with omega fitted), and calls :func:`valvectl.fit.identify.identify` and the SI's own
route :func:`valvectl.fit.identify.si_route`. No printing: messages go to the reporter.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from valvectl.app.report import SILENT, Reporter
from valvectl.errors import ConfigError, DataError


@dataclass(frozen=True)
class IdentifyConfig:
    observation: str = "sqrt"  # sqrt | linear
    omega: float | None = None  # fix omega (1/s)
    omega_from_cone: bool = False  # fix omega to the cone formula's
    zeta: float | None = None
    lam: float | None = None
    abar: float | None = None
    abar_from_geometry: bool = False  # fix abar = alpha L / r_o
    sigma: float | None = None  # OU flow noise / U0 (None: sensors or residuals)
    tau_c_s: float = 0.5
    n_boot: int = 60
    seed: int = 0
    closed_frac: float = 0.1
    interval_scale: float | None = None  # None: 1.0 for kalman, 1.5 for wls
    method: str = "kalman"  # kalman | wls (docs/identify.md, section 3)
    geometry_tol: float = 0.10  # consistency check: fitted abar vs alpha L / r_o
    gain_sd: float = 0.02  # the segmentation's x-gain uncertainty (kalman intervals)
    formula_tol: float = 0.15  # consistency check: fitted omega vs the cone formula

    def validate(self) -> None:
        from valvectl.fit.identify import OBSERVATIONS

        if self.observation not in OBSERVATIONS:
            raise ConfigError(
                f"option --observation = {self.observation!r}: expected {' or '.join(OBSERVATIONS)}"
            )
        for opt, v in (
            ("--omega", self.omega),
            ("--zeta", self.zeta),
            ("--lambda", self.lam),
            ("--abar", self.abar),
        ):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ConfigError(f"option {opt} = {v}: expected a positive number")
        if self.omega is not None and self.omega_from_cone:
            raise ConfigError("options --omega and --omega-from-cone exclude each other")
        if self.abar is not None and self.abar_from_geometry:
            raise ConfigError("options --abar and --abar-from-geometry exclude each other")
        if self.sigma is not None and not (math.isfinite(self.sigma) and 0 <= self.sigma < 1):
            raise ConfigError(f"option --sigma = {self.sigma}: expected 0 <= sigma < 1")
        if not (math.isfinite(self.tau_c_s) and self.tau_c_s > 0):
            raise ConfigError(f"option --tau-c-s = {self.tau_c_s}: expected > 0")
        from valvectl.fit.identify import METHODS

        if self.method not in METHODS:
            raise ConfigError(f"option --method = {self.method!r}: expected {' or '.join(METHODS)}")
        if self.interval_scale is not None and not (
            math.isfinite(self.interval_scale) and 1.0 <= self.interval_scale <= 5.0
        ):
            raise ConfigError(f"option --interval-scale = {self.interval_scale}: expected 1..5")
        for opt, v in (
            ("--geometry-tol", self.geometry_tol),
            ("--formula-tol", self.formula_tol),
            ("--gain-sd", self.gain_sd),
        ):
            if not (math.isfinite(v) and 0 <= v <= 10):
                raise ConfigError(f"option {opt} = {v}: expected 0..10")
        if not 0 <= self.n_boot <= 10000:
            raise ConfigError(f"option --bootstrap = {self.n_boot}: expected 0..10000")
        if not 0 <= self.seed < 2**40:
            raise ConfigError(f"option --seed = {self.seed}: expected 0 <= seed < 2**40")


@dataclass
class TrialInput:
    name: str
    video: str
    line: int
    Q_mL_s: float
    t0_s: float
    q: float  # Q / (pi r_b^2 L), 1/s
    t_video: np.ndarray  # s, video clock
    x_video: np.ndarray  # observed x at every analysed frame
    t_close_video: float  # s, video clock (NaN: open)
    sigma_Q: float  # relative RMS of Q after t0 (sensors), NaN otherwise


@dataclass
class IdentifyOutcome:
    fit: object  # valvectl.fit.identify.IdentifyResult
    si: object  # valvectl.fit.identify.SIRoute
    inputs: list[TrialInput]
    cone: dict  # omega_formula, abar_geometry, r_b_mm, length_mm
    flow_scale: float  # q = flow_scale * Q (Q in mL/s)
    q_star_mL_s: float
    q_star_lo: float
    q_star_hi: float
    timing_s: dict = field(default_factory=dict)
    input_paths: list[str] = field(default_factory=list)

    def summary_lines(self) -> list[str]:
        """The human summary of ``valvectl identify``: parameters with their intervals,
        U0_star and Q_star, one line per trial, the SI's route."""
        f, lines = self.fit, []
        for k, lab in (
            ("omega", "omega (1/s)"),
            ("zeta", "zeta"),
            ("lam", "lambda"),
            ("abar", "abar"),
        ):
            tag = " (fixed)" if k in f.fixed else f"  [{f.lo[k]:.4g}, {f.hi[k]:.4g}]"
            lines.append(f"{lab:12s} {f.theta[k]:.4g}{tag}")
        lines.append(
            f"{'U0_star':12s} {f.u0_star:.4g}  [{f.u0_star_lo:.4g}, "
            f"{f.u0_star_hi:.4g}]   Q_star = {self.q_star_mL_s:.4g} mL/s  "
            f"[{self.q_star_lo:.4g}, {self.q_star_hi:.4g}]"
        )
        lines.append(
            f"omega from the cone formula: {self.cone['omega_formula']:.4g} /s; "
            f"abar from the geometry: {self.cone['abar_geometry']:.4g}; flow noise "
            f"sigma = {f.sigma:.3g}{' (estimated)' if f.sigma_estimated else ''}"
        )
        for i, tr in zip(self.inputs, f.trials, strict=True):
            tc = (
                f"closes {tr.t_close_s:.3f} s (model {tr.t_close_model_s:.3f})"
                if tr.closed
                else f"open, x_final {tr.x_final:.4f} (model x- {tr.x_minus_model:.4f})"
            )
            lines.append(
                f"  {Path(i.video).name}: U0 = {tr.U0:.4f}, {tc}, rms "
                f"{tr.rms:.4f}{'  MISFIT' if tr.misfit else ''}"
            )
        s = self.si
        if s.error:
            lines.append(f"SI route: {s.error}")
        else:
            lines.append(
                f"SI route ({s.trial}): hump {s.hump:.4f} / level {s.level:.4f} = "
                f"R {s.ratio:.3f}, U0_star {s.u0_star:.4f} -> lambda {s.lam:.4g}, "
                f"zeta {s.zeta:.4g}"
            )
        return lines

    def write(self, cfg: IdentifyConfig, out: Path | None = None, plot: Path | None = None) -> None:
        """Write the HDF5 (``out``: parameters, intervals, per-trial data, bootstrap) and
        the identification figure (``plot``, PNG), each atomically."""
        if out is not None:
            import dataclasses

            from valvectl.io.identify_h5 import write_identify
            from valvectl.provenance import Provenance

            write_identify(
                out,
                self,
                Provenance.build(dataclasses.asdict(cfg), self.input_paths),
                fit_data=self.fit_data(),
            )
        if plot is not None:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            from valvectl.io.identify_h5 import write_figure
            from valvectl.plotting.identify import identification_figure

            fig = plt.figure(figsize=(14, 6.5), layout="constrained")
            identification_figure(fig, self.plot_data())
            write_figure(plot, fig)
            plt.close(fig)

    def fit_data(self) -> list:
        """The :class:`~valvectl.fit.identify.TrialData` that were fitted (frames from t0)."""
        from valvectl.fit.identify import TrialData

        out = []
        for i in self.inputs:
            k = i.t_video >= i.t0_s
            tc = i.t_close_video - i.t0_s
            out.append(
                TrialData(
                    i.name,
                    (i.t_video - i.t0_s)[k],
                    i.x_video[k],
                    i.q,
                    tc if np.isfinite(tc) else float("nan"),
                )
            )
        return out

    def plot_data(self) -> dict:
        """What :func:`valvectl.plotting.identify.identification_figure` draws (the same
        keys as :func:`valvectl.io.identify_h5.read_identify`)."""
        from valvectl.fit.identify import PARAM_NAMES

        d = self.to_json()
        d["trials_data"] = []
        for td, xm in zip(self.fit_data(), self.fit.curves, strict=True):
            ok = np.isfinite(np.asarray(td.x, float)) & (np.asarray(td.t) >= 0)
            d["trials_data"].append(
                {
                    "name": td.name,
                    "t": np.asarray(td.t)[ok],
                    "x": np.asarray(td.x)[ok],
                    "x_model": xm,
                }
            )
        d["bootstrap"] = {k: self.fit.boot[:, j] for j, k in enumerate((*PARAM_NAMES, "U0_star"))}
        return d

    def to_json(self) -> dict:
        f = self.fit
        d: dict = {}
        for k in ("omega", "zeta", "lam", "abar"):
            d[k], d[f"{k}_lo"], d[f"{k}_hi"] = f.theta[k], f.lo[k], f.hi[k]
            d[f"{k}_fixed"] = k in f.fixed
        d.update(
            {
                "U0_star": f.u0_star,
                "U0_star_lo": f.u0_star_lo,
                "U0_star_hi": f.u0_star_hi,
                "Q_star_mL_s": self.q_star_mL_s,
                "Q_star_lo": self.q_star_lo,
                "Q_star_hi": self.q_star_hi,
                "per_trial": [
                    {
                        "video": i.video,
                        "U0": tr.U0,
                        "Q_mL_s": i.Q_mL_s,
                        "closed": tr.closed,
                        "t_close_s": tr.t_close_s,
                        "t_close_model_s": tr.t_close_model_s,
                        "x_final": tr.x_final,
                        "x_minus_model": tr.x_minus_model,
                        "rms": tr.rms,
                        "misfit": tr.misfit,
                    }
                    for i, tr in zip(self.inputs, f.trials, strict=True)
                ],
                "observation": f.observation,
                "method": f.method,
                "misfit": f.misfit,
                "misfit_reasons": f.misfit_reasons,
                "bias": f.bias,
                "naive": f.theta_naive,
                "sigma": f.sigma,
                "sigma_estimated": f.sigma_estimated,
                "sigma_m": f.sigma_m,
                "tau_c_s": f.tau_c_s,
                "n_boot": f.n_boot,
                "n_boot_ok": f.n_boot_ok,
                "interval": (
                    "observed information (Wald, log scale)"
                    if f.method == "kalman"
                    else "basic bootstrap (log scale)"
                ),
                "sigma_trials": f.sigma_trials,
                "one_noise_p": f.one_noise_p,
                "omega_formula": self.cone["omega_formula"],
                "abar_geometry": self.cone["abar_geometry"],
                "si_route": {
                    k: getattr(self.si, k)
                    for k in (
                        "trial",
                        "hump",
                        "level",
                        "ratio",
                        "u0_star",
                        "abar",
                        "omega",
                        "lam",
                        "zeta",
                        "error",
                    )
                },
                "timing_s": self.timing_s,
            }
        )
        return _json_clean(d)


def _json_clean(o):
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, np.floating):
        return _json_clean(float(o))
    if isinstance(o, np.integer | np.bool_):
        return o.item()
    if isinstance(o, dict):
        return {k: _json_clean(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_json_clean(v) for v in o]
    return o


def _analyse_video(path: Path, closed_frac: float):
    """``(t, area, dS, s_ref, t_close)`` of a video with analyze-video's defaults."""
    from valvectl.app.process import keep_freed_memory
    from valvectl.video.analyze import analyze
    from valvectl.video.sources import open_source

    keep_freed_memory()
    with open_source(path) as src:
        res = analyze(src, closed_frac=closed_frac)
    return res.t, res.area_px2, res.dS_px2, res.setup.s_ref_px2, res.closure.t_close


def _flow_start(t: np.ndarray, q: np.ndarray) -> float:
    """First time the flow exceeds half its final mean (the last 20 % of the record)."""
    tail = q[t >= t[0] + 0.8 * (t[-1] - t[0])]
    half = 0.5 * float(np.nanmean(tail))
    above = np.flatnonzero(q > half)
    if not half > 0 or not above.size:
        raise DataError("no flow start found in the sensors (Q never rises)")
    return float(t[above[0]])


def _load_trial(row, table: Path, cfg: IdentifyConfig, flow_scale: float) -> TrialInput:
    from valvectl.fit.identify import x_from_area, x_from_dS
    from valvectl.io.trial_table import read_sensors_flow, read_video_h5

    where = f"{table}:line {row.line}"
    try:
        if row.is_h5:
            vs = read_video_h5(row.video)
            t, area, dS, s_ref0 = vs.t, vs.area, vs.dS, vs.s_ref
            t_close = float(vs.closure_t[0]) if vs.closure_t.size else float("nan")
        else:
            t, area, dS, s_ref0, t_close = _analyse_video(row.video, cfg.closed_frac)
    except DataError as exc:
        raise DataError(f"{where}: video {row.video}: {exc}") from None
    except (OSError, ValueError, RuntimeError) as exc:
        raise DataError(
            f"{where}: video {row.video}: cannot be read ({exc.__class__.__name__}: {exc})"
        ) from None
    sig_q = float("nan")
    t0 = row.t0_s
    if row.sensors is not None:
        try:
            ts, qs = read_sensors_flow(row.sensors)
            if t0 is None:
                t0 = _flow_start(ts, qs)
        except DataError as exc:
            raise DataError(f"{where}: sensors {row.sensors}: {exc}") from None
        after = qs[ts >= t0]
        if after.size < 2 or not np.nanmean(after) > 0:
            raise DataError(f"{where}: sensors {row.sensors}: no positive flow after t0 = {t0:g} s")
        Q = float(np.nanmean(after))
        sig_q = float(np.nanstd(after) / Q)
    else:
        Q = float(row.q_mL_s)
    t = np.asarray(t, float)
    area = np.asarray(area, float)
    if t0 is None:
        if not np.nanmin(t) < 0:
            raise DataError(
                f"{where}: t0_s is empty and neither a sensors file nor the "
                f"video {row.video} (no pre-trigger frames) gives the flow start"
            )
        t0 = 0.0  # the camera trigger (frame 0 at t = 0, pre-trigger frames before it)
    if not (t.min() <= t0 < t.max()):
        raise DataError(
            f"{where}: video {row.video}: t0_s = {t0:g} s is outside the "
            f"video ({t.min():g} .. {t.max():g} s)"
        )
    pre = np.isfinite(area) & (t < t0)
    s_ref = float(np.median(area[pre])) if pre.any() else float(s_ref0)
    if not s_ref > 0:
        raise DataError(f"{where}: video {row.video}: no orifice area at rest")
    if cfg.observation == "sqrt":
        x = x_from_area(area, s_ref)
    else:
        x = x_from_dS(dS, s_ref)
    return TrialInput(
        name=row.video.stem,
        video=str(row.video),
        line=row.line,
        Q_mL_s=Q,
        t0_s=float(t0),
        q=flow_scale * Q,
        t_video=t,
        x_video=x,
        t_close_video=float(t_close),
        sigma_Q=sig_q,
    )


def run_identify(
    table: str | Path,
    cone_path: str | Path,
    cfg: IdentifyConfig = IdentifyConfig(),
    reporter: Reporter = SILENT,
) -> IdentifyOutcome:
    from valvectl.config import load_cone
    from valvectl.fit.identify import FitOptions, TrialData, identify, si_route
    from valvectl.io.trial_table import read_trial_table
    from valvectl.sim.params import from_cone

    cfg.validate()
    table = Path(table)
    rows = read_trial_table(table)
    cone = load_cone(cone_path)
    cp = from_cone(cone)
    g = cone.geometry
    flow_scale = 1e3 / (math.pi * g.r_b_mm**2 * g.length_mm)
    timing: dict = {}
    t_a = time.perf_counter()
    inputs = []
    with reporter.progress(len(rows), "analyse trials") as advance:
        for row in rows:
            inputs.append(_load_trial(row, table, cfg, flow_scale))
            advance(1)
    timing["analysis"] = time.perf_counter() - t_a
    trials = []
    for i in inputs:
        rel = i.t_video - i.t0_s
        keep = rel >= 0
        tc = i.t_close_video - i.t0_s if np.isfinite(i.t_close_video) else float("nan")
        if np.isfinite(tc) and tc < 0:
            raise DataError(
                f"{table}:line {i.line}: video {i.video} closes before the flow "
                f"starts (closure at {i.t_close_video:g} s, t0 = {i.t0_s:g} s)"
            )
        trials.append(TrialData(name=i.name, t=rel[keep], x=i.x_video[keep], q=i.q, t_close=tc))
    fixed = {}
    if cfg.omega is not None:
        fixed["omega"] = cfg.omega
    elif cfg.omega_from_cone:
        fixed["omega"] = cp.omega_per_s
    if cfg.abar is not None:
        fixed["abar"] = cfg.abar
    elif cfg.abar_from_geometry:
        fixed["abar"] = cp.abar
    if cfg.zeta is not None:
        fixed["zeta"] = cfg.zeta
    if cfg.lam is not None:
        fixed["lam"] = cfg.lam
    sigma = cfg.sigma
    sig_q = np.array([i.sigma_Q for i in inputs])
    if sigma is None and np.all(np.isfinite(sig_q)):
        sigma = float(np.mean(sig_q))
        reporter.info(
            f"flow noise from the sensors: sigma = {sigma:.4f} (relative RMS of Q "
            "after the flow start)"
        )
    opts = FitOptions(
        observation=cfg.observation,
        closed_frac=cfg.closed_frac,
        fixed=fixed,
        start={"omega": cp.omega_per_s, "abar": cp.abar},
        sigma=sigma,
        tau_c_s=cfg.tau_c_s,
        n_boot=cfg.n_boot,
        seed=cfg.seed,
        interval_scale=cfg.interval_scale,
        method=cfg.method,
        abar_geometry=cp.abar,
        omega_formula=cp.omega_per_s,
        geometry_tol=cfg.geometry_tol,
        formula_tol=cfg.formula_tol,
        gain_sd=cfg.gain_sd,
    )
    t_f = time.perf_counter()
    n_ticks = cfg.n_boot + 1 if cfg.method == "wls" else 1
    with reporter.progress(n_ticks, "fit + bootstrap" if cfg.method == "wls" else "fit") as advance:
        try:
            res = identify(trials, opts, progress=advance)
        except ValueError as exc:
            raise DataError(f"{table}: the fit failed: {exc}") from None
    timing["fit"] = time.perf_counter() - t_f
    t_s = time.perf_counter()
    si = si_route(trials, cp.omega_per_s, cp.abar)
    timing["si_route"] = time.perf_counter() - t_s
    if res.sigma_estimated:
        how = "the likelihood" if res.method == "kalman" else "the residuals"
        reporter.info(f"flow noise estimated from {how}: sigma = {res.sigma:.4f}")
    for r in res.misfit_reasons:
        reporter.warn(f"misfit: {r}")
    if si.error:
        reporter.warn(f"SI route: {si.error}")
    qs = res.omega_u0_star / flow_scale
    paths = (
        [str(table), str(cone_path)]
        + [i.video for i in inputs]
        + [str(r.sensors) for r in rows if r.sensors is not None]
    )
    return IdentifyOutcome(
        fit=res,
        si=si,
        inputs=inputs,
        cone={
            "omega_formula": cp.omega_per_s,
            "abar_geometry": cp.abar,
            "r_b_mm": g.r_b_mm,
            "length_mm": g.length_mm,
        },
        flow_scale=flow_scale,
        q_star_mL_s=qs,
        q_star_lo=res.omega_u0_star_lo / flow_scale,
        q_star_hi=res.omega_u0_star_hi / flow_scale,
        timing_s=timing,
        input_paths=paths,
    )


# ------------------------------------------------------------------ synth trials
@dataclass(frozen=True)
class SynthTrials:
    out: Path
    n_trials: int
    u0_star: float
    q_star_mL_s: float


def synth_trials(
    out: str | Path,
    *,
    seed: int = 3,
    preset: str = "sample",
    cone: str | Path = "configs/cone_alpha10.toml",
    sigma: float | None = None,
    reporter: Reporter = SILENT,
) -> SynthTrials:
    """Synthetic identification trials with known truth (:mod:`valvectl.synth.trials`):
    one MJPG AVI per trial, trials.csv, truth.json, README.md and SHA256SUMS in ``out``;
    the same seed gives identical files."""
    import dataclasses
    import hashlib

    from valvectl.config import load_cone
    from valvectl.io.atomic import write_text_atomic
    from valvectl.io.images import write_avi_mjpg
    from valvectl.synth.trials import PRESETS, draw, readme_text, render, table_csv, truth_json

    if preset not in PRESETS:
        raise ConfigError(f"option --preset = {preset!r}: expected {' or '.join(PRESETS)}")
    design = PRESETS[preset]
    if sigma is not None:
        design = dataclasses.replace(design, sigma=sigma)
    c = load_cone(cone)
    drawn = draw(design, c.geometry.r_b_mm, c.geometry.length_mm, seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with reporter.progress(len(drawn.trials), "synth trials") as advance:
        for tr, x in zip(drawn.trials, drawn.x_true, strict=True):
            r = render(tr, x, design)
            write_avi_mjpg(
                out / f"{tr.name}.avi", r.frames, design.fps, quality=design.jpeg_quality
            )
            advance(1)
    write_text_atomic(out / "trials.csv", table_csv(drawn.trials))
    write_text_atomic(out / "truth.json", truth_json(drawn, str(cone), seed))
    write_text_atomic(out / "README.md", readme_text(drawn, seed, preset))
    sums = [
        f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.name}"
        for p in sorted(out.iterdir())
        if p.is_file() and p.name != "SHA256SUMS"
    ]
    write_text_atomic(out / "SHA256SUMS", "\n".join(sums) + "\n")
    return SynthTrials(out, len(drawn.trials), drawn.u0_star, drawn.q_star_mL_s)
