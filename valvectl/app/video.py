"""Video family: ``video-info``, ``extract``, ``analyze-video`` (one file or a batch) and
the synthetic video data (``synth video``, ``synth waits``) as plain functions.

Every function validates its options once (``ConfigError`` naming the option), reports
progress and warnings through a :class:`~valvectl.app.report.Reporter` (silent by
default) and returns a result dataclass; files are read and written through
:mod:`valvectl.io` only. The CLI, the figure steps, the batch runner
(:mod:`valvectl.scale.batch_video`) and notebooks call these.

Example
-------
>>> from valvectl.app.video import analyze_video            # doctest: +SKIP
>>> res = analyze_video("run3.avi", mm_per_px=0.085)
>>> res.analysis.area_px2, res.summary()["closure_time_s"]
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from valvectl.app.report import SILENT, Reporter
from valvectl.errors import ConfigError, DataError
from valvectl.video.uncertainty import DEFAULT_MAX_AREA_SD

if TYPE_CHECKING:
    from valvectl.video.analyze import VideoAnalysis

PathLike = str | os.PathLike
POLARITIES = ("auto", "bright", "dark")
#: accepted ``--fps`` (frames/s, inclusive): a time-lapse frame per 1000 s to a 1 GHz camera
FPS_RANGE = (1e-3, 1e9)
#: accepted ``--mm-per-px`` (inclusive): 1 nm to 1 m per pixel (areas stay finite)
MM_PER_PX_RANGE = (1e-6, 1e3)
INFO_KEYS = (
    "n_frames",
    "width",
    "height",
    "bit_depth",
    "fps_nominal",
    "fps_measured",
    "first_frame_number",
    "format",
)


def parse_frames(
    text: str | None, *, option: str = "--frames"
) -> tuple[int | None, int | None, int]:
    """``A:B[:STEP]`` with A, B optional (python slice semantics, STEP >= 1); None: all."""
    if text is None:
        return None, None, 1
    parts = text.split(":")
    if len(parts) not in (2, 3):
        raise ConfigError(f"option {option} = {text!r}: expected A:B or A:B:STEP")
    try:
        a = int(parts[0]) if parts[0].strip() else None
        b = int(parts[1]) if parts[1].strip() else None
        step = int(parts[2]) if len(parts) == 3 and parts[2].strip() else 1
    except ValueError:
        raise ConfigError(f"option {option} = {text!r}: expected integers A:B[:STEP]") from None
    if step < 1:
        raise ConfigError(f"option {option} = {text!r}: STEP must be >= 1")
    return a, b, step


# ------------------------------------------------------------------ analyze-video
@dataclass(frozen=True)
class AnalyzeOptions:
    """The options of ``analyze-video`` (validated on construction).

    mm_per_px : scale (mm per pixel, in MM_PER_PX_RANGE) or None (areas in px^2, unless
                ``tube_scale``)
    roi : ``"auto"`` or ``"X,Y,W,H"`` (px) around the orifice
    frames : ``"A:B[:STEP]"`` (0-based positions) or None (all)
    polarity : ``"auto"``, ``"bright"`` (orifice brighter than the shell) or ``"dark"``
    reference : reference frame position (None: the first analysed)
    tube_scale : scale from the tube's inner diameter (25.4 mm)
    band_px : edge band half-width (px) of the sub-pixel coverage, 1..20
    fps : frame rate (frames/s, in FPS_RANGE) to use instead of the file's (None: the file's)
    closed_frac : closed when S < closed_frac S_ref, 0 < f < 1
    max_area_sd : flag frames whose predicted area uncertainty exceeds this percentage of
                  their area (> 0; ``inf``: never; valvectl.video.uncertainty)
    """

    mm_per_px: float | None = None
    roi: str = "auto"
    frames: str | None = None
    polarity: str = "auto"
    reference: int | None = None
    tube_scale: bool = False
    band_px: int = 3
    fps: float | None = None
    closed_frac: float = 0.1
    max_area_sd: float = 100 * DEFAULT_MAX_AREA_SD

    def __post_init__(self) -> None:
        pol = str(self.polarity).strip().lower()
        if pol not in POLARITIES:
            raise ConfigError(
                f"option --polarity = {self.polarity!r}: expected auto, bright or dark"
            )
        object.__setattr__(self, "polarity", pol)
        mm = self.mm_per_px
        if mm is not None and not MM_PER_PX_RANGE[0] <= mm <= MM_PER_PX_RANGE[1]:
            raise ConfigError(
                f"option --mm-per-px = {mm}: expected a scale in "
                f"{MM_PER_PX_RANGE[0]:g}..{MM_PER_PX_RANGE[1]:g} mm per pixel"
            )
        if mm is not None and self.tube_scale:
            raise ConfigError("give either --mm-per-px or --tube-scale, not both")
        if not 1 <= self.band_px <= 20:
            raise ConfigError(f"option --band-px = {self.band_px}: expected 1..20")
        if self.fps is not None and not FPS_RANGE[0] <= self.fps <= FPS_RANGE[1]:
            raise ConfigError(
                f"option --fps = {self.fps}: expected a frame rate in "
                f"{FPS_RANGE[0]:g}..{FPS_RANGE[1]:g} frames/s"
            )
        if not 0 < self.closed_frac < 1:
            raise ConfigError(f"option --closed-frac = {self.closed_frac}: expected 0 < f < 1")
        if not self.max_area_sd > 0:  # NaN too
            raise ConfigError(
                f"option --max-area-sd = {self.max_area_sd}: expected a percentage > 0 "
                "(inf: never flag)"
            )
        if self.reference is not None and self.reference < 0:
            raise ConfigError(
                f"option --reference = {self.reference}: expected a frame position >= 0"
            )
        self.roi_box()
        parse_frames(self.frames)

    def roi_box(self) -> tuple[int, int, int, int] | None:
        from valvectl.video.roi import parse_roi

        return parse_roi(self.roi)

    def config(self, video: PathLike) -> dict[str, Any]:
        """The ``config`` provenance attribute of an ``analyze-video`` output (the batch
        compares it to decide that an existing output is this very job)."""
        return {
            "video": str(video),
            "mm_per_px": self.mm_per_px,
            "roi": self.roi,
            "frames": self.frames,
            "polarity": self.polarity,
            "reference": self.reference,
            "tube_scale": self.tube_scale,
            "band_px": self.band_px,
            "closed_frac": self.closed_frac,
            "fps": self.fps,
            "max_area_sd": self.max_area_sd,
        }


@dataclass(frozen=True)
class VideoResult:
    """One analysed video: the core's analysis plus the scale that was used."""

    video: str
    analysis: VideoAnalysis
    options: AnalyzeOptions
    mm_per_px: float | None  # from the option or the tube; None: px^2
    scale_from: str | None  # "option", "tube inner diameter 25.4 mm" or None

    @property
    def area_units(self) -> str:
        return "mm^2" if self.mm_per_px else "px^2"

    def summary_lines(self) -> list[str]:
        """The human summary of ``analyze-video``: frames, ROI, S_ref, the per-frame
        status counts and the closure time."""
        s, a = self.summary(), self.analysis
        lines = [
            f"{self.video}: {s['n_frames']} frames, ROI {list(a.setup.roi)}, polarity "
            f"{a.setup.polarity}, S_ref = {s['S_ref']:.6g} {self.area_units}"
        ]
        lines += [f"  {v:6d}  {k}" for k, v in sorted(a.reasons.items())]
        if s["closure_time_s"] is not None:
            lines.append(
                f"  closure at t = {s['closure_time_s']:.6g} s (frame {s['closure_frame']})"
            )
        return lines

    def summary(self) -> dict[str, Any]:
        """The scalar results (``analyze-video --json``)."""
        from valvectl.video.quality import FLAG_AREA_UNCERTAIN

        res = self.analysis
        k2 = (self.mm_per_px or 1.0) ** 2
        cl = res.closure
        return {
            "n_frames": int(res.frame.size),
            "S_ref": res.setup.s_ref_px2 * k2,
            "area_units": self.area_units,
            "mm_per_px": self.mm_per_px,
            "reference_frame": res.setup.reference_frame,
            "roi": list(res.setup.roi),
            "polarity": res.setup.polarity,
            "closure_time_s": None if math.isnan(cl.t_close) else cl.t_close,
            "closure_frame": None if cl.frame_close < 0 else cl.frame_close,
            "buckling_onset_s": None if math.isnan(cl.t_onset) else cl.t_onset,
            "n_ok": int((res.status == 0).sum()),
            "n_closed": int((res.status == 1).sum()),
            "n_unreadable": int((res.status == 2).sum()),
            "n_flagged": int((res.quality != 0).sum()),
            "n_area_uncertain": int(((res.quality & FLAG_AREA_UNCERTAIN) != 0).sum()),
        }


