"""Multi-page TIFF stacks (tifffile), lazy.

- Uncompressed contiguous stacks (what tifffile, ImageJ and most camera software write)
  are memory-mapped: a frame (or only its ``roi`` rows) is read on access.
- Anything else (compressed, scattered pages) is read page by page
  (``TiffFile.asarray(key=i)``): only the pages asked for are decoded.
- 8/16-bit grey as stored; RGB(A) pages are converted to grey (luma, ``RGB2GRAY``).
- Frame rate from ImageJ metadata (``finterval`` or ``fps``) when present, else unknown.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from valvectl.errors import DataError
from valvectl.video.sources.base import FrameSource, register_reader


def _rgb_to_grey(a: np.ndarray) -> np.ndarray:
    import cv2

    code = cv2.COLOR_RGBA2GRAY if a.shape[-1] == 4 else cv2.COLOR_RGB2GRAY
    return cv2.cvtColor(np.ascontiguousarray(a), code)


class TiffSource(FrameSource):
    """Frames of a (multi-page) TIFF file: one frame per page of the first series."""

    #: the open file (None once closed, or when opening it failed: ``__del__`` still runs)
    _tif = None
    #: memory map of the pixel data (plain grey stacks), else None
    _mm = None

    def __init__(self, path: str | os.PathLike):
        import tifffile

        p = Path(path)
        log = logging.getLogger("tifffile")  # its warnings on damaged files: ours instead
        level = log.level
        log.setLevel(logging.CRITICAL)
        try:
            self._tif = tifffile.TiffFile(p)
        except Exception as exc:  # noqa: BLE001 - tifffile raises many types on bad files
            raise DataError(
                f"not a readable TIFF file ({exc.__class__.__name__}: {exc})", path=p
            ) from None
        finally:
            log.setLevel(level)
        try:
            self._check_sample_type(p)  # first: an unsupported type is not "damage"
            self._check_complete(p)
            self._setup(p)
        except DataError:
            self.close()
            raise
        except Exception as exc:  # noqa: BLE001
            self.close()
            raise DataError(f"unreadable TIFF ({exc.__class__.__name__}: {exc})", path=p) from None

    def _check_sample_type(self, p: Path) -> None:
        """Refuse float/signed samples by name (tifffile may describe such a stack
        with fewer pages than its metadata declares, which read as truncation)."""
        try:
            dtype = np.dtype(self._tif.pages[0].dtype)
        except (IndexError, TypeError, ValueError, AttributeError):
            return
        if dtype.kind != "u" or dtype.itemsize not in (1, 2):
            raise DataError(
                f"unsupported TIFF sample type {dtype} (expected 8- or 16-bit "
                "unsigned grey; convert e.g. with numpy/tifffile to uint16)",
                path=p,
            )

    def _check_complete(self, p: Path) -> None:
        """A stack that declares more frames (tifffile's shape metadata, ImageJ's
        ``images``) than it has readable pages is truncated or damaged: refuse it rather
        than silently analysing the first page(s)."""
        tif = self._tif
        log = logging.getLogger("tifffile")
        level = log.level
        log.setLevel(logging.CRITICAL)
        try:
            n_pages = len(tif.pages)
            declared = None
            shaped = tif.shaped_metadata if tif.is_shaped else None
            if shaped and isinstance(shaped[0], dict) and shaped[0].get("shape"):
                shape = [int(v) for v in shaped[0]["shape"]]
                colour = len(shape) >= 3 and shape[-1] in (3, 4)
                lead = shape[:-3] if colour else shape[:-2]
                declared = int(np.prod(lead)) if lead else 1
            elif tif.imagej_metadata and tif.imagej_metadata.get("images"):
                declared = int(tif.imagej_metadata["images"])
        except (TypeError, ValueError, KeyError, IndexError):
            return
        finally:
            log.setLevel(level)
        if declared is not None and n_pages < declared:
            raise DataError(
                f"truncated or damaged TIFF: {declared} frames declared, only "
                f"{n_pages} readable page(s)",
                path=p,
            )

    def _setup(self, p: Path) -> None:
        tif = self._tif
        if not tif.series:
            raise DataError("the TIFF file holds no images", path=p)
        s = tif.series[0]
        axes, shape = s.axes, tuple(s.shape)
        dtype = np.dtype(s.dtype)
        if dtype.kind != "u" or dtype.itemsize not in (1, 2):
            raise DataError(
                f"unsupported TIFF sample type {dtype} (expected 8- or 16-bit unsigned grey)",
                path=p,
            )
        if axes.endswith("S") and shape[-1] in (3, 4):
            self._colour, h, w = "last", shape[-3], shape[-2]
            lead = shape[:-3]
        elif len(axes) >= 3 and axes[-3] == "S" and shape[-3] in (3, 4):
            self._colour, h, w = "planar", shape[-2], shape[-1]
            lead = shape[:-3]
        elif len(shape) >= 2:
            self._colour, h, w = None, shape[-2], shape[-1]
            lead = shape[:-2]
        else:
            raise DataError(f"unsupported TIFF layout (axes {axes}, shape {shape})", path=p)
        n = int(np.prod(lead)) if lead else 1
        self._mm = None
        if self._colour is None:
            try:
                off = s.dataoffset
            except Exception:  # noqa: BLE001 - property may fail on odd files
                off = None
            if off is not None:
                import tifffile

                self._mm = tifffile.memmap(p, series=0, mode="r").reshape(n, h, w)
        bits = dtype.itemsize * 8
        page0 = tif.pages.first if hasattr(tif.pages, "first") else tif.pages[0]
        try:
            bps = int(page0.bitspersample)
            if 1 <= bps <= bits:
                bits = bps
        except (AttributeError, TypeError, ValueError):
            pass
        fps = float("nan")
        ij = tif.imagej_metadata or {}
        try:
            if ij.get("finterval"):
                fps = 1.0 / float(ij["finterval"])
            elif ij.get("fps"):
                fps = float(ij["fps"])
        except (TypeError, ValueError, ZeroDivisionError):
            pass
        self._native = dtype.newbyteorder("=")
        super().__init__(
            path=str(p),
            format="tiff",
            width=int(w),
            height=int(h),
            bit_depth=int(bits),
            dtype=self._native,
            fps_nominal=fps,
            first_frame_number=0,
            _n_frames=n,
        )
        self.meta = {
            "axes": axes,
            "shape": list(shape),
            "access": "memory map" if self._mm is not None else "per page",
            "colour_converted_to_grey": self._colour is not None,
        }

    def _page(self, i: int) -> np.ndarray:
        if self._mm is not None:
            return self._mm[i]
        a = self._tif.asarray(key=i, series=0)
        if self._colour == "planar":
            a = np.moveaxis(a, 0, -1)
        if self._colour is not None:
            a = _rgb_to_grey(a)
        if a.shape != (self.height, self.width):
            raise DataError(
                f"TIFF page {i} has shape {a.shape}, expected {(self.height, self.width)}",
                path=self.path,
            )
        return a

    def _iter(self, start: int, stop: int | None, step: int) -> Iterator[tuple[int, np.ndarray]]:
        n = self.n_frames
        stop = n if stop is None else min(stop, n)
        for i in range(start, stop, step):
            yield i, np.array(self._page(i), dtype=self._native, order="C")

    def _iter_roi(self, start, stop, step, roi):
        if self._mm is None:
            yield from super()._iter_roi(start, stop, step, roi)
            return
        x, y, w, h = roi
        n = self.n_frames
        stop = n if stop is None else min(stop, n)
        for i in range(start, stop, step):
            yield i, np.array(self._mm[i, y : y + h, x : x + w], dtype=self._native, order="C")

    def read(self, position: int) -> np.ndarray:
        n = self.n_frames
        i = position + n if position < 0 else position
        if not 0 <= i < n:
            raise IndexError(f"frame position {position} out of range (0..{n - 1})")
        return np.array(self._page(i), dtype=self._native, order="C")

    def close(self) -> None:
        self._mm = None
        if self._tif is not None:
            self._tif.close()
            self._tif = None

    def __del__(self):
        # tifffile keeps a file handle open: close it even when a caller forgets close()
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from a finaliser
            pass


register_reader((".tif", ".tiff"), TiffSource)
