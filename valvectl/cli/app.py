"""``valvectl`` entry point: the Typer app, global flags and error handling."""

from __future__ import annotations

import os
import sys

import typer

try:  # Typer >= 0.22 vendors click as typer._click
    from typer._click import exceptions as _cx
except ImportError:  # pragma: no cover - older Typer uses click itself
    from click import exceptions as _cx

from valvectl.cli import (
    analyze_cmds,
    bench_cmds,
    figures_cmds,
    fit_cmds,
    sensor_cmds,
    sim_cmds,
    synth_cmds,
    video_cmds,
)
from valvectl.cli._common import STATE, synth_app
from valvectl.errors import ValvectlError

app = typer.Typer(
    name="valvectl",
    help=(
        "Soft-valve experiment pipeline: ingest Arduino pressure/flow logs, analyse "
        "high-speed video of the orifice, fit the p-Q relation and waiting times, and "
        "simulate the paper's stochastic oscillator (dimensionless x = h/r_o, "
        "tau = omega t, U = u/(omega L))."
    ),
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help printed as written: A:B:N, valvectl[dask]
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        from valvectl import __version__

        typer.echo(f"valvectl {__version__}")
        raise typer.Exit()


@app.callback()
def _global(
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bars or messages."),
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks on errors."),
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    STATE.quiet = quiet
    STATE.debug = debug


# The command modules, each with ``register_all(app)`` adding its commands. Imported
# explicitly: an import error is a bug and fails loudly. Their imports are light (heavy
# numerics are imported inside the commands, so `valvectl --help` stays fast).
COMMAND_MODULES = (
    sim_cmds,
    fit_cmds,
    sensor_cmds,
    video_cmds,
    analyze_cmds,
    bench_cmds,
    figures_cmds,
)

for _m in COMMAND_MODULES:
    _m.register_all(app)
synth_cmds.register_all(synth_app)
# ``valvectl synth ...``: the one place the synth sub-app is added
app.add_typer(synth_app, name="synth")


def _is_interrupt(exc: BaseException) -> bool:
    """Ctrl-C, also when it surfaces wrapped (numba kernels re-raise it as SystemError)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt | typer.Abort):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point: run the app with the contract's error behaviour.

    Usage errors exit 2 (click's message), :class:`ValvectlError` exits with its code and
    a one-line message, Ctrl-C exits 130; no traceback unless ``--debug``.
    """
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        code = app(args=argv, prog_name="valvectl", standalone_mode=False)
    except typer.Exit as exc:
        code = exc.exit_code
    except _cx.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except ValvectlError as exc:
        if STATE.debug:
            raise
        sys.stderr.write(f"valvectl: error: {exc.format()}\n")
        sys.exit(exc.exit_code)
    except BaseException as exc:  # noqa: BLE001 - last line of defence, no traceback
        if isinstance(exc, SystemExit):
            raise
        if _is_interrupt(exc):
            sys.stderr.write("valvectl: interrupted (no output written)\n")
            sys.exit(130)
        if STATE.debug:
            raise
        sys.stderr.write(
            f"valvectl: internal error: {exc.__class__.__name__}: {exc} (rerun with --debug)\n"
        )
        sys.exit(1)
    code = code if isinstance(code, int) else 0
    if code == 130:  # Typer turns Ctrl-C inside a command into exit code 130
        sys.stderr.write("valvectl: interrupted (no output written)\n")
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    main()
