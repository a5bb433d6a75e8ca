"""Writer and reader of ``identify --out IDENT.h5``.

Layout:

- ``/identify`` attributes: ``summary`` (JSON: the ``--json`` object), ``observation``,
  ``method``;
- ``/identify/param`` (names, dimension scale) with ``estimate``, ``lo``, ``hi``,
  ``bias``, ``naive``, ``fixed`` (flag) beside it (units per parameter in
  ``param_units``);
- ``/identify/trial`` (index, dimension scale) with ``U0``, ``Q`` (mL/s), ``closed``,
  ``t_close`` (s, from t0; NaN open), ``t_close_model`` (s), ``x_final``,
  ``x_minus_model``, ``rms``, ``misfit`` and ``video`` (path);
- ``/identify/trials/NNN/{t, x, x_model, weight}`` the data of trial NNN (t in s from
  the flow start);
- ``/identify/bootstrap/{omega, zeta, lam, abar, U0_star}`` the accepted replicates.
"""

from __future__ import annotations

import json
import os

import numpy as np

from valvectl.errors import DataError

_UNITS = {"omega": "1/s", "zeta": "1", "lam": "1", "abar": "1"}


def write_identify(
    path: str | os.PathLike, outcome, provenance, *, fit_data, root_attrs=None
) -> None:
    """``fit_data``: the :class:`valvectl.fit.identify.TrialData` list that was fitted;
    ``root_attrs``: extra root attributes, in the same atomic write (a figure step's)."""
    from valvectl.fit.identify import PARAM_NAMES
    from valvectl.io.h5 import h5_output, put, set_attrs

    f_ = outcome.fit
    summary = outcome.to_json()
    with h5_output(path, provenance, root_attrs=root_attrs) as f:
        g = f.create_group("identify")
        set_attrs(
            g,
            {
                "summary": json.dumps(summary, allow_nan=False),
                "observation": f_.observation,
                "method": f_.method,
            },
        )
        names = np.array(PARAM_NAMES, dtype=h5_str())
        p = put(g, "param", names, units="1")
        p.make_scale("param")
        for key, vals in (
            ("estimate", f_.theta),
            ("lo", f_.lo),
            ("hi", f_.hi),
            ("bias", f_.bias),
            ("naive", f_.theta_naive),
        ):
            d = put(
                g, key, np.array([vals[k] for k in PARAM_NAMES], float), units="see param_units"
            )
            d.dims[0].attach_scale(p)
        d = put(
            g,
            "fixed",
            np.array([k in f_.fixed for k in PARAM_NAMES], np.int8),
            units="1",
            flag_values=np.array([0, 1], np.int8),
            flag_meanings="fitted fixed",
        )
        d.dims[0].attach_scale(p)
        set_attrs(g, {"param_units": json.dumps([_UNITS[k] for k in PARAM_NAMES])})
        n = len(f_.trials)
        tr = put(g, "trial", np.arange(n), units="1")
        tr.make_scale("trial")
        cols = {
            "U0": ([t.U0 for t in f_.trials], "1"),
            "Q": ([i.Q_mL_s for i in outcome.inputs], "mL/s"),
            "t_close": ([t.t_close_s for t in f_.trials], "s"),
            "t_close_model": ([t.t_close_model_s for t in f_.trials], "s"),
            "x_final": ([t.x_final for t in f_.trials], "1"),
            "x_minus_model": ([t.x_minus_model for t in f_.trials], "1"),
            "rms": ([t.rms for t in f_.trials], "1"),
        }
        if f_.sigma_trials is not None and len(f_.sigma_trials) == n:
            # kalman: each trial's own ML flow noise (relative RMS, parameters held), the
            # per-trial side of the one-noise test (attribute one_noise_p)
            cols["sigma_trial"] = (list(f_.sigma_trials), "1")
        for k, (v, u) in cols.items():
            put(g, k, np.asarray(v, float), units=u).dims[0].attach_scale(tr)
        set_attrs(
            g,
            {
                "one_noise_p": float(f_.one_noise_p),
                "sigma": float(f_.sigma),
                "sigma_estimated": bool(f_.sigma_estimated),
            },
        )
        for k in ("closed", "misfit"):
            put(
                g,
                k,
                np.array([getattr(t, k) for t in f_.trials], np.int8),
                units="1",
                flag_values=np.array([0, 1], np.int8),
                flag_meanings=f"not_{k} {k}",
            ).dims[0].attach_scale(tr)
        put(
            g, "video", np.array([i.video for i in outcome.inputs], dtype=h5_str()), units="1"
        ).dims[0].attach_scale(tr)
        sub = g.create_group("trials")
        for j, (td, xm, w) in enumerate(zip(fit_data, f_.curves, f_.weights, strict=True)):
            h = sub.create_group(f"{j:03d}")
            ok = np.isfinite(np.asarray(td.x, float)) & (np.asarray(td.t) >= 0)
            tt = put(
                h,
                "t",
                np.asarray(td.t, float)[ok],
                units="s",
                description="time from the flow start",
            )
            tt.make_scale("t")
            for k, v in (("x", np.asarray(td.x, float)[ok]), ("x_model", xm), ("weight", w)):
                put(h, k, v, units="1").dims[0].attach_scale(tt)
            set_attrs(h, {"name": td.name, "q_per_s": float(td.q)})
        b = g.create_group("bootstrap")
        run = put(b, "run", np.arange(f_.boot.shape[0]), units="1")
        run.make_scale("run")
        for j, k in enumerate((*PARAM_NAMES, "U0_star")):
            put(b, k, f_.boot[:, j], units=_UNITS.get(k, "1")).dims[0].attach_scale(run)


def write_figure(path: str | os.PathLike, fig, *, dpi: int = 110) -> None:
    """A matplotlib figure as PNG, atomically."""
    from valvectl.io.atomic import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)


def h5_str():
    import h5py

    return h5py.string_dtype()


def read_identify(path: str | os.PathLike) -> dict:
    """The summary (the ``--json`` object) and each trial's arrays."""
    from valvectl.io.h5 import open_h5

    with open_h5(path, require=["identify/trials"], what="identify output") as f:
        try:
            g = f["identify"]
            out = json.loads(g.attrs["summary"])
            out["trials_data"] = [
                {
                    "name": g["trials"][k].attrs["name"],
                    **{
                        n: np.asarray(g["trials"][k][n][()])
                        for n in ("t", "x", "x_model", "weight")
                    },
                }
                for k in sorted(g["trials"])
            ]
            out["bootstrap"] = {k: np.asarray(v[()]) for k, v in g["bootstrap"].items()}
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise DataError(
                f"damaged identify output ({exc.__class__.__name__})", path=path
            ) from None
    return out
