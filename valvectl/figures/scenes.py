"""Scene files (``configs/scenes/*.toml``): each figure's parameters as data.

A scene is one experiment or one model set-up (cone, rig, logs, flows, noise, seeds,
counts). Its steps (``valvectl figures step SCENE.toml STEP``) each write one HDF5 under
the build folder; figures only plot those files. A user reproduces a figure with their
own cone or log by editing the scene file, not code.

The ``kind`` key selects the schema; the rest is parsed into frozen dataclasses by
:func:`valvectl.config.from_mapping` (unknown keys / wrong types -> ``ConfigError`` with
the file and the dotted key, exit 2). Relative paths in a scene (logs, rig, cone,
videos, ...) are relative to the scene's ``root`` folder: the scene file's own folder, or
the optional key ``root`` (itself relative to the scene file's folder; the committed
scenes in ``configs/scenes/`` say ``root = "../.."``, the repository), so steps run from
any working directory and from an installed package alike.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from pathlib import Path
from typing import Literal

from valvectl.config import from_mapping, load_toml
from valvectl.errors import ConfigError

TWO_PI = 2.0 * math.pi


def scene_root(scene_path: str | os.PathLike) -> Path:
    """Folder the scene's relative paths are anchored at (see module docstring)."""
    p = Path(scene_path).resolve()
    st = p.stat() if p.is_file() else None
    return _scene_root(p, st.st_mtime_ns if st else 0, st.st_size if st else 0)


@functools.lru_cache(maxsize=64)
def _scene_root(p: Path, _mtime_ns: int, _size: int) -> Path:
    root = load_toml(p).get("root", "") if p.is_file() else ""
    if not isinstance(root, str):
        raise ConfigError(f"key 'root' = {root!r}: expected a string (a folder)", path=p)
    return Path(os.path.normpath(p.parent / root))


# ------------------------------------------------------------------ shared tables
@dataclasses.dataclass(frozen=True)
class Model:
    """The oscillator's dimensionless parameters (SI defaults)."""

    abar: float = 0.67     # alpha L / r_o
    zeta: float = 0.28     # damping ratio
    lam: float = 0.311     # lambda = ell / r_o
    x_div: float = 1.0     # divergence threshold on x

    def _validate(self) -> None:
        if self.lam <= 0 or self.abar < 0 or self.zeta < 0 or self.x_div <= 0:
            raise ValueError("need lam > 0, abar >= 0, zeta >= 0, x_div > 0")

    def params(self):
        from valvectl.sim.model import Params

        return Params(abar=self.abar, zeta=self.zeta, lam=self.lam)


@dataclasses.dataclass(frozen=True)
class NoiseSpec:
    """Flow noise: ``kind`` "ou" (Ornstein-Uhlenbeck, RMS ``sigma`` relative to U0,
    correlation ``tau_c``), "quenched" (one offset of RMS ``sigma`` per run, held) or
    "quenched+ou" (that offset plus OU of RMS ``sigma_ou``); see docs/frechet.md."""

    sigma: float = 0.1
    tau_c: float = 1.33
    kind: Literal["ou", "quenched", "quenched+ou"] = "ou"
    sigma_ou: float = 0.0

    def _validate(self) -> None:
        if self.sigma < 0 or self.tau_c <= 0 or self.sigma_ou < 0:
            raise ValueError("need sigma >= 0, sigma_ou >= 0 and tau_c > 0")
        if self.kind == "quenched+ou" and self.sigma_ou <= 0:
            raise ValueError("kind quenched+ou needs sigma_ou > 0")


def _positive(**values: float) -> None:
    for k, v in values.items():
        if not v > 0:
            raise ValueError(f"{k} must be > 0 (got {v})")


# ------------------------------------------------------------------ kinds
@dataclasses.dataclass(frozen=True)
class _Scene:
    """Keys every scene kind has."""

    #: folder relative paths are anchored at, relative to the scene file's folder
    root: str = dataclasses.field(default="", kw_only=True)


@dataclasses.dataclass(frozen=True)
class SaddleNode:
    u0_max: float = 0.4
    n: int = 401


