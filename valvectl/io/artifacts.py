"""Reader of the figure build artifacts ``BUILD/SCENE/STEP.h5`` (the figures and the
reproduction report read them through this one class).

Each artifact is opened read-only on first use and kept open until :meth:`close` (or the
end of a ``with`` block). Two policies for what is not there:

- ``Artifacts(build)`` (the figures): a missing artifact, group or dataset is a
  :class:`~valvectl.errors.DataError` saying how to build it;
- ``Artifacts(build, missing_ok=True)`` (the report): a missing artifact, group or dataset
  reads as ``None`` (the report prints "not built").

A damaged artifact (unreadable file, group or dataset) is a ``DataError`` naming the file
under both.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from valvectl.errors import DataError

_READ_ERRORS = (KeyError, OSError, RuntimeError, TypeError, ValueError)


class Artifacts:
    """Read-only access to ``BUILD/scene/step.h5`` files (opened on demand)."""

    def __init__(self, build: str | os.PathLike, *, missing_ok: bool = False):
        self.build = Path(build)
        self.missing_ok = missing_ok
        self._open: dict[tuple[str, str], Any] = {}

    def __enter__(self) -> Artifacts:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def path(self, scene: str, step: str) -> Path:
        return self.build / scene / f"{step}.h5"

    def exists(self, scene: str, step: str) -> bool:
        return self.path(scene, step).is_file()

    def _rebuild(self, scene: str, step: str) -> str:
        return (
            f"run `make {self.path(scene, step)}` or `valvectl figures step "
            f"configs/scenes/{scene}.toml {step}`"
        )

    def h5(self, scene: str, step: str):
        """The open ``h5py.File`` (None when absent and ``missing_ok``)."""
        key = (scene, step)
        if key not in self._open:
            from valvectl.io.h5 import open_h5

            p = self.path(scene, step)
            if not p.exists():
                if self.missing_ok:
                    return None
                raise DataError(f"missing artifact: {self._rebuild(scene, step)}", path=p)
            self._open[key] = open_h5(p, what="figures build artifact")
        return self._open[key]

    def _damaged(self, scene: str, step: str, what: str, exc: BaseException) -> DataError:
        msg = str(exc).splitlines()[0][:160] if str(exc) else exc.__class__.__name__
        return DataError(
            f"damaged build artifact: {what} is not readable ({msg}); rebuild "
            f"it ({self._rebuild(scene, step)})",
            path=self.path(scene, step),
        )

    def _absent(self, scene: str, step: str, what: str) -> None:
        if not self.missing_ok:
            raise DataError(
                f"artifact has no {what}; rebuild it ({self._rebuild(scene, step)})",
                path=self.path(scene, step),
            )

    def get(self, scene: str, step: str, name: str, *, old: str | None = None) -> np.ndarray | None:
        """Dataset ``name`` as an array (None when absent and ``missing_ok``; ``old``:
        where an artifact written before the labelled layout has it)."""
        f = self.h5(scene, step)
        if f is None:
            return None
        what = f"/{name.lstrip('/')}"
        try:
            if old is not None and name not in f and old in f:
                name = old
            if name not in f:
                return self._absent(scene, step, f"dataset {what}")
            from valvectl.io.h5 import check_read_sizes

            check_read_sizes(f, [name], path=self.path(scene, step))
            arr = f[name][()]
        except _READ_ERRORS as exc:
            raise self._damaged(scene, step, what, exc) from None
        if (
            isinstance(arr, np.ndarray)
            and arr.dtype.kind == "f"
            and arr.size
            and np.all(np.isnan(arr))
        ):  # a step never writes that: damage or a hand
            raise DataError(
                f"artifact's {what} is all NaN; {self._rebuild(scene, step)}",
                path=self.path(scene, step),
            )
        return arr

    def attrs(self, scene: str, step: str, group: str = "/") -> dict | None:
        """Attributes of ``group`` as plain Python (JSON text decoded; None when absent
        and ``missing_ok``)."""
        from valvectl.io.h5 import decode_attrs

        f = self.h5(scene, step)
        if f is None:
            return None
        try:
            if group not in f:
                return self._absent(scene, step, f"group {group}")
            return decode_attrs(f[group].attrs)
        except _READ_ERRORS as exc:
            raise self._damaged(scene, step, f"group {group}", exc) from None

    def table(
        self, scene: str, step: str, name: str, *, old: str | None = None
    ) -> dict[str, np.ndarray] | None:
        """A compound dataset as ``{column: array}`` (strings decoded)."""
        arr = self.get(scene, step, name, old=old)
        if arr is None:
            return None
        out = {}
        for c in arr.dtype.names or ():
            col = arr[c]
            if col.dtype.kind in "OS":
                col = np.array([x.decode() if isinstance(x, bytes) else str(x) for x in col])
            out[c] = col
        return out

    def close(self) -> None:
        for f in self._open.values():
            f.close()
        self._open.clear()
