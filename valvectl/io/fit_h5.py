"""The ``fit-wait`` HDF5 product ``/fit``: Fréchet fits per U0 and the plateau power law.

Datasets (per U0; ``U0`` a coordinate, the others on it): ``U0``, ``distance``
((U0 - U0*)/U0*), ``n``, ``n_censored``, ``a``, ``a_lo``, ``a_hi`` (shape, 1), ``s``,
``s_lo``, ``s_hi``, ``mode``, ``mode_lo``, ``mode_hi``, ``t_laminar``, ``mode_shift``
(time unit of the input's ``/sim/t_wait``), ``ks``. Attributes of ``/fit``: the power
law (:data:`SUMMARY_KEYS`), ``U0_star`` and its source, the interval method and level,
per-U0 ``reasons`` and ``mode_shift_log``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from valvectl.errors import DataError
from valvectl.io.h5 import (
    NX_ATTRS,
    attach_dims,
    decode_attrs,
    h5_output,
    open_h5,
    put,
    put_coord,
    set_attrs,
    set_nxdata,
)
from valvectl.provenance import Provenance

#: the power-law numbers stored as attributes of /fit (and printed by --json)
SUMMARY_KEYS = (
    "a_star",
    "a_star_lo",
    "a_star_hi",
    "p",
    "p_lo",
    "p_hi",
    "K",
    "K_lo",
    "K_hi",
    "chi2_red",
    "n_points",
    "a_star_p15",
    "a_star_p15_lo",
    "a_star_p15_hi",
)
PER_U0 = (
    "U0",
    "distance",
    "n",
    "n_censored",
    "a",
    "a_lo",
    "a_hi",
    "s",
    "s_lo",
    "s_hi",
    "mode",
    "mode_lo",
    "mode_hi",
    "ks",
    "t_laminar",
    "mode_shift",
)


def powerlaw_summary(pl) -> dict[str, Any]:
    """The :data:`SUMMARY_KEYS` of a :class:`valvectl.fit.frechet.PowerLawFit`."""
    return {k: getattr(pl, k) for k in SUMMARY_KEYS}


def write_fit_wait(
    path: str | os.PathLike,
    res,
    provenance: Provenance,
    *,
    t_units: str,
    u0_star_source: str,
    t_laminar_source: str,
    mode_shift_log: Mapping[str, Any] | None,
    root_attrs: Mapping[str, Any] | None = None,
) -> None:
    """Write ``res`` (a :class:`valvectl.fit.frechet.WaitFitResult`) as ``/fit``."""
    pl = res.powerlaw
    with h5_output(path, provenance, root_attrs=root_attrs) as f:
        g = f.create_group("fit")
        put_coord(g, "U0", res.U0, units="1", long_name="mean flow U0 (dimensionless)")
        names = {
            "distance": "distance to threshold (U0 - U0*)/U0*",
            "n": "runs",
            "n_censored": "censored runs (no divergence by t_max)",
            "a": "Frechet shape a",
            "a_lo": "Frechet shape a, lower bound",
            "a_hi": "Frechet shape a, upper bound",
            "s": "Frechet scale s",
            "s_lo": "Frechet scale s, lower bound",
            "s_hi": "Frechet scale s, upper bound",
            "mode": "mode of the waiting time",
            "mode_lo": "mode, lower bound",
            "mode_hi": "mode, upper bound",
            "ks": "Kolmogorov distance",
            "t_laminar": "noise-free waiting time",
            "mode_shift": "mode - t_laminar",
        }
        per_u0 = [
            put(g, "distance", res.distance, units="1", description="(U0 - U0_star)/U0_star"),
            put(g, "n", res.column("n").astype(np.int64), units="1"),
            put(g, "n_censored", res.column("n_censored").astype(np.int64), units="1"),
        ]
        per_u0 += [put(g, k, res.column(k), units="1") for k in ("a", "a_lo", "a_hi")]
        per_u0 += [
            put(g, k, res.column(k), units=t_units)
            for k in ("s", "s_lo", "s_hi", "mode", "mode_lo", "mode_hi")
        ]
        per_u0 += [
            put(
                g,
                "ks",
                res.column("ks"),
                units="1",
                description="Kolmogorov distance, empirical vs fitted CDF below t_max",
            ),
            put(g, "t_laminar", res.t_laminar, units=t_units, source=t_laminar_source),
            put(g, "mode_shift", res.mode_shift, units=t_units, description="mode - t_laminar"),
        ]
        for ds in per_u0:
            ds.attrs["long_name"] = names[ds.name.rsplit("/", 1)[-1]]
            attach_dims(ds, "U0")
        set_nxdata(g, "a", ["U0"])
        set_attrs(
            g,
            {
                **{k: float(v) for k, v in powerlaw_summary(pl).items()},
                "U0_star": res.U0_star,
                "U0_star_source": u0_star_source,
                "ci_method": res.ci_method,
                "level": res.level,
                "likelihood": res.likelihood,
                "mode_ci_method": "delta method on log(mode)",
                "powerlaw_reason": pl.reason or None,
                "reasons": [fit.reason for fit in res.fits],
                "mode_shift_log": dict(mode_shift_log) if mode_shift_log else None,
            },
        )


def read_fit_wait(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """``(arrays, attrs)`` of ``/fit``: the :data:`PER_U0` datasets and the decoded
    attributes (``DataError`` naming the file if it is not a fit-wait output)."""
    try:
        with open_h5(
            path, require=[f"fit/{k}" for k in PER_U0], what="valvectl fit-wait output"
        ) as f:
            g = f["fit"]
            attrs = {k: v for k, v in decode_attrs(g.attrs).items() if k not in NX_ATTRS}
            return {k: g[k][()] for k in PER_U0}, attrs
    except DataError:
        raise
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
        raise DataError(
            f"damaged or foreign HDF5 file ({exc.__class__.__name__}: {exc})", path=path
        ) from None
