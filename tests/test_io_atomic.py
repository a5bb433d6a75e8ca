"""Atomic writes: a SIGKILLed writer leaves only a hidden temporary, which the next write
to the same path removes (if its writer is dead and was on this host)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

from valvectl.io import atomic

WRITER = """
import sys, time
from valvectl.io.atomic import atomic_path
with atomic_path(sys.argv[1]) as tmp:
    tmp.write_bytes(b"half")
    print(tmp, flush=True)
    time.sleep(60)
"""


def _temps(folder, name):
    return sorted(
        p for p in folder.iterdir() if p.name.startswith(f".{name}.") and ".tmp" in p.name
    )


def test_sigkilled_writer_leaves_a_temporary_that_the_next_write_removes(tmp_path):
    out = tmp_path / "r.h5"
    out.write_bytes(b"old result")
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(out)], stdout=subprocess.PIPE, text=True
    )
    tmp = proc.stdout.readline().strip()  # the writer is inside atomic_path now
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    proc.stdout.close()
    assert out.read_bytes() == b"old result"  # the output was never touched
    left = _temps(tmp_path, "r.h5")
    assert [str(p) for p in left] == [tmp]
    assert f"-{proc.pid}." in left[0].name

    # temporaries that must survive: a live writer (our parent) and another machine's
    live = tmp_path / f".r.h5.{atomic._HOST}-{os.getppid()}.abcd.tmp.h5"
    other = tmp_path / f".r.h5.someotherhost-{proc.pid}.abcd.tmp.h5"
    unrelated = tmp_path / f".q.h5.{atomic._HOST}-{proc.pid}.abcd.tmp.h5"
    for p in (live, other, unrelated):
        p.write_bytes(b"x")

    atomic.write_bytes_atomic(out, b"new result")
    assert out.read_bytes() == b"new result"
    assert not os.path.exists(tmp)
    assert _temps(tmp_path, "r.h5") == sorted([live, other])
    assert unrelated.exists()


def test_temporary_is_named_after_its_writer(tmp_path):
    with atomic.atomic_path(tmp_path / "a.txt") as tmp:
        assert tmp.name.startswith(f".a.txt.{atomic._HOST}-{os.getpid()}.")
        assert tmp.name.endswith(".tmp.txt")
        tmp.write_text("x")
    assert (tmp_path / "a.txt").read_text() == "x"
    assert _temps(tmp_path, "a.txt") == []


def test_failed_write_removes_its_temporary_and_keeps_the_old_output(tmp_path):
    out = tmp_path / "b.txt"
    out.write_text("old")
    try:
        with atomic.atomic_path(out) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("boom")
    except RuntimeError:
        pass
    assert out.read_text() == "old" and _temps(tmp_path, "b.txt") == []


def test_disk_full_while_writing_is_one_clear_error_and_keeps_the_old_output(tmp_path):
    import errno

    import pytest

    from valvectl.errors import DataError

    out = tmp_path / "r.h5"
    out.write_bytes(b"old result")
    with pytest.raises(DataError, match="No space left") as ei:
        with atomic.atomic_path(out) as tmp:
            tmp.write_bytes(b"partial")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert ei.value.path == str(out)
    assert out.read_bytes() == b"old result" and _temps(tmp_path, "r.h5") == []
    # other errors keep their type (a bug stays visible as one)
    with pytest.raises(RuntimeError):
        with atomic.atomic_path(out):
            raise RuntimeError("bug")
