"""The model family: ``simulate``, ``threshold``, ``calibrate``, ``spike-scan``, ``params``.

Plain functions: options in (plain values), validated here once (``ConfigError`` naming
the option; ``DataError`` for an impossible result), a result dataclass out. Outputs are
written through :mod:`valvectl.io.sim_h5`; sweeps run through
:func:`valvectl.app.runner.run_chunks` (executor, checkpoint, Ctrl-C). Nothing prints:
messages and progress go to the ``reporter``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from valvectl.app.report import SILENT, Reporter
from valvectl.app.runner import check_out_path, check_result_memory, check_workers, run_chunks
from valvectl.errors import ConfigError, DataError

#: default duration (tau): 20 periods
DEFAULT_T_MAX = 40 * math.pi
#: at most this many steps per run (as simulate: valvectl.sim.ensemble.validate)
MAX_STEPS = 5e7
#: below this --tol U0_star ~ 0.3 cannot be resolved (float64, rtol 1e-12 trajectories)
THRESHOLD_TOL_FLOOR = 1e-14


#: the numerical core's parameter names -> the options that set them
_OPTION_OF = {
    "u0": "--u0",
    "n_runs": "--n-runs",
    "t_max": "--t-max",
    "x_div": "--x-div",
    "seed": "--seed",
    "dt": "--dt",
    "method": "--method",
    "sigma": "--sigma",
    "tau_c": "--tau-c",
    "spike_amp": "--spike-amp",
    "spike_t": "--spike-t",
    "spike_width": "--spike-width",
    "sigma_ou": "--sigma-ou",
    "noise": "--noise",
    "abar": "--abar",
    "zeta": "--zeta",
    "lam": "--lambda",
    "lambda": "--lambda",
    "tol": "--tol",
    "d_max": "--d-max",
}


def option_error(exc: Exception, fallback: str = "") -> ConfigError:
    """ConfigError from a core ``ValueError`` whose message starts with a parameter name
    (``x_div must be > 0``): ``option --x-div: x_div must be > 0``; else ``fallback``
    (the options involved) in front."""
    import re

    msg = str(exc)
    if msg.startswith("option"):
        return ConfigError(msg)
    m = re.match(r"(?:t_max / )?([a-z_]+)\b", msg)
    if m and m.group(1) in _OPTION_OF:
        opt = _OPTION_OF[m.group(1)]
        if msg.startswith("t_max / dt"):
            opt = "--t-max / --dt"
        return ConfigError(f"option {opt}: {msg}")
    return ConfigError(f"{fallback or 'options'}: {msg}")


def model_params(abar: float, zeta: float, lam: float):
    """:class:`valvectl.sim.model.Params`, or ConfigError naming the bad value."""
    from valvectl.sim.model import Params

    try:
        return Params(abar=abar, zeta=zeta, lam=lam)
    except ValueError as exc:
        raise option_error(exc, "options --abar/--zeta/--lambda") from None


def load_cone_params(path: str | os.PathLike, seide_form: str = "as_written"):
    """``(Cone, ConeParams)`` of a cone TOML (ConfigError naming the file)."""
    from valvectl.config import load_cone
    from valvectl.sim.params import from_cone

    cone = load_cone(path)
    try:
        return cone, from_cone(cone, seide_form=seide_form)
    except ValueError as exc:
        raise ConfigError(str(exc), path=path) from None


# ----------------------------------------------------------------------- simulate
#: the t_wait quantiles of :meth:`SimulateResult.summary` (``simulate --json``)
SUMMARY_QUANTILES = (0.05, 0.25, 0.75, 0.95)


def compile_note(reporter: Reporter, module: str = "kernel") -> None:
    """Say so before the first, cold-cache compilation of the kernels of ``sim/<module>.py``
    (~10-20 s)."""
    from valvectl import _numba_cache

    if _numba_cache.is_cold(module):
        reporter.info(_numba_cache.COMPILING_NOTE.format(dir=_numba_cache.CACHE_DIR))


def simulator_backend(pulse: Any, reporter: Reporter = SILENT) -> str:
    """The kernel a sweep runs on here: ``"aot"`` (the ahead-of-time library,
    :mod:`valvectl.sim.aot`; built first, with a note, if missing) or ``"numba"`` (the
    njit kernels: the pulsatile drive, or no library to be had; the reason as a note)."""
    if pulse is not None:
        return "numba"
    from valvectl.sim import aot

    if aot.kernel(note=reporter.info) is not None:
        return "aot"
    why = aot.reason()
    if why and not why.startswith(aot.BACKEND_ENV):
        reporter.info(f"simulate: the njit kernels (no ahead-of-time kernel: {why})")
    return "numba"


@dataclass
class SimulateResult:
    """An ensemble: ``t_wait`` (nU, n_runs; tau, inf = censored), the noise-free
    ``t_laminar`` per U0, and the resolved configuration (written as /sim attributes)."""

    U0: np.ndarray
    t_wait: np.ndarray
    t_laminar: np.ndarray
    config: dict[str, Any]
    u0_mm_s: np.ndarray | None = None
    cone: Any = None  # ConeParams with --cone
    out: Path | None = None
    paths: np.ndarray | None = None  # (nU, K, n_tau) x(tau) with save_paths=K
    paths_tau: np.ndarray | None = None  # (n_tau,) the step ends n dt
    #: the kernel that ran: "aot" (valvectl.sim.aot) or "numba"
    kernel_backend: str = "numba"

    @property
    def diverged(self) -> np.ndarray:
        """Fraction of runs that diverged by t_max, per U0."""
        return np.isfinite(self.t_wait).mean(axis=1)

    @property
    def median(self) -> np.ndarray:
        """Median waiting time per U0 (inf unless more than half diverged)."""
        return np.array(
            [
                np.median(t) if f > 0.5 else np.inf
                for t, f in zip(self.t_wait, self.diverged, strict=True)
            ]
        )

    def summary(self) -> dict[str, Any]:
        """The ``simulate --json`` object: per U0 the fraction of runs diverged by t_max,
        the median (as :attr:`median`) and the 5/25/75/95 % quantiles of t_wait over all
        runs (a censored run counts as t_wait = inf; a quantile not reached by t_max is
        None) and the noise-free t_laminar (tau)."""

        def fin(v) -> float | None:
            return float(v) if np.isfinite(v) else None

        rows = []
        for u, t, f, med, tl in zip(
            self.U0, self.t_wait, self.diverged, self.median, self.t_laminar, strict=True
        ):
            q = np.quantile(t, SUMMARY_QUANTILES, method="inverted_cdf")
            rows.append(
                {
                    "U0": float(u),
                    "diverged": float(f),
                    "t_wait_median": fin(med),
                    **{
                        f"t_wait_q{round(100 * p):02d}": fin(v)
                        for p, v in zip(SUMMARY_QUANTILES, q, strict=True)
                    },
                    "t_laminar": fin(tl),
                }
            )
        return {
            "per_U0": rows,
            "n_runs": int(self.t_wait.shape[1]),
            "t_max": self.config.get("t_max"),
            "out": None if self.out is None else str(self.out),
        }

    def as_table(self) -> str:
        """The human summary of ``simulate``: one line per U0."""
        return "\n".join(
            f"  U0={u:.5g}  diverged {100 * fr:5.1f}%  median t_wait {med:.4g}  t_laminar {tl:.4g}"
            for u, fr, med, tl in zip(
                self.U0, self.diverged, self.median, self.t_laminar, strict=True
            )
        )

    def sim_attrs(self) -> dict[str, Any]:
        """The /sim group attributes: every parameter (not the arrays, not --workers)."""
        attrs = {k: v for k, v in self.config.items() if k not in ("u0", "u0_mm_s", "workers")}
        attrs["cone"] = attrs["cone"] or ""
        if self.cone is not None:
            attrs["omega_per_s"] = self.cone.omega_per_s
        return attrs


def simulate(
    *,
    u0: np.ndarray | None = None,
    u0_mm_s: np.ndarray | None = None,
    cone: str | os.PathLike | None = None,
    n_runs: int = 5000,
    abar: float | None = None,
    zeta: float = 0.28,
    lam: float = 0.311,
    noise: str = "ou",
    sigma: float = 0.1,
    tau_c: float = 1.33,
    sigma_ou: float | None = None,
    spike_amp: float = 0.0,
    spike_t: float | None = None,
    spike_width: float = 1.33,
    t_max: float = DEFAULT_T_MAX,
    dt: float | str | None = None,
    x_div: float = 1.0,
    seed: int = 0,
    method: str = "rk4",
    tol: float | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_runs: int = 2500,
    out: str | os.PathLike | None = None,
    checkpoint: bool = True,
    sim_attrs: Mapping[str, Any] | None = None,
    root_attrs: Mapping[str, Any] | None = None,
    pulse: Any = None,
    seed_by: str = "index",
    save_paths: int = 0,
    reporter: Reporter = SILENT,
) -> SimulateResult:
    """Ensemble of waiting times of the paper's oscillator (Eq. 3) from rest.

    ``u0`` (dimensionless) or ``u0_mm_s`` (with ``cone``: ``U0 = u/(omega L)``); ``abar``
    defaults to the cone's, else 0.67. With ``out``: written atomically
    (:func:`valvectl.io.sim_h5.write_sim`; ``sim_attrs`` added to /sim, ``root_attrs`` to
    the root), finished chunks kept in ``OUT.partial/`` meanwhile when ``checkpoint``.
    ``pulse``: a :class:`valvectl.app.pulse.PulseOptions` (issue 15: ``U = U0 (1 + P) +
    Xi``; a ``--pulse-file`` waveform's mean is U0 when neither ``u0`` nor ``u0_mm_s``
    is given); then ``/sim/closure_phase`` is written too.
    ``seed_by``: ``index`` (each U0's noise keyed by its position in the sweep) or
    ``value`` (keyed by the U0 value, U0 rounded to 12 significant digits: a sub-sweep
    reproduces the runs of a larger grid exactly).
    ``save_paths=K``: also x(tau) of runs 0..K-1 per U0 on the step ends tau = n dt
    (``paths``, ``/sim/paths``; NaN after a run diverged).
    ``dt="auto"``: the largest step the step check and the error model accept for a
    weak error (KS distance of the waiting-time distribution) <= ``tol``
    (:mod:`valvectl.sim.autostep`); /sim attributes ``dt`` (the step used), ``dt_rule``.
    """
    from valvectl.scale.executors import resolve_scheduler
    from valvectl.sim.ensemble import (
        DEFAULT_DT,
        laminar_wait,
        simulate_ensemble,
        simulate_paths,
        snap_values,
        validate,
        value_streams,
    )
    from valvectl.sim.noise import DEFAULT_SPIKE_T, Noise

    if not (math.isfinite(t_max) and t_max > 0):
        raise ConfigError(f"option --t-max = {t_max!r}: expected a positive number")
    check_out_path(out)
    auto = isinstance(dt, str)
    if auto and dt != "auto":
        raise ConfigError(f"option --dt = {dt!r}: expected a number or 'auto'")
    if tol is not None and not auto:
        raise ConfigError("option --tol: only used with --dt auto")
    dt_v = DEFAULT_DT if dt is None or auto else dt
    spike_t_v = DEFAULT_SPIKE_T if spike_t is None else spike_t
    cone_obj, cp = (None, None) if cone is None else load_cone_params(cone)
    rp = None
    if pulse is not None:
        from valvectl.app.pulse import resolve_pulse

        rp = resolve_pulse(pulse, cone_params=cp, cone=cone_obj, reporter=reporter)
        if rp is not None and rp.file_u0 is not None and u0 is None and u0_mm_s is None:
            u0 = np.array([rp.file_u0])  # the waveform's mean flow
    pl = None if rp is None else rp.pulse
    if (u0 is None) == (u0_mm_s is None):
        raise ConfigError("give exactly one of --u0 (dimensionless) or --u0-mm-s (with --cone)")
    u_mm = None
    if u0_mm_s is not None:
        if cp is None:
            raise ConfigError("option --u0-mm-s needs --cone CONE.toml (for omega L)")
        u_mm = np.asarray(u0_mm_s, dtype=float)
        u0_arr = u_mm / cp.velocity_scale_mm_s
    else:
        u0_arr = np.atleast_1d(np.asarray(u0, dtype=float))
    if abar is None and cp is not None:
        reporter.info(f"abar = {cp.abar:.5g} from the cone (alpha L / r_o); override with --abar")
    p = model_params(abar if abar is not None else (cp.abar if cp is not None else 0.67), zeta, lam)
    try:
        nz = Noise(
            kind=noise,
            sigma=sigma,
            tau_c=tau_c,
            spike_amp=spike_amp,
            spike_t=spike_t_v,
            spike_width=spike_width,
            sigma_ou=0.0 if sigma_ou is None else sigma_ou,
        )
    except ValueError as exc:
        raise option_error(exc, "noise options") from None
    if nz.kind == "quenched+ou" and sigma_ou is None:
        raise ConfigError(
            "option --sigma-ou: required with --noise quenched+ou (the RMS "
            "of the OU part relative to U0; --sigma is the per-run offset's)"
        )
    if sigma_ou is not None and nz.kind != "quenched+ou":
        raise ConfigError(
            f"option --sigma-ou: only used with --noise quenched+ou "
            f"(got --noise {nz.kind}; use --sigma)"
        )
    dt_extra = {}
    if auto:
        from valvectl.sim.autostep import DEFAULT_TOL, choose_dt

        tol_v = DEFAULT_TOL if tol is None else tol
        try:
            pick = choose_dt(
                method, u0_arr, p, nz, t_max=t_max, x_div=x_div, tol=tol_v, default_dt=DEFAULT_DT
            )
        except ValueError as exc:
            raise ConfigError(
                f"option {exc}" if str(exc).startswith("--") else f"option --dt auto: {exc}"
            ) from None
        dt_v = pick.dt
        dt_extra = {"dt_rule": pick.rule, "dt_tol": tol_v}
        reporter.info(f"simulate: --dt auto -> dt = {dt_v:g} ({pick.rule})")
    if n_runs < 1:
        raise ConfigError(f"option --n-runs = {n_runs}: expected >= 1")
    if seed_by not in ("index", "value"):
        raise ConfigError(f"option --seed-by = {seed_by!r}: expected index or value")
    if seed_by == "value":  # 0.29 and linspace(0.27, 0.31, 5)[2] = 0.29 + 1 ulp: one U0
        u0_arr = snap_values(u0_arr)
    if not 0 <= save_paths <= n_runs:
        raise ConfigError(f"option --save-paths = {save_paths}: expected 0..--n-runs ({n_runs})")

    check_result_memory(u0_arr.size, n_runs)
    check_workers(workers)
    if chunk_runs < 1:
        raise ConfigError(f"option --chunk-runs = {chunk_runs}: expected >= 1")
    sched = resolve_scheduler(scheduler)
    config = {
        "u0": u0_arr,
        "u0_mm_s": u_mm,
        "cone": None if cone is None else str(cone),
        "n_runs": n_runs,
        "abar": p.abar,
        "zeta": p.zeta,
        "lambda": p.lam,
        "noise": nz.kind,
        "sigma": nz.sigma,
        "tau_c": nz.tau_c,
        "spike_amp": nz.spike_amp,
        "spike_t": nz.spike_t,
        "spike_width": nz.spike_width,
        "t_max": t_max,
        "dt": dt_v,
        "x_div": x_div,
        "seed": seed,
        "method": method,
        "workers": workers,
    }
    if nz.kind == "quenched+ou":  # only there: the other kinds' checkpoint keys unchanged
        config["sigma_ou"] = nz.sigma_ou
    if rp is not None:
        config.update(rp.attrs)
    if seed_by != "index":  # likewise: the default runs' keys and attributes unchanged
        config["seed_by"] = seed_by
    if save_paths:
        config["save_paths"] = save_paths
    config.update(dt_extra)  # --dt auto only (fixed-dt checkpoint keys unchanged)
    try:
        validate(
            u0_arr,
            n_runs,
            p,
            nz,
            t_max=t_max,
            dt=dt_v,
            x_div=x_div,
            seed=seed,
            method=method,
            pulse=pl,
        )
    except ValueError as exc:
        raise option_error(exc) from None
    n_tau = int(math.ceil(t_max / dt_v - 1e-9)) + 1
    if save_paths and u0_arr.size * save_paths * n_tau * 24 > 2e9:
        raise ConfigError(
            f"option --save-paths = {save_paths}: {u0_arr.size} U0 x "
            f"{save_paths} paths x {n_tau} steps needs "
            f"{u0_arr.size * save_paths * n_tau * 24 / 1e9:.1f} GB (limit 2)"
        )
    key_cfg = {k: v for k, v in config.items() if k != "workers"}
    key_cfg["chunk_runs"] = chunk_runs
    n_chunks = u0_arr.size * -(-n_runs // chunk_runs)

    backend = simulator_backend(pl, reporter)
    if backend != "aot" or save_paths:  # the njit kernels: numba's cache
        compile_note(reporter)

    def banner(where: str) -> str:
        return (
            f"simulate: {u0_arr.size} U0 x {n_runs} runs, {method} dt={dt_v:g}, "
            f"noise={nz.kind}, t_max={t_max:.4g}; {n_chunks} chunk(s) on {where}; "
            f"kernel {backend}"
        )

    def shapes(c):  # a chunk's (t_wait, steps)
        return ((c.r1 - c.r0,), (c.r1 - c.r0,))

    # the output lock is held by run_chunks until the output is written
    with run_chunks(
        command="simulate",
        config=key_cfg,
        n_chunks=n_chunks,
        unit="chunk",
        out=out,
        checkpoint=checkpoint,
        workers=workers,
        scheduler=sched,
        reporter=reporter,
        banner=banner,
        chunk_shapes=shapes,
    ) as sweep:
        streams = None if seed_by == "index" else value_streams(u0_arr)
        with reporter.progress(u0_arr.size * n_runs, "simulate") as advance:
            tw = simulate_ensemble(
                u0_arr,
                n_runs,
                p,
                nz,
                t_max=t_max,
                dt=dt_v,
                x_div=x_div,
                seed=seed,
                method=method,
                workers=workers,
                progress=advance,
                chunk_runs=chunk_runs,
                executor=sweep.executor,
                pulse=pl,
                streams=streams,
            )
        t_lam = laminar_wait(u0_arr, p, t_max=t_max, dt=dt_v, x_div=x_div, method=method, pulse=pl)
        res = SimulateResult(
            u0_arr, tw, t_lam, config, u_mm, cp, None if out is None else Path(out)
        )
        res.kernel_backend = backend
        if save_paths:
            rec = [
                simulate_paths(
                    float(u),
                    save_paths,
                    p,
                    nz,
                    t_max=t_max,
                    dt=dt_v,
                    x_div=x_div,
                    seed=seed,
                    method=method,
                    iu=i if streams is None else int(streams[i]),
                )
                for i, u in enumerate(u0_arr)
            ]
            res.paths, res.paths_tau = np.stack([r["x"] for r in rec]), rec[0]["t"]
        if out is not None:  # written under the output lock, then the checkpoint removed
            from valvectl.io.sim_h5 import SimData, write_sim
            from valvectl.provenance import Provenance

            data = SimData(
                u0_arr,
                tw,
                t_lam,
                {**res.sim_attrs(), **(sim_attrs or {})},
                u_mm,
                paths=res.paths,
                paths_tau=res.paths_tau,
            )
            if pl is not None:
                from valvectl.sim.pulse import closure_phase

                data.closure_phase = closure_phase(tw, pl)
            inputs = [c for c in (cone, None if pulse is None else pulse.file) if c is not None]
            write_sim(
                out,
                data,
                Provenance.build(config, inputs),
                root_attrs={"kernel_backend": backend, **(root_attrs or {})},
            )
            sweep.done()
    return res


# ---------------------------------------------------------------------- threshold
@dataclass(frozen=True)
class ThresholdResult:
    U0_star: float
    U0_saddle_node: float

    def as_dict(self) -> dict[str, float]:
        return {"U0_star": self.U0_star, "U0_saddle_node": self.U0_saddle_node}

    def as_table(self) -> str:
        return f"U0_star        = {self.U0_star:.9f}\nU0_saddle_node = {self.U0_saddle_node:.9f}"


def threshold(
    *,
    abar: float = 0.67,
    zeta: float = 0.28,
    lam: float = 0.311,
    x_div: float = 1.0,
    tol: float = 1e-9,
) -> ThresholdResult:
    """Noise-free thresholds: ``U0_star`` (smallest U0 whose run from rest diverges,
    bisection to ``tol`` with an exact energy criterion) and ``U0_saddle_node``."""
    from valvectl.sim.threshold import UndecidedError, u0_saddle_node, u0_star

    p = model_params(abar, zeta, lam)
    if not (math.isfinite(x_div) and x_div > 0):
        raise ConfigError(f"option --x-div = {x_div}: expected a positive number")
    if not (math.isfinite(tol) and tol >= THRESHOLD_TOL_FLOOR):
        raise ConfigError(
            f"option --tol = {tol:g}: expected >= {THRESHOLD_TOL_FLOOR:g} "
            "(U0_star ~ 0.3 cannot be resolved finer: float64 rounding, "
            "and the trajectories are integrated to rtol 1e-12)"
        )
    if not x_div > lam:
        raise ConfigError(
            f"option --x-div = {x_div:g}: the threshold needs x_div above the "
            f"saddle, i.e. > --lambda = {lam:g} (the largest x+): a lower "
            "x_div is crossed inside the well"
        )
    try:
        us = u0_star(p, tol=tol, x_div=x_div)
    except ValueError as exc:
        raise option_error(
            exc, f"options --abar {abar:g}, --zeta {zeta:g}, --lambda {lam:g}, --x-div {x_div:g}"
        ) from None
    except OverflowError:
        raise ConfigError(
            f"options --abar {abar:g}, --zeta {zeta:g}, --lambda {lam:g}, "
            f"--x-div {x_div:g}: the potential overflows float64 (numbers "
            "out of range)"
        ) from None
    except UndecidedError as exc:
        raise DataError(f"U0_star undecided: {exc}") from None
    return ThresholdResult(us, u0_saddle_node(p))


# ---------------------------------------------------------------------- calibrate
@dataclass(frozen=True)
class CalibrateResult:
    lam: float
    zeta: float
    ratio: float
    U0_star: float
    abar: float
    x_minus: float
    x_plus: float

    def as_dict(self) -> dict[str, float]:
        return {
            "lambda": self.lam,
            "zeta": self.zeta,
            "ratio": self.ratio,
            "U0_star": self.U0_star,
            "abar": self.abar,
            "x_minus": self.x_minus,
            "x_plus": self.x_plus,
        }

    def as_table(self) -> str:
        return (
            f"lambda = {self.lam:.6g}\nzeta   = {self.zeta:.6g}\n"
            f"x_-/x_+ at U0_star = {self.x_minus / self.x_plus:.4f}"
        )


def calibrate(
    *, ratio: float = 0.18, u0_star: float = 0.29, abar: float = 0.67, lam: float | None = None
) -> CalibrateResult:
    """The SI's calibration: lambda from the saddle-node ratio at ``u0_star`` (unless
    ``lam`` is given), then zeta from ``u0_star``."""
    from valvectl.sim.model import Params, saddle_node_u0
    from valvectl.sim.threshold import UndecidedError, lambda_from_ratio
    from valvectl.sim.threshold import calibrate as _cal

    # bad options (exit 2): each names its option and what is expected
    if not (math.isfinite(ratio) and ratio > 0):
        raise ConfigError(f"option --ratio = {ratio}: expected a positive number")
    if lam is None and ratio == 1.0:
        raise ConfigError(
            "option --ratio = 1: x_- = x_+ at U0_star, i.e. U0_star would "
            "be the saddle-node itself, where the run from rest ends on the "
            "saddle and no zeta is defined; expected a ratio != 1"
        )
    if not (math.isfinite(u0_star) and 0.0 < u0_star < 1.0):
        raise ConfigError(
            f"option --u0-star = {u0_star}: expected 0 < U0_star < 1 (the "
            "saddle-node, above which no run converges, is below 1)"
        )
    from valvectl.sim.model import PARAM_MIN

    if not (math.isfinite(abar) and abar >= PARAM_MIN):
        raise ConfigError(f"option --abar = {abar}: expected a number >= {PARAM_MIN:g}")
    if lam is not None:
        if not (math.isfinite(lam) and lam >= PARAM_MIN):
            raise ConfigError(f"option --lambda = {lam}: expected a number >= {PARAM_MIN:g}")
        usn = saddle_node_u0(Params(abar=abar, zeta=1.0, lam=lam))
        if not u0_star < usn:
            raise ConfigError(
                f"option --u0-star = {u0_star}: expected < U0_saddle_node = {usn:.6g} of "
                f"--lambda {lam:g}, --abar {abar:g} (no well there: every run diverges)"
            )
    lam_r = lambda_from_ratio(ratio, u0_star, abar) if lam is None else lam
    if not (math.isfinite(lam_r) and lam_r > 0):
        raise ConfigError(
            f"options --ratio {ratio:g}, --u0-star {u0_star:g}, --abar "
            f"{abar:g}: lambda from the ratio = {lam_r:g}, out of float64 "
            "range (expected a positive finite number)"
        )
    # an impossible calibration (exit 1): the reason, with the lambda it was tried with
    try:
        cal = _cal(ratio, u0_star, abar, lam=lam_r)
    except (ValueError, UndecidedError) as exc:
        raise DataError(f"calibration impossible (lambda = {lam_r:.6g}): {exc}") from None
    except OverflowError:
        raise ConfigError(
            f"options --abar {abar:g}, lambda {lam_r:g}: the potential "
            "overflows float64 (numbers out of range)"
        ) from None
    return CalibrateResult(lam_r, cal.zeta, ratio, u0_star, abar, cal.x_minus, cal.x_plus)


# --------------------------------------------------------------------- spike-scan
@dataclass
class SpikeScanResult:
    """``delta_c`` (critical Delta/U0 per U0: 0 diverges without a spike, inf above
    d_max), the optional grid's waiting times (n_delta, nU) and the configuration."""

    U0: np.ndarray
    delta_c: np.ndarray
    config: dict[str, Any]
    delta_grid: np.ndarray | None = None
    t_wait: np.ndarray | None = None
    out: Path | None = None

    def spike_attrs(self) -> dict[str, Any]:
        return {k: v for k, v in self.config.items() if k not in ("u0", "grid")}

    def as_dict(self) -> dict[str, Any]:
        """The ``spike-scan --json`` object (inf above d_max as None)."""
        return {
            "U0": self.U0,
            "tol": self.config["tol"],
            "delta_c": [float(v) if np.isfinite(v) else None for v in self.delta_c],
        }

    def as_table(self) -> str:
        lines = [
            f"U0={u:.5g}  Delta_c/U0={d:.5g}" for u, d in zip(self.U0, self.delta_c, strict=True)
        ]
        return "\n".join(lines + ([] if self.out is None else [f"wrote {self.out}"]))