@dataclasses.dataclass(frozen=True)
class Phase:
    """Phase portraits: panel a at ``u0_below``, panel b at U0*."""

    u0_below: float = 0.25
    x_range: tuple[float, ...] = (-0.25, 0.45)
    y_range: tuple[float, ...] = (-0.35, 0.35)
    grid: int = 161
    t_max: float = 200.0

    def _validate(self) -> None:
        if len(self.x_range) != 2 or len(self.y_range) != 2:
            raise ValueError("x_range and y_range need two numbers [lo, hi]")
        if not 11 <= self.grid <= 801:
            raise ValueError(f"grid must be in 11..801 (got {self.grid})")


@dataclasses.dataclass(frozen=True)
class Calibration:
    """The SI's calibration inputs: hump/final ratio R and the measured U0*."""

    ratio: float = 0.18
    u0_star: float = 0.29


@dataclasses.dataclass(frozen=True)
class ModelScene(_Scene):
    """Noise-free structure: thresholds, x+-(U0), phase portraits, calibration."""

    kind: Literal["model"]
    title: str = ""
    cone: str = ""        # optional: its omega, abar and Seide pressure for the report
    model: Model = dataclasses.field(default_factory=Model)
    saddle_node: SaddleNode = dataclasses.field(default_factory=SaddleNode)
    phase: Phase = dataclasses.field(default_factory=Phase)
    calibration: Calibration = dataclasses.field(default_factory=Calibration)


@dataclasses.dataclass(frozen=True)
class Laminar:
    """Dense noise-free waiting-time curve (Fig. 4c, cyan dashed)."""

    d_min: float = 1e-3
    d_max: float = 2.0
    n: int = 60

    #: at most this many points (each a full noise-free run; 1e11 was a MemoryError)
    N_MAX = 100_000

    def _validate(self) -> None:
        if not (math.isfinite(self.d_min) and math.isfinite(self.d_max)
                and 0 < self.d_min < self.d_max):
            raise ValueError(f"need 0 < d_min < d_max, finite (got d_min = {self.d_min}, "
                             f"d_max = {self.d_max}; the grid is geometric)")
        if not 2 <= self.n <= self.N_MAX:
            raise ValueError(f"n = {self.n}: expected 2 <= n <= {self.N_MAX:,} (each point "
                             "is a noise-free run)")


@dataclasses.dataclass(frozen=True)
class WaitsScene(_Scene):
    """Ensemble of waiting times at distances ``d = (U0 - U0*)/U0*`` (Fig. 4c, SI Fréchet)."""

    kind: Literal["waits"]
    distances: tuple[float, ...]
    title: str = ""
    model: Model = dataclasses.field(default_factory=Model)
    noise: NoiseSpec = dataclasses.field(default_factory=NoiseSpec)
    n_runs: int = 5000
    seed: int = 0
    periods: float = 20.0          # t_max = 2 pi periods (tau)
    dt: float = 0.05
    fit_d_max: float = 0.11        # distances used for the a* + K d^p law
    likelihood: Literal["censored", "diverged", "truncated"] = "censored"  # fit-wait
    laminar: Laminar = dataclasses.field(default_factory=Laminar)

    def _validate(self) -> None:
        _positive(n_runs=self.n_runs, periods=self.periods, dt=self.dt,
                  fit_d_max=self.fit_d_max)
        if not self.distances or min(self.distances) <= -1:
            raise ValueError("distances must be a non-empty list of numbers > -1")

    @property
    def t_max(self) -> float:
        return TWO_PI * self.periods


@dataclasses.dataclass(frozen=True)
class PathsScene(_Scene):
    """A few trajectories x(tau) per U0 and noise level (Fig. 4b, SI x-tau)."""

    kind: Literal["paths"]
    u0: tuple[float, ...]
    sigmas: tuple[float, ...] = (0.1,)
    title: str = ""
    model: Model = dataclasses.field(default_factory=Model)
    tau_c: float = 1.33
    repeats: int = 1
    seed: int = 0
    periods: float = 20.0
    dt: float = 0.05

    def _validate(self) -> None:
        _positive(repeats=self.repeats, periods=self.periods, dt=self.dt, tau_c=self.tau_c)
        if not self.u0 or not self.sigmas:
            raise ValueError("u0 and sigmas must be non-empty lists")

    @property
    def t_max(self) -> float:
        return TWO_PI * self.periods