def analyze_source(
    src, options: AnalyzeOptions, *, keep_n: int = 0, reporter: Reporter = SILENT
) -> VideoResult:
    """Analyse an open :class:`~valvectl.video.sources.FrameSource` (the source stays
    open: a caller may read more frames from it, e.g. stills)."""
    from valvectl.video.analyze import analyze

    a, b, step = parse_frames(options.frames)
    rate = float(src.fps_nominal)
    if (
        options.fps is None
        and math.isfinite(rate)
        and rate > 0
        and not FPS_RANGE[0] <= rate <= FPS_RANGE[1]
    ):
        raise DataError(
            f"the file declares {rate:g} frames/s, outside "
            f"{FPS_RANGE[0]:g}..{FPS_RANGE[1]:g}: give the real rate with --fps",
            path=src.path,
        )
    # AVI/MP4/MKV: the container's frame count (not exact until decoded) gives the progress
    # bar a total and an ETA
    n_known = src.n_frames_if_known or int(src.meta.get("container_frame_count") or 0) or None
    total = None if n_known is None else len(range(*slice(a, b, step).indices(n_known)))
    from valvectl.app.process import keep_freed_memory

    keep_freed_memory()
    with reporter.progress(total, "analyze-video") as advance:
        try:
            res = analyze(
                src,
                start=a,
                stop=b,
                step=step,
                roi=options.roi_box(),
                polarity=options.polarity,
                reference=options.reference,
                band_px=options.band_px,
                closed_frac=options.closed_frac,
                on_frame=advance,
                keep_n=keep_n,
                fps=options.fps,
                max_area_sd=options.max_area_sd / 100.0,
            )
        except DataError as exc:
            if exc.path is None:  # name the file
                exc.path = str(src.path)
            raise
    short = src.shortfall()
    if short:
        reporter.warn(short + "; results cover the decoded frames")
    if res.decoding_stopped:
        reporter.warn(
            f"{src.path}: decoding stopped after {res.frame.size} frames "
            f"({res.decoding_stopped}); results cover those frames"
        )
    if not np.isfinite(res.fps):
        reporter.warn(
            f"{src.path}: no frame rate in the file: /video/t counts frames "
            "(1 frame = 1 s); give --fps"
        )
    mm, scale_from = options.mm_per_px, ("option" if options.mm_per_px is not None else None)
    if options.tube_scale:
        from valvectl.video.roi import tube_scale_mm_per_px

        ref = src.read(res.setup.reference_frame)
        mm = tube_scale_mm_per_px(ref, res.setup.centre, 1.3 * res.setup.r_eq_px)
        if mm is None:
            raise DataError(
                "--tube-scale: no tube wall found around the orifice (give --mm-per-px)",
                path=src.path,
            )
        scale_from = "tube inner diameter 25.4 mm"
    n_bad = int((res.status == 2).sum())
    if n_bad:
        reporter.warn(f"{src.path}: {n_bad} unreadable frame(s) (NaN in /video/area)")
    from valvectl.video.quality import warnings as quality_warnings

    # issue 13: unreliable frames
    for msg in quality_warnings(res.frame, res.quality, options.max_area_sd / 100.0):
        reporter.warn(f"{src.path}: {msg}")
    return VideoResult(
        video=str(src.path), analysis=res, options=options, mm_per_px=mm, scale_from=scale_from
    )


