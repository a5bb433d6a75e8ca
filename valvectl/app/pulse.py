"""Application layer of ``pulse-scan`` (issue 15): the critical mean flow ``U0c(A, Omega)``
of the noise-free oscillator under ``U = U0 (1 + A sin(Omega tau + phase))``.

:func:`pulse_scan` validates a :class:`PulseScanConfig` (``ConfigError`` naming the
option), splits the ``(A, Omega)`` grid into blocks of points (the unit of work, progress
and checkpoints; every point is independent, so the numbers do not depend on the split),
runs them on the executor of ``--workers/--scheduler`` (:mod:`valvectl.scale`) with
optional checkpoints beside the output, and returns a :class:`PulseScanResult`.
:func:`write_result` writes it through :mod:`valvectl.io.pulse_h5`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from valvectl.app.report import SILENT, Reporter
from valvectl.errors import ConfigError


@dataclass(frozen=True)
class PulseScanConfig:
    """Options of ``pulse-scan`` (dimensionless, tau units).

    ``dt`` None: :func:`valvectl.sim.pulse.auto_dt` (0.02, smaller where Omega needs it).
    ``u0_max`` None: ``U0_sn / (1 - A)`` per amplitude (every run closes above it).
    """

    amp: tuple[float, ...]
    omega: tuple[float, ...]
    abar: float = 0.67
    zeta: float = 0.28
    lam: float = 0.311
    phase: float = 0.0
    t_max: float = 40 * math.pi
    dt: float | None = None
    x_div: float = 1.0
    tol: float = 1e-6
    n_scan: int = 48
    u0_max: float | None = None
    chunk_points: int = 20


@dataclass(frozen=True)
class PulseScanResult:
    amp: np.ndarray  # (nA,)
    omega: np.ndarray  # (nW,)
    u0_c: np.ndarray  # (nA, nW); inf where no scan point closes
    monotone: np.ndarray  # (nA, nW) bool
    n_breaks: np.ndarray  # (nA, nW) int
    u0_star: float
    u0_saddle_node: float
    dt: float
    config: dict[str, Any] = field(default_factory=dict)

    def points(self) -> list[dict[str, Any]]:
        """The contract's ``points``: one dict per (amp, omega), amp-major."""
        out = []
        for i, a in enumerate(self.amp):
            for j, w in enumerate(self.omega):
                v = float(self.u0_c[i, j])
                out.append(
                    {
                        "amp": float(a),
                        "omega": float(w),
                        "U0_c": v if math.isfinite(v) else None,
                        "monotone": bool(self.monotone[i, j]),
                        "U0_c_over_U0_star": v / self.u0_star if math.isfinite(v) else None,
                    }
                )
        return out

    def as_table(self) -> str:
        """The human table of ``valvectl pulse-scan``."""
        lines = [
            f"U0_star = {self.u0_star:.7f}   U0_saddle_node = {self.u0_saddle_node:.7f}",
            f"{'A':>7} {'Omega':>9} {'U0_c':>11} {'U0_c/U0*':>9}  monotone",
        ]
        for pt in self.points():
            u = pt["U0_c"]
            us = f"{u:11.7f}" if u is not None else f"{'inf':>11}"
            r = (
                f"{u / self.u0_star:9.5f}"
                if u is not None and math.isfinite(self.u0_star)
                else f"{'-':>9}"
            )
            lines.append(
                f"{pt['amp']:7.4g} {pt['omega']:9.4g} {us} {r}  {'yes' if pt['monotone'] else 'NO'}"
            )
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        return {
            "points": self.points(),
            "U0_star": self.u0_star,
            "U0_saddle_node": self.u0_saddle_node,
            "phase": self.config.get("phase"),
            "t_max": self.config.get("t_max"),
            "dt": self.dt,
            "tol": self.config.get("tol"),
            "n_scan": self.config.get("n_scan"),
        }


