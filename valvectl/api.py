"""The Python API: one path-based function per stage, each returning labelled data.

``valvectl.ingest``, ``valvectl.fit_c``, ``valvectl.analyze_video``, ``valvectl.simulate``
and ``valvectl.fit_wait`` are thin wrappers of the application layer
(:mod:`valvectl.app`): the same validation, the same numbers, the same HDF5 layout as
the CLI. Each returns a :class:`Result`:

- ``.to_xarray()``: the product's main group (``/sensors``, ``/pq``, ``/video``,
  ``/sim``, ``/fit``) as an ``xarray.Dataset`` (needs ``pip install valvectl[xarray]``);
  ``.to_xarray("sim/paths")``, ``.to_xarray("video/events")``: another group;
- ``.to_dataframe()``: the same as a ``pandas.DataFrame``, one row per sample (without
  xarray too); tables (``"sensors/log/rejected"``, ``"pq/tables/fits"``) are DataFrames;
- ``.data``: every group (:class:`valvectl.io.load.Output`, what ``valvectl.load(out)``
  gives), ``.out``: the file written (with ``out=``), ``.result``: the application
  layer's result (its attributes are also reachable on the Result: ``r.summary()``).

With ``out=None`` the product is written to a temporary file, read back into memory and
the file deleted: the labelled data are exactly what a file would hold (one writer, one
reader, docs/api.md).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

PathLike = str | os.PathLike


@dataclass
class Result:
    """A stage's result: labelled data (``to_xarray``/``to_dataframe``) and the
    application layer's result (``result``; its attributes are reachable here too)."""

    result: Any
    data: Any  # valvectl.io.load.Output
    group: str  # the main group
    out: Path | None = None

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name in ("result", "data", "group", "out"):
            raise AttributeError(name)
        return getattr(self.result, name)

    def __repr__(self) -> str:
        where = f", out={str(self.out)!r}" if self.out else ""
        return f"Result({type(self.result).__name__}, groups={list(self.data)}{where})"

    def to_xarray(self, group: str | None = None):
        """The group (default: the main one) as an ``xarray.Dataset`` (tables: a
        ``pandas.DataFrame``)."""
        from valvectl.io.load import _have_xarray

        g = self.data[group or self.group]
        if not hasattr(g, "data_vars") and not _have_xarray():
            raise ImportError(
                "to_xarray() needs xarray and h5netcdf: pip install 'valvectl[xarray]'"
            )
        return g

    def to_dataframe(self, group: str | None = None):
        """The group (default: the main one) as a ``pandas.DataFrame``, one row per
        sample (indexed by the coordinates)."""
        g = self.data[group or self.group]
        return g.to_dataframe() if hasattr(g, "data_vars") else g

    def load(self):
        """Every group (:class:`valvectl.io.load.Output`)."""
        return self.data


@contextlib.contextmanager
def _target(out: PathLike | None, name: str) -> Iterator[Path]:
    if out is not None:
        yield Path(out)
        return
    with tempfile.TemporaryDirectory(prefix="valvectl-") as d:
        yield Path(d) / name


def _result(res: Any, path: Path, group: str, out: PathLike | None, engine: str) -> Result:
    from valvectl.io.load import load

    return Result(res, load(path, engine=engine), group, None if out is None else Path(out))


# --------------------------------------------------------------------------- stages
def ingest(
    paths: PathLike | Sequence[PathLike],
    *,
    rig: PathLike,
    out: PathLike | None = None,
    engine: str = "auto",
    **kw: Any,
) -> Result:
    """Ingest Arduino log file(s) of one recording with the rig file ``rig``
    (:func:`valvectl.app.sensors.ingest`; ``kw``: its options, e.g. ``reporter``).

    ``to_xarray()``: ``/sensors`` (``p``, ``Q``, ... on ``t``); the rejected lines:
    ``to_dataframe("sensors/log/rejected")``."""
    from valvectl.app.sensors import ingest as _ingest
    from valvectl.io.sensors_h5 import write_sensors

    logs = [paths] if isinstance(paths, str | os.PathLike) else list(paths)
    r = _ingest(logs, rig=rig, **kw)
    with _target(out, "sensors.h5") as p:
        write_sensors(p, r.result, r.provenance())
        return _result(r, p, "sensors", out, engine)


