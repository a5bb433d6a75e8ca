"""The trial table of ``valvectl identify`` (CSV) and the two HDF5 inputs a row can
name (an analyze-video output, an ingest output).

Columns (header row; unknown columns are refused):

- ``video``: a video file (analysed with analyze-video's defaults) or an analyze-video
  HDF5 output (``.h5``/``.hdf5``); relative paths are relative to the table's folder;
- ``Q_mL_s``: the mean flow (mL/s, > 0: impinging), or
- ``sensors``: an ingest HDF5 (``/sensors/t``, ``/sensors/Q``): the mean flow after the
  flow start;
- ``t0_s``: the video time (s) at which the flow starts. May be empty where a file
  carries a trigger: with ``sensors`` on the camera's clock (ingest with a trigger
  column) the flow start is where Q first exceeds half its final mean; else a video
  with pre-trigger frames (negative times, e.g. Phantom .cine) starts the flow at its
  trigger, t = 0. Otherwise an empty t0_s is an error naming the row.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from valvectl.errors import ConfigError, DataError
from valvectl.io.tables import read_csv_rows

COLUMNS = ("video", "Q_mL_s", "sensors", "t0_s")
H5_SUFFIXES = (".h5", ".hdf5")


@dataclass(frozen=True)
class TrialRow:
    line: int  # 1-based line in the table
    video: Path
    q_mL_s: float | None
    sensors: Path | None
    t0_s: float | None

    @property
    def is_h5(self) -> bool:
        return self.video.suffix.lower() in H5_SUFFIXES


def _num(cell: str, col: str, path: Path, line: int) -> float | None:
    c = cell.strip()
    if c == "":
        return None
    try:
        v = float(c)
    except ValueError:
        raise DataError(
            f"column {col}: {c!r} is not a number", path=path, where=f"line {line}"
        ) from None
    if not math.isfinite(v):
        raise DataError(f"column {col}: {c!r} must be finite", path=path, where=f"line {line}")
    return v


def read_trial_table(path: str | os.PathLike) -> list[TrialRow]:
    p = Path(path)
    rows = read_csv_rows(p, what="trial table")
    rows = [(i + 1, r) for i, r in enumerate(rows) if r and any(c.strip() for c in r)]
    if not rows:
        raise DataError("empty trial table (expected a header row: video,Q_mL_s,t0_s)", path=p)
    head = [h.strip() for h in rows[0][1]]
    unknown = [h for h in head if h not in COLUMNS]
    if unknown:
        raise ConfigError(
            f"unknown column(s) {', '.join(map(repr, unknown))} (allowed: {', '.join(COLUMNS)})",
            path=p,
            where="line 1",
        )
    if len(set(head)) != len(head):
        raise ConfigError("repeated column in the header", path=p, where="line 1")
    if "video" not in head:
        raise ConfigError("missing column 'video'", path=p, where="line 1")
    if "Q_mL_s" not in head and "sensors" not in head:
        raise ConfigError("needs a column 'Q_mL_s' or 'sensors'", path=p, where="line 1")
    out = []
    base = p.parent
    for line, r in rows[1:]:
        if len(r) != len(head):
            raise DataError(
                f"{len(r)} cells, the header has {len(head)}", path=p, where=f"line {line}"
            )
        cell = dict(zip(head, r, strict=True))
        v = cell["video"].strip()
        if not v:
            raise DataError("empty 'video' cell", path=p, where=f"line {line}")
        q = _num(cell.get("Q_mL_s", ""), "Q_mL_s", p, line)
        s = cell.get("sensors", "").strip()
        if q is None and not s:
            raise DataError("needs Q_mL_s or sensors", path=p, where=f"line {line}")
        if q is not None and s:
            raise DataError("give Q_mL_s or sensors, not both", path=p, where=f"line {line}")
        if q is not None and not q > 0:
            raise DataError(
                f"Q_mL_s = {q:g}: expected > 0 (impinging flow)", path=p, where=f"line {line}"
            )
        t0 = _num(cell.get("t0_s", ""), "t0_s", p, line)
        out.append(
            TrialRow(
                line=line, video=(base / v), q_mL_s=q, sensors=(base / s) if s else None, t0_s=t0
            )
        )
    if not out:
        raise DataError("the trial table has no rows", path=p)
    return out


@dataclass
class VideoSeries:
    """What identify needs of an analysed video."""

    t: np.ndarray  # s (video clock)
    area: np.ndarray  # mm^2 or px^2 (NaN: unreadable)
    dS: np.ndarray
    s_ref: float  # area of the reference frame
    closure_t: np.ndarray  # s, every closure event (first = closure)
    fps: float


def read_video_h5(path: str | os.PathLike) -> VideoSeries:
    """An analyze-video output (``/video/t``, ``/video/area``, ``/video/dS``)."""
    from valvectl.io.h5 import open_h5

    req = ["video/t", "video/area", "video/dS"]
    with open_h5(path, require=req, what="analyze-video output") as f:
        try:
            g = f["video"]
            t = np.asarray(g["t"][()], float)
            a = np.asarray(g["area"][()], float)
            d = np.asarray(g["dS"][()], float)
            s_ref = float(g.attrs.get("S_ref", np.nan))
            ct = np.asarray(g["closure_t"][()], float) if "closure_t" in g else np.zeros(0)
            fps = float(g.attrs.get("fps", np.nan))
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise DataError(
                f"damaged analyze-video output ({exc.__class__.__name__})", path=path
            ) from None
    if not (t.shape == a.shape == d.shape) or t.ndim != 1 or t.size < 2:
        raise DataError(
            "/video/t, /video/area, /video/dS must be 1-D of the same length", path=path
        )
    if not s_ref > 0:
        ok = np.isfinite(a)
        s_ref = float(a[ok][0]) if ok.any() else float("nan")
    return VideoSeries(t, a, d, s_ref, ct, fps)


def read_sensors_flow(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """``(t, Q)`` of an ingest output (s, mL/s)."""
    from valvectl.io.h5 import open_h5

    with open_h5(path, require=["sensors/t", "sensors/Q"], what="ingest output") as f:
        try:
            t = np.asarray(f["sensors/t"][()], float)
            q = np.asarray(f["sensors/Q"][()], float)
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise DataError(
                f"damaged ingest output ({exc.__class__.__name__})", path=path
            ) from None
    if t.shape != q.shape or t.ndim != 1 or t.size < 2:
        raise DataError("/sensors/t and /sensors/Q must be 1-D of the same length", path=path)
    return t, q
