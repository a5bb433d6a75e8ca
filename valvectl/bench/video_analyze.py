"""Speed of ``valvectl analyze-video`` against bare OpenCV decoding of the same file.

For each case (frame size, orifice radius) a synthetic MJPG AVI is written to a scratch
folder: a closure scene (oscillation, buckling, collapse into a slit, closure) with every
nuisance of the image model (backlight gradient, flicker, noise, tracers) and a glare
spot at the orifice edge (0.2 of full scale at 1.0 r0, the battery's ``glare_edge``
condition); 200 rendered frames repeated to the case's frame count. Then, in the same
run and alternating, ``repeats`` times each:

* bare OpenCV decoding: ``cap.read()`` + ``cvtColor(BGR2GRAY)`` to the end of the file,
  timed in-process (no interpreter start-up: the strict baseline);
* ``valvectl analyze-video FILE --out X.h5`` as a whole process (interpreter start-up,
  imports, hashing the input, HDF5 writing included).

The best of the repeats is kept for each (other jobs on a shared machine only ever slow
things down); the load average is recorded before and after each case. Not a test: it
writes the numbers (markdown) and prints them.

Run: ``python -m valvectl.bench.video_analyze [--quick] [--out FILE.md]``
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# (frame size px, orifice radius px, frames)
CASES = ((320, 60, 3000), (640, 60, 1500), (640, 150, 1500), (1024, 150, 800))
QUICK_CASES = ((320, 60, 1500), (640, 150, 600), (1024, 150, 300))


def bare_decode(path: Path) -> tuple[int, float]:
    """Bare OpenCV decoding of ``path``: (frames, seconds)."""
    from valvectl.bench.video_decode import bare_opencv

    t0 = time.perf_counter()
    n = bare_opencv(path)
    return n, time.perf_counter() - t0


def _wall(cmd: list[str], env: dict | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    return time.perf_counter() - t0


def scene(size: int, r0: float, seed: int = 7):
    """The benchmark scene: closure, glare spot at the orifice edge."""
    from valvectl.synth.video import VideoScene

    c = size / 2
    return VideoScene(
        kind="closure",
        n_frames=200,
        fps=1000.0,
        width=size,
        height=size,
        r0_px=float(r0),
        centre_px=(c + 0.3, c - 1.3),
        gradient=0.3,
        glare=0.2,
        glare_dist=1.0,
        glare_size=0.25,
        flicker=0.05,
        noise=2.0,
        n_tracers=8,
        tube_radius_px=min(2.33 * r0, 0.47 * size),
        seed=seed,
    )


def make_video(path: Path, n_frames: int, size: int = 320, r0: float = 60.0) -> None:
    from valvectl.io.images import write_avi_mjpg
    from valvectl.synth.video import render

    sc = scene(size, r0)
    base = render(sc).frames
    reps = -(-n_frames // base.shape[0])
    write_avi_mjpg(path, np.concatenate([base] * reps)[:n_frames], sc.fps)


def run_case(
    d: Path, size: int, r0: float, n_frames: int, repeats: int, other: str | None = None
) -> dict:
    """One case; ``other``: a source tree (PYTHONPATH) whose analyze-video is timed too,
    alternating (e.g. the code before a change)."""
    valvectl = [sys.executable, "-m", "valvectl.cli.app"]
    vid = d / f"bench_{size}_{int(r0)}.avi"
    make_video(vid, n_frames, size, r0)
    load0 = os.getloadavg()[0]
    bare, ana, ana_other = [], [], []
    env_other = None
    if other:
        env_other = dict(os.environ, PYTHONPATH=other)
    n = 0
    cmd = [*valvectl, "-q", "analyze-video", str(vid), "--out", str(d / "out.h5")]
    for _ in range(repeats):
        n, t = bare_decode(vid)
        bare.append(t)
        ana.append(_wall(cmd))
        if other:
            ana_other.append(_wall(cmd, env_other))
    load1 = os.getloadavg()[0]
    vid.unlink()
    rec = {
        "size": size,
        "r0": r0,
        "frames": n,
        "bare_s": min(bare),
        "analyze_process_s": min(ana),
        "load": (load0, load1),
    }
    rec["ratio"] = rec["analyze_process_s"] / rec["bare_s"]
    if other:
        rec["other_s"] = min(ana_other)
        rec["other_ratio"] = rec["other_s"] / rec["bare_s"]
    return rec


def run(cases=CASES, repeats: int = 3, other: str | None = None) -> dict:
    import cv2

    t0 = _dt.datetime.now(_dt.UTC)
    with tempfile.TemporaryDirectory() as d:
        recs = [run_case(Path(d), s, r, n, repeats, other) for s, r, n in cases]
    return {
        "cases": recs,
        "repeats": repeats,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} logical "
        f"CPUs, {platform.system()} {platform.release()}, Python "
        f"{platform.python_version()}, numpy {np.__version__}, OpenCV "
        f"{cv2.__version__}",
        "date": t0.strftime("%Y-%m-%d %H:%M UTC"),
    }


def markdown(rec: dict, command: str) -> str:
    rows = "\n".join(
        f"| {c['size']}² | {c['r0']:g} | {c['frames']:,} | {c['bare_s']:.3f} "
        f"({c['frames'] / c['bare_s']:,.0f}/s) | {c['analyze_process_s']:.3f} "
        f"({c['frames'] / c['analyze_process_s']:,.0f}/s) | **{c['ratio']:.2f}** | "
        f"{c['load'][0]:.2f} / {c['load'][1]:.2f} |"
        for c in rec["cases"]
    )
    other = ""
    if rec["cases"] and "other_s" in rec["cases"][0]:
        other = (
            "\n\nThe other source tree (`--other`), same runs: "
            + "; ".join(
                f"{c['size']}² r0 {c['r0']:g}: {c['other_s']:.3f} s, ratio {c['other_ratio']:.2f}"
                for c in rec["cases"]
            )
            + "."
        )
    return f"""# analyze-video speed against bare OpenCV decoding

