"""TIFF stacks, image folders and OpenCV containers: known frames in, same frames out."""

from __future__ import annotations

import gc

import cv2
import numpy as np
import pytest
import tifffile

from valvectl.errors import DataError
from valvectl.io.cine_writer import write_cine
from valvectl.video.sources import ArraySource, open_source
from valvectl.video.sources.folder import natural_key


def _stack(n=9, h=24, w=40, dtype=np.uint16, vmax=4095, seed=0):
    rng = np.random.default_rng(seed)
    return rng.integers(0, vmax + 1, size=(n, h, w)).astype(dtype)


def _smooth(n=40, h=64, w=80, seed=0):
    """Smooth grey frames (lossy codecs keep them within a few levels)."""
    yy, xx = np.mgrid[0:h, 0:w]
    return np.array(
        [
            (110 + 80 * np.sin(xx / 9.0 + k / 4.0) * np.cos(yy / 13.0)).astype(np.uint8)
            for k in range(n)
        ]
    )


# -- TIFF -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"compression": "zlib"},
        {"byteorder": ">"},
        {"imagej": True, "metadata": {"finterval": 0.002}},
    ],
    ids=["contiguous", "zlib", "big-endian", "imagej"],
)
@pytest.mark.parametrize("dtype,vmax", [(np.uint8, 255), (np.uint16, 65535)])
def test_tiff_stack_exact(tmp_path, kw, dtype, vmax):
    a = _stack(dtype=dtype, vmax=vmax)
    p = tmp_path / "s.tif"
    tifffile.imwrite(p, a, **kw)
    with open_source(p) as src:
        assert (src.n_frames, src.height, src.width, src.dtype) == (9, 24, 40, np.dtype(dtype))
        got = list(src.iter_frames())
        np.testing.assert_array_equal(np.array([f for _, f in got]), a)
        assert all(f.dtype == np.dtype(dtype).newbyteorder("=") for _, f in got)
        sel = list(src.iter_frames(2, None, 3, roi=(5, 4, 20, 10)))
        assert [i for i, _ in sel] == [2, 5, 8]
        for i, f in sel:
            np.testing.assert_array_equal(f, a[i, 4:14, 5:25])
        np.testing.assert_array_equal(src.read(-1), a[-1])
        if "imagej" in kw:
            assert src.fps_nominal == pytest.approx(500.0)


def test_tiff_rgb_pages_become_grey(tmp_path):
    rgb = np.random.default_rng(1).integers(0, 256, (4, 16, 20, 3)).astype(np.uint8)
    p = tmp_path / "rgb.tif"
    tifffile.imwrite(p, rgb, photometric="rgb")
    with open_source(p) as src:
        for i, f in src.iter_frames():
            np.testing.assert_array_equal(f, cv2.cvtColor(rgb[i], cv2.COLOR_RGB2GRAY))


def test_tiff_bad_input(tmp_path):
    p = tmp_path / "bad.tif"
    p.write_bytes(b"II*\x00garbage")
    with pytest.raises(DataError, match="TIFF") as ei:
        open_source(p)
    assert str(p) in ei.value.format()
    f = tmp_path / "float.tif"
    tifffile.imwrite(f, np.zeros((2, 4, 4), np.float32), photometric="minisblack")
    with pytest.raises(DataError, match="sample type"):
        open_source(f)


# -- folders ----------------------------------------------------------------------------
def test_natural_sort():
    names = ["f10.png", "f9.png", "f1.png", "F2.png", "f100.png"]
    assert sorted(names, key=natural_key) == ["f1.png", "F2.png", "f9.png", "f10.png", "f100.png"]


@pytest.mark.parametrize(
    "ext,dtype,vmax",
    [
        (".png", np.uint8, 255),
        (".png", np.uint16, 65535),
        (".tif", np.uint16, 4095),
        (".bmp", np.uint8, 255),
    ],
)
def test_folder_of_numbered_images(tmp_path, ext, dtype, vmax):
    a = _stack(n=12, dtype=dtype, vmax=vmax, seed=2)
    for i in range(12):  # written out of order, unpadded numbers: natural sort needed
        cv2.imwrite(str(tmp_path / f"img_{(i * 5) % 12}{ext}"), a[(i * 5) % 12])
    (tmp_path / "notes.txt").write_text("not an image")
    with open_source(tmp_path) as src:
        assert src.format == "folder" and src.n_frames == 12 and src.dtype == dtype
        assert src.file_names()[:3] == [f"img_0{ext}", f"img_1{ext}", f"img_2{ext}"]
        np.testing.assert_array_equal(np.array([f for _, f in src.iter_frames()]), a)
        assert [i for i, _ in src.iter_frames(1, 10, 4)] == [1, 5, 9]


def test_folder_colour_jpg_is_grey(tmp_path):
    g = _smooth(n=3)
    for i, fr in enumerate(g):
        cv2.imwrite(str(tmp_path / f"{i}.jpg"), cv2.cvtColor(fr, cv2.COLOR_GRAY2BGR))
    with open_source(tmp_path) as src:
        for i, f in src.iter_frames():
            assert f.ndim == 2
            # JPEG is lossy: smooth content at default quality stays within a few levels
            assert np.abs(f.astype(int) - g[i]).mean() < 2.0


