"""Shared CLI plumbing: global flags, messages, JSON output, progress bars,
and parsing helpers for list/range options.

Conventions (contract):
- human output (tables, progress, messages) goes to stderr;
- ``--json`` prints exactly one JSON object on stdout;
- progress bars only when stderr is a terminal and ``--quiet`` is not given.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import typer

from valvectl.errors import ConfigError

if TYPE_CHECKING:
    import numpy as np

# numpy, rich and valvectl.provenance are imported where used: `valvectl --version`,
# `--help` and the light commands start without them (tests/test_cli_startup.py)


@dataclass
class State:
    quiet: bool = False
    debug: bool = False


STATE = State()

# Sub-application for ``valvectl synth ...``; subsystems register their generators.
synth_app = typer.Typer(
    help="Generate synthetic data with exact ground truth (seeded): sensor logs, videos.",
    no_args_is_help=True,
)


def _console():
    from rich.console import Console

    return Console(stderr=True, highlight=False, soft_wrap=True)


def _color() -> bool:
    """Colour on stderr: a terminal, and neither NO_COLOR nor TERM=dumb (as rich does)."""
    return (sys.stderr.isatty() and not os.environ.get("NO_COLOR")
            and os.environ.get("TERM") != "dumb")


def info(msg: str) -> None:
    """A human message on stderr (silent with --quiet); printed literally (no markup,
    no emoji codes; plain text, so a message costs no rich import)."""
    if not STATE.quiet:
        sys.stderr.write(f"{msg}\n")
        sys.stderr.flush()


def warn(msg: str) -> None:
    """A warning on stderr (shown even with --quiet); the message is printed literally,
    ``warning:`` in yellow on a colour terminal."""
    label = "\x1b[33mwarning:\x1b[0m" if _color() else "warning:"
    sys.stderr.write(f"{label} {msg}\n")
    sys.stderr.flush()


def emit_json(obj) -> None:
    """Print one JSON object on stdout (nothing else goes to stdout)."""
    from valvectl.provenance import to_json

    sys.stdout.write(to_json(obj, indent=None) + "\n")
    sys.stdout.flush()


def progress_enabled() -> bool:
    return not STATE.quiet and sys.stderr.isatty()


@contextlib.contextmanager
def progress(total: float, description: str) -> Iterator[Callable[[float], None]]:
    """Context manager yielding ``advance(n)``; a rich bar on a terminal, else no-op."""
    if not progress_enabled():
        yield lambda n=1: None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), TimeRemainingColumn(),
                  console=_console(), transient=True) as bar:
        task = bar.add_task(description, total=total)
        yield lambda n=1: bar.advance(task, n)


#: a START:STOP:N list longer than this is a typo, not a sweep (N float64 in memory)
MAX_LIST_ITEMS = 1_000_000


def parse_float_list(text: str, *, option: str) -> np.ndarray:
    """``"0.3,0.31"`` or ``"START:STOP:N"`` (N points, endpoints included)."""
    import numpy as np

    text = text.strip()
    if not text:
        raise ConfigError(f"option {option} is empty: expected a comma list (0.3,0.31) or "
                          "START:STOP:N")
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ValueError
            a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1:
                raise ValueError
            if n > MAX_LIST_ITEMS:
                raise ConfigError(f"option {option} = {text!r}: N = {n} points; expected "
                                  f"at most {MAX_LIST_ITEMS:,}")
            vals = np.linspace(a, b, n)
        else:
            items = text.split(",")
            if not all(x.strip() for x in items):
                raise ConfigError(f"option {option} = {text!r}: empty item in the comma "
                                  "list (expected e.g. 0.3,0.31)")
            vals = np.array([float(x) for x in items], dtype=float)
    except ValueError:
        raise ConfigError(
            f"option {option} = {text!r}: expected a comma list (0.3,0.31) or START:STOP:N"
        ) from None
    if vals.size == 0 or not np.all(np.isfinite(vals)):
        raise ConfigError(f"option {option} = {text!r}: expected finite numbers")
    return vals


def parse_slice(
    text: str | None, *, option: str = "--frames"
) -> tuple[int | None, int | None, int]:
    """``A:B[:STEP]`` with A, B optional (python slice semantics, STEP >= 1)."""
    if text is None:
        return None, None, 1
    parts = text.split(":")
    if len(parts) not in (2, 3):
        raise ConfigError(f"option {option} = {text!r}: expected A:B or A:B:STEP")
    try:
        a = int(parts[0]) if parts[0].strip() else None
        b = int(parts[1]) if parts[1].strip() else None
        step = int(parts[2]) if len(parts) == 3 and parts[2].strip() else 1
    except ValueError:
        raise ConfigError(f"option {option} = {text!r}: expected integers A:B[:STEP]") from None
    if step < 1:
        raise ConfigError(f"option {option} = {text!r}: STEP must be >= 1")
    return a, b, step


def reporter():
    """The application layer's :class:`~valvectl.app.report.Reporter` for this CLI run:
    messages and warnings on stderr, rich progress bars on a terminal (``--quiet``
    silences messages and bars, never warnings)."""
    from valvectl.app.report import Reporter

    return Reporter(info=info, warn=warn, progress=progress)