Generated by `valvectl/bench/video_analyze.py`: per case a synthetic MJPG AVI (closure
scene: oscillation, collapse into a slit, closure; backlight gradient, flicker, noise,
8 tracers and a glare spot of 0.2 full scale at the orifice edge; 200 rendered frames
repeated), bare OpenCV decoding in-process against `valvectl analyze-video` as a whole
process (start-up, imports, sha256, HDF5 included); best of {rec["repeats"]}, alternating,
same run, same file.

- date: {rec["date"]}
- machine: {rec["machine"]}
- command: `{command}`
- load: the 1-minute load average before / after each case (a shared 2-core machine:
  other jobs slow single numbers by up to ~2x; the ratio is measured within one case)

| frame | r0 px | frames | bare decoding s (frames/s) | analyze-video s (frames/s) | ratio | load |
|---|---:|---:|---:|---:|---:|---|
{rows}{other}

Requirement (issue 13): ratio <= 1.5 at 320², 640² and 1,024², r0 60-150 px, glare near
the edge; aim <= 1.2.
"""


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="fewer frames, 3 cases")
    ap.add_argument(
        "--case",
        action="append",
        default=None,
        help="SIZE,R0,FRAMES (repeatable; replaces the default cases)",
    )
    ap.add_argument("--out", type=Path, default=None, help="markdown file to write")
    ap.add_argument(
        "--other", default=None, help="another source tree (PYTHONPATH) to time alternately"
    )
    a = ap.parse_args(argv)
    cases = QUICK_CASES if a.quick else CASES
    if a.case:
        cases = [tuple(int(v) for v in c.split(",")) for c in a.case]
    rec = run(cases, a.repeats, a.other)
    cmd = shlex.join(["python", "-m", "valvectl.bench.video_analyze", *(argv or sys.argv[1:])])
    md = markdown(rec, cmd)
    if a.out:
        from valvectl.io.atomic import write_text_atomic

        write_text_atomic(a.out, md)
    print(md)


if __name__ == "__main__":
    main()
