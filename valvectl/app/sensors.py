"""The sensor family: ``ingest``, ``fit-c``, ``noise``, ``synth logs`` and the measured
spike sequences (a figure step).

Each function validates its options once (``ConfigError`` naming the option), reads its
inputs through :mod:`valvectl.io`, calls the core (:mod:`valvectl.sensors`,
:mod:`valvectl.fit.contraction`, :mod:`valvectl.sim.params`) and returns a result
dataclass; nothing is printed (messages, warnings and progress go to the ``reporter``).
Writing a product is the caller's: ``valvectl.io.sensors_h5.write_sensors(out,
r.result, r.provenance())``, ``write_pq(out, r.fit, r.provenance(), ...)``.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from valvectl.app.report import SILENT, Reporter
from valvectl.errors import ConfigError, DataError

if TYPE_CHECKING:
    from valvectl.config import Cone
    from valvectl.fit.contraction import PQFit
    from valvectl.provenance import Provenance
    from valvectl.sensors.pipeline import IngestResult
    from valvectl.sensors.rig import Rig

PathLike = str | os.PathLike


def _num(x: Any) -> float | None:
    """A float for JSON: None for a missing value or NaN."""
    if x is None:
        return None
    x = float(x)
    return None if math.isnan(x) else x


# --------------------------------------------------------------------------- ingest
@dataclass(frozen=True)
class Ingested:
    """One recording ingested: the core's result and what produced it."""

    result: IngestResult
    rig: Rig
    logs: tuple[Path, ...]
    rig_path: Path

    def provenance(self) -> Provenance:
        from valvectl.provenance import Provenance

        return Provenance.build({"rig": self.rig.to_dict()}, [*self.logs, self.rig_path])

    def summary(self) -> dict:
        """The scalars of ``ingest --json`` (without ``out``)."""
        r = self.result
        return {
            "n_samples": int(r.t.size),
            "n_rejected": r.n_rejected,
            "n_segments": len(r.segments),
            "n_wraps": r.wraps,
            "n_clipped": int(r.clipped.sum()),
            "trigger_times": None if r.trigger_times is None else r.trigger_times.tolist(),
        }


#: small_pages' nesting depth and the setting it restores (guarded by the lock)
_PAGES: dict = {"depth": 0, "prev": True}
_PAGES_LOCK = threading.Lock()


@contextlib.contextmanager
def small_pages():
    """NumPy asks the kernel for transparent huge pages on every array of >= 4 MB
    (``madvise``); where the kernel's THP defrag policy is ``madvise`` (Debian's
    default), a fault in such an array may stall in direct memory compaction. Ingest
    writes each of its arrays once, in order (no TLB gain); measured on a 1M-line log
    on the shared 2-core machine: 0.1-1.7 s of system time from run to run with it,
    0.16-0.28 s without (docs/sensors.md). Off for the duration of the call (what
    NumPy's ``NUMPY_MADVISE_HUGEPAGE=0`` does for a whole process), then restored
    (nested or concurrent calls: restored when the last one ends)."""
    try:
        from numpy._core.multiarray import _set_madvise_hugepage
    except ImportError:  # NumPy 1.x (>= 1.20) has it under numpy.core
        try:
            from numpy.core.multiarray import _set_madvise_hugepage
        except ImportError:  # pragma: no cover - a future rename: unchanged
            yield
            return
    with _PAGES_LOCK:
        if _PAGES["depth"] == 0:
            _PAGES["prev"] = _set_madvise_hugepage(False)
        _PAGES["depth"] += 1
    try:
        yield
    finally:
        with _PAGES_LOCK:
            _PAGES["depth"] -= 1
            if _PAGES["depth"] == 0:
                _set_madvise_hugepage(_PAGES["prev"])