@dataclasses.dataclass(frozen=True)
class Spike:
    t: float = 16.0        # centre, tau (SI: t = 6 s x omega 2.66 /s)
    width: float = 1.33    # Sigma, tau (0.5 s x omega)


@dataclasses.dataclass(frozen=True)
class Response:
    """Single-spike responses x(tau) (SI spike figure a)."""

    u0: tuple[float, ...] = (0.26, 0.27, 0.28, 0.29)
    delta: float = 0.3


@dataclasses.dataclass(frozen=True)
class SpikeModelScene(_Scene):
    """Critical spike amplitude boundary and the (U0, Delta) map (Fig. 5, SI spikes a).
    ``delta_grid`` is Delta/U0* (the paper's axis)."""

    kind: Literal["spike_model"]
    u0_over_star: tuple[float, ...]
    delta_grid: tuple[float, ...]
    title: str = ""
    model: Model = dataclasses.field(default_factory=Model)
    spike: Spike = dataclasses.field(default_factory=Spike)
    periods: float = 20.0
    dt: float = 0.02
    response: Response = dataclasses.field(default_factory=Response)

    @property
    def t_max(self) -> float:
        return TWO_PI * self.periods


@dataclasses.dataclass(frozen=True)
class SpikeLogScene(_Scene):
    """Measured spike sequences (a log with one run per board reset) (Fig. 5, SI spikes b)."""

    kind: Literal["spike_log"]
    logs: tuple[str, ...]
    rig: str
    cone: str
    title: str = ""
    model: Model = dataclasses.field(default_factory=Model)
    spike_sigma_s: float = 0.5      # Gaussian width of the injected spikes
    min_rise: float = 0.04          # a spike: amplitude > min_rise x Q0
    collapse_drop: float = 0.5      # collapsed: Q after the last spike < (1-drop) Q0


@dataclasses.dataclass(frozen=True)
class PQScene(_Scene):
    """A p-Q record: logs, rig, cone, fit options (Fig. 3a-c, SI Fig. C)."""

    kind: Literal["pq"]
    logs: tuple[str, ...]
    rig: str
    cone: str
    title: str = ""
    seide_form: Literal["written", "annulus", "annulus_nu0"] = "annulus"
    exact_form: bool = False


@dataclasses.dataclass(frozen=True)
class VideoRun:
    """One video: a file (``video``, e.g. in sample_data/video) or a synthetic one
    rendered by the ``videos`` step (``synth`` = oscillation | closure | everted | leaks)."""

    name: str
    flow_mL_s: float
    video: str = ""
    synth: Literal["", "oscillation", "closure", "everted", "leaks"] = ""
    seed: int = 0
    label: str = ""

    def _validate(self) -> None:
        if bool(self.video) == bool(self.synth):
            raise ValueError("give exactly one of video (a file) or synth (a kind)")
        if not self.name.replace("_", "").replace("-", "").isalnum():
            raise ValueError(f"name {self.name!r}: letters, digits, _ and - only")


@dataclasses.dataclass(frozen=True)
class Still:
    """A frame shown with its measured contour (Fig. 2)."""

    run: str
    frame: int
    label: str = ""


@dataclasses.dataclass(frozen=True)
class Render:
    """Parameters of the synthetic videos (valvectl.synth.video.VideoScene)."""

    n_frames: int = 200
    fps: float = 1000.0
    size_px: int = 256
    r0_px: float = 50.0
    tube_radius_px: float = 115.0
    supersample: int = 4
    polarity: Literal["bright", "dark"] = "bright"

    def _validate(self) -> None:
        _positive(n_frames=self.n_frames, fps=self.fps, size_px=self.size_px,
                  r0_px=self.r0_px, supersample=self.supersample)


