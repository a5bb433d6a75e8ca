"""Image and video writers (atomic): PNG, MJPG AVI, TIFF stacks.

Only this layer touches files; the arrays come from the pure core
(:mod:`valvectl.video.overlay`, :mod:`valvectl.synth.video`).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from valvectl.errors import DataError
from valvectl.io.atomic import atomic_path, write_bytes_atomic

AVI_MAX_FPS = 1000.0  # OpenCV's FFmpeg AVI muxer drops frames above 1000 frames/s


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an RGB (h, w, 3) or grey (h, w) uint8 image."""
    import cv2

    img = np.asarray(image)
    if img.ndim == 3:
        img = img[..., ::-1]  # RGB -> BGR for OpenCV
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(img))
    if not ok:
        raise DataError("could not encode the PNG image")
    return buf.tobytes()


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write an RGB (h, w, 3) or grey (h, w) uint8 image as PNG, atomically."""
    write_bytes_atomic(path, encode_png(image))


def _write_avi(
    path: str | os.PathLike,
    frames: np.ndarray,
    fps: float,
    *,
    codec: str,
    backend: int,
    colour: bool = False,
    quality: float | None = None,
    check: Callable[[Path, int], None],
) -> None:
    """The AVI writers' one body: grey uint8 frames (n, h, w) through an OpenCV
    ``VideoWriter`` (``codec`` fourcc on ``backend``; ``colour``: frames written as BGR),
    atomically. OpenCV reports no failed write (a full disk gives a silently truncated
    file), so ``check(tmp, n)`` reads the finished temporary back and raises
    ``DataError`` before it is renamed into place (then nothing is written)."""
    import cv2

    frames = np.asarray(frames)
    if frames.dtype != np.uint8 or frames.ndim != 3:
        raise ValueError(f"{codec} AVI needs grey uint8 frames (n, h, w)")
    if not 0 < fps <= AVI_MAX_FPS:
        raise ValueError(f"AVI frame rate must be in (0, {AVI_MAX_FPS:g}] frames/s")
    n, h, w = frames.shape
    with atomic_path(path) as tmp, _opencv_silent():
        vw = cv2.VideoWriter(
            str(tmp), backend, cv2.VideoWriter_fourcc(*codec), float(fps), (w, h), isColor=colour
        )
        if not vw.isOpened():
            raise DataError(f"OpenCV could not open an {codec} AVI writer", path=path)
        try:
            if quality is not None:
                vw.set(cv2.VIDEOWRITER_PROP_QUALITY, quality)
            for f in frames:
                f = np.ascontiguousarray(f)
                vw.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR) if colour else f)
        finally:
            vw.release()
        check(Path(tmp), n)


def write_avi_mjpg(
    path: str | os.PathLike, frames: np.ndarray, fps: float, quality: int = 95
) -> None:
    """Grey uint8 frames (n, h, w) -> Motion-JPEG AVI (OpenCV's FFmpeg writer),
    atomically. Read back before it is renamed into place: its header must declare
    ``n`` frames and ``n`` frames must be stored, else ``DataError`` and nothing is
    written (issue 16 item 3). (This backend ignores ``quality``: every quality gives
    the same file; :func:`write_avi_mjpg_quality` honours it. Kept as it is because the
    sample data's bytes depend on it.)"""
    import cv2

    def check(tmp, n):
        declared, decoded = count_video_frames(tmp)
        if declared != n or decoded != n:
            raise DataError(
                f"could not write the video: the file holds {decoded} of {n} "
                f"frames (header: {declared}); is the disk full? Nothing was "
                "written and an earlier file at this path is unchanged",
                path=path,
            )

    _write_avi(
        path, frames, fps, codec="MJPG", backend=cv2.CAP_FFMPEG, quality=quality, check=check
    )


def count_video_frames(path: str | os.PathLike) -> tuple[int, int]:
    """``(frames the container declares, complete frames stored)`` of a video file (the
    stored frames are counted as packets, without decoding)."""
    import cv2

    with _opencv_silent():
        cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
        try:
            if not cap.isOpened():
                return 0, 0
            declared = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
            cap.set(cv2.CAP_PROP_FORMAT, -1)  # raw packets: nothing is decoded
            stored = 0
            while cap.grab():
                stored += 1
            return declared, stored
        finally:
            cap.release()


@contextlib.contextmanager
def _opencv_silent() -> Iterator[None]:
    """No OpenCV log lines (a failed write logs one per frame; the caller reports)."""
    import cv2

    log = getattr(getattr(cv2, "utils", None), "logging", None)
    if log is None:  # pragma: no cover - very old OpenCV
        yield
        return
    old = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        log.setLogLevel(old)


def write_tiff_stack(
    path: str | os.PathLike, frames: np.ndarray, *, compress: bool = False
) -> None:
    """Grey uint8/uint16 frames (n, h, w) -> multi-page TIFF (zlib if ``compress``),
    atomically."""
    import tifffile

    kw = {"compression": "zlib"} if compress else {}
    with atomic_path(Path(path)) as tmp:
        tifffile.imwrite(tmp, np.asarray(frames), photometric="minisblack", **kw)


def write_avi_lossless(path: str | os.PathLike, frames: np.ndarray, fps: float) -> None:
    """Grey uint8 frames (n, h, w) -> lossless FFV1 AVI (OpenCV's FFmpeg writer),
    atomically; read back before it is renamed into place (frame count and the first
    frame bit for bit), else ``DataError`` and nothing is written."""
    import cv2

    first_in = np.asarray(frames)[0] if len(frames) else None

    def check(tmp, n):
        _declared, stored = count_video_frames(tmp)
        cap = cv2.VideoCapture(str(tmp), cv2.CAP_FFMPEG)
        ok, first = cap.read()
        cap.release()
        if (
            stored != n
            or not ok
            or not np.array_equal(first[..., 0] if first.ndim == 3 else first, first_in)
        ):
            raise DataError(
                f"could not write the lossless video: {stored} of {n} frames stored, or "
                "the first frame does not read back; nothing was written",
                path=path,
            )

    _write_avi(path, frames, fps, codec="FFV1", backend=cv2.CAP_FFMPEG, check=check)


def write_avi_mjpg_quality(
    path: str | os.PathLike, frames: np.ndarray, fps: float, quality: int
) -> None:
    """Grey uint8 frames (n, h, w) -> Motion-JPEG AVI at JPEG ``quality`` (1-100),
    atomically, through OpenCV's own MJPEG muxer (``CAP_OPENCV_MJPEG``, colour JPEGs of
    grey content: its grey mode writes undecodable frames here). The FFmpeg backend of
    :func:`write_avi_mjpg` ignores ``VIDEOWRITER_PROP_QUALITY`` (every quality gives the
    same file). Read back before it is renamed into place (frame count), else
    ``DataError`` and nothing is written."""
    import cv2

    if not 1 <= quality <= 100:
        raise ValueError("JPEG quality must be in 1..100")

    def check(tmp, n):
        _declared, stored = count_video_frames(tmp)
        if stored != n:
            raise DataError(
                f"could not write the video: {stored} of {n} frames stored; nothing was written",
                path=path,
            )

    _write_avi(
        path,
        frames,
        fps,
        codec="MJPG",
        backend=cv2.CAP_OPENCV_MJPEG,
        colour=True,
        quality=float(quality),
        check=check,
    )