def ingest(logs: Sequence[PathLike], *, rig: PathLike, reporter: Reporter = SILENT) -> Ingested:
    """Parse, repair, calibrate and align the log file(s) of one recording (in order;
    or separate pressure and flow logs on one clock) with the rig file ``rig``."""
    from valvectl.io.logs import open_log
    from valvectl.sensors.pipeline import ingest_logs
    from valvectl.sensors.rig import load_rig

    paths = tuple(Path(p) for p in logs)
    if not paths:
        raise ConfigError("no log file given")
    seen: dict[Path, Path] = {}
    for lg in paths:
        key = lg.resolve()
        if key in seen:
            raise ConfigError(
                f"the same log is given twice ({seen[key]} and {lg}): one "
                "recording's files are each given once, in order",
                path=lg,
            )
        seen[key] = lg
    rg = load_rig(rig)
    with (
        reporter.progress(5, "ingest") as advance,
        contextlib.ExitStack() as stack,
        small_pages(),
    ):
        # streamed: the parser reads each log in blocks (memory independent of its size)
        files = [(os.fspath(p), stack.enter_context(open_log(p))) for p in paths]
        advance(1)
        res = ingest_logs(files, rg, progress=advance)
    if rg.trigger is not None and (res.trigger_times is None or res.trigger_times.size == 0):
        reporter.warn(
            f"no rising edge on trigger column {rg.trigger.column!r}: "
            "time zero is the first kept sample"
        )
    for s in res.segments[1:]:
        reporter.warn(f"new clock segment ({s['kind']}) at {s['file']}:{s['first_line']}")
    return Ingested(res, rg, paths, Path(rig))


# ---------------------------------------------------------------------------- fit-c
@dataclass(frozen=True)
class FitC:
    """``fit-c`` of one record: the core's :class:`~valvectl.fit.contraction.PQFit`, the
    Seide pressure in every form, and the configuration (provenance)."""

    fit: PQFit
    seide_form: str
    p_s_variants: dict[str, float] | None  # None for a rigid cone
    config: dict
    inputs: tuple[Path, Path]  # sensors, cone

    def provenance(self) -> Provenance:
        from valvectl.provenance import Provenance

        return Provenance.build(self.config, list(self.inputs))

    @property
    def results(self) -> dict:
        """The ``fit-c --json`` object (also the ``/pq`` attribute ``results``)."""
        f, br = self.fit, self.fit.branches
        res = {
            "branches": {
                n: {
                    "C": fb.C,
                    "C_lo": fb.C_lo,
                    "C_hi": fb.C_hi,
                    "n": fb.n,
                    "CS_mm2": fb.CS_mm2,
                    "CS_lo_mm2": fb.CS_lo_mm2,
                    "CS_hi_mm2": fb.CS_hi_mm2,
                    "EOA_cm2": _num(fb.EOA_cm2),
                    "EOA_window_s": [fb.t_start, fb.t_end],
                    "C_is_apparent": n.startswith("coaptation"),
                    "p_range_Pa": [fb.p_min, fb.p_max],
                }
                for n, fb in f.fits.items()
            },
            "p_star": _num(br.p_star),
            "Q_star": _num(br.Q_star),
            "t_star": _num(br.t_star),
            "p_spike": _num(br.p_spike),
            "p_break": _num(br.p_break),
            "Q_break": _num(br.Q_break),
            "t_break": _num(br.t_break),
            "p_s": f.p_s,
            "p_s_form": self.seide_form,
            "p_s_variants": self.p_s_variants,
            "S_mm2": f.S_mm2,
            "exact_form": f.exact_form,
            "jumps": [
                {k: (_num(v) if isinstance(v, float) else v) for k, v in j.items()}
                for j in br.jumps
            ],
        }
        if f.p_star_bar is not None:
            res["p_star_bar"], res["Q_star_bar"] = f.p_star_bar, f.Q_star_bar
        return res

    def as_table(self) -> str:
        """The human table of ``valvectl fit-c``: C per branch, buckling, breakdown, p_s."""
        br = self.fit.branches
        lines = [
            f"{'branch':<14}{'n':>7}{'C':>9}{'95% interval':>20}{'C S mm^2':>11}{'EOA cm^2':>10}"
        ]
        for n, fb in self.fit.fits.items():
            lines.append(
                f"{n:<14}{fb.n:>7}{fb.C:>9.4f}   [{fb.C_lo:.4f}, {fb.C_hi:.4f}]"
                f"{fb.CS_mm2:>11.2f}{fb.EOA_cm2:>10.3f}"
            )
        if br.p_star is not None:
            lines.append(
                f"buckling at t = {br.t_star:.3f} s: p* = {br.p_star:.1f} Pa, "
                f"Q* = {br.Q_star:.2f} mL/s (spike {br.p_spike:.1f} Pa)"
            )
        if br.p_break is not None:
            lines.append(f"breakdown at t = {br.t_break:.3f} s: p_break = {br.p_break:.1f} Pa")
        if self.p_s_variants is not None:
            v = self.p_s_variants
            lines.append(
                f"Seide p_s = {self.fit.p_s:.1f} Pa ({self.seide_form}; as_written "
                f"{v['as_written']:.0f}, annulus {v['annulus']:.0f}, "
                f"annulus_nu0 {v['annulus_nu0']:.0f})"
            )
        return "\n".join(lines)