@dataclasses.dataclass(frozen=True)
class VideoSetScene(_Scene):
    """High-speed videos at several flow rates, segmented (Fig. 1c/f, Fig. 2, Fig. 4a).
    ``runs`` and ``stills`` are arrays of tables (``[[runs]]``)."""

    kind: Literal["video_set"]
    runs: tuple[dict, ...]
    title: str = ""
    cone: str = ""
    tube_scale: bool = True          # mm per px from the tube's inner diameter
    closed_frac: float = 0.1
    render: Render = dataclasses.field(default_factory=Render)
    stills: tuple[dict, ...] = ()

    def _validate(self) -> None:
        if not self.runs:
            raise ValueError("runs must list at least one run")

    def video_runs(self, path=None) -> list[VideoRun]:
        out = [from_mapping(VideoRun, r, path=path, section=f"runs[{i}]")
               for i, r in enumerate(self.runs)]
        names = [r.name for r in out]
        if len(set(names)) != len(names):
            raise ConfigError("runs: names must be unique", path=path)
        return out

    def still_list(self, path=None) -> list[Still]:
        out = [from_mapping(Still, r, path=path, section=f"stills[{i}]")
               for i, r in enumerate(self.stills)]
        names = {r.name for r in self.video_runs(path)}
        for i, st in enumerate(out):
            if st.run not in names:
                raise ConfigError(f"key 'stills[{i}].run' = {st.run!r}: not a run name",
                                  path=path)
        return out


@dataclasses.dataclass(frozen=True)
class ExperimentCone:
    """A cone of the waiting-time experiment: its cone file (omega, L, r_b), plot style."""

    file: str
    label: str = ""
    color: str = "tab:red"


@dataclasses.dataclass(frozen=True)
class WaitTrial:
    """One recorded trial: flow starts at frame 0 of ``video``; ``flow_mL_s`` as set."""

    name: str
    video: str
    cone: str
    flow_mL_s: float

    def _validate(self) -> None:
        if not self.name.replace("_", "").replace("-", "").isalnum():
            raise ValueError(f"name {self.name!r}: letters, digits, _ and - only")
        if not self.flow_mL_s > 0:
            raise ValueError(f"flow_mL_s must be > 0 (impinging flow; got {self.flow_mL_s})")


@dataclasses.dataclass(frozen=True)
class WaitsExperimentScene(_Scene):
    """Measured waiting times (Fig. 4c, red and salmon markers): closure videos of two
    cones at several flows. ``cones`` is a table of tables (``[cones.NAME]``), ``trials``
    an array of tables (``[[trials]]``). ``d = (U0 - U0*)/U0*`` with ``U0 = Q/(pi r_b^2)/
    (omega L)`` from the trial's cone file and ``U0*`` the noise-free threshold of the
    model of ``model_scene`` (the model the points are drawn against). ``truth``
    (optional, a generator's ``trials.csv``) is copied beside the measurement for the
    report; the measurement never reads it."""

    kind: Literal["waits_experiment"]
    cones: dict
    trials: tuple[dict, ...]
    model_scene: str
    title: str = ""
    truth: str = ""
    closed_frac: float = 0.1      # closed when S < closed_frac S_ref (analyze-video)
    synthetic: bool = False       # say so in the figure

    def _validate(self) -> None:
        if not self.trials or not self.cones:
            raise ValueError("cones and trials must be non-empty")
        if not 0 < self.closed_frac < 1:
            raise ValueError(f"closed_frac must be in (0, 1) (got {self.closed_frac})")

    def cone_table(self, path=None) -> dict[str, ExperimentCone]:
        out = {}
        for k, v in self.cones.items():
            out[k] = from_mapping(ExperimentCone, v, path=path, section=f"cones.{k}")
        return out

    def trial_list(self, path=None) -> list[WaitTrial]:
        out = [from_mapping(WaitTrial, r, path=path, section=f"trials[{i}]")
               for i, r in enumerate(self.trials)]
        names = [t.name for t in out]
        if len(set(names)) != len(names):
            raise ConfigError("trials: names must be unique", path=path)
        cones = set(self.cones)
        for i, t in enumerate(out):
            if t.cone not in cones:
                raise ConfigError(f"key 'trials[{i}].cone' = {t.cone!r}: not one of "
                                  f"{', '.join(sorted(cones))} (the [cones.NAME] tables)",
                                  path=path)
        return out


