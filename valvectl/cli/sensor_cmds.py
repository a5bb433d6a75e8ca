"""Sensor commands: ``ingest``, ``fit-c`` and ``noise`` (``synth logs`` is in
:mod:`valvectl.cli.synth_cmds`).

Parse the options, call :mod:`valvectl.app.sensors`, write through
:mod:`valvectl.io.sensors_h5`, print a summary on stderr or one JSON object on stdout.
"""

from __future__ import annotations

from pathlib import Path

import typer

from valvectl.cli._common import emit_json, info, reporter
from valvectl.fit.seide import SeideForm

_INGEST_HELP = (
    "Read Arduino serial logs (CSV text) and write calibrated, synchronised sensor data: "
    "/sensors/t (s), /sensors/p (Pa), /sensors/Q (mL/s), clipping flags, and every "
    "unused line in /sensors/rejected.\n\n"
    "Example: valvectl ingest sample_data/logs/rigid.log --rig sample_data/logs/rig.toml "
    "--out build/rigid_sensors.h5"
)


def ingest(
    logs: list[Path] = typer.Argument(..., help="Log file(s): one recording, in order; or "
                                      "separate pressure and flow logs on one clock."),
    rig: Path = typer.Option(..., "--rig", help="Rig TOML (columns, calibration)."),
    out: Path = typer.Option(..., "--out", help="Output HDF5."),
    json_out: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    from valvectl.app.sensors import ingest as run
    from valvectl.io.sensors_h5 import write_sensors

    r = run(logs, rig=rig, reporter=reporter())
    write_sensors(out, r.result, r.provenance())
    if json_out:
        emit_json({**r.summary(), "out": str(out)})
    info(f"ingest: {r.result.summary()} -> {out}")


# --------------------------------------------------------------------------- fit-c
_FITC_HELP = (
    "Split the p-Q record into branches (forward, impinging, everted, coaptation and its "
    "sub-branches) and fit Eq. 1, Q = sqrt(2) C S sqrt(|p|/rho), per branch with a 95% "
    "block-jackknife interval (C S for coaptation), the buckling point (p*, Q*), p_break, "
    "the Seide pressure p_s, the Gorlin EOA, and p_bar, Q_bar for Fig. 3c.\n\n"
    "Example: valvectl fit-c build/rigid_sensors.h5 --cone configs/cone_rigid.toml --json"
)


def fit_c(
    sensors: Path = typer.Argument(..., help="Output of `valvectl ingest`."),
    cone: Path = typer.Option(..., "--cone", help="Cone TOML (geometry, material, fluid)."),
    out: Path = typer.Option(None, "--out", help="Write branches, fits and p_bar, Q_bar."),
    json_out: bool = typer.Option(False, "--json", help="Print results as one JSON object."),
    exact: bool = typer.Option(False, "--exact-form",
                               help="SI's exact form with the (r_o/r_b)^4 term."),
    seide_form: SeideForm = typer.Option(
        SeideForm.as_written, "--seide-form",
        help="Reading of the Seide formula for p_s: as_written (759 Pa for the alpha=20 "
             "cone) | annulus (242) | annulus_nu0 (209); written = as_written; "
             "docs/sensors.md."),
    area_mm2: float = typer.Option(None, "--area-mm2",
                                   help="Orifice area S for C (default: pi r_o^2 of the cone)."),
    window_s: float = typer.Option(0.1, "--window-s", help="Jump-detection window, s."),
    jump_log: float = typer.Option(0.25, "--jump-log",
                                   help="Jump threshold on log conductance (0.25 = 28%)."),
    p_floor: float = typer.Option(2.0, "--p-floor", help="|p| below this is rest, Pa."),
    q_floor: float = typer.Option(0.3, "--q-floor", help="|Q| below this is rest, mL/s."),
    n_blocks: int = typer.Option(20, "--n-blocks", min=3, help="Jackknife blocks per branch."),
) -> None:
    from valvectl.app.sensors import fit_c as run

    r = run(sensors, cone=cone, exact=exact, seide_form=seide_form, area_mm2=area_mm2,
            window_s=window_s, jump_log=jump_log, p_floor=p_floor, q_floor=q_floor,
            n_blocks=n_blocks, reporter=reporter())
    res = r.results
    if out is not None:
        from valvectl.io.sensors_h5 import write_pq

        write_pq(out, r.fit, r.provenance(), p_s_form=r.seide_form, results=res)
    if json_out:
        emit_json(res)
        return
    lines: list[str] = []  # the table goes through info(): silent with -q
    w, br = lines.append, r.fit.branches
    w(f"{'branch':<14}{'n':>7}{'C':>9}{'95% interval':>20}{'C S mm^2':>11}"
      f"{'EOA cm^2':>10}\n")
    for n, fb in r.fit.fits.items():
        w(f"{n:<14}{fb.n:>7}{fb.C:>9.4f}   [{fb.C_lo:.4f}, {fb.C_hi:.4f}]"
          f"{fb.CS_mm2:>11.2f}{fb.EOA_cm2:>10.3f}\n")
    if br.p_star is not None:
        w(f"buckling at t = {br.t_star:.3f} s: p* = {br.p_star:.1f} Pa, "
          f"Q* = {br.Q_star:.2f} mL/s (spike {br.p_spike:.1f} Pa)\n")
    if br.p_break is not None:
        w(f"breakdown at t = {br.t_break:.3f} s: p_break = {br.p_break:.1f} Pa\n")
    if r.p_s_variants is not None:
        v = r.p_s_variants
        w(f"Seide p_s = {r.fit.p_s:.1f} Pa ({r.seide_form}; as_written "
          f"{v['as_written']:.0f}, annulus {v['annulus']:.0f}, "
          f"annulus_nu0 {v['annulus_nu0']:.0f})\n")
    info("".join(lines).rstrip("\n"))


# --------------------------------------------------------------------------- noise
_NOISE_HELP = (
    "Flow-noise RMS (relative to the mean) and correlation time in a steady window, and "
    "with --cone the simulator's units (U0 = u0/(omega L), u0 = Q/(pi r_b^2), tau_c in "
    "omega t), so that `simulate --sigma --tau-c` can be driven by measured noise.\n\n"
    "Example: valvectl noise build/spikes.h5 --window 1.6:2.9 --cone "
    "configs/cone_alpha20.toml --json"
)


def noise(
    sensors: Path = typer.Argument(..., help="Output of `valvectl ingest`."),
    window: str = typer.Option(..., "--window", help="A:B, seconds on /sensors/t."),
    cone: Path = typer.Option(None, "--cone", help="Cone TOML for dimensionless units."),
    json_out: bool = typer.Option(False, "--json", help="Print results as one JSON object."),
    no_detrend: bool = typer.Option(False, "--no-detrend",
                                    help="Keep a linear trend in the fluctuations."),
) -> None:
    from valvectl.app.sensors import noise as run
    from valvectl.app.sensors import parse_window

    r = run(sensors, window=parse_window(window), cone=cone, detrend=not no_detrend,
            reporter=reporter())
    st, (a, b) = r.stats, r.window
    if json_out:
        emit_json(st)
        return
    msg = (f"window {a}:{b} s, {st['n']} samples: Q = {st['Q_mean']:.3f} mL/s, "
           f"RMS {st['Q_std']:.3f} mL/s (sigma_rel {st['sigma_rel']:.4f}), "
           f"tau_c {st['tau_c_s']:.4f} s (1/e: {st['tau_1e_s']})")
    if r.dimensionless:
        msg += (f"; U0 = {st['U0']:.4f}, tau_c = {st['tau_c']:.4f} (omega "
                f"{st['omega']:.3f} /s)")
    info(msg)


def register(app: typer.Typer) -> None:
    app.command("ingest", help=_INGEST_HELP)(ingest)
    app.command("fit-c", help=_FITC_HELP)(fit_c)
    app.command("noise", help=_NOISE_HELP)(noise)
