"""``valvectl synth ...``: synthetic data with exact ground truth.

:func:`register` adds the generators to the ``synth`` sub-app
(``valvectl.cli._common.synth_app``): ``logs`` (sensor logs, :mod:`valvectl.app.sensors`).
"""

from __future__ import annotations

import enum
from pathlib import Path

import typer

from valvectl.cli._common import reporter
from valvectl.synth import LOG_KINDS as KINDS

# --------------------------------------------------------------------------- synth logs
_SYNTH_LOGS_HELP = (
    "Synthetic Arduino logs with exact ground truth through a rig's calibration, damaged "
    "like real serial captures: rigid cone (C=0.61 impinging, 0.74 forward), soft-cone "
    "ramp with buckling and eversion (Fig. 3a), noise-injected ramp with coaptation, "
    "secondary folds and breakdown (Fig. 3b), spike sequences (SI), split p/Q files. "
    "Writes KIND.log, KIND.truth.csv.gz (per well-formed line: line_number, t_s, "
    "t_since_trigger_s, segment, p_Pa, Q_mL_s, clipped), KIND.truth.json (scalars: C, "
    "p*, Q*, p_break, ...), rig.toml and SHA256SUMS.\n\n"
    "Example: valvectl synth logs --out sample_data/logs --seed 0 --rate 25"
)

#: the scenarios of ``synth logs`` as a command-line choice
LogKind = enum.StrEnum("LogKind", {k: k for k in KINDS})


def synth_logs(
    out: Path = typer.Option(..., "--out", help="Output folder."),
    seed: int = typer.Option(0, "--seed", min=0, max=2**63 - 1, help="Random seed."),
    kind: list[LogKind] = typer.Option(None, "--kind", help="Scenario(s) (repeatable); "
                                       "default: all."),
    rig: Path = typer.Option(None, "--rig", help="Rig TOML (default: the sample data's "
                             "rig, configs/rig.toml)."),
    rate: float = typer.Option(50.0, "--rate", help="Sample rate, Hz."),
    duration_scale: float = typer.Option(1.0, "--duration-scale",
                                         help="Scale every scenario's duration."),
    clean: bool = typer.Option(False, "--clean", help="No damage (clean logs)."),
    exact: bool = typer.Option(False, "--exact-form",
                               help="Use the SI's exact (r_o/r_b)^4 form, not Eq. 1."),
) -> None:
    from valvectl.app.sensors import synth_logs as run

    run(out, kinds=[str(k) for k in kind or ()], seed=seed, rig=rig, rate=rate,
        duration_scale=duration_scale, clean=clean, exact=exact, reporter=reporter())


def register(synth_app: typer.Typer) -> None:
    """Add the ``synth`` generators of this module to ``synth_app``."""
    synth_app.command("logs", help=_SYNTH_LOGS_HELP)(synth_logs)
