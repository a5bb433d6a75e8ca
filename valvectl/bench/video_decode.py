"""Bare decoding throughput of each frame reader (frames/s), the baseline the
segmentation benchmark compares against.

For every format a synthetic 320x320 clip is written to a scratch folder (smooth moving
grey pattern plus noise, so lossy codecs do real work), then read end to end through
:func:`valvectl.video.sources.open_source` (every frame materialised as a C-contiguous
array, as the segmentation receives it). For the OpenCV containers the plain OpenCV
loop (``cap.read()`` + ``cvtColor(BGR2GRAY)``) is timed on the same file too: that is
"bare OpenCV decoding". Each timing is the best of ``repeats`` passes (warm page
cache: the number measures decoding, not the disk).

Run: ``python -m valvectl.bench.video_decode --out docs/bench-video.md``
(``.cine`` clips are written by :mod:`valvectl.io.cine_writer`).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import shlex
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _frames(n: int, size: int, dtype=np.uint8, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    vmax = 255 if dtype == np.uint8 else 4095
    out = np.empty((n, size, size), dtype=dtype)
    for k in range(n):
        base = 0.5 + 0.35 * np.sin(xx / 17.0 + k / 7.0) * np.cos(yy / 23.0 - k / 11.0)
        noisy = base + rng.normal(0, 0.02, base.shape).astype(np.float32)
        out[k] = np.clip(noisy * vmax, 0, vmax).astype(dtype)
    return out


def _time(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _drain(path: Path, roi=None) -> int:
    from valvectl.video.sources import open_source

    n = 0
    with open_source(path) as src:
        for _, _fr in src.iter_frames(roi=roi):
            n += 1
    return n


def bare_opencv(path: Path) -> int:
    """The baseline: plain OpenCV sequential decode + one grey conversion per frame;
    returns the number of frames."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    n = 0
    while True:
        ok, fr = cap.read()
        if not ok:
            break
        cv2.cvtColor(fr, cv2.COLOR_BGR2GRAY)
        n += 1
    cap.release()
    return n


def make_clips(work: Path, n: int, size: int) -> list[tuple[str, Path]]:
    """Write the benchmark clips; returns ``[(label, path)]``."""
    import cv2
    import tifffile

    g8 = _frames(n, size, np.uint8)
    g12 = _frames(n, size, np.uint16)
    clips: list[tuple[str, Path]] = []
    from valvectl.io.cine_writer import write_cine

    for label, kw, data in (
        ("cine 8-bit", dict(bits=8), g8),
        ("cine 16-bit (12 real)", dict(bits=16, real_bpp=12), g12),
        ("cine packed 10-bit", dict(packed=10), g12 >> 2),
        ("cine packed 12-bit", dict(packed=12), g12),
    ):
        p = work / f"{label.split()[1]}_{label.split()[-1].strip(')')}.cine"
        write_cine(p, data, **kw)
        clips.append((label, p))
    for label, name, data, kw in (
        ("tiff 8-bit", "s8.tif", g8, {}),
        ("tiff 16-bit", "s16.tif", g12, {}),
        ("tiff 8-bit zlib", "z8.tif", g8, {"compression": "zlib"}),
    ):
        tifffile.imwrite(work / name, data, photometric="minisblack", **kw)
        clips.append((label, work / name))
    for label, ext, dtype_data in (
        ("folder png 8-bit", ".png", g8),
        ("folder tif 16-bit", ".tif", g12),
    ):
        d = work / f"folder{ext.strip('.')}{dtype_data.dtype.itemsize * 8}"
        d.mkdir()
        for k, fr in enumerate(dtype_data):
            cv2.imwrite(str(d / f"frame_{k}{ext}"), fr)
        clips.append((label, d))
    for label, fourcc, name in (
        ("avi MJPG", "MJPG", "v.avi"),
        ("mp4 mp4v", "mp4v", "v.mp4"),
        ("mkv FFV1", "FFV1", "v.mkv"),
    ):
        vw = cv2.VideoWriter(
            str(work / name), cv2.VideoWriter_fourcc(*fourcc), 1000.0, (size, size), isColor=False
        )
        if not vw.isOpened():
            continue
        for fr in g8:
            vw.write(fr)
        vw.release()
        clips.append((label, work / name))
    return clips


