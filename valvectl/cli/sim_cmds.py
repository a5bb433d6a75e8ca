"""CLI: ``simulate``, ``threshold``, ``calibrate``, ``spike-scan``, ``params``.

Parse the options, call :mod:`valvectl.app.sim`, print a short summary (stderr) or
``--json`` (stdout).
"""

from __future__ import annotations

import enum
import math
import re
from pathlib import Path

import typer

from valvectl.cli._common import emit_json, info, parse_float_list, reporter
from valvectl.errors import ConfigError
from valvectl.fit.seide import SeideForm


class NoiseKind(enum.StrEnum):
    none = "none"
    ou = "ou"
    white = "white"
    spike = "spike"
    quenched = "quenched"
    quenched_ou = "quenched+ou"


class SeedBy(enum.StrEnum):
    index = "index"
    value = "value"


class Method(enum.StrEnum):
    euler = "euler"
    heun = "heun"
    rk4 = "rk4"


_T_MAX_HELP = "Duration in tau (a number, or e.g. '40pi'). Default 40pi = 20 periods."
_WORKERS_HELP = ("Local worker threads (default: all cores); with --scheduler local: LocalCluster "
                 "worker processes. Results do not depend on it.")
_SCHEDULER_HELP = ("Run the chunks on Dask: a scheduler address (tcp://host:8786), "
                   "'local' (a LocalCluster of processes here) or 'local-threads'; default "
                   "$DASK_SCHEDULER_ADDRESS, else local threads ('none' forces them). Needs "
                   "valvectl[dask]. Results do not depend on it.")
_JSON_HELP = "Print the results as one JSON object on stdout."


def _abar(default: float | None, extra: str = ""):
    return typer.Option(default, "--abar", help=f"alpha L / r_o (alpha in rad){extra}.")


def _zeta():
    return typer.Option(0.28, "--zeta", help="Damping ratio zeta.")


def _lam():
    return typer.Option(0.311, "--lambda", help="Nonlinearity scale lambda = ell / r_o.")


def _x_div():
    return typer.Option(1.0, "--x-div", help="Divergence threshold on x.")


def _json():
    return typer.Option(False, "--json", help=_JSON_HELP)


def _workers():
    return typer.Option(None, "--workers", min=1, help=_WORKERS_HELP)


def _scheduler():
    return typer.Option(None, "--scheduler", help=_SCHEDULER_HELP)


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


def _window(text: str) -> tuple[float, float]:
    try:
        t0, t1 = (float(v) for v in text.split(":"))
    except ValueError:
        raise ConfigError(f"option --pulse-window = {text!r}: expected T0:T1 (seconds)") \
            from None
    return t0, t1


def register(app: typer.Typer) -> None:
    app.command("simulate")(simulate)
    app.command("threshold")(threshold)
    app.command("calibrate")(calibrate)
    app.command("spike-scan")(spike_scan)
    app.command("params")(params)


