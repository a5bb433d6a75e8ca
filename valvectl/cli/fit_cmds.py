"""``valvectl fit-wait``: Fréchet fits of simulated (or measured) waiting times.

Parse the options, call :func:`valvectl.app.fits.fit_wait`, print a table (stderr) /
JSON (stdout).
"""

from __future__ import annotations

import enum
import math
from pathlib import Path

import typer

from valvectl.cli._common import emit_json, info, reporter
from valvectl.errors import ConfigError

_HELP = (
    "Fréchet (inverse-Weibull, loc 0) maximum-likelihood fit of the waiting times per U0, "
    "right-censored runs (t_wait = inf, i.e. no divergence before t_max) included; 95% "
    "intervals; the plateau a* and exponent p of (a - a*) = K [(U0-U0*)/U0*]^p; the mode "
    "s (a/(1+a))^(1/a) against the noise-free waiting time t_laminar.\n\n"
    "Example: valvectl fit-wait w.h5 --json --out fits.h5"
)


class CI(enum.StrEnum):
    profile = "profile"
    wald = "wald"


class Likelihood(enum.StrEnum):
    """How the runs that did not diverge by t_max enter the fit (docs/frechet.md)."""

    censored = "censored"
    diverged = "diverged"
    truncated = "truncated"


_LIK_TEXT = {"censored": "right-censored",
             "diverged": "dropped; the diverged runs fitted as a complete sample",
             "truncated": "dropped; the diverged runs fitted conditioned on t < t_max"}


def _distance_range(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        lo_s, hi_s = text.split(":")
        return (float(lo_s) if lo_s.strip() else -math.inf,
                float(hi_s) if hi_s.strip() else math.inf)
    except ValueError:
        raise ConfigError(f"option --distance-range = {text!r}: expected DMIN:DMAX (either "
                          "may be empty)") from None


def _fmt(x, spec=".4g"):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x, spec)


def _table(r) -> str:
    res, t_units = r.fit, r.t_units
    t_units = "tau" if t_units in ("1", "") else t_units  # simulator times: tau = omega t
    head = (f"{'U0':>8} {'distance':>9} {'n':>6} {'n_cens':>6}  {'a [lo, hi]':<24} "
            f"{'s [lo, hi] (' + t_units + ')':<28} {'mode':>8} {'t_laminar':>9} {'KS':>6}")
    lines = [head]
    for i, f in enumerate(res.fits):
        a = f"{_fmt(f.a)} [{_fmt(f.a_lo)}, {_fmt(f.a_hi)}]"
        s = f"{_fmt(f.s)} [{_fmt(f.s_lo)}, {_fmt(f.s_hi)}]"
        line = (f"{res.U0[i]:>8.5g} {res.distance[i]:>9.4g} {f.n:>6d} {f.n_censored:>6d}  "
                f"{a:<24} {s:<28} {_fmt(f.mode):>8} {_fmt(res.t_laminar[i]):>9} "
                f"{_fmt(f.ks, '.3f'):>6}")
        if f.reason:
            line += f"  ({f.reason})"
        lines.append(line)
    pl = res.powerlaw
    if pl.reason:
        lines.append(f"a* / p: not fitted ({pl.reason})")
    else:
        lines.append(
            f"a* = {pl.a_star:.4g} [{pl.a_star_lo:.4g}, {pl.a_star_hi:.4g}]   "
            f"p = {pl.p:.3g} [{pl.p_lo:.3g}, {pl.p_hi:.3g}]   K = {pl.K:.4g}   "
            f"chi2/dof = {pl.chi2_red:.3g}   (n = {pl.n_points} U0 above U0*)")
    if math.isfinite(pl.a_star_p15):
        lines.append(f"with p fixed to 3/2: a* = {pl.a_star_p15:.4g} "
                     f"[{pl.a_star_p15_lo:.4g}, {pl.a_star_p15_hi:.4g}]")
    ml = res.mode_log
    if ml is not None and not ml.reason:
        lines.append(f"mode - t_laminar = c0 + c1 ln d: c1 = {ml.c1:.4g} [{ml.c1_lo:.4g}, "
                     f"{ml.c1_hi:.4g}] per e-fold of d, c0 = {ml.c0:.4g}, "
                     f"chi2/dof = {ml.chi2_red:.3g} (n = {ml.n_points})")
    lines.append(f"likelihood: {res.likelihood} (runs not diverged by t_max: "
                 + _LIK_TEXT[res.likelihood] + ")")
    lines.append(f"U0* = {res.U0_star:.6g} ({r.u0_star.source}); "
                 f"intervals: {res.ci_method}, level {res.level:g}; paper: a* ~ 5.6, p = 3/2")
    return "\n".join(lines)


def fit_wait(
    sim: Path = typer.Argument(..., metavar="SIM.h5",
                               help="HDF5 file written by `valvectl simulate` (/sim)."),
    json_out: bool = typer.Option(False, "--json", help="Print the results as one JSON "
                                  "object on stdout."),
    out: Path | None = typer.Option(None, "--out", help="Write /fit/... to this HDF5 file."),
    u0_star: float | None = typer.Option(
        None, "--u0-star", help="Threshold U0* (default: /sim attribute U0_star, else "
        "computed by the simulator's threshold function)."),
    min_observed: int = typer.Option(10, "--min-observed", min=2, help="Fewer uncensored "
                                     "runs than this at a U0 -> no fit there (NaN)."),
    ci: CI = typer.Option(CI.profile, "--ci", help="Interval method: profile (profile "
                          "likelihood) or wald (observed information on log a, log s)."),
    level: float = typer.Option(0.95, "--level", help="Confidence level of the intervals."),
    distance_range: str | None = typer.Option(
        None, "--distance-range", help="DMIN:DMAX: use only these (U0-U0*)/U0* for the "
        "a*/p power law (every U0 is still fitted). Default: all U0 above U0*."),
    likelihood: Likelihood = typer.Option(
        Likelihood.censored, "--likelihood", help="How runs that did not diverge by t_max "
        "enter: censored (default), diverged (dropped: the diverged runs as a complete "
        "sample, the SI's apparent choice) or truncated (dropped: the law conditioned on "
        "t < t_max)."),
    diverged_only: bool = typer.Option(False, "--diverged-only",
                                       help="Same as --likelihood diverged."),
) -> None:
    """Fréchet fit of waiting times with right-censored runs (see --help text above)."""
    from valvectl.app.fits import fit_wait as run

    lik = likelihood.value
    if diverged_only:
        if lik not in ("censored", "diverged"):
            raise ConfigError(f"option --diverged-only contradicts --likelihood {lik}")
        lik = "diverged"
    r = run(sim, u0_star=u0_star, min_observed=min_observed, ci=ci.value, level=level,
            distance_range=_distance_range(distance_range), likelihood=lik, out=out,
            reporter=reporter())
    info(_table(r))  # info prints literally
    if out is not None:
        info(f"wrote {out}")
    if json_out:
        emit_json(r.as_json())


def register(app: typer.Typer) -> None:
    app.command("fit-wait", help=_HELP)(fit_wait)