def _options(options: AnalyzeOptions | None, kw: Mapping[str, Any]) -> AnalyzeOptions:
    if options is None:
        return AnalyzeOptions(**kw)
    if kw:
        raise TypeError("give options=AnalyzeOptions(...) or keyword options, not both")
    return options


def analyze_video(
    path: PathLike,
    *,
    options: AnalyzeOptions | None = None,
    keep_n: int = 0,
    reporter: Reporter = SILENT,
    **kw: Any,
) -> VideoResult:
    """Segment the orifice in every analysed frame of the video at ``path``.

    Options: an :class:`AnalyzeOptions`, or its fields as keywords (``mm_per_px``,
    ``roi``, ``frames``, ``polarity``, ``reference``, ``tube_scale``, ``band_px``,
    ``fps``, ``closed_frac``). ``keep_n``: keep about that many frames for a QA sheet
    (``analysis.kept``).
    """
    from valvectl.video.sources import open_source

    opts = _options(options, kw)
    with open_source(path) as src:
        return analyze_source(src, opts, keep_n=keep_n, reporter=reporter)


def analyze_video_to_file(
    path: PathLike,
    out: PathLike,
    *,
    overlay: PathLike | None = None,
    options: AnalyzeOptions | None = None,
    root_attrs: Mapping[str, Any] | None = None,
    reporter: Reporter = SILENT,
    **kw: Any,
) -> VideoResult:
    """:func:`analyze_video`, written to ``out`` (``/video``, atomic) and, with
    ``overlay``, a QA contact sheet PNG (both or neither)."""
    from valvectl.io.atomic import refuse_overwriting
    from valvectl.io.video_h5 import write_video
    from valvectl.provenance import Provenance
    from valvectl.video.sources import refuse_output_into

    opts = _options(options, kw)
    out = Path(out)
    if out.is_dir():
        raise ConfigError("--out is a folder, expected an HDF5 file path", path=out)
    refuse_output_into(path, out)
    if overlay is not None:
        refuse_output_into(path, overlay, option="--overlay")
        refuse_overwriting(overlay, [out], option="--overlay (the --out file)")
        if Path(overlay).is_dir():
            raise ConfigError("--overlay is a folder, expected a PNG file path", path=overlay)
    r = analyze_video(
        path, options=opts, keep_n=12 if overlay is not None else 0, reporter=reporter
    )
    png = None
    if overlay is not None:
        from valvectl.io.images import encode_png
        from valvectl.video.overlay import overlay_sheet

        png = encode_png(overlay_sheet(r.analysis, mm_per_px=r.mm_per_px))
    write_video(
        out,
        r.analysis,
        Provenance.build(opts.config(path), [path]),
        mm_per_px=r.mm_per_px,
        scale_from=r.scale_from,
        root_attrs=root_attrs,
        overlay=overlay,
        overlay_png=png,
    )
    return r


