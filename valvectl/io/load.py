"""Open any valvectl output as labelled data: ``valvectl.load(path)``.

Every group of aligned datasets becomes an ``xarray.Dataset`` (read with h5netcdf, so
the dimension scales are its coordinates and ``.to_dataframe()`` has one row per
sample), or, without xarray installed, a ``pandas.DataFrame`` indexed by the same
coordinates; every table (compound dataset, e.g. ``/sensors/log/rejected``) a
``pandas.DataFrame``. The root attributes (provenance) come decoded from JSON.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from valvectl.io.h5 import decode_attrs, open_h5


@dataclass
class Output(Mapping):
    """An output file's groups (``"sensors"``, ``"sensors/log/rejected"``, ...) and its
    provenance (``attrs``: ``valvectl_version``, ``command``, ``config``, ...)."""

    path: str
    groups: dict[str, Any] = field(default_factory=dict)
    attrs: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str):
        return self.groups[key.strip("/")]

    def __iter__(self) -> Iterator[str]:
        return iter(self.groups)

    def __len__(self) -> int:
        return len(self.groups)

    def __repr__(self) -> str:
        return f"Output({self.path!r}, groups={list(self.groups)})"


def _have_xarray() -> bool:
    try:
        import h5netcdf  # noqa: F401
        import xarray  # noqa: F401
    except ImportError:
        return False
    return True


def _table(ds) -> Any:
    import pandas as pd

    arr = ds[()]
    cols = {}
    for name in arr.dtype.names:
        col = arr[name]
        if col.dtype.kind == "O":
            col = [c.decode() if isinstance(c, bytes) else c for c in col]
        cols[name] = col
    return pd.DataFrame(cols)


def _frame(g) -> Any:
    """The group's aligned datasets as one DataFrame over their dimension scales."""
    import pandas as pd

    scales = {n for n, d in g.items() if hasattr(d, "shape") and d.is_scale}
    data = {
        n: d
        for n, d in g.items()
        if hasattr(d, "shape") and d.dtype.names is None and n not in scales
    }
    by_dims: dict[tuple, dict] = {}
    for n, d in data.items():
        dims = tuple(
            d.dims[i][0].name.rsplit("/", 1)[-1] if len(d.dims[i]) else f"dim_{i}"
            for i in range(d.ndim)
        )
        by_dims.setdefault(dims, {})[n] = d[()]
    if not by_dims:
        return pd.DataFrame({n: g[n][()] for n in scales})
    dims = max(by_dims, key=lambda k: (len(k), len(by_dims[k])))
    cols = by_dims[dims]
    shape = next(iter(cols.values())).shape
    if dims and all(d in g for d in dims):
        index = (
            pd.MultiIndex.from_product([g[d][()] for d in dims], names=list(dims))
            if len(dims) > 1
            else pd.Index(g[dims[0]][()], name=dims[0])
        )
    else:
        index = None
    return pd.DataFrame(
        {n: np.asarray(v).reshape(-1) for n, v in cols.items() if np.shape(v) == shape}, index=index
    )


def load(path: str | os.PathLike, *, engine: str = "auto") -> Output:
    """Read a valvectl HDF5 output as labelled data.

    Parameters
    ----------
    path : path
        Any file valvectl wrote (``ingest``, ``analyze-video``, ``simulate``, ...).
    engine : {"auto", "xarray", "pandas"}
        ``auto``: xarray Datasets when xarray and h5netcdf are installed
        (``pip install valvectl[xarray]``), else pandas DataFrames.

    Example
    -------
    >>> out = valvectl.load("build/rigid.h5")              # doctest: +SKIP
    >>> out["sensors"].to_dataframe()                      # one row per sample
    """
    use_xr = engine == "xarray" or (engine == "auto" and _have_xarray())
    if engine not in ("auto", "xarray", "pandas"):
        raise ValueError(f"engine={engine!r}: expected auto, xarray or pandas")
    out = Output(os.fspath(path))
    with open_h5(path) as f:
        out.attrs = decode_attrs(f.attrs)
        todo = [("", f)]
        names = []
        while todo:
            name, g = todo.pop(0)
            has_data = False
            for k, obj in g.items():
                sub = f"{name}/{k}".strip("/")
                if hasattr(obj, "keys"):
                    todo.append((sub, obj))
                elif obj.dtype.names is not None:
                    out.groups[sub] = _table(obj)
                else:
                    has_data = True
            if has_data and name:
                names.append(name)
                if not use_xr:
                    out.groups[name] = _frame(g)
    if use_xr:
        import xarray as xr

        for name in names:
            with xr.open_dataset(path, group=name, engine="h5netcdf") as ds:
                out.groups[name] = ds.load()
    out.groups = dict(sorted(out.groups.items()))
    return out
