"""Phantom ``.cine`` reader (Vision Research), our own, memory-mapped.

Layout (all little-endian; offsets from the public "The CINE File Format" description):

- ``CINEFILEHEADER`` (44 bytes at 0): ``Type`` = ``b"CI"``, ``Compression`` (0 grey or
  interpolated colour, 1 JPEG, 2 uninterpolated raw), ``FirstImageNo`` (int32, negative
  for pre-trigger frames), ``ImageCount``, ``OffImageHeader``, ``OffSetup``,
  ``OffImageOffsets`` and ``TriggerTime`` (TIME64).
- ``BITMAPINFOHEADER`` (40 bytes at ``OffImageHeader``): ``biWidth``, ``biHeight``
  (> 0: rows stored bottom-up, < 0: top-down), ``biBitCount`` (8, 16; 24/48 colour),
  ``biCompression`` (0 plain, 256 = packed 10 bit, 1024 = packed 12 bit).
- ``SETUP`` at ``OffSetup``: fields read by byte offset and only when inside
  ``SETUP.Length`` (legacy files have shorter setups): ``FrameRate16`` @0, mark ``"ST"``
  @140, ``Length`` @142, ``bFlipV`` @760, ``FrameRate`` @768, ``CFA`` @808,
  ``RealBPP`` @896.
- Tagged information blocks from ``OffSetup + Length`` up to ``OffImageOffsets``:
  ``uint32 BlockSize, uint16 Type, uint16 Reserved``, data. Type 1002: one TIME64 per
  saved image; 1001 (old): the same for saved or for all recorded images; 1003: exposure,
  uint32 0.32 fixed point seconds.
- ``OffImageOffsets``: ``ImageCount`` int64 file offsets; at each, the annotation
  ``uint32 AnnotationSize``, ``AnnotationSize - 8`` bytes, ``uint32 ImageSize``, then
  ``ImageSize`` bytes of pixels at ``offset + AnnotationSize``.

TIME64 is 32.32 fixed point: ``uint32 fractions`` (of 2**-32 s) then ``uint32 seconds``
since 1970, i.e. one little-endian uint64 whose high word is the seconds. Times are
subtracted in integers before conversion, so per-frame differences keep the full 2**-32 s
resolution (float64 of absolute epoch times would keep only ~0.2 us).

Packed pixels (Phantom P10 / P12L) are big-endian bit streams: 4 pixels in 5 bytes or
2 pixels in 3 bytes, most significant bits first, and are stored top-down (as the
reference readers pims, pycine and FFmpeg treat them); plain 8/16-bit images follow
``biHeight`` (positive = bottom-up, flipped here to top-down).
"""

from __future__ import annotations

import mmap
import os
import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from valvectl.errors import DataError
from valvectl.video.sources.base import FrameSource, register_reader

HEADER_SIZE = 44
BITMAPINFO_SIZE = 40
BI_RGB = 0
BI_PACKED_10 = 256
BI_PACKED_12 = 1024
_GREY_BITS = (8, 10, 12, 14, 16)  # biBitCount of grey images (container or real bits)
TAG_TIME_TOTAL = 1001
TAG_TIME_ONLY = 1002
TAG_EXPOSURE = 1003

# SETUP: name -> (byte offset, struct format)
SETUP_FIELDS = {
    "FrameRate16": (0, "<H"),
    "Mark": (140, "<2s"),
    "Length": (142, "<H"),
    "bFlipH": (756, "<i"),
    "bFlipV": (760, "<i"),
    "FrameRate": (768, "<I"),
    "bEnableColor": (788, "<i"),
    "SoftwareVersion": (800, "<I"),
    "CFA": (808, "<I"),
    "RealBPP": (896, "<I"),
}


#: image offsets validated this many at a time (bounded temporaries)
_OFFSET_CHUNK = 1 << 20


def _engine(engine: str, bits: int):
    """The numba twin (``engine="numba"``, or ``"auto"`` when numba imports), else None."""
    if engine == "numpy":
        return None
    try:
        from valvectl.video.sources import _unpack_nb
    except ImportError:
        if engine == "numba":
            raise
        return None
    return _unpack_nb.unpack_10bit if bits == 10 else _unpack_nb.unpack_12bit


