"""The video family under hostile input, faults and concurrency (issue 16): outputs that
would change an image-folder input, full disks (a file-size limit in a subprocess),
read-only output folders, absurd frame rates and scales, workers that outlive a killed
parent, and ``synth waits`` outside the repository. Every test here failed before its fix
(the issue-16 item is named in each docstring)."""

from __future__ import annotations

import hashlib
import os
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
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.iterdir())
        if p.is_file()
    }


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
@pytest.mark.parametrize(
    "args",
    [
        ("extract", "{fr}", "--out", "{fr}/img_0003.png"),
        ("analyze-video", "{fr}", "--out", "{fr}/img_0004.png"),
        ("analyze-video", "{fr}", "--out", "{tmp}/a.h5", "--overlay", "{fr}/img_0002.png"),
        ("extract", "{fr}", "--out", "{fr}/sub/../img_0001.png"),  # however spelled
        ("extract", "{fr}", "--out", "{fr}/extra.png"),  # a new frame
        ("analyze-video", "{fr}", "--out", "{tmp}/a.h5", "--overlay", "{fr}/qa.png"),
        ("extract", "{fr}", "--out", "{tmp}/link.png"),  # symlink to a frame
        ("extract", "{fr}", "--out", "{tmp}/hard.png"),  # hard link to a frame
    ],
)
def test_outputs_never_replace_or_add_frames_of_an_image_folder(invoke_cli, tmp_path, folder, args):
    """Item 1: an output that is one of the files the folder reader opens (or that it would
    read as a new frame) is refused with exit 2, before any work; the folder is unchanged
    (before: exit 0 and frames replaced)."""
    (folder / "sub").mkdir()
    (tmp_path / "link.png").symlink_to(folder / "img_0005.png")
    os.link(folder / "img_0006.png", tmp_path / "hard.png")
    before = _digests(folder)
    argv = [a.format(fr=folder, tmp=tmp_path) for a in args]
    code, _, err = invoke_cli(*argv)
    assert code == 2, err
    assert "would change the input" in err and "input folder" in err, err
    assert _digests(folder) == before
    assert not (tmp_path / "a.h5").exists()


def test_outputs_beside_the_frames_that_the_reader_ignores_are_allowed(invoke_cli, folder, frames):
    """Item 1: ``fr/x.h5`` is not an image name, so the reader never opens it: allowed, and
    a second run still reads the same 8 frames."""
    code, _, err = invoke_cli("extract", folder, "--out", folder / "x.h5")
    assert code == 0, err
    code, _, err = invoke_cli("analyze-video", folder, "--out", folder / "a.h5", "--fps", "500")
    assert code == 0, err
    from valvectl.io.video_h5 import read_frames

    got = read_frames(folder / "x.h5").frames
    assert np.array_equal(got, frames)


# ------------------------------------------------------------------ item 12 (and 9)
@pytest.mark.parametrize(
    ("opt", "val"),
    [
        ("--fps", "inf"),
        ("--fps", "nan"),
        ("--fps", "1e300"),
        ("--fps", "1e-300"),
        ("--fps", "0"),
        ("--mm-per-px", "1e300"),
        ("--mm-per-px", "1e-300"),
        ("--mm-per-px", "nan"),
    ],
)
def test_analyze_video_refuses_absurd_frame_rates_and_scales(invoke_cli, tmp_path, opt, val):
    """Items 12 and 9: a non-finite or absurd --fps / --mm-per-px is refused naming the
    option, exit 2, nothing written (before: --fps 1e300 gave a closure time of 1e-299 s
    with exit 0, --mm-per-px 1e300 an internal OverflowError)."""
    from valvectl.io.images import write_avi_mjpg

    v = tmp_path / "v.avi"
    write_avi_mjpg(v, render(SCENE).frames, SCENE.fps)
    out = tmp_path / "o.h5"
    code, _, err = invoke_cli("analyze-video", v, "--out", out, opt, val)
    assert code == 2, err
    assert opt in err and "internal error" not in err and not out.exists()


