"""The sensor products: ``/sensors`` (``ingest``), ``/pq`` (``fit-c``) and ``/measured``
(measured spike sequences, a figure step). One writer and one reader each; a writer
takes ``root_attrs`` (written beside the provenance in the same atomic write).

Layouts (units in every dataset's ``units`` attribute; docs/sensors.md):

- ``/sensors``: coordinate ``t`` (s; a dimension scale) and, on it, ``p`` (Pa), ``Q``
  (mL/s), ``clipped``, ``clipped_p``, ``clipped_Q``, ``segment``, ``source_file``,
  ``source_line``; tables ``log/rejected`` and ``log/segments`` (before issue 12:
  ``rejected`` and ``segments`` in ``/sensors``); attributes (zeros, sync, gaps,
  ``trigger_times``, ...); root attribute ``n_rejected``.
- ``/pq``: coordinate ``t`` and, on it, ``p``, ``Q``, ``branch`` (index into attribute
  ``branch_names``; CF flags), ``p_bar``, ``Q_bar`` (with a Seide pressure); tables
  ``tables/fits`` and ``tables/jumps`` (before: ``fits``, ``jumps`` in ``/pq``);
  attributes with the scalars and ``results`` (the ``fit-c --json`` object).
- ``/measured``: tables ``runs`` and ``spikes``; attributes (``U0_star``, scales).

Every group of per-sample datasets opens with
``xarray.open_dataset(path, group=G, engine="h5netcdf")`` with its coordinate, and its
``.to_dataframe()`` has one row per sample (docs/api.md). Readers accept both layouts.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from valvectl.errors import DataError
from valvectl.io.h5 import (
    attach_dims,
    h5_output,
    open_h5,
    put,
    put_coord,
    put_table,
    read_json_attr,
    set_attrs,
    set_flags,
    set_nxdata,
)

if TYPE_CHECKING:
    from valvectl.fit.contraction import PQFit
    from valvectl.provenance import Provenance
    from valvectl.sensors.pipeline import IngestResult

_H5_ERRORS = (OSError, RuntimeError, KeyError, ValueError, TypeError)


def _damaged(exc: Exception, what: str, path) -> DataError:
    msg = str(exc).splitlines()[0][:160] if str(exc) else ""
    return DataError(f"damaged or unexpected {what} ({exc.__class__.__name__}: {msg})", path=path)


# ------------------------------------------------------------------------- /sensors
def write_sensors(
    path: str | os.PathLike,
    res: IngestResult,
    provenance: Provenance,
    *,
    root_attrs: Mapping[str, Any] | None = None,
) -> None:
    """Write an ingested record (:class:`valvectl.sensors.pipeline.IngestResult`).

    Floats (noisy, barely compressible) are stored uncompressed, masks and indices with
    lzf (gzip costs ~2 s on a one-hour 1 kHz record)."""
    with h5_output(path, provenance, root_attrs=root_attrs) as f:
        g = f.create_group("sensors")
        put_coord(g, "t", res.t, units="s", long_name="time")
        per_sample = [
            put(g, "p", res.p, units="Pa", long_name="pressure"),
            put(g, "Q", res.Q, units="mL/s", long_name="flow rate"),
            put(
                g,
                "clipped",
                res.clipped,
                units="1",
                compress="lzf",
                long_name="clipped (p or Q at 0 or full scale of the ADC)",
                description="sample at 0 or full scale of the ADC on p or Q: not usable as data",
            ),
            put(g, "clipped_p", res.clipped_p, units="1", compress="lzf", long_name="p clipped"),
            put(g, "clipped_Q", res.clipped_Q, units="1", compress="lzf", long_name="Q clipped"),
            put(
                g,
                "segment",
                res.segment.astype(np.int32),
                units="1",
                compress="lzf",
                long_name="segment (a board reset starts a new one)",
            ),
            put(
                g,
                "source_file",
                res.source_file.astype(np.int32),
                units="1",
                compress="lzf",
                long_name="source file",
                description="index into the files attribute",
            ),
            put(
                g,
                "source_line",
                res.source_line,
                units="1",
                compress="lzf",
                long_name="line number in the source file",
            ),
        ]
        for ds in per_sample:
            attach_dims(ds, "t")
        set_nxdata(g, "p", ["t"])
        log = g.create_group("log")  # side tables: rows are lines/segments, not samples
        rj = res.rejected
        put_table(
            log,
            "rejected",
            {
                "file": np.asarray(rj["file"], dtype=object),
                "line_number": np.asarray(rj["line_number"], dtype=np.int64),
                # HDF5 strings cannot hold NUL: written as the 4 characters \x00
                "text": np.asarray(
                    [str(x).replace("\x00", "\\x00") for x in rj["text"]], dtype=object
                ),
                "reason": np.asarray(rj["reason"], dtype=object),
            },
            units={"file": "1", "line_number": "1", "text": "1", "reason": "1"},
        )
        seg = res.segments
        put_table(
            log,
            "segments",
            {
                "segment": np.asarray([s["segment"] for s in seg], dtype=np.int64),
                "kind": np.asarray([s["kind"] for s in seg], dtype=object),
                "file": np.asarray([s["file"] for s in seg], dtype=object),
                "first_line": np.asarray([s["first_line"] for s in seg], dtype=np.int64),
                "first_index": np.asarray([s["first_index"] for s in seg], dtype=np.int64),
                "n": np.asarray([s["n"] for s in seg], dtype=np.int64),
                "t_start": np.asarray([s["t_start"] for s in seg], dtype=float),
                "t_end": np.asarray([s["t_end"] for s in seg], dtype=float),
            },
            units={
                "segment": "1",
                "kind": "1",
                "file": "1",
                "first_line": "1",
                "first_index": "1",
                "n": "1",
                "t_start": "s",
                "t_end": "s",
            },
        )
        triggered = res.trigger_times is not None and res.trigger_times.size
        set_attrs(
            g,
            {
                "files": res.files,
                "n_segments": len(seg),
                "n_wraps": res.wraps,
                "gaps": [[int(i), float(s)] for i, s in res.gaps],
                "zero_p_Pa": res.zero_p,
                "zero_Q_mL_s": res.zero_Q,
                "zero_p_se_Pa": res.zero_p_se,
                "zero_Q_se_mL_s": res.zero_Q_se,
                "sync": res.sync,
                "time_zero": "camera trigger" if triggered else "first kept sample",
                "summary": res.summary(),
            },
        )
        if res.trigger_times is not None:
            g.attrs["trigger_times"] = np.asarray(res.trigger_times, dtype=float)
        f.attrs["n_rejected"] = res.n_rejected


@dataclass(frozen=True)
class SensorRecord:
    """What the sensor analyses read from an ``ingest`` output."""

    t: np.ndarray  # s
    p: np.ndarray  # Pa
    Q: np.ndarray  # mL/s
    clipped: np.ndarray  # bool (all False when the file has no /sensors/clipped)
    segment: np.ndarray  # int (all 0 when the file has no /sensors/segment)
    zero_se: tuple[float, float]  # standard errors of the p (Pa) and Q (mL/s) zeros


def read_sensors(path: str | os.PathLike) -> SensorRecord:
    """Read ``/sensors`` of an ``ingest`` output; a missing, damaged or foreign file is a
    ``DataError`` naming it."""
    import h5py

    f = open_h5(
        path, require=["sensors/t", "sensors/p", "sensors/Q"], what="valvectl ingest output"
    )
    try:  # damaged files fail in h5py with OSError/RuntimeError/KeyError at any access
        with f:
            optional = [n for n in ("clipped", "segment") if f"sensors/{n}" in f]
            from valvectl.io.h5 import check_read_sizes

            check_read_sizes(f, [f"sensors/{n}" for n in optional], path=path)
            for name in ["t", "p", "Q", *optional]:
                ds = f[f"sensors/{name}"]
                if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "fiub":
                    raise DataError(f"/sensors/{name} must be a numeric dataset", path=path)
            t = np.asarray(f["sensors/t"][()], float)
            p = np.asarray(f["sensors/p"][()], float)
            Q = np.asarray(f["sensors/Q"][()], float)
            clip = (
                np.asarray(f["sensors/clipped"][()], bool)
                if "clipped" in optional
                else np.zeros(t.size, bool)
            )
            seg = (
                np.asarray(f["sensors/segment"][()])
                if "segment" in optional
                else np.zeros(t.size, np.int32)
            )
            a = f["sensors"].attrs
            zse = (float(a.get("zero_p_se_Pa", 0.0)), float(a.get("zero_Q_se_mL_s", 0.0)))
    except _H5_ERRORS as exc:
        raise _damaged(exc, "/sensors data", path) from None
    if not (
        t.ndim == p.ndim == Q.ndim == seg.ndim == 1
        and t.size == p.size == Q.size == clip.size == seg.size
    ):
        raise DataError(
            "/sensors/t, p, Q, clipped, segment must be 1-D and of equal length", path=path
        )
    if t.size < 3:
        raise DataError(f"only {t.size} samples in /sensors", path=path)
    return SensorRecord(t, p, Q, clip, seg, zse)


# ------------------------------------------------------------------------------ /pq
_FIT_UNITS = {
    "branch": "1",
    "C": "1",
    "C_lo": "1",
    "C_hi": "1",
    "CS_mm2": "mm^2",
    "CS_lo_mm2": "mm^2",
    "CS_hi_mm2": "mm^2",
    "EOA_cm2": "cm^2",
    "t_start": "s",
    "t_end": "s",
    "n": "1",
}
_JUMP_UNITS = {
    "t": "s",
    "from": "1",
    "to": "1",
    "p_before": "Pa",
    "Q_before": "mL/s",
    "p_after": "Pa",
    "Q_after": "mL/s",
    "p_spike": "Pa",
}


def write_pq(
    path: str | os.PathLike,
    fit: PQFit,
    provenance: Provenance,
    *,
    p_s_form: str,
    results: Mapping[str, Any],
    root_attrs: Mapping[str, Any] | None = None,
) -> None:
    """Write a fitted p-Q record (:class:`valvectl.fit.contraction.PQFit`); ``results``
    is the summary object (``fit-c --json``), kept as the ``results`` attribute."""
    br, fits = fit.branches, fit.fits
    with h5_output(path, provenance, root_attrs=root_attrs) as f:
        gq = f.create_group("pq")
        put_coord(gq, "t", fit.t, units="s", compress=True, long_name="time")
        per_sample = [
            put(gq, "p", fit.p, units="Pa", compress=True, long_name="pressure"),
            put(gq, "Q", fit.Q, units="mL/s", compress=True, long_name="flow rate"),
        ]
        bds = put(
            gq,
            "branch",
            br.label.astype(np.int16),
            units="1",
            compress=True,
            long_name="flow branch",
            description="index into attribute branch_names; -1 = rest/clipped",
        )
        set_flags(
            bds,
            {
                -1: "rest_or_clipped",
                **{i: str(n).replace(" ", "_") for i, n in enumerate(br.names)},
            },
        )
        per_sample.append(bds)
        if fit.p_bar is not None:
            per_sample += [
                put(gq, "p_bar", fit.p_bar, units="1", compress=True, long_name="p / p_s"),
                put(
                    gq,
                    "Q_bar",
                    fit.Q_bar,
                    units="1",
                    compress=True,
                    long_name="scaled flow rate",
                    description="Q sqrt(rho/p_s)/(sqrt(2) C S) with each branch's C S",
                ),
            ]
        for ds in per_sample:
            attach_dims(ds, "t")
        set_nxdata(gq, "p", ["t"])
        tables = gq.create_group("tables")  # per-branch fits and per-event jumps
        names = list(fits)
        put_table(
            tables,
            "fits",
            {
                "branch": np.asarray(names, dtype=object),
                **{
                    k: np.asarray([getattr(fits[n], k) for n in names], dtype=float)
                    for k in (
                        "C",
                        "C_lo",
                        "C_hi",
                        "CS_mm2",
                        "CS_lo_mm2",
                        "CS_hi_mm2",
                        "EOA_cm2",
                        "t_start",
                        "t_end",
                    )
                },
                "n": np.asarray([fits[n].n for n in names], dtype=np.int64),
            },
            units=_FIT_UNITS,
        )
        js = br.jumps
        put_table(
            tables,
            "jumps",
            {
                "t": np.asarray([j["t"] for j in js], dtype=float),
                "from": np.asarray([j["from"] for j in js], dtype=object),
                "to": np.asarray([j["to"] for j in js], dtype=object),
                **{
                    k: np.asarray([j[k] for j in js], dtype=float)
                    for k in ("p_before", "Q_before", "p_after", "Q_after", "p_spike")
                },
            },
            units=_JUMP_UNITS,
        )
        set_attrs(
            gq,
            {
                "branch_names": br.names,
                "p_star_Pa": br.p_star,
                "Q_star_mL_s": br.Q_star,
                "t_star_s": br.t_star,
                "p_break_Pa": br.p_break,
                "p_s_Pa": fit.p_s,
                "p_s_form": p_s_form,
                "S_mm2": fit.S_mm2,
                "exact_form": fit.exact_form,
                "results": results,
            },
        )


@dataclass(frozen=True)
class PQRecord:
    """A ``fit-c`` output read back: per-sample arrays, the branch names, the ``fits``
    and ``jumps`` tables (column -> array) and the summary object."""

    t: np.ndarray
    p: np.ndarray
    Q: np.ndarray
    branch: np.ndarray
    branch_names: list[str]
    p_bar: np.ndarray | None
    Q_bar: np.ndarray | None
    fits: dict[str, np.ndarray]
    jumps: dict[str, np.ndarray]
    results: dict


def _table(ds) -> dict[str, np.ndarray]:
    arr = ds[()]
    return {
        c: (
            np.array([x.decode() if isinstance(x, bytes) else str(x) for x in arr[c]])
            if arr[c].dtype.kind in "OS"
            else arr[c]
        )
        for c in arr.dtype.names or ()
    }


def read_pq(path: str | os.PathLike) -> PQRecord:
    """Read ``/pq`` of a ``fit-c`` output (``DataError`` naming the file if unusable)."""
    need = ["pq/t", "pq/p", "pq/Q", "pq/branch"]
    f = open_h5(path, require=need, what="valvectl fit-c output")
    try:
        with f:
            g = f["pq"]
            tables = g["tables"] if "tables" in g else g  # before issue 12: in /pq
            if "fits" not in tables or "jumps" not in tables:
                raise DataError(
                    "not a valvectl fit-c output: missing /pq/tables/fits or /pq/tables/jumps",
                    path=path,
                )
            has_bar = "p_bar" in g and "Q_bar" in g
            return PQRecord(
                t=g["t"][()],
                p=g["p"][()],
                Q=g["Q"][()],
                branch=g["branch"][()],
                branch_names=list(read_json_attr(g, "branch_names", [])),
                p_bar=g["p_bar"][()] if has_bar else None,
                Q_bar=g["Q_bar"][()] if has_bar else None,
                fits=_table(tables["fits"]),
                jumps=_table(tables["jumps"]),
                results=read_json_attr(g, "results", {}),
            )
    except _H5_ERRORS as exc:
        raise _damaged(exc, "/pq data", path) from None


# ------------------------------------------------------------------------ /measured
_RUN_UNITS = {
    "segment": "1",
    "Q0_mL_s": "mL/s",
    "U0": "1",
    "n_spikes": "1",
    "collapsed": "1",
    "delta_last": "1",
    "t_last_s": "s",
    "t_collapse_s": "s",
    "t_start_s": "s",
    "t_end_s": "s",
}
_SPIKE_UNITS = {"segment": "1", "t_s": "s", "delta": "1"}


def write_measured_spikes(
    path: str | os.PathLike,
    runs: Mapping[str, np.ndarray],
    spikes: Mapping[str, np.ndarray],
    attrs: Mapping[str, Any],
    provenance: Provenance,
    *,
    root_attrs: Mapping[str, Any] | None = None,
) -> None:
    """Write measured spike sequences: tables ``/measured/runs`` (one row per run, columns
    of ``_RUN_UNITS``) and ``/measured/spikes`` (one row per spike), ``attrs`` on
    ``/measured``."""
    with h5_output(path, provenance, root_attrs=root_attrs) as f:
        g = f.create_group("measured")
        put_table(g, "runs", {k: np.asarray(runs[k]) for k in _RUN_UNITS}, units=_RUN_UNITS)
        put_table(g, "spikes", {k: np.asarray(spikes[k]) for k in _SPIKE_UNITS}, units=_SPIKE_UNITS)
        set_attrs(g, attrs)


def read_measured_spikes(
    path: str | os.PathLike,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict]:
    """``(runs, spikes, attrs)`` of a measured-spikes output (tables as column -> array)."""
    from valvectl.io.h5 import decode_attrs

    f = open_h5(path, require=["measured/runs", "measured/spikes"], what="measured-spikes output")
    try:
        with f:
            return (
                _table(f["measured/runs"]),
                _table(f["measured/spikes"]),
                decode_attrs(f["measured"].attrs),
            )
    except _H5_ERRORS as exc:
        raise _damaged(exc, "/measured data", path) from None