# ------------------------------------------------------------------ batch
@dataclass(frozen=True)
class BatchResult:
    """A batch: one record per input, in input order (``status`` done, skipped or
    failed; a failed one has ``error`` and ``exit_code``)."""

    out_dir: str
    files: list[dict[str, Any]] = field(default_factory=list)

    def count(self, status: str) -> int:
        return sum(r["status"] == status for r in self.files)

    def summary(self) -> dict[str, Any]:
        return {
            "n_files": len(self.files),
            "n_done": self.count("done"),
            "n_skipped": self.count("skipped"),
            "n_failed": self.count("failed"),
            "files": self.files,
        }


def analyze_videos(
    videos: Sequence[PathLike],
    out_dir: PathLike,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = True,
    options: AnalyzeOptions | None = None,
    reporter: Reporter = SILENT,
    **kw: Any,
) -> BatchResult:
    """Analyse many videos into ``out_dir/NAME.h5`` (one :func:`analyze_video_to_file`
    each) on local processes (``workers``) or Dask (``scheduler``); with ``resume`` an
    existing output of the same configuration and input is skipped. A file that fails
    does not stop the others (see :class:`BatchResult`)."""
    from valvectl.io.atomic import output_folder
    from valvectl.scale.batch_video import BatchJob, run_batch
    from valvectl.scale.executors import resolve_scheduler

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError("--out-dir exists and is not a folder", path=out_dir)
    if workers is not None and workers < 1:
        raise ConfigError(f"option --workers = {workers}: expected >= 1")
    opts = _options(options, kw)
    if not videos:
        raise ConfigError("no VIDEO given")
    missing = [str(v) for v in videos if not Path(v).exists()]
    if missing:
        raise ConfigError(f"not found: {', '.join(missing[:5])}")
    sched = resolve_scheduler(scheduler)
    output_folder(out_dir, option="--out-dir")

    def report(r: dict[str, Any]) -> None:
        if r["status"] == "start":
            reporter.info(f"analyze-video: {r['n']} file(s) -> {out_dir} on {r['where']}")
            return
        for w in r.get("warnings", ()):
            reporter.warn(w)
        if r["status"] == "failed":
            reporter.warn(f"{r['video']}: {r['error']}")
        else:
            extra = (
                f"{r.get('n_frames')} frames"
                if r["status"] == "done"
                else "identical output exists, skipped"
            )
            reporter.info(f"  {r['video']} -> {r['out']}: {extra}")

    files = run_batch(
        videos, out_dir, BatchJob(opts, resume), workers=workers, scheduler=sched, on_result=report
    )
    return BatchResult(str(out_dir), files)


