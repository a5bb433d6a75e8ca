"""Batch ``analyze-video``: many files, one output each in ``--out-dir``, on local
processes or Dask.

Each file is one independent piece: the worker runs exactly what the single-file command
runs (:func:`valvectl.app.video.analyze_video_to_file`), so a batch output is the same
file a single run writes (only ``created_utc`` and ``command`` differ); the options are
validated once, in :func:`valvectl.app.video.analyze_videos`, which calls
:func:`run_batch`. Outputs are written atomically, one by one, so an interrupted batch leaves only
complete files; a rerun *skips* a file whose output already exists with the same
configuration and the same input sha256 (the outputs are the checkpoint), and redoes the
others. Output names come from the input names, sanitised to ``[A-Za-z0-9._-]`` and
checked to stay inside ``--out-dir``; two inputs that would get the same name are told
apart by a short hash of their resolved path.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from valvectl.errors import ConfigError, ValvectlError

if TYPE_CHECKING:
    from valvectl.app.video import AnalyzeOptions

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
_VIDEO_SUFFIXES = {".avi", ".mp4", ".mkv", ".mov", ".tif", ".tiff", ".cine"}


def safe_name(video: str | os.PathLike) -> str:
    """File-name stem for ``video``'s output: no folders, no leading dots, only
    ``[A-Za-z0-9._-]`` (anything else becomes ``_``), at most 120 characters."""
    p = Path(video)
    name = p.name or Path(os.path.abspath(p)).name
    if Path(name).suffix.lower() in _VIDEO_SUFFIXES:
        name = Path(name).stem
    name = _UNSAFE.sub("_", name).strip("._-")[:120]
    return name or "video"


@dataclass(frozen=True)
class VideoItem:
    """One file of a batch: input, output path and its position in the batch."""

    index: int
    video: str
    out: str


def plan_outputs(
    videos: Sequence[str | os.PathLike], out_dir: str | os.PathLike
) -> list[VideoItem]:
    """Output path per input (``OUT_DIR/NAME.h5``), unique and inside ``out_dir``."""
    root = Path(out_dir).resolve()
    names = [safe_name(v) for v in videos]
    seen: dict[str, int] = {}
    for n in names:
        seen[n.lower()] = seen.get(n.lower(), 0) + 1
    items, used = [], set()
    for i, (v, n) in enumerate(zip(videos, names, strict=True)):
        if seen[n.lower()] > 1:
            tag = hashlib.sha256(str(Path(v).resolve()).encode()).hexdigest()[:8]
            n = f"{n}-{tag}"
        if n.lower() in used:
            raise ConfigError(f"the same input is given twice: {v}")
        used.add(n.lower())
        out = (root / f"{n}.h5").resolve()
        if out.parent != root:  # cannot happen after safe_name; checked anyway
            raise ConfigError(f"output name for {v} would leave --out-dir", path=out)
        if Path(v).resolve() == out:
            raise ConfigError("--out-dir would overwrite an input", path=out)
        items.append(VideoItem(i, str(v), str(out)))
    return items


def _same_config(out: Path, config_json: str, video: str) -> bool:
    """True if ``out`` is a finished output of this very job (config and input sha)."""
    if not out.is_file():
        return False
    try:
        import h5py

        from valvectl.provenance import sha256_file

        with h5py.File(out, "r") as f:
            cfg = f.attrs.get("config")
            inputs = json.loads(f.attrs.get("inputs", "[]"))
        if isinstance(cfg, bytes):
            cfg = cfg.decode()
        if json.loads(cfg) != json.loads(config_json):
            return False
        shas = [d.get("sha256") for d in inputs if isinstance(d, dict)]
        return bool(shas) and shas[0] == sha256_file(video)
    except (OSError, ValueError, TypeError, KeyError, RuntimeError):
        return False


@dataclass(frozen=True)
class BatchJob:
    """What every worker of a batch gets: the validated options and whether a finished
    output of the same job is skipped."""

    options: AnalyzeOptions
    resume: bool = True


def run_one(job: BatchJob, item: VideoItem) -> dict[str, Any]:
    """Analyse one file (in a worker) with :func:`valvectl.app.video.analyze_video_to_file`:
    ``{"video", "out", "status", "warnings", ...}``; status is ``done`` (with the
    summary), ``skipped`` (identical output exists) or ``failed`` (with ``error``,
    ``exit_code``). Messages stay quiet; warnings are returned for the client to show."""
    from valvectl.app.report import Collecting
    from valvectl.app.video import analyze_video_to_file
    from valvectl.provenance import to_json

    res: dict[str, Any] = {"video": item.video, "out": item.out}
    if job.resume and _same_config(
        Path(item.out), to_json(job.options.config(item.video)), item.video
    ):
        return {**res, "status": "skipped", "warnings": []}
    col = Collecting()
    try:
        r = analyze_video_to_file(item.video, item.out, options=job.options, reporter=col.reporter)
    except ValvectlError as exc:
        return {
            **res,
            "status": "failed",
            "error": exc.format(),
            "exit_code": exc.exit_code,
            "warnings": col.warnings,
        }
    return {**res, "status": "done", **r.summary(), "warnings": col.warnings}


def run_batch(
    videos: Sequence[str | os.PathLike],
    out_dir: str | os.PathLike,
    job: BatchJob,
    *,
    workers: int | None,
    scheduler: str | None,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Analyse ``videos`` into ``out_dir`` (created if needed); results in input order.
    ``on_result`` gets ``{"status": "start", "where", "n"}`` first, then each result as
    it arrives."""
    from valvectl.io.atomic import output_folder

    if not videos:
        raise ConfigError("no VIDEO given")
    if scheduler is not None:  # Dask workers have their own working folder
        videos = [str(Path(v).resolve()) for v in videos]
    items = plan_outputs(videos, out_dir)
    output_folder(out_dir, option="--out-dir")
    from valvectl.io.lock import output_lock

    # one batch per --out-dir at a time: a second is refused naming the holder
    with output_lock(Path(out_dir).resolve()):
        return _run_items(items, job, workers=workers, scheduler=scheduler, on_result=on_result)


def _run_items(
    items: list[VideoItem],
    job: BatchJob,
    *,
    workers: int | None,
    scheduler: str | None,
    on_result: Callable[[dict[str, Any]], None] | None,
) -> list[dict[str, Any]]:
    from valvectl.scale.executors import cpu_count, open_executor

    n = len(items) if workers is None else workers
    n = max(1, min(n, len(items), cpu_count() if workers is None else n))
    results: list[dict[str, Any] | None] = [None] * len(items)
    with open_executor(workers=n, scheduler=scheduler, local="processes", numba_chunks=False) as (
        ex,
        where,
    ):
        if on_result is not None:
            on_result({"status": "start", "where": where, "n": len(items)})
        for item, r in ex(run_one, job, items):
            results[item.index] = r
            if on_result is not None:
                on_result(r)
    return [r for r in results if r is not None]
