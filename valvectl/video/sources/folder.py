"""A folder of numbered image files (``frame_1.png, frame_2.png, ..., frame_10.png``).

- Files with an image suffix (png, tif/tiff, bmp, jpg/jpeg, pgm/ppm) in natural order
  (digit runs compared as numbers, so ``img_10`` follows ``img_9``); hidden files and
  other files (notes, CSV) are ignored.
- Read with ``cv2.imread(IMREAD_UNCHANGED)``: 8- and 16-bit as stored; colour images are
  converted to grey (``BGR2GRAY``). Every image must match the first one's size and
  type; a file that does not decode is a :class:`DataError` naming it.
- No frame rate is known (``fps_nominal`` NaN).
"""

from __future__ import annotations

import os
import re
from collections import deque
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from itertools import islice
from pathlib import Path

import numpy as np

from valvectl.errors import DataError
from valvectl.video.sources.base import FrameSource, register_folder_reader

IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg", ".pgm", ".ppm")
_DIGITS = re.compile(r"(\d+)")


def natural_key(name: str) -> tuple:
    """Sort key: digit runs as integers, the rest case-folded (``a2`` < ``a10``)."""
    parts = _DIGITS.split(name)
    return tuple((0, int(t), "") if k % 2 else (1, 0, t.casefold()) for k, t in enumerate(parts))


def is_frame_name(name: str) -> bool:
    """True if the folder reader reads a file of this name as a frame (not hidden, an
    image suffix)."""
    return not name.startswith(".") and os.path.splitext(name)[1].lower() in IMAGE_SUFFIXES


def output_collision(folder: str | os.PathLike, out: str | os.PathLike) -> str | None:
    """Why writing ``out`` would change the frames of the image folder ``folder``: it is
    one of its frame files (however spelled: same inode, symlinks followed) or it would
    become a new frame (an image name directly inside the folder). None: it would not."""
    folder, out = Path(folder), Path(out)
    try:
        root = folder.resolve()
        targets = [out.parent.resolve() / out.name, out.resolve()]
    except (OSError, RuntimeError):
        return None
    for t in targets:
        if t.parent == root and is_frame_name(t.name):
            if t.exists():
                return f"{t.name} is a frame of the input folder {folder}"
            return f"{t.name} would become a frame of the input folder {folder}"
    try:
        ids = {(st.st_dev, st.st_ino) for st in (os.stat(out), os.lstat(out))}
    except OSError:
        return None  # does not exist: only the names above could collide
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return None
    for e in entries:
        if not is_frame_name(e.name):
            continue
        try:
            st = e.stat()
        except OSError:
            continue
        if (st.st_dev, st.st_ino) in ids:
            return f"it is the frame {e.name} of the input folder {folder} (same file)"
    return None


def _grey(img: np.ndarray) -> np.ndarray:
    import cv2

    if img.ndim == 2:
        return img
    if img.shape[2] == 1:
        return img[:, :, 0]
    code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
    return cv2.cvtColor(img, code)


class FolderSource(FrameSource):
    """Frames from the image files of one folder, in natural order of their names."""

    def __init__(self, path: str | os.PathLike):
        p = Path(path)
        try:
            entries = [e for e in os.scandir(p) if e.is_file() and not e.name.startswith(".")]
        except OSError as exc:
            raise DataError(f"cannot list the folder ({exc.strerror})", path=p) from None
        files = sorted((e.name for e in entries if is_frame_name(e.name)), key=natural_key)
        if not files:
            other = len(entries)
            raise DataError(
                "no image files in the folder (expected numbered "
                f"{'/'.join(s.lstrip('.') for s in IMAGE_SUFFIXES)} files"
                + (f"; found {other} other file(s))" if other else "; it is empty)"),
                path=p,
            )
        self._files = [p / f for f in files]
        first = self._load(0, check=False)
        super().__init__(
            path=str(p),
            format="folder",
            width=int(first.shape[1]),
            height=int(first.shape[0]),
            bit_depth=first.dtype.itemsize * 8,
            dtype=first.dtype,
            fps_nominal=float("nan"),
            first_frame_number=0,
            _n_frames=len(self._files),
        )
        self.meta = {"first_file": files[0], "last_file": files[-1]}

    def _load(self, i: int, *, check: bool = True) -> np.ndarray:
        import cv2

        f = self._files[i]
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise DataError("not a readable image (OpenCV could not decode it)", path=f)
        if img.dtype not in (np.uint8, np.uint16):
            raise DataError(f"unsupported pixel type {img.dtype} (expected 8- or 16-bit)", path=f)
        img = _grey(img)
        if check and (img.shape != (self.height, self.width) or img.dtype != self.dtype):
            raise DataError(
                f"image is {img.shape[1]}x{img.shape[0]} {img.dtype}, but the "
                f"first image ({self._files[0].name}) is "
                f"{self.width}x{self.height} {self.dtype}",
                path=f,
            )
        return img

    #: the reader's own collision rule (:func:`valvectl.video.sources.base.refuse_output_into`)
    output_collision = staticmethod(output_collision)

    def file_names(self) -> list[str]:
        """The image files, in frame order."""
        return [f.name for f in self._files]

    def _iter(self, start: int, stop: int | None, step: int) -> Iterator[tuple[int, np.ndarray]]:
        """In order; the next few files are decoded ahead in threads (``cv2.imread``
        releases the GIL: PNG decoding overlaps with the caller's work)."""
        n = self.n_frames
        stop = n if stop is None else min(stop, n)
        todo = iter(range(start, stop, step))
        workers = min(4, os.cpu_count() or 1)
        if workers < 2 or len(range(start, stop, step)) < 3:
            for i in todo:
                yield i, self._load(i)
            return
        ex = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="valvectl-imread")
        try:
            window = deque((i, ex.submit(self._load, i)) for i in islice(todo, 2 * workers))
            while window:
                i, fut = window.popleft()
                nxt = next(todo, None)
                if nxt is not None:
                    window.append((nxt, ex.submit(self._load, nxt)))
                yield i, fut.result()
        finally:
            ex.shutdown(wait=True, cancel_futures=True)

    def read(self, position: int) -> np.ndarray:
        n = self.n_frames
        i = position + n if position < 0 else position
        if not 0 <= i < n:
            raise IndexError(f"frame position {position} out of range (0..{n - 1})")
        return self._load(i)


register_folder_reader(FolderSource)
