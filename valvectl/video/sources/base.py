"""The frame-source interface shared by all readers and by the segmentation.

A frame source is lazy and sequential: frames are decoded only when iterated,
only those asked for (``start:stop:step`` over 0-based file positions).
Frames come out as 2-D grey arrays (``uint8`` or ``uint16``), rows top-down as
the camera saw them, values exactly as stored (after unpacking, no rescaling).

A source is also a :class:`collections.abc.Sequence` of frames (like pims' ``Frames``):
``len(src)``, ``src[i]`` (negative from the end), ``src[a:b:k]`` (an ``(n, height,
width)`` array, read in one sequential pass), iteration, and ``src.frame_rate``.
"""

from __future__ import annotations

import operator
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from valvectl.errors import DataError


@dataclass
class FrameSource:
    """Base class; readers override :meth:`_iter` (and may override the rest).

    Attributes
    ----------
    path : str
    format : str            e.g. ``"cine"``, ``"tiff"``, ``"folder"``, ``"avi"``, ``"array"``
    width, height : int     pixels
    bit_depth : int         significant bits per pixel (e.g. 12 for a 12-bit Phantom)
    dtype : numpy dtype     ``uint8`` or ``uint16``
    fps_nominal : float     frames per second from the header (NaN if unknown)
    first_frame_number : int   number of the first stored frame (negative: pre-trigger)
    meta : dict             format-specific extras (``video-info`` prints them), e.g.
                            ``container_frame_count`` for video containers
    """

    path: str
    format: str
    width: int
    height: int
    bit_depth: int
    dtype: np.dtype
    fps_nominal: float
    first_frame_number: int = 0
    _n_frames: int | None = field(default=None, repr=False)
    meta: dict = field(default_factory=dict, repr=False)

    # -- metadata -----------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        """Number of frames (readers whose container count is unreliable count by decoding)."""
        if self._n_frames is None:
            self._n_frames = sum(1 for _ in self._iter(0, None, 1))
        return self._n_frames

    def shortfall(self) -> str | None:
        """A warning if the frames decoded (once known) are fewer than the container
        declares: the file is likely truncated or damaged. None otherwise."""
        declared = int(self.meta.get("container_frame_count") or 0)
        n = self._n_frames
        if n is not None and 0 < n < declared:
            return (
                f"{self.path}: decoded {n} of the {declared} frames the container "
                "declares (the file may be truncated or damaged)"
            )
        return None

    @property
    def n_frames_if_known(self) -> int | None:
        """The frame count if known without decoding (None for a video container not yet
        read to its end)."""
        return self._n_frames

    def count_frames(self, advance=None) -> int:
        """The frame count, counted by decoding where the container's count is unreliable
        (video containers override this and call ``advance(k)`` as they go)."""
        return self.n_frames

    def timestamps(self) -> np.ndarray:
        """Per-frame times (s) for all frames; 0 at frame number 0 (the trigger)
        where the file knows it, else at the first frame. Default: from ``fps_nominal``."""
        fps = self.fps_nominal if np.isfinite(self.fps_nominal) and self.fps_nominal > 0 else 1.0
        return self.frame_numbers() / fps

    #: True when :meth:`timestamps` comes from per-frame times stored in the file
    #: (else it is ``frame_numbers() / fps_nominal`` and ``fps_measured`` = nominal).
    has_timestamps = False

    @property
    def fps_measured(self) -> float:
        """Frames per second from the per-frame timestamps (1 / median interval) where
        the file has them, else ``fps_nominal`` (the contract's ``video-info`` field)."""
        if not self.has_timestamps:
            return float(self.fps_nominal)
        t = self.timestamps()
        if t.size >= 2:
            dt = np.median(np.diff(t))
            if dt > 0:
                return float(1.0 / dt)
        return float(self.fps_nominal)

    def frame_numbers(self) -> np.ndarray:
        return self.first_frame_number + np.arange(self.n_frames)

    # -- frames -------------------------------------------------------------------
    def iter_frames(
        self,
        start: int | None = None,
        stop: int | None = None,
        step: int = 1,
        *,
        roi: tuple[int, int, int, int] | None = None,
    ) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(position, frame)`` for positions ``start:stop:step`` (0-based).

        ``roi=(x, y, w, h)`` (pixels, top-left origin, rows top-down) yields only that
        region of each frame, as a C-contiguous array; readers that can decode only the
        region do so (``.cine``, memory-mapped TIFF). The region is clipped to the frame.
        """
        if step < 1:
            raise ValueError("step must be >= 1")
        start = 0 if start is None else start
        if start < 0 or (stop is not None and stop < 0):
            n = self.n_frames
            start = start + n if start < 0 else start
            stop = stop + n if (stop is not None and stop < 0) else stop
        if roi is None:
            yield from self._iter(max(start, 0), stop, step)
        else:
            yield from self._iter_roi(max(start, 0), stop, step, self._clip_roi(roi))

    def _iter(self, start: int, stop: int | None, step: int) -> Iterator[tuple[int, np.ndarray]]:
        raise NotImplementedError

    def _clip_roi(self, roi) -> tuple[int, int, int, int]:
        x, y, w, h = (int(v) for v in roi)
        x0, y0 = max(x, 0), max(y, 0)
        x1, y1 = min(x + w, self.width), min(y + h, self.height)
        if x1 <= x0 or y1 <= y0:
            raise ValueError(f"roi {roi} does not overlap the {self.width}x{self.height} frame")
        return x0, y0, x1 - x0, y1 - y0

    def _iter_roi(
        self, start: int, stop: int | None, step: int, roi: tuple[int, int, int, int]
    ) -> Iterator[tuple[int, np.ndarray]]:
        """Default: decode whole frames and crop (readers override to decode less)."""
        x, y, w, h = roi
        for i, frame in self._iter(start, stop, step):
            yield i, np.ascontiguousarray(frame[y : y + h, x : x + w])

    def read(self, position: int) -> np.ndarray:
        """One frame by 0-based position (negative counts from the end).

        Random access where the format has an index (``.cine``, TIFF, image folders);
        for video containers this decodes sequentially up to ``position``.
        """
        n = self.n_frames
        i = position + n if position < 0 else position
        if not 0 <= i < n:
            raise IndexError(f"frame position {position} out of range (0..{n - 1})")
        for _, frame in self._iter(i, i + 1, 1):
            return frame
        raise IndexError(f"frame position {position} could not be decoded")

    # -- the Sequence protocol --------------------------------------------------------
    def __len__(self) -> int:
        return int(self.n_frames)

    def __bool__(self) -> bool:  # a source is truthy even before its frames are counted
        return True

    def __getitem__(self, key):
        """``src[i]``: one frame (negative from the end); ``src[a:b:k]``: the frames of
        that slice (any step, also negative) as one ``(n, height, width)`` array."""
        if isinstance(key, slice):
            idx = range(*key.indices(len(self)))
            out = np.empty((len(idx), self.height, self.width), dtype=self.dtype)
            if not idx:
                return out
            fwd = idx if idx.step > 0 else idx[::-1]
            got = 0
            for j, (_, frame) in enumerate(self._iter(fwd.start, fwd.stop, fwd.step)):
                out[j] = frame
                got += 1
            if got != len(idx):
                raise IndexError(
                    f"{self.path}: only {got} of the {len(idx)} frames {key} could be decoded"
                )
            return out if idx.step > 0 else out[::-1]
        try:
            i = operator.index(key)
        except TypeError:
            raise TypeError(
                f"frame index must be an int or a slice, not {type(key).__name__}"
            ) from None
        return self.read(i)

    def __iter__(self) -> Iterator[np.ndarray]:
        for _, frame in self._iter(0, None, 1):
            yield frame

    def __contains__(self, value) -> bool:
        return any(np.array_equal(value, f) for f in self)

    def index(self, value, start: int = 0, stop: int | None = None) -> int:
        for i, frame in self._iter(start, stop, 1):
            if np.array_equal(value, frame):
                return i
        raise ValueError("frame not in the source")

    def count(self, value) -> int:
        return sum(1 for f in self if np.array_equal(value, f))

    def __reversed__(self) -> Iterator[np.ndarray]:
        for i in range(len(self) - 1, -1, -1):
            yield self.read(i)

    @property
    def frame_rate(self) -> float:
        """Frames per second (pims' name): from the per-frame timestamps where the file
        has them, else the header's (:attr:`fps_measured`; NaN if unknown)."""
        return self.fps_measured

    def info(self) -> dict:
        """The contract's ``video-info --json`` record."""
        return {
            "n_frames": int(self.n_frames),
            "width": int(self.width),
            "height": int(self.height),
            "bit_depth": int(self.bit_depth),
            "fps_nominal": float(self.fps_nominal),
            "fps_measured": float(self.fps_measured),
            "first_frame_number": int(self.first_frame_number),
            "format": self.format,
        }

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


Sequence.register(FrameSource)


class ArraySource(FrameSource):
    """Frames held in memory (tests, synthetic scenes)."""

    def __init__(
        self,
        frames: np.ndarray,
        *,
        fps: float = 1000.0,
        first_frame_number: int = 0,
        bit_depth: int | None = None,
        path: str = "<array>",
    ):
        frames = np.asarray(frames)
        if frames.ndim != 3:
            raise ValueError("frames must be (n, height, width)")
        self._frames = frames
        super().__init__(
            path=path,
            format="array",
            width=frames.shape[2],
            height=frames.shape[1],
            bit_depth=bit_depth or frames.dtype.itemsize * 8,
            dtype=frames.dtype,
            fps_nominal=float(fps),
            first_frame_number=first_frame_number,
            _n_frames=frames.shape[0],
        )

    def _iter(self, start, stop, step):
        stop = self._frames.shape[0] if stop is None else min(stop, self._frames.shape[0])
        for i in range(start, stop, step):
            yield i, self._frames[i]


# Readers register here: suffix -> factory(path) ; folders are handled separately.
_READERS: dict[str, object] = {}
_FOLDER_READER: list = []


def register_reader(suffixes: tuple[str, ...], factory) -> None:
    for s in suffixes:
        _READERS[s.lower()] = factory


def register_folder_reader(factory) -> None:
    _FOLDER_READER[:] = [factory]


def refuse_output_into(video: str | Path, out: str | Path, *, option: str = "--out") -> None:
    """Raise ``ConfigError`` if writing ``out`` would change what reading ``video`` gives:
    ``out`` is the video itself (:func:`valvectl.io.atomic.refuse_overwriting`), or, for
    an image folder, one of the files its reader opens or a new file it would read as a
    frame (``fr/img_0003.png``, ``fr/extra.png``; ``fr/result.h5`` is not read)."""
    from valvectl.errors import ConfigError
    from valvectl.io.atomic import refuse_overwriting
    from valvectl.video.sources import _load_readers  # noqa: F401  (registers readers)

    refuse_overwriting(out, [video], option=option)
    p = Path(video)
    if p.is_dir() and _FOLDER_READER:
        check = getattr(_FOLDER_READER[0], "output_collision", None)
        why = check(p, out) if check is not None else None
        if why:
            raise ConfigError(
                f"{option} would change the input: {why}; choose another "
                "output path (or a name without an image suffix)",
                path=out,
            )


def open_source(path: str | Path) -> FrameSource:
    """Open any supported video: AVI/MP4/MKV, TIFF stack, image folder, Phantom .cine."""
    from valvectl.video.sources import _load_readers  # noqa: F401  (registers readers)

    p = Path(path)
    if not p.exists():
        raise DataError("video not found", path=p)
    if not p.is_dir() and not p.is_file():  # a FIFO or a device would block or never end
        raise DataError(
            "not a regular file (a pipe or device?): expected a video file or an image folder",
            path=p,
        )
    if p.is_dir():
        if not _FOLDER_READER:
            raise DataError("image-folder reader not available", path=p)
        return _FOLDER_READER[0](p)
    factory = _READERS.get(p.suffix.lower())
    if factory is None:
        raise DataError(
            f"unsupported video format '{p.suffix}' (supported: "
            f"{', '.join(sorted(_READERS)) or 'none'}, or a folder of images)",
            path=p,
        )
    return factory(p)
