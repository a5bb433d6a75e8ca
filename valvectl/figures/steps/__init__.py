"""Build steps: ``valvectl figures step SCENE.toml STEP`` -> ``build/SCENE/STEP.h5``.

Each step reads its scene (and the artifacts of the steps it lists as ``upstream``),
computes, and writes exactly one HDF5 file atomically. ``code`` lists the source files
of that step only (globs, repository-relative): Make reruns a step when one of them, its
scene or its inputs change, and for nothing else (restyling a plot reruns no step).
"""

from __future__ import annotations

import contextlib
import importlib
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from valvectl.app.report import SILENT, Reporter
from valvectl.errors import ConfigError, ValvectlError

_SIM = ("valvectl/sim/*.py",)
#: the sensor family (valvectl.app.sensors and the modules it uses for that step)
_SENSOR_APP = ("valvectl/app/sensors.py", "valvectl/io/sensors_h5.py", "valvectl/io/h5.py",
               "valvectl/config.py")
_SENSORS = ("valvectl/sensors/*.py", "valvectl/io/logs.py") + _SENSOR_APP
_FITC = ("valvectl/fit/contraction.py", "valvectl/fit/seide.py",
         "valvectl/sensors/*.py") + _SENSOR_APP
_MEASURED = ("valvectl/sensors/spikes.py", "valvectl/sim/params.py",
             "valvectl/fit/seide.py") + _SENSOR_APP
_VIDEO = ("valvectl/video/*.py", "valvectl/video/sources/*.py")
#: the experiment's d needs U0* (threshold) and the cone calibration (params), not the
#: ensemble code
_THRESHOLD = ("valvectl/sim/threshold.py", "valvectl/sim/model.py", "valvectl/sim/params.py",
              "valvectl/config.py")


@dataclass(frozen=True)
class StepSpec:
    """One step kind: which scene kind it applies to and what it depends on."""

    scene_kind: str
    name: str
    module: str          # valvectl.figures.steps.<module>
    func: str
    code: tuple[str, ...]
    upstream: tuple[str, ...] = ()   # steps of the same scene whose output it reads
    doc: str = ""


def _s(kind, name, module, func, code, upstream=(), doc=""):
    own = (f"valvectl/figures/steps/{module}.py", "valvectl/figures/steps/_common.py",
           "valvectl/figures/scenes.py")
    return StepSpec(kind, name, module, func, tuple(code) + own, tuple(upstream), doc)


STEPS: dict[tuple[str, str], StepSpec] = {(s.scene_kind, s.name): s for s in [
    _s("model", "equilibria", "model", "equilibria", _SIM + ("valvectl/config.py",),
       doc="U0*, the saddle-node, x+-(U0), the SI calibration, the cone's omega and p_s"),
    _s("model", "phase", "model", "phase", _SIM,
       doc="phase portraits: basin of x-, separatrix, below and at U0*"),
    _s("waits", "sim", "waits", "sim", _SIM + ("valvectl/cli/sim_cmds.py",),
       doc="valvectl simulate at U0 = U0* (1 + d)"),
    _s("waits", "fit", "waits", "fit", ("valvectl/fit/frechet.py", "valvectl/cli/fit_cmds.py"),
       upstream=("sim",), doc="valvectl fit-wait"),
    _s("waits", "laminar", "waits", "laminar", _SIM, doc="noise-free t_wait(d), dense"),
    _s("paths", "paths", "paths", "paths", _SIM, doc="x(tau) per U0, noise level, repeat"),
    _s("spike_model", "scan", "spikes", "scan", _SIM + ("valvectl/cli/sim_cmds.py",),
       doc="valvectl spike-scan: Delta_c(U0) and the (U0, Delta) map"),
    _s("spike_model", "response", "spikes", "response", _SIM,
       doc="single-spike responses x(tau)"),
    _s("spike_log", "sensors", "sensors", "ingest", _SENSORS, doc="valvectl ingest"),
    _s("spike_log", "spikes", "spikes", "measured", _SIM + _MEASURED,
       upstream=("sensors",), doc="measured spikes: base flow, amplitudes, collapse"),
    _s("pq", "sensors", "sensors", "ingest", _SENSORS, doc="valvectl ingest"),
    _s("pq", "fit", "sensors", "fit_c", _FITC, upstream=("sensors",), doc="valvectl fit-c"),
    _s("video_set", "videos", "video", "render", ("valvectl/synth/video.py",
                                                 "valvectl/io/images.py"),
       doc="render the synthetic videos (build/SCENE/videos/*.avi) and their truth"),
    _s("video_set", "analysis", "video", "analyze", _VIDEO, upstream=("videos",),
       doc="segment every run (valvectl.video.analyze, as analyze-video)"),
    _s("waits_experiment", "closure", "waits_experiment", "closure",
       _VIDEO + _THRESHOLD + ("valvectl/io/tables.py",),
       doc="closure time of every trial video (analyze-video), omega t_wait, d from Q"),
]}


def steps_for(kind: str) -> list[StepSpec]:
    return [s for (k, _), s in STEPS.items() if k == kind]


@dataclass(frozen=True)
class StepContext:
    """Where a step reads and writes, and how it talks back (``reporter``: messages and
    warnings of the application layer; silent by default)."""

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
    """Run ``step`` of the scene file; returns the output path."""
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
    fn: Callable = getattr(importlib.import_module(f"valvectl.figures.steps.{spec.module}"),
                           spec.func)
    # folders the output's atomic write will create (BUILD/, BUILD/SCENE/): a failed
    # step must not leave them behind empty
    created = [d for d in (out_p.parent, *out_p.parent.parents) if not d.exists()]
    try:
        with _final_paths_on_stderr(out_p):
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


class _StderrAlias:
    """``sys.stderr`` with the hidden temporary of ``out`` (``.NAME.HOST-PID.XXXX.tmpSFX``,
    see :mod:`valvectl.io.atomic`) written as ``out`` itself: the commands a step runs
    in-process (``ingest ... -> OUT``) write to that temporary, the user asked for ``out``."""

    def __init__(self, stream, out: Path):
        import re

        self._stream = stream
        self._out = str(out)
        parent = str(out.parent) + os.sep if str(out.parent) not in ("", ".") else ""
        self._re = re.compile(
            rf"(?:{re.escape(str(out.parent.resolve()) + os.sep)}|{re.escape(parent)})?"
            rf"\.{re.escape(out.name)}\.[^\s/]+\.tmp{re.escape(out.suffix)}(?!\.partial)")

    def write(self, text: str) -> int:
        self._stream.write(self._re.sub(lambda _m: self._out, text))
        return len(text)

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


@contextlib.contextmanager
def _final_paths_on_stderr(out: Path) -> Iterator[None]:
    import sys

    saved = sys.stderr
    sys.stderr = _StderrAlias(saved, out)
    try:
        yield
    finally:
        sys.stderr = saved
