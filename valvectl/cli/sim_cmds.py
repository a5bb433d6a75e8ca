"""CLI: ``simulate``, ``threshold``, ``calibrate``, ``spike-scan``, ``params``.

Thin shell: parse options, call :mod:`valvectl.sim`, write HDF5 through
:mod:`valvectl.io.h5`, print a short summary (stderr) or ``--json`` (stdout).
Heavy imports (numba, scipy) happen inside the commands.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import typer

from valvectl.cli._common import emit_json, info, parse_float_list, progress
from valvectl.errors import ConfigError, DataError

_T_MAX_HELP = "Duration in tau (a number, or e.g. '40pi'). Default 40pi = 20 periods."
_WORKERS_HELP = ("Local worker threads (default: all cores); with --scheduler local: LocalCluster "
                 "worker processes. Results do not depend on it.")
_SCHEDULER_HELP = ("Run the chunks on Dask: a scheduler address (tcp://host:8786), "
                   "'local' (a LocalCluster of processes here) or 'local-threads'; default "
                   "$DASK_SCHEDULER_ADDRESS, else local threads ('none' forces them). Needs "
                   "valvectl[dask]. Results do not depend on it.")


def _parse_tau(text: str, *, option: str) -> float:
    """``"125.6"``, ``"40pi"``, ``"40*pi"``, ``"pi"`` -> float."""
    t = text.strip().lower().replace(" ", "")
    m = re.fullmatch(r"([0-9.eE+-]*)\*?(pi)?", t)
    try:
        if m and m.group(2):
            v = (float(m.group(1)) if m.group(1) else 1.0) * math.pi
        else:
            v = float(t)
    except ValueError:
        raise ConfigError(f"option {option} = {text!r}: expected a number or e.g. 40pi") \
            from None
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"option {option} = {text!r}: expected a positive number")
    return v


def _params(abar: float, zeta: float, lam: float):
    from valvectl.sim.model import Params

    try:
        return Params(abar=abar, zeta=zeta, lam=lam)
    except ValueError as exc:
        raise ConfigError(f"option: {exc}") from None


def _cone(path: Path | None, seide_area: str = "as_written"):
    if path is None:
        return None, None
    from valvectl.config import load_cone
    from valvectl.sim.params import from_cone

    cone = load_cone(path)
    try:
        return cone, from_cone(cone, seide_area=seide_area)
    except ValueError as exc:
        raise ConfigError(str(exc), path=path) from None


def _available_memory() -> int | None:
    """Bytes of memory available now (Linux MemAvailable, else physical), or None."""
    import os

    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB"


#: the result is held in memory (and copied while written): at most this part of it
MEMORY_FRACTION = 0.5


def check_result_memory(n_u0: int, n_runs: int, *, available: int | None = None,
                        option: str = "--n-runs") -> None:
    """ConfigError unless the (nU x n_runs) float64 result fits in MEMORY_FRACTION of
    the available memory (the run would otherwise fill OUT.partial/ for hours and then
    fail, or take the machine down)."""
    need = 8 * int(n_u0) * int(n_runs)
    avail = _available_memory() if available is None else available
    if avail is None:
        avail = 16 * 2**30  # unknown: assume a 16 GiB machine
    if need > MEMORY_FRACTION * avail:
        raise ConfigError(
            f"option {option}: {n_runs} x {n_u0} U0: the result (float64) needs "
            f"{_gb(need)}, more than {MEMORY_FRACTION:g} x the {_gb(avail)} of memory "
            f"available; at most {int(MEMORY_FRACTION * avail / (8 * n_u0)):,} per U0 "
            "here (split the sweep over several outputs)")


def register(app: typer.Typer) -> None:
    app.command("simulate")(simulate)
    app.command("threshold")(threshold)
    app.command("calibrate")(calibrate)
    app.command("spike-scan")(spike_scan)
    app.command("params")(params)


# ----------------------------------------------------------------------- simulate
def simulate(
    out: Path = typer.Option(..., "--out", help="Output HDF5 (written atomically)."),
    u0: str = typer.Option(None, "--u0", help="U0 values: comma list or START:STOP:N."),
    u0_mm_s: str = typer.Option(None, "--u0-mm-s",
                                help="Mean flow velocities in mm/s (needs --cone): "
                                     "U0 = u/(omega L)."),
    cone: Path = typer.Option(None, "--cone", help="Cone TOML (dimensional bridge)."),
    n_runs: int = typer.Option(5000, "--n-runs", help="Runs per U0."),
    abar: float = typer.Option(None, "--abar",
                               help="alpha L/r_o [0.67; with --cone: the cone's]."),
    zeta: float = typer.Option(0.28, "--zeta", help="Damping ratio."),
    lam: float = typer.Option(0.311, "--lambda", help="Nonlinearity scale ell/r_o."),
    noise: str = typer.Option("ou", "--noise", help="none | ou | white | spike."),
    sigma: float = typer.Option(0.1, "--sigma", help="RMS of Xi relative to U0."),
    tau_c: float = typer.Option(1.33, "--tau-c", help="OU correlation time (tau)."),
    spike_amp: float = typer.Option(0.0, "--spike-amp", help="Spike Delta/U0."),
    spike_t: float = typer.Option(None, "--spike-t", help="Spike centre (tau) [16]."),
    spike_width: float = typer.Option(1.33, "--spike-width", help="Spike Sigma (tau)."),
    t_max: str = typer.Option("40pi", "--t-max", help=_T_MAX_HELP),
    dt: float = typer.Option(None, "--dt", help="Step (tau) [0.05, from the "
                                                "work-precision benchmark]."),
    x_div: float = typer.Option(1.0, "--x-div", help="Divergence threshold on x."),
    seed: int = typer.Option(0, "--seed", help="Random seed."),
    workers: int = typer.Option(None, "--workers", help=_WORKERS_HELP),
    scheduler: str = typer.Option(None, "--scheduler", help=_SCHEDULER_HELP),
    chunk_runs: int = typer.Option(2500, "--chunk-runs", help="Runs per chunk (the unit "
                                   "of work, progress and checkpoints); results do not "
                                   "depend on it."),
    checkpoint: bool = typer.Option(True, "--checkpoint/--no-checkpoint",
                                    help="Keep finished chunks in OUT.partial/ so a "
                                         "rerun after an interruption resumes."),
    method: str = typer.Option("rk4", "--method", help="euler | heun | rk4."),
    # --- pulsatile drive (issue 15) ---
    pulse_amp: float = typer.Option(None, "--pulse-amp", min=0.0, help="Pulsatile flow: "
                                    "U = U0 (1 + A sin(Omega tau + phase)) + Xi; A >= 0."),
    pulse_omega: float = typer.Option(None, "--pulse-omega", help="Pulse angular "
                                      "frequency Omega (tau units)."),
    pulse_bpm: float = typer.Option(None, "--pulse-bpm", help="Pulse rate in beats per "
                                    "minute (needs --cone): Omega = 2 pi bpm/60/omega."),
    pulse_phase: float = typer.Option(0.0, "--pulse-phase", help="Phase of the cycle at "
                                      "tau = 0 (rad)."),
    pulse_file: Path = typer.Option(None, "--pulse-file", help="CSV (t_s, Q_mL_s) of one "
                                    "period of a measured inflow, repeated; needs --cone "
                                    "(U = Q/(pi r_b^2)/(omega L)); its mean is U0 unless "
                                    "--u0/--u0-mm-s are given (then only its shape)."),
    pulse_harmonics: int = typer.Option(10, "--pulse-harmonics", min=1, max=1000,
                                        help="Fourier terms fitted to --pulse-file."),
    pulse_window: str = typer.Option(None, "--pulse-window", help="T0:T1 (s): the period "
                                     "taken from an ingest HDF5 --pulse-file (/sensors/Q)."),
) -> None:
    """Ensemble of waiting times of the paper's oscillator (Eq. 3), from rest.

    Writes /sim/U0, /sim/t_wait (nU x n_runs, tau, inf = no divergence by t_max),
    /sim/t_laminar (noise-free waiting time per U0) and all parameters as /sim attributes.

    Example: valvectl simulate --u0 0.29:0.33:5 --n-runs 5000 --out build/sim.h5
    """
    import numpy as np

    from valvectl.sim.ensemble import DEFAULT_DT, laminar_wait, simulate_ensemble
    from valvectl.sim.noise import DEFAULT_SPIKE_T, Noise

    tmax = _parse_tau(t_max, option="--t-max")
    if out.is_dir() or not out.resolve().parent.is_dir():
        raise ConfigError("option --out: expected a file path in an existing folder",
                          path=out)
    dt_v = DEFAULT_DT if dt is None else dt
    spike_t_v = DEFAULT_SPIKE_T if spike_t is None else spike_t
    cone_obj, cp = _cone(cone)
    from valvectl.app.pulse import PulseOptions, resolve_pulse  # issue 15
    from valvectl.cli._common import reporter

    pw = None
    if pulse_window is not None:
        try:
            pw = tuple(float(v) for v in pulse_window.split(":"))
        except ValueError:
            pw = ()
        if len(pw) != 2:
            raise ConfigError(f"option --pulse-window = {pulse_window!r}: expected T0:T1 "
                              "(seconds)")
    rp = resolve_pulse(PulseOptions(pulse_amp, pulse_omega, pulse_bpm, pulse_phase,
                                    pulse_file, pulse_harmonics, pw), cone_params=cp,
                       cone=cone_obj, reporter=reporter())
    if rp is not None and rp.file_u0 is not None and u0 is None and u0_mm_s is None:
        u0 = repr(rp.file_u0)  # the waveform's mean flow
    if (u0 is None) == (u0_mm_s is None):
        raise ConfigError("give exactly one of --u0 (dimensionless) or --u0-mm-s (with "
                          "--cone)")
    u_mm = None
    if u0_mm_s is not None:
        if cp is None:
            raise ConfigError("option --u0-mm-s needs --cone CONE.toml (for omega L)")
        u_mm = parse_float_list(u0_mm_s, option="--u0-mm-s")
        u0_arr = u_mm / cp.velocity_scale_mm_s
    else:
        u0_arr = parse_float_list(u0, option="--u0")
    abar_v = abar if abar is not None else (cp.abar if cp is not None else 0.67)
    if abar is None and cp is not None:
        info(f"abar = {cp.abar:.5g} from the cone (alpha L / r_o); override with --abar")
    p = _params(abar_v, zeta, lam)
    try:
        nz = Noise(kind=noise, sigma=sigma, tau_c=tau_c, spike_amp=spike_amp,
                   spike_t=spike_t_v, spike_width=spike_width)
    except ValueError as exc:
        raise ConfigError(f"option: {exc}") from None
    if n_runs < 1:
        raise ConfigError(f"option --n-runs = {n_runs}: expected >= 1")
    check_result_memory(u0_arr.size, n_runs)
    if workers is not None and workers < 1:
        raise ConfigError(f"option --workers = {workers}: expected >= 1")
    if chunk_runs < 1:
        raise ConfigError(f"option --chunk-runs = {chunk_runs}: expected >= 1")
    from valvectl.scale.executors import resolve_scheduler

    sched = resolve_scheduler(scheduler)
    config = {"u0": u0_arr, "u0_mm_s": u_mm, "cone": None if cone is None else str(cone),
              "n_runs": n_runs, "abar": p.abar, "zeta": p.zeta, "lambda": p.lam,
              "noise": nz.kind, "sigma": nz.sigma, "tau_c": nz.tau_c,
              "spike_amp": nz.spike_amp, "spike_t": nz.spike_t,
              "spike_width": nz.spike_width, "t_max": tmax, "dt": dt_v, "x_div": x_div,
              "seed": seed, "method": method, "workers": workers,
              **({} if rp is None else rp.attrs)}
    try:
        from valvectl.sim.ensemble import validate

        validate(u0_arr, n_runs, p, nz, t_max=tmax, dt=dt_v, x_div=x_div, seed=seed,
                 method=method, pulse=None if rp is None else rp.pulse)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    from valvectl.scale.checkpoint import checkpointed, maybe_checkpoint
    from valvectl.scale.executors import open_executor

    key_cfg = {k: v for k, v in config.items() if k != "workers"}
    key_cfg["chunk_runs"] = chunk_runs
    n_chunks = u0_arr.size * -(-n_runs // chunk_runs)
    with open_executor(workers=workers, scheduler=sched) as (ex, where), \
            maybe_checkpoint(out, "simulate", key_cfg, checkpoint) as ckpt:
        info(f"simulate: {u0_arr.size} U0 x {n_runs} runs, {method} dt={dt_v:g}, "
             f"noise={nz.kind}, t_max={tmax:.4g}; {n_chunks} chunk(s) on {where}")
        if ckpt is not None:
            if ckpt.discarded:
                info(f"checkpoint {ckpt.dir}: other parameters; removed, starting fresh")
            if ckpt.resumed:
                info(f"checkpoint {ckpt.dir}: resuming ({ckpt.finished()} chunk(s) "
                     "finished)")
            ex = checkpointed(ex, ckpt)
        try:
            with progress(u0_arr.size * n_runs, "simulate") as advance:
                tw = simulate_ensemble(u0_arr, n_runs, p, nz, t_max=tmax, dt=dt_v,
                                       x_div=x_div, seed=seed, method=method,
                                       workers=workers, progress=advance,
                                       chunk_runs=chunk_runs, executor=ex,
                                       pulse=None if rp is None else rp.pulse)
        except KeyboardInterrupt:
            if ckpt is not None and ckpt.finished():
                info(f"interrupted: {ckpt.finished()} of {n_chunks} chunks kept in "
                     f"{ckpt.dir}; rerun the same command to resume")
            raise
        if ckpt is not None and (ckpt.reused or ckpt.resumed):
            info(f"resumed: reused {ckpt.reused} of {n_chunks} chunks from the checkpoint")
    t_lam = laminar_wait(u0_arr, p, t_max=tmax, dt=dt_v, x_div=x_div, method=method,
                         pulse=None if rp is None else rp.pulse)
    # h5py & co. only now: the computation starts as early as possible
    from valvectl.io.h5 import h5_output, put, set_attrs
    from valvectl.provenance import Provenance

    prov = Provenance.build(config, [c for c in (cone, pulse_file) if c is not None])
    with h5_output(out, prov) as f:
        g = f.create_group("sim")
        put(g, "U0", u0_arr, units="1")
        put(g, "t_wait", tw, units="1", compress=True,
            description="first tau with x >= x_div; inf = censored at t_max")
        put(g, "t_laminar", t_lam, units="1",
            description="noise-free waiting time per U0 (tau; inf = none by t_max)")
        if u_mm is not None:
            put(g, "u0_mm_s", u_mm, units="mm/s")
        if rp is not None:  # issue 15
            from valvectl.sim.pulse import closure_phase

            put(g, "closure_phase", closure_phase(tw, rp.pulse), units="rad", compress=True,
                description="phase theta = Omega t_wait + phase of the cycle at closure, "
                            "in [0, 2 pi); NaN = censored")
        attrs = {k: v for k, v in config.items() if k not in ("u0", "u0_mm_s", "workers")}
        attrs["cone"] = attrs["cone"] or ""
        if cp is not None:
            attrs["omega_per_s"] = cp.omega_per_s
        set_attrs(g, attrs)
    if ckpt is not None:
        ckpt.remove()
    frac = np.isfinite(tw).mean(axis=1)
    for i, (u, fr, tl) in enumerate(zip(u0_arr, frac, t_lam, strict=True)):
        med = np.median(tw[i]) if fr > 0.5 else np.inf
        info(f"  U0={u:.5g}  diverged {100 * fr:5.1f}%  median t_wait {med:.4g}  "
             f"t_laminar {tl:.4g}")
    info(f"wrote {out}")


# ---------------------------------------------------------------------- threshold
_THRESHOLD_TOL_FLOOR = 1e-14
def threshold(
    abar: float = typer.Option(0.67, "--abar"),
    zeta: float = typer.Option(0.28, "--zeta"),
    lam: float = typer.Option(0.311, "--lambda"),
    x_div: float = typer.Option(1.0, "--x-div"),
    tol: float = typer.Option(1e-9, "--tol", help="Bisection bracket width on U0."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Noise-free thresholds U0_star and U0_saddle_node.

    U0_star: smallest U0 whose run from rest diverges (bisection to --tol with an exact
    energy criterion); U0_saddle_node: where x+ and x- meet (closed form).

    Example: valvectl threshold --json
    """
    from valvectl.sim.threshold import UndecidedError, u0_saddle_node, u0_star

    p = _params(abar, zeta, lam)
    if not (math.isfinite(x_div) and x_div > 0):
        raise ConfigError(f"option --x-div = {x_div}: expected a positive number")
    if not (math.isfinite(tol) and tol >= _THRESHOLD_TOL_FLOOR):
        raise ConfigError(f"option --tol = {tol:g}: expected >= {_THRESHOLD_TOL_FLOOR:g} "
                          "(U0_star ~ 0.3 cannot be resolved finer: float64 rounding, "
                          "and the trajectories are integrated to rtol 1e-12)")
    if not x_div > lam:
        raise ConfigError(f"option --x-div = {x_div:g}: the threshold needs x_div above the "
                          f"saddle, i.e. > --lambda = {lam:g} (the largest x+): a lower "
                          "x_div is crossed inside the well")
    try:
        us = u0_star(p, tol=tol, x_div=x_div)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    except OverflowError:
        raise ConfigError(f"options --abar {abar:g}, --zeta {zeta:g}, --lambda {lam:g}, "
                          f"--x-div {x_div:g}: the potential overflows float64 (numbers "
                          "out of range)") from None
    except UndecidedError as exc:
        raise DataError(f"U0_star undecided: {exc}") from None
    sn = u0_saddle_node(p)
    if json_out:
        emit_json({"U0_star": us, "U0_saddle_node": sn})
    else:
        typer.echo(f"U0_star        = {us:.9f}", err=True)
        typer.echo(f"U0_saddle_node = {sn:.9f}", err=True)


