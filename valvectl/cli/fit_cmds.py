"""CLI: ``fit-wait`` (Fréchet fits of waiting times) and ``identify`` (the oscillator's
parameters from trial videos and flows).

Parse the options, call :mod:`valvectl.app.fits` / :mod:`valvectl.app.identify`, print a
table (stderr) / JSON (stdout). Option help: the ``Options:`` block of each docstring.
"""

from __future__ import annotations

from pathlib import Path

import typer

from valvectl.cli._common import A, O, choice, emit_json, info, register, reporter, values, warn

CI = choice("CI", "profile", "wald")
#: how the runs that did not diverge by t_max enter the fit (docs/frechet.md)
Likelihood = choice("Likelihood", "censored", "diverged", "truncated")
Observation = choice("Observation", "sqrt", "linear")
IdentifyMethod = choice("IdentifyMethod", "kalman", "wls")


def register_all(app: typer.Typer) -> None:
    register(app, fit_wait, identify)


def fit_wait(
    sim: Path = A(..., metavar="SIM.h5"),
    json_out: bool = O(False, "--json"),
    out: Path | None = O(None, "--out", help="Write /fit/... to this HDF5 file."),
    u0_star: float | None = O(None, "--u0-star"),
    min_observed: int = O(10, "--min-observed", min=2),
    ci: CI = O(CI.profile, "--ci"),
    level: float = O(0.95, "--level", help="Confidence level of the intervals."),
    distance_range: str | None = O(None, "--distance-range"),
    likelihood: Likelihood = O(Likelihood.censored, "--likelihood"),
    diverged_only: bool = O(False, "--diverged-only", help="Same as --likelihood diverged."),
) -> None:
    """Fréchet (inverse-Weibull, loc 0) maximum-likelihood fit of the waiting times per U0,
    right-censored runs (t_wait = inf, i.e. no divergence before t_max) included; 95%
    intervals; the plateau a* and exponent p of (a - a*) = K [(U0-U0*)/U0*]^p; the mode
    s (a/(1+a))^(1/a) against the noise-free waiting time t_laminar.

    Example: valvectl fit-wait w.h5 --json --out fits.h5

    Options:
      SIM.h5: HDF5 file written by `valvectl simulate` (/sim).
      --u0-star: Threshold U0* (default: /sim attribute U0_star, else computed by the
        simulator's threshold function).
      --min-observed: Fewer uncensored runs than this at a U0 -> no fit there (NaN).
      --ci: Interval method: profile (profile likelihood) or wald (observed information on
        log a, log s).
      --distance-range: DMIN:DMAX: use only these (U0-U0*)/U0* for the a*/p power law
        (every U0 is still fitted). Default: all U0 above U0*.
      --likelihood: How runs that did not diverge by t_max enter: censored (default),
        diverged (dropped: the diverged runs as a complete sample, the SI's apparent
        choice) or truncated (dropped: the law conditioned on t < t_max).
    """
    kw = values(locals(), "json_out")
    from valvectl.app.fits import fit_wait as run
    from valvectl.app.fits import parse_distance_range

    kw["distance_range"] = parse_distance_range(distance_range)
    r = run(**kw, reporter=reporter())
    info(r.as_table())
    if out is not None:
        info(f"wrote {out}")
    if json_out:
        emit_json(r.as_json())