#: accepted fit-c --jump-log
JUMP_LOG_RANGE = (1e-3, 10.0)


def read_record(sensors: PathLike):
    """:func:`valvectl.io.sensors_h5.read_sensors`, then the checks every analysis of it
    needs (``DataError`` naming the file): ``/sensors/t`` finite and strictly
    increasing (a constant, NaN or reversed time axis gave a ZeroDivisionError, NaN
    windows or a negative tau_c), the zeros' standard errors finite and >= 0 (a NaN one
    narrowed fit-c's intervals)."""
    from valvectl.io.sensors_h5 import read_sensors

    rec = read_sensors(sensors)
    t = rec.t
    if not np.all(np.isfinite(t)):
        raise DataError(
            f"/sensors/t has {int((~np.isfinite(t)).sum())} non-finite "
            "value(s); expected finite times (s)",
            path=sensors,
        )
    d = np.diff(t)
    if not np.all(d > 0):
        i = int(np.argmax(~(d > 0)))
        raise DataError(
            f"/sensors/t is not strictly increasing (sample {i + 1}: "
            f"{float(t[i + 1])!r} s after {float(t[i])!r} s)",
            path=sensors,
        )
    for name, v in zip(("zero_p_se_Pa", "zero_Q_se_mL_s"), rec.zero_se, strict=True):
        if not (math.isfinite(v) and v >= 0):
            raise DataError(
                f"/sensors attribute {name} = {v!r}: expected a finite number >= 0", path=sensors
            )
    return rec


def _finite_in(name: str, values: np.ndarray, sensors: PathLike) -> None:
    bad = int((~np.isfinite(values)).sum())
    if bad:
        raise DataError(
            f"/sensors/{name} has {bad} non-finite value(s) where it is used", path=sensors
        )