def _finite(name: str, v: float, *, lo: float | None = None, lo_open: bool = False):
    if not (isinstance(v, int | float) and math.isfinite(v)):
        raise ConfigError(f"option {name} = {v!r}: expected a finite number")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ConfigError(f"option {name} = {v:g}: expected {'>' if lo_open else '>='} {lo:g}")


def validate(cfg: PulseScanConfig):
    """Check every option once; return ``(Params, dt, u_max per amplitude)``."""
    from valvectl.sim import pulse
    from valvectl.sim.model import Params

    if not cfg.amp:
        raise ConfigError("option --amp: expected at least one amplitude")
    if not cfg.omega:
        raise ConfigError("option --omega: expected at least one frequency")
    for a in cfg.amp:
        _finite("--amp", a)
        if not 0 <= a < 1:
            raise ConfigError(
                f"option --amp = {a:g}: expected 0 <= A < 1 (the flow "
                "U0 (1 + A sin) must stay positive)"
            )
    for w in cfg.omega:
        _finite("--omega", w, lo=0.0, lo_open=True)
    _finite("--phase", cfg.phase)
    _finite("--t-max", cfg.t_max, lo=0.0, lo_open=True)
    _finite("--x-div", cfg.x_div, lo=0.0, lo_open=True)
    _finite("--tol", cfg.tol)
    if not pulse.TOL_FLOOR <= cfg.tol < 0.5:
        raise ConfigError(
            f"option --tol = {cfg.tol:g}: expected a relative tolerance in "
            f"[{pulse.TOL_FLOOR:g}, 0.5) (float64 cannot resolve U0 finer)"
        )
    if not 2 <= int(cfg.n_scan) <= 100_000:
        raise ConfigError(f"option --scan = {cfg.n_scan}: expected 2 .. 100000 points")
    if int(cfg.chunk_points) < 1:
        raise ConfigError(f"option --chunk-points = {cfg.chunk_points}: expected >= 1")
    try:
        p = Params(abar=cfg.abar, zeta=cfg.zeta, lam=cfg.lam)
    except ValueError as exc:
        raise ConfigError(f"option: {exc}") from None
    if not cfg.x_div > p.lam:
        raise ConfigError(
            f"option --x-div = {cfg.x_div:g}: expected > --lambda = {p.lam:g} "
            "(the largest saddle x+): a lower x_div is crossed inside the well"
        )
    if cfg.u0_max is not None:
        _finite("--u0-max", cfg.u0_max, lo=0.0, lo_open=True)
        u_max = [float(cfg.u0_max)] * len(cfg.amp)
    else:
        u_max = [pulse.default_u_max(float(a), p) for a in cfg.amp]
    w_max = max(cfg.omega)
    dt = pulse.auto_dt(w_max) if cfg.dt is None else cfg.dt
    _finite("--dt", dt, lo=0.0, lo_open=True)
    if cfg.t_max / dt > 5e7:
        raise ConfigError(
            f"options --t-max/--dt: {cfg.t_max / dt:.3g} steps per run is too many (limit 5e7)"
        )
    peak = max(u * (1 + a) for u, a in zip(u_max, cfg.amp, strict=True))
    try:
        pulse.check_pulse_dt("rk4", dt, p, peak, cfg.x_div, w_max)
    except ValueError as exc:
        raise ConfigError(f"option --dt: {exc}") from None
    return p, float(dt), u_max


def _key_config(cfg: PulseScanConfig, dt: float) -> dict[str, Any]:
    return {
        "amp": list(cfg.amp),
        "omega": list(cfg.omega),
        "abar": cfg.abar,
        "zeta": cfg.zeta,
        "lambda": cfg.lam,
        "phase": cfg.phase,
        "t_max": cfg.t_max,
        "dt": dt,
        "x_div": cfg.x_div,
        "tol": cfg.tol,
        "n_scan": int(cfg.n_scan),
        "u0_max": cfg.u0_max,
        "chunk_points": int(cfg.chunk_points),
    }


