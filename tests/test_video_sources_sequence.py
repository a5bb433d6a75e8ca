"""Frame sources are Sequences of frames (like pims' ``Frames``): ``len``, indexing
(negative from the end), slicing (any step), iteration and ``frame_rate``, checked
against the raw frames read independently (tifffile, the PNG files, the array)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from valvectl.video.sources import open_source
from valvectl.video.sources.base import ArraySource

ROOT = Path(__file__).resolve().parents[1]
TIF = ROOT / "sample_data" / "video" / "closure_dark.tif"
AVI = ROOT / "sample_data" / "video" / "closure_bright.avi"

SLICES = [
    slice(None),
    slice(2, 9),
    slice(1, None, 3),
    slice(-5, None),
    slice(None, -3, 2),
    slice(None, None, -1),
    slice(8, 2, -2),
    slice(-1, -6, -1),
    slice(5, 5),
    slice(100, 200),
]


def _check(src, raw, fps):
    n = raw.shape[0]
    assert isinstance(src, Sequence) and len(src) == n
    for i in (0, 1, n // 2, n - 1, -1, -2, -n):
        np.testing.assert_array_equal(src[i], raw[i])
        np.testing.assert_array_equal(src[np.int64(i)], raw[i])
    for s in SLICES:
        got = src[s]
        assert got.shape == raw[s].shape and got.dtype == raw.dtype, s
        np.testing.assert_array_equal(got, raw[s])
    np.testing.assert_array_equal(np.stack(list(src)), raw)
    np.testing.assert_array_equal(next(iter(reversed(src))), raw[-1])
    for bad in (n, -n - 1):
        with pytest.raises(IndexError):
            src[bad]
    with pytest.raises(TypeError):
        src[1.5]
    assert src.frame_rate == pytest.approx(fps, nan_ok=True)
    assert raw[3] in src and src.index(raw[3]) in np.flatnonzero(
        [np.array_equal(raw[3], f) for f in raw]
    )


def test_array_source_is_a_sequence():
    rng = np.random.default_rng(0)
    raw = rng.integers(0, 4096, size=(11, 6, 7), dtype=np.uint16)
    _check(ArraySource(raw, fps=250.0), raw, 250.0)


def test_tiff_stack_against_tifffile():
    import tifffile

    raw = tifffile.imread(TIF)
    with open_source(TIF) as src:
        _check(src, raw, src.fps_measured)  # this stack has no rate: NaN


def test_image_folder_against_the_files(tmp_path):
    import cv2

    rng = np.random.default_rng(1)
    raw = rng.integers(0, 255, size=(9, 12, 10), dtype=np.uint8)
    for i, fr in enumerate(raw):
        assert cv2.imwrite(str(tmp_path / f"img_{i:03d}.png"), fr)
    with open_source(tmp_path) as src:
        fps = src.frame_rate
        _check(src, raw, fps)


def test_video_container_indexing_matches_sequential_decoding():
    with open_source(AVI) as src:
        raw = np.stack([f for _, f in src.iter_frames()])
    with open_source(AVI) as src:  # a fresh source: len() counts, indexing decodes
        assert src.frame_rate == pytest.approx(1000.0)
        _check(src, raw, 1000.0)