@dataclass(frozen=True)
class SpikeMap:
    """A rectangular (Delta/U0*, U0/U0*) map of waiting times stored beside a scan."""

    u0_over_star: np.ndarray
    delta_over_u0_star: np.ndarray
    t_wait: np.ndarray = field(repr=False)


def spike_scan(
    *,
    u0: np.ndarray,
    abar: float = 0.67,
    zeta: float = 0.28,
    lam: float = 0.311,
    spike_t: float | None = None,
    spike_width: float = 1.33,
    t_max: float = DEFAULT_T_MAX,
    dt: float = 0.02,
    x_div: float = 1.0,
    d_max: float = 5.0,
    tol: float = 1e-4,
    grid: np.ndarray | None = None,
    out: str | os.PathLike | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_u0: int = 8,
    checkpoint: bool = True,
    spike_attrs: Mapping[str, Any] | None = None,
    spike_map: SpikeMap | None = None,
    root_attrs: Mapping[str, Any] | None = None,
    reporter: Reporter = SILENT,
) -> SpikeScanResult:
    """Critical spike amplitude ``Delta_c(U0)/U0`` by bisection per U0 (converge below,
    diverge above), optionally on a ``Delta/U0`` grid too. With ``out``: written
    atomically (``spike_attrs``/``spike_map`` added), pieces checkpointed meanwhile."""
    from valvectl.scale.executors import resolve_scheduler
    from valvectl.sim import spike as sp
    from valvectl.sim.noise import DEFAULT_SPIKE_T
    from valvectl.sim.stepcheck import check_dt

    u0_arr = np.atleast_1d(np.asarray(u0, dtype=float))
    p = model_params(abar, zeta, lam)
    if not (math.isfinite(t_max) and t_max > 0):
        raise ConfigError(f"option --t-max = {t_max!r}: expected a positive number")
    st = DEFAULT_SPIKE_T if spike_t is None else spike_t
    # each option checked by name (NaN passes every "<= 0" test and gave delta_c = 0)
    if not (u0_arr.size and np.all(np.isfinite(u0_arr)) and np.all(u0_arr >= 0)):
        raise ConfigError("option --u0: expected finite numbers >= 0")
    if not (math.isfinite(spike_width) and spike_width > 0):
        raise ConfigError(f"option --spike-width = {spike_width!r}: expected a positive number")
    if not (math.isfinite(st) and 0 <= st < t_max):
        raise ConfigError(
            f"option --spike-t = {st!r}: expected 0 <= spike_t < --t-max = "
            f"{t_max:g} (a spike after the run cannot act)"
        )
    if not (math.isfinite(x_div) and x_div > p.lam):
        raise ConfigError(
            f"option --x-div = {x_div!r}: expected a number above the saddle, "
            f"i.e. > --lambda = {p.lam:g} (the largest x+): a lower x_div is "
            "crossed inside the well, so every run would count as diverged"
        )
    check_out_path(out)
    if chunk_u0 < 1:
        raise ConfigError(f"option --chunk-u0 = {chunk_u0}: expected >= 1")
    check_workers(workers)
    sched = resolve_scheduler(scheduler)
    deltas = None if grid is None else np.asarray(grid, dtype=float)
    if deltas is not None:
        check_result_memory(u0_arr.size, deltas.size, option="--grid")
    config = {
        "u0": u0_arr,
        "abar": p.abar,
        "zeta": p.zeta,
        "lambda": p.lam,
        "spike_t": st,
        "spike_width": spike_width,
        "t_max": t_max,
        "dt": dt,
        "x_div": x_div,
        "d_max": d_max,
        "tol": tol,
        "grid": deltas,
    }
    job = sp.SpikeScanJob(
        tuple(float(v) for v in u0_arr),
        p,
        float(st),
        float(spike_width),
        float(t_max),
        float(dt),
        float(x_div),
        float(d_max),
        float(tol),
        None if deltas is None else tuple(float(d) for d in deltas),
    )
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"option --dt = {dt!r}: expected a positive number")
    if t_max / dt > MAX_STEPS:
        raise ConfigError(
            f"options --t-max / --dt = {t_max / dt:.3g} steps per run: "
            f"expected at most {MAX_STEPS:.3g}"
        )
    try:  # the checks critical_amplitude makes, before any pool starts
        sp.check_bisection(tol, d_max, names=("--tol", "--d-max"))
        check_dt("rk4", dt, p, float(np.max(u0_arr)) * (1 + d_max), x_div)
    except ValueError as exc:
        raise option_error(exc) from None
    blocks = sp.plan_u0_blocks(u0_arr.size, chunk_u0)
    dc = np.full(u0_arr.size, np.nan)
    tw = None if deltas is None else np.full((deltas.size, u0_arr.size), np.nan)
    compile_note(reporter)

    def shapes(c):  # a piece's (delta_c,) or (delta_c, t_wait)
        n = c.r1 - c.r0
        return ((n,),) if deltas is None else ((n,), (deltas.size, n))

    # the output lock is held by run_chunks until the output is written
    with run_chunks(
        command="spike-scan",
        config={**config, "chunk_u0": chunk_u0},
        n_chunks=len(blocks),
        unit="piece",
        out=out,
        checkpoint=checkpoint,
        workers=workers,
        scheduler=sched,
        reporter=reporter,
        banner=lambda where: f"spike-scan: {u0_arr.size} U0 in {len(blocks)} piece(s) on {where}",
        chunk_shapes=shapes,
    ) as sweep:
        with reporter.progress(u0_arr.size, "spike-scan") as advance:
            for c, r in sweep.executor(sp.run_spike_block, job, blocks):
                dc[c.r0 : c.r1] = r[0]
                if tw is not None:
                    tw[:, c.r0 : c.r1] = r[1]
                advance(c.r1 - c.r0)
        res = SpikeScanResult(u0_arr, dc, config, deltas, tw, None if out is None else Path(out))
        if out is not None:
            from valvectl.io.sim_h5 import SpikeData, write_spike
            from valvectl.provenance import Provenance

            m = spike_map
            data = SpikeData(
                u0_arr,
                dc,
                {**res.spike_attrs(), **(spike_attrs or {})},
                deltas,
                tw,
                *((m.u0_over_star, m.delta_over_u0_star, m.t_wait) if m is not None else ()),
            )
            write_spike(out, data, Provenance.build(config), root_attrs=root_attrs)
            sweep.done()
    return res