def _scan(
    cfg: PulseScanConfig,
    *,
    workers: int | None,
    scheduler: str | None,
    out: str | Path | None,
    checkpoint: bool,
    reporter: Reporter,
):
    """The scan; ``out`` only places the checkpoint. Returns ``(result, checkpoint)``."""
    from valvectl.scale.checkpoint import checkpointed, maybe_checkpoint
    from valvectl.scale.executors import open_executor
    from valvectl.sim.ensemble import Chunk
    from valvectl.sim.model import saddle_node_u0
    from valvectl.sim.pulse import PulseScanJob, run_pulse_block
    from valvectl.sim.threshold import u0_star

    p, dt, u_max = validate(cfg)
    short = [w for w in cfg.omega if cfg.t_max < 2 * math.pi / w]
    if short and any(a > 0 for a in cfg.amp):
        reporter.warn(
            f"--t-max = {cfg.t_max:.4g} is shorter than one period of the drive "
            f"for Omega = {', '.join(f'{w:g}' for w in short)}: the run may end "
            "before the flow's first peak (raise --t-max to >= 2 pi/Omega)"
        )
    na, nw = len(cfg.amp), len(cfg.omega)
    amps = [float(a) for a in cfg.amp for _ in cfg.omega]
    omegas = [float(w) for _ in cfg.amp for w in cfg.omega]
    umax_pts = [u for u in u_max for _ in cfg.omega]
    job = PulseScanJob(
        tuple(amps),
        tuple(omegas),
        p,
        float(cfg.phase),
        float(cfg.t_max),
        dt,
        float(cfg.x_div),
        float(cfg.tol),
        int(cfg.n_scan),
        tuple(umax_pts),
    )
    n = na * nw
    step = int(cfg.chunk_points)
    blocks = [Chunk(0, i, min(n, i + step)) for i in range(0, n, step)]
    u0c = np.full(n, np.nan)
    mono = np.zeros(n, dtype=bool)
    brk = np.zeros(n, dtype=np.int64)
    key = _key_config(cfg, dt)
    from valvectl.app.sim import compile_note

    compile_note(reporter, "pulse")
    with (
        open_executor(workers=workers, scheduler=scheduler) as (ex, where),
        maybe_checkpoint(out, "pulse-scan", key, checkpoint) as ckpt,
    ):
        reporter.info(
            f"pulse-scan: {na} A x {nw} Omega = {n} points in {len(blocks)} "
            f"piece(s) on {where}; rk4 dt={dt:g}, t_max={cfg.t_max:.4g}"
        )
        if ckpt is not None:
            if ckpt.discarded:
                reporter.info(f"checkpoint {ckpt.dir}: other parameters; removed")
            ex = checkpointed(ex, ckpt)
        try:
            with reporter.progress(n, "pulse-scan") as advance:
                for c, res in ex(run_pulse_block, job, blocks):
                    u0c[c.r0 : c.r1] = res[0]
                    mono[c.r0 : c.r1] = np.asarray(res[1]).astype(bool)
                    brk[c.r0 : c.r1] = res[2]
                    advance(c.r1 - c.r0)
        except KeyboardInterrupt:
            if ckpt is not None and ckpt.finished():
                reporter.info(
                    f"interrupted: {ckpt.finished()} of {len(blocks)} pieces kept "
                    f"in {ckpt.dir}; rerun the same command to resume"
                )
            raise
        if ckpt is not None and ckpt.reused:
            reporter.info(f"resumed: reused {ckpt.reused} of {len(blocks)} pieces")
    try:
        us = u0_star(p, x_div=cfg.x_div)
    except (ValueError, RuntimeError) as exc:  # no damping left / undecided
        reporter.warn(f"U0_star undefined here ({exc}); U0_c/U0_star is NaN")
        us = math.nan
    res = PulseScanResult(
        np.asarray(cfg.amp, dtype=float),
        np.asarray(cfg.omega, dtype=float),
        u0c.reshape(na, nw),
        mono.reshape(na, nw),
        brk.reshape(na, nw),
        float(us),
        saddle_node_u0(p),
        dt,
        key,
    )
    for pt in res.points():
        if pt["U0_c"] is None:
            reporter.warn(
                f"A = {pt['amp']:g}, Omega = {pt['omega']:g}: no U0 up to the "
                "scan's top closes by t_max (U0_c = inf); raise --t-max or --u0-max"
            )
    nm = int(np.sum(~res.monotone))
    if nm:
        reporter.warn(
            f"{nm} point(s) with a non-monotone closing set (some larger U0 on "
            "the scan do not close): U0_c is the first crossing"
        )
    return res, ckpt