def simulate(
    out: Path = typer.Option(..., "--out", help="Output HDF5 (written atomically)."),
    u0: str = typer.Option(None, "--u0", help="U0 values: comma list or START:STOP:N."),
    u0_mm_s: str = typer.Option(None, "--u0-mm-s",
                                help="Mean flow velocities in mm/s (needs --cone): "
                                     "U0 = u/(omega L)."),
    cone: Path = typer.Option(None, "--cone", help="Cone TOML (dimensional bridge)."),
    n_runs: int = typer.Option(5000, "--n-runs", min=1, help="Runs per U0."),
    abar: float = _abar(None, " [0.67; with --cone: the cone's]"),
    zeta: float = _zeta(),
    lam: float = _lam(),
    noise: NoiseKind = typer.Option(NoiseKind.ou, "--noise", help="Flow noise Xi: quenched "
                                    "= one offset N(0, (sigma U0)^2) per run, held; "
                                    "quenched+ou = that plus OU of RMS --sigma-ou."),
    sigma: float = typer.Option(0.1, "--sigma", help="RMS of Xi relative to U0 (quenched: "
                                "of the per-run offset)."),
    tau_c: float = typer.Option(1.33, "--tau-c", help="OU correlation time (tau)."),
    sigma_ou: float = typer.Option(None, "--sigma-ou", help="quenched+ou: RMS of the OU "
                                   "part relative to U0 (required there)."),
    spike_amp: float = typer.Option(0.0, "--spike-amp", help="Spike Delta/U0."),
    spike_t: float = typer.Option(None, "--spike-t", help="Spike centre (tau) [16]."),
    spike_width: float = typer.Option(1.33, "--spike-width", help="Spike Sigma (tau)."),
    t_max: str = typer.Option("40pi", "--t-max", help=_T_MAX_HELP),
    dt: str = typer.Option(None, "--dt", help="Step (tau) [0.05, from the "
                           "work-precision benchmark], or 'auto': the largest step whose "
                           "predicted weak error of the t_wait distribution (KS "
                           "distance) is <= --tol and that the step check accepts."),
    tol: float = typer.Option(None, "--tol", help="With --dt auto: the weak error allowed "
                              "(KS distance of the t_wait distribution) [0.02]."),
    x_div: float = _x_div(),
    seed: int = typer.Option(0, "--seed", help="Random seed."),
    workers: int = _workers(),
    scheduler: str = _scheduler(),
    chunk_runs: int = typer.Option(2500, "--chunk-runs", min=1, help="Runs per chunk (the unit "
                                   "of work, progress and checkpoints); results do not "
                                   "depend on it."),
    checkpoint: bool = typer.Option(True, "--checkpoint/--no-checkpoint",
                                    help="Keep finished chunks in OUT.partial/ so a "
                                         "rerun after an interruption resumes."),
    method: Method = typer.Option(Method.rk4, "--method", help="Integrator."),
    pulse_amp: float = typer.Option(None, "--pulse-amp", min=0.0, help="Pulsatile flow: "
                                    "U = U0 (1 + A sin(Omega tau + phase)) + Xi; A >= 0."),
    pulse_omega: float = typer.Option(None, "--pulse-omega",
                                      help="Pulse angular frequency Omega (tau units)."),
    pulse_bpm: float = typer.Option(None, "--pulse-bpm", help="Pulse rate in beats per "
                                    "minute (needs --cone): Omega = 2 pi bpm/60/omega."),
    pulse_phase: float = typer.Option(0.0, "--pulse-phase",
                                      help="Phase of the cycle at tau = 0 (rad)."),
    pulse_file: Path = typer.Option(None, "--pulse-file", help="CSV (t_s, Q_mL_s) of one "
                                    "period of a measured inflow, repeated; needs --cone; "
                                    "its mean is U0 unless --u0/--u0-mm-s are given."),
    pulse_harmonics: int = typer.Option(10, "--pulse-harmonics", min=1, max=1000,
                                        help="Fourier terms fitted to --pulse-file."),
    pulse_window: str = typer.Option(None, "--pulse-window", help="T0:T1 (s): the period "
                                     "taken from an ingest HDF5 --pulse-file (/sensors/Q)."),
    seed_by: SeedBy = typer.Option(SeedBy.index, "--seed-by", help="Key of each U0's "
                                   "noise: index (its position in the sweep) or value (the "
                                   "U0 value, to 12 digits: a sub-sweep reproduces the runs "
                                   "of a larger grid)."),
    save_paths: int = typer.Option(0, "--save-paths", min=0, help="Also write x(tau) of "
                                   "the first K runs per U0 as /sim/paths/x (U0, run, tau; "
                                   "tau = the steps n dt; NaN after divergence)."),
) -> None:
    """Ensemble of waiting times of the paper's oscillator (Eq. 3), from rest.

    Writes /sim/U0, /sim/t_wait (nU x n_runs, tau, inf = no divergence by t_max),
    /sim/t_laminar (noise-free waiting time per U0) and all parameters as /sim attributes.

    Example: valvectl simulate --u0 0.29:0.33:5 --n-runs 5000 --out build/sim.h5
    """
    from valvectl.app.pulse import PulseOptions
    from valvectl.app.sim import simulate as run

    pulse = PulseOptions(pulse_amp, pulse_omega, pulse_bpm, pulse_phase, pulse_file,
                         pulse_harmonics, None if pulse_window is None else _window(pulse_window))
    res = run(u0=None if u0 is None else parse_float_list(u0, option="--u0"),
              u0_mm_s=None if u0_mm_s is None else parse_float_list(u0_mm_s,
                                                                    option="--u0-mm-s"),
              cone=cone, n_runs=n_runs, abar=abar, zeta=zeta, lam=lam, noise=noise.value,
              sigma=sigma, tau_c=tau_c, sigma_ou=sigma_ou, spike_amp=spike_amp, spike_t=spike_t,
              spike_width=spike_width, t_max=_parse_tau(t_max, option="--t-max"),
              dt=_parse_dt(dt), tol=tol, x_div=x_div, seed=seed, method=method.value,
              workers=workers,
              scheduler=scheduler, chunk_runs=chunk_runs, out=out, checkpoint=checkpoint,
              pulse=pulse, seed_by=seed_by.value, save_paths=save_paths, reporter=reporter())
    for u, fr, med, tl in zip(res.U0, res.diverged, res.median, res.t_laminar, strict=True):
        info(f"  U0={u:.5g}  diverged {100 * fr:5.1f}%  median t_wait {med:.4g}  "
             f"t_laminar {tl:.4g}")
    info(f"wrote {out}")


