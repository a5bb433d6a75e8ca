"""Executors: run ``func(job, chunk)`` on independent chunks, here, in local processes or
on a Dask cluster.

Every executor has the signature of :data:`valvectl.sim.ensemble.Executor`::

    executor(func, job, chunks) -> iterable of (chunk, func(job, chunk))

in any order. ``func`` and ``job`` must be picklable for the process and Dask executors
(module-level functions, frozen dataclasses). An executor never changes what a chunk
computes, so results are the same for every executor and split.

numba and threads. The compiled kernels parallelise *inside* a chunk with numba threads.
numba's ``workqueue`` threading layer (the fallback when neither OpenMP nor TBB is
available) aborts the process when two Python threads launch parallel kernels at once,
so chunks that run in threads of one process are serialised by a process-wide lock
(:func:`call_chunk`); each chunk then uses ``nthreads`` numba threads. Process pools use
the ``spawn`` start method (GNU OpenMP is not fork-safe).
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from valvectl.errors import ConfigError

#: environment variable naming a Dask scheduler (Dask's own convention)
SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
_INSTALL_HINT = "install valvectl[dask] (pip install 'valvectl[dask]')"

_LOCK = threading.Lock()
#: how long to try reaching a remote scheduler
CONNECT_TIMEOUT = "20s"


def cpu_count() -> int:
    """Cores this process may use (affinity-aware)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


def call_chunk(
    func: Callable, job: Any, chunk: Any, nthreads: int | None, serialize: bool = True
) -> Any:
    """Run ``func(job, chunk)`` with ``nthreads`` numba threads (None: all), one chunk
    at a time per process when ``serialize`` (see the module docstring)."""
    lock = _LOCK if serialize else contextlib.nullcontext()
    with lock, _ctrl_c_from_compiled_code():
        if nthreads is None:
            return func(job, chunk)
        from valvectl.sim.ensemble import numba_threads

        with numba_threads(nthreads):
            return func(job, chunk)


@contextlib.contextmanager
def _ctrl_c_from_compiled_code() -> Iterator[None]:
    """Ctrl-C while a numba kernel runs surfaces as ``SystemError(... returned a result
    with an exception set)`` caused by the KeyboardInterrupt: give back the interrupt."""
    try:
        yield
    except SystemError as exc:
        cause = exc
        while cause is not None:
            if isinstance(cause, KeyboardInterrupt):
                raise KeyboardInterrupt from None
            cause = cause.__cause__ or cause.__context__
        raise


def local_executor(workers: int | None = None) -> Callable:
    """Chunks one after the other in this process, each on ``workers`` numba threads
    (None: all cores). The default: no start-up cost, and checkpoints are written in
    plan order."""

    def run(func: Callable, job: Any, chunks: Sequence) -> Iterator:
        for c in chunks:
            yield c, call_chunk(func, job, c, workers, serialize=False)

    return run


def _init_worker(
    nthreads: int | None, env: dict[str, str] | None = None
) -> None:  # pragma: no cover - runs in children
    from valvectl.scale.orphans import die_with_parent

    die_with_parent()  # a SIGKILLed parent leaves no workers behind
    os.environ.update(env or {})  # the child's own environment (the numba cache folder)
    if nthreads is not None:
        os.environ["NUMBA_NUM_THREADS"] = str(nthreads)


def _numba_child_env() -> dict[str, str]:
    """The keyed numba cache folder for child processes, when this process uses numba
    (else the child computes it itself; importing numba here would cost ~0.5 s)."""
    import sys

    mod = sys.modules.get("valvectl._numba_cache")
    return mod.child_env() if mod is not None else {}


@contextlib.contextmanager
def process_executor(
    workers: int | None = None, *, nthreads: int | None = 1, serialize: bool = True
) -> Iterator[Callable]:
    """A pool of ``workers`` local processes (spawned; None: one per core), each running
    one chunk at a time on ``nthreads`` numba threads.

    For work that does not parallelise inside a chunk (one video file per chunk), or to
    keep cores busy when chunks are small. Start-up costs ~1 s per process (imports and
    loading the compiled kernels from numba's cache).
    """
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    n = cpu_count() if workers is None else int(workers)
    pool = ProcessPoolExecutor(
        max_workers=n,
        mp_context=mp.get_context("spawn"),
        initializer=_init_worker,
        initargs=(nthreads, _numba_child_env()),
    )

    def run(func: Callable, job: Any, chunks: Sequence) -> Iterator:
        pending = {pool.submit(call_chunk, func, job, c, nthreads, serialize): c for c in chunks}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    c = pending.pop(f)
                    yield c, f.result()
        finally:
            for f in pending:
                f.cancel()

    try:
        yield run
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def resolve_scheduler(option: str | None) -> str | None:
    """The Dask scheduler to use: ``--scheduler`` if given, else ``$DASK_SCHEDULER_ADDRESS``,
    else None (local). ``none`` forces the local path; ``local`` / ``local-threads`` start
    a LocalCluster of processes / threads. Raises ``ConfigError`` when a
    scheduler is requested but Dask is not installed."""
    value = option if option is not None else os.environ.get(SCHEDULER_ENV) or None
    if value is None:
        return None
    value = value.strip()
    if value.lower() in ("", "none"):
        return None
    src = "--scheduler" if option is not None else f"${SCHEDULER_ENV}"
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ConfigError(
            f"option {src} = {value!r}: Dask is not installed; {_INSTALL_HINT}"
        ) from None
    if value.lower() in ("local", "local-threads"):
        return value.lower()
    return value


