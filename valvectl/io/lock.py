"""An advisory lock on an output path, held for the whole run that writes it.

Two runs writing the same ``--out`` would otherwise mix their checkpoint chunks or
race on the final rename. :func:`output_lock` takes an exclusive ``flock`` on
``.NAME.lock`` beside the output; a second writer is refused at once with a message
naming the holder (pid, host, command, start time). The kernel drops a ``flock`` when
its process dies, so the lock of a killed run (SIGKILL included) is taken over by the
next run without any staleness guess. The lock file is removed on release.

Limits: advisory (only valvectl runs honour it); on network file systems without
``flock`` support (some NFS set-ups) it degrades to no locking, said in a warning.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import json
import os
import shlex
import socket
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

from valvectl.errors import ValvectlError


class OutputLockedError(ValvectlError):
    """Another run is writing this output (exit 1)."""

    exit_code = 1


def lock_path(out: str | os.PathLike) -> Path:
    out = Path(out)
    return out.with_name(f".{out.name}.lock")


def _holder() -> dict:
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "command": shlex.join(["valvectl", *sys.argv[1:]]),
        "started_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
    }


def _describe(text: str) -> str:
    try:
        h = json.loads(text)
        return f"pid {h['pid']} on {h['host']} since {h['started_utc']}: {h['command']}"
    except (ValueError, KeyError, TypeError):
        return "another valvectl run"


@contextlib.contextmanager
def output_lock(
    out: str | os.PathLike, *, warn: Callable[[str], None] | None = None
) -> Iterator[Path]:
    """Hold the lock of output ``out`` for the ``with`` block.

    Raises :class:`OutputLockedError` naming the holder when another run holds it.
    """
    import fcntl

    lp = lock_path(out)
    while True:
        try:
            fd = os.open(lp, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:  # unwritable folder: the write itself will say so
            if warn is not None:
                warn(f"{lp}: cannot create the output lock ({exc.strerror}); running without it")
            yield lp
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                try:
                    text = os.pread(fd, 4096, 0).decode("utf-8", "replace")
                finally:
                    os.close(fd)
                raise OutputLockedError(
                    f"another run is writing this output ({_describe(text)}); wait for "
                    "it to finish, or choose another --out",
                    path=out,
                ) from None
            os.close(fd)  # flock unsupported here (some network file systems)
            if warn is not None:
                warn(
                    f"{lp}: file locking unsupported ({exc.strerror}); running "
                    "without the output lock"
                )
            yield lp
            return
        # the file may have been removed by the holder we waited on: lock the file
        # that is at the path now, not an orphaned inode
        try:
            same = os.stat(lp).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(_holder()).encode(), 0)
        yield lp
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lp)
        os.close(fd)