def _parse_dt(text: str | None) -> float | str | None:
    """``--dt``: a number, or ``auto``."""
    if text is None or text.strip().lower() == "auto":
        return None if text is None else "auto"
    try:
        return float(text)
    except ValueError:
        raise ConfigError(f"option --dt = {text!r}: expected a number (tau) or 'auto'") from None


def threshold(
    abar: float = _abar(0.67),
    zeta: float = _zeta(),
    lam: float = _lam(),
    x_div: float = _x_div(),
    tol: float = typer.Option(1e-9, "--tol", help="Bisection bracket width on U0."),
    json_out: bool = _json(),
) -> None:
    """Noise-free thresholds U0_star and U0_saddle_node.

    U0_star: smallest U0 whose run from rest diverges (bisection to --tol with an exact
    energy criterion); U0_saddle_node: where x+ and x- meet (closed form).

    Example: valvectl threshold --json
    """
    from valvectl.app.sim import threshold as run

    r = run(abar=abar, zeta=zeta, lam=lam, x_div=x_div, tol=tol)
    if json_out:
        emit_json({"U0_star": r.U0_star, "U0_saddle_node": r.U0_saddle_node})
    else:
        info(f"U0_star        = {r.U0_star:.9f}")
        info(f"U0_saddle_node = {r.U0_saddle_node:.9f}")


def calibrate(
    ratio: float = typer.Option(0.18, "--ratio", help="Measured hump/final ratio (the "
                                "SI's R; R and 1/R give the same lambda)."),
    u0_star: float = typer.Option(0.29, "--u0-star", help="Measured threshold U0_star."),
    abar: float = _abar(0.67),
    lam: float = typer.Option(None, "--lambda",
                              help="Skip step 1 and use this lambda (e.g. 0.311)."),
    json_out: bool = _json(),
) -> None:
    """The SI's calibration of lambda and zeta from a ratio R and U0_star.

    lambda from the saddle-node ratio at U0_star, then zeta from U0_star. The SI's own
    numbers do not agree (docs/model.md).

    Example: valvectl calibrate --ratio 0.18 --u0-star 0.29 --abar 0.67 --json
    """
    from valvectl.app.sim import calibrate as run

    r = run(ratio=ratio, u0_star=u0_star, abar=abar, lam=lam)
    if json_out:
        emit_json(r.as_dict())
    else:
        info(f"lambda = {r.lam:.6g}")
        info(f"zeta   = {r.zeta:.6g}")
        info(f"x_-/x_+ at U0_star = {r.x_minus / r.x_plus:.4f}")