@contextlib.contextmanager
def dask_client(
    address: str, *, workers: int | None = None, processes: bool = True
) -> Iterator[Any]:
    """A ``distributed.Client``: ``"local"`` starts a LocalCluster of ``workers`` single-
    threaded workers (processes unless ``processes=False``), anything else connects."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError(f"Dask is not installed; {_INSTALL_HINT}") from None
    if address == "local":
        n = cpu_count() if workers is None else int(workers)
        kw = {"env": _numba_child_env()} if processes and _numba_child_env() else {}
        with (
            LocalCluster(
                n_workers=n, threads_per_worker=1, processes=processes, dashboard_address=None, **kw
            ) as cluster,
            Client(cluster) as client,
        ):
            yield client
        return
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(
            f"option --scheduler = {address!r}: cannot connect to the Dask "
            f"scheduler ({exc.__class__.__name__}: {exc})"
        ) from None
    try:
        yield client
    finally:
        client.close()


def dask_executor(client: Any, *, nthreads: int | None = None, serialize: bool = True) -> Callable:
    """Chunks as Dask tasks on ``client``; results as they complete. Each task runs one
    chunk with ``nthreads`` numba threads (None: all of that worker's machine)."""

    def run(func: Callable, job: Any, chunks: Sequence) -> Iterator:
        from distributed import as_completed

        chunks = list(chunks)
        if not chunks:
            return
        futs = client.map(
            call_chunk,
            [func] * len(chunks),
            [job] * len(chunks),
            chunks,
            [nthreads] * len(chunks),
            [serialize] * len(chunks),
            pure=False,
        )
        which = {f.key: c for f, c in zip(futs, chunks, strict=True)}
        try:
            for f in as_completed(futs):
                yield which[f.key], f.result()
        finally:
            client.cancel(futs)

    return run


@contextlib.contextmanager
def open_executor(
    *,
    workers: int | None,
    scheduler: str | None,
    processes: bool = True,
    local: str = "threads",
    numba_chunks: bool = True,
) -> Iterator[tuple[Callable, str]]:
    """The executor for ``--workers`` / ``--scheduler`` and a one-line description.

    ``scheduler``: None (local), ``"local"`` (LocalCluster of ``workers`` processes, or
    threads with ``processes=False``), ``"local-threads"`` (a LocalCluster of threads in
    this process: no start-up of worker processes) or a scheduler address. ``local``: ``"threads"``
    (one chunk at a time, numba threads inside: the simulator) or ``"processes"``
    (a pool of ``workers`` processes: one chunk each, e.g. a video file).
    ``numba_chunks``: chunks run numba kernels (thread count managed, one chunk at a time
    per process); False for other work (no numba import, no lock).
    """
    if workers is not None and workers < 1:
        raise ConfigError(f"option --workers = {workers}: expected >= 1")
    if scheduler is None:
        if local == "processes":
            n = cpu_count() if workers is None else workers
            if n == 1:
                yield local_executor(1 if numba_chunks else None), "1 local process"
                return
            with process_executor(n, nthreads=1 if numba_chunks else None, serialize=False) as ex:
                yield ex, f"{n} local processes"
            return
        n = cpu_count() if workers is None else workers
        yield local_executor(workers), f"{n} local thread(s)"
        return
    if scheduler == "local-threads":
        scheduler, processes = "local", False
    with dask_client(scheduler, workers=workers, processes=processes) as client:
        if scheduler == "local":
            n = len(client.scheduler_info()["workers"])
            # one single-threaded worker per core: one numba thread each
            share = max(1, cpu_count() // max(1, n)) if processes else None
            desc = f"Dask LocalCluster, {n} worker {'processes' if processes else 'threads'}"
        else:
            share = None
            n = len(client.scheduler_info()["workers"])
            desc = f"Dask scheduler {scheduler} ({n} workers now)"
        if not numba_chunks:
            share = None
        yield dask_executor(client, nthreads=share, serialize=numba_chunks), desc
