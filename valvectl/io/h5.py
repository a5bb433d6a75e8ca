"""HDF5 output and input with the contract's conventions.

- every dataset carries a ``units`` attribute (``"1"`` for dimensionless);
- the root carries the provenance attributes (:mod:`valvectl.provenance`);
- files are written atomically (:func:`valvectl.io.atomic.atomic_path`).

Example
-------
>>> with h5_output("out.h5", prov) as f:          # doctest: +SKIP
...     put(f, "sim/U0", u0, units="1")
"""

from __future__ import annotations

import contextlib
import json
import os
import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from valvectl.errors import DataError
from valvectl.io.atomic import _STORAGE_ERRNOS, atomic_path, refuse_overwriting
from valvectl.provenance import Provenance, to_json


@contextlib.contextmanager
def h5_output(
    path: str | os.PathLike, provenance: Provenance, *, root_attrs: Mapping[str, Any] | None = None
) -> Iterator[h5py.File]:
    """Open a new HDF5 file for writing, atomically moved to ``path`` on success.

    ``root_attrs`` are written beside the provenance in the same atomic write (a figure
    step adds its scene provenance this way). Refused (``ConfigError``) if ``path`` is
    one of the provenance's inputs."""
    refuse_overwriting(path, [i["path"] for i in provenance.inputs])
    with atomic_path(path) as tmp:
        f = _create(tmp)
        try:
            for k, v in provenance.attrs().items():
                f.attrs[k] = v
            if root_attrs:
                set_attrs(f, root_attrs)
            yield f
            f.flush()  # a full disk fails here, while the file can still be discarded
        except BaseException as exc:
            _discard(f)
            code = _storage_errno(exc)
            if code in _STORAGE_ERRNOS and not isinstance(exc, OSError):
                # HDF5 reports some failed writes as RuntimeError: one line, exit 1
                raise OSError(code, os.strerror(code)) from exc
            raise
        f.close()


def _storage_errno(exc: BaseException) -> int | None:
    """The errno of a failed HDF5 write (h5py puts it in the message: ``errno = 28``)."""
    if isinstance(exc, OSError) and exc.errno:
        return exc.errno
    if isinstance(exc, RuntimeError):
        m = re.search(r"errno = (\d+)", str(exc))
        if m:
            return int(m[1])
    return None


def _create(path: Path) -> h5py.File:
    """``h5py.File(path, "w")`` without HDF5's data-sieve buffer, so that a failed write
    of a small dataset (disk full) raises in the ``create_dataset`` that wrote it, not
    later when the dataset object is freed (an error h5py can only print, after which
    the library state is broken and the interpreter crashes)."""
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_EARLIEST, h5py.h5f.LIBVER_LATEST)  # h5py's
    fapl.set_sieve_buf_size(0)
    return h5py.File(h5py.h5f.create(os.fsencode(path), h5py.h5f.ACC_TRUNC, fapl=fapl))


def _discard(f: h5py.File) -> None:
    """Close a file being written that will be thrown away, without writing to it.

    After a failed write (disk full, file-size limit) HDF5 cannot close the file: every
    close retries the flush, fails, and leaves the library with half-closed objects that
    crash the interpreter when they are freed (issue 16 item 7: exit 139 after the error
    message). The file's descriptor is pointed at the null device first, so the last
    flush succeeds (into nothing) and the close is clean; the temporary is then removed
    by :func:`~valvectl.io.atomic.atomic_path`.
    """
    if not f.id.valid:
        return
    with contextlib.suppress(Exception):
        if os.name != "posix":  # the handle is a file descriptor only there
            raise OSError
        fd = f.id.get_vfd_handle()
        if isinstance(fd, int) and fd >= 0:
            null = os.open(os.devnull, os.O_RDWR)
            try:
                os.dup2(null, fd)
            finally:
                os.close(null)
    with contextlib.suppress(Exception):
        f.close()


