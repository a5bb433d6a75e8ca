"""Atomic file writing: temporary file in the same folder, fsync, rename.

A crash, Ctrl-C or SIGKILL never leaves a half-written file at the output path,
and an existing output is replaced only once the new one is complete.

The temporary file is hidden and named after its writer, ``.NAME.HOST-PID.XXXX.tmpSFX``;
only a SIGKILL (or power loss) can leave one behind, and the next atomic write to the
same path removes those whose writer was on this host and is no longer running (others
are left alone: a live writer, or another machine on a shared filesystem).
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path

from valvectl.errors import ConfigError, DataError


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception (including KeyboardInterrupt) the temporary file is removed
    and ``path`` is left untouched.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError("is a folder, not a file: cannot write the output there", path=path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        sfx = path.suffix if suffix is None else suffix
        remove_stale_temporaries(path, sfx)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{path.name}.{_HOST}-{os.getpid()}.", suffix=f".tmp{sfx}", dir=path.parent
        )
    except OSError as exc:
        raise ConfigError(
            f"cannot write the output here ({exc.strerror or exc})", path=path
        ) from exc
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp creates 0600; give the result the permissions a plain open() would.
    os.chmod(tmp_path, 0o666 & ~_umask())
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp_path, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        if isinstance(exc, OSError) and exc.errno in _STORAGE_ERRNOS:
            # the machine's storage, not the user's data: one line, the earlier output kept
            why = os.strerror(exc.errno)  # h5py's strerror is many lines
            raise DataError(
                f"could not write the output ({why}); nothing was "
                "written and an earlier file at this path is unchanged",
                path=path,
            ) from exc
        raise


#: errors of the storage itself while writing (disk full, quota, read-only, I/O)
_STORAGE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO, errno.EFBIG}


_HOST = re.sub(r"[^A-Za-z0-9_]", "_", socket.gethostname())[:40] or "host"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # exists (another user's) or cannot tell: keep its file
    return True


def remove_stale_temporaries(path: Path, sfx: str) -> list[Path]:
    """Remove temporaries of ``path`` left by dead writers on this host; return them."""
    pat = re.compile(
        rf"^\.{re.escape(path.name)}\.(?P<host>[A-Za-z0-9_]+)-(?P<pid>\d+)\."
        rf"[^/]+\.tmp{re.escape(sfx)}$"
    )
    removed = []
    try:
        entries = list(path.parent.iterdir())
    except OSError:
        return removed
    for p in entries:
        m = pat.match(p.name)
        if not m or m["host"] != _HOST:
            continue
        pid = int(m["pid"])
        if pid == os.getpid() or _alive(pid):
            continue
        with contextlib.suppress(OSError):
            p.unlink()
            removed.append(p)
    return removed


def writable_folder(
    folder: str | os.PathLike, *, option: str = "--out", create: bool = True
) -> Path:
    """``folder`` (created with its parents when ``create``), or ``ConfigError`` naming
    it and ``option`` when it cannot be created or a file cannot be made in it.

    Tried for real (a temporary file made and removed): permission bits say nothing for
    root, nor for a read-only mount or an immutable folder.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"option {option}: {folder} exists and is not a folder")
    try:
        if create:
            folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".valvectl-write-test.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise ConfigError(
            f"option {option}: cannot write in the folder {folder} ({exc.strerror or exc})"
        ) from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(tmp)
    return folder


def refuse_overwriting(path: str | os.PathLike, inputs, *, option: str = "--out") -> None:
    """Raise ``ConfigError`` if ``path`` is one of ``inputs`` (the same file, however
    spelled: resolved paths, or the same inode when both exist)."""
    out = Path(path)
    try:
        out.resolve()
    except (OSError, RuntimeError) as exc:  # a symlink loop
        raise ConfigError(f"{option}: cannot use this output path ({exc})", path=path) from None
    for inp in inputs:
        p = Path(inp)
        try:
            same = (
                os.path.samefile(out, p)
                if out.exists() and p.exists()
                else out.resolve() == p.resolve()
            )
        except (OSError, RuntimeError):
            continue  # an input that cannot be resolved cannot be this output
        if same:
            raise ConfigError(
                f"{option} would overwrite the input {inp}; choose another output path", path=path
            )


def output_folder(path: str | os.PathLike, *, option: str = "--out") -> Path:
    """Create the output folder ``path`` (and its parents) if needed and check that files
    can be created in it (by creating and removing one: permission bits, ACLs, read-only
    mounts and root's capabilities all count); ``ConfigError`` naming the folder if not,
    before any work is done."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{option} exists and is not a folder", path=p)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            f"{option}: cannot create the output folder ({exc.strerror or exc})", path=p
        ) from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".valvectl-write-test.", dir=p)
    except OSError as exc:
        raise ConfigError(
            f"{option}: cannot write into the output folder ({exc.strerror or exc})", path=p
        ) from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)
    return p


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))
