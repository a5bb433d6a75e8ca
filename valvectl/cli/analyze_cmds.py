"""``valvectl analyze-video``: parse, call :mod:`valvectl.app.video`, print. Option help:
the ``Options:`` block of the docstring."""

from __future__ import annotations

from pathlib import Path

import typer

from valvectl.cli._common import A, O, choice, emit_json, info, register, reporter, values
from valvectl.errors import ConfigError, DataError

Polarity = choice("Polarity", "auto", "bright", "dark")


def register_all(app: typer.Typer) -> None:
    register(app, analyze_video)


def analyze_video(
    videos: list[Path] = A(...),
    out: Path = O(None, "--out", help="Output HDF5 file (one VIDEO)."),
    out_dir: Path = O(None, "--out-dir"),
    workers: int = O(None, "--workers", min=1),
    scheduler: str = O(None, "--scheduler"),
    mm_per_px: float = O(None, "--mm-per-px", help="Scale, mm per pixel."),
    roi: str = O("auto", "--roi", help="auto, or X,Y,W,H (px) around the orifice."),
    frames: str = O(None, "--frames"),
    polarity: Polarity = O(Polarity.auto, "--polarity", case_sensitive=False),
    overlay: Path = O(None, "--overlay", help="QA contact sheet PNG to write."),
    reference: int = O(None, "--reference", min=0),
    tube_scale: bool = O(False, "--tube-scale"),
    band_px: int = O(3, "--band-px", min=1, max=20),
    fps: float = O(None, "--fps"),
    closed_frac: float = O(0.1, "--closed-frac"),
    # 1.0 = 100 * valvectl.video.uncertainty.DEFAULT_MAX_AREA_SD (numpy-free import here)
    max_area_sd: float = O(1.0, "--max-area-sd", min=0.0),
    as_json: bool = O(False, "--json", help="Print the scalar results as JSON."),
) -> None:
    """Segment the valve orifice in every analysed frame: area S(t) (sub-pixel), dS(t)
    (area of the symmetric difference with the reference frame: the paper's red + blue
    regions), dS/S_ref, closure time(s), per-frame status. Output /video/frame, /video/t
    (s), /video/area (mm^2, or px^2 without a scale), /video/area_sd (its predicted
    standard uncertainty), /video/dS, /video/dS_over_S, /video/status, /video/quality
    (bit flags); attributes reference_frame, fps, mm_per_px, roi.

    Example: valvectl analyze-video run3.avi --out run3_video.h5 --mm-per-px 0.085
    --overlay run3_qa.png

    Many files: valvectl analyze-video day3/*.cine --out-dir build/day3 --workers 4 (one
    NAME.h5 per input, in parallel; a rerun skips finished files; valvectl.scale.batch_video,
    docs/scale.md)

    Options:
      VIDEOS: Video (.avi .mp4 .mkv .tif .cine) or image folder; several with --out-dir.
      --out-dir: Batch: one NAME.h5 per VIDEO in this folder (names from the inputs,
        sanitised).
      --workers: Batch: parallel files (default: one process per core).
      --scheduler: Batch: Dask scheduler address or 'local' (needs the dask extra).
      --frames: A:B[:STEP]: a Python slice of 0-based frame positions (B excluded; STEP =
        every STEP-th frame), not a linspace like --u0 START:STOP:N.
      --polarity: Orifice brighter (bright) or darker (dark) than the shell, or auto.
      --reference: Reference frame position (default: first analysed).
      --tube-scale: Scale from the tube's inner diameter (25.4 mm).
      --band-px: Minimum edge band half-width (px) for the sub-pixel coverage; widened
        to 2.5 sigma + 0.5 px of the edge blur measured on the reference frame.
      --fps: Frame rate to use when the file has none (TIFF stacks, image folders) or a
        wrong one.
      --closed-frac: Closed when S < this fraction of S_ref.
      --max-area-sd: Flag (area_uncertain, with a warning) the frames whose predicted
        area uncertainty /video/area_sd exceeds this percentage of their area (noise,
        shell texture, glare hidden under a slit; docs/video-analysis.md); inf: never.
    """
    opts = values(
        locals(), "videos", "out", "out_dir", "workers", "scheduler", "overlay", "as_json"
    )
    from valvectl.app import video as app

    if out_dir is not None or len(videos) != 1:
        if out_dir is None:
            raise ConfigError("several VIDEOs need --out-dir DIR (one NAME.h5 each)")
        if out is not None:
            raise ConfigError("give either --out (one VIDEO) or --out-dir (batch), not both")
        if overlay is not None:
            raise ConfigError("--overlay works with one VIDEO and --out")
        batch = app.analyze_videos(
            videos, out_dir, workers=workers, scheduler=scheduler, reporter=reporter(), **opts
        )
        s = batch.summary()
        if as_json:
            emit_json(s)
        info(
            f"{s['n_done']} analysed, {s['n_skipped']} skipped, {s['n_failed']} failed; "
            f"outputs in {out_dir}"
        )
        if s["n_failed"]:
            raise DataError(
                f"{s['n_failed']} of {s['n_files']} file(s) failed (messages above)", path=out_dir
            )
        return
    if out is None:
        raise ConfigError("give --out OUT.h5 (one VIDEO) or --out-dir DIR (batch)")
    res = app.analyze_video_to_file(videos[0], out, overlay=overlay, reporter=reporter(), **opts)
    emit_json(res.summary()) if as_json else info("\n".join([*res.summary_lines(), f"wrote {out}"]))
