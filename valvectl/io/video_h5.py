"""The two video HDF5 products: ``analyze-video``'s ``/video`` and ``extract``'s
``/frames`` (a writer and a reader each; the layouts are the contract's, docs/video-analysis.md).

Labelled layout (issue 12): ``/video/frame`` (0-based position in the file) is the
dimension of every per-frame dataset, ``/video/t`` a coordinate on it (CF
``coordinates`` attribute; ``xarray.open_dataset(path, group="video",
engine="h5netcdf")`` shows both); the closure events are in ``/video/events`` (coordinate
``event``; ``closure_t``, ``closure_frame``, before issue 12 in ``/video``). Extract's
root has a dimension ``frame`` (the same positions as ``/position``) with ``y``, ``x``
(pixel row and column) for ``/frames``.

Writers are atomic (:func:`valvectl.io.h5.h5_output`) and take ``root_attrs=`` for extra
root attributes in the same write (a figure step's scene provenance).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from valvectl.provenance import Provenance

#: /video/status codes
STATUS_CODES = {"0": "ok", "1": "closed (area 0)", "2": "unreadable (NaN)"}
#: the ``method`` attribute of /video/area_sd
AREA_SD_METHOD = (
    "first-order propagation through the linear coverage c = (I - A) / (O - A) of the "
    "edge band: sensor noise of the band pixels, noise of the local shell level's box "
    "mean, shell structure the shell model misses (learned: finer than its smoothing; "
    "extrapolated under the orifice: measured by hiding a strip of the reference's shell, "
    "with its correlation length), and the mean coverage on the band's outer rim beyond "
    "the noise (valvectl.video.uncertainty, docs/video-analysis.md 'Area uncertainty')"
)


# ------------------------------------------------------------------ /video (analyze-video)
def write_video(
    path: str | os.PathLike,
    res,
    provenance: Provenance,
    *,
    mm_per_px: float | None,
    scale_from: str | None,
    root_attrs: Mapping[str, Any] | None = None,
    overlay: str | os.PathLike | None = None,
    overlay_png: bytes | None = None,
) -> None:
    """Write a :class:`valvectl.video.analyze.VideoAnalysis` as ``/video``.

    Areas are in mm^2 with ``mm_per_px`` (attribute ``mm_per_px`` and ``scale_from``),
    else px^2. With ``overlay`` (a path) and ``overlay_png`` (its bytes) both files are
    written or neither: the PNG's temporary is filled first, the HDF5 committed, then the
    PNG renamed into place.
    """
    if overlay is None:
        _write_video(path, res, provenance, mm_per_px, scale_from, root_attrs)
        return
    from valvectl.io.atomic import atomic_path

    with atomic_path(overlay) as tmp_png:
        tmp_png.write_bytes(overlay_png or b"")
        _write_video(path, res, provenance, mm_per_px, scale_from, root_attrs)


def _write_video(path, res, provenance, mm_per_px, scale_from, root_attrs) -> None:
    from valvectl.io.h5 import (
        attach_dims,
        h5_output,
        put,
        put_coord,
        set_attrs,
        set_flags,
        set_nxdata,
    )
    from valvectl.provenance import to_json
    from valvectl.video.quality import FLAG_AREA_UNCERTAIN

    k2 = (mm_per_px or 1.0) ** 2
    au = "mm^2" if mm_per_px else "px^2"
    cl = res.closure
    with h5_output(path, provenance, root_attrs=root_attrs) as f:
        g = f.create_group("video")
        put_coord(
            g, "frame", res.frame, units="1", long_name="frame (0-based position in the file)"
        )
        per_frame = [
            put(g, "t", res.t, units="s", long_name="time"),
            put(g, "area", res.area_px2 * k2, units=au, long_name="orifice area S"),
            put(g, "dS", res.dS_px2 * k2, units=au, long_name="area change dS"),
            put(
                g,
                "dS_over_S",
                res.dS_over_S,
                units="1",
                long_name="dS / S_ref",
                description="dS / S_ref (S_ref: area in the reference frame)",
            ),
            set_flags(
                put(
                    g,
                    "status",
                    res.status,
                    units="1",
                    long_name="frame status",
                    codes=to_json(STATUS_CODES),
                ),
                {int(k): v for k, v in STATUS_CODES.items()},
            ),
            put(
                g,
                "n_components",
                res.n_components,
                units="1",
                long_name="number of openings",
                description="separate openings (leak channels) detected",
            ),
        ]
        if res.quality.size == res.frame.size:  # issue 13: per-frame quality bit flags
            from valvectl.video.quality import QUALITY_DTYPE, cf_attrs

            per_frame.append(
                put(
                    g,
                    "quality",
                    np.asarray(res.quality).astype(QUALITY_DTYPE),
                    units="1",
                    long_name="frame quality flags",
                    **cf_attrs(),
                )
            )
        sd = getattr(res, "area_sd_px2", None)
        if sd is not None and np.asarray(sd).size == res.frame.size:
            nz = getattr(res.setup, "noise", None)  # what the reference frame showed
            per_frame.append(
                put(
                    g,
                    "area_sd",
                    np.asarray(sd, float) * k2,
                    units=au,
                    long_name="standard uncertainty of the orifice area S",
                    method=AREA_SD_METHOD,
                    max_area_sd=float(getattr(res, "max_area_sd", float("nan"))),
                    description="predicted 1-sigma uncertainty of /video/area from the "
                    "frame's edge band (NaN: closed or unreadable); frames with "
                    "area_sd > max_area_sd * area carry quality bit 256 (area_uncertain)",
                    **({} if nz is None else nz.as_attrs()),
                )
            )
        for ds in per_frame:
            attach_dims(ds, "frame")
            if ds.name.rsplit("/", 1)[-1] != "t":
                ds.attrs["coordinates"] = "t"  # CF: t is a coordinate on frame
        set_nxdata(g, "area", ["frame"])
        ev = g.create_group("events")  # one row per closure event (often none)
        put_coord(
            ev,
            "event",
            np.arange(len(cl.events_t), dtype=np.int64),
            units="1",
            long_name="closure event",
        )
        attach_dims(
            put(
                ev, "closure_t", np.asarray(cl.events_t, float), units="s", long_name="closure time"
            ),
            "event",
        )
        attach_dims(
            put(
                ev,
                "closure_frame",
                np.asarray(cl.events_frame, np.int64),
                units="1",
                long_name="closure frame",
            ),
            "event",
        )
        set_nxdata(ev, "closure_t", ["event"])
        x, y, w, h = res.setup.roi
        attrs = {
            "reference_frame": int(res.setup.reference_frame),
            "fps": float(res.fps),
            "roi": [int(x), int(y), int(w), int(h)],
            "polarity": res.setup.polarity,
            "S_ref": float(res.setup.s_ref_px2 * k2),
            "area_units": au,
            "closure_time_s": float(cl.t_close),
            "closure_frame_first": int(cl.frame_close),
            "buckling_onset_s": float(cl.t_onset),
            "closure_definition": (
                f"S < {cl.closed_frac} S_ref for >= {cl.hold} analysed "
                f"frames; onset: last dS/S_ref < {cl.onset_level} before"
            ),
            "reasons": to_json(res.reasons),
            "n_ok": int((res.status == 0).sum()),
            "n_closed": int((res.status == 1).sum()),
            "n_unreadable": int((res.status == 2).sum()),
            "n_flagged": int((res.quality != 0).sum()),
            "n_area_uncertain": int(((np.asarray(res.quality) & FLAG_AREA_UNCERTAIN) != 0).sum()),
        }
        if mm_per_px:
            attrs["mm_per_px"] = float(mm_per_px)
            attrs["scale_from"] = scale_from
        set_attrs(g, attrs)


@dataclass(frozen=True)
class VideoProduct:
    """What :func:`read_video` returns: the ``/video`` arrays and attributes."""

    frame: np.ndarray
    t: np.ndarray  # s
    area: np.ndarray  # area_units
    dS: np.ndarray  # area_units
    dS_over_S: np.ndarray  # 1
    status: np.ndarray  # 0 ok, 1 closed, 2 unreadable
    n_components: np.ndarray
    closure_t: np.ndarray  # s
    closure_frame: np.ndarray
    #: quality bit flags (uint16; uint8 in files written before the area uncertainty; all
    #: 0 in files written before the flags)
    quality: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint16))
    #: standard uncertainty of ``area`` (area_units; NaN in files written before it)
    area_sd: np.ndarray = field(default_factory=lambda: np.zeros(0))
    attrs: dict = field(default_factory=dict)  # /video attributes (decoded)
    root: dict = field(default_factory=dict)  # provenance (decoded)

    @property
    def area_units(self) -> str:
        return str(self.attrs.get("area_units", "px^2"))


_VIDEO_ARRAYS = (
    "frame",
    "t",
    "area",
    "dS",
    "dS_over_S",
    "status",
    "n_components",
    "closure_t",
    "closure_frame",
)


def read_video(path: str | os.PathLike) -> VideoProduct:
    """Read an ``analyze-video`` output (``DataError`` naming the file if it is not one)."""
    from valvectl.errors import DataError
    from valvectl.io.h5 import decode_attrs, open_h5

    with open_h5(
        path, require=[f"video/{k}" for k in _VIDEO_ARRAYS[:6]], what="analyze-video output"
    ) as f:
        try:
            g = f["video"]
            ev = g["events"] if "events" in g else g  # before issue 12: in /video
            arrays = {}
            for k in _VIDEO_ARRAYS:
                src = ev if k.startswith("closure_") else g
                arrays[k] = src[k][()] if k in src else np.zeros(0)
            n = arrays["frame"].size
            arrays["quality"] = (
                g["quality"][()].astype(np.uint16) if "quality" in g else np.zeros(n, np.uint16)
            )
            arrays["area_sd"] = g["area_sd"][()] if "area_sd" in g else np.full(n, np.nan)
            attrs = {
                k: v.tolist() if isinstance(v, np.ndarray) else v
                for k, v in decode_attrs(g.attrs).items()
            }  # roi: a list
            return VideoProduct(**arrays, attrs=attrs, root=decode_attrs(f.attrs))
        except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
            raise DataError(
                f"damaged analyze-video output ({exc.__class__.__name__})", path=Path(path)
            ) from None


# ------------------------------------------------------------------ /frames (extract)
@dataclass(frozen=True)
class FrameIndex:
    """Per-frame index of an extract, known once the frames are decoded."""

    frame_number: np.ndarray  # camera frame number (negative: before the trigger)
    t: np.ndarray  # s
    t_source: str  # where t comes from
    t_zero: str  # what t = 0 is
    attrs: dict = field(default_factory=dict)  # extra root attributes (video-info record)


def write_frames(
    path: str | os.PathLike,
    provenance: Provenance,
    frames: Iterable[tuple[int, np.ndarray]],
    *,
    height: int,
    width: int,
    dtype,
    bit_depth: int,
    index: Callable[[np.ndarray], FrameIndex],
    root_attrs: Mapping[str, Any] | None = None,
    block: int = 64,
) -> np.ndarray:
    """Stream ``(position, frame)`` pairs into ``/frames`` (n, height, width), exactly as
    given (gzip 1 + shuffle, one frame per chunk), 64 at a time.

    After the last frame ``index(positions)`` gives ``/frame_number``, ``/t`` and extra
    root attributes (it may raise, e.g. for an empty selection: nothing is written).
    Returns the positions written.
    """
    from valvectl.io.h5 import attach_dims, h5_output, put, put_coord, set_attrs, set_nxdata

    with h5_output(path, provenance, root_attrs=root_attrs) as f:
        ds = f.create_dataset(
            "frames",
            shape=(0, height, width),
            maxshape=(None, height, width),
            dtype=dtype,
            chunks=(1, height, width),
            compression="gzip",
            compression_opts=1,
            shuffle=True,
        )
        ds.attrs["units"] = "1"
        ds.attrs["description"] = "pixel values exactly as stored (after unpacking), rows top-down"
        ds.attrs["bit_depth"] = int(bit_depth)
        ds.attrs["long_name"] = "pixel value"
        got: list[int] = []
        buf: list[np.ndarray] = []

        def flush():
            if buf:
                k = ds.shape[0]
                ds.resize(k + len(buf), axis=0)
                ds[k:] = np.stack(buf)
                buf.clear()

        for i, fr in frames:
            got.append(i)
            buf.append(fr)
            if len(buf) >= block:
                flush()
        flush()
        idx = np.asarray(got, dtype=np.int64)
        ix = index(idx)
        put_coord(f, "frame", idx, units="1", long_name="frame (0-based position in the file)")
        put_coord(
            f, "y", np.arange(height, dtype=np.int64), units="px", long_name="pixel row (top-down)"
        )
        put_coord(f, "x", np.arange(width, dtype=np.int64), units="px", long_name="pixel column")
        attach_dims(ds, "frame", "y", "x")
        per_frame = [
            put(
                f,
                "frame_number",
                ix.frame_number,
                units="1",
                long_name="camera frame number",
                description="camera frame number (negative: before the trigger)",
            ),
            put(
                f,
                "position",
                idx,
                units="1",
                long_name="position in the file",
                description="0-based position in the file",
            ),
            put(f, "t", ix.t, units="s", long_name="time", source=ix.t_source, zero=ix.t_zero),
        ]
        for d in per_frame:
            attach_dims(d, "frame")
        ds.attrs["coordinates"] = "t frame_number"
        set_attrs(f, ix.attrs)
        set_nxdata(f, "frames", ["frame", "y", "x"])
    return idx


@dataclass(frozen=True)
class FramesProduct:
    """What :func:`read_frames` returns."""

    frames: np.ndarray  # (n, height, width) uint8 / uint16
    frame_number: np.ndarray
    position: np.ndarray
    t: np.ndarray  # s
    attrs: dict = field(default_factory=dict)


def read_frames(path: str | os.PathLike, *, select: slice = slice(None)) -> FramesProduct:
    """Read an ``extract`` output (``select``: which of its frames, a slice)."""
    from valvectl.errors import DataError
    from valvectl.io.h5 import decode_attrs, open_h5

    with open_h5(
        path, require=["frames", "frame_number", "position", "t"], what="extract output"
    ) as f:
        try:
            return FramesProduct(
                frames=f["frames"][select],
                frame_number=f["frame_number"][select],
                position=f["position"][select],
                t=f["t"][select],
                attrs=decode_attrs(f.attrs),
            )
        except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
            raise DataError(
                f"damaged extract output ({exc.__class__.__name__})", path=Path(path)
            ) from None
