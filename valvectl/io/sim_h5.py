"""The simulator's HDF5 products: ``/sim`` (``simulate``) and ``/spike`` (``spike-scan``),
one writer and one reader each. Layouts and units: docs/CONTRACT (``simulate``) and the
docstrings below. Writers are atomic and take ``root_attrs`` (a figure step's scene
provenance, in the same write).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from valvectl.errors import DataError
from valvectl.io.h5 import (
    NX_ATTRS,
    attach_dims,
    check_read_sizes,
    h5_output,
    open_h5,
    put,
    put_coord,
    set_attrs,
    set_nxdata,
)
from valvectl.provenance import Provenance

#: h5py/libhdf5 errors that damaged internals raise from deep inside a read
_DAMAGE = (OSError, RuntimeError, KeyError, ValueError, TypeError)


# --------------------------------------------------------------------------- /sim
@dataclass
class SimData:
    """A ``/sim`` group: waiting times per U0 (tau, ``inf`` = censored at ``t_max``)."""

    U0: np.ndarray  # (nU,)
    t_wait: np.ndarray  # (nU, n_runs), tau
    t_laminar: np.ndarray | None  # (nU,) noise-free waiting time, tau
    attrs: dict[str, Any] = field(default_factory=dict)  # all parameters (t_max, ...)
    u0_mm_s: np.ndarray | None = None  # (nU,) with a cone
    t_units: str = "1"  # of t_wait, t_laminar ("1": tau; measured: "s")
    closure_phase: np.ndarray | None = None  # (nU, n_runs) rad, with a pulse (issue 15)
    #: x(tau) of the first runs per U0 (``simulate --save-paths K``): (nU, K, n_tau) on
    #: the grid ``paths_tau``; written as the subgroup ``/sim/paths``
    paths: np.ndarray | None = None
    paths_tau: np.ndarray | None = None

    @property
    def t_max(self) -> float | None:
        v = self.attrs.get("t_max")
        return None if v is None else float(v)


def write_sim(
    path: str | os.PathLike,
    sim: SimData,
    provenance: Provenance,
    *,
    root_attrs: Mapping[str, Any] | None = None,
) -> None:
    """Coordinates ``/sim/U0`` and ``/sim/run`` (0-based run index), ``/sim/t_wait``
    (U0, run; gzip), ``/sim/t_laminar`` and ``/sim/u0_mm_s`` (with a cone) on U0, and
    ``sim.attrs`` as attributes of ``/sim``; with ``sim.paths`` the subgroup
    ``/sim/paths``: ``x`` on coordinates ``U0``, ``run`` (the first K) and ``tau``."""
    with h5_output(path, provenance, root_attrs=root_attrs) as f:
        g = f.create_group("sim")
        put_coord(g, "U0", sim.U0, units="1", long_name="mean flow U0 (dimensionless)")
        put_coord(
            g,
            "run",
            np.arange(sim.t_wait.shape[1], dtype=np.int64),
            units="1",
            long_name="run (0-based index within the U0)",
        )
        attach_dims(
            put(
                g,
                "t_wait",
                sim.t_wait,
                units=sim.t_units,
                compress=True,
                long_name="waiting time",
                description="first tau with x >= x_div; inf = censored at t_max",
            ),
            "U0",
            "run",
        )
        if sim.t_laminar is not None:
            attach_dims(
                put(
                    g,
                    "t_laminar",
                    sim.t_laminar,
                    units=sim.t_units,
                    long_name="noise-free waiting time",
                    description="noise-free waiting time per U0 (tau; inf = none by t_max)",
                ),
                "U0",
            )
        if sim.u0_mm_s is not None:
            attach_dims(
                put(g, "u0_mm_s", sim.u0_mm_s, units="mm/s", long_name="mean flow velocity"), "U0"
            )
        if sim.closure_phase is not None:
            attach_dims(
                put(
                    g,
                    "closure_phase",
                    sim.closure_phase,
                    units="rad",
                    compress=True,
                    long_name="phase of the cycle at closure",
                    description="phase theta = Omega t_wait + phase of the cycle at "
                    "closure, in [0, 2 pi); NaN = censored",
                ),
                "U0",
                "run",
            )
        set_attrs(g, sim.attrs)
        set_nxdata(g, "t_wait", ["U0", "run"])
        if sim.paths is not None:
            gp = g.create_group("paths")
            put_coord(gp, "U0", sim.U0, units="1", long_name="mean flow U0 (dimensionless)")
            put_coord(
                gp,
                "run",
                np.arange(sim.paths.shape[1], dtype=np.int64),
                units="1",
                long_name="run (0-based index within the U0; the first K)",
            )
            put_coord(gp, "tau", sim.paths_tau, units="1", long_name="time tau = omega t")
            attach_dims(
                put(
                    gp,
                    "x",
                    sim.paths,
                    units="1",
                    compress=True,
                    long_name="displacement x",
                    description="x(tau) of the run, sampled on tau; NaN after the "
                    "run stopped (diverged at x >= x_div)",
                ),
                "U0",
                "run",
                "tau",
            )
            set_nxdata(gp, "x", ["U0", "run", "tau"])


def read_sim(path: str | os.PathLike) -> SimData:
    """Validated ``/sim`` of a ``simulate`` output (or a measured equivalent).

    ``DataError`` naming the file for anything unusable: missing or non-numeric datasets,
    wrong shapes, NaN, waiting times <= 0 or beyond ``t_max``, censored runs without
    ``t_max``, and damaged HDF5 internals (never an internal error).
    """
    try:
        return _read_sim_checked(Path(path))
    except DataError:
        raise
    except _DAMAGE as exc:
        raise DataError(
            f"damaged or foreign HDF5 file ({exc.__class__.__name__}: {exc})", path=path
        ) from None


def _numeric(ds, name: str, path: Path) -> None:
    import h5py

    if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "fiu":
        raise DataError(f"{name} must be a numeric dataset", path=path)


def _read_sim_checked(path: Path) -> SimData:
    import h5py

    f = open_h5(path, require=["sim/U0", "sim/t_wait"], what="valvectl simulate output")
    with f:
        dsU, dsT = f["sim/U0"], f["sim/t_wait"]
        _numeric(dsU, "/sim/U0", path)
        _numeric(dsT, "/sim/t_wait", path)
        if dsU.ndim != 1 or dsU.shape[0] < 1:
            raise DataError(f"/sim/U0 must be 1-D and non-empty, has shape {dsU.shape}", path=path)
        if dsT.ndim != 2 or dsT.shape[0] != dsU.shape[0] or dsT.shape[1] < 1:
            raise DataError(
                f"/sim/t_wait must have shape (nU={dsU.shape[0]}, n_runs), has shape {dsT.shape}",
                path=path,
            )
        try:
            U0 = np.asarray(dsU[()], dtype=float)
            tw = np.asarray(dsT[()], dtype=float)
        except OSError as exc:
            raise DataError(f"cannot read /sim data ({exc})", path=path) from None
        attrs = {
            k: (v.item() if hasattr(v, "item") and np.ndim(v) == 0 else v)
            for k, v in f["sim"].attrs.items()
            if k not in NX_ATTRS
        }
        t_units = dsT.attrs.get("units", "tau")
        if isinstance(t_units, bytes):
            t_units = t_units.decode()
        tl = None
        if "sim/t_laminar" in f:
            ds = f["sim/t_laminar"]
            if (
                not isinstance(ds, h5py.Dataset)
                or ds.dtype.kind not in "fiu"
                or ds.shape != dsU.shape
            ):
                raise DataError(f"/sim/t_laminar must be numeric with shape {dsU.shape}", path=path)
            tl = np.asarray(ds[()], dtype=float)
        check_read_sizes(f, ["sim/u0_mm_s"], path=path)  # optional: sized before read
        u_mm = np.asarray(f["sim/u0_mm_s"][()], float) if "sim/u0_mm_s" in f else None
        paths = paths_tau = None
        if "sim/paths/x" in f and "sim/paths/tau" in f:
            paths = np.asarray(f["sim/paths/x"][()], float)
            paths_tau = np.asarray(f["sim/paths/tau"][()], float)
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
        raise DataError(f"/sim attribute t_max = {t_max!r} is not a number", path=path) from None
    if t_max is not None and not (math.isfinite(t_max) and t_max > 0):
        raise DataError(f"/sim attribute t_max = {t_max} must be finite and > 0", path=path)
    if t_max is None and not np.all(fin):
        raise DataError("/sim has censored runs (inf) but no t_max attribute", path=path)
    if t_max is not None and fin.any() and tw[fin].max() > t_max * (1 + 1e-9):
        raise DataError(f"/sim/t_wait has times > t_max = {t_max:g}", path=path)
    return SimData(U0, tw, tl, attrs, u_mm, str(t_units), paths, paths_tau)


# ------------------------------------------------------------------------- /spike
@dataclass
class SpikeData:
    """A ``/spike`` group: critical amplitude per U0, optionally a grid and a map.

    ``delta_c``: critical ``Delta/U0`` (0: diverges without a spike; inf: above d_max).
    ``delta_grid``/``t_wait``: the ``--grid`` evaluation, (n_delta, nU) waiting times
    (tau, inf = converged). ``map_*``: a figure step's rectangular map on
    ``Delta/U0* x U0/U0*`` (``map_t_wait`` (n_delta, n_ratio)).
    """

    U0: np.ndarray
    delta_c: np.ndarray
    attrs: dict[str, Any] = field(default_factory=dict)
    delta_grid: np.ndarray | None = None
    t_wait: np.ndarray | None = None
    map_u0_over_star: np.ndarray | None = None
    map_delta_over_u0_star: np.ndarray | None = None
    map_t_wait: np.ndarray | None = None


def write_spike(
    path: str | os.PathLike,
    spike: SpikeData,
    provenance: Provenance,
    *,
    root_attrs: Mapping[str, Any] | None = None,
) -> None:
    """Coordinate ``/spike/U0`` with ``delta_c`` on it; with a ``--grid``, coordinate
    ``delta_grid`` and ``t_wait`` (delta_grid, U0); a figure step's map in the subgroup
    ``/spike/map`` (its own grid: coordinates ``map_delta_over_u0_star``,
    ``map_u0_over_star``, ``map_t_wait`` on them; before issue 12 in ``/spike``)."""
    with h5_output(path, provenance, root_attrs=root_attrs) as f:
        g = f.create_group("spike")
        put_coord(g, "U0", spike.U0, units="1", long_name="mean flow U0 (dimensionless)")
        attach_dims(
            put(
                g,
                "delta_c",
                spike.delta_c,
                units="1",
                long_name="critical spike amplitude Delta/U0",
                description="critical Delta/U0; 0: diverges without spike; inf: > d_max",
            ),
            "U0",
        )
        if spike.t_wait is not None:
            put_coord(
                g, "delta_grid", spike.delta_grid, units="1", long_name="spike amplitude Delta/U0"
            )
            attach_dims(
                put(
                    g,
                    "t_wait",
                    spike.t_wait,
                    units="1",
                    long_name="waiting time",
                    description="(n_delta, nU) waiting time, inf = converged",
                ),
                "delta_grid",
                "U0",
            )
        set_attrs(g, spike.attrs)
        set_nxdata(g, "delta_c", ["U0"])
        if spike.map_t_wait is not None:
            gm = g.create_group("map")
            put_coord(
                gm, "map_u0_over_star", spike.map_u0_over_star, units="1", long_name="U0 / U0*"
            )
            put_coord(
                gm,
                "map_delta_over_u0_star",
                spike.map_delta_over_u0_star,
                units="1",
                long_name="Delta / U0*",
            )
            attach_dims(
                put(
                    gm,
                    "map_t_wait",
                    spike.map_t_wait,
                    units="1",
                    long_name="waiting time after the spike",
                    description="(n_delta, nU) waiting time after the spike; inf = converged",
                ),
                "map_delta_over_u0_star",
                "map_u0_over_star",
            )
            set_nxdata(gm, "map_t_wait", ["map_delta_over_u0_star", "map_u0_over_star"])


def read_spike(path: str | os.PathLike) -> SpikeData:
    """``/spike`` of a ``spike-scan`` output (``DataError`` naming the file otherwise)."""
    try:
        with open_h5(
            path, require=["spike/U0", "spike/delta_c"], what="valvectl spike-scan output"
        ) as f:
            g = f["spike"]
            gm = g["map"] if "map" in g else g  # before issue 12: the map in /spike

            def opt(name):
                src = gm if name.startswith("map_") else g
                return np.asarray(src[name][()], float) if name in src else None

            return SpikeData(
                np.asarray(g["U0"][()], float),
                np.asarray(g["delta_c"][()], float),
                {
                    k: (v.item() if hasattr(v, "item") and np.ndim(v) == 0 else v)
                    for k, v in g.attrs.items()
                    if k not in NX_ATTRS
                },
                opt("delta_grid"),
                opt("t_wait"),
                opt("map_u0_over_star"),
                opt("map_delta_over_u0_star"),
                opt("map_t_wait"),
            )
    except DataError:
        raise
    except _DAMAGE as exc:
        raise DataError(
            f"damaged or foreign HDF5 file ({exc.__class__.__name__}: {exc})", path=path
        ) from None