# ------------------------------------------------------------------ video-info, extract
@dataclass(frozen=True)
class VideoInfo:
    """``video-info``: the contract's record (NaN -> None) and the format's extras."""

    path: str
    record: dict[str, Any]
    meta: dict[str, Any]

    def as_text(self) -> str:
        """The human listing of ``video-info``: the record, then the format's extras."""
        lines = [str(self.path)]
        lines += [f"  {k:<19} {v}" for k, v in self.record.items()]
        lines += [f"  {k:<19} {v}" for k, v in self.meta.items() if v is not None]
        return "\n".join(lines)


def _num(x):
    return None if isinstance(x, float) and math.isnan(x) else x


def video_info(path: PathLike, *, reporter: Reporter = SILENT) -> VideoInfo:
    """Metadata of a video; a video container's frames are counted by decoding."""
    from valvectl.video.sources import open_source

    with open_source(path) as src:
        if src.n_frames_if_known is None:
            est = int(src.meta.get("container_frame_count") or 0)
            with reporter.progress(est or None, "counting frames") as advance:
                src.count_frames(advance)
        rec = src.info()
        meta = dict(src.meta)
        short = src.shortfall()
    if short:
        reporter.warn(short)
    return VideoInfo(str(path), {k: _num(rec[k]) for k in INFO_KEYS}, meta)


@dataclass(frozen=True)
class ExtractResult:
    out: str
    n_frames: int
    width: int
    height: int
    dtype: str


def _selection(src, a, b, step, text):
    """``(start, stop, step, n)`` for A:B:STEP; ``n`` (the file's frame count) is looked up
    only when needed or cheap, so a video container is not decoded twice."""
    negative = (a is not None and a < 0) or (b is not None and b < 0)
    if negative or src.n_frames_if_known is not None:
        n = src.n_frames
        start, stop, step = slice(a, b, step).indices(n)
        if len(range(start, stop, step)) == 0:
            raise ConfigError(f"option --frames = {text!r} selects no frames (the video has {n})")
        return start, stop, step, n
    return a or 0, b, step, None


def extract(
    path: PathLike,
    out: PathLike,
    *,
    frames: str | None = None,
    root_attrs: Mapping[str, Any] | None = None,
    reporter: Reporter = SILENT,
) -> ExtractResult:
    """Write the decoded frames ``frames`` (``A:B[:STEP]``) exactly as stored to ``out``
    (``/frames``, ``/frame_number``, ``/position``, ``/t``; atomic)."""
    from valvectl.io.video_h5 import FrameIndex, write_frames
    from valvectl.provenance import Provenance
    from valvectl.video.sources import open_source, refuse_output_into

    a, b, step = parse_frames(frames)
    refuse_output_into(path, out)
    with open_source(path) as src:
        start, stop, step, n_total = _selection(src, a, b, step, frames)
        total = len(range(start, stop, step)) if n_total is not None else 0
        prov = Provenance.build(
            {"video": str(path), "frames": frames, "format": src.format}, [path]
        )

        def index(idx: np.ndarray) -> FrameIndex:
            if idx.size == 0:
                raise ConfigError(
                    f"option --frames = {frames!r} selects no frames (the video has {src.n_frames})"
                )
            if src.has_timestamps:
                t = np.asarray(src.timestamps(), dtype=float)[idx]
                t_from = "per-frame timestamps in the file"
            elif math.isfinite(src.fps_nominal) and src.fps_nominal > 0:
                t = (src.first_frame_number + idx) / src.fps_nominal
                t_from = "frame_number / fps_nominal"
            else:
                t = np.full(idx.shape, np.nan)
                t_from = "unknown (the file has no frame rate)"
            attrs = {k: v for k, v in src.info().items() if k != "n_frames"}
            known = src.n_frames_if_known
            attrs["n_frames_in_file"] = -1 if known is None else int(known)
            return FrameIndex(
                src.first_frame_number + idx,
                t,
                t_from,
                "trigger (frame number 0)" if src.format == "cine" else "frame number 0",
                attrs,
            )

        with reporter.progress(total, "extract") as advance:

            def counted():
                for item in src.iter_frames(start, stop, step):
                    yield item
                    advance(1)

            idx = write_frames(
                out,
                prov,
                counted(),
                height=src.height,
                width=src.width,
                dtype=src.dtype,
                bit_depth=src.bit_depth,
                index=index,
                root_attrs=root_attrs,
            )
        short = src.shortfall()
        res = ExtractResult(
            str(out), int(idx.size), src.width, src.height, np.dtype(src.dtype).name
        )
    if short:
        reporter.warn(short + "; extracted what was decoded")
    return res