# --- pulsatile flow (issue 15): a prediction of the model, not a figure of the paper
@dataclasses.dataclass(frozen=True)
class PulsePhase:
    """Panel b: closure phase with noise at ``U0 = u0_over_c U0c(amp, Omega)`` for each
    rate in ``bpm`` (``Omega = 2 pi bpm/60/omega`` of the scene's cone)."""

    amp: float = 0.2
    bpm: tuple[float, ...] = (70.0, 15.0)
    u0_over_c: float = 0.98
    n_runs: int = 4000
    seed: int = 1
    dt: float = 0.02

    def _validate(self) -> None:
        _positive(n_runs=self.n_runs, dt=self.dt, u0_over_c=self.u0_over_c)
        if not 0 <= self.amp < 1 or not self.bpm or min(self.bpm) <= 0:
            raise ValueError("need 0 <= amp < 1 and bpm > 0")


@dataclasses.dataclass(frozen=True)
class PulseScene(_Scene):
    """U0c(A, Omega) of the noise-free model under a pulsatile flow (``pulse-scan``) and
    the closure phase with noise (fig6_pulsatile; docs/pulsatile.md)."""

    kind: Literal["pulse"]
    amps: tuple[float, ...]
    cone: str                       # the bpm axis: Omega = 2 pi bpm/60/omega
    title: str = ""
    omega_min: float = 0.05
    omega_max: float = 8.0
    n_omega: int = 40
    periods: float = 20.0           # t_max = 2 pi periods (tau)
    tol: float = 1e-6
    heart_bpm: tuple[float, float] = (60.0, 80.0)   # resting human heart rate (shaded)
    model: Model = dataclasses.field(default_factory=Model)
    noise: NoiseSpec = dataclasses.field(default_factory=NoiseSpec)
    phase: PulsePhase = dataclasses.field(default_factory=PulsePhase)

    def _validate(self) -> None:
        _positive(omega_min=self.omega_min, n_omega=self.n_omega, periods=self.periods,
                  tol=self.tol)
        if not self.omega_max > self.omega_min:
            raise ValueError("need omega_max > omega_min")
        if not self.amps or not all(0 <= a < 1 for a in self.amps):
            raise ValueError("amps must be a non-empty list in [0, 1)")

    @property
    def t_max(self) -> float:
        return TWO_PI * self.periods


# --- identification of the oscillator from trial videos (issue 14, docs/identify.md)
@dataclasses.dataclass(frozen=True)
class IdentifyFit:
    """Options of ``valvectl identify`` (:class:`valvectl.app.identify.IdentifyConfig`);
    ``sigma`` omitted: from the sensors, else estimated from the residuals."""

    observation: Literal["sqrt", "linear"] = "sqrt"
    sigma: float | None = None
    tau_c_s: float = 0.5
    n_boot: int = 60
    seed: int = 0
    closed_frac: float = 0.1

    def _validate(self) -> None:
        _positive(tau_c_s=self.tau_c_s)
        if not 0 < self.closed_frac < 1:
            raise ValueError(f"closed_frac must be in (0, 1) (got {self.closed_frac})")
        if not 0 <= self.n_boot <= 10000:
            raise ValueError(f"n_boot must be in 0..10000 (got {self.n_boot})")


@dataclasses.dataclass(frozen=True)
class IdentifiedBand:
    """The waiting-time ensemble of the *identified* model (a Fig. 4c band predicted from
    the identification): ``U0 = U0*_fit (1 + d)``, the fitted (abar, zeta, lambda), OU
    noise of the fitted ``sigma`` and ``tau_c = omega_fit tau_c_s``."""

    distances: tuple[float, ...] = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.8, 1.5)
    n_runs: int = 2000
    seed: int = 0
    periods: float = 20.0
    dt: float = 0.05

    def _validate(self) -> None:
        _positive(n_runs=self.n_runs, periods=self.periods, dt=self.dt)
        if not self.distances or min(self.distances) <= 0:
            raise ValueError("distances must be a non-empty list of numbers > 0")

    @property
    def t_max(self) -> float:
        return TWO_PI * self.periods