def fit_c(
    sensors: PathLike,
    *,
    cone: PathLike,
    exact: bool = False,
    seide_form: str = "as_written",
    area_mm2: float | None = None,
    window_s: float = 0.1,
    jump_log: float = 0.25,
    p_floor: float = 2.0,
    q_floor: float = 0.3,
    n_blocks: int = 20,
    reporter: Reporter = SILENT,
) -> FitC:
    """Split an ``ingest`` output into p-Q branches and fit Eq. 1 on each
    (docs/sensors.md); ``seide_form``: one of :data:`valvectl.fit.seide.SEIDE_FORMS`
    (or an alias), the Seide pressure ``p_s`` used for ``p_bar``, ``Q_bar``."""
    from valvectl.config import load_cone
    from valvectl.fit.contraction import fit_pq
    from valvectl.fit.seide import SEIDE_FORMS, canonical_seide_form, seide_from_cone
    from valvectl.sensors.branches import segment_branches

    try:
        form = canonical_seide_form(seide_form)
    except ValueError:
        raise ConfigError(
            f"option --seide-form = {seide_form!r}: expected one of {', '.join(SEIDE_FORMS)}"
        ) from None
    for name, v in (("--window-s", window_s), ("--jump-log", jump_log)):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"option {name} = {v}: expected a finite number > 0")
    if not JUMP_LOG_RANGE[0] <= jump_log <= JUMP_LOG_RANGE[1]:
        raise ConfigError(
            f"option --jump-log = {jump_log:g}: expected "
            f"{JUMP_LOG_RANGE[0]:g} .. {JUMP_LOG_RANGE[1]:g} (a jump of the log "
            "conductance; 0.25 = 28 %)"
        )
    for name, v in (("--p-floor", p_floor), ("--q-floor", q_floor)):
        if not (v >= 0 and math.isfinite(v)):
            raise ConfigError(f"option {name} = {v}: expected a finite number >= 0")
    if n_blocks < 3:
        raise ConfigError(f"option --n-blocks = {n_blocks}: expected >= 3")
    if area_mm2 is not None and not (math.isfinite(area_mm2) and area_mm2 > 0):
        raise ConfigError(f"option --area-mm2 = {area_mm2}: expected a finite number > 0")
    cn = load_cone(cone)
    rec = read_record(sensors)
    span = float(rec.t[-1] - rec.t[0])
    if window_s > span:
        raise ConfigError(
            f"option --window-s = {window_s:g}: longer than the record ({span:.4g} s of {sensors})"
        )
    g = cn.geometry
    S = area_mm2 if area_mm2 is not None else math.pi * g.r_o_mm**2
    rho = cn.fluid.rho_kg_m3
    br = segment_branches(
        rec.t,
        rec.p,
        rec.Q,
        valid=~rec.clipped,
        rigid=g.rigid,
        p_floor=p_floor,
        q_floor=q_floor,
        window_s=window_s,
        jump_log=jump_log,
    )
    variants = None if g.rigid else {f: seide_from_cone(cn, f) for f in SEIDE_FORMS}
    with np.errstate(all="ignore"):  # an extreme S overflows: checked just below
        fit = fit_pq(
            rec.t,
            rec.p,
            rec.Q,
            br,
            S_mm2=S,
            rho_kg_m3=rho,
            exact=exact,
            r_b_mm=g.r_b_mm,
            n_blocks=n_blocks,
            zero_se=rec.zero_se,
            p_s=None if variants is None else variants[form],
        )
    bad = [
        n
        for n, fb in fit.fits.items()
        if not all(math.isfinite(v) for v in (fb.C, fb.C_lo, fb.C_hi, fb.CS_mm2))
    ]
    if bad:
        if area_mm2 is not None:
            raise ConfigError(
                f"option --area-mm2 = {area_mm2:g}: C of branch(es) "
                f"{', '.join(bad)} is not a finite number (out of float64 "
                "range); expected an orifice area in mm^2"
            )
        raise DataError(f"C of branch(es) {', '.join(bad)} is not a finite number", path=sensors)
    for name, n in fit.skipped.items():
        reporter.warn(f"branch {name}: only {n} samples, not fitted")
    if not fit.fits:
        raise DataError(
            "no p-Q branch with enough samples (|p| > p_floor, |Q| > q_floor)", path=sensors
        )
    cfg = {
        "cone": cn,
        "exact_form": exact,
        "seide_form": form,
        "S_mm2": S,
        "window_s": window_s,
        "jump_log": jump_log,
        "p_floor": p_floor,
        "q_floor": q_floor,
        "n_blocks": n_blocks,
    }
    return FitC(fit, form, variants, cfg, (Path(sensors), Path(cone)))


@dataclass(frozen=True)
class FlowNoise:
    """``noise`` in one window: ``stats`` is the ``noise --json`` object (NaN as None)."""

    stats: dict
    window: tuple[float, float]
    n_clipped: int  # clipped samples in the window, left out
    dimensionless: bool  # stats hold the simulator's units (a cone was given)

    def as_text(self) -> str:
        """The human line of ``valvectl noise``."""
        st, (a, b) = self.stats, self.window
        msg = (
            f"window {a}:{b} s, {st['n']} samples: Q = {st['Q_mean']:.3f} mL/s, "
            f"RMS {st['Q_std']:.3f} mL/s (sigma_rel {st['sigma_rel']:.4f}), "
            f"tau_c {st['tau_c_s']:.4f} s (1/e: {st['tau_1e_s']})"
        )
        if self.dimensionless:
            msg += f"; U0 = {st['U0']:.4f}, tau_c = {st['tau_c']:.4f} (omega {st['omega']:.3f} /s)"
        return msg


def parse_window(text: str) -> tuple[float, float]:
    """``"A:B"`` (seconds, B > A) -> ``(A, B)``; ``ConfigError`` naming ``--window``."""
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        a, b = float(parts[0]), float(parts[1])
        if not (math.isfinite(a) and math.isfinite(b) and b > a):
            raise ValueError
    except ValueError:
        raise ConfigError(f"option --window = {text!r}: expected A:B seconds with B > A") from None
    return a, b


