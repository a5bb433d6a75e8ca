"""Sensor commands: ``ingest``, ``fit-c`` and ``noise`` (``synth logs`` is in
:mod:`valvectl.cli.synth_cmds`).

Parse the options, call :mod:`valvectl.app.sensors`, write through
:mod:`valvectl.io.sensors_h5`, print a summary on stderr or one JSON object on stdout.
Option help: the ``Options:`` block of each docstring.
"""

from __future__ import annotations

from pathlib import Path

import typer

from valvectl.cli._common import A, O, emit_json, info, register, reporter, values
from valvectl.fit.seide import SeideForm


def register_all(app: typer.Typer) -> None:
    register(app, ingest, fit_c, noise)


def ingest(
    logs: list[Path] = A(...),
    rig: Path = O(..., "--rig", help="Rig TOML (columns, calibration)."),
    out: Path = O(..., "--out", help="Output HDF5."),
    json_out: bool = O(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Read Arduino serial logs (CSV text) and write calibrated, synchronised sensor data:
    /sensors/t (s), /sensors/p (Pa), /sensors/Q (mL/s), clipping flags, and every unused
    line in /sensors/rejected.

    Example: valvectl ingest sample_data/logs/rigid.log --rig sample_data/logs/rig.toml
    --out build/rigid_sensors.h5

    Options:
      LOGS: Log file(s): one recording, in order; or separate pressure and flow logs on one
        clock.
    """
    from valvectl.app.sensors import ingest as run
    from valvectl.io.sensors_h5 import write_sensors

    r = run(logs, rig=rig, reporter=reporter())
    write_sensors(out, r.result, r.provenance())
    if json_out:
        emit_json({**r.summary(), "out": str(out)})
    info(f"ingest: {r.result.summary()} -> {out}")


def fit_c(
    sensors: Path = A(..., help="Output of `valvectl ingest`."),
    cone: Path = O(..., "--cone"),
    out: Path = O(None, "--out", help="Write branches, fits and p_bar, Q_bar."),
    json_out: bool = O(False, "--json", help="Print results as one JSON object."),
    exact: bool = O(False, "--exact-form", help="SI's exact form with the (r_o/r_b)^4 term."),
    seide_form: SeideForm = O(SeideForm.as_written, "--seide-form"),
    area_mm2: float = O(None, "--area-mm2"),
    window_s: float = O(0.1, "--window-s", help="Jump-detection window, s."),
    jump_log: float = O(0.25, "--jump-log"),
    p_floor: float = O(2.0, "--p-floor", help="|p| below this is rest, Pa."),
    q_floor: float = O(0.3, "--q-floor", help="|Q| below this is rest, mL/s."),
    n_blocks: int = O(20, "--n-blocks", min=3, help="Jackknife blocks per branch."),
) -> None:
    """Split the p-Q record into branches (forward, impinging, everted, coaptation and its
    sub-branches) and fit Eq. 1, Q = sqrt(2) C S sqrt(|p|/rho), per branch with a 95%
    block-jackknife interval (C S for coaptation), the buckling point (p*, Q*), p_break,
    the Seide pressure p_s, the Gorlin EOA, and p_bar, Q_bar for Fig. 3c.

    Example: valvectl fit-c build/rigid_sensors.h5 --cone configs/cone_rigid.toml --json

    Options:
      --seide-form: Reading of the Seide formula for p_s: as_written (759 Pa for the
        alpha=20 cone) | annulus (242) | annulus_nu0 (209); written = as_written;
        docs/sensors.md.
      --area-mm2: Orifice area S for C (default: pi r_o^2 of the cone).
      --jump-log: Jump threshold on log conductance (0.25 = 28%).
    """
    kw = values(locals(), "out", "json_out")
    from valvectl.app.sensors import fit_c as run

    r = run(**kw, reporter=reporter())
    if out is not None:
        from valvectl.io.sensors_h5 import write_pq

        write_pq(out, r.fit, r.provenance(), p_s_form=r.seide_form, results=r.results)
    emit_json(r.results) if json_out else info(r.as_table())


def noise(
    sensors: Path = A(..., help="Output of `valvectl ingest`."),
    window: str = O(..., "--window", help="A:B, seconds on /sensors/t."),
    cone: Path = O(None, "--cone", help="Cone TOML for dimensionless units."),
    json_out: bool = O(False, "--json", help="Print results as one JSON object."),
    no_detrend: bool = O(False, "--no-detrend", help="Keep a linear trend in the fluctuations."),
) -> None:
    """Flow-noise RMS (relative to the mean) and correlation time in a steady window, and
    with --cone the simulator's units (U0 = u0/(omega L), u0 = Q/(pi r_b^2), tau_c in omega
    t), so that `simulate --sigma --tau-c` can be driven by measured noise.

    Example: valvectl noise build/spikes.h5 --window 1.6:2.9 --cone
    configs/cone_alpha20.toml --json
    """
    from valvectl.app.sensors import noise as run
    from valvectl.app.sensors import parse_window

    r = run(
        sensors, window=parse_window(window), cone=cone, detrend=not no_detrend, reporter=reporter()
    )
    emit_json(r.stats) if json_out else info(r.as_text())
