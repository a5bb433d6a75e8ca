"""Shared CLI plumbing: global flags, messages, JSON output, progress bars, the shared
options and :func:`command`, which registers a command with its help texts.

Conventions (contract):
- human output (tables, progress, messages) goes to stderr;
- ``--json`` prints exactly one JSON object on stdout;
- progress bars only when stderr is a terminal and ``--quiet`` is not given.
"""

from __future__ import annotations

import contextlib
import enum
import functools
import inspect
import os
import re
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import typer
from typer.core import TyperCommand

from valvectl.app.options import parse_float_list  # noqa: F401 - re-exported (tests, scenes)

# numpy, rich and valvectl.provenance are imported where used: `valvectl --version`,
# `--help` and the light commands start without them (tests/test_cli_startup.py)

O, A = typer.Option, typer.Argument  # noqa: E741 - short names keep signatures on one line


@dataclass
class State:
    quiet: bool = False
    debug: bool = False


STATE = State()


def new_app(help: str) -> typer.Typer:
    """A Typer (sub-)app with the project's settings: help printed literally (no rich
    markup: ``A:B:N`` and ``valvectl[dask]`` stay as written), ``-h``/``--help``."""
    return typer.Typer(
        help=help,
        no_args_is_help=True,
        rich_markup_mode=None,
        context_settings={"help_option_names": ["-h", "--help"]},
    )


# Sub-application for ``valvectl synth ...`` (cli/synth_cmds.py registers the generators).
synth_app = new_app(
    "Generate synthetic data with exact ground truth (seeded): sensor logs, "
    "videos, waiting-time experiments, identification trials."
)


def _set_quiet(value: bool) -> None:
    if value:
        STATE.quiet = True


@functools.cache
def _quiet_param():
    """``-q/--quiet`` as a click parameter, built by Typer's public API (a one-command app)."""
    tiny = typer.Typer()

    @tiny.command()
    def _q(
        quiet: bool = O(
            False,
            "-q",
            "--quiet",
            callback=_set_quiet,
            expose_value=False,
            help="No progress bars or messages (as `valvectl -q COMMAND`).",
        ),
    ):
        pass

    return typer.main.get_command(tiny).params[0]


class Command(TyperCommand):
    """Every command also takes ``-q/--quiet`` after its name (as before it)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.params.append(_quiet_param())


_ENTRY = re.compile(r"(--[a-z0-9-]+|[A-Z][A-Za-z0-9_.]*): (.*)")


def parse_help_block(block: str) -> dict[str, str]:
    """``--flag: text`` / ``NAME: text`` entries, indented by at most 2; continuation lines
    indented further."""
    helps: dict[str, str] = {}
    key = None
    for line in block.splitlines():
        m = _ENTRY.fullmatch(line.strip())
        if m and len(line) - len(line.lstrip()) <= 2:
            key, helps[m.group(1)] = m.group(1), m.group(2)
        elif key is not None and line.strip():
            helps[key] += " " + line.strip()
    return helps


#: help of the options several commands share, unless the command says otherwise
SHARED_HELP = parse_help_block("""
--abar: alpha L / r_o (alpha in rad).
--zeta: Damping ratio zeta.
--lambda: Nonlinearity scale lambda = ell / r_o.
--x-div: Divergence threshold on x.
--json: Print the results as one JSON object on stdout.
--t-max: Duration in tau (a number, or e.g. '40pi'). Default 40pi = 20 periods.
--seed: Random seed.
--workers: Local worker threads (default: all cores); with --scheduler local: LocalCluster
  worker processes. Results do not depend on it.
--scheduler: Run the chunks on Dask: a scheduler address (tcp://host:8786), 'local' (a
  LocalCluster of processes here) or 'local-threads'; default $DASK_SCHEDULER_ADDRESS, else
  local threads ('none' forces them). Needs valvectl[dask]. Results do not depend on it.
