"""Worker processes that die with their parent.

A local process pool's workers are separate processes: when the parent is killed with
SIGKILL (no chance to shut the pool down) they used to run on, finish the files already
queued for them, then wait forever (issue 16 item 16). :func:`die_with_parent`, called
in each worker when it starts (the pool's initializer), starts a daemon thread that
notices the parent's death (the worker's parent process id changes: it is re-parented)
within :data:`POLL_S` and then ends the worker: first a SIGINT to itself, so that the
work in progress unwinds as on Ctrl-C (an atomic output's temporary is removed), and
after :data:`GRACE_S` a hard exit in any case.

Portable (no ``prctl``): ``PR_SET_PDEATHSIG`` fires when the parent *thread* that
started the worker exits, which for a pool used from a short-lived thread would kill
healthy workers; the parent process id does not have that trap.
"""

from __future__ import annotations

import os
import signal
import threading
import time

#: how often a worker checks that its parent is alive (s)
POLL_S = 0.2
#: after the parent's death: time for the work in progress to unwind before a hard exit (s)
GRACE_S = 2.0
#: exit status of a worker ended because its parent died
EXIT_ORPHANED = 70

_started = False


def die_with_parent(poll_s: float = POLL_S, grace_s: float = GRACE_S) -> None:
    """End this process soon after its parent dies (idempotent; call it in the child)."""
    global _started
    if _started:
        return
    _started = True
    import multiprocessing

    mp_parent = multiprocessing.parent_process()  # set in spawned workers
    parent = os.getppid() if mp_parent is None else mp_parent.pid
    if os.getppid() != parent:  # the parent died before this worker got here
        os._exit(EXIT_ORPHANED)
    t = threading.Thread(
        target=_watch, args=(parent, poll_s, grace_s), name="valvectl-parent-watchdog", daemon=True
    )
    t.start()


def _watch(parent: int, poll_s: float, grace_s: float) -> None:  # pragma: no cover - child
    while os.getppid() == parent:
        time.sleep(poll_s)
    if hasattr(signal, "SIGINT"):
        try:
            os.kill(os.getpid(), signal.SIGINT)
        except OSError:
            pass
    time.sleep(grace_s)
    os._exit(EXIT_ORPHANED)