def identify(
    trials: Path = A(..., help="Trial table (CSV: video, Q_mL_s|sensors, t0_s)."),
    cone: Path = O(..., "--cone"),
    out: Path = O(None, "--out"),
    json_out: bool = O(False, "--json"),
    plot: Path = O(None, "--plot"),
    observation: Observation = O(Observation.sqrt, "--observation"),
    omega: float = O(None, "--omega", help="Fix omega (1/s) instead of fitting."),
    omega_from_cone: bool = O(False, "--omega-from-cone"),
    zeta: float = O(None, "--zeta", help="Fix zeta."),
    lam: float = O(None, "--lambda", help="Fix lambda."),
    abar: float = O(None, "--abar", help="Fix abar."),
    abar_from_geometry: bool = O(False, "--abar-from-geometry"),
    sigma: float = O(None, "--sigma", min=0.0, max=0.99),
    tau_c_s: float = O(0.5, "--tau-c-s", min=1e-6),
    method: IdentifyMethod = O(IdentifyMethod.kalman, "--method"),
    bootstrap: int = O(60, "--bootstrap", min=0, max=10000),
    interval_scale: float = O(None, "--interval-scale", min=1.0, max=5.0),
    geometry_tol: float = O(0.10, "--geometry-tol", min=0.0, max=10.0),
    formula_tol: float = O(0.15, "--formula-tol", min=0.0, max=10.0),
    gain_sd: float = O(0.02, "--gain-sd", min=0.0, max=1.0),
    seed: int = O(0, "--seed", min=0, help="Seed of the bootstrap's noise."),
) -> None:
    """Identify the oscillator (main text, Eq. 3) from trial videos and flows: fit the
    model started at rest at each trial's flow start to all trials' x(t) jointly, omega
    (1/s), zeta, lambda, abar with 95% intervals (default: maximum likelihood with an
    extended Kalman filter over the OU flow noise, intervals from the observed
    information; --method wls: weighted least squares + parametric bootstrap), U0_star
    and the threshold flow Q_star (mL/s), and per trial U0, closure, x_final, RMS
    residual and a misfit flag; beside it the SI's own route (hump/level ratio ->
    calibrate). TRIALS.csv columns: video (a video or an
    analyze-video HDF5, relative to the table), Q_mL_s or sensors (ingest HDF5), t0_s.
    docs/identify.md.

    Example: valvectl identify sample_data/trials/trials.csv --cone
    configs/cone_alpha10.toml --json

    Options:
      --cone: Cone file (TOML): r_b, L for U0 = Q/(pi r_b^2)/(omega L); start values of
        omega and abar.
      --out: Output HDF5 (parameters, intervals, per-trial data and model curves, bootstrap
        replicates).
      --plot: Identification figure (PNG): measured x(t) with the model, residuals, levels
        vs x-(U0), bootstrap.
      --observation: x from the area: sqrt (x = 1 - sqrt(S/S_ref), uniform contraction) or
        linear (x = dS/(2 S_ref), the paper's dS ~ 2 pi r_o h).
      --omega-from-cone: Fix omega to the cone file's formula value.
      --abar-from-geometry: Fix abar = alpha L / r_o of the cone.
      --sigma: OU flow noise (RMS/U0) (default: from the sensors, else estimated jointly
        with the parameters (kalman) or from the residuals (wls)).
      --tau-c-s: OU correlation time of the flow noise (s).
      --method: kalman (prediction-error likelihood of the noisy model; default) or wls
        (deterministic weighted least squares + parametric bootstrap).
      --bootstrap: wls: bootstrap replicates (0: no intervals); kalman: draws from the
        intervals' normal law for the figures (0: none).
      --interval-scale: Widen the interval half-widths (default 1.0 for kalman, 1.5 for
        wls, whose raw bootstrap under-covers: docs/identify.md).
      --geometry-tol: Relative tolerance of abar = alpha L / r_o: a fitted abar whose
        interval misses it by more is flagged (wrong r_b or flow calibration).
      --formula-tol: Relative tolerance of the cone formula's omega for the same check.
      --gain-sd: kalman: relative uncertainty of the video's x gain (segmentation),
        added to the lambda and abar intervals: x -> g x maps (lambda, abar) -> (g
        lambda, g abar) exactly, so the data cannot measure it (docs/identify.md).
    """
    kw = values(locals(), "trials", "cone", "out", "json_out", "plot", "bootstrap")
    from valvectl.app.identify import IdentifyConfig, run_identify

    cfg = IdentifyConfig(**kw, n_boot=bootstrap)
    res = run_identify(trials, cone, cfg, reporter())
    res.write(cfg, out=out, plot=plot)
    info("\n".join(res.summary_lines()))
    if res.fit.misfit:
        warn("the model does not describe these data (misfit): do not use these numbers")
    if json_out:
        emit_json(res.to_json())