@dataclasses.dataclass(frozen=True)
class IdentifyScene(_Scene):
    """``valvectl identify`` on a trial table with a cone file (step ``identify``) and the
    waiting-time band of the identified model (step ``band``). ``truth`` (optional, a
    generator's ``truth.json``) is for the figure and the report only; the fit never
    reads it."""

    kind: Literal["identify"]
    table: str
    cone: str
    title: str = ""
    truth: str = ""
    synthetic: bool = False
    fit: IdentifyFit = dataclasses.field(default_factory=IdentifyFit)
    band: IdentifiedBand = dataclasses.field(default_factory=IdentifiedBand)

    def input_files(self, path) -> list[str]:
        """The videos (and sensors files) the trial table names, relative to the root."""
        from valvectl.io.trial_table import read_trial_table

        root = scene_root(path)
        out = []
        for r in read_trial_table(resolve(path, self.table)):
            for f in (r.video, r.sensors):
                if f is not None:
                    out.append(os.path.relpath(Path(f).resolve(), root.resolve()))
        return out


KINDS = {"model": ModelScene, "waits": WaitsScene, "paths": PathsScene,
         "spike_model": SpikeModelScene, "spike_log": SpikeLogScene, "pq": PQScene,
         "video_set": VideoSetScene, "waits_experiment": WaitsExperimentScene,
         "pulse": PulseScene, "identify": IdentifyScene}

Scene = (ModelScene | WaitsScene | PathsScene | SpikeModelScene | SpikeLogScene | PQScene
         | VideoSetScene | WaitsExperimentScene | PulseScene | IdentifyScene)


def scene_from_mapping(data, *, path: str | os.PathLike | None = None) -> Scene:
    """Validate a parsed scene table (``kind`` selects the schema)."""
    if not isinstance(data, dict):
        raise ConfigError("a scene must be a table", path=path)
    kind = data.get("kind")
    if kind not in KINDS:
        raise ConfigError(f"key 'kind' = {kind!r}: expected one of {', '.join(KINDS)}",
                          path=path)
    scene = from_mapping(KINDS[kind], data, path=path)
    if isinstance(scene, VideoSetScene):
        scene.still_list(path)  # validate the run and still tables now
    if isinstance(scene, WaitsExperimentScene):
        scene.cone_table(path)  # validate the cone and trial tables now
        scene.trial_list(path)
    return scene


def load_scene(path: str | os.PathLike) -> Scene:
    """Load and validate ``configs/scenes/NAME.toml``."""
    return scene_from_mapping(load_toml(path), path=path)


def scene_files(scene, path: str | os.PathLike | None = None) -> list[str]:
    """Input files a scene names (logs, rig, cone, ...), as written (relative to the
    scene's root, :func:`resolve`); with the scene's ``path``, also the files a trial
    table names (identify scenes)."""
    out: list[str] = []
    if isinstance(scene, SpikeLogScene | PQScene):
        out.extend(scene.logs)
        out.extend([scene.rig, scene.cone])
    if isinstance(scene, ModelScene | VideoSetScene) and scene.cone:
        out.append(scene.cone)
    if isinstance(scene, VideoSetScene):
        out.extend(r.video for r in scene.video_runs() if r.video)
    if isinstance(scene, WaitsExperimentScene):
        out.append(scene.model_scene)
        out.extend(c.file for c in scene.cone_table().values())
        out.extend(t.video for t in scene.trial_list())
        if scene.truth:
            out.append(scene.truth)
    if isinstance(scene, IdentifyScene):
        out.extend([scene.table, scene.cone, scene.truth])
        if path is not None:
            out.extend(scene.input_files(path))
    return [f for f in out if f]


def resolve(scene_path: str | os.PathLike, rel: str) -> Path:
    """A path named in a scene, anchored at the scene's root (see module docstring)."""
    p = Path(rel)
    return p if p.is_absolute() else scene_root(scene_path) / p
