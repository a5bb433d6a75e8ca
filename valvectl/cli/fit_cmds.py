"""``valvectl fit-wait``: Fréchet fits of simulated (or measured) waiting times.

Thin shell: read ``/sim`` (validated), call :func:`valvectl.fit.frechet.fit_waiting_times`,
print a table (stderr) / JSON (stdout), optionally write ``/fit`` to HDF5.
"""

from __future__ import annotations

import enum
import math
from pathlib import Path

import typer

from valvectl.cli._common import emit_json, info, progress, warn
from valvectl.errors import ConfigError, DataError

_HELP = (
    "Fréchet (inverse-Weibull, loc 0) maximum-likelihood fit of the waiting times per U0, "
    "right-censored runs (t_wait = inf, i.e. no divergence before t_max) included; 95% "
    "intervals; the plateau a* and exponent p of (a - a*) = K [(U0-U0*)/U0*]^p; the mode "
    "s (a/(1+a))^(1/a) against the noise-free waiting time t_laminar.\n\n"
    "Example: valvectl fit-wait w.h5 --json --out fits.h5"
)


class Likelihood(enum.StrEnum):
    """How the runs that did not diverge by t_max enter the fit (docs/frechet.md)."""

    censored = "censored"
    diverged = "diverged"
    truncated = "truncated"


def _num(x):
    """JSON-friendly float: NaN -> None (unknown); inf stays (written as "inf")."""
    if x is None:
        return None
    x = float(x)
    return None if math.isnan(x) else x


def _read_sim(path: Path):
    """Validated arrays and attributes from a ``simulate`` output (DataError otherwise).

    Damaged HDF5 internals (libhdf5 raises OSError/RuntimeError/KeyError from deep
    inside h5py) become a DataError naming the file, never an internal error.
    """
    try:
        return _read_sim_checked(path)
    except DataError:
        raise
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
        raise DataError(f"damaged or foreign HDF5 file ({exc.__class__.__name__}: {exc})",
                        path=path) from None


def _read_sim_checked(path: Path):
    import h5py
    import numpy as np

    from valvectl.io.h5 import open_h5

    f = open_h5(path, require=["sim/U0", "sim/t_wait"], what="valvectl simulate output")
    with f:
        dsU, dsT = f["sim/U0"], f["sim/t_wait"]
        for name, ds in (("/sim/U0", dsU), ("/sim/t_wait", dsT)):
            if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "fiu":
                raise DataError(f"{name} must be a numeric dataset", path=path)
        if dsU.ndim != 1 or dsU.shape[0] < 1:
            raise DataError(f"/sim/U0 must be 1-D and non-empty, has shape {dsU.shape}",
                            path=path)
        if dsT.ndim != 2 or dsT.shape[0] != dsU.shape[0] or dsT.shape[1] < 1:
            raise DataError(f"/sim/t_wait must have shape (nU={dsU.shape[0]}, n_runs), "
                            f"has shape {dsT.shape}", path=path)
        try:
            U0 = np.asarray(dsU[()], dtype=float)
            tw = np.asarray(dsT[()], dtype=float)
        except OSError as exc:
            raise DataError(f"cannot read /sim data ({exc})", path=path) from None
        attrs = {k: (v.item() if hasattr(v, "item") and np.ndim(v) == 0 else v)
                 for k, v in f["sim"].attrs.items()}
        t_units = dsT.attrs.get("units", "tau")
        if isinstance(t_units, bytes):
            t_units = t_units.decode()
        tl = None
        if "sim/t_laminar" in f:
            ds = f["sim/t_laminar"]
            if (not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "fiu"
                    or ds.shape != dsU.shape):
                raise DataError(f"/sim/t_laminar must be numeric with shape {dsU.shape}",
                                path=path)
            tl = np.asarray(ds[()], dtype=float)
    if not np.all(np.isfinite(U0)) or np.any(U0 < 0):
        raise DataError("/sim/U0 must be finite and >= 0", path=path)
    if np.any(np.isnan(tw)):
        raise DataError("/sim/t_wait contains NaN (censored runs must be inf)", path=path)
    fin = np.isfinite(tw)
    if np.any(tw[fin] <= 0):
        raise DataError("/sim/t_wait has waiting times <= 0", path=path)
    if np.any(tw == -np.inf):
        raise DataError("/sim/t_wait contains -inf", path=path)
    t_max = attrs.get("t_max")
    try:
        t_max = None if t_max is None else float(t_max)
    except (TypeError, ValueError):
        raise DataError(f"/sim attribute t_max = {t_max!r} is not a number", path=path) \
            from None
    if t_max is not None and not (math.isfinite(t_max) and t_max > 0):
        raise DataError(f"/sim attribute t_max = {t_max} must be finite and > 0", path=path)
    if t_max is None and not np.all(fin):
        raise DataError("/sim has censored runs (inf) but no t_max attribute", path=path)
    if t_max is not None and fin.any() and tw[fin].max() > t_max * (1 + 1e-9):
        raise DataError(f"/sim/t_wait has times > t_max = {t_max:g}", path=path)
    return U0, tw, t_max, attrs, tl, str(t_units)