def noise(
    sensors: PathLike,
    *,
    window: tuple[float, float],
    cone: PathLike | None = None,
    detrend: bool = True,
    reporter: Reporter = SILENT,
) -> FlowNoise:
    """Flow-noise RMS and correlation time of ``/sensors/Q`` in ``window`` (s, on
    ``/sensors/t``); with a cone file also in the simulator's units (docs/sensors.md)."""
    from valvectl.sensors.noise import dimensionless, flow_noise

    a, b = (float(x) for x in window)
    if not (math.isfinite(a) and math.isfinite(b) and b > a):
        raise ConfigError(f"option --window = {a}:{b}: expected A:B seconds with B > A")
    cn = None
    if cone is not None:
        from valvectl.config import load_cone

        cn = load_cone(cone)
    rec = read_record(sensors)
    t = rec.t
    sel = (t >= a) & (t <= b)
    if sel.sum() < 10:
        raise DataError(
            f"window {a}:{b} s holds {int(sel.sum())} samples (record spans "
            f"{t[0]:.3f}..{t[-1]:.3f} s); need at least 10",
            path=sensors,
        )
    n_clip = int((sel & rec.clipped).sum())
    if n_clip:
        reporter.warn(f"{n_clip} clipped samples in the window left out")
        sel &= ~rec.clipped
    _finite_in("Q", rec.Q[sel], sensors)
    _finite_in("p", rec.p[sel], sensors)
    st = flow_noise(t[sel], rec.Q[sel], detrend=detrend)
    st["window"] = [a, b]
    st["p_mean"] = float(rec.p[sel].mean())
    if cn is not None:
        from valvectl.sim.params import omega_from_cone

        st.update(
            dimensionless(
                st,
                omega=omega_from_cone(cn),
                r_b_mm=cn.geometry.r_b_mm,
                length_mm=cn.geometry.length_mm,
            )
        )
    st = {k: (_num(v) if isinstance(v, float) else v) for k, v in st.items()}
    return FlowNoise(st, (a, b), n_clip, cn is not None)


# ------------------------------------------------------------------ measured spikes
@dataclass(frozen=True)
class MeasuredSpikes:
    """Per run (clock segment) of a spike-sequence record: base flow, spikes, collapse,
    in the model's units (``U0 = Q0/(pi r_b^2)/(omega L)``, the cone's omega and L).

    ``runs`` and ``spikes``: column -> list (the tables of
    :func:`valvectl.io.sensors_h5.write_measured_spikes`)."""

    runs: dict[str, list]
    spikes: dict[str, list]
    omega_per_s: float
    velocity_scale_mm_s: float
    r_b_mm: float

    def attrs(self, u0_star: float) -> dict:
        """The ``/measured`` attributes, with the model's ``U0_star``."""
        return {
            "U0_star": u0_star,
            "omega_per_s": self.omega_per_s,
            "velocity_scale_mm_s": self.velocity_scale_mm_s,
            "r_b_mm": self.r_b_mm,
            "definition": "delta = peak Q / Q0 - 1 (= Delta/U0); U0 = Q0/(pi r_b^2)"
            "/(omega L); delta_last: last spike before collapse",
        }


#: runs with fewer usable (unclipped) samples are left out
MIN_RUN_SAMPLES = 20


