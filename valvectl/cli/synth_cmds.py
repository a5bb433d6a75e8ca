"""``valvectl synth ...``: synthetic data with exact ground truth.

:func:`register` adds the generators to the ``synth`` sub-app
(``valvectl.cli._common.synth_app``): ``logs`` (sensor logs, :mod:`valvectl.app.sensors`),
``video`` and ``waits`` (:mod:`valvectl.app.video`), ``trials``
(:mod:`valvectl.app.identify`). Option help: the ``Options:`` block of each docstring.
"""

from __future__ import annotations

from pathlib import Path

import typer

from valvectl.cli._common import O, choice, info, register, reporter
from valvectl.synth import LOG_KINDS as KINDS

#: the scenarios of ``synth logs`` as a command-line choice
LogKind = choice("LogKind", *KINDS)


_OUT, _SEED_MR = "Output folder.", "Random seed (model noise and rendering)."


#: valvectl.synth.video.KINDS and "all"
VideoKind = choice("VideoKind", "all", "oscillation", "closure", "everted", "leaks")
Format = choice("Format", "auto", "avi", "tiff", "both")
Preset = choice("Preset", "sample", "bench")


def register_all(synth_app: typer.Typer) -> None:
    """Add the ``synth`` generators of this module to ``synth_app``."""
    register(synth_app, synth_logs, synth_video, synth_waits, synth_trials, prefix="synth_")


def synth_logs(
    out: Path = O(..., "--out", help=_OUT),
    seed: int = O(0, "--seed", min=0, max=2**63 - 1),
    kind: list[LogKind] = O(None, "--kind", help="Scenario(s) (repeatable); default: all."),
    rig: Path = O(None, "--rig"),
    rate: float = O(50.0, "--rate", help="Sample rate, Hz."),
    duration_scale: float = O(1.0, "--duration-scale", help="Scale every scenario's duration."),
    clean: bool = O(False, "--clean", help="No damage (clean logs)."),
    exact: bool = O(False, "--exact-form", help="Use the SI's exact (r_o/r_b)^4 form, not Eq. 1."),
) -> None:
    """Synthetic Arduino logs with exact ground truth through a rig's calibration, damaged
    like real serial captures: rigid cone (C=0.61 impinging, 0.74 forward), soft-cone ramp
    with buckling and eversion (Fig. 3a), noise-injected ramp with coaptation, secondary
    folds and breakdown (Fig. 3b), spike sequences (SI), split p/Q files. Writes KIND.log,
    KIND.truth.csv.gz (per well-formed line: line_number, t_s, t_since_trigger_s, segment,
    p_Pa, Q_mL_s, clipped), KIND.truth.json (scalars: C, p*, Q*, p_break, ...), rig.toml
    and SHA256SUMS.

    Example: valvectl synth logs --out sample_data/logs --seed 0 --rate 25

    Options:
      --rig: Rig TOML (default: the sample data's rig, configs/rig.toml).
    """
    from valvectl.app.sensors import synth_logs as run

    run(
        out,
        kinds=[str(k) for k in kind or ()],
        seed=seed,
        rig=rig,
        rate=rate,
        duration_scale=duration_scale,
        clean=clean,
        exact=exact,
        reporter=reporter(),
    )


def synth_video(
    out: Path = O(..., "--out", help=_OUT),
    seed: int = O(0, "--seed", min=0, max=2**32 - 1),
    kind: VideoKind = O(VideoKind.all, "--kind", help="Which scenes to render."),
    fmt: Format = O(Format.auto, "--format"),
    n_frames: int = O(None, "--n-frames", min=2, max=100000),
) -> None:
    """Render synthetic orifice videos with exact ground truth (area and dS per frame, from
    the rendered shape itself): mode-3 oscillation (amplitude grows with flow rate),
    buckling and collapse into a three-armed coaptation slit, eversion, leak channels;
    uneven backlight, glare, LED flicker, blur, noise, tracers; bright and dark polarity;
    MJPG AVI (8-bit) and TIFF stacks. Writes NAME.avi|.tif, NAME.truth.csv,
    NAME.scene.json and SHA256SUMS in DIR.

    Example: valvectl synth video --out sample_data/video --seed 1

    Options:
      --seed: Random seed (everything follows from it).
      --format: auto (AVI for 8-bit, TIFF for 16-bit), avi, tiff, both.
      --n-frames: Frames per video (default 200).
    """
    from valvectl.app.video import synth_videos

    r = synth_videos(
        out, seed=seed, kind=kind.value, fmt=fmt.value, n_frames=n_frames, reporter=reporter()
    )
    info(f"wrote {len(r.files)} files to {out}")


def synth_waits(
    out: Path = O(..., "--out", help=_OUT),
    seed: int = O(2, "--seed", min=0, max=2**40 - 1, help=_SEED_MR),
    cone_a10: Path = O(None, "--cone-a10"),
    cone_a20: Path = O(None, "--cone-a20"),
) -> None:
    """A synthetic waiting-time experiment (Fig. 4c's measured points): for two cones and a
    few flow rates each, every trial's waiting time is one run of the paper's noisy
    oscillator (OU noise, the waits scene's parameters) converted to seconds with the
    cone's omega, rendered as a small closure video (flow starts at frame 0; the orifice
    follows the run's x(t) and snaps into a coaptation slit at t_wait). Writes NAME.avi per
    trial, trials.csv (truth), truth.json, README.md and SHA256SUMS in DIR; the same seed
    gives identical files (valvectl.synth.waits).

    Example: valvectl synth waits --out sample_data/waits --seed 2

    Options:
      --cone-a10: Cone file of the first cone (omega ~ 2.66 /s; default: the packaged copy
        of configs/cone_alpha10.toml).
      --cone-a20: Cone file of the second cone (omega ~ 6.45 /s; default: the packaged copy
        of configs/cone_alpha20_fig4c.toml).
    """
    from valvectl.app.video import synth_waits as run

    r = run(out, seed=seed, cone_a10=cone_a10, cone_a20=cone_a20, reporter=reporter())
    info(f"wrote {r.n_items} trials to {out}")


def synth_trials(
    out: Path = O(..., "--out", help=_OUT),
    seed: int = O(3, "--seed", min=0, max=2**40 - 1, help=_SEED_MR),
    preset: Preset = O(Preset.sample, "--preset"),
    cone: Path = O(Path("configs/cone_alpha10.toml"), "--cone"),
    sigma: float = O(None, "--sigma", min=0.0, max=0.5),
) -> None:
    """Synthetic identification trials with known truth: videos whose orifice contracts
    uniformly by h = r_o x(omega (t - t0)) from one run of Eq. 3 with OU flow noise
    (imaging effects of synth video), a trial table trials.csv (video, Q_mL_s, t0_s) for
    identify, truth.json (parameters, U0*, x(t) per frame, closure frames), README.md and
    SHA256SUMS. The same seed gives identical files (valvectl.synth.trials).

    Example: valvectl synth trials --out sample_data/trials --seed 3

    Options:
      --preset: sample: 6 trials x 120 frames, 80 px (git); bench: 7 trials x 500 frames,
        240 px.
      --cone: Cone file (r_b, L: flows of the trials).
      --sigma: OU flow noise RMS/U0 (default: the preset's 0.02).
    """
    from valvectl.app.identify import synth_trials as run

    r = run(out, seed=seed, preset=preset.value, cone=cone, sigma=sigma, reporter=reporter())
    info(
        f"wrote {r.n_trials} trials to {out} (U0* = {r.u0_star:.4f}, Q* = {r.q_star_mL_s:.3f} mL/s)"
    )
