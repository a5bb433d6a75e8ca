"""Batch ``analyze-video``: many files, one output each in ``--out-dir``, on local
processes or Dask.

Each file is one independent piece: the worker runs exactly the single-file command
(``valvectl.cli.analyze_cmds.analyze_video`` with one VIDEO and ``--out``), so a batch
output is the same file a single run writes (only ``created_utc`` and ``command``
differ). Outputs are written atomically, one by one, so an interrupted batch leaves only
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
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from valvectl.errors import ConfigError, ValvectlError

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


def plan_outputs(videos: Sequence[str | os.PathLike], out_dir: str | os.PathLike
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


def video_config(video: str, options: dict[str, Any]) -> dict[str, Any]:
    """The ``config`` attribute the single-file command writes (analyze_cmds._write)."""
    return {"video": str(video), **{k: options[k] for k in (
        "mm_per_px", "roi", "frames", "polarity", "reference", "tube_scale", "band_px",
        "closed_frac", "fps")}}


def run_one(options: dict[str, Any], item: VideoItem) -> dict[str, Any]:
    """Analyse one file (in a worker): ``{"video", "out", "status", ...}``; status is
    ``done``, ``skipped`` (identical output exists) or ``failed`` (with ``error``)."""
    from valvectl.cli._common import STATE
    from valvectl.provenance import to_json

    res: dict[str, Any] = {"video": item.video, "out": item.out}
    if options.get("resume", True) and _same_config(
            Path(item.out), to_json(video_config(item.video, options)), item.video):
        return {**res, "status": "skipped"}
    from valvectl.cli.analyze_cmds import analyze_video

    # no progress bars or per-file messages from parallel workers; but never flip the
    # global flag under the feet of the batch's own thread (threads of the client process)
    mute = (os.getpid() != options.get("_client_pid")
            or threading.current_thread() is threading.main_thread())
    quiet = STATE.quiet
    if mute:
        STATE.quiet = True
    try:
        summary = analyze_video(
            videos=[Path(item.video)], out=Path(item.out), out_dir=None, workers=None,
            scheduler=None, mm_per_px=options["mm_per_px"], roi=options["roi"],
            frames=options["frames"], polarity=options["polarity"], overlay=None,
            reference=options["reference"], tube_scale=options["tube_scale"],
            band_px=options["band_px"], fps=options["fps"],
            closed_frac=options["closed_frac"], as_json=False)
    except ValvectlError as exc:
        return {**res, "status": "failed", "error": exc.format(),
                "exit_code": exc.exit_code}
    finally:
        if mute:
            STATE.quiet = quiet
    return {**res, "status": "done", **(summary or {})}


def run_batch(videos: Sequence[str | os.PathLike], out_dir: str | os.PathLike,
              options: dict[str, Any], *, workers: int | None, scheduler: str | None,
              on_result: Callable[[dict[str, Any]], None] | None = None
              ) -> list[dict[str, Any]]:
    """Analyse ``videos`` into ``out_dir`` (created if needed); results in input order."""
    from valvectl.scale.executors import open_executor

    if not videos:
        raise ConfigError("no VIDEO given")
    if scheduler is not None:  # Dask workers have their own working folder
        videos = [str(Path(v).resolve()) for v in videos]
    items = plan_outputs(videos, out_dir)
    options = {**options, "_client_pid": os.getpid()}
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    n = len(items) if workers is None else workers
    from valvectl.scale.executors import cpu_count

    n = max(1, min(n, len(items), cpu_count() if workers is None else n))
    results: list[dict[str, Any] | None] = [None] * len(items)
    with open_executor(workers=n, scheduler=scheduler, local="processes",
                       numba_chunks=False) as (ex, where):
        if on_result is not None:
            on_result({"status": "start", "where": where, "n": len(items)})
        for item, r in ex(run_one, options, items):
            results[item.index] = r
            if on_result is not None:
                on_result(r)
    return [r for r in results if r is not None]


def batch_command(videos: Sequence[Path], *, out: Path | None, out_dir: Path | None,
                  workers: int | None, scheduler: str | None, overlay: Path | None,
                  as_json: bool, options: dict[str, Any]) -> dict[str, Any]:
    """``analyze-video V1 V2 ... --out-dir DIR``: checks, runs, reports (CLI layer).

    Options are checked here once (the single-file command checks them again in each
    worker); a file that fails does not stop the others: the batch exits 1 at the end.
    """
    from valvectl.cli._common import emit_json, info, parse_slice, warn
    from valvectl.errors import DataError
    from valvectl.scale.executors import resolve_scheduler

    if out_dir is None:
        raise ConfigError("several VIDEOs need --out-dir DIR (one NAME.h5 each)")
    if out is not None:
        raise ConfigError("give either --out (one VIDEO) or --out-dir (batch), not both")
    if overlay is not None:
        raise ConfigError("--overlay works with one VIDEO and --out")
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError("--out-dir exists and is not a folder", path=out_dir)
    if workers is not None and workers < 1:
        raise ConfigError(f"option --workers = {workers}: expected >= 1")
    opts = dict(options)
    opts["polarity"] = str(opts["polarity"]).strip().lower()
    if opts["polarity"] not in ("auto", "bright", "dark"):
        raise ConfigError(f"option --polarity = {opts['polarity']!r}: expected auto, bright "
                          "or dark")
    for k, ok in (("mm_per_px", lambda v: v is None or v > 0), ("fps", lambda v: v is None
                  or v > 0), ("band_px", lambda v: 1 <= v <= 20),
                  ("closed_frac", lambda v: 0 < v < 1)):
        if not ok(opts[k]):
            raise ConfigError(f"option --{k.replace('_', '-')} = {opts[k]}: out of range")
    from valvectl.video.roi import parse_roi

    parse_roi(opts["roi"])
    parse_slice(opts["frames"])
    missing = [str(v) for v in videos if not Path(v).exists()]
    if missing:
        raise ConfigError(f"not found: {', '.join(missing[:5])}")
    sched = resolve_scheduler(scheduler)

    def report(r: dict[str, Any]) -> None:
        if r["status"] == "start":
            info(f"analyze-video: {r['n']} file(s) -> {out_dir} on {r['where']}")
        elif r["status"] == "failed":
            warn(f"{r['video']}: {r['error']}")
        else:
            extra = (f"{r.get('n_frames')} frames" if r["status"] == "done"
                     else "identical output exists, skipped")
            info(f"  {r['video']} -> {r['out']}: {extra}")

    results = run_batch(videos, out_dir, opts, workers=workers, scheduler=sched,
                        on_result=report)
    n_failed = sum(r["status"] == "failed" for r in results)
    summary = {"n_files": len(results), "n_done": sum(r["status"] == "done"
                                                       for r in results),
               "n_skipped": sum(r["status"] == "skipped" for r in results),
               "n_failed": n_failed, "files": results}
    if as_json:
        emit_json(summary)
    info(f"{summary['n_done']} analysed, {summary['n_skipped']} skipped, {n_failed} "
         f"failed; outputs in {out_dir}")
    if n_failed:
        raise DataError(f"{n_failed} of {len(results)} file(s) failed (messages above)",
                        path=out_dir)
    return summary