def pulse_scan(
    cfg: PulseScanConfig,
    *,
    out: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    checkpoint: bool = True,
    reporter: Reporter = SILENT,
) -> PulseScanResult:
    """Scan; with ``out``: checkpoints in ``OUT.partial/`` while running (a rerun
    resumes), then the HDF5 product (atomic) and the checkpoint removed."""
    if out is not None:
        out = Path(out)
        if out.is_dir() or not out.resolve().parent.is_dir():
            raise ConfigError("option --out: expected a file path in an existing folder", path=out)
    res, ckpt = _scan(
        cfg, workers=workers, scheduler=scheduler, out=out, checkpoint=checkpoint, reporter=reporter
    )
    if out is not None:
        write_result(out, res)
        if ckpt is not None:
            ckpt.remove()
        reporter.info(f"wrote {out}")
    return res


def write_result(out: str | Path, res: PulseScanResult, *, provenance=None) -> None:
    """Write the ``/pulse`` product (``provenance`` default: built from the config)."""
    from valvectl.io.pulse_h5 import write_pulse_scan
    from valvectl.provenance import Provenance

    attrs = {k: v for k, v in res.config.items() if k not in ("amp", "omega")}
    attrs["dt"] = res.dt
    attrs["U0_saddle_node"] = res.u0_saddle_node
    attrs["phase_units"] = "rad"
    prov = Provenance.build(res.config) if provenance is None else provenance
    write_pulse_scan(
        out,
        prov,
        amp=res.amp,
        omega=res.omega,
        u0_c=res.u0_c,
        monotone=res.monotone,
        n_breaks=res.n_breaks,
        u0_star=res.u0_star,
        attrs=attrs,
    )


# ------------------------------------------------------- simulate's pulsatile drive
@dataclass(frozen=True)
class PulseOptions:
    """``simulate``'s ``--pulse-*`` options (None: not given)."""

    amp: float | None = None
    omega: float | None = None
    bpm: float | None = None
    phase: float = 0.0
    file: Path | None = None
    harmonics: int = 10
    window: tuple[float, float] | None = None  # (t0, t1) s: one period of an ingest HDF5


@dataclass(frozen=True)
class ResolvedPulse:
    pulse: Any  # valvectl.sim.pulse.Pulse
    file_u0: float | None  # the waveform's mean flow as U0 (with --pulse-file)
    fit_rms: float | None  # rms residual of the Fourier fit / mean flow
    attrs: dict[str, Any]  # for /sim attributes and the provenance