--checkpoint: With --out: keep finished pieces in OUT.partial/ so a rerun resumes
  (written once the run has taken 3 s, and at once on Ctrl-C).
--cone: Cone TOML (geometry, material, fluid).
--out: Output HDF5 (written atomically).
--dpi: Resolution (dots per inch).
--build: Build folder (artifacts).
""")


def command(app: typer.Typer, name: str) -> Callable:
    """Register the decorated function as command ``name`` of ``app``.

    The docstring is the command's help. An option's (argument's) help is its
    ``typer.Option(help=...)``, else the entry ``--flag: text`` (``NAME: text``) of the
    docstring's block after a line ``Options:``, else :data:`SHARED_HELP`. A parameter left
    without help is an error at import (tests/test_cli_help.py walks every command).
    """

    def deco(f: Callable) -> Callable:
        doc, _, block = inspect.cleandoc(f.__doc__ or "").partition("\nOptions:\n")
        helps, used = parse_help_block(block), set()
        for p in inspect.signature(f).parameters.values():
            info = p.default
            if not isinstance(info, typer.models.ParameterInfo) or info.help:
                continue
            names = [d.split("/")[0] for d in info.param_decls or () if d.startswith("--")]
            if isinstance(info, typer.models.ArgumentInfo):
                names = [info.metavar or p.name.upper()]
            info.help = next((h[n] for h in (helps, SHARED_HELP) for n in names if n in h), None)
            if not info.help:
                raise TypeError(f"{f.__qualname__}: no help for parameter {p.name}")
            used.update(names)
        if set(helps) - used:
            raise TypeError(f"{f.__qualname__}: help for unknown {sorted(set(helps) - used)}")
        app.command(name, help=doc, cls=Command)(f)
        return f

    return deco


def register(app: typer.Typer, *funcs: Callable, prefix: str = "") -> None:
    """:func:`command` for each function, named after it (``spike_scan`` -> ``spike-scan``,
    without ``prefix``)."""
    for f in funcs:
        command(app, f.__name__.removeprefix(prefix).replace("_", "-"))(f)


def choice(name: str, *vals: str) -> type[enum.StrEnum]:
    """A fixed set of option values as an Enum (Typer shows and checks the choices)."""
    return enum.StrEnum(name, {v: v for v in vals})


def values(loc: dict[str, Any], *drop: str) -> dict[str, Any]:
    """A command's parameters (``locals()`` as its first statement) as keyword arguments
    of the application function of the same parameter names: Enum choices as their
    values, the names in ``drop`` left out."""
    return {k: v.value if isinstance(v, enum.Enum) else v for k, v in loc.items() if k not in drop}


def _console():
    from rich.console import Console

    return Console(stderr=True, highlight=False, soft_wrap=True)


def _color() -> bool:
    """Colour on stderr: a terminal, and neither NO_COLOR nor TERM=dumb (as rich does)."""
    return (
        sys.stderr.isatty() and not os.environ.get("NO_COLOR") and os.environ.get("TERM") != "dumb"
    )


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
def progress(total: float | None, description: str) -> Iterator[Callable[[float], None]]:
    """Context manager yielding ``advance(n)``; a rich bar (count, elapsed, ETA) on a
    terminal, else a no-op. ``total=None``: unknown length (no ETA)."""
    if not progress_enabled():
        yield lambda n=1: None
        return
    from rich import progress as rp

    with rp.Progress(
        rp.TextColumn("{task.description}"),
        rp.BarColumn(),
        rp.MofNCompleteColumn(),
        rp.TimeElapsedColumn(),
        rp.TimeRemainingColumn(),
        console=_console(),
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=total)
        yield lambda n=1: bar.advance(task, n)


def reporter():
    """The application layer's :class:`~valvectl.app.report.Reporter` for this CLI run:
    messages and warnings on stderr, rich progress bars on a terminal (``--quiet``
    silences messages and bars, never warnings)."""
    from valvectl.app.report import Reporter

    return Reporter(info=info, warn=warn, progress=progress)