def put(
    f: h5py.File | h5py.Group,
    name: str,
    data: Any,
    *,
    units: str,
    compress: bool | str = False,
    **attrs: Any,
) -> h5py.Dataset:
    """Create dataset ``name`` with a mandatory ``units`` attribute.

    ``compress``: ``True`` or ``"gzip"`` (level 4, shuffled), ``"lzf"`` (shuffled; fast:
    the masks and indices of a long record, where gzip would cost seconds) or ``False``;
    arrays of at most 1024 elements are stored uncompressed."""
    if compress not in (False, True, "gzip", "lzf"):
        raise ValueError(f"compress must be True, False, 'gzip' or 'lzf' (got {compress!r})")
    kw: dict[str, Any] = {}
    arr = np.asarray(data) if not isinstance(data, np.ndarray) else data
    if compress == "lzf" and arr.size > 1024:
        kw = {"compression": "lzf", "shuffle": True}
    elif compress and arr.size > 1024:
        kw = {"compression": "gzip", "compression_opts": 4, "shuffle": True}
    ds = f.create_dataset(name, data=arr, **kw)
    ds.attrs["units"] = units
    set_attrs(ds, attrs)
    return ds


def put_coord(
    f: h5py.File | h5py.Group,
    name: str,
    data: Any,
    *,
    units: str,
    long_name: str | None = None,
    **attrs: Any,
) -> h5py.Dataset:
    """A 1-D coordinate: a dataset made a dimension scale named ``name``, so netCDF
    readers (xarray with h5netcdf) see a dimension ``name`` with these values."""
    ds = put(f, name, data, units=units, long_name=long_name, **attrs)
    ds.make_scale(name)
    return ds


def attach_dims(ds: h5py.Dataset, *dims: str) -> h5py.Dataset:
    """Attach the coordinates ``dims`` (datasets of the same group made scales by
    :func:`put_coord`) to the axes of ``ds``, in order."""
    group = ds.parent
    if len(dims) != ds.ndim:
        raise ValueError(f"{ds.name}: {ds.ndim} axes, {len(dims)} dimensions given")
    for axis, dim in enumerate(dims):
        scale = group[dim]
        if scale.shape != (ds.shape[axis],):
            raise ValueError(
                f"{ds.name}: axis {axis} has {ds.shape[axis]} values, "
                f"coordinate {dim} has {scale.shape}"
            )
        ds.dims[axis].attach_scale(scale)
    return ds


def set_flags(ds: h5py.Dataset, meanings: Mapping[int, str]) -> h5py.Dataset:
    """CF ``flag_values``/``flag_meanings`` of a status code dataset (meanings: one
    word each, e.g. ``{0: "ok", 1: "edge_touching"}``)."""
    values = np.array(sorted(meanings), dtype=ds.dtype)
    ds.attrs["flag_values"] = values
    ds.attrs["flag_meanings"] = " ".join(meanings[int(v)].replace(" ", "_") for v in values)
    return ds


def set_flag_masks(ds: h5py.Dataset, bits: Mapping[int, str]) -> h5py.Dataset:
    """CF ``flag_masks``/``flag_meanings`` of a bit-field quality dataset
    (``{1: "edge_touching", 2: "glare", ...}``; 0 means no flag set)."""
    masks = np.array(sorted(bits), dtype=ds.dtype)
    ds.attrs["flag_masks"] = masks
    ds.attrs["flag_meanings"] = " ".join(bits[int(m)].replace(" ", "_") for m in masks)
    return ds


#: the attributes :func:`set_nxdata` writes (readers of a group's parameters skip them)
NX_ATTRS = ("NX_class", "signal", "axes")


def set_nxdata(group: h5py.Group, signal: str, axes: Sequence[str]) -> None:
    """NeXus NXdata attributes, so HDF5 viewers (h5web, silx) plot ``signal`` against
    ``axes`` with one click."""
    group.attrs["NX_class"] = "NXdata"
    group.attrs["signal"] = signal
    group.attrs["axes"] = np.array(list(axes), dtype=h5py.string_dtype("utf-8"))