def test_extreme_but_valid_fps_gives_the_right_closure_time(tmp_path):
    """Item 12: at the limits of --fps the closure time is still frame / fps exactly."""
    from valvectl.app.video import FPS_RANGE, analyze_video
    from valvectl.io.images import write_tiff_stack

    r = render(VideoScene(kind="closure", n_frames=40, fps=500.0, seed=17, tube_radius_px=140.0))
    tif = tmp_path / "v.tif"
    write_tiff_stack(tif, r.frames)
    for fps in FPS_RANGE:
        res = analyze_video(tif, fps=fps)
        s = res.summary()
        assert s["closure_frame"] is not None
        assert s["closure_time_s"] == pytest.approx(s["closure_frame"] / fps, rel=1e-12)


# ------------------------------------------------------------------ items 3 and 7: full disk
_LIMITED = textwrap.dedent("""
    import resource, signal, sys
    limit = int(sys.argv[1])
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # a write past the limit: EFBIG
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    from valvectl.cli.app import main
    main(sys.argv[2:])
""")


def _run_with_file_size_limit(limit: int, *args, cwd: Path) -> subprocess.CompletedProcess:
    """The CLI in a subprocess that may write no file beyond ``limit`` bytes: the write
    that crosses it fails with EFBIG, as on a full disk (no tmpfs needed)."""
    return subprocess.run(
        [sys.executable, "-c", _LIMITED, str(limit), *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def _no_crash_one_line(p: subprocess.CompletedProcess) -> None:
    assert p.returncode == 1, (p.returncode, p.stderr[-2000:])  # not 135/139 (a signal)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("valvectl: error: "), p.stderr[-2000:]
    assert "could not write" in lines[0] and "internal error" not in lines[0]


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name)


def test_synth_video_on_a_full_disk_leaves_no_truncated_video(tmp_path):
    """Item 3: the AVI writer's failures are caught (the finished temporary is read back:
    header and stored frames must be all the frames), so a full disk gives exit 1 and a
    one-line message, and no truncated AVI at its final name (before: a 100 kB AVI with 26
    of 120 frames, written without a word)."""
    out = tmp_path / "sv"
    p = _run_with_file_size_limit(
        100_000,
        "synth",
        "video",
        "--out",
        out,
        "--kind",
        "closure",
        "--n-frames",
        "120",
        "--format",
        "avi",
        cwd=tmp_path,
    )
    _no_crash_one_line(p)
    assert "closure_bright.avi" in p.stderr and "of 120 frames" in p.stderr
    assert not (out / "closure_bright.avi").exists()
    assert _leftovers(out) == [] and not (out / "SHA256SUMS").exists()


def test_write_avi_counts_the_frames_that_reached_the_file(tmp_path, monkeypatch, frames):
    """Item 3, in process: a writer that stops storing frames midway (as OpenCV does on a
    full disk, silently) is detected and the earlier file at the path is kept."""
    import cv2

    from valvectl.errors import DataError
    from valvectl.io.images import count_video_frames, write_avi_mjpg

    path = tmp_path / "v.avi"
    write_avi_mjpg(path, frames, 25.0)
    before = path.read_bytes()
    assert count_video_frames(path) == (len(frames), len(frames))
    real = cv2.VideoWriter

    class Failing:  # stores the first 3 frames only
        def __init__(self, *a, **k):
            self._w, self._n = real(*a, **k), 0

        def __getattr__(self, name):
            return getattr(self._w, name)

        def write(self, f):
            self._n += 1
            if self._n <= 3:
                self._w.write(f)

    monkeypatch.setattr(cv2, "VideoWriter", Failing)
    with pytest.raises(DataError, match=f"holds 3 of {len(frames)} frames"):
        write_avi_mjpg(path, frames[::-1].copy(), 25.0)
    assert path.read_bytes() == before and _leftovers(tmp_path) == []


def test_video_info_still_flags_a_truncated_avi(invoke_cli, tmp_path, frames):
    """Item 3: a video cut short after it was written (a copy interrupted, a full disk
    elsewhere) is still flagged by video-info: fewer frames than the header declares."""
    from valvectl.io.images import write_avi_mjpg

    path = tmp_path / "v.avi"
    write_avi_mjpg(path, frames, 25.0)
    data = path.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    code, out, err = invoke_cli("video-info", cut, "--json")
    assert code == 0, err
    import json

    assert 0 < json.loads(out)["n_frames"] < len(frames)
    assert f"of the {len(frames)} frames the container declares" in err


@pytest.mark.parametrize(
    ("cmd", "limit"),
    [
        ("extract", 1_000),
        ("extract", 100_000),
        ("analyze-video", 2_000),
        ("analyze-video", 11_000),
    ],
)
def test_full_disk_while_writing_hdf5_is_one_line_and_exit_1(tmp_path, frames, cmd, limit):
    """Item 7: ``extract`` / ``analyze-video`` on a full disk print one line and exit 1
    (before: the message, then a segfault or bus error when h5py freed the file, exit
    139/135; at some sizes an internal RuntimeError from the flush); no output, no
    temporary, an earlier output unchanged."""
    from valvectl.io.images import write_avi_mjpg

    v = tmp_path / "v.avi"
    write_avi_mjpg(v, np.concatenate([frames] * 5), 500.0)
    out = tmp_path / "o.h5"
    out.write_bytes(b"earlier")
    p = _run_with_file_size_limit(limit, cmd, v, "--out", out, cwd=tmp_path)
    _no_crash_one_line(p)
    assert out.read_bytes() == b"earlier" and _leftovers(tmp_path) == []


# ------------------------------------------------------------------ item 8: read-only folder
_WITHOUT_DAC = textwrap.dedent("""
    import ctypes, os, sys
    if os.geteuid() == 0:   # root ignores permission bits: drop the two capabilities
        libc = ctypes.CDLL(None, use_errno=True)
        class Hdr(ctypes.Structure):
            _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]
        class Data(ctypes.Structure):
            _fields_ = [("eff", ctypes.c_uint32), ("prm", ctypes.c_uint32),
                        ("inh", ctypes.c_uint32)]
        hdr, data = Hdr(0x20080522, 0), (Data * 2)()
        keep = ~((1 << 1) | (1 << 2)) & 0xFFFFFFFF   # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH
        if libc.capget(ctypes.byref(hdr), data) != 0:
            sys.exit(77)
        data[0].eff &= keep
        data[0].prm &= keep
        if libc.capset(ctypes.byref(hdr), data) != 0:
            sys.exit(77)
    from valvectl.cli.app import main
    main(sys.argv[1:])
""")


@pytest.fixture
def read_only(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    yield d
    d.chmod(0o755)


@pytest.mark.parametrize(
    "args",
    [
        ("synth", "video", "--out", "{ro}/sv", "--kind", "closure", "--n-frames", "3"),
        ("synth", "video", "--out", "{ro}", "--kind", "closure", "--n-frames", "3"),
        (
            "synth",
            "waits",
            "--out",
            "{ro}/w",
            "--cone-a10",
            "{root}/configs/cone_alpha10.toml",
            "--cone-a20",
            "{root}/configs/cone_alpha20_fig4c.toml",
        ),
        ("analyze-video", "{v}", "--out-dir", "{ro}/b", "--workers", "1"),
        ("analyze-video", "{v}", "--out-dir", "{ro}", "--workers", "2"),
    ],
)
def test_read_only_output_folder_is_one_line_naming_it(tmp_path, read_only, frames, args):
    """Item 8 (video part): a read-only output folder (really read-only: as root the
    subprocess drops CAP_DAC_OVERRIDE, so the permission bits hold) is refused before any
    work: one line naming the folder and the option, exit 2 (before: internal
    PermissionError from synth video / --out-dir DIR/new, and one failure per file with
    exit 1 for an existing read-only --out-dir)."""
    from valvectl.io.images import write_avi_mjpg

    v = tmp_path / "v.avi"
    write_avi_mjpg(v, frames, 500.0)
    argv = [a.format(ro=read_only, root=ROOT, v=v) for a in args]
    p = subprocess.run(
        [sys.executable, "-c", _WITHOUT_DAC, *argv],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    if p.returncode == 77:
        pytest.skip("cannot drop CAP_DAC_OVERRIDE here")
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2, p.stderr
    assert len(lines) == 1 and "internal error" not in p.stderr, p.stderr
    folder = argv[argv.index("--out-dir" if "--out-dir" in argv else "--out") + 1]
    assert lines[0].startswith(f"valvectl: error: {folder}: --out"), lines[0]
    assert "output folder (Permission denied)" in lines[0]
    assert list(read_only.iterdir()) == []


# ------------------------------------------------------------------ item 16: orphans
def _children(pid: int) -> set[int]:
    """Live (not zombie) processes whose parent is ``pid`` (from /proc)."""
    out = set()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == pid and fields[0] != "Z":
            out.add(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_sigkill_of_a_batch_leaves_no_worker_processes(tmp_path):
    """Item 16: SIGKILL of ``analyze-video --workers 2`` (a real process, killed while its
    workers run) takes the workers with it (before: they finished the queued files and
    then waited forever, 5 of 5 trials). Each worker watches its parent
    (valvectl.scale.orphans); the test allows 30 s on a loaded machine, not a timing
    claim."""
    import signal
    import time

    from valvectl.io.images import write_avi_mjpg

    clip = render(
        VideoScene(kind="closure", n_frames=150, fps=500.0, seed=5, tube_radius_px=140.0)
    ).frames
    videos = []
    for i in range(4):
        v = tmp_path / f"c{i}.avi"
        write_avi_mjpg(v, clip, 500.0)
        videos.append(v)
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "valvectl.cli.app",
            "analyze-video",
            *videos,
            "--out-dir",
            tmp_path / "out",
            "--workers",
            "2",
        ],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        workers: set[int] = set()
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and p.poll() is None:
            workers = {
                c
                for c in _children(p.pid)
                if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()
            }
            if len(workers) == 2:
                break
            time.sleep(0.1)
        assert len(workers) == 2, "the batch did not start its two workers"
        helpers = _children(p.pid)  # the workers and multiprocessing's tracker
        time.sleep(1.0)  # inside their first files
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and any(_alive(c) for c in helpers):
            time.sleep(0.1)
        left = [c for c in helpers if _alive(c)]
        assert left == [], f"processes left running after the parent's SIGKILL: {left}"
    finally:  # whatever happened, end the processes this test started
        if p.poll() is None:
            p.kill()
        for c in helpers if "helpers" in locals() else ():
            if _alive(c):
                os.kill(c, signal.SIGKILL)
        p.wait(timeout=30)
        p.stderr.close()
    out = tmp_path / "out"
    if out.is_dir():  # finished files are complete; no temporaries outlive the workers
        assert [q.name for q in out.iterdir() if ".tmp" in q.name] == []


# ------------------------------------------------------------------ item 18: synth waits
def test_packaged_default_cones_are_the_repository_files():
    """Item 18: ``synth waits``'s default cones are packaged copies of configs/ files
    (so it runs from any folder and from a wheel); they must stay identical."""
    from valvectl.app.video import WAITS_DEFAULT_CONES
    from valvectl.data import packaged

    for rel in WAITS_DEFAULT_CONES.values():
        assert packaged("cones/" + Path(rel).name).read_bytes() == (ROOT / rel).read_bytes()


def test_synth_waits_names_a_missing_cone_file(invoke_cli, tmp_path):
    """Item 18: an explicit cone file that does not exist is one line naming it, exit 2."""
    code, _, err = invoke_cli(
        "synth", "waits", "--out", tmp_path / "w", "--cone-a10", tmp_path / "nope.toml"
    )
    assert code == 2 and "nope.toml" in err and "internal error" not in err, err
    assert not (tmp_path / "w").exists()


@pytest.mark.slow
def test_synth_waits_from_an_installed_wheel(tmp_path):
    """Item 18: built as a wheel and installed (outside the repository, the editable
    install shadowed), ``synth waits`` with its defaults reproduces the sample data. Needs
    pip to fetch the build backend (skipped offline)."""
    sums = ROOT / "sample_data" / "waits" / "SHA256SUMS"
    if not sums.is_file():
        pytest.skip("sample_data/waits is absent")
    whl = tmp_path / "whl"
    b = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", whl, ROOT],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if b.returncode != 0:
        pytest.skip(f"cannot build the wheel here: {b.stderr.strip()[-300:]}")
    site = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "-q",
            "--target",
            site,
            *whl.glob("*.whl"),
        ],
        check=True,
        timeout=600,
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    code = (
        "import sys, valvectl; assert valvectl.__file__.startswith(sys.argv[1]), "
        "valvectl.__file__; from valvectl.cli.app import main; main(sys.argv[2:])"
    )
    p = subprocess.run(
        [
            sys.executable,
            "-c",
            code,
            str(site),
            "synth",
            "waits",
            "--out",
            tmp_path / "w",
            "--seed",
            "2",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "w" / "SHA256SUMS").read_text() == sums.read_text()


@pytest.mark.parametrize("finterval", [1e-12, 1e6])
def test_an_absurd_frame_rate_in_the_file_is_refused_unless_fps_is_given(
    invoke_cli, tmp_path, frames, finterval
):
    """Item 12, the file's side: a TIFF whose ImageJ metadata declare 1e12 or 1e-6
    frames/s is refused naming the file and --fps (exit 1, before: closure times of
    picoseconds or weeks); with --fps the same file is analysed."""
    import tifffile

    tif = tmp_path / "v.tif"
    tifffile.imwrite(tif, frames, imagej=True, metadata={"finterval": finterval})
    out = tmp_path / "o.h5"
    code, _, err = invoke_cli("analyze-video", tif, "--out", out)
    assert code == 1 and str(tif) in err and "--fps" in err and not out.exists(), err
    code, _, err = invoke_cli("analyze-video", tif, "--out", out, "--fps", "500")
    assert code == 0 and out.exists(), err


@pytest.mark.parametrize("how", ["symlink", "hardlink", "dotdot"])
def test_an_output_that_is_the_video_however_spelled_is_refused(invoke_cli, tmp_path, frames, how):
    """Item 1, single files: the output is compared with the video by inode, so a symlink,
    a hard link or a ``..`` spelling of the input is refused too."""
    from valvectl.io.images import write_avi_mjpg

    v = tmp_path / "v.avi"
    write_avi_mjpg(v, frames, 500.0)
    before = v.read_bytes()
    (tmp_path / "sub").mkdir()
    out = {
        "symlink": tmp_path / "l.avi",
        "hardlink": tmp_path / "h.avi",
        "dotdot": tmp_path / "sub" / ".." / "v.avi",
    }[how]
    if how == "symlink":
        out.symlink_to(v)
    elif how == "hardlink":
        os.link(v, out)
    for cmd in ("extract", "analyze-video"):
        code, _, err = invoke_cli(cmd, v, "--out", out)
        assert code == 2 and "would overwrite the input" in err, err
    assert v.read_bytes() == before


@pytest.mark.parametrize(
    "cmd",
    [("video-info",), ("extract", "--out", "{tmp}/o.h5"), ("analyze-video", "--out", "{tmp}/o.h5")],
)
def test_a_fifo_named_like_a_video_is_refused_not_waited_on(invoke_cli, tmp_path, cmd):
    """Found while probing: a named pipe called ``x.avi`` / ``x.cine`` blocked every video
    command forever (OpenCV and the .cine reader wait for data); now exit 1 at once."""
    fifo = tmp_path / "x.cine"
    os.mkfifo(fifo)
    argv = [cmd[0], fifo, *(a.format(tmp=tmp_path) for a in cmd[1:])]
    code, _, err = invoke_cli(*argv)
    assert code == 1 and "not a regular file" in err and str(fifo) in err, err
    assert not (tmp_path / "o.h5").exists()


def test_an_output_path_in_a_symlink_loop_is_a_clear_error(invoke_cli, tmp_path, frames):
    """Found while probing: ``--out`` naming a symlink loop was an internal RuntimeError."""
    from valvectl.io.images import write_avi_mjpg

    v = tmp_path / "v.avi"
    write_avi_mjpg(v, frames, 500.0)
    (tmp_path / "a.h5").symlink_to(tmp_path / "b.h5")
    (tmp_path / "b.h5").symlink_to(tmp_path / "a.h5")
    for cmd in ("extract", "analyze-video"):
        code, _, err = invoke_cli(cmd, v, "--out", tmp_path / "a.h5")
        assert code == 2 and "--out" in err and "internal error" not in err, err