# ------------------------------------------------------------------ synthetic data
@dataclass(frozen=True)
class SynthResult:
    out: str
    files: list[str]
    n_items: int  # videos (synth video) or trials (synth waits)


SYNTH_FORMATS = ("auto", "avi", "tiff", "both")


def synth_videos(
    out: PathLike,
    *,
    seed: int = 0,
    kind: str = "all",
    fmt: str = "auto",
    n_frames: int | None = None,
    reporter: Reporter = SILENT,
) -> SynthResult:
    """Render the sample videos (:func:`valvectl.synth.video.sample_scenes`) with their
    truth: ``NAME.avi|.tif``, ``NAME.truth.csv``, ``NAME.scene.json``, ``SHA256SUMS``."""
    import json
    from dataclasses import replace

    from valvectl.io.atomic import output_folder, write_text_atomic
    from valvectl.io.checksums import write_sha256sums
    from valvectl.io.images import write_avi_mjpg, write_tiff_stack
    from valvectl.synth.video import KINDS, render, sample_scenes, scene_dict

    if kind != "all" and kind not in KINDS:
        raise ConfigError(f"option --kind = {kind!r}: expected all or one of {', '.join(KINDS)}")
    if fmt not in SYNTH_FORMATS:
        raise ConfigError(f"option --format = {fmt!r}: expected auto, avi, tiff or both")
    if n_frames is not None and not 2 <= n_frames <= 100000:
        raise ConfigError(f"option --n-frames = {n_frames}: expected 2..100000")
    if not 0 <= seed < 2**32:
        raise ConfigError(f"option --seed = {seed}: expected 0 <= seed < 2**32")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError("--out is a file, expected a folder", path=out)
    scenes = {k: v for k, v in sample_scenes(seed).items() if kind in ("all", v.kind)}
    if n_frames is not None:
        scenes = {k: replace(v, n_frames=n_frames) for k, v in scenes.items()}
    output_folder(out)
    written: list[str] = []
    with reporter.progress(len(scenes), "synth video") as advance:
        for name, sc in scenes.items():
            r = render(sc)
            want = {
                "auto": ["avi"] if sc.bit_depth == 8 else ["tiff"],
                "avi": ["avi"],
                "tiff": ["tiff"],
                "both": ["avi", "tiff"],
            }[fmt]
            if sc.bit_depth > 8 and "avi" in want:
                want = [w for w in want if w != "avi"] or ["tiff"]
            for w in want:
                p = out / f"{name}.{'avi' if w == 'avi' else 'tif'}"
                if w == "avi":
                    write_avi_mjpg(p, r.frames, sc.fps)
                else:
                    write_tiff_stack(p, r.frames, compress=True)
                written.append(str(p))
            tab = r.truth_table()
            lines = ["frame,t_s,area_px2,dS_px2,area_polygon_px2"]
            lines += [
                f"{int(i)},{t:.9g},{a:.6f},{d:.6f},{ap:.6f}"
                for i, t, a, d, ap in zip(
                    tab["frame"],
                    tab["t_s"],
                    tab["area_px2"],
                    tab["dS_px2"],
                    tab["area_polygon_px2"],
                    strict=True,
                )
            ]
            write_text_atomic(out / f"{name}.truth.csv", "\n".join(lines) + "\n")
            meta = {
                "scene": scene_dict(sc),
                "mm_per_px": sc.mm_per_px,
                "closure_frame": r.closure_frame,
                "S0_px2": float(r.area_px2[0]),
                "truth": "area/dS of the rendered (supersampled) shape, px^2; dS vs frame 0",
            }
            write_text_atomic(
                out / f"{name}.scene.json",
                json.dumps(
                    meta, indent=1, sort_keys=True, default=lambda o: None if o is np.nan else o
                ),
            )
            written += [str(out / f"{name}.truth.csv"), str(out / f"{name}.scene.json")]
            advance(1)
    write_sha256sums(out)
    return SynthResult(str(out), written, len(scenes))


