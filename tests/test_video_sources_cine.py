"""Phantom .cine reader: real files against pims, and every kind of fixture written by
``valvectl/io/cine_writer.py`` (known frames, known timestamps)."""

from __future__ import annotations

import numpy as np
import pytest

from valvectl.errors import DataError
from valvectl.io.cine_writer import pack_10bit, pack_12bit, write_cine
from valvectl.video.sources import open_source
from valvectl.video.sources.cine import CineSource, unpack_10bit, unpack_12bit

REAL = {  # name: (n, w, h, bit_depth, first frame number)
    "pims_cine_781.cine": (15, 256, 256, 12, -5417),
    "pims_cine_legacy.cine": (97, 128, 128, 14, -7722),
}


def _frames(n, h, w, maxval, seed=0, dtype=np.uint16):
    rng = np.random.default_rng(seed)
    return rng.integers(0, maxval + 1, size=(n, h, w)).astype(dtype)


# -- real files, pims as the independent reference ----------------------------------------
@pytest.mark.parametrize("name", sorted(REAL))
def test_real_cine_matches_pims_pixel_for_pixel(shared_dir, name):
    pims = pytest.importorskip("pims")
    path = shared_dir / "data" / "cine" / name
    ref = pims.Cine(str(path))
    n, w, h, bits, first = REAL[name]
    with open_source(path) as src:
        assert (src.n_frames, src.width, src.height, src.bit_depth) == (n, w, h, bits)
        assert src.first_frame_number == first == ref.header_dict["first_image_no"]
        assert src.dtype == np.uint16
        got = list(src.iter_frames())
        assert [i for i, _ in got] == list(range(n))
        for i, frame in got:
            np.testing.assert_array_equal(frame, np.asarray(ref.get_frame(i)))
        # pims: float64 of absolute epoch times, resolution 2**-22 s ~ 2.4e-7 s per value
        t_ref = np.array([ref.get_time_to_trigger(i) for i in range(n)])
        np.testing.assert_allclose(src.timestamps(), t_ref, rtol=0, atol=1e-6)
    ref.close()


def test_decimated_real_cine_measures_true_rate(shared_dir):
    with open_source(shared_dir / "data" / "cine" / "pims_cine_781.cine") as src:
        info = src.info()
    assert info["fps_nominal"] == 90000.0
    # README: saved with decimation 10, timestamps give ~9000 fps (1% covers clock jitter)
    assert info["fps_measured"] == pytest.approx(9000.0, rel=0.01)
    assert info["first_frame_number"] == -5417 and info["format"] == "cine"


# -- packing, bit order -----------------------------------------------------------------
def test_packed_bit_order_known_values():
    # 12 bit: pixels 0xABC, 0x123 -> bytes AB C1 23 (big-endian bits, first pixel high)
    assert pack_12bit(np.array([0xABC, 0x123])) == bytes([0xAB, 0xC1, 0x23])
    for engine in ("numpy", "numba"):
        np.testing.assert_array_equal(
            unpack_12bit(np.frombuffer(b"\xab\xc1\x23", np.uint8), engine), [0xABC, 0x123]
        )
    # 10 bit: 0x3FF 0x000 0x155 0x2AA -> 1111111111 0000000000 0101010101 1010101010
    raw = bytes([0b11111111, 0b11000000, 0b00000101, 0b01010110, 0b10101010])
    assert pack_10bit(np.array([0x3FF, 0, 0x155, 0x2AA])) == raw
    for engine in ("numpy", "numba"):
        np.testing.assert_array_equal(
            unpack_10bit(np.frombuffer(raw, np.uint8), engine), [0x3FF, 0, 0x155, 0x2AA]
        )


@pytest.mark.parametrize("engine", ["numpy", "numba"])
@pytest.mark.parametrize("packed", [10, 12])
def test_packed_round_trip_all_values(packed, engine):
    """Both engines (numpy and its numba twin) give every value back."""
    rng = np.random.default_rng(packed)
    v = np.concatenate([np.arange(2**packed), rng.integers(0, 2**packed, 4000)])
    v = v.astype(np.uint16)
    pack, unpack = (pack_10bit, unpack_10bit) if packed == 10 else (pack_12bit, unpack_12bit)
    np.testing.assert_array_equal(unpack(np.frombuffer(pack(v), np.uint8), engine=engine), v)


# -- written fixtures -------------------------------------------------------------------
KINDS = {  # kind: writer kwargs, dtype, max value, expected bit depth
    "8bit": (dict(bits=8), np.uint8, 255, 8),
    "16bit_12real": (dict(bits=16, real_bpp=12), np.uint16, 4095, 12),
    "16bit_full": (dict(bits=16, real_bpp=16), np.uint16, 65535, 16),
    "packed10": (dict(packed=10), np.uint16, 1023, 10),
    "packed12": (dict(packed=12), np.uint16, 4095, 12),
}


