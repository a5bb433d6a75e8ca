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


def laminar_from_simulator(U0: np.ndarray, attrs: Mapping[str, Any]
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
        kw: dict[str, Any] = {k: float(attrs[k]) for k in ("t_max", "dt", "x_div")
                              if k in attrs}
        if isinstance(m, str | bytes):
            kw["method"] = m.decode() if isinstance(m, bytes) else m
        tl = np.asarray(laminar_wait(U0, params, **kw), dtype=float)
    except (ValueError, TypeError, OverflowError) as exc:
        return None, f"missing (valvectl.sim.laminar_wait failed: {exc})"
    return tl, "computed with valvectl.sim.laminar_wait"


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

    def as_json(self) -> dict[str, Any]:
        """The ``--json`` object: ``per_u0`` rows, the power law, U0* and sources."""
        res = self.fit
        per = []
        for i, f in enumerate(res.fits):
            d = {"U0": float(res.U0[i]), "distance": float(res.distance[i])}
            for k in ("a", "a_lo", "a_hi", "s", "s_lo", "s_hi", "mode", "mode_lo",
                      "mode_hi", "ks"):
                d[k] = _num(getattr(f, k))
            d.update(n=f.n, n_censored=f.n_censored, t_laminar=_num(res.t_laminar[i]),
                     reason=f.reason or None)
            per.append(d)
        return {"per_u0": per, **{k: _num(v) if isinstance(v, float) else v
                                  for k, v in self.summary().items()},
                "U0_star": self.u0_star.value, "U0_star_source": self.u0_star.source,
                "t_laminar_source": self.t_laminar_source, "ci_method": res.ci_method,
                "level": res.level, "powerlaw_reason": res.powerlaw.reason or None,
                "mode_shift_log": self.mode_shift_log(), "likelihood": res.likelihood}


#: largest |(U0 - U0*)/U0*| fitted (the plateau law's d^p overflows beyond ~1e100)
MAX_DISTANCE = 1e6
#: accepted --level (confidence level of the intervals)
LEVEL_RANGE = (0.01, 0.999999)


def fit_wait(sim: str | os.PathLike, *, u0_star: float | None = None,
             min_observed: int = 10, ci: str = "profile", level: float = 0.95,
             distance_range: tuple[float, float] | None = None,
             likelihood: str = "censored",
             out: str | os.PathLike | None = None,
             root_attrs: Mapping[str, Any] | None = None,
             reporter: Reporter = SILENT) -> FitWaitResult:
    """Fréchet (inverse-Weibull, loc 0) maximum-likelihood fit per U0 of the waiting
    times in ``sim`` (a ``/sim`` file), censored runs included; ``U0*`` from
    ``u0_star``, the file's ``U0_star`` attribute or the simulator's threshold; the
    power law over ``distance_range`` (default: every U0 above U0*). ``likelihood``:
    ``censored`` (runs not diverged by t_max right-censored), ``diverged`` (dropped: the
    diverged runs as a complete sample, the SI's apparent choice) or ``truncated``
    (dropped: the law conditioned on t < t_max); docs/frechet.md."""
    from valvectl.fit.frechet import fit_waiting_times
    from valvectl.io.sim_h5 import read_sim

    if ci not in CI_METHODS:
        raise ConfigError(f"option --ci = {ci!r}: expected profile or wald")
    if likelihood not in ("censored", "diverged", "truncated"):
        raise ConfigError(f"option --likelihood = {likelihood!r}: expected censored, "
                          "diverged or truncated")
    if not LEVEL_RANGE[0] <= level <= LEVEL_RANGE[1]:  # NaN fails too
        raise ConfigError(f"option --level = {level}: expected a number in "
                          f"[{LEVEL_RANGE[0]:g}, {LEVEL_RANGE[1]:g}] (the intervals' "
                          "confidence level; outside it the profile bounds are not found "
                          "in float64)")
    if min_observed < 2:
        raise ConfigError(f"option --min-observed = {min_observed}: expected >= 2")
    if u0_star is not None and not (math.isfinite(u0_star) and u0_star > 0):
        raise ConfigError(f"option --u0-star = {u0_star}: expected a number > 0")
    if distance_range is not None and not distance_range[0] < distance_range[1]:
        raise ConfigError(f"option --distance-range = {distance_range[0]:g}:"
                          f"{distance_range[1]:g}: DMIN >= DMAX")
    data = read_sim(sim)
    us = lookup_u0_star(u0_star, data.attrs, path=sim)
    with np.errstate(over="ignore", invalid="ignore"):
        dist = (data.U0 - us.value) / us.value
    far = ~(np.abs(dist) <= MAX_DISTANCE)  # NaN and inf included
    if np.any(far):
        bad = float(data.U0[far][0])
        raise DataError(f"/sim/U0 = {bad:g} with U0* = {us.value:g} ({us.source}): the "
                        f"distance (U0 - U0*)/U0* = {float(dist[far][0]):g} is beyond "
                        f"+-{MAX_DISTANCE:g} (the a* + K d^p law overflows float64); "
                        "expected U0 and U0* of the model's range", path=sim)
    tl, tl_src = data.t_laminar, "/sim/t_laminar"
    if tl is None:
        tl, tl_src = laminar_from_simulator(data.U0, data.attrs)
        if tl is None:
            reporter.warn(f"t_laminar {tl_src}: the mode shift cannot be computed")
    t_max = data.t_max
    with reporter.progress(data.U0.size, "fitting Fréchet per U0") as advance:
        res = fit_waiting_times(data.U0, data.t_wait,
                                t_max=t_max if t_max is not None else np.inf,
                                U0_star=us.value, t_laminar=tl, level=level, ci=ci,
                                min_observed=min_observed, d_range=distance_range,
                                progress=advance, likelihood=likelihood)
    res.extras.update(U0_star_source=us.source, t_laminar_source=tl_src)
    config = {"command": "fit-wait", "sim": str(sim), "u0_star": us.value,
              "u0_star_source": us.source, "min_observed": min_observed, "ci": ci,
              "level": level, "distance_range": distance_range, "likelihood": likelihood}
    result = FitWaitResult(res, us, tl_src, data.t_units, config,
                           None if out is None else Path(out))
    if out is not None:
        from valvectl.io.fit_h5 import write_fit_wait
        from valvectl.provenance import Provenance

        write_fit_wait(out, res, Provenance.build(config, [sim]), t_units=data.t_units,
                       u0_star_source=us.source, t_laminar_source=tl_src,
                       mode_shift_log=result.mode_shift_log(), root_attrs=root_attrs)
    return result