def _sim_params(attrs: dict) -> dict:
    out = {}
    for k in ("abar", "zeta", "lambda"):
        if k in attrs:
            try:
                out[k] = float(attrs[k])
            except (TypeError, ValueError):
                pass
    return out


def _params(attrs: dict):
    vals = _sim_params(attrs)
    if len(vals) < 3:
        return None
    from valvectl.sim import Params

    return Params(abar=vals["abar"], zeta=vals["zeta"], lam=vals["lambda"])


def _u0_star_from_simulator(attrs: dict):
    """U0* from the simulator's threshold function if it offers one, else None.

    Looks (lazily) for ``valvectl.sim.threshold.u0_star`` / ``threshold_u0`` /
    ``find_u0_star`` / ``u0_threshold`` taking a ``Params``.
    """
    try:
        params = _params(attrs)
    except (ImportError, ValueError) as exc:
        return None, f"cannot build the simulator parameters ({exc})"
    if params is None:
        return None, "the simulation file lacks abar/zeta/lambda"
    try:
        import importlib

        thr = importlib.import_module("valvectl.sim.threshold")
    except ImportError:
        return None, "valvectl.sim.threshold is not available"
    for name in ("u0_star", "threshold_u0", "find_u0_star", "u0_threshold"):
        fn = getattr(thr, name, None)
        if callable(fn):
            try:
                kw = {"x_div": float(attrs["x_div"])} if "x_div" in attrs else {}
                try:
                    val = fn(params, **kw)
                except TypeError:  # a variant without the x_div keyword
                    val = fn(params)
                val = float(getattr(val, "U0_star", val))
            except Exception as exc:  # noqa: BLE001 - report, do not crash
                return None, f"valvectl.sim.threshold.{name} failed: {exc}"
            return val, f"valvectl.sim.threshold.{name}"
    return None, "valvectl.sim.threshold offers no U0* function"


def _t_laminar_from_simulator(U0, attrs: dict):
    """Noise-free waiting times from ``valvectl.sim.laminar_wait`` (same t_max, dt, x_div
    and method as the ensemble), else None with the reason."""
    try:
        params = _params(attrs)
        from valvectl.sim import laminar_wait
    except (ImportError, ValueError) as exc:
        return None, f"missing (not in the file; simulator unavailable: {exc})"
    if params is None:
        return None, "missing (not in the file, which also lacks abar/zeta/lambda)"
    if "t_max" not in attrs:
        return None, "missing (not in the file, which also lacks t_max)"
    kw = {"t_max": float(attrs["t_max"])}
    for k in ("dt", "x_div"):
        if k in attrs:
            kw[k] = float(attrs[k])
    if isinstance(attrs.get("method"), str | bytes):
        m = attrs["method"]
        kw["method"] = m.decode() if isinstance(m, bytes) else m
    try:
        import numpy as np

        tl = np.asarray(laminar_wait(U0, params, **kw), dtype=float)
    except Exception as exc:  # noqa: BLE001
        return None, f"missing (valvectl.sim.laminar_wait failed: {exc})"
    return tl, "computed with valvectl.sim.laminar_wait"