#: the default cone files of ``synth waits``: packaged copies of these repository files
#: (valvectl/data/cones; truth.json records these names, as when run in the repository)
WAITS_DEFAULT_CONES = {"a10": "configs/cone_alpha10.toml", "a20": "configs/cone_alpha20_fig4c.toml"}


def _load_waits_cone(name: str, path: PathLike | None):
    """``(cone, name recorded in truth.json)``: a given file, or the packaged default."""
    from valvectl.config import load_cone

    if path is not None:
        return load_cone(path), str(path)
    from valvectl.data import as_file, packaged

    rel = WAITS_DEFAULT_CONES[name]
    with as_file(packaged("cones/" + Path(rel).name)) as p:
        return load_cone(p), rel


def synth_waits(
    out: PathLike,
    *,
    seed: int = 2,
    cone_a10: PathLike | None = None,
    cone_a20: PathLike | None = None,
    reporter: Reporter = SILENT,
) -> SynthResult:
    """The synthetic waiting-time experiment (:mod:`valvectl.synth.waits`): one closure
    video per trial, ``trials.csv``, ``truth.json``, ``README.md``, ``SHA256SUMS``.

    ``cone_a10``, ``cone_a20``: cone files; None (default): the packaged copies of
    :data:`WAITS_DEFAULT_CONES`, so it runs from any folder and from an installed wheel."""
    from valvectl.io.atomic import output_folder, write_text_atomic
    from valvectl.io.checksums import write_sha256sums
    from valvectl.io.images import write_avi_mjpg
    from valvectl.sim.model import Params
    from valvectl.sim.params import from_cone
    from valvectl.sim.threshold import u0_star
    from valvectl.synth import waits as sw

    if not 0 <= seed < 2**40:
        raise ConfigError(f"option --seed = {seed}: expected 0 <= seed < 2**40")
    des = sw.WaitsDesign()
    cones, files = [], {}
    for name, path in (("a10", cone_a10), ("a20", cone_a20)):
        c, recorded = _load_waits_cone(name, path)
        cp = from_cone(c)
        cones.append(
            sw.WaitsCone(
                name,
                cp.omega_per_s,
                cp.velocity_scale_mm_s,
                c.geometry.r_b_mm,
                c.geometry.alpha_deg,
                sw.DEFAULT_DISTANCES[name],
            )
        )
        files[name] = recorded
    out = Path(out)
    output_folder(out)  # before the work: a read-only folder is refused at once
    us = u0_star(Params(abar=des.abar, zeta=des.zeta, lam=des.lam), x_div=des.x_div)
    drawn = sw.draw(des, cones, us, seed)
    omega = {c.name: c.omega_per_s for c in cones}
    written: list[str] = []
    with reporter.progress(len(drawn.trials), "synth waits") as advance:
        for tr in drawn.trials:
            r = sw.render_trial(tr, drawn.paths[tr.name], des, omega[tr.cone])
            write_avi_mjpg(out / f"{tr.name}.avi", r.frames, tr.fps)
            written.append(str(out / f"{tr.name}.avi"))
            advance(1)
    for name, text in (
        ("trials.csv", sw.trials_csv(drawn.trials)),
        ("truth.json", sw.truth_json(drawn, des, cones, files, seed)),
        ("README.md", sw.readme_text(drawn.trials, cones, seed)),
    ):
        write_text_atomic(out / name, text)
        written.append(str(out / name))
    write_sha256sums(out)
    return SynthResult(str(out), written, len(drawn.trials))