def test_folder_errors(tmp_path):
    with pytest.raises(DataError, match="empty"):
        open_source(tmp_path)
    (tmp_path / "a.txt").write_text("x")
    with pytest.raises(DataError, match="no image files"):
        open_source(tmp_path)
    (tmp_path / "f1.png").write_bytes(b"\x89PNG not really")
    with pytest.raises(DataError, match="not a readable image") as ei:
        open_source(tmp_path)
    assert "f1.png" in ei.value.format()
    cv2.imwrite(str(tmp_path / "f1.png"), np.zeros((4, 4), np.uint8))
    cv2.imwrite(str(tmp_path / "f2.png"), np.zeros((5, 4), np.uint8))
    with open_source(tmp_path) as src, pytest.raises(DataError, match="4x5") as ei:
        list(src.iter_frames())
    assert "f2.png" in ei.value.format()


# -- OpenCV containers -------------------------------------------------------------------
@pytest.mark.parametrize(
    "fourcc,ext,tol", [("MJPG", ".avi", 3.0), ("mp4v", ".mp4", 3.0), ("FFV1", ".mkv", 0.0)]
)
def test_video_container_frames(tmp_path, fourcc, ext, tol):
    g = _smooth()
    p = tmp_path / f"v{ext}"
    vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*fourcc), 250.0, (80, 64), isColor=False)
    if not vw.isOpened():
        pytest.skip(f"OpenCV cannot write {fourcc}")
    for fr in g:
        vw.write(fr)
    vw.release()
    cap = cv2.VideoCapture(str(p))
    ref = []
    while True:  # OpenCV's default BGR path, then one grey conversion: our reference
        ok, fr = cap.read()
        if not ok:
            break
        ref.append(cv2.cvtColor(fr, cv2.COLOR_BGR2GRAY))
    cap.release()
    with open_source(p) as src:
        assert src.n_frames == len(g) == len(ref)
        assert (src.width, src.height, src.dtype) == (80, 64, np.uint8)
        assert src.fps_nominal == pytest.approx(250.0) == src.fps_measured
        frames = [f for _, f in src.iter_frames()]
        for f, r, o in zip(frames, ref, g, strict=True):
            # luma path vs OpenCV's BGR path: chroma rounding, <= 2 levels
            assert np.abs(f.astype(int) - r).max() <= 2
            # against what was written: codec loss on smooth content (0 for lossless FFV1)
            assert np.abs(f.astype(int) - o).mean() <= tol
        sel = list(src.iter_frames(3, 30, 9))
        assert [i for i, _ in sel] == [3, 12, 21]
        for i, f in sel:
            np.testing.assert_array_equal(f, frames[i])
        np.testing.assert_array_equal(src.read(7), frames[7])
        np.testing.assert_allclose(src.timestamps()[:3], [0, 0.004, 0.008])


def _write_video(p, frames, fourcc):
    vw = cv2.VideoWriter(
        str(p), cv2.VideoWriter_fourcc(*fourcc), 250.0, frames.shape[:0:-1], isColor=False
    )
    if not vw.isOpened():
        pytest.skip(f"OpenCV cannot write {fourcc}")
    for fr in frames:
        vw.write(fr)
    vw.release()


def _bgr_grey(p):
    cap = cv2.VideoCapture(str(p))
    out = []
    while True:
        ok, fr = cap.read()
        if not ok:
            break
        out.append(cv2.cvtColor(fr, cv2.COLOR_BGR2GRAY))
    cap.release()
    return np.array(out)


@pytest.mark.parametrize(
    "fourcc,ext,jpeg", [("MJPG", ".avi", True), ("mp4v", ".mp4", False), ("FFV1", ".mkv", False)]
)
def test_mjpg_decoded_to_grey_from_packets_others_fall_back(tmp_path, fourcc, ext, jpeg):
    # noisy content: the JPEG coefficients are far from smooth, so IDCT rounding shows
    rng = np.random.default_rng(3)
    g = np.clip(_smooth(n=30).astype(float) + rng.normal(0, 6, (30, 64, 80)), 0, 255).astype(
        np.uint8
    )
    p = tmp_path / f"n{ext}"
    _write_video(p, g, fourcc)
    ref = _bgr_grey(p)
    with open_source(p) as src:
        assert src.meta["grey_from"].startswith("JPEG") == jpeg
        frames = np.array([f for _, f in src.iter_frames()])
        assert src.n_frames == len(ref) == 30
    d = np.abs(frames.astype(int) - ref)
    if jpeg:
        # libjpeg's inverse DCT vs FFmpeg's: at most 1 level, on a few % of the pixels of
        # this very noisy clip (2.2%; 0.35% on the benchmark video); never a range or
        # colour-conversion error (those are >= ~10 levels)
        assert d.max() <= 1 and (d > 0).mean() < 0.05
    else:
        assert d.max() <= 2  # the luma path (chroma rounding of the BGR path only)