def unpack_10bit(buf: np.ndarray, engine: str = "auto") -> np.ndarray:
    """Phantom packed 10-bit (4 pixels in 5 bytes, big-endian bits) -> uint16, flat.

    ``engine``: ``"numpy"``, ``"numba"`` (compiled twin, same result) or ``"auto"``.
    """
    fn = _engine(engine, 10)
    if fn is not None:
        return fn(np.ascontiguousarray(buf))
    b = buf.reshape(-1, 5).astype(np.uint16)
    out = np.empty((b.shape[0], 4), dtype=np.uint16)
    out[:, 0] = (b[:, 0] << 2) | (b[:, 1] >> 6)
    out[:, 1] = ((b[:, 1] & 0x3F) << 4) | (b[:, 2] >> 4)
    out[:, 2] = ((b[:, 2] & 0x0F) << 6) | (b[:, 3] >> 2)
    out[:, 3] = ((b[:, 3] & 0x03) << 8) | b[:, 4]
    return out.reshape(-1)


def unpack_12bit(buf: np.ndarray, engine: str = "auto") -> np.ndarray:
    """Phantom packed 12-bit (2 pixels in 3 bytes, big-endian bits) -> uint16, flat.

    ``engine``: ``"numpy"``, ``"numba"`` (compiled twin, same result) or ``"auto"``.
    """
    fn = _engine(engine, 12)
    if fn is not None:
        return fn(np.ascontiguousarray(buf))
    b = buf.reshape(-1, 3).astype(np.uint16)
    out = np.empty((b.shape[0], 2), dtype=np.uint16)
    out[:, 0] = (b[:, 0] << 4) | (b[:, 1] >> 4)
    out[:, 1] = ((b[:, 1] & 0x0F) << 8) | b[:, 2]
    return out.reshape(-1)