def fit_c(
    sensors: PathLike,
    *,
    cone: PathLike,
    out: PathLike | None = None,
    engine: str = "auto",
    **kw: Any,
) -> Result:
    """Contraction coefficient per p-Q branch of an ``ingest`` output
    (:func:`valvectl.app.sensors.fit_c`; ``kw``: ``exact``, ``seide_form``, ...).

    ``to_xarray()``: ``/pq`` (``p``, ``Q``, ``branch`` on ``t``); the fits:
    ``to_dataframe("pq/tables/fits")``; ``r.results``: the ``fit-c --json`` object."""
    from valvectl.app.sensors import fit_c as _fit_c
    from valvectl.io.sensors_h5 import write_pq

    r = _fit_c(sensors, cone=cone, **kw)
    with _target(out, "fit.h5") as p:
        write_pq(p, r.fit, r.provenance(), p_s_form=r.seide_form, results=r.results)
        return _result(r, p, "pq", out, engine)


def analyze_video(
    path: PathLike,
    *,
    mm_per_px: float | None = None,
    out: PathLike | None = None,
    engine: str = "auto",
    **kw: Any,
) -> Result:
    """Orifice area S(t) of a video (:func:`valvectl.app.video.analyze_video`; ``kw``:
    ``roi``, ``frames``, ``polarity``, ``fps``, ...). Areas in mm^2 with ``mm_per_px``,
    else px^2.

    ``to_xarray()``: ``/video`` (``area``, ``dS_over_S``, ``status``, ... on ``frame``,
    with ``t`` a coordinate); closure events: ``to_xarray("video/events")``."""
    from valvectl.app.video import analyze_video_to_file

    with _target(out, "video.h5") as p:
        r = analyze_video_to_file(path, p, mm_per_px=mm_per_px, **kw)
        return _result(r, p, "video", out, engine)


def simulate(
    *,
    u0: Any = None,
    n_runs: int = 5000,
    out: PathLike | None = None,
    engine: str = "auto",
    **kw: Any,
) -> Result:
    """Waiting times of the oscillator per U0 (:func:`valvectl.app.sim.simulate`;
    ``kw``: ``sigma``, ``t_max``, ``seed``, ``seed_by``, ``save_paths``, ``cone`` with
    ``u0_mm_s``, ...).

    ``to_xarray()``: ``/sim`` (``t_wait`` on ``U0`` x ``run``, ``t_laminar`` on U0);
    with ``save_paths=K``: ``to_xarray("sim/paths")`` (``x`` on U0 x run x tau)."""
    import numpy as np

    from valvectl.app.sim import simulate as _simulate

    if u0 is not None:
        u0 = np.atleast_1d(np.asarray(u0, dtype=float))
    with _target(out, "sim.h5") as p:
        r = _simulate(u0=u0, n_runs=n_runs, out=p, checkpoint=out is not None, **kw)
        return _result(r, p, "sim", out, engine)


def fit_wait(
    sim: PathLike | Result, *, out: PathLike | None = None, engine: str = "auto", **kw: Any
) -> Result:
    """Fréchet fit per U0 of a ``simulate`` output and the plateau power law
    (:func:`valvectl.app.fits.fit_wait`; ``kw``: ``u0_star``, ``ci``, ``likelihood``,
    ...). ``sim``: a file or a :func:`simulate` Result that has ``out``.

    ``to_xarray()``: ``/fit`` (``a``, ``s``, ``mode``, ... on ``U0``); the power law:
    ``r.summary()``."""
    from valvectl.app.fits import fit_wait as _fit_wait

    if isinstance(sim, Result):
        if sim.out is None:
            raise ValueError(
                "fit_wait: the simulate Result has no file: give simulate(..., out=PATH)"
            )
        sim = sim.out
    with _target(out, "fit.h5") as p:
        r = _fit_wait(sim, out=p, **kw)
        return _result(r, p, "fit", out, engine)
