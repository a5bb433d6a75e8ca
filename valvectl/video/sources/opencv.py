"""AVI / MP4 / MKV / MOV through OpenCV (FFmpeg backend).

- Frames are decoded strictly sequentially; the container's frame count and seeking are
  not trusted: ``n_frames`` is counted by ``grab()``-ing through the file once (cached),
  ``--frames A:B:STEP`` skips unwanted frames with ``grab()`` (decodes, no conversion).
- Grey, cheaply: for planar YUV / grey streams the decoder's luma plane is taken directly
  (``CAP_PROP_CONVERT_RGB`` off: no YUV->BGR->grey round trip, ~3x faster). Limited-range
  ("TV", 16..235) luma is mapped to full range with a lookup table so the values equal
  what ``cvtColor(BGR2GRAY)`` of OpenCV's own BGR output gives (within the +-2 levels of
  the chroma rounding in that path). The choice is checked on the first frame against the
  BGR path; when it does not fit (packed RGB codecs, odd formats) the reader falls back
  to BGR decoding and one ``cvtColor`` per frame.
- Motion-JPEG, faster still: the container's packets are taken undecoded
  (``CAP_PROP_FORMAT = -1``) and each is decoded straight to grey by libjpeg
  (``cv2.imdecode(..., IMREAD_GRAYSCALE)``: luma only, no chroma decoding, upsampling or
  colour conversion; ~0.2 ms instead of ~0.3 ms per 320x320 frame here). libjpeg's
  inverse DCT rounds differently from FFmpeg's: values differ from FFmpeg's luma / from
  ``cvtColor(BGR2GRAY)`` by at most 1 level on a few pixels per thousand. Checked on the
  first frame (<= 1 level from the luma path, <= 2 from the BGR path); a packet libjpeg
  cannot decode switches the rest of the stream to FFmpeg decoding.
- Time: ``frame_number / fps`` from the container's rate (no per-frame timestamps).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from valvectl.errors import DataError
from valvectl.video.sources.base import FrameSource, register_reader

_LIMITED_LUT = np.clip(np.round((np.arange(256) - 16) * 255.0 / 219.0), 0, 255).astype(np.uint8)


@contextlib.contextmanager
def _quiet_opencv():
    """Silence OpenCV's own log lines (not Python warnings) while probing."""
    import cv2

    try:
        old = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    except AttributeError:  # pragma: no cover - very old OpenCV
        yield
        return
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(old)


def _grey(frame: np.ndarray) -> np.ndarray:
    import cv2

    if frame.ndim == 2:
        return frame
    if frame.shape[2] == 4:
        return cv2.cvtColor(frame, cv2.COLOR_BGRA2GRAY)
    if frame.shape[2] == 3:
        return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    return np.ascontiguousarray(frame[..., 0])


