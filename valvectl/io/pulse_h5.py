"""The ``pulse-scan`` product: writer and reader of ``/pulse/...`` (contract, issue 15).

Layout (every dataset with ``units``)::

    /pulse/amp        (nA,)      "1"       relative pulse amplitude A
    /pulse/omega      (nW,)      "1"       pulse angular frequency Omega (tau units, rad/tau)
    /pulse/U0_c       (nA, nW)   "1"       critical mean flow (inf: no U0 <= u0_max closes)
    /pulse/monotone   (nA, nW)   "1"       1 where the scan's closing set was one tail
    /pulse/n_breaks   (nA, nW)   "1"       open scan points above the first closing one
    /pulse/U0_c_over_U0_star (nA, nW) "1"
    attrs of /pulse: U0_star, U0_saddle_node, phase (rad), t_max, dt, x_div, tol, n_scan,
    abar, zeta, lambda

Also the readers of a measured pulse for ``simulate --pulse-file``: a CSV of one period
(:func:`read_waveform_csv`) or a window of an ingest HDF5 (:func:`read_flow_window`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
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

GROUP = "pulse"
_REQUIRED = ("pulse/amp", "pulse/omega", "pulse/U0_c", "pulse/monotone")


def write_pulse_scan(
    path: str | os.PathLike,
    provenance: Provenance,
    *,
    amp: np.ndarray,
    omega: np.ndarray,
    u0_c: np.ndarray,
    monotone: np.ndarray,
    n_breaks: np.ndarray,
    u0_star: float,
    attrs: dict[str, Any],
    root_attrs: dict[str, Any] | None = None,
) -> None:
    """Write the scan atomically (``h5_output``)."""
    with h5_output(path, provenance, root_attrs=root_attrs) as f:
        g = f.create_group(GROUP)
        put_coord(
            g,
            "amp",
            np.asarray(amp, dtype=float),
            units="1",
            long_name="relative pulse amplitude A",
            description="relative pulse amplitude A: U = U0 (1 + A sin(Omega tau + phase))",
        )
        put_coord(
            g,
            "omega",
            np.asarray(omega, dtype=float),
            units="1",
            long_name="pulse angular frequency Omega",
            description="pulse angular frequency Omega in tau units (rad per tau)",
        )
        grid = []  # (amp, omega) datasets: labelled on both coordinates
        grid.append(
            put(
                g,
                "U0_c",
                np.asarray(u0_c, dtype=float),
                units="1",
                description="(nA, nOmega) critical mean flow: smallest U0 closing by t_max "
                "(first crossing of the scan); inf = none up to the scan's top",
                long_name="critical mean flow U0_c",
            )
        )
        grid.append(
            put(
                g,
                "monotone",
                np.asarray(monotone, dtype=np.int8),
                units="1",
                description="1: every scan point above the first closing one closes",
                long_name="closing set is one tail",
            )
        )
        grid.append(
            put(
                g,
                "n_breaks",
                np.asarray(n_breaks, dtype=np.int64),
                units="1",
                description="open scan points above the first closing one",
                long_name="open scan points above the first closing one",
            )
        )
        with np.errstate(invalid="ignore"):
            grid.append(
                put(
                    g,
                    "U0_c_over_U0_star",
                    np.asarray(u0_c, dtype=float) / u0_star,
                    units="1",
                    long_name="U0_c / U0_star",
                )
            )
        for ds in grid:
            attach_dims(ds, "amp", "omega")
        set_nxdata(g, "U0_c", ["amp", "omega"])
        set_attrs(g, {"U0_star": float(u0_star), **attrs})


@dataclass(frozen=True)
class PulseScanFile:
    amp: np.ndarray
    omega: np.ndarray
    u0_c: np.ndarray
    monotone: np.ndarray
    attrs: dict[str, Any]


def read_pulse_scan(path: str | os.PathLike) -> PulseScanFile:
    """Read a ``pulse-scan`` HDF5 (``DataError`` naming the file if it is not one)."""
    with open_h5(path, require=_REQUIRED) as f:
        g = f[GROUP]
        amp = np.asarray(g["amp"][...], dtype=float)
        omega = np.asarray(g["omega"][...], dtype=float)
        u0c = np.asarray(g["U0_c"][...], dtype=float)
        mono = np.asarray(g["monotone"][...]).astype(bool)
        attrs = {k: v for k, v in decode_attrs(g.attrs).items() if k not in NX_ATTRS}
    if u0c.shape != (amp.size, omega.size) or mono.shape != u0c.shape:
        raise DataError(
            f"/pulse/U0_c has shape {u0c.shape}, expected ({amp.size}, {omega.size}) (amp x omega)",
            path=path,
        )
    return PulseScanFile(amp, omega, u0c, mono, attrs)


def read_waveform_csv(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """``(t_s, Q_mL_s)`` of a CSV with those columns (``DataError`` naming the file)."""
    from valvectl.io.tables import read_csv_columns

    cols = read_csv_columns(path)
    for c in ("t_s", "Q_mL_s"):
        if c not in cols or cols[c].dtype.kind != "f":
            raise DataError(
                f"expected a numeric column {c!r} (columns t_s, Q_mL_s: one period of the flow)",
                path=path,
            )
    return cols["t_s"], cols["Q_mL_s"]


def read_flow_window(
    path: str | os.PathLike, t0: float, t1: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(t_s, Q_mL_s)`` of an ingest HDF5 (``/sensors/t``, ``/sensors/Q``) with
    ``t0 <= t < t1`` (``DataError`` naming the file if unreadable or too few samples)."""
    with open_h5(path, require=("sensors/t", "sensors/Q"), what="valvectl ingest output") as f:
        try:
            t = np.asarray(f["sensors/t"][...], dtype=float)
            q = np.asarray(f["sensors/Q"][...], dtype=float)
        except (OSError, RuntimeError, TypeError, ValueError) as exc:
            raise DataError(f"unreadable /sensors/t or /sensors/Q ({exc})", path=path) from None
    m = (t >= t0) & (t < t1) & np.isfinite(t) & np.isfinite(q)
    if int(m.sum()) < 4:
        raise DataError(
            f"only {int(m.sum())} finite flow samples in the window [{t0:g}, {t1:g}) s (need >= 4)",
            path=path,
        )
    return t[m], q[m]
