"""``valvectl video-info`` and ``valvectl extract``: parse, call :mod:`valvectl.app.video`,
print. Option help: the ``Options:`` block of each docstring."""

from __future__ import annotations

from pathlib import Path

import typer

from valvectl.cli._common import A, O, emit_json, info, register, reporter


def register_all(app: typer.Typer) -> None:
    register(app, video_info, extract)


def video_info(
    video: Path = A(..., help="Video (.avi .mp4 .mkv .tif .cine) or image folder."),
    as_json: bool = O(False, "--json", help="Print one JSON object on stdout."),
) -> None:
    """Metadata of a video: frame count (counted by decoding for AVI/MP4/MKV), size, bit
    depth, nominal and measured frame rate (from per-frame timestamps where the file has
    them), first frame number (negative: pre-trigger frames), format.

    Example: valvectl video-info run3.cine --json
    """
    from valvectl.app.video import video_info as run

    res = run(video, reporter=reporter())
    emit_json(res.record) if as_json else info(res.as_text())


def extract(
    video: Path = A(..., help="Video file or image folder."),
    out: Path = O(..., "--out", help="Output HDF5 file (written atomically)."),
    frames: str | None = O(None, "--frames"),
) -> None:
    """Write decoded frames exactly as stored (after unpacking; rows top-down; uint8 or
    uint16, no rescaling) to HDF5: /frames (n, height, width), /frame_number, /t (s, 0 at
    the trigger frame where the file knows it). Only the frames selected by --frames are
    decoded.

    Example: valvectl extract run3.cine --out run3_frames.h5 --frames 0:1000:10

    Options:
      --frames: A:B[:STEP]: a Python slice of 0-based frame positions (B excluded; STEP =
        every STEP-th frame), not a linspace like --u0 START:STOP:N.
    """
    from valvectl.app.video import extract as run

    r = run(video, out, frames=frames, reporter=reporter())
    info(f"extract: {r.n_frames} frames {r.width}x{r.height} {r.dtype} -> {out}")
