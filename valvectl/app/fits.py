"""The waiting-time fit family: ``fit-wait`` (Fréchet fits of simulated or measured
waiting times, right-censored runs included; the plateau power law; the mode shift).

Reads ``/sim`` through :func:`valvectl.io.sim_h5.read_sim`, writes ``/fit`` through
:func:`valvectl.io.fit_h5.write_fit_wait`; nothing prints (``reporter``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from valvectl.app.report import SILENT, Reporter
from valvectl.app.runner import U0Star, lookup_u0_star, sim_params
from valvectl.errors import ConfigError, DataError

CI_METHODS = ("profile", "wald")


def _num(x):
    """JSON-friendly float: NaN -> None (unknown); inf stays (written as "inf")."""
    if x is None:
        return None
    x = float(x)
    return None if math.isnan(x) else x


def laminar_from_simulator(
    U0: np.ndarray, attrs: Mapping[str, Any]
) -> tuple[np.ndarray | None, str]:
    """Noise-free waiting times from :func:`valvectl.sim.laminar_wait` with the file's
    t_max, dt, x_div and method, or ``(None, reason)``."""
    params, why = sim_params(attrs)
    if params is None:
        return None, f"missing (not in the file; {why})"
    if "t_max" not in attrs:
        return None, "missing (not in the file, which also lacks t_max)"
    from valvectl.sim import laminar_wait

    m = attrs.get("method")
    try:
        kw: dict[str, Any] = {k: float(attrs[k]) for k in ("t_max", "dt", "x_div") if k in attrs}
        if isinstance(m, str | bytes):
            kw["method"] = m.decode() if isinstance(m, bytes) else m
        tl = np.asarray(laminar_wait(U0, params, **kw), dtype=float)
    except (ValueError, TypeError, OverflowError) as exc:
        return None, f"missing (valvectl.sim.laminar_wait failed: {exc})"
    return tl, "computed with valvectl.sim.laminar_wait"


_LIK_TEXT = {
    "censored": "right-censored",
    "diverged": "dropped; the diverged runs fitted as a complete sample",
    "truncated": "dropped; the diverged runs fitted conditioned on t < t_max",
}


def _fmt(x, spec=".4g") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x, spec)


def parse_distance_range(text: str | None) -> tuple[float, float] | None:
    """``--distance-range DMIN:DMAX`` (either may be empty) -> (lo, hi)."""
    if text is None:
        return None
    try:
        lo_s, hi_s = text.split(":")
        return (
            float(lo_s) if lo_s.strip() else -math.inf,
            float(hi_s) if hi_s.strip() else math.inf,
        )
    except ValueError:
        raise ConfigError(
            f"option --distance-range = {text!r}: expected DMIN:DMAX (either may be empty)"
        ) from None


@dataclass
class FitWaitResult:
    """The fits (:class:`valvectl.fit.frechet.WaitFitResult`), the ``U0*`` used, where
    ``t_laminar`` came from, the time unit of the input and the configuration."""

    fit: Any
    u0_star: U0Star
    t_laminar_source: str
    t_units: str
    config: dict[str, Any]
    out: Path | None = None

    def summary(self) -> dict[str, Any]:
        from valvectl.io.fit_h5 import powerlaw_summary

        return powerlaw_summary(self.fit.powerlaw)

    def mode_shift_log(self) -> dict[str, Any] | None:
        ml = self.fit.mode_log
        if ml is None:
            return None
        d = {k: (_num(v) if isinstance(v, float) else v) for k, v in ml.as_dict().items()}
        d["reason"] = d["reason"] or None
        return d

    def as_table(self) -> str:
        """The human table of ``valvectl fit-wait``: one row per U0, the power law, the
        mode shift, the likelihood and the U0* used."""
        res, t_units = self.fit, self.t_units
        t_units = "tau" if t_units in ("1", "") else t_units  # simulator times: tau = omega t
        head = (
            f"{'U0':>8} {'distance':>9} {'n':>6} {'n_cens':>6}  {'a [lo, hi]':<24} "
            f"{'s [lo, hi] (' + t_units + ')':<28} {'mode':>8} {'t_laminar':>9} "
            f"{'KS':>6}"
        )
        lines = [head]
        for i, f in enumerate(res.fits):
            a = f"{_fmt(f.a)} [{_fmt(f.a_lo)}, {_fmt(f.a_hi)}]"
            s = f"{_fmt(f.s)} [{_fmt(f.s_lo)}, {_fmt(f.s_hi)}]"
            line = (
                f"{res.U0[i]:>8.5g} {res.distance[i]:>9.4g} {f.n:>6d} "
                f"{f.n_censored:>6d}  {a:<24} {s:<28} {_fmt(f.mode):>8} "
                f"{_fmt(res.t_laminar[i]):>9} {_fmt(f.ks, '.3f'):>6}"
            )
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
                f"chi2/dof = {pl.chi2_red:.3g}   (n = {pl.n_points} U0 above U0*)"
            )
        if math.isfinite(pl.a_star_p15):
            lines.append(
                f"with p fixed to 3/2: a* = {pl.a_star_p15:.4g} "
                f"[{pl.a_star_p15_lo:.4g}, {pl.a_star_p15_hi:.4g}]"
            )
        ml = res.mode_log
        if ml is not None and not ml.reason:
            lines.append(
                f"mode - t_laminar = c0 + c1 ln d: c1 = {ml.c1:.4g} "
                f"[{ml.c1_lo:.4g}, {ml.c1_hi:.4g}] per e-fold of d, c0 = "
                f"{ml.c0:.4g}, chi2/dof = {ml.chi2_red:.3g} (n = {ml.n_points})"
            )
        lines.append(
            f"likelihood: {res.likelihood} (runs not diverged by t_max: "
            + _LIK_TEXT[res.likelihood]
            + ")"
        )
        lines.append(
            f"U0* = {res.U0_star:.6g} ({self.u0_star.source}); intervals: "
            f"{res.ci_method}, level {res.level:g}; paper: a* ~ 5.6, p = 3/2"
        )
        return "\n".join(lines)

    def as_json(self) -> dict[str, Any]:
        """The ``--json`` object: ``per_u0`` rows, the power law, U0* and sources."""
        res = self.fit
        per = []
        for i, f in enumerate(res.fits):
            d = {"U0": float(res.U0[i]), "distance": float(res.distance[i])}
            for k in ("a", "a_lo", "a_hi", "s", "s_lo", "s_hi", "mode", "mode_lo", "mode_hi", "ks"):
                d[k] = _num(getattr(f, k))
            d.update(
                n=f.n,
                n_censored=f.n_censored,
                t_laminar=_num(res.t_laminar[i]),
                reason=f.reason or None,
            )
            per.append(d)
        return {
            "per_u0": per,
            **{k: _num(v) if isinstance(v, float) else v for k, v in self.summary().items()},
            "U0_star": self.u0_star.value,
            "U0_star_source": self.u0_star.source,
            "t_laminar_source": self.t_laminar_source,
            "ci_method": res.ci_method,
            "level": res.level,
            "powerlaw_reason": res.powerlaw.reason or None,
            "mode_shift_log": self.mode_shift_log(),
            "likelihood": res.likelihood,
        }


#: largest |(U0 - U0*)/U0*| fitted (the plateau law's d^p overflows beyond ~1e100)
MAX_DISTANCE = 1e6
#: accepted --level (confidence level of the intervals)
LEVEL_RANGE = (0.01, 0.999999)


def fit_wait(
    sim: str | os.PathLike,
    *,
    u0_star: float | None = None,
    min_observed: int = 10,
    ci: str = "profile",
    level: float = 0.95,
    distance_range: tuple[float, float] | None = None,
    likelihood: str = "censored",
    diverged_only: bool = False,
    out: str | os.PathLike | None = None,
    root_attrs: Mapping[str, Any] | None = None,
    reporter: Reporter = SILENT,
) -> FitWaitResult:
    """Fréchet (inverse-Weibull, loc 0) maximum-likelihood fit per U0 of the waiting
    times in ``sim`` (a ``/sim`` file), censored runs included; ``U0*`` from
    ``u0_star``, the file's ``U0_star`` attribute or the simulator's threshold; the
    power law over ``distance_range`` (default: every U0 above U0*). ``likelihood``:
    ``censored`` (runs not diverged by t_max right-censored), ``diverged`` (dropped: the
    diverged runs as a complete sample, the SI's apparent choice) or ``truncated``
    (dropped: the law conditioned on t < t_max); docs/frechet.md. ``diverged_only``:
    ``likelihood="diverged"`` (the CLI's ``--diverged-only``)."""
    from valvectl.fit.frechet import fit_waiting_times
    from valvectl.io.sim_h5 import read_sim

    if diverged_only:
        if likelihood not in ("censored", "diverged"):
            raise ConfigError(f"option --diverged-only contradicts --likelihood {likelihood}")
        likelihood = "diverged"

    if ci not in CI_METHODS:
        raise ConfigError(f"option --ci = {ci!r}: expected profile or wald")
    if likelihood not in ("censored", "diverged", "truncated"):
        raise ConfigError(
            f"option --likelihood = {likelihood!r}: expected censored, diverged or truncated"
        )
    if not LEVEL_RANGE[0] <= level <= LEVEL_RANGE[1]:  # NaN fails too
        raise ConfigError(
            f"option --level = {level}: expected a number in "
            f"[{LEVEL_RANGE[0]:g}, {LEVEL_RANGE[1]:g}] (the intervals' "
            "confidence level; outside it the profile bounds are not found "
            "in float64)"
        )
    if min_observed < 2:
        raise ConfigError(f"option --min-observed = {min_observed}: expected >= 2")
    if u0_star is not None and not (math.isfinite(u0_star) and u0_star > 0):
        raise ConfigError(f"option --u0-star = {u0_star}: expected a number > 0")
    if distance_range is not None and not distance_range[0] < distance_range[1]:
        raise ConfigError(
            f"option --distance-range = {distance_range[0]:g}:{distance_range[1]:g}: DMIN >= DMAX"
        )
    data = read_sim(sim)
    us = lookup_u0_star(u0_star, data.attrs, path=sim)
    with np.errstate(over="ignore", invalid="ignore"):
        dist = (data.U0 - us.value) / us.value
    far = ~(np.abs(dist) <= MAX_DISTANCE)  # NaN and inf included
    if np.any(far):
        bad = float(data.U0[far][0])
        raise DataError(
            f"/sim/U0 = {bad:g} with U0* = {us.value:g} ({us.source}): the "
            f"distance (U0 - U0*)/U0* = {float(dist[far][0]):g} is beyond "
            f"+-{MAX_DISTANCE:g} (the a* + K d^p law overflows float64); "
            "expected U0 and U0* of the model's range",
            path=sim,
        )
    tl, tl_src = data.t_laminar, "/sim/t_laminar"
    if tl is None:
        tl, tl_src = laminar_from_simulator(data.U0, data.attrs)
        if tl is None:
            reporter.warn(f"t_laminar {tl_src}: the mode shift cannot be computed")
    t_max = data.t_max
    with reporter.progress(data.U0.size, "fitting Fréchet per U0") as advance:
        res = fit_waiting_times(
            data.U0,
            data.t_wait,
            t_max=t_max if t_max is not None else np.inf,
            U0_star=us.value,
            t_laminar=tl,
            level=level,
            ci=ci,
            min_observed=min_observed,
            d_range=distance_range,
            progress=advance,
            likelihood=likelihood,
        )
    res.extras.update(U0_star_source=us.source, t_laminar_source=tl_src)
    config = {
        "command": "fit-wait",
        "sim": str(sim),
        "u0_star": us.value,
        "u0_star_source": us.source,
        "min_observed": min_observed,
        "ci": ci,
        "level": level,
        "distance_range": distance_range,
        "likelihood": likelihood,
    }
    result = FitWaitResult(
        res, us, tl_src, data.t_units, config, None if out is None else Path(out)
    )
    if out is not None:
        from valvectl.io.fit_h5 import write_fit_wait
        from valvectl.provenance import Provenance

        write_fit_wait(
            out,
            res,
            Provenance.build(config, [sim]),
            t_units=data.t_units,
            u0_star_source=us.source,
            t_laminar_source=tl_src,
            mode_shift_log=result.mode_shift_log(),
            root_attrs=root_attrs,
        )
    return result