# ---------------------------------------------------------------------- calibrate
def calibrate(
    ratio: float = typer.Option(0.18, "--ratio", help="Measured hump/final ratio (the "
                                "SI's R; R and 1/R give the same lambda)."),
    u0_star: float = typer.Option(0.29, "--u0-star", help="Measured threshold U0_star."),
    abar: float = typer.Option(0.67, "--abar"),
    lam: float = typer.Option(None, "--lambda",
                              help="Skip step 1 and use this lambda (e.g. 0.311)."),
    json_out: bool = typer.Option(False, "--json"),
) -> None:
    """The SI's calibration of lambda and zeta from a ratio R and U0_star.

    lambda from the saddle-node ratio at U0_star, then zeta from U0_star. The SI's own
    numbers do not agree (docs/model.md).

    Example: valvectl calibrate --ratio 0.18 --u0-star 0.29 --abar 0.67 --json
    """
    from valvectl.sim.model import Params, saddle_node_u0
    from valvectl.sim.threshold import UndecidedError, lambda_from_ratio
    from valvectl.sim.threshold import calibrate as _cal

    # bad options (exit 2): each names its option and what is expected
    if not (math.isfinite(ratio) and ratio > 0):
        raise ConfigError(f"option --ratio = {ratio}: expected a positive number")
    if lam is None and ratio == 1.0:
        raise ConfigError("option --ratio = 1: x_- = x_+ at U0_star, i.e. U0_star would "
                          "be the saddle-node itself, where the run from rest ends on the "
                          "saddle and no zeta is defined; expected a ratio != 1")
    if not (math.isfinite(u0_star) and 0.0 < u0_star < 1.0):
        raise ConfigError(f"option --u0-star = {u0_star}: expected 0 < U0_star < 1 (the "
                          "saddle-node, above which no run converges, is below 1)")
    if not (math.isfinite(abar) and abar > 0):
        raise ConfigError(f"option --abar = {abar}: expected a positive number")
    if lam is not None:
        if not (math.isfinite(lam) and lam > 0):
            raise ConfigError(f"option --lambda = {lam}: expected a positive number")
        usn = saddle_node_u0(Params(abar=abar, zeta=1.0, lam=lam))
        if not u0_star < usn:
            raise ConfigError(
                f"option --u0-star = {u0_star}: expected < U0_saddle_node = {usn:.6g} of "
                f"--lambda {lam:g}, --abar {abar:g} (no well there: every run diverges)")
    lam_r = lambda_from_ratio(ratio, u0_star, abar) if lam is None else lam
    if not (math.isfinite(lam_r) and lam_r > 0):
        raise ConfigError(f"options --ratio {ratio:g}, --u0-star {u0_star:g}, --abar "
                          f"{abar:g}: lambda from the ratio = {lam_r:g}, out of float64 "
                          "range (expected a positive finite number)")
    # an impossible calibration (exit 1): the reason, with the lambda it was tried with
    try:
        cal = _cal(ratio, u0_star, abar, lam=lam_r)
    except (ValueError, UndecidedError) as exc:
        raise DataError(f"calibration impossible (lambda = {lam_r:.6g}): {exc}") from None
    except OverflowError:
        raise ConfigError(f"options --abar {abar:g}, lambda {lam_r:g}: the potential "
                          "overflows float64 (numbers out of range)") from None
    res = {"lambda": lam_r, "zeta": cal.zeta, "ratio": ratio, "U0_star": u0_star,
           "abar": abar, "x_minus": cal.x_minus, "x_plus": cal.x_plus}
    if json_out:
        emit_json(res)
    else:
        typer.echo(f"lambda = {lam_r:.6g}", err=True)
        typer.echo(f"zeta   = {cal.zeta:.6g}", err=True)
        typer.echo(f"x_-/x_+ at U0_star = {cal.x_minus / cal.x_plus:.4f}", err=True)


