"""A .cine header that declares more images than the file can hold (issue 16, item 5)
is refused at once, before anything proportional to the declared count is allocated."""

from __future__ import annotations

import struct
import tracemalloc

import numpy as np
import pytest

from valvectl.errors import DataError
from valvectl.io.cine_writer import write_cine
from valvectl.video.sources.cine import CineSource


def test_sparse_cine_declaring_1e9_images_is_refused_quickly(tmp_path):
    p = tmp_path / "huge.cine"
    write_cine(p, np.zeros((2, 8, 8), np.uint16), bits=16)
    with open(p, "r+b") as fh:
        head = fh.read(44)
        off_offsets = struct.unpack_from("<I", head, 32)[0]
        fh.seek(20)
        fh.write(struct.pack("<I", 1_000_000_000))
        # a sparse tail so the offsets table "fits": 8 GB apparent, a few KB on disk
        fh.truncate(off_offsets + 8 * 1_000_000_000 + 16)
    tracemalloc.start()
    with pytest.raises(DataError, match="ImageCount = 1,000,000,000"):
        CineSource(p)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 50e6  # refused before any 8-32 GB offset-table temporaries


@pytest.mark.parametrize("dtype", ["float32", "int32", "float64", "int16"])
def test_tiff_of_an_unsupported_sample_type_says_so(tmp_path, dtype):
    import tifffile

    from valvectl.video.sources.base import open_source

    p = tmp_path / f"{dtype}.tif"
    data = (np.random.default_rng(0).random((4, 16, 16)) * 100).astype(dtype)
    if dtype in ("float32", "int16"):
        tifffile.imwrite(p, data, imagej=True)
    else:
        tifffile.imwrite(p, data, photometric="minisblack")
    with pytest.raises(DataError, match=f"unsupported TIFF sample type {dtype}"):
        open_source(p)