class OpenCVSource(FrameSource):
    """Frames of a video container decoded by OpenCV, as grey ``uint8`` (or ``uint16``)."""

    def __init__(self, path: str | os.PathLike):
        import cv2

        p = Path(path)
        self._cv2 = cv2
        with _quiet_opencv():
            cap = cv2.VideoCapture(str(p), cv2.CAP_FFMPEG)
            try:
                if not cap.isOpened():
                    raise DataError(
                        "cannot open as a video (OpenCV/FFmpeg could not read "
                        "the container or codec)",
                        path=p,
                    )
                fps = float(cap.get(cv2.CAP_PROP_FPS) or float("nan"))
                container_count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
                ok, bgr = cap.read()
            finally:
                cap.release()
            if not ok or bgr is None:
                raise DataError("the video has no decodable frames", path=p)
            grey_ref = _grey(bgr)
            self._mode, self._lut = "bgr", None
            raw = self._probe_raw(p)
            if raw is not None:
                if raw.dtype == np.uint16 and raw.shape == grey_ref.shape:
                    self._mode = "raw"
                elif raw.dtype == np.uint8 and raw.shape == grey_ref.shape:
                    ref = grey_ref.astype(np.int16)
                    fits = []
                    for lut in (None, _LIMITED_LUT):  # full range, or TV range 16..235
                        err = np.abs((raw if lut is None else lut[raw]).astype(np.int16) - ref)
                        fits.append((float(err.mean()), int(err.max()), lut))
                    mean_err, max_err, lut = min(fits, key=lambda f: f[0])
                    # <= 2 levels: the BGR path's own chroma rounding; the two maps differ
                    # by up to ~20 levels, so the better fit identifies the range
                    if max_err <= 2:
                        self._mode, self._lut = "raw", lut
            first = raw if self._mode == "raw" else grey_ref
            self._decode_mode = self._mode  # FFmpeg decoding: the fallback
            jpg = self._probe_jpeg(p, first)
            if jpg is not None:
                self._mode, first = "jpeg", jpg
        if not np.isfinite(fps) or fps <= 0:
            fps = float("nan")
        h, w = first.shape
        dtype = np.dtype(first.dtype)
        super().__init__(
            path=str(p),
            format=p.suffix.lower().lstrip(".") or "video",
            width=int(w),
            height=int(h),
            bit_depth=dtype.itemsize * 8,
            dtype=dtype,
            fps_nominal=fps,
            first_frame_number=0,
        )
        self.meta = {
            "container_frame_count": container_count,
            "grey_from": {"jpeg": "JPEG luma (libjpeg, packets)", "raw": "luma plane"}.get(
                self._mode, "BGR2GRAY"
            ),
            "luma_range": ("limited->full" if self._lut is not None else "full")
            if self._mode == "raw"
            else None,
        }

    def _probe_raw(self, p: Path) -> np.ndarray | None:
        cv2 = self._cv2
        try:
            cap = cv2.VideoCapture(str(p), cv2.CAP_FFMPEG, [cv2.CAP_PROP_CONVERT_RGB, 0])
        except cv2.error:
            return None
        try:
            if not cap.isOpened():
                return None
            ok, fr = cap.read()
            if not ok or fr is None or fr.ndim != 2:
                return None
            return fr.copy()
        finally:
            cap.release()

    def _probe_jpeg(self, p: Path, first: np.ndarray) -> np.ndarray | None:
        """The first frame decoded from its undecoded packet by libjpeg (grey), if the
        stream is Motion-JPEG and it agrees with FFmpeg's decoding, else None."""
        cv2 = self._cv2
        if first.dtype != np.uint8:
            return None
        cap = cv2.VideoCapture(str(p), cv2.CAP_FFMPEG)
        try:
            if not cap.isOpened() or not cap.set(cv2.CAP_PROP_FORMAT, -1):
                return None
            ok, pkt = cap.read()
        except cv2.error:
            return None
        finally:
            cap.release()
        if not ok or pkt is None or pkt.size < 4 or bytes(pkt.ravel()[:2]) != b"\xff\xd8":
            return None
        g = _imdecode_grey(pkt)
        if g is None or g.shape != first.shape:
            return None
        # IDCT rounding (libjpeg vs FFmpeg): <= 1 level on the luma, + chroma rounding
        # (<= 2) against the BGR path; a range or colour mismatch is ~10+ levels
        err = np.abs(g.astype(np.int16) - first)
        if int(err.max()) > (1 if self._mode == "raw" else 2) or float(err.mean()) > 0.1:
            return None
        return g

    def _open(self, mode: str | None = None):
        cv2 = self._cv2
        mode = self._mode if mode is None else mode
        if mode == "raw":
            cap = cv2.VideoCapture(self.path, cv2.CAP_FFMPEG, [cv2.CAP_PROP_CONVERT_RGB, 0])
        else:
            cap = cv2.VideoCapture(self.path, cv2.CAP_FFMPEG)
        if not cap.isOpened():
            raise DataError("cannot reopen the video", path=self.path)
        if mode == "jpeg" and not cap.set(cv2.CAP_PROP_FORMAT, -1):
            cap.release()
            raise DataError("cannot reopen the video for packet reading", path=self.path)
        return cap

    @property
    def n_frames(self) -> int:
        if self._n_frames is None:
            self.count_frames()
        return self._n_frames

    def count_frames(self, advance=None) -> int:
        """Count the frames by ``grab()``-ing through the file with FFmpeg decoding
        (cached; a packet that decodes to no frame is not counted); ``advance(k)`` is
        called every 256 frames (progress bars)."""
        if self._n_frames is None:
            with _quiet_opencv():
                cap = self._open(self._decode_mode)
            n = 0
            try:
                while cap.grab():
                    n += 1
                    if advance is not None and n % 256 == 0:
                        advance(256)
            finally:
                cap.release()
            self._n_frames = n
        return self._n_frames

    def _iter(self, start: int, stop: int | None, step: int) -> Iterator[tuple[int, np.ndarray]]:
        if stop is not None and stop <= start:
            return
        lut, cv2, mode = self._lut, self._cv2, self._mode
        with _quiet_opencv():
            cap = self._open(mode)

        def ffmpeg_from(i):
            """Packets -> FFmpeg decoding, positioned at frame i (None: no frame i)."""
            cap.release()
            with _quiet_opencv():
                c = self._open(self._decode_mode)
                if not all(c.grab() for _ in range(i)):
                    c.release()
                    return None
            return c

        try:
            i = 0
            n_index = self.meta["container_frame_count"]
            while stop is None or i < stop:
                if i < start or (i - start) % step:  # skip: no conversion (no decoding
                    ok = cap.grab()  # at all for packets)
                    fr = True
                else:
                    if mode == "raw":  # OpenCV logs a note on raw retrieves until printed once
                        with _quiet_opencv():
                            ok, fr = cap.read()
                    else:
                        ok, fr = cap.read()
                    if ok and fr is not None and mode == "jpeg":
                        fr = _imdecode_grey(fr)
                        if fr is not None and fr.shape != (self.height, self.width):
                            fr = None
                if not ok or fr is None:
                    if mode != "jpeg" or (not ok and i >= n_index):
                        break  # the end of the stream (or a frame FFmpeg cannot decode)
                    # a packet libjpeg cannot decode (or an empty one): FFmpeg from here on
                    mode = self._decode_mode
                    cap = ffmpeg_from(i)
                    if cap is None:
                        return
                    continue
                if i >= start and not (i - start) % step:
                    if mode == "raw":
                        fr = cv2.LUT(fr, lut) if lut is not None else fr
                    elif mode == "bgr":
                        fr = _grey(fr)
                    yield i, fr
                i += 1
            else:
                return
            if self._n_frames is None:  # ran to the end of the stream: the true count
                self._n_frames = i
        finally:
            if cap is not None:
                cap.release()


def _imdecode_grey(pkt: np.ndarray) -> np.ndarray | None:
    import cv2

    try:
        return cv2.imdecode(pkt, cv2.IMREAD_GRAYSCALE)
    except cv2.error:
        return None


register_reader((".avi", ".mp4", ".mkv", ".mov", ".m4v", ".webm"), OpenCVSource)
