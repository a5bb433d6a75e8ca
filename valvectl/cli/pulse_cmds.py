"""CLI: ``pulse-scan`` (issue 15) — the critical mean flow under a pulsatile drive.

Thin shell: parse options, call :func:`valvectl.app.pulse.pulse_scan`, print a table
(stderr) or ``--json`` (stdout). Registered from :mod:`valvectl.cli.app`.
"""

from __future__ import annotations

import math
from pathlib import Path

import typer

from valvectl.cli._common import emit_json, parse_float_list, reporter

_T_MAX_HELP = "Duration in tau (a number, or e.g. '40pi'). Default 40pi = 20 periods."


def register(app: typer.Typer) -> None:
    app.command("pulse-scan")(pulse_scan)


def pulse_scan(
    amp: str = typer.Option(..., "--amp", help="Relative pulse amplitudes A (list or "
                            "START:STOP:N), 0 <= A < 1: U = U0 (1 + A sin(Omega tau + phase))."),
    omega: str = typer.Option(..., "--omega", help="Pulse angular frequencies Omega in tau "
                              "units (list or START:STOP:N), > 0."),
    phase: float = typer.Option(0.0, "--phase", help="Phase of the drive at tau = 0 (rad)."),
    abar: float = typer.Option(0.67, "--abar", help="alpha L / r_o."),
    zeta: float = typer.Option(0.28, "--zeta", help="Damping ratio."),
    lam: float = typer.Option(0.311, "--lambda", help="Nonlinearity scale ell/r_o."),
    t_max: str = typer.Option("40pi", "--t-max", help=_T_MAX_HELP),
    dt: float = typer.Option(None, "--dt",
                             help="rk4 step (tau); default min(0.02, 0.5/Omega_max)."),
    x_div: float = typer.Option(1.0, "--x-div", help="Closure threshold on x."),
    tol: float = typer.Option(1e-6, "--tol", help="Relative tolerance of the bisection on U0."),
    scan: int = typer.Option(48, "--scan", min=2, max=100_000,
                             help="Scan points on (0, u0_max] before the bisection (the "
                                  "resolution at which a non-monotone closing set is seen)."),
    u0_max: float = typer.Option(None, "--u0-max", help="Top of the scan; default "
                                 "U0_sn/(1 - A) (every run closes above it)."),
    out: Path = typer.Option(None, "--out", help="Write /pulse/... to this HDF5 (atomic)."),
    workers: int = typer.Option(None, "--workers", min=1, help="Local worker threads "
                                "(default: all cores); results do not depend on it."),
    scheduler: str = typer.Option(None, "--scheduler", help="Dask scheduler address, "
                                  "'local' or 'local-threads' (needs valvectl[dask]); "
                                  "results do not depend on it."),
    chunk_points: int = typer.Option(20, "--chunk-points", min=1, help="(A, Omega) points "
                                     "per piece of work (progress, checkpoints)."),
    checkpoint: bool = typer.Option(True, "--checkpoint/--no-checkpoint",
                                    help="With --out: keep finished pieces in OUT.partial/ "
                                         "so a rerun resumes."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
) -> None:
    """Critical mean flow U0_c(A, Omega) of the noise-free oscillator under a pulsatile flow.

    U0_c: the smallest U0 whose run from rest reaches x_div by t_max (scan, then
    bisection of the first crossing); 'monotone' is false where larger U0 on the scan
    fail to close. docs/pulsatile.md.

    Example: valvectl pulse-scan --amp 0.1,0.2,0.4 --omega 0.25:4:16 --json
    """
    from valvectl.app.pulse import PulseScanConfig
    from valvectl.app.pulse import pulse_scan as _scan
    from valvectl.cli.sim_cmds import _parse_tau
    from valvectl.scale.executors import resolve_scheduler

    cfg = PulseScanConfig(
        amp=tuple(float(v) for v in parse_float_list(amp, option="--amp")),
        omega=tuple(float(v) for v in parse_float_list(omega, option="--omega")),
        abar=abar, zeta=zeta, lam=lam, phase=phase,
        t_max=_parse_tau(t_max, option="--t-max"), dt=dt, x_div=x_div, tol=tol,
        n_scan=scan, u0_max=u0_max, chunk_points=chunk_points)
    rep = reporter()
    res = _scan(cfg, out=out, workers=workers, scheduler=resolve_scheduler(scheduler),
                checkpoint=checkpoint, reporter=rep)
    if json_out:
        emit_json(res.to_json())
        return
    typer.echo(f"U0_star = {res.u0_star:.7f}   U0_saddle_node = {res.u0_saddle_node:.7f}",
               err=True)
    typer.echo(f"{'A':>7} {'Omega':>9} {'U0_c':>11} {'U0_c/U0*':>9}  monotone", err=True)
    for pt in res.points():
        u = pt["U0_c"]
        us = f"{u:11.7f}" if u is not None else f"{'inf':>11}"
        r = f"{u / res.u0_star:9.5f}" if u is not None and math.isfinite(res.u0_star) \
            else f"{'-':>9}"
        typer.echo(f"{pt['amp']:7.4g} {pt['omega']:9.4g} {us} {r}  "
                   f"{'yes' if pt['monotone'] else 'NO'}", err=True)