def _fmt(x, spec=".4g"):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x, spec)


def _table(res, t_units: str) -> str:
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
                 + {"censored": "right-censored", "diverged": "dropped; the diverged runs "
                    "fitted as a complete sample", "truncated": "dropped; the diverged "
                    "runs fitted conditioned on t < t_max"}[res.likelihood] + ")")
    lines.append(f"U0* = {res.U0_star:.6g} ({res.extras.get('U0_star_source', '')}); "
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
    ci: str = typer.Option("profile", "--ci", help="Interval method: profile (profile "
                           "likelihood) or wald (observed information on log a, log s)."),
    level: float = typer.Option(0.95, "--level", help="Confidence level of the intervals."),
    distance_range: str | None = typer.Option(
        None, "--distance-range", help="DMIN:DMAX: use only these (U0-U0*)/U0* for the "
        "a*/p power law (every U0 is still fitted). Default: all U0 above U0*."),
    likelihood: Likelihood = typer.Option(
        Likelihood.censored, "--likelihood", help="How runs that did not diverge by t_max "
        "enter: censored (right-censored, default), diverged (dropped; the diverged runs "
        "as a complete sample, the SI's apparent choice) or truncated (dropped; the law "
        "conditioned on t < t_max)."),
    diverged_only: bool = typer.Option(
        False, "--diverged-only", help="Same as --likelihood diverged."),
) -> None:
    """Fréchet fit of waiting times with right-censored runs (see --help text above)."""
    import numpy as np

    from valvectl.fit.frechet import fit_waiting_times

    if ci not in ("profile", "wald"):
        raise ConfigError(f"option --ci = {ci!r}: expected profile or wald")
    if not 0 < level < 1:
        raise ConfigError(f"option --level = {level}: expected a number in (0, 1)")
    if u0_star is not None and not (math.isfinite(u0_star) and u0_star > 0):
        raise ConfigError(f"option --u0-star = {u0_star}: expected a number > 0")
    d_range = None
    if distance_range is not None:
        try:
            lo_s, hi_s = distance_range.split(":")
            d_range = (float(lo_s) if lo_s.strip() else -math.inf,
                       float(hi_s) if hi_s.strip() else math.inf)
        except ValueError:
            raise ConfigError(f"option --distance-range = {distance_range!r}: expected "
                              "DMIN:DMAX (either may be empty)") from None
        if not d_range[0] < d_range[1]:
            raise ConfigError(f"option --distance-range = {distance_range!r}: DMIN >= DMAX")
    lik = Likelihood(likelihood).value
    if diverged_only:
        if lik not in ("censored", "diverged"):
            raise ConfigError(f"option --diverged-only contradicts --likelihood {lik}")
        lik = "diverged"
    U0, tw, t_max, attrs, tl, t_units = _read_sim(sim)

    if u0_star is not None:
        u_star, u_src = float(u0_star), "--u0-star"
    elif "U0_star" in attrs:
        try:
            u_star = float(attrs["U0_star"])
        except (TypeError, ValueError):
            u_star = math.nan
        if not (math.isfinite(u_star) and u_star > 0):
            raise DataError(f"/sim attribute U0_star = {attrs['U0_star']!r} is not a "
                            "number > 0 (give --u0-star to override)", path=sim)
        u_src = "/sim attribute U0_star"
    else:
        u_star, why = _u0_star_from_simulator(attrs)
        if u_star is None:
            raise ConfigError(f"U0* unknown ({why}): give --u0-star")
        u_src = why
    if tl is not None:
        tl_src = "/sim/t_laminar"
    else:
        tl, tl_src = _t_laminar_from_simulator(U0, attrs)
        if tl is None:
            warn(f"t_laminar {tl_src}: the mode shift cannot be computed")

    with progress(U0.size, "fitting Fréchet per U0") as advance:
        res = fit_waiting_times(U0, tw, t_max=t_max if t_max is not None else np.inf,
                                U0_star=u_star, t_laminar=tl, level=level, ci=ci,
                                min_observed=min_observed, d_range=d_range,
                                progress=advance, likelihood=lik)
    res.extras.update(U0_star_source=u_src, t_laminar_source=tl_src)

    info(_table(res, t_units))  # info prints literally

    pl = res.powerlaw
    summary = {
        "a_star": pl.a_star, "a_star_lo": pl.a_star_lo, "a_star_hi": pl.a_star_hi,
        "p": pl.p, "p_lo": pl.p_lo, "p_hi": pl.p_hi, "K": pl.K, "K_lo": pl.K_lo,
        "K_hi": pl.K_hi, "chi2_red": pl.chi2_red, "n_points": pl.n_points,
        "a_star_p15": pl.a_star_p15, "a_star_p15_lo": pl.a_star_p15_lo,
        "a_star_p15_hi": pl.a_star_p15_hi,
    }

    ml = res.mode_log
    mode_log = None if ml is None else {k: (_num(v) if isinstance(v, float) else v)
                                        for k, v in ml.as_dict().items()}
    if mode_log is not None:
        mode_log["reason"] = mode_log["reason"] or None

    if out is not None:
        from valvectl.io.h5 import h5_output, put, set_attrs
        from valvectl.provenance import Provenance

        config = {"command": "fit-wait", "sim": str(sim), "u0_star": u_star,
                  "u0_star_source": u_src, "min_observed": min_observed, "ci": ci,
                  "level": level, "distance_range": d_range, "likelihood": lik}
        with h5_output(out, Provenance.build(config, [sim])) as f:
            g = f.create_group("fit")
            put(g, "U0", res.U0, units="1")
            put(g, "distance", res.distance, units="1",
                description="(U0 - U0_star)/U0_star")
            put(g, "n", res.column("n").astype(np.int64), units="1")
            put(g, "n_censored", res.column("n_censored").astype(np.int64), units="1")
            for k in ("a", "a_lo", "a_hi"):
                put(g, k, res.column(k), units="1")
            for k in ("s", "s_lo", "s_hi", "mode", "mode_lo", "mode_hi"):
                put(g, k, res.column(k), units=t_units)
            put(g, "ks", res.column("ks"), units="1",
                description="Kolmogorov distance, empirical vs fitted CDF below t_max")
            put(g, "t_laminar", res.t_laminar, units=t_units, source=tl_src)
            put(g, "mode_shift", res.mode_shift, units=t_units,
                description="mode - t_laminar")
            set_attrs(g, {**{k: float(v) for k, v in summary.items()},
                          "U0_star": u_star, "U0_star_source": u_src,
                          "ci_method": ci, "level": level, "likelihood": lik,
                          "mode_ci_method": "delta method on log(mode)",
                          "powerlaw_reason": pl.reason or None,
                          "reasons": [fit.reason for fit in res.fits],
                          "mode_shift_log": mode_log})
        info(f"wrote {out}")

    if json_out:
        per = []
        for i, fit in enumerate(res.fits):
            d = {"U0": float(res.U0[i]), "distance": float(res.distance[i])}
            for k in ("a", "a_lo", "a_hi", "s", "s_lo", "s_hi", "mode", "mode_lo",
                      "mode_hi", "ks"):
                d[k] = _num(getattr(fit, k))
            d.update(n=fit.n, n_censored=fit.n_censored, t_laminar=_num(res.t_laminar[i]),
                     reason=fit.reason or None)
            per.append(d)
        emit_json({"per_u0": per, **{k: _num(v) if isinstance(v, float) else v
                                     for k, v in summary.items()},
                   "U0_star": u_star, "U0_star_source": u_src, "t_laminar_source": tl_src,
                   "ci_method": ci, "level": level, "powerlaw_reason": pl.reason or None,
                   "mode_shift_log": mode_log, "likelihood": lik})


def register(app: typer.Typer) -> None:
    app.command("fit-wait", help=_HELP)(fit_wait)