def resolve_pulse(
    opts: PulseOptions, *, cone_params=None, cone=None, reporter: Reporter = SILENT
) -> ResolvedPulse | None:
    """The :class:`~valvectl.sim.pulse.Pulse` of the options (None if no pulse option).

    ``--pulse-amp A`` with ``--pulse-omega`` (tau units) or ``--pulse-bpm`` (needs the
    cone: ``Omega = 2 pi bpm/60 / omega``); or ``--pulse-file`` (a CSV with columns
    ``t_s``, ``Q_mL_s`` over one period; needs the cone: ``U = Q/(pi r_b^2)/(omega L)``,
    ``Omega = 2 pi/(T omega)``; Fourier fit with ``--pulse-harmonics`` terms).
    ``cone_params``: :class:`valvectl.sim.params.ConeParams`; ``cone``: the cone config.
    """
    o = opts
    if o.amp is None and o.omega is None and o.bpm is None and o.file is None:
        return None
    from valvectl.sim.pulse import Pulse, from_waveform  # (numba: only with a pulse)

    _finite("--pulse-phase", o.phase)
    if o.file is not None:
        if o.amp is not None or o.omega is not None or o.bpm is not None:
            raise ConfigError(
                "option --pulse-file: the waveform replaces --pulse-amp, "
                "--pulse-omega and --pulse-bpm (give one or the other)"
            )
        if cone_params is None or cone is None:
            raise ConfigError(
                "option --pulse-file needs --cone CONE.toml (omega, and "
                "r_b for U = Q/(pi r_b^2)/(omega L))"
            )
        if not 1 <= int(o.harmonics) <= 1000:
            raise ConfigError(f"option --pulse-harmonics = {o.harmonics}: expected 1..1000")
        from valvectl.errors import DataError
        from valvectl.io.pulse_h5 import read_flow_window, read_waveform_csv

        period = None
        if Path(o.file).suffix.lower() in (".h5", ".hdf5"):
            if o.window is None:
                raise ConfigError(
                    "option --pulse-file with an ingest HDF5 needs "
                    "--pulse-window T0:T1 (seconds; one period)"
                )
            t0, t1 = o.window
            _finite("--pulse-window", t0)
            _finite("--pulse-window", t1)
            if not t1 > t0:
                raise ConfigError(f"option --pulse-window = {t0:g}:{t1:g}: expected T0 < T1")
            t_s, q_v = read_flow_window(o.file, t0, t1)
            t_s, period = t_s - t0, t1 - t0
        else:
            if o.window is not None:
                raise ConfigError(
                    "option --pulse-window applies to an ingest HDF5 "
                    "--pulse-file only (a CSV is one period)"
                )
            t_s, q_v = read_waveform_csv(o.file)
        area_mm2 = math.pi * cone.geometry.r_b_mm**2
        q_to_u = 1e3 / area_mm2 / cone_params.velocity_scale_mm_s
        try:
            u0, pulse, rms = from_waveform(
                t_s,
                q_v,
                omega_per_s=cone_params.omega_per_s,
                q_to_u=q_to_u,
                n_harmonics=int(o.harmonics),
                phase=float(o.phase),
                period=period,
            )
        except ValueError as exc:
            raise DataError(str(exc), path=o.file) from None
        reporter.info(
            f"pulse file {o.file}: mean U0 = {u0:.5g}, Omega = {pulse.omega:.5g} "
            f"/tau, {pulse.n_harmonics} harmonics (fit rms {100 * rms:.2g} % "
            "of the mean)"
        )
        attrs = {
            **pulse.to_attrs(),
            "pulse_file": str(o.file),
            "pulse_file_U0": u0,
            "pulse_fit_rms": rms,
            "pulse_window_s": None if o.window is None else list(o.window),
        }
        return ResolvedPulse(pulse, u0, rms, attrs)
    if o.amp is None:
        raise ConfigError("options --pulse-omega/--pulse-bpm need --pulse-amp A")
    _finite("--pulse-amp", o.amp, lo=0.0)
    if (o.omega is None) == (o.bpm is None):
        raise ConfigError(
            "option --pulse-amp needs exactly one of --pulse-omega (tau "
            "units) or --pulse-bpm (with --cone)"
        )
    if o.bpm is not None:
        _finite("--pulse-bpm", o.bpm, lo=0.0, lo_open=True)
        if cone_params is None:
            raise ConfigError("option --pulse-bpm needs --cone CONE.toml (for omega)")
        omega = 2.0 * math.pi * o.bpm / 60.0 / cone_params.omega_per_s
        reporter.info(
            f"pulse: {o.bpm:g} bpm = Omega {omega:.5g} /tau (omega = "
            f"{cone_params.omega_per_s:.4g} /s)"
        )
    else:
        _finite("--pulse-omega", o.omega, lo=0.0, lo_open=True)
        omega = float(o.omega)
    pulse = Pulse.sine(float(o.amp), omega, float(o.phase))
    attrs = {**pulse.to_attrs(), "pulse_amp": float(o.amp), "pulse_bpm": o.bpm}
    return ResolvedPulse(pulse, None, None, attrs)