def test_mjpg_packet_libjpeg_cannot_decode_falls_back_to_ffmpeg(tmp_path, monkeypatch):
    from valvectl.video.sources import opencv as ocv

    p = tmp_path / "v.avi"
    _write_video(p, _smooth(n=12), "MJPG")
    with open_source(p) as src:
        assert src._mode == "jpeg"
        want = [f for _, f in src.iter_frames()]
        real, calls = ocv._imdecode_grey, [0]

        def flaky(pkt):  # the 6th packet does not decode
            calls[0] += 1
            return None if calls[0] == 6 else real(pkt)

        monkeypatch.setattr(ocv, "_imdecode_grey", flaky)
        got = list(src.iter_frames())
    assert [i for i, _ in got] == list(range(12))
    np.testing.assert_array_equal(np.array([f for _, f in got[:5]]), np.array(want[:5]))
    # from the failing packet on: FFmpeg's luma, within the IDCT rounding of libjpeg's
    assert np.abs(np.array([f for _, f in got[5:]], int) - np.array(want[5:])).max() <= 1


def test_mjpg_packet_read_failing_mid_stream_falls_back_to_ffmpeg(tmp_path, monkeypatch):
    # an empty / unreadable packet before the index's end is not the end of the stream
    from valvectl.video.sources import opencv as ocv

    p = tmp_path / "v.avi"
    _write_video(p, _smooth(n=12), "MJPG")
    src = open_source(p)
    want = [f for _, f in src.iter_frames()]
    real_open = ocv.OpenCVSource._open

    class Flaky:
        def __init__(self, cap):
            self.cap, self.n = cap, 0

        def read(self):
            self.n += 1
            return (False, None) if self.n == 4 else self.cap.read()

        def __getattr__(self, name):
            return getattr(self.cap, name)

    def flaky_open(self, mode=None):
        cap = real_open(self, mode)
        return Flaky(cap) if (mode or self._mode) == "jpeg" else cap

    monkeypatch.setattr(ocv.OpenCVSource, "_open", flaky_open)
    got = list(src.iter_frames())
    assert [i for i, _ in got] == list(range(12))
    np.testing.assert_array_equal(np.array([f for _, f in got[:3]]), np.array(want[:3]))
    assert np.abs(np.array([f for _, f in got[3:]], int) - np.array(want[3:])).max() <= 1
    sel = list(src.iter_frames(1, None, 4))  # skipped frames: packets only
    assert [i for i, _ in sel] == [1, 5, 9]


def test_video_container_not_a_video(tmp_path):
    p = tmp_path / "x.avi"
    p.write_bytes(b"RIFF\x00\x00\x00\x00AVI garbage" * 10)
    with pytest.raises(DataError) as ei:
        open_source(p)
    assert str(p) in ei.value.format()


# -- registry, interface ------------------------------------------------------------------
def test_missing_and_unknown(tmp_path):
    with pytest.raises(DataError, match="not found"):
        open_source(tmp_path / "none.cine")
    q = tmp_path / "x.xyz"
    q.write_text("?")
    with pytest.raises(DataError, match="unsupported video format"):
        open_source(q)


def test_sources_left_open_do_not_warn(tmp_path):
    """Callers that forget close(): no ResourceWarning (pytest runs with -W error)."""
    a = _stack(n=3)
    write_cine(tmp_path / "a.cine", a)
    tifffile.imwrite(tmp_path / "a.tif", a, photometric="minisblack")
    for name in ("a.cine", "a.tif"):
        src = open_source(tmp_path / name)
        next(src.iter_frames())
        del src
        gc.collect()


def test_array_source_roi_and_read():
    a = _stack(n=5)
    src = ArraySource(a, fps=100.0)
    np.testing.assert_array_equal(src.read(2), a[2])
    ((i, f),) = list(src.iter_frames(4, None, roi=(30, 20, 50, 50)))  # clipped to the frame
    assert i == 4 and f.shape == (4, 10)
    np.testing.assert_array_equal(f, a[4, 20:, 30:])
    assert src.fps_measured == 100.0
    with pytest.raises(IndexError):
        src.read(5)


def test_container_frame_count_is_not_trusted(tmp_path):
    """An AVI whose headers claim 999 frames: the reader counts the 23 it decodes."""
    import struct

    p = tmp_path / "c.avi"
    vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 100.0, (32, 32), isColor=False)
    for k in range(23):
        vw.write(np.full((32, 32), 10 * k, np.uint8))
    vw.release()
    d = bytearray(p.read_bytes())
    struct.pack_into("<I", d, 48, 999)  # avih.dwTotalFrames
    i = d.find(b"strh")
    struct.pack_into("<I", d, i + 8 + 32, 999)  # strh.dwLength
    p.write_bytes(bytes(d))
    with open_source(p) as src:
        assert src.meta["container_frame_count"] == 999
        assert src.n_frames == 23
        assert [i for i, _ in src.iter_frames(20, None)] == [20, 21, 22]
        # flat frames of value 10 k: MJPG keeps a flat level within 1
        assert abs(int(src.read(22)[16, 16]) - 220) <= 1
