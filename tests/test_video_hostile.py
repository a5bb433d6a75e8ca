"""The video family under hostile input, faults and concurrency (issue 16): outputs that
would change an image-folder input, full disks (a file-size limit in a subprocess),
read-only output folders, absurd frame rates and scales, workers that outlive a killed
parent, and ``synth waits`` outside the repository. Every test here failed before its fix
(the issue-16 item is named in each docstring)."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from valvectl.synth.video import VideoScene, render

ROOT = Path(__file__).resolve().parents[1]
SCENE = VideoScene(kind="closure", n_frames=8, fps=500.0, seed=17, tube_radius_px=140.0)


def _digests(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def frames():
    return render(SCENE).frames


@pytest.fixture
def folder(tmp_path, frames):
    """An image-folder video: fr/img_0000.png ... img_0007.png."""
    import cv2

    d = tmp_path / "fr"
    d.mkdir()
    for i, f in enumerate(frames):
        assert cv2.imwrite(str(d / f"img_{i:04d}.png"), f)
    return d


# ------------------------------------------------------------------ item 1
@pytest.mark.parametrize("args", [
    ("extract", "{fr}", "--out", "{fr}/img_0003.png"),
    ("analyze-video", "{fr}", "--out", "{fr}/img_0004.png"),
    ("analyze-video", "{fr}", "--out", "{tmp}/a.h5", "--overlay", "{fr}/img_0002.png"),
    ("extract", "{fr}", "--out", "{fr}/sub/../img_0001.png"),     # however spelled
    ("extract", "{fr}", "--out", "{fr}/extra.png"),               # a new frame
    ("analyze-video", "{fr}", "--out", "{tmp}/a.h5", "--overlay", "{fr}/qa.png"),
    ("extract", "{fr}", "--out", "{tmp}/link.png"),               # symlink to a frame
    ("extract", "{fr}", "--out", "{tmp}/hard.png"),               # hard link to a frame
])
def test_outputs_never_replace_or_add_frames_of_an_image_folder(run_cli, tmp_path, folder,
                                                                 args):
    """Item 1: an output that is one of the files the folder reader opens (or that it would
    read as a new frame) is refused with exit 2, before any work; the folder is unchanged
    (before: exit 0 and frames replaced)."""
    (folder / "sub").mkdir()
    (tmp_path / "link.png").symlink_to(folder / "img_0005.png")
    os.link(folder / "img_0006.png", tmp_path / "hard.png")
    before = _digests(folder)
    argv = [a.format(fr=folder, tmp=tmp_path) for a in args]
    code, _, err = run_cli(*argv)
    assert code == 2, err
    assert "would change the input" in err and "input folder" in err, err
    assert _digests(folder) == before
    assert not (tmp_path / "a.h5").exists()


def test_outputs_beside_the_frames_that_the_reader_ignores_are_allowed(run_cli, folder,
                                                                       frames):
    """Item 1: ``fr/x.h5`` is not an image name, so the reader never opens it: allowed, and
    a second run still reads the same 8 frames."""
    code, _, err = run_cli("extract", folder, "--out", folder / "x.h5")
    assert code == 0, err
    code, _, err = run_cli("analyze-video", folder, "--out", folder / "a.h5", "--fps", "500")
    assert code == 0, err
    from valvectl.io.video_h5 import read_frames

    got = read_frames(folder / "x.h5").frames
    assert np.array_equal(got, frames)


# ------------------------------------------------------------------ item 12 (and 9)
@pytest.mark.parametrize(("opt", "val"), [
    ("--fps", "inf"), ("--fps", "nan"), ("--fps", "1e300"), ("--fps", "1e-300"),
    ("--fps", "0"), ("--mm-per-px", "1e300"), ("--mm-per-px", "1e-300"),
    ("--mm-per-px", "nan"),
])
def test_analyze_video_refuses_absurd_frame_rates_and_scales(run_cli, tmp_path, opt, val):
    """Items 12 and 9: a non-finite or absurd --fps / --mm-per-px is refused naming the
    option, exit 2, nothing written (before: --fps 1e300 gave a closure time of 1e-299 s
    with exit 0, --mm-per-px 1e300 an internal OverflowError)."""
    from valvectl.io.images import write_avi_mjpg

    v = tmp_path / "v.avi"
    write_avi_mjpg(v, render(SCENE).frames, SCENE.fps)
    out = tmp_path / "o.h5"
    code, _, err = run_cli("analyze-video", v, "--out", out, opt, val)
    assert code == 2, err
    assert opt in err and "internal error" not in err and not out.exists()


def test_extreme_but_valid_fps_gives_the_right_closure_time(tmp_path):
    """Item 12: at the limits of --fps the closure time is still frame / fps exactly."""
    from valvectl.app.video import FPS_RANGE, analyze_video
    from valvectl.io.images import write_tiff_stack

    r = render(VideoScene(kind="closure", n_frames=40, fps=500.0, seed=17,
                          tube_radius_px=140.0))
    tif = tmp_path / "v.tif"
    write_tiff_stack(tif, r.frames)
    for fps in FPS_RANGE:
        res = analyze_video(tif, fps=fps)
        s = res.summary()
        assert s["closure_frame"] is not None
        assert s["closure_time_s"] == pytest.approx(s["closure_frame"] / fps, rel=1e-12)
