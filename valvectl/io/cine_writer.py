"""A small Phantom ``.cine`` writer (test fixtures, the decoding benchmark), written from
the public format description (not from our reader): CINEFILEHEADER, BITMAPINFOHEADER, SETUP (by
byte offset), tagged blocks (1002 time-only / 1001 old time block, 1003 exposure), the image
offsets table and per-image annotations, with plain 8/16-bit or packed 10/12-bit pixels.

``frames`` are given top-down (as the camera saw them); the writer stores them bottom-up
when ``bottom_up`` (positive biHeight) for plain formats, and top-down for packed ones.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

SETUP_LENGTH = 5692  # a PCC 649 setup (the legacy real file has this length)


def pack_10bit(values: np.ndarray) -> bytes:
    v = np.asarray(values, dtype=np.uint16).reshape(-1, 4).astype(np.uint64)
    word = (v[:, 0] << 30) | (v[:, 1] << 20) | (v[:, 2] << 10) | v[:, 3]  # 40 bits
    out = np.empty((v.shape[0], 5), dtype=np.uint8)
    for k in range(5):
        out[:, k] = (word >> np.uint64(8 * (4 - k))) & np.uint64(0xFF)
    return out.tobytes()


def pack_12bit(values: np.ndarray) -> bytes:
    v = np.asarray(values, dtype=np.uint16).reshape(-1, 2).astype(np.uint32)
    word = (v[:, 0] << 12) | v[:, 1]  # 24 bits, first pixel in the high bits
    out = np.empty((v.shape[0], 3), dtype=np.uint8)
    for k in range(3):
        out[:, k] = (word >> (8 * (2 - k))) & 0xFF
    return out.tobytes()


def time64(seconds: float) -> int:
    """32.32 fixed point: high word seconds, low word fractions of 2**-32 s."""
    return int(round(seconds * 2**32))


def write_cine(
    path: str | Path,
    frames: np.ndarray,
    *,
    bits: int = 16,
    real_bpp: int | None = None,
    packed: int = 0,
    bottom_up: bool = True,
    first_image_no: int = 0,
    frame_rate: int = 1000,
    times: np.ndarray | None = None,
    trigger_time: float = 1.6e9,
    time_tag: int | None = 1002,
    exposure: float | None = 1e-4,
    annotation: bytes = b"",
    setup_length: int = SETUP_LENGTH,
    cfa: int = 0,
    compression: int = 0,
    bi_compression: int | None = None,
    bi_bit_count: int | None = None,
) -> Path:
    """Write a grey ``.cine``.

    frames : (n, h, w) uint8/uint16, rows top-down.
    bits : container bits (8 or 16); ``packed`` = 10 or 12 stores packed pixels instead.
    times : per-frame times (s) relative to ``trigger_time`` (s since 1970), stored exactly
        as ``TIME64(trigger) + round(t * 2**32)``; default ``frame_number / frame_rate``.
        ``time_tag`` None writes no time block.
    """
    frames = np.asarray(frames)
    n, h, w = frames.shape
    if times is None:
        times = (first_image_no + np.arange(n)) / frame_rate
    if packed:
        bi_comp = {10: 256, 12: 1024}[packed] if bi_compression is None else bi_compression
        bit_count = 16
        image_size = w * h * packed // 8
    else:
        bi_comp = 0 if bi_compression is None else bi_compression
        bit_count = bits
        image_size = w * h * bits // 8

    if bi_bit_count is not None:  # some writers put the significant bits here
        bit_count = bi_bit_count
    setup = bytearray(setup_length)
    struct.pack_into("<H", setup, 0, min(frame_rate, 65535))  # FrameRate16
    setup[140:142] = b"ST"
    struct.pack_into("<H", setup, 142, setup_length)  # Length
    if setup_length >= 772:
        struct.pack_into("<I", setup, 768, frame_rate)  # FrameRate
    if setup_length >= 804:
        struct.pack_into("<I", setup, 800, 649)  # SoftwareVersion
    if setup_length >= 812:
        struct.pack_into("<I", setup, 808, cfa)  # CFA
    if setup_length >= 900:
        struct.pack_into("<I", setup, 896, real_bpp or (packed or bits))  # RealBPP

    blocks = []  # (type, payload); the Reserved word is 1 while more blocks follow
    if time_tag is not None:
        t64 = [time64(trigger_time) + int(round(t * 2**32)) for t in times]
        blocks.append((time_tag, np.array(t64, dtype="<u8").tobytes()))
    if exposure is not None:
        blocks.append((1003, np.full(n, int(exposure * 2**32), dtype="<u4").tobytes()))
    tags = b"".join(
        struct.pack("<IHH", 8 + len(data), typ, int(k < len(blocks) - 1)) + data
        for k, (typ, data) in enumerate(blocks)
    )

    off_bih = 44
    off_setup = off_bih + 40
    off_offsets = off_setup + setup_length + len(tags)
    ann_size = 8 + len(annotation)
    first_image = off_offsets + 8 * n
    per_image = ann_size + image_size
    offsets = first_image + per_image * np.arange(n, dtype=np.int64)

    header = struct.pack(
        "<2sHHHiIiIIIIQ",
        b"CI",
        44,
        compression,
        1,
        first_image_no,
        n,
        first_image_no,
        n,
        off_bih,
        off_setup,
        off_offsets,
        time64(trigger_time),
    )
    bih = struct.pack(
        "<IiiHHIIiiII", 40, w, h if bottom_up else -h, 1, bit_count, bi_comp, image_size, 0, 0, 0, 0
    )
    body = bytearray()
    for fr in frames:
        if packed:
            data = (pack_10bit if packed == 10 else pack_12bit)(fr.ravel())
        else:
            rows = fr[::-1] if bottom_up else fr
            data = rows.astype("<u2" if bits == 16 else np.uint8).tobytes()
        body += struct.pack("<I", ann_size) + annotation + struct.pack("<I", image_size) + data
    path = Path(path)
    path.write_bytes(
        header + bih + bytes(setup) + tags + offsets.astype("<i8").tobytes() + bytes(body)
    )
    return path
