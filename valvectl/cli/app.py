"""``valvectl`` entry point: the Typer app, global flags and error handling."""

from __future__ import annotations

import os
import sys

import typer

from valvectl import __version__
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
    add_completion=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"valvectl {__version__}")
        raise typer.Exit()


@app.callback()
def _global(
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bars or messages."),
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks on errors."),
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    STATE.quiet = quiet
    STATE.debug = debug


def _register() -> None:
    # Each subsystem registers its commands; imports are light (heavy numerics are
    # imported inside the commands so `valvectl --help` stays fast).
    import importlib

    for mod in ("sim_cmds", "fit_cmds", "sensor_cmds", "video_cmds", "analyze_cmds",
                "bench_cmds", "figures_cmds", "scale_cmds"):
        try:
            m = importlib.import_module(f"valvectl.cli.{mod}")
        except ModuleNotFoundError as exc:
            if exc.name == f"valvectl.cli.{mod}":
                continue
            raise
        m.register(app)
    app.add_typer(synth_app, name="synth")


_register()


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point: run the app with the contract's error behaviour."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        app(args=argv, prog_name="valvectl")
    except ValvectlError as exc:
        if STATE.debug:
            raise
        sys.stderr.write(f"valvectl: error: {exc.format()}\n")
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        sys.stderr.write("valvectl: interrupted (no output written)\n")
        sys.exit(130)
    except Exception as exc:  # noqa: BLE001 - last line of defence, no traceback
        if STATE.debug:
            raise
        sys.stderr.write(
            f"valvectl: internal error: {exc.__class__.__name__}: {exc} (rerun with --debug)\n")
        sys.exit(1)


if __name__ == "__main__":  # pragma: no cover
    main()