class CineSource(FrameSource):
    """Frames of a Phantom ``.cine`` file (grey; 8/16-bit, packed 10/12-bit).

    Random access by the image offsets table (``read``, ``--frames A:B:STEP`` reads only
    the frames asked for); with ``roi`` only the rows of the region are touched for
    plain (unpacked) images. Extra metadata in :attr:`meta`.
    """

    def __init__(self, path: str | os.PathLike):
        p = Path(path)
        self._mm = None
        try:
            # the map keeps its own descriptor: no open file object to leak if a caller
            # forgets close()
            with open(p, "rb") as fh:
                size = os.fstat(fh.fileno()).st_size
                if size < HEADER_SIZE:
                    raise DataError(f"not a Phantom .cine file (only {size} bytes)", path=p)
                self._mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
            self._buf = np.frombuffer(self._mm, dtype=np.uint8)
            self._parse(p, size)
        except DataError:
            self.close()
            raise
        except (OSError, ValueError, struct.error) as exc:
            self.close()
            raise DataError(
                f"unreadable .cine file ({exc.__class__.__name__}: {exc})", path=p
            ) from None

    # -- header parsing -------------------------------------------------------------
    def _u(self, fmt: str, off: int):
        return struct.unpack_from(fmt, self._mm, off)

    def _parse(self, p: Path, size: int) -> None:
        (
            typ,
            header_size,
            compression,
            version,
            first_movie,
            total_count,
            first_no,
            count,
            off_bih,
            off_setup,
            off_offsets,
            trigger,
        ) = self._u("<2sHHHiIiIIIIQ", 0)
        if typ != b"CI":
            raise DataError(
                f"not a Phantom .cine file (starts with {typ!r}, expected b'CI')", path=p
            )
        for name, off, need in (
            ("OffImageHeader", off_bih, BITMAPINFO_SIZE),
            ("OffSetup", off_setup, 144),
            ("OffImageOffsets", off_offsets, 8 * count),
        ):
            if off < HEADER_SIZE or off + need > size:
                raise DataError(
                    f"corrupt .cine header: {name} = {off} outside the file "
                    f"({size} bytes; truncated?)",
                    path=p,
                )
        if count == 0:
            raise DataError("the .cine file holds no images (ImageCount = 0)", path=p)

        (bi_size, width, height, planes, bit_count, bi_comp, bi_image_size) = self._u(
            "<IiiHHII", off_bih
        )
        if width <= 0 or height == 0 or width > 1 << 16 or abs(height) > 1 << 16:
            raise DataError(f"corrupt .cine image header: {width}x{height} pixels", path=p)

        setup = self._read_setup(off_setup, size)
        cfa = int(setup.get("CFA", 0))
        if compression == 1:
            raise DataError(
                "JPEG-compressed .cine (Compression = 1) is not supported; "
                "save the cine uncompressed from PCC",
                path=p,
            )
        if bit_count in (24, 48):
            kind = "rgb"  # interpolated colour: converted to grey on decode
        elif cfa & 0xFF and (bit_count in _GREY_BITS or bi_comp in (BI_PACKED_10, BI_PACKED_12)):
            # low byte: the sensor's colour filter pattern (0 = grey sensor); a raw Bayer
            # mosaic, converted to grey on decode (see _finish)
            kind = "cfa"
        elif bit_count in _GREY_BITS or bi_comp in (BI_PACKED_10, BI_PACKED_12):
            kind = "grey"
        else:
            raise DataError(
                f"unsupported .cine pixel format (biBitCount = {bit_count}, "
                f"biCompression = {bi_comp})",
                path=p,
            )

        # every image needs >= 8 bytes of annotation and >= 1 byte per pixel: a header
        # declaring more images than the file can hold is refused before anything is
        # allocated (a sparse 8 KB file "holding" 1e9 images)
        min_image = 8 + width * abs(height)
        if count * min_image > size - HEADER_SIZE:
            raise DataError(
                f"corrupt .cine header: ImageCount = {count:,} images of "
                f"{width}x{abs(height)} pixels need at least "
                f"{count * min_image:,} bytes, the file has {size:,}",
                path=p,
            )
        self._offsets = np.frombuffer(self._mm, dtype="<i8", count=count, offset=off_offsets)
        self._data_off = np.empty(count, dtype=np.int64)
        image_size = None
        for k0 in range(0, count, _OFFSET_CHUNK):  # bounded temporaries per chunk
            offs = self._offsets[k0 : k0 + _OFFSET_CHUNK].astype(np.int64)
            bad = (offs < HEADER_SIZE) | (offs + 8 > size)
            if np.any(bad):
                k = int(np.argmax(bad))
                raise DataError(
                    f"corrupt or truncated .cine: image {k0 + k} offset "
                    f"{int(offs[k])} is outside the file ({size} bytes)",
                    path=p,
                )
            idx4 = offs[:, None] + np.arange(4)
            ann = self._buf[idx4].copy().view("<u4").ravel().astype(np.int64)
            bad = (ann < 8) | (offs + ann > size)
            if np.any(bad):
                k = int(np.argmax(bad))
                raise DataError(
                    f"corrupt or truncated .cine: image {k0 + k} has annotation size {int(ann[k])}",
                    path=p,
                )
            isz = self._buf[(offs + ann - 4)[:, None] + np.arange(4)].copy().view("<u4")
            isz = isz.ravel().astype(np.int64)
            ends = offs + ann + isz
            if np.any(ends > size):
                k = int(np.argmax(ends > size))
                raise DataError(
                    f"truncated .cine: image {k0 + k} (of {count}) ends at byte "
                    f"{int(ends[k])}, beyond the end of the file ({size} bytes)",
                    path=p,
                )
            self._data_off[k0 : k0 + offs.size] = offs + ann
            if image_size is None:
                image_size = int(isz[0])
            if np.any(isz != image_size):
                raise DataError(
                    "corrupt .cine: images have different sizes "
                    f"({min(int(isz.min()), image_size)}.."
                    f"{max(int(isz.max()), image_size)} bytes)",
                    path=p,
                )

        h = abs(height)
        npix = width * h
        # container: from biCompression, else (as PCC and pims do) from the image size
        if kind == "rgb":
            packed, container = 0, 8 if bit_count == 24 else 16
        elif bi_comp == BI_PACKED_10 or (
            bi_comp == BI_RGB and image_size * 8 == npix * 10 and bit_count != 8
        ):
            packed, container = 10, 16
        elif bi_comp == BI_PACKED_12 or (
            bi_comp == BI_RGB and image_size * 8 == npix * 12 and bit_count != 8
        ):
            packed, container = 12, 16
        elif bi_comp == BI_RGB and bit_count in (8, 16):
            packed, container = 0, bit_count
        elif bi_comp == BI_RGB and image_size >= npix:
            # biBitCount names the significant bits (10, 12, 14): the container follows
            # from the image size
            packed, container = 0, 16 if image_size >= 2 * npix else 8
        else:
            raise DataError(f"unsupported .cine biCompression = {bi_comp}", path=p)
        channels = 3 if kind == "rgb" else 1
        if packed:
            if (npix * packed) % 8 or image_size < npix * packed // 8:
                raise DataError(
                    f"corrupt .cine: packed {packed}-bit image of {width}x{h} "
                    f"needs {npix * packed // 8} bytes, ImageSize = {image_size}",
                    path=p,
                )
            stride = width * packed // 8
        else:
            row = width * channels * container // 8
            stride = image_size // h if image_size % h == 0 else row
            if stride < row or image_size < stride * h:
                raise DataError(
                    f"corrupt .cine: {width}x{h} {container}-bit image needs "
                    f"{row * h} bytes, ImageSize = {image_size}",
                    path=p,
                )
        self._packed = packed
        self._container = container
        self._channels = channels
        self._stride = stride
        self._bottom_up = height > 0 and not packed
        self._kind = kind

        real_bpp = setup.get("RealBPP")
        if packed:
            bit_depth = packed
        elif real_bpp and 1 <= real_bpp <= container:
            bit_depth = int(real_bpp)
        else:
            bit_depth = container
        fps = setup.get("FrameRate") or setup.get("FrameRate16") or float("nan")

        self._trigger = int(trigger)
        self._first_movie = first_movie
        self._total_count = total_count
        tags = self._read_tags(
            off_setup + setup.get("Length", 0), off_offsets, count, first_no - first_movie
        )
        self._time64 = tags.get("time")
        self.has_timestamps = self._time64 is not None
        self._exposure = tags.get("exposure")
        super().__init__(
            path=str(p),
            format="cine",
            width=int(width),
            height=int(h),
            bit_depth=int(bit_depth),
            dtype=np.dtype(np.uint8 if container == 8 else np.uint16),
            fps_nominal=float(fps),
            first_frame_number=int(first_no),
            _n_frames=int(count),
        )
        self.meta = {
            "header_version": int(version),
            "compression": int(compression),
            "bi_bit_count": int(bit_count),
            "bi_compression": int(bi_comp),
            "bi_height": int(height),
            "packed_bits": int(packed),
            "rows_bottom_up": bool(self._bottom_up),
            "cfa": cfa,
            "colour_converted_to_grey": kind in ("rgb", "cfa"),
            "setup_length": int(setup.get("Length", 0)),
            "software_version": setup.get("SoftwareVersion"),
            "flip_v": setup.get("bFlipV"),
            "flip_h": setup.get("bFlipH"),
            "total_image_count": int(total_count),
            "first_movie_image": int(first_movie),
            "timestamps_from": tags.get("time_tag"),
            "annotation_size": int(ann[0]),
        }
        if tags.get("warning"):
            self.meta["tag_warning"] = tags["warning"]

    def _read_setup(self, off: int, size: int) -> dict:
        (mark,) = self._u("<2s", off + 140)
        if mark == b"ST":
            (length,) = self._u("<H", off + 142)
        else:  # very old setup without the mark: only the 16-bit fields are trusted
            length = 140
        length = min(length, size - off)
        out = {"Length": int(length) if mark == b"ST" else 0}
        for name, (o, fmt) in SETUP_FIELDS.items():
            if name in ("Mark", "Length"):
                continue
            if o + struct.calcsize(fmt) <= length:
                (out[name],) = self._u(fmt, off + o)
        return out

    def _read_tags(self, pos: int, end: int, count: int, k0: int) -> dict:
        """Tagged blocks; ``k0`` = index of the first saved image among all recorded."""
        out: dict = {}
        while pos + 8 <= end:
            block_size, typ, _reserved = self._u("<IHH", pos)
            if block_size < 8 or pos + block_size > end:
                out["warning"] = f"tagged block at byte {pos} has bad size {block_size}"
                break
            n_items = (block_size - 8) // 8
            if typ == TAG_TIME_ONLY and n_items >= count:
                out["time"] = np.frombuffer(self._mm, "<u8", count, pos + 8).copy()
                out["time_tag"] = TAG_TIME_ONLY
            elif typ == TAG_TIME_TOTAL and "time" not in out:
                items = np.frombuffer(self._mm, "<u8", n_items, pos + 8)
                if n_items == count:
                    out["time"], out["time_tag"] = items.copy(), TAG_TIME_TOTAL
                elif n_items >= self._total_count and 0 <= k0 and k0 + count <= n_items:
                    out["time"], out["time_tag"] = items[k0 : k0 + count].copy(), TAG_TIME_TOTAL
            elif typ == TAG_EXPOSURE and (block_size - 8) // 4 >= count:
                out["exposure"] = np.frombuffer(self._mm, "<u4", count, pos + 8) / 2.0**32
            pos += block_size
        return out

    # -- metadata -------------------------------------------------------------------
    def timestamps(self) -> np.ndarray:
        """Per-frame times (s) relative to the trigger (header ``TriggerTime``).

        From the tagged time block where the file has one (exact 32.32 fixed-point
        differences), else ``frame_number / FrameRate``.
        """
        if self._time64 is None:
            return super().timestamps()
        t64 = self._time64.astype(np.int64)
        d = (t64 - np.int64(self._trigger)) / 2.0**32
        if self._trigger == 0 or not np.all(np.abs(d) < 1e5):
            # no usable TriggerTime (unset, or a different clock than the frame times):
            # place frame number 0 by the measured interval instead
            rel = (t64 - t64[0]) / 2.0**32
            dt = float(np.median(np.diff(rel))) if rel.size > 1 else 0.0
            if not dt > 0:
                dt = 1.0 / self.fps_nominal if self.fps_nominal > 0 else 1.0
            self.meta["t_zero"] = "frame number 0 extrapolated (no usable TriggerTime)"
            return rel + self.first_frame_number * dt
        return d

    def exposures(self) -> np.ndarray | None:
        """Per-frame exposure (s) from tag 1003, or None."""
        return None if self._exposure is None else np.asarray(self._exposure, dtype=float)

    # -- frames ---------------------------------------------------------------------
    def _raw(self, i: int) -> np.ndarray:
        o = int(self._data_off[i])
        h = self.height
        if self._packed:
            nbytes = self.width * h * self._packed // 8
            buf = self._buf[o : o + nbytes]
            flat = unpack_10bit(buf) if self._packed == 10 else unpack_12bit(buf)
            return flat.reshape(h, self.width)
        rows = self._buf[o : o + self._stride * h].reshape(h, self._stride)
        row = self.width * self._channels * self._container // 8
        rows = rows[:, :row]
        if self._container == 16:
            rows = rows.view("<u2")
        if self._channels == 3:
            rows = rows.reshape(h, self.width, 3)
        if self._bottom_up:
            rows = rows[::-1]
        return rows

    def _finish(self, a: np.ndarray) -> np.ndarray:
        if self._kind == "cfa":
            # raw Bayer mosaic -> grey without knowing the pattern's phase: the separable
            # [1 2 1]/4 x [1 2 1]/4 kernel weighs every 3x3 neighbourhood as
            # (R + 2G + B) / 4 whatever colour sits at its centre; reflect-101 borders keep
            # the 2x2 period, so edges get the same weights
            import cv2

            k = np.array([0.25, 0.5, 0.25])
            return cv2.sepFilter2D(
                np.ascontiguousarray(a), -1, k, k, borderType=cv2.BORDER_REFLECT_101
            )
        if self._channels == 3:  # interpolated colour, stored BGR -> grey (luma)
            import cv2

            return cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_BGR2GRAY)
        return np.array(a, order="C")  # a copy: never a view into the file's memory map

    def _iter(self, start: int, stop: int | None, step: int) -> Iterator[tuple[int, np.ndarray]]:
        n = self.n_frames
        stop = n if stop is None else min(stop, n)
        for i in range(start, stop, step):
            yield i, self._finish(self._raw(i))

    def _iter_roi(self, start, stop, step, roi):
        x, y, w, h = roi
        if self._packed or self._channels == 3 or self._kind == "cfa":
            yield from super()._iter_roi(start, stop, step, roi)
            return
        n = self.n_frames
        stop = n if stop is None else min(stop, n)
        for i in range(start, stop, step):  # memory-mapped view: only the ROI rows are read
            yield i, np.array(self._raw(i)[y : y + h, x : x + w], order="C")

    def read(self, position: int) -> np.ndarray:
        n = self.n_frames
        i = position + n if position < 0 else position
        if not 0 <= i < n:
            raise IndexError(f"frame position {position} out of range (0..{n - 1})")
        return self._finish(self._raw(i))

    def close(self) -> None:
        self._buf = None
        self._offsets = None
        if self._mm is not None:
            try:
                self._mm.close()
            except BufferError:  # frames still reference the map; the GC closes it
                pass
            self._mm = None


register_reader((".cine", ".cin"), CineSource)
