"""The output lock (issue 16, item 4) with real processes: a second writer is refused
naming the holder; the lock of a SIGKILLed run is taken over."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from valvectl.io.lock import OutputLockedError, lock_path, output_lock

_HOLD = """
import sys, time
from valvectl.io.lock import output_lock
with output_lock(sys.argv[1]):
    print("locked", flush=True)
    time.sleep(60)
"""


def _holder(out):
    p = subprocess.Popen([sys.executable, "-c", _HOLD, str(out)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "locked"
    return p


def test_second_writer_refused_naming_the_holder_then_taken_over_after_sigkill(tmp_path):
    out = tmp_path / "sweep.h5"
    p = _holder(out)
    try:
        with pytest.raises(OutputLockedError) as exc, output_lock(out):
            pass
        msg = exc.value.format()
        assert f"pid {p.pid}" in msg and "sweep.h5" in msg
        assert exc.value.exit_code == 1
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
        p.stdout.close()
    assert lock_path(out).exists()  # left behind by the killed run ...
    with output_lock(out) as lp:  # ... and taken over
        assert lp == lock_path(out)
        assert str(os.getpid()) in lp.read_text()
    assert not lock_path(out).exists()  # released and removed


def test_released_lock_is_free_and_reentry_from_another_process_works(tmp_path):
    out = tmp_path / "a.h5"
    with output_lock(out):
        pass
    p = _holder(out)
    p.send_signal(signal.SIGTERM)
    p.wait()
    p.stdout.close()
    deadline = time.monotonic() + 10
    while True:
        try:
            with output_lock(out):
                break
        except OutputLockedError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)