# --------------------------------------------------------------------- spike-scan
def spike_scan(
    u0: str = typer.Option("0.1:0.29:20", "--u0", help="U0 values (list or A:B:N)."),
    abar: float = typer.Option(0.67, "--abar"),
    zeta: float = typer.Option(0.28, "--zeta"),
    lam: float = typer.Option(0.311, "--lambda"),
    spike_t: float = typer.Option(None, "--spike-t", help="Spike centre (tau) [16]."),
    spike_width: float = typer.Option(1.33, "--spike-width", help="Sigma (tau)."),
    t_max: str = typer.Option("40pi", "--t-max", help=_T_MAX_HELP),
    dt: float = typer.Option(0.02, "--dt", help="rk4 step (tau)."),
    x_div: float = typer.Option(1.0, "--x-div"),
    d_max: float = typer.Option(5.0, "--d-max", help="Upper bracket of Delta/U0."),
    tol: float = typer.Option(1e-4, "--tol", help="Bisection tolerance on Delta/U0."),
    grid: str = typer.Option(None, "--grid", help="Also evaluate a Delta/U0 grid "
                                                  "(list or A:B:N) for the dotted map."),
    out: Path = typer.Option(None, "--out", help="Write /spike/... to this HDF5."),
    workers: int = typer.Option(None, "--workers", help=_WORKERS_HELP),
    scheduler: str = typer.Option(None, "--scheduler", help=_SCHEDULER_HELP),
    chunk_u0: int = typer.Option(8, "--chunk-u0", help="U0 values per piece of work "
                                 "(parallel inside a piece); results do not depend on it."),
    checkpoint: bool = typer.Option(True, "--checkpoint/--no-checkpoint",
                                    help="With --out: keep finished pieces in OUT.partial/ "
                                         "so a rerun resumes."),
    json_out: bool = typer.Option(False, "--json"),
) -> None:
    """Critical spike amplitude Delta_c(U0)/U0 (bisection per U0).

    Converge below, diverge above; optional (U0, Delta) grid for the dotted map.

    Example: valvectl spike-scan --u0 0.2:0.29:10 --json
    """
    import numpy as np

    from valvectl.scale.checkpoint import checkpointed, maybe_checkpoint
    from valvectl.scale.executors import open_executor, resolve_scheduler
    from valvectl.sim.noise import DEFAULT_SPIKE_T
    from valvectl.sim.spike import SpikeScanJob, plan_u0_blocks, run_spike_block

    u0_arr = parse_float_list(u0, option="--u0")
    p = _params(abar, zeta, lam)
    tmax = _parse_tau(t_max, option="--t-max")
    st = DEFAULT_SPIKE_T if spike_t is None else spike_t
    if spike_width <= 0 or np.any(u0_arr < 0):
        raise ConfigError("options: --spike-width must be > 0 and --u0 >= 0")
    if out is not None and (out.is_dir() or not out.resolve().parent.is_dir()):
        raise ConfigError("option --out: expected a file path in an existing folder",
                          path=out)
    if chunk_u0 < 1:
        raise ConfigError(f"option --chunk-u0 = {chunk_u0}: expected >= 1")
    if workers is not None and workers < 1:
        raise ConfigError(f"option --workers = {workers}: expected >= 1")
    sched = resolve_scheduler(scheduler)
    deltas = parse_float_list(grid, option="--grid") if grid else None
    if deltas is not None:
        check_result_memory(u0_arr.size, deltas.size, option="--grid")
    config = {"u0": u0_arr, "abar": p.abar, "zeta": p.zeta, "lambda": p.lam,
              "spike_t": st, "spike_width": spike_width, "t_max": tmax, "dt": dt,
              "x_div": x_div, "d_max": d_max, "tol": tol,
              "grid": None if deltas is None else deltas}
    job = SpikeScanJob(tuple(float(v) for v in u0_arr), p, float(st), float(spike_width),
                       float(tmax), float(dt), float(x_div), float(d_max), float(tol),
                       None if deltas is None else tuple(float(d) for d in deltas))
    try:  # the checks critical_amplitude makes, before any pool starts
        from valvectl.sim.spike import check_bisection
        from valvectl.sim.stepcheck import check_dt

        check_bisection(tol, d_max, names=("--tol", "--d-max"))
        check_dt("rk4", dt, p, float(np.max(u0_arr)) * (1 + d_max), x_div)
    except ValueError as exc:
        raise ConfigError(f"option: {exc}") from None
    blocks = plan_u0_blocks(u0_arr.size, chunk_u0)
    dc = np.full(u0_arr.size, np.nan)
    tw = None if deltas is None else np.full((deltas.size, u0_arr.size), np.nan)
    with open_executor(workers=workers, scheduler=sched) as (ex, where), \
            maybe_checkpoint(out, "spike-scan", {**config, "chunk_u0": chunk_u0},
                             checkpoint) as ckpt:
        info(f"spike-scan: {u0_arr.size} U0 in {len(blocks)} piece(s) on {where}")
        if ckpt is not None:
            ex = checkpointed(ex, ckpt)
        try:
            with progress(u0_arr.size, "spike-scan") as advance:
                for c, res in ex(run_spike_block, job, blocks):
                    dc[c.r0:c.r1] = res[0]
                    if tw is not None:
                        tw[:, c.r0:c.r1] = res[1]
                    advance(c.r1 - c.r0)
        except KeyboardInterrupt:
            if ckpt is not None and ckpt.finished():
                info(f"interrupted: {ckpt.finished()} of {len(blocks)} pieces kept in "
                     f"{ckpt.dir}; rerun the same command to resume")
            raise
        if ckpt is not None and (ckpt.reused or ckpt.resumed):
            info(f"resumed: reused {ckpt.reused} of {len(blocks)} pieces from the "
                 "checkpoint")
    if out is not None:
        from valvectl.io.h5 import h5_output, put, set_attrs
        from valvectl.provenance import Provenance

        with h5_output(out, Provenance.build(config)) as f:
            g = f.create_group("spike")
            put(g, "U0", u0_arr, units="1")
            put(g, "delta_c", dc, units="1",
                description="critical Delta/U0; 0: diverges without spike; inf: > d_max")
            if deltas is not None:
                put(g, "delta_grid", deltas, units="1")
                put(g, "t_wait", tw, units="1",
                    description="(n_delta, nU) waiting time, inf = converged")
            set_attrs(g, {k: v for k, v in config.items() if k not in ("u0", "grid")})
        if ckpt is not None:
            ckpt.remove()
    if json_out:
        emit_json({"U0": u0_arr, "delta_c": [float(v) if np.isfinite(v) else None
                                             for v in dc], "tol": tol})
    else:
        for u, d in zip(u0_arr, dc, strict=True):
            typer.echo(f"U0={u:.5g}  Delta_c/U0={d:.5g}", err=True)
        if out is not None:
            info(f"wrote {out}")


