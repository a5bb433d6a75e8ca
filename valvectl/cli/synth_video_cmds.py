"""``valvectl synth video`` and ``valvectl synth waits``: parse, call
:mod:`valvectl.app.video`, print. (To be folded into the cli synth module.)"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path

import typer

from valvectl.cli._common import info, reporter, synth_app

_SYNTH_HELP = (
    "Render synthetic orifice videos with exact ground truth (area and dS per frame, from "
    "the rendered shape itself): mode-3 oscillation (amplitude grows with flow rate), "
    "buckling and collapse into a three-armed coaptation slit, eversion, leak channels; "
    "uneven backlight, glare, LED flicker, blur, noise, tracers; bright and dark polarity; "
    "MJPG AVI (8-bit) and TIFF stacks. Writes NAME.avi|.tif, NAME.truth.csv, "
    "NAME.scene.json and SHA256SUMS in DIR.\n\n"
    "Example: valvectl synth video --out sample_data/video --seed 1"
)
_SYNTH_WAITS_HELP = (
    "A synthetic waiting-time experiment (Fig. 4c's measured points): for two cones and a "
    "few flow rates each, every trial's waiting time is one run of the paper's noisy "
    "oscillator (OU noise, the waits scene's parameters) converted to seconds with the "
    "cone's omega, rendered as a small closure video (flow starts at frame 0; the orifice "
    "follows the run's x(t) and snaps into a coaptation slit at t_wait). Writes NAME.avi "
    "per trial, trials.csv (truth), truth.json, README.md and SHA256SUMS in DIR; the same "
    "seed gives identical files (valvectl.synth.waits).\n\n"
    "Example: valvectl synth waits --out sample_data/waits --seed 2"
)


class Kind(StrEnum):  # valvectl.synth.video.KINDS and "all"
    all = "all"
    oscillation = "oscillation"
    closure = "closure"
    everted = "everted"
    leaks = "leaks"


class Format(StrEnum):
    auto = "auto"
    avi = "avi"
    tiff = "tiff"
    both = "both"


def synth_video(
    out: Path = typer.Option(..., "--out", help="Output folder."),
    seed: int = typer.Option(0, "--seed", min=0, max=2**32 - 1,
                             help="Random seed (everything follows from it)."),
    kind: Kind = typer.Option(Kind.all, "--kind", help="Which scenes to render."),
    fmt: Format = typer.Option(Format.auto, "--format",
                               help="auto (AVI for 8-bit, TIFF for 16-bit), avi, tiff, both."),
    n_frames: int = typer.Option(None, "--n-frames", min=2, max=100000,
                                 help="Frames per video (default 200)."),
) -> None:
    from valvectl.app.video import synth_videos

    r = synth_videos(out, seed=seed, kind=kind.value, fmt=fmt.value, n_frames=n_frames,
                     reporter=reporter())
    info(f"wrote {len(r.files)} files to {out}")


def synth_waits(
    out: Path = typer.Option(..., "--out", help="Output folder."),
    seed: int = typer.Option(2, "--seed", min=0, max=2**40 - 1,
                             help="Random seed (model noise and rendering)."),
    cone_a10: Path = typer.Option(None, "--cone-a10",
                                  help="Cone file of the first cone (omega ~ 2.66 /s; "
                                  "default: the packaged copy of configs/cone_alpha10.toml)."),
    cone_a20: Path = typer.Option(None, "--cone-a20",
                                  help="Cone file of the second cone (omega ~ 6.45 /s; "
                                  "default: the packaged copy of "
                                  "configs/cone_alpha20_fig4c.toml)."),
) -> None:
    from valvectl.app.video import synth_waits as run

    r = run(out, seed=seed, cone_a10=cone_a10, cone_a20=cone_a20, reporter=reporter())
    info(f"wrote {r.n_items} trials to {out}")


def register(app: typer.Typer) -> None:
    synth_app.command("video", help=_SYNTH_HELP)(synth_video)
    synth_app.command("waits", help=_SYNTH_WAITS_HELP)(synth_waits)