@pytest.mark.parametrize("bottom_up", [True, False])
@pytest.mark.parametrize("kind", sorted(KINDS))
def test_written_cine_frames_exact(tmp_path, kind, bottom_up):
    kw, dtype, vmax, bits = KINDS[kind]
    frames = _frames(6, 24, 40, vmax, seed=len(kind), dtype=dtype)
    frames[:, 0, :] = vmax  # a marked top row: a missed flip cannot pass
    frames[:, -1, :] = 0
    p = write_cine(tmp_path / f"{kind}.cine", frames, bottom_up=bottom_up, **kw)
    with open_source(p) as src:
        assert isinstance(src, CineSource)
        assert (src.n_frames, src.height, src.width, src.bit_depth) == (6, 24, 40, bits)
        assert src.dtype == dtype
        for i, fr in src.iter_frames():
            assert fr.dtype == dtype and fr.flags.c_contiguous and fr.flags.writeable
            np.testing.assert_array_equal(fr, frames[i])
        np.testing.assert_array_equal(src.read(-2), frames[4])


@pytest.mark.parametrize("kind", ["16bit_12real", "packed12", "packed10"])
def test_written_cine_agrees_with_pims(tmp_path, kind):
    """Cross-check of writer and reader against an independent decoder."""
    pims = pytest.importorskip("pims")
    kw, dtype, vmax, _ = KINDS[kind]
    frames = _frames(3, 16, 32, vmax, seed=3, dtype=dtype)
    p = write_cine(tmp_path / "x.cine", frames, **kw)
    ref = pims.Cine(str(p))
    with open_source(p) as src:
        for i, fr in src.iter_frames():
            np.testing.assert_array_equal(fr, np.asarray(ref.get_frame(i)))
            np.testing.assert_array_equal(fr, frames[i])
    ref.close()


@pytest.mark.parametrize(
    "kw,vmax,packed",
    [
        (dict(bits=16, real_bpp=12, bi_bit_count=12), 4095, 0),
        (dict(bits=16, real_bpp=14, bi_bit_count=14), 16383, 0),
        (dict(packed=10, bi_compression=0, bi_bit_count=10), 1023, 10),  # packed, told by size
        (dict(packed=12, bi_compression=0, bi_bit_count=16), 4095, 12),
    ],
)
def test_container_inferred_from_image_size(tmp_path, kw, vmax, packed):
    frames = _frames(3, 8, 12, vmax, seed=9)
    p = write_cine(tmp_path / "b.cine", frames, **kw)
    with open_source(p) as src:
        assert src.meta["packed_bits"] == packed and src.dtype == np.uint16
        for i, fr in src.iter_frames():
            np.testing.assert_array_equal(fr, frames[i])


def test_timestamps_from_time_block_not_nominal_rate(tmp_path):
    n, first = 12, -5
    rng = np.random.default_rng(1)
    trigger = 1.6e9 + 0.25
    # true rate 9000/s with jitter; header says 90000 (decimation)
    times = (first + np.arange(n)) / 9000.0 + rng.uniform(-2e-6, 2e-6, n)
    p = write_cine(
        tmp_path / "t.cine",
        _frames(n, 8, 8, 4095),
        first_image_no=first,
        frame_rate=90000,
        times=times,
        trigger_time=trigger,
    )
    with open_source(p) as src:
        t = src.timestamps()
        # exact up to the writer's rounding to 32.32 fixed point (2**-32 s = 2.3e-10 s)
        np.testing.assert_allclose(t, times, rtol=0, atol=2.4e-10)
        assert src.first_frame_number == -5
        np.testing.assert_array_equal(src.frame_numbers(), np.arange(-5, 7))
        assert abs(t[5]) < 3e-6  # frame number 0 is at the trigger (jitter <= 2 us)
        assert src.fps_nominal == 90000.0
        assert src.fps_measured == pytest.approx(9000.0, rel=1e-2)  # jitter 4 us of 111 us
        np.testing.assert_allclose(src.exposures(), 1e-4, atol=2.5e-10)  # 0.32: 2**-32 s


def test_unset_trigger_time_extrapolates_frame_zero(tmp_path):
    p = write_cine(
        tmp_path / "z.cine",
        _frames(6, 8, 8, 255, dtype=np.uint8),
        bits=8,
        first_image_no=-3,
        frame_rate=1000,
        times=np.arange(-3, 3) / 800.0,
        trigger_time=1.6e9,
    )
    data = bytearray(p.read_bytes())
    data[36:44] = bytes(8)  # TriggerTime = 0 (unset)
    p.write_bytes(bytes(data))
    with open_source(p) as src:
        np.testing.assert_allclose(src.timestamps(), np.arange(-3, 3) / 800.0, atol=1e-9)
        assert "extrapolated" in src.meta["t_zero"]