def spike_scan(
    u0: str = typer.Option("0.1:0.29:20", "--u0", help="U0 values (list or A:B:N)."),
    abar: float = _abar(0.67),
    zeta: float = _zeta(),
    lam: float = _lam(),
    spike_t: float = typer.Option(None, "--spike-t", help="Spike centre (tau) [16]."),
    spike_width: float = typer.Option(1.33, "--spike-width", help="Sigma (tau)."),
    t_max: str = typer.Option("40pi", "--t-max", help=_T_MAX_HELP),
    dt: float = typer.Option(0.02, "--dt", help="rk4 step (tau)."),
    x_div: float = _x_div(),
    d_max: float = typer.Option(5.0, "--d-max", help="Upper bracket of Delta/U0."),
    tol: float = typer.Option(1e-4, "--tol", help="Bisection tolerance on Delta/U0."),
    grid: str = typer.Option(None, "--grid", help="Also evaluate a Delta/U0 grid "
                                                  "(list or A:B:N) for the dotted map."),
    out: Path = typer.Option(None, "--out", help="Write /spike/... to this HDF5."),
    workers: int = _workers(),
    scheduler: str = _scheduler(),
    chunk_u0: int = typer.Option(8, "--chunk-u0", min=1, help="U0 values per piece of work "
                                 "(parallel inside a piece); results do not depend on it."),
    checkpoint: bool = typer.Option(True, "--checkpoint/--no-checkpoint",
                                    help="With --out: keep finished pieces in OUT.partial/ "
                                         "so a rerun resumes."),
    json_out: bool = _json(),
) -> None:
    """Critical spike amplitude Delta_c(U0)/U0 (bisection per U0).

    Converge below, diverge above; optional (U0, Delta) grid for the dotted map.

    Example: valvectl spike-scan --u0 0.2:0.29:10 --json
    """
    import numpy as np

    from valvectl.app.sim import spike_scan as run

    r = run(u0=parse_float_list(u0, option="--u0"), abar=abar, zeta=zeta, lam=lam,
            spike_t=spike_t, spike_width=spike_width,
            t_max=_parse_tau(t_max, option="--t-max"), dt=dt, x_div=x_div, d_max=d_max,
            tol=tol, grid=parse_float_list(grid, option="--grid") if grid else None,
            out=out, workers=workers, scheduler=scheduler, chunk_u0=chunk_u0,
            checkpoint=checkpoint, reporter=reporter())
    if json_out:
        emit_json({"U0": r.U0, "delta_c": [float(v) if np.isfinite(v) else None
                                           for v in r.delta_c], "tol": tol})
    else:
        for u, d in zip(r.U0, r.delta_c, strict=True):
            info(f"U0={u:.5g}  Delta_c/U0={d:.5g}")
        if out is not None:
            info(f"wrote {out}")


def params(
    cone: Path = typer.Argument(..., help="Cone TOML file."),
    seide_form: SeideForm = typer.Option(SeideForm.as_written, "--seide-form",
                                         help="Reading of the SI's Seide formula: "
                                              "as_written f_s/(r_b^2 - r_o^2), annulus "
                                              "f_s/(pi (r_b^2 - r_o^2)), annulus_nu0 "
                                              "(without 1 - nu^2); docs/sensors.md."),
    seide_area: SeideForm = typer.Option(None, "--seide-area", hidden=True,
                                         help="Deprecated name of --seide-form."),
    json_out: bool = _json(),
) -> None:
    """Dimensional bridge of a cone: omega, abar, omega L and the Seide pressure.

    abar = alpha L/r_o, U = u/(omega L), p_s = f_s / area (--seide-form).

    Example: valvectl params configs/cone_alpha20.toml --json
    """
    from valvectl.app.sim import cone_params

    form = (seide_area or seide_form).value
    r = cone_params(cone, seide_form=form)
    cp = r.params
    if json_out:
        emit_json(r.as_dict())
        return
    for line in (f"omega        = {cp.omega_per_s:.5g} /s  (1/omega = {cp.time_scale_s:.4g} s)",
                 f"abar         = {cp.abar:.5g}   (alpha L / r_o, alpha in rad)",
                 f"omega L      = {cp.velocity_scale_mm_s:.5g} mm/s  (U = u / (omega L))",
                 f"p_s          = {cp.p_s_Pa:.5g} Pa  ({form}; f_s = "
                 f"{cp.f_s_N:.4g} N)"):
        info(line)
