"""``valvectl identify`` (the oscillator's parameters from trial videos and flows) and
``valvectl synth trials`` (synthetic trials with known truth). Thin shell over
:mod:`valvectl.app.identify` and :mod:`valvectl.synth.trials`."""

from __future__ import annotations

import enum
from pathlib import Path

import typer

from valvectl.cli._common import emit_json, info, reporter, synth_app, warn
from valvectl.errors import ConfigError


class Observation(enum.StrEnum):
    sqrt = "sqrt"
    linear = "linear"


class Preset(enum.StrEnum):
    sample = "sample"
    bench = "bench"


_HELP = (
    "Identify the oscillator (main text, Eq. 3) from trial videos and flows: fit the "
    "model started at rest at each trial's flow start to all trials' x(t) jointly, "
    "omega (1/s), zeta, lambda, abar with 95% intervals (parametric bootstrap that "
    "re-simulates the noisy model), U0_star and the threshold flow Q_star (mL/s), and per "
    "trial U0, closure, x_final, RMS residual and a misfit flag; beside it the SI's own "
    "route (hump/level ratio -> calibrate). TRIALS.csv columns: video (a video or an "
    "analyze-video HDF5, relative to the table), Q_mL_s or sensors (ingest HDF5), t0_s. "
    "docs/identify.md.\n\n"
    "Example: valvectl identify sample_data/trials/trials.csv --cone "
    "configs/cone_alpha10.toml --json"
)