def measured_spikes(
    sensors: PathLike,
    *,
    cone: PathLike | Cone,
    spike_sigma_s: float = 0.5,
    min_rise: float = 0.04,
    collapse_drop: float = 0.5,
    reporter: Reporter = SILENT,
) -> MeasuredSpikes:
    """:func:`valvectl.sensors.spikes.detect_spikes` on every run (clock segment) of an
    ``ingest`` output, clipped samples left out."""
    from valvectl.config import Cone, load_cone
    from valvectl.sensors.spikes import detect_spikes
    from valvectl.sim.params import from_cone

    for name, v in (("spike_sigma_s", spike_sigma_s), ("min_rise", min_rise)):
        if not (v > 0 and math.isfinite(v)):
            raise ConfigError(f"{name} = {v}: expected a finite number > 0")
    if not 0 < collapse_drop < 1:
        raise ConfigError(f"collapse_drop = {collapse_drop}: expected 0 < collapse_drop < 1")
    cn = cone if isinstance(cone, Cone) else load_cone(cone)
    rec = read_record(sensors)
    t, Q, seg = rec.t, rec.Q, rec.segment
    cp = from_cone(cn)
    area_mm2 = math.pi * cn.geometry.r_b_mm**2
    runs: dict[str, list] = {
        k: []
        for k in (
            "segment",
            "Q0_mL_s",
            "U0",
            "n_spikes",
            "collapsed",
            "delta_last",
            "t_last_s",
            "t_collapse_s",
            "t_start_s",
            "t_end_s",
        )
    }
    spikes: dict[str, list] = {"segment": [], "t_s": [], "delta": []}
    for s in np.unique(seg):
        m = (seg == s) & ~rec.clipped
        if m.sum() < MIN_RUN_SAMPLES:
            reporter.info(f"segment {int(s)}: {int(m.sum())} usable samples, left out")
            continue
        r = detect_spikes(
            t[m], Q[m], spike_sigma_s=spike_sigma_s, min_rise=min_rise, collapse_drop=collapse_drop
        )
        k = r["last"]
        row = {
            "segment": int(s),
            "Q0_mL_s": r["Q0"],
            "U0": r["Q0"] * 1e3 / area_mm2 / cp.velocity_scale_mm_s,
            "n_spikes": len(r["amplitude"]),
            "collapsed": int(r["collapsed"]),
            "delta_last": float(r["amplitude"][k]) if k >= 0 else math.nan,
            "t_last_s": float(r["t_spike"][k]) if k >= 0 else math.nan,
            "t_collapse_s": r["t_collapse"],
            "t_start_s": float(t[m][0]),
            "t_end_s": float(t[m][-1]),
        }
        for key, v in row.items():
            runs[key].append(v)
        for ts, a in zip(r["t_spike"], r["amplitude"], strict=True):
            spikes["segment"].append(int(s))
            spikes["t_s"].append(float(ts))
            spikes["delta"].append(float(a))
    return MeasuredSpikes(runs, spikes, cp.omega_per_s, cp.velocity_scale_mm_s, cn.geometry.r_b_mm)


# ---------------------------------------------------------------------- synth logs
#: synth logs limits: the shortest duration scale and rate x scale every scenario works
#: at (ramps start at 2 s; the damage needs a few dozen lines), and the largest log
SYNTH_MIN_SCALE = 0.1
SYNTH_MIN_RATE_SCALE = 0.5
SYNTH_LONGEST_S = 110.0  # spikes (~108 s) at --duration-scale 1
SYNTH_MAX_SAMPLES = 4_000_000  # one hour at 1 kHz fits


@dataclass(frozen=True)
class SynthLogs:
    """What ``synth logs`` wrote: file names in ``out`` (SHA256SUMS last)."""

    out: Path
    files: list[str] = field(default_factory=list)


def default_rig() -> tuple[Rig, str]:
    """The sample data's rig (package data ``valvectl/data/rig.toml``, the same text as
    the repository's configs/rig.toml): ``(rig, TOML text)``."""
    import tomllib

    from valvectl.io.texts import read_package_text
    from valvectl.sensors.rig import rig_from_mapping

    text = read_package_text("rig.toml")
    return rig_from_mapping(tomllib.loads(text), path="(built-in rig.toml)"), text