# ------------------------------------------------------------------------- params
@dataclass(frozen=True)
class ConeResult:
    """A cone's dimensionless parameters and scales, and every Seide reading."""

    params: Any  # valvectl.sim.params.ConeParams
    seide_readings: list[dict]

    def as_dict(self) -> dict[str, Any]:
        return {**self.params.to_dict(), "seide_readings": self.seide_readings}

    def as_table(self) -> str:
        """The human summary of ``valvectl params``."""
        cp = self.params
        return "\n".join(
            (
                f"omega        = {cp.omega_per_s:.5g} /s  (1/omega = {cp.time_scale_s:.4g} s)",
                f"abar         = {cp.abar:.5g}   (alpha L / r_o, alpha in rad)",
                f"omega L      = {cp.velocity_scale_mm_s:.5g} mm/s  (U = u / (omega L))",
                f"p_s          = {cp.p_s_Pa:.5g} Pa  ({cp.p_s_form}; f_s = {cp.f_s_N:.4g} N)",
            )
        )


def cone_params(cone: str | os.PathLike, *, seide_form: str = "as_written") -> ConeResult:
    """omega, abar, omega L and the Seide pressure of a cone file (``seide_form``: a
    reading of the SI's formula, :data:`valvectl.fit.seide.SEIDE_FORMS`; docs/sensors.md)."""
    from valvectl.fit.seide import SEIDE_FORMS, canonical_seide_form
    from valvectl.sim.params import seide_readings

    try:
        form = canonical_seide_form(seide_form)
    except ValueError:
        raise ConfigError(
            f"option --seide-form = {seide_form!r}: expected {' | '.join(SEIDE_FORMS)}"
        ) from None
    c, cp = load_cone_params(cone, form)
    g, m = c.geometry, c.material
    readings = seide_readings(
        m.E_Pa,
        m.nu,
        g.thickness_mm * 1e-3,
        g.r_b_mm * 1e-3,
        g.r_o_mm * 1e-3,
        alphas_deg=(g.alpha_deg,),
    )
    return ConeResult(cp, readings)