def identify(
    trials: Path = typer.Argument(..., help="Trial table (CSV: video, Q_mL_s|sensors, t0_s)."),
    cone: Path = typer.Option(..., "--cone", help="Cone file (TOML): r_b, L for U0 = "
                              "Q/(pi r_b^2)/(omega L); start values of omega and abar."),
    out: Path = typer.Option(None, "--out", help="Output HDF5 (parameters, intervals, "
                             "per-trial data and model curves, bootstrap replicates)."),
    json_out: bool = typer.Option(False, "--json", help="Print the results as one JSON "
                                  "object on stdout."),
    plot: Path = typer.Option(None, "--plot", help="Identification figure (PNG): measured "
                              "x(t) with the model, residuals, levels vs x-(U0), bootstrap."),
    observation: Observation = typer.Option(Observation.sqrt, "--observation",
                                            help="x from the area: sqrt (x = 1 - "
                                            "sqrt(S/S_ref), uniform contraction) or linear "
                                            "(x = dS/(2 S_ref), the paper's dS ~ 2 pi r_o h)."),
    omega: float = typer.Option(None, "--omega", help="Fix omega (1/s) instead of fitting."),
    omega_from_cone: bool = typer.Option(False, "--omega-from-cone",
                                         help="Fix omega to the cone file's formula value."),
    zeta: float = typer.Option(None, "--zeta", help="Fix zeta."),
    lam: float = typer.Option(None, "--lambda", help="Fix lambda."),
    abar: float = typer.Option(None, "--abar", help="Fix abar."),
    abar_from_geometry: bool = typer.Option(False, "--abar-from-geometry",
                                            help="Fix abar = alpha L / r_o of the cone."),
    sigma: float = typer.Option(None, "--sigma", min=0.0, max=0.99,
                                help="OU flow noise (RMS/U0) for the weights and the "
                                "bootstrap (default: from the sensors, else estimated "
                                "from the residuals)."),
    tau_c_s: float = typer.Option(0.5, "--tau-c-s", min=1e-6,
                                  help="OU correlation time of the flow noise (s)."),
    bootstrap: int = typer.Option(60, "--bootstrap", min=0, max=10000,
                                  help="Bootstrap replicates (0: no intervals)."),
    interval_scale: float = typer.Option(1.5, "--interval-scale", min=1.0, max=5.0,
                                         help="Widen the bootstrap half-widths (the raw "
                                         "bootstrap under-covers: docs/identify.md)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the bootstrap's noise."),
) -> None:
    import math

    from valvectl.app.identify import IdentifyConfig, run_identify

    for opt, v in (("--omega", omega), ("--zeta", zeta), ("--lambda", lam), ("--abar", abar)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ConfigError(f"option {opt} = {v}: expected a positive number")
    cfg = IdentifyConfig(observation=observation.value, omega=omega,
                         omega_from_cone=omega_from_cone, zeta=zeta, lam=lam, abar=abar,
                         abar_from_geometry=abar_from_geometry, sigma=sigma,
                         tau_c_s=tau_c_s, n_boot=bootstrap, seed=seed,
                         interval_scale=interval_scale)
    rep = reporter()
    res = run_identify(trials, cone, cfg, rep)
    if out is not None:
        import dataclasses

        from valvectl.io.identify_h5 import write_identify
        from valvectl.provenance import Provenance

        write_identify(out, res, Provenance.build(dataclasses.asdict(cfg), res.input_paths),
                       fit_data=res.fit_data())
    if plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from valvectl.io.identify_h5 import write_figure
        from valvectl.plotting.identify import identification_figure

        fig = plt.figure(figsize=(14, 6.5), layout="constrained")
        identification_figure(fig, res.plot_data())
        write_figure(plot, fig)
        plt.close(fig)
    _print(res)
    if json_out:
        emit_json(res.to_json())


def _print(res) -> None:
    f = res.fit
    for k, lab in (("omega", "omega (1/s)"), ("zeta", "zeta"), ("lam", "lambda"),
                   ("abar", "abar")):
        tag = " (fixed)" if k in f.fixed else f"  [{f.lo[k]:.4g}, {f.hi[k]:.4g}]"
        info(f"{lab:12s} {f.theta[k]:.4g}{tag}")
    info(f"{'U0_star':12s} {f.u0_star:.4g}  [{f.u0_star_lo:.4g}, {f.u0_star_hi:.4g}]   "
         f"Q_star = {res.q_star_mL_s:.4g} mL/s  [{res.q_star_lo:.4g}, {res.q_star_hi:.4g}]")
    info(f"omega from the cone formula: {res.cone['omega_formula']:.4g} /s; abar from the "
         f"geometry: {res.cone['abar_geometry']:.4g}; flow noise sigma = {f.sigma:.3g}"
         f"{' (estimated)' if f.sigma_estimated else ''}")
    for i, tr in zip(res.inputs, f.trials, strict=True):
        tc = f"closes {tr.t_close_s:.3f} s (model {tr.t_close_model_s:.3f})" if tr.closed \
            else f"open, x_final {tr.x_final:.4f} (model x- {tr.x_minus_model:.4f})"
        info(f"  {Path(i.video).name}: U0 = {tr.U0:.4f}, {tc}, rms {tr.rms:.4f}"
             f"{'  MISFIT' if tr.misfit else ''}")
    s = res.si
    if s.error:
        info(f"SI route: {s.error}")
    else:
        info(f"SI route ({s.trial}): hump {s.hump:.4f} / level {s.level:.4f} = R "
             f"{s.ratio:.3f}, U0_star {s.u0_star:.4f} -> lambda {s.lam:.4g}, zeta {s.zeta:.4g}")
    if f.misfit:
        warn("the model does not describe these data (misfit): do not use these numbers")


_SYNTH_HELP = (
    "Synthetic identification trials with known truth: videos whose orifice contracts "
    "uniformly by h = r_o x(omega (t - t0)) from one run of Eq. 3 with OU flow noise "
    "(imaging effects of synth video), a trial table trials.csv (video, Q_mL_s, t0_s) for "
    "identify, truth.json (parameters, U0*, x(t) per frame, closure frames), README.md and "
    "SHA256SUMS. "
    "The same seed gives identical files (valvectl.synth.trials).\n\n"
    "Example: valvectl synth trials --out sample_data/trials --seed 3"
)


def synth_trials(
    out: Path = typer.Option(..., "--out", help="Output folder."),
    seed: int = typer.Option(3, "--seed", min=0, max=2**40 - 1,
                             help="Random seed (model noise and rendering)."),
    preset: Preset = typer.Option(Preset.sample, "--preset",
                                  help="sample: 6 trials x 120 frames, 80 px (git); "
                                  "bench: 7 trials x 500 frames, 240 px."),
    cone: Path = typer.Option(Path("configs/cone_alpha10.toml"), "--cone",
                              help="Cone file (r_b, L: flows of the trials)."),
    sigma: float = typer.Option(None, "--sigma", min=0.0, max=0.5,
                                help="OU flow noise RMS/U0 (default: the preset's 0.02)."),
) -> None:
    import dataclasses

    from valvectl.config import load_cone
    from valvectl.io.atomic import write_text_atomic
    from valvectl.io.images import write_avi_mjpg
    from valvectl.synth.trials import (
        PRESETS,
        draw,
        readme_text,
        render,
        table_csv,
        truth_json,
    )

    design = PRESETS[preset.value]
    if sigma is not None:
        design = dataclasses.replace(design, sigma=sigma)
    c = load_cone(cone)
    drawn = draw(design, c.geometry.r_b_mm, c.geometry.length_mm, seed)
    out.mkdir(parents=True, exist_ok=True)
    from valvectl.cli._common import progress

    with progress(len(drawn.trials), "synth trials") as advance:
        for tr, x in zip(drawn.trials, drawn.x_true, strict=True):
            r = render(tr, x, design)
            write_avi_mjpg(out / f"{tr.name}.avi", r.frames, design.fps,
                           quality=design.jpeg_quality)
            advance(1)
    write_text_atomic(out / "trials.csv", table_csv(drawn.trials))
    write_text_atomic(out / "truth.json", truth_json(drawn, str(cone), seed))
    write_text_atomic(out / "README.md", readme_text(drawn, seed, preset.value))
    import hashlib

    sums = [f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.name}"
            for p in sorted(out.iterdir()) if p.is_file() and p.name != "SHA256SUMS"]
    write_text_atomic(out / "SHA256SUMS", "\n".join(sums) + "\n")
    info(f"wrote {len(drawn.trials)} trials to {out} (U0* = {drawn.u0_star:.4f}, Q* = "
         f"{drawn.q_star_mL_s:.3f} mL/s)")


def register(app: typer.Typer) -> None:
    app.command("identify", help=_HELP)(identify)
    synth_app.command("trials", help=_SYNTH_HELP)(synth_trials)