def synth_logs(
    out: PathLike,
    *,
    kinds: Sequence[str] | None = None,
    seed: int = 0,
    rig: PathLike | None = None,
    rate: float = 50.0,
    duration_scale: float = 1.0,
    clean: bool = False,
    exact: bool = False,
    reporter: Reporter = SILENT,
) -> SynthLogs:
    """Synthetic logs with exact ground truth into the folder ``out`` (docs/sensors.md):
    ``KIND.log``, ``KIND.truth.csv.gz``, ``KIND.truth.json``, ``rig.toml``,
    ``SHA256SUMS``. ``rig``: a rig file (default: :func:`default_rig`). A failure
    midway removes the files and folders this call created."""
    from valvectl.sensors.rig import load_rig
    from valvectl.synth.logs import KINDS

    out = Path(out)
    kinds = list(kinds) if kinds else list(KINDS)
    for k in kinds:
        if k not in KINDS:
            raise ConfigError(f"option --kind = {k!r}: expected one of {', '.join(KINDS)}")
    if not 0 <= seed < 2**63:
        raise ConfigError(f"option --seed = {seed}: expected 0 <= seed < 2**63")
    if not (rate > 0 and math.isfinite(rate)):
        raise ConfigError(f"option --rate = {rate}: expected a positive number (Hz)")
    if not (math.isfinite(duration_scale) and duration_scale >= SYNTH_MIN_SCALE):
        raise ConfigError(
            f"option --duration-scale = {duration_scale}: expected a number "
            f">= {SYNTH_MIN_SCALE:g} (the scenarios' ramps start at 2 s and "
            "their events need a few seconds)"
        )
    if rate * duration_scale < SYNTH_MIN_RATE_SCALE:
        raise ConfigError(
            f"options --rate {rate:g} x --duration-scale {duration_scale:g} "
            f"= {rate * duration_scale:g}: expected >= "
            f"{SYNTH_MIN_RATE_SCALE:g} (too few samples per scenario to place "
            "the damage and events)"
        )
    longest = rate * SYNTH_LONGEST_S * duration_scale
    if longest > SYNTH_MAX_SAMPLES:
        raise ConfigError(
            f"options --rate {rate:g} x --duration-scale {duration_scale:g}: "
            f"{longest:.3g} samples in the longest scenario; expected at most "
            f"{SYNTH_MAX_SAMPLES:,} (~1 GB of memory per million)"
        )
    if out.exists() and not out.is_dir():
        raise ConfigError("option --out: exists and is not a folder", path=out)
    if rig is not None:
        from valvectl.io.texts import read_text

        rg = load_rig(rig)
        rig_text = read_text(rig)
    else:
        rg, rig_text = default_rig()
    # a failure from here on (disk full, ...) removes what this run created: folders
    # and files that did not exist before (files it replaced cannot be restored)
    created_dirs = [d for d in (out, *out.parents) if not d.exists()]
    new_files: list[Path] = []
    from valvectl.io.atomic import writable_folder

    try:
        writable_folder(out)
        written = _synth_logs_write(
            out, kinds, rg, rig_text, seed, rate, duration_scale, clean, exact, new_files, reporter
        )
    except BaseException:
        for f in new_files:
            f.unlink(missing_ok=True)
        for d in created_dirs:
            try:
                d.rmdir()
            except OSError:
                break
        raise
    return SynthLogs(out, written)


def _synth_logs_write(
    out: Path,
    kinds,
    rg,
    rig_text,
    seed,
    rate,
    duration_scale,
    clean,
    exact,
    new_files: list[Path],
    reporter: Reporter,
) -> list[str]:
    import gzip

    from valvectl.io.atomic import write_bytes_atomic, write_text_atomic
    from valvectl.provenance import sha256_file
    from valvectl.synth import logs as synth

    def track(name: str) -> Path:
        p = out / name
        if not p.exists():
            new_files.append(p)
        return p

    written = []
    write_text_atomic(track("rig.toml"), rig_text)
    written.append("rig.toml")
    for k in kinds:
        for stem, data, tab, tr in synth.make_kind(
            k,
            rg,
            seed,
            rate_hz=rate,
            duration_scale=duration_scale,
            damage=synth.Damage.none() if clean else None,
            exact=exact,
        ):
            write_bytes_atomic(track(f"{stem}.log"), data)
            meta = tab.pop("meta")
            # gzip with mtime 0: byte-identical for the same seed (checksums)
            write_bytes_atomic(
                track(f"{stem}.truth.csv.gz"), gzip.compress(synth.truth_csv(tab).encode(), mtime=0)
            )
            write_text_atomic(
                track(f"{stem}.truth.json"),
                synth.truth_json(
                    tr,
                    {
                        "kind": k,
                        "seed": seed,
                        "rate_hz": rate,
                        "duration_scale": duration_scale,
                        "damaged": not clean,
                        "log": f"{stem}.log",
                        "rig": "rig.toml",
                        "n_well_formed": len(tab["line_number"]),
                        **meta,
                        "command": f"valvectl synth logs --out DIR --seed {seed} --kind {k} "
                        f"--rate {rate:g} --duration-scale {duration_scale:g}"
                        + (" --clean" if clean else ""),
                    },
                ),
            )
            written += [f"{stem}.log", f"{stem}.truth.csv.gz", f"{stem}.truth.json"]
            reporter.info(
                f"{out / (stem + '.log')}: {len(data)} bytes, "
                f"{len(tab['line_number'])} well-formed data lines"
            )
    lines = [f"{sha256_file(out / n)}  {n}" for n in sorted(written)]
    write_text_atomic(track("SHA256SUMS"), "\n".join(lines) + "\n")
    return [*written, "SHA256SUMS"]
