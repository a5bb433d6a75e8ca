"""``valvectl video-info`` and ``valvectl extract``: metadata and raw frames of a video.

Thin shell over :func:`valvectl.video.sources.open_source` (AVI/MP4/MKV via OpenCV,
TIFF stacks, image folders, Phantom ``.cine``).
"""

from __future__ import annotations

import math
from pathlib import Path

import typer

from valvectl.cli._common import emit_json, info, parse_slice, progress, warn
from valvectl.errors import ConfigError

_INFO_HELP = (
    "Metadata of a video: frame count (counted by decoding for AVI/MP4/MKV), size, bit "
    "depth, nominal and measured frame rate (from per-frame timestamps where the file has "
    "them), first frame number (negative: pre-trigger frames), format.\n\n"
    "Example: valvectl video-info run3.cine --json"
)
_EXTRACT_HELP = (
    "Write decoded frames exactly as stored (after unpacking; rows top-down; uint8 or "
    "uint16, no rescaling) to HDF5: /frames (n, height, width), /frame_number, /t (s, 0 at "
    "the trigger frame where the file knows it). Only the frames selected by --frames are "
    "decoded.\n\n"
    "Example: valvectl extract run3.cine --out run3_frames.h5 --frames 0:1000:10"
)

INFO_KEYS = ("n_frames", "width", "height", "bit_depth", "fps_nominal", "fps_measured",
             "first_frame_number", "format")


def _num(x):
    """JSON-friendly: NaN (unknown) -> None."""
    if isinstance(x, float) and math.isnan(x):
        return None
    return x


def video_info(
    video: Path = typer.Argument(..., help="Video (.avi .mp4 .mkv .tif .cine) or image folder."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
) -> None:
    from valvectl.video.sources import open_source

    with open_source(video) as src:
        if src.n_frames_if_known is None and hasattr(src, "count_frames"):
            # a video container: counted by decoding (the container's count is unreliable)
            est = int(getattr(src, "meta", {}).get("container_frame_count") or 0)
            with progress(est or None, "counting frames") as advance:
                src.count_frames(advance)
        rec = src.info()
        meta = dict(getattr(src, "meta", {}) or {})
        short = src.shortfall()
    if short:
        warn(short)
    rec = {k: _num(rec[k]) for k in INFO_KEYS}
    if as_json:
        emit_json(rec)
        return
    lines = [str(video)]
    lines += [f"  {k:<19} {v}" for k, v in rec.items()]
    lines += [f"  {k:<19} {v}" for k, v in meta.items() if v is not None]
    info("\n".join(lines))


def _selection(src, a, b, step, text):
    """``(start, stop, step, n)`` for A:B:STEP; ``n`` (the file's frame count) is looked up
    only when needed or cheap, so a video container is not decoded twice."""
    negative = (a is not None and a < 0) or (b is not None and b < 0)
    if negative or src.n_frames_if_known is not None:
        n = src.n_frames
        start, stop, step = slice(a, b, step).indices(n)
        if len(range(start, stop, step)) == 0:
            raise ConfigError(f"option --frames = {text!r} selects no frames "
                              f"(the video has {n})")
        return start, stop, step, n
    return a or 0, b, step, None


def extract(
    video: Path = typer.Argument(..., help="Video file or image folder."),
    out: Path = typer.Option(..., "--out", help="Output HDF5 file (written atomically)."),
    frames: str | None = typer.Option(None, "--frames",
                                      help="A:B[:STEP] 0-based positions (python slice)."),
) -> None:
    import numpy as np

    from valvectl.io.h5 import h5_output, put
    from valvectl.provenance import Provenance
    from valvectl.video.sources import open_source

    a, b, step = parse_slice(frames)
    with open_source(video) as src:
        start, stop, step, n_total = _selection(src, a, b, step, frames)
        total = len(range(start, stop, step)) if n_total is not None else 0
        h, w, dtype = src.height, src.width, src.dtype
        config = {"video": str(video), "frames": frames, "format": src.format}
        prov = Provenance.build(config, [video])
        with h5_output(out, prov) as f:
            ds = f.create_dataset("frames", shape=(0, h, w), maxshape=(None, h, w),
                                  dtype=dtype, chunks=(1, h, w), compression="gzip",
                                  compression_opts=1, shuffle=True)
            ds.attrs["units"] = "1"
            ds.attrs["description"] = ("pixel values exactly as stored (after unpacking), "
                                       "rows top-down")
            ds.attrs["bit_depth"] = int(src.bit_depth)
            got: list[int] = []
            block: list = []

            def flush():
                if block:
                    k = ds.shape[0]
                    ds.resize(k + len(block), axis=0)
                    ds[k:] = np.stack(block)
                    block.clear()

            with progress(total, "extract") as advance:
                for i, fr in src.iter_frames(start, stop, step):
                    got.append(i)
                    block.append(fr)
                    if len(block) >= 64:
                        flush()
                    advance(1)
                flush()
            if not got:
                raise ConfigError(f"option --frames = {frames!r} selects no frames "
                                  f"(the video has {src.n_frames})")
            idx = np.asarray(got, dtype=np.int64)
            put(f, "frame_number", src.first_frame_number + idx, units="1",
                description="camera frame number (negative: before the trigger)")
            put(f, "position", idx, units="1", description="0-based position in the file")
            if src.has_timestamps:
                t = np.asarray(src.timestamps(), dtype=float)[idx]
                t_from = "per-frame timestamps in the file"
            elif math.isfinite(src.fps_nominal) and src.fps_nominal > 0:
                t = (src.first_frame_number + idx) / src.fps_nominal
                t_from = "frame_number / fps_nominal"
            else:
                t = np.full(idx.shape, np.nan)
                t_from = "unknown (the file has no frame rate)"
            put(f, "t", t, units="s", source=t_from,
                zero="trigger (frame number 0)" if src.format == "cine" else "frame number 0")
            for k, v in src.info().items():
                if k != "n_frames":
                    f.attrs[k] = v
            known = src.n_frames_if_known
            f.attrs["n_frames_in_file"] = -1 if known is None else int(known)
        short = src.shortfall()
    if short:
        warn(short + "; extracted what was decoded")
    info(f"extract: {len(got)} frames {w}x{h} {np.dtype(dtype).name} -> {out}")


def register(app: typer.Typer) -> None:
    app.command("video-info", help=_INFO_HELP)(video_info)
    app.command("extract", help=_EXTRACT_HELP)(extract)