def test_old_time_block_1001(tmp_path):
    p = write_cine(
        tmp_path / "o.cine",
        _frames(4, 8, 8, 255, dtype=np.uint8),
        bits=8,
        time_tag=1001,
        times=np.arange(4) / 500.0,
        frame_rate=1000,
    )
    with open_source(p) as src:
        assert src.meta["timestamps_from"] == 1001
        np.testing.assert_allclose(src.timestamps(), np.arange(4) / 500.0, atol=2.4e-10)
        assert src.fps_measured == pytest.approx(500.0, rel=1e-6)


def test_no_time_block_uses_nominal_rate(tmp_path):
    p = write_cine(
        tmp_path / "n.cine",
        _frames(5, 8, 8, 255, dtype=np.uint8),
        bits=8,
        time_tag=None,
        exposure=None,
        first_image_no=-2,
        frame_rate=2000,
    )
    with open_source(p) as src:
        np.testing.assert_allclose(src.timestamps(), np.arange(-2, 3) / 2000.0)
        assert src.fps_measured == pytest.approx(2000.0)


def test_legacy_short_setup_and_annotation(tmp_path):
    frames = _frames(3, 10, 12, 65535)
    # setup of 700 bytes: no 32-bit FrameRate, no RealBPP; 24 bytes of per-image annotation
    p = write_cine(
        tmp_path / "l.cine",
        frames,
        bits=16,
        setup_length=700,
        frame_rate=4000,
        annotation=b"A" * 24,
        time_tag=None,
        exposure=None,
    )
    with open_source(p) as src:
        assert src.fps_nominal == 4000.0 and src.bit_depth == 16
        assert src.meta["annotation_size"] == 32
        for i, fr in src.iter_frames():
            np.testing.assert_array_equal(fr, frames[i])


def test_frames_slice_and_roi(tmp_path):
    frames = _frames(10, 20, 30, 4095, seed=5)
    p = write_cine(tmp_path / "s.cine", frames, real_bpp=12)
    with open_source(p) as src:
        got = list(src.iter_frames(1, 9, 3))
        assert [i for i, _ in got] == [1, 4, 7]
        for i, fr in got:
            np.testing.assert_array_equal(fr, frames[i])
        for i, fr in src.iter_frames(-2, None, 1, roi=(5, 3, 10, 7)):
            np.testing.assert_array_equal(fr, frames[i, 3:10, 5:15])
        assert [i for i, _ in src.iter_frames(8, 100)] == [8, 9]


# -- bad input ----------------------------------------------------------------------------
def _good(tmp_path, **kw):
    return write_cine(tmp_path / "g.cine", _frames(4, 8, 8, 255, dtype=np.uint8), bits=8, **kw)


def _expect_error(path, *words):
    with pytest.raises(DataError) as ei:
        open_source(path)
    msg = ei.value.format()
    assert str(path) in msg
    for w in words:
        assert w in msg, msg


def test_truncated_cine_is_data_error(tmp_path):
    p = _good(tmp_path)
    data = p.read_bytes()
    p.write_bytes(data[:-10])
    _expect_error(p, "truncated", "image 3")
    p.write_bytes(data[:30])
    _expect_error(p)


def test_corrupt_cine_is_data_error(tmp_path):
    p = _good(tmp_path)
    data = bytearray(p.read_bytes())
    bad = tmp_path / "magic.cine"
    bad.write_bytes(b"XX" + bytes(data[2:]))
    _expect_error(bad, "not a Phantom .cine")
    data[32:36] = (10**8).to_bytes(4, "little")  # OffImageOffsets beyond the end
    bad.write_bytes(bytes(data))
    _expect_error(bad, "OffImageOffsets")
    empty = tmp_path / "empty.cine"
    empty.write_bytes(b"")
    _expect_error(empty, "not a Phantom .cine")


@pytest.mark.parametrize("phase", [0, 1])
@pytest.mark.parametrize("height", [6, 7])
def test_colour_raw_cine_decoded_to_grey(tmp_path, phase, height):
    """A raw Bayer mosaic (CFA != 0) comes out as grey (R + 2G + B) / 4 at every pixel,
    borders included, whatever the pattern's phase and the row count's parity."""
    R, G, B = 2000, 1000, 400
    tile = np.array([[G, B], [R, G]]) if phase == 0 else np.array([[R, G], [G, B]])
    mosaic = np.tile(tile, (4, 5))[:height, :10].astype(np.uint16)
    p = write_cine(
        tmp_path / "c.cine", np.stack([mosaic] * 2), bits=16, real_bpp=12, cfa=3, compression=2
    )
    with open_source(p) as src:
        assert src.meta["colour_converted_to_grey"] and src.meta["cfa"] == 3
        for _, fr in src.iter_frames():
            assert fr.shape == (height, 10) and fr.dtype == np.uint16
            np.testing.assert_array_equal(fr, (R + 2 * G + B) // 4)


def test_jpeg_cine_refused(tmp_path):
    _expect_error(_good(tmp_path, compression=1), "JPEG")