def run(n: int = 600, size: int = 320, repeats: int = 3, work: Path | None = None) -> list[dict]:
    """Measure every reader; returns records ``{format, frames, seconds, fps, ...}``."""
    import cv2

    records = []
    with tempfile.TemporaryDirectory(dir=work) as tmp:
        clips = make_clips(Path(tmp), n, size)
        for label, path in clips:
            counted = _drain(path)
            sec = _time(lambda p=path: _drain(p), repeats)
            rec = {
                "format": label,
                "frames": counted,
                "size": f"{size}x{size}",
                "seconds": sec,
                "fps": counted / sec,
                "reader": "valvectl",
            }
            records.append(rec)
            if label.startswith("cine") and "packed" not in label:
                roi = (size // 4, size // 4, size // 2, size // 2)
                sec = _time(lambda p=path, r=roi: _drain(p, r), repeats)
                records.append(
                    {
                        **rec,
                        "format": f"{label}, roi {roi[2]}x{roi[3]}",
                        "seconds": sec,
                        "fps": counted / sec,
                    }
                )
            if path.suffix in (".avi", ".mp4", ".mkv"):
                sec = _time(lambda p=path: bare_opencv(p), repeats)
                records.append(
                    {
                        **rec,
                        "reader": "bare OpenCV (read + BGR2GRAY)",
                        "seconds": sec,
                        "fps": counted / sec,
                    }
                )
    del cv2
    return records


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import cv2
    import tifffile

    return (
        f"{cpu}, {os.cpu_count()} logical CPUs, {platform.system()} "
        f"{platform.release()}, Python {platform.python_version()}, numpy "
        f"{np.__version__}, OpenCV {cv2.__version__}, tifffile {tifffile.__version__}"
    )


def markdown(records: list[dict], command: str, load: tuple = (float("nan"),)) -> str:
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# Video decoding throughput (bare readers)",
        "",
        "Frames per second of `open_source(...).iter_frames()` to the end of a synthetic",
        "clip, every frame materialised as the segmentation receives it; best of the",
        'passes, warm page cache. "bare OpenCV" is the plain `cap.read()` +',
        "`cvtColor(BGR2GRAY)` loop on the same file (the baseline of the issue's",
        '"at most 2x bare OpenCV decoding"). Generated by `valvectl/bench/video_decode.py`.',
        "",
        f"- date: {now}",
        f"- machine: {machine()}",
        f"- load average before / after (1 min): {load[0]:.2f} / {os.getloadavg()[0]:.2f} "
        "(other jobs on the machine make single numbers vary by up to ~2x; compare rows "
        "of the same run)",
        f"- command: `{command}`",
        "",
        "| format | reader | frames | size | frames/s |",
        "|---|---|---:|---|---:|",
    ]
    for r in records:
        lines.append(
            f"| {r['format']} | {r['reader']} | {r['frames']} | {r['size']} | {r['fps']:,.0f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, help="write the Markdown table here")
    ap.add_argument("--json", type=Path, help="write the records as JSON here")
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--size", type=int, default=320)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    command = shlex.join(
        ["python", "-m", "valvectl.bench.video_decode", *(sys.argv[1:] if argv is None else argv)]
    )
    load = os.getloadavg()
    records = run(args.frames, args.size, args.repeats)
    text = markdown(records, command, load)
    from valvectl.io.atomic import write_text_atomic

    if args.out:
        write_text_atomic(args.out, text)
    if args.json:
        write_text_atomic(args.json, json.dumps(records, indent=1))
    sys.stderr.write(text)


if __name__ == "__main__":  # pragma: no cover
    main()