# ------------------------------------------------------------------------- params
def params(
    cone: Path = typer.Argument(..., help="Cone TOML file."),
    seide_area: str = typer.Option("as_written", "--seide-area",
                                   help="as_written: f_s/(r_b^2 - r_o^2) as printed; "
                                        "annulus: f_s/(pi (r_b^2 - r_o^2))."),
    json_out: bool = typer.Option(False, "--json"),
) -> None:
    """Dimensional bridge of a cone: omega, abar, omega L and the Seide pressure.

    abar = alpha L/r_o, U = u/(omega L), p_s = f_s / area (--seide-area).

    Example: valvectl params configs/cone_alpha20.toml --json
    """
    from valvectl.sim.params import SEIDE_AREAS, seide_readings

    if seide_area not in SEIDE_AREAS:
        raise ConfigError(f"option --seide-area = {seide_area!r}: expected "
                          f"{' | '.join(SEIDE_AREAS)}")
    c, cp = _cone(cone, seide_area)
    d = cp.to_dict()
    g, m = c.geometry, c.material
    d["seide_readings"] = seide_readings(m.E_Pa, m.nu, g.thickness_mm * 1e-3,
                                         g.r_b_mm * 1e-3, g.r_o_mm * 1e-3,
                                         alphas_deg=(g.alpha_deg,))
    if json_out:
        emit_json(d)
    else:
        typer.echo(f"omega        = {cp.omega_per_s:.5g} /s  (1/omega = "
                   f"{cp.time_scale_s:.4g} s)", err=True)
        typer.echo(f"abar         = {cp.abar:.5g}   (alpha L / r_o, alpha in rad)", err=True)
        typer.echo(f"omega L      = {cp.velocity_scale_mm_s:.5g} mm/s  (U = u / (omega L))",
                   err=True)
        typer.echo(f"p_s          = {cp.p_s_Pa:.5g} Pa  ({seide_area}; f_s = "
                   f"{cp.f_s_N:.4g} N)", err=True)