def put_table(
    f: h5py.File | h5py.Group,
    name: str,
    columns: Mapping[str, Sequence],
    *,
    units: Mapping[str, str] | None = None,
) -> h5py.Dataset:
    """Write a compound (table) dataset; strings are stored as UTF-8 vlen."""
    names = list(columns)
    n = len(columns[names[0]]) if names else 0
    dtypes = []
    for c in names:
        col = columns[c]
        sample = np.asarray(col) if n else np.asarray([], dtype=float)
        if sample.dtype.kind in "OUS" or (n and isinstance(col[0], str)):
            dtypes.append((c, h5py.string_dtype("utf-8")))
        else:
            dtypes.append((c, sample.dtype))
    arr = np.empty(n, dtype=dtypes)
    for c in names:
        arr[c] = columns[c]
    ds = f.create_dataset(name, data=arr, maxshape=(None,))
    ds.attrs["units"] = to_json(units or {c: "1" for c in names})
    ds.attrs["columns"] = to_json(names)
    return ds


def set_attrs(obj: h5py.HLObject, attrs: Mapping[str, Any]) -> None:
    for k, v in attrs.items():
        if v is None:
            continue
        if isinstance(v, Mapping | list | tuple) and not (
            isinstance(v, list | tuple) and v and all(isinstance(x, int | float) for x in v)
        ):
            obj.attrs[k] = to_json(v)
        else:
            obj.attrs[k] = v


def open_h5(
    path: str | os.PathLike, *, require: Sequence[str] = (), what: str = "valvectl output"
) -> h5py.File:
    """Open an HDF5 input read-only, with clear errors for missing/corrupt/foreign files."""
    p = Path(path)
    if not p.exists():
        raise DataError("file not found", path=p)
    if p.is_dir():
        raise DataError("is a folder, expected an HDF5 file", path=p)
    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        raise DataError(f"not a readable HDF5 file ({exc.__class__.__name__})", path=p) from None
    try:  # damaged metadata fails here (not all damage: readers must still catch)
        missing = [r for r in require if r not in f]
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
        f.close()
        msg = str(exc).splitlines()[0][:160] if str(exc) else exc.__class__.__name__
        raise DataError(f"damaged HDF5 file ({msg})", path=p) from None
    if missing:
        f.close()
        raise DataError(f"not a {what}: missing {', '.join('/' + m for m in missing)}", path=p)
    try:
        check_read_sizes(f, require, path=p)
    except BaseException:
        f.close()
        raise
    return f


def check_read_sizes(
    f: h5py.File | h5py.Group,
    names: Sequence[str],
    *,
    path: str | os.PathLike | None = None,
    limit_bytes: int | None = None,
) -> None:
    """``DataError`` naming the dataset when one of ``names`` (datasets of ``f``; others
    are skipped) declares more bytes than ``limit_bytes`` (default:
    :func:`valvectl.io.memory.memory_budget`, half the available memory) -- checked
    from the declared shape, before anything is read (a 64 kB file can declare a
    10^11-element chunked dataset)."""
    from valvectl.io.memory import memory_budget

    limit = memory_budget() if limit_bytes is None else int(limit_bytes)
    for name in names:
        try:
            ds = f[name]
            if not isinstance(ds, h5py.Dataset) or ds.shape is None:
                continue
            n = int(np.prod(ds.shape, dtype=object))
            need = n * int(ds.dtype.itemsize)
        except (OSError, RuntimeError, KeyError, ValueError, TypeError):
            continue  # damage: the reader says so
        if need > limit:
            raise DataError(
                f"/{name.lstrip('/')} declares {ds.shape} x {ds.dtype} = "
                f"{need / 1e9:.3g} GB, more than the {limit / 1e9:.3g} GB a read "
                "may take here (half the available memory); refusing to read "
                "it",
                path=path,
            )


def read_json_attr(obj: h5py.HLObject, key: str, default: Any = None) -> Any:
    if key not in obj.attrs:
        return default
    v = obj.attrs[key]
    if isinstance(v, bytes):
        v = v.decode()
    try:
        return json.loads(v)
    except (TypeError, ValueError):
        return v


def decode_attrs(attrs) -> dict:
    """An h5py attribute set as plain Python: bytes -> str, JSON text -> objects,
    numpy scalars -> Python scalars."""
    out = {}
    for k, v in attrs.items():
        if isinstance(v, bytes):
            v = v.decode()
        if isinstance(v, str) and v[:1] in "[{":
            try:
                v = json.loads(v)
            except ValueError:
                pass
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out
