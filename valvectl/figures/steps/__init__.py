"""Build steps: ``valvectl figures step SCENE.toml STEP`` -> ``build/SCENE/STEP.h5``.

Each step reads its scene (and the artifacts of the steps it lists as ``upstream``),
computes, and writes exactly one HDF5 file atomically. :meth:`StepSpec.code_files` are
the source files the step function can execute (computed from its imports): Make reruns
a step when one of them, its scene or its inputs change, and for nothing else
(restyling a plot reruns no step).
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from valvectl.app.report import SILENT, Reporter
from valvectl.errors import ConfigError, ValvectlError


@dataclass(frozen=True)
class StepSpec:
    """One step kind: which scene kind it applies to, the function that runs it."""

    scene_kind: str
    name: str
    module: str          # valvectl.figures.steps.<module>
    func: str
    upstream: tuple[str, ...] = ()   # steps of the same scene whose output it reads
    doc: str = ""

    @property
    def module_name(self) -> str:
        return f"{__name__}.{self.module}"

    def code_files(self) -> tuple[Path, ...]:
        """Source files running this step can execute (its Make prerequisites): the
        step function and :func:`run_step`, and what they use, transitively
        (:mod:`valvectl.figures.codedeps`)."""
        from valvectl.figures.codedeps import files, function_modules

        return files(function_modules(self.module_name, self.func,
                                      also=[(__name__, "run_step")]))


def _s(kind, name, module, func, upstream=(), doc=""):
    return StepSpec(kind, name, module, func, tuple(upstream), doc)


STEPS: dict[tuple[str, str], StepSpec] = {(s.scene_kind, s.name): s for s in [
    _s("model", "equilibria", "model", "equilibria",
       doc="U0*, the saddle-node, x+-(U0), the SI calibration, the cone's omega and p_s"),
    _s("model", "phase", "model", "phase",
       doc="phase portraits: basin of x-, separatrix, below and at U0*"),
    _s("waits", "sim", "waits", "sim", doc="ensemble of waiting times at U0 = U0* (1 + d)"),
    _s("waits", "fit", "waits", "fit", upstream=("sim",),
       doc="Fréchet fits per U0 and the a* + K d^p law (as fit-wait)"),
    _s("waits", "laminar", "waits", "laminar", doc="noise-free t_wait(d), dense"),
    _s("paths", "paths", "paths", "paths", doc="x(tau) per U0, noise level, repeat"),
    _s("spike_model", "scan", "spikes", "scan",
       doc="Delta_c(U0) and the (U0, Delta) map (as spike-scan)"),
    _s("spike_model", "response", "spikes", "response", doc="single-spike responses x(tau)"),
    _s("spike_log", "sensors", "sensors", "ingest", doc="ingest the logs (as ingest)"),
    _s("spike_log", "spikes", "spikes", "measured", upstream=("sensors",),
       doc="measured spikes: base flow, amplitudes, collapse"),
    _s("pq", "sensors", "sensors", "ingest", doc="ingest the logs (as ingest)"),
    _s("pq", "fit", "sensors", "fit_c", upstream=("sensors",), doc="p-Q fits (as fit-c)"),
    _s("video_set", "videos", "video", "render",
       doc="render the synthetic videos (build/SCENE/videos/*.avi) and their truth"),
    _s("video_set", "analysis", "video", "analyze", upstream=("videos",),
       doc="segment every run (valvectl.video.analyze, as analyze-video)"),
    _s("waits_experiment", "closure", "waits_experiment", "closure",
       doc="closure time of every trial video (as analyze-video), omega t_wait, d from Q"),
    _s("pulse", "scan", "pulse", "scan",
       doc="pulse-scan: U0c(A, Omega) of the noise-free model (issue 15, a prediction)"),
    _s("pulse", "phase", "pulse", "phase",
       doc="closure phase with noise near U0c at a heart rate (issue 15)"),
    _s("identify", "identify", "identify", "identify",
       doc="valvectl identify on the trial table: omega, zeta, lambda, abar, U0* (issue 14)"),
    _s("identify", "band", "identify", "band", upstream=("identify",),
       doc="waiting times of the identified model and measured noise (Fig. 4c prediction)"),
]}


def steps_for(kind: str) -> list[StepSpec]:
    return [s for (k, _), s in STEPS.items() if k == kind]


@dataclass(frozen=True)
class StepContext:
    """Where a step reads and writes, and how it talks back: ``reporter`` (a
    :class:`valvectl.app.report.Reporter`; the CLI's for ``valvectl figures step``,
    silent by default) is what a step hands to the application functions it calls."""

    scene_path: Path
    scene_name: str
    build: Path
    out: Path
    reporter: Reporter = SILENT

    def artifact(self, step: str) -> Path:
        """Output of another step of the same scene."""
        return self.build / self.scene_name / f"{step}.h5"

    def require(self, step: str) -> Path:
        p = self.artifact(step)
        if not p.exists():
            from valvectl.errors import DataError

            raise DataError(f"missing upstream artifact (run step '{step}' first: "
                            f"valvectl figures step {self.scene_path} {step})", path=p)
        return p


def scene_name(scene_path: str | os.PathLike) -> str:
    return Path(scene_path).stem


def run_step(scene_path: str | os.PathLike, step: str, *, build: str | os.PathLike = "build",
             out: str | os.PathLike | None = None, reporter: Reporter = SILENT) -> Path:
    """Run ``step`` of the scene file; returns the output path. ``reporter`` gets the
    messages, warnings and progress of what the step runs."""
    from valvectl.figures.scenes import load_scene

    scene_path = Path(scene_path)
    scene = load_scene(scene_path)
    spec = STEPS.get((scene.kind, step))
    if spec is None:
        names = ", ".join(s.name for s in steps_for(scene.kind))
        raise ConfigError(f"scene kind '{scene.kind}' has no step '{step}' (steps: {names})",
                          path=scene_path)
    name = scene_name(scene_path)
    build = Path(build)
    out_p = Path(out) if out is not None else build / name / f"{step}.h5"
    ctx = StepContext(scene_path, name, build, out_p, reporter)
    _refuse_overwriting_inputs(out_p, scene_path, scene, spec, ctx)
    fn: Callable = getattr(importlib.import_module(spec.module_name), spec.func)
    # folders the output's atomic write will create (BUILD/, BUILD/SCENE/): a failed
    # step must not leave them behind empty
    created = [d for d in (out_p.parent, *out_p.parent.parents) if not d.exists()]
    try:
        fn(scene, ctx)
    except ValvectlError as exc:
        _remove_empty(created)
        if exc.path is None:  # an option check of the app layer: the scene's value
            exc.path, exc.where = str(scene_path), f"step {step}"
        raise
    except BaseException:
        _remove_empty(created)
        raise
    return out_p


def _remove_empty(created: list[Path]) -> None:
    for d in created:  # deepest first; stops at the first one still holding something
        try:
            d.rmdir()
        except OSError:
            break


def _refuse_overwriting_inputs(out: Path, scene_path: Path, scene, spec: StepSpec,
                               ctx: StepContext) -> None:
    """ConfigError (exit 2, naming the path) when ``--out`` is a file the step reads: its
    scene, the files the scene names, or an upstream step's artifact."""
    from valvectl.figures.scenes import resolve, scene_files
    from valvectl.io.atomic import refuse_overwriting

    inputs = [scene_path, *(resolve(scene_path, f) for f in scene_files(scene)),
              *(ctx.artifact(u) for u in spec.upstream)]
    refuse_overwriting(out, inputs)
