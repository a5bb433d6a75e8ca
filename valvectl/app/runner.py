"""Running a sweep of independent chunks: the memory policy, the executor + checkpoint +
Ctrl-C wrapper shared by ``simulate`` and ``spike-scan``, and the ``U0*`` lookup of
``fit-wait``.

:func:`run_chunks` opens the executor (``--workers`` / ``--scheduler``), keeps finished
chunks in ``OUT.partial/`` beside the output (:mod:`valvectl.scale.checkpoint`), reports
what it resumed, and on Ctrl-C says how many chunks are kept before re-raising. The
caller writes its output and removes the checkpoint (:meth:`Sweep.done`) *inside* the
``with`` block: :func:`run_chunks` holds the output lock
(:func:`valvectl.io.lock.output_lock`) for the whole block, so a second run on the same
``--out`` is refused naming the holder, and the lock of a killed run is taken over.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from valvectl.app.report import SILENT, Reporter
from valvectl.errors import ConfigError
from valvectl.io.memory import MEMORY_FRACTION, UNKNOWN_MEMORY, available_memory

__all__ = [
    "MEMORY_FRACTION",
    "UNKNOWN_MEMORY",
    "available_memory",
    "check_result_memory",
    "check_out_path",
    "check_workers",
    "run_chunks",
    "Sweep",
    "lookup_u0_star",
]


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB"


def check_result_memory(
    n_u0: int, n_runs: int, *, available: int | None = None, option: str = "--n-runs"
) -> None:
    """ConfigError unless the (nU x n_runs) float64 result fits in MEMORY_FRACTION of
    the available memory (the run would otherwise fill OUT.partial/ for hours and then
    fail, or take the machine down)."""
    need = 8 * int(n_u0) * int(n_runs)
    avail = available_memory() if available is None else available
    if avail is None:
        avail = UNKNOWN_MEMORY
    if need > MEMORY_FRACTION * avail:
        raise ConfigError(
            f"option {option}: {n_runs} x {n_u0} U0: the result (float64) needs "
            f"{_gb(need)}, more than {MEMORY_FRACTION:g} x the {_gb(avail)} of memory "
            f"available; at most {int(MEMORY_FRACTION * avail / (8 * n_u0)):,} per U0 "
            "here (split the sweep over several outputs)"
        )


def check_out_path(out: str | os.PathLike | None, *, option: str = "--out") -> None:
    """ConfigError unless ``out`` (if given) is a file path in an existing, writable
    folder (the output, its lock and its checkpoint go there)."""
    if out is None:
        return
    out = Path(out)
    if out.is_dir() or not out.resolve().parent.is_dir():
        raise ConfigError(f"option {option}: expected a file path in an existing folder", path=out)
    from valvectl.io.atomic import writable_folder

    writable_folder(out.resolve().parent, option=option, create=False)


def check_workers(workers: int | None) -> None:
    if workers is not None and workers < 1:
        raise ConfigError(f"option --workers = {workers}: expected >= 1")


@dataclass
class Sweep:
    """An open sweep: ``executor(func, job, chunks)`` (checkpointed when enabled), where it
    runs, and the checkpoint (None: none)."""

    executor: Callable
    where: str
    checkpoint: Any = None

    def done(self) -> None:
        """Remove the checkpoint: call once the output is written."""
        if self.checkpoint is not None:
            self.checkpoint.remove()


@contextlib.contextmanager
def held_output(out: str | os.PathLike | None, reporter: Reporter = SILENT) -> Iterator[None]:
    """Hold the output lock of ``out`` (nothing when None) for the block."""
    if out is None:
        yield
        return
    from valvectl.io.lock import output_lock

    with output_lock(out, warn=reporter.warn):
        yield


@contextlib.contextmanager
def run_chunks(
    *,
    command: str,
    config: Mapping[str, Any],
    n_chunks: int,
    unit: str,
    out: str | os.PathLike | None,
    checkpoint: bool = True,
    workers: int | None = None,
    scheduler: str | None = None,
    reporter: Reporter = SILENT,
    banner: Callable[[str], str] | None = None,
    chunk_shapes: Callable[[Any], Any] | None = None,
) -> Iterator[Sweep]:
    """Executor for ``workers`` / ``scheduler`` (already resolved), checkpointed in
    ``OUT.partial/`` when ``out`` is given and ``checkpoint`` is on; the lock of ``out``
    is held for the whole block (write the output inside it).

    ``config`` keys the checkpoint (every option that changes a number); ``unit`` names a
    chunk in messages ("chunk", "piece"); ``banner(where)`` is the first message;
    ``chunk_shapes(chunk)`` the shapes of a chunk's result arrays (a saved chunk of
    other shapes is recomputed). On Ctrl-C the number of kept chunks is reported and the
    interrupt re-raised.
    """
    from valvectl.scale.checkpoint import checkpointed, maybe_checkpoint
    from valvectl.scale.executors import open_executor

    # lock first; the executor before the checkpoint (an unreachable scheduler leaves
    # no OUT.partial/ behind)
    with (
        held_output(out, reporter),
        open_executor(workers=workers, scheduler=scheduler) as (ex, where),
        maybe_checkpoint(out, command, config, checkpoint, warn=reporter.warn) as ckpt,
    ):
        if banner is not None:
            reporter.info(banner(where))
        if ckpt is not None:
            if ckpt.discarded:
                reporter.info(f"checkpoint {ckpt.dir}: other parameters; removed, starting fresh")
            elif ckpt.keyless:
                reporter.info(
                    f"checkpoint {ckpt.dir}: left without its key by a killed "
                    "run; removed, starting fresh"
                )
            if ckpt.resumed:
                reporter.info(
                    f"checkpoint {ckpt.dir}: resuming ({ckpt.finished()} {unit}(s) finished)"
                )
            ex = checkpointed(ex, ckpt, shapes=chunk_shapes)
        try:
            yield Sweep(ex, where, ckpt)
        except KeyboardInterrupt:
            if ckpt is not None and ckpt.finished():
                reporter.info(
                    f"interrupted: {ckpt.finished()} of {n_chunks} {unit}s kept "
                    f"in {ckpt.dir}; rerun the same command to resume"
                )
            raise
        if ckpt is not None and (ckpt.reused or ckpt.resumed):
            reporter.info(
                f"resumed: reused {ckpt.reused} of {n_chunks} {unit}s from the checkpoint"
            )


# ------------------------------------------------------------------- U0* lookup
@dataclass(frozen=True)
class U0Star:
    """The threshold ``U0*`` used by a fit, and where it came from."""

    value: float
    source: str


def lookup_u0_star(
    option: float | None, sim_attrs: Mapping[str, Any], *, path: str | os.PathLike | None = None
) -> U0Star:
    """``U0*``: ``--u0-star`` if given, else the ``/sim`` attribute ``U0_star``, else
    computed by :func:`valvectl.sim.threshold.u0_star` from the file's abar, zeta, lambda
    and x_div. ``DataError`` for an unusable attribute, ``ConfigError`` when unknown."""
    from valvectl.errors import DataError

    if option is not None:
        if not (math.isfinite(option) and option > 0):
            raise ConfigError(f"option --u0-star = {option}: expected a number > 0")
        return U0Star(float(option), "--u0-star")
    if "U0_star" in sim_attrs:
        try:
            v = float(sim_attrs["U0_star"])
        except (TypeError, ValueError):
            v = math.nan
        if not (math.isfinite(v) and v > 0):
            raise DataError(
                f"/sim attribute U0_star = {sim_attrs['U0_star']!r} is not a "
                "number > 0 (give --u0-star to override)",
                path=path,
            )
        return U0Star(v, "/sim attribute U0_star")
    from valvectl.sim.threshold import UndecidedError, u0_star

    params, why = sim_params(sim_attrs)
    if params is None:
        raise ConfigError(f"U0* unknown ({why}): give --u0-star")
    try:
        x_div = float(sim_attrs.get("x_div", 1.0))
        v = u0_star(params, x_div=x_div)
    except (TypeError, ValueError, OverflowError, UndecidedError) as exc:
        raise ConfigError(
            f"U0* unknown (valvectl.sim.threshold.u0_star failed: {exc}): give --u0-star"
        ) from None
    return U0Star(v, "valvectl.sim.threshold.u0_star")


def sim_params(attrs: Mapping[str, Any]):
    """``(Params, "")`` from a ``/sim`` group's abar, zeta, lambda, or ``(None, reason)``."""
    from valvectl.sim.model import Params

    vals = {}
    for k in ("abar", "zeta", "lambda"):
        try:
            vals[k] = float(attrs[k])
        except (KeyError, TypeError, ValueError):
            return None, "the simulation file lacks abar/zeta/lambda"
    try:
        return Params(abar=vals["abar"], zeta=vals["zeta"], lam=vals["lambda"]), ""
    except ValueError as exc:
        return None, f"cannot build the simulator parameters ({exc})"
