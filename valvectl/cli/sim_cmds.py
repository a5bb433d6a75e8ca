"""CLI: ``simulate``, ``threshold``, ``calibrate``, ``spike-scan``, ``params``,
``pulse-scan``.

Parse the options, call :mod:`valvectl.app.sim` / :mod:`valvectl.app.pulse`, print a
short summary (stderr) or ``--json`` (stdout). Option help: the ``Options:`` block of
each docstring (:func:`valvectl.cli._common.command`).
"""

from __future__ import annotations

from pathlib import Path

import typer

from valvectl.app.options import (
    parse_dt,
    parse_float_list,
    parse_optional_list,
    parse_tau,
    parse_window,
)
from valvectl.cli._common import A, O, choice, emit_json, info, register, reporter, values
from valvectl.fit.seide import SeideForm

NoiseKind = choice("NoiseKind", "none", "ou", "white", "spike", "quenched", "quenched+ou")
Method = choice("Method", "euler", "heun", "rk4")
SeedBy = choice("SeedBy", "index", "value")


def register_all(app: typer.Typer) -> None:
    register(app, simulate, threshold, calibrate, spike_scan, params, pulse_scan)


def simulate(
    out: Path = O(..., "--out"),
    u0: str = O(None, "--u0"),
    u0_mm_s: str = O(None, "--u0-mm-s"),
    cone: Path = O(None, "--cone"),
    n_runs: int = O(5000, "--n-runs", min=1),
    abar: float = O(None, "--abar"),
    zeta: float = O(0.28, "--zeta"),
    lam: float = O(0.311, "--lambda"),
    noise: NoiseKind = O(NoiseKind.ou, "--noise"),
    sigma: float = O(0.1, "--sigma"),
    tau_c: float = O(1.33, "--tau-c"),
    sigma_ou: float = O(None, "--sigma-ou"),
    spike_amp: float = O(0.0, "--spike-amp"),
    spike_t: float = O(None, "--spike-t"),
    spike_width: float = O(1.33, "--spike-width"),
    t_max: str = O("40pi", "--t-max"),
    dt: str = O(None, "--dt"),
    tol: float = O(None, "--tol"),
    x_div: float = O(1.0, "--x-div"),
    seed: int = O(0, "--seed"),
    workers: int = O(None, "--workers", min=1),
    scheduler: str = O(None, "--scheduler"),
    chunk_runs: int = O(2500, "--chunk-runs", min=1),
    checkpoint: bool = O(True, "--checkpoint/--no-checkpoint"),
    method: Method = O(Method.rk4, "--method"),
    pulse_amp: float = O(None, "--pulse-amp", min=0.0),
    pulse_omega: float = O(None, "--pulse-omega"),
    pulse_bpm: float = O(None, "--pulse-bpm"),
    pulse_phase: float = O(0.0, "--pulse-phase"),
    pulse_file: Path = O(None, "--pulse-file"),
    pulse_harmonics: int = O(10, "--pulse-harmonics", min=1, max=1000),
    pulse_window: str = O(None, "--pulse-window"),
    seed_by: SeedBy = O(SeedBy.index, "--seed-by"),
    save_paths: int = O(0, "--save-paths", min=0),
    json_out: bool = O(False, "--json"),
) -> None:
    """Ensemble of waiting times of the paper's oscillator (Eq. 3), from rest.

    Writes /sim/U0, /sim/t_wait (nU x n_runs, tau, inf = no divergence by t_max),
    /sim/t_laminar (noise-free waiting time per U0) and all parameters as /sim attributes.

    Example: valvectl simulate --u0 0.29:0.33:5 --n-runs 5000 --out build/sim.h5

    Options:
      --out: Output HDF5 (written atomically).
      --u0: U0 values: comma list (0.3,0.31) or START:STOP:N (a linspace: N values,
        both ends included).
      --u0-mm-s: Mean flow velocities in mm/s (needs --cone): U0 = u/(omega L).
      --cone: Cone TOML (dimensional bridge).
      --abar: alpha L / r_o (alpha in rad) [0.67; with --cone: the cone's].
      --n-runs: Runs per U0.
      --noise: Flow noise Xi: quenched = one offset N(0, (sigma U0)^2) per run, held;
        quenched+ou = that plus OU of RMS --sigma-ou.
      --sigma: RMS of Xi relative to U0 (quenched: of the per-run offset).
      --tau-c: OU correlation time (tau).
      --sigma-ou: quenched+ou: RMS of the OU part relative to U0 (required there).
      --spike-amp: Spike Delta/U0.
      --spike-t: Spike centre (tau) [16].
      --spike-width: Spike Sigma (tau).
      --dt: Step (tau) [0.05, from the work-precision benchmark], or 'auto': the largest
        step whose predicted weak error of the t_wait distribution (KS distance) is <= --tol
        and that the step check accepts.
      --tol: With --dt auto: the weak error allowed (KS distance of the t_wait
        distribution) [0.02].
      --seed: Random seed.
      --chunk-runs: Runs per chunk (the unit of work, progress and checkpoints); results
        do not depend on it.
      --method: Integrator.
      --pulse-amp: Pulsatile flow: U = U0 (1 + A sin(Omega tau + phase)) + Xi; A >= 0.
      --pulse-omega: Pulse angular frequency Omega (tau units).
      --pulse-bpm: Pulse rate in beats per minute (needs --cone): Omega = 2 pi bpm/60/omega.
      --pulse-phase: Phase of the cycle at tau = 0 (rad).
      --pulse-file: CSV (t_s, Q_mL_s) of one period of a measured inflow, repeated; needs
        --cone; its mean is U0 unless --u0/--u0-mm-s are given.
      --pulse-harmonics: Fourier terms fitted to --pulse-file.
      --pulse-window: T0:T1 (s): the period taken from an ingest HDF5 --pulse-file
        (/sensors/Q).
      --checkpoint: Keep finished chunks in OUT.partial/ so a rerun after an interruption
        resumes (written once the run has taken 3 s, and at once on Ctrl-C: a shorter
        run writes none).
      --seed-by: Key of each U0's noise: index (its position in the sweep) or value (the U0
        value, to 12 digits: a sub-sweep reproduces the runs of a larger grid).
      --save-paths: Also write x(tau) of the first K runs per U0 as /sim/paths/x (U0, run,
        tau; tau = the steps n dt; NaN after divergence).
      --json: Print per U0 the fraction diverged, median and 5/25/75/95 % quantiles of
        t_wait (null: not reached by t_max) and t_laminar as one JSON object on stdout.
    """
    kw = values(locals(), "json_out")
    from valvectl.app.pulse import PulseOptions
    from valvectl.app.sim import simulate as run

    kw.update(
        pulse_window=parse_window(pulse_window),
        t_max=parse_tau(t_max),
        dt=parse_dt(dt),
        u0=parse_optional_list(u0, option="--u0"),
        u0_mm_s=parse_optional_list(u0_mm_s, option="--u0-mm-s"),
    )
    pulse = PulseOptions(**{k: kw.pop(f"pulse_{k}") for k in PulseOptions.__dataclass_fields__})
    res = run(**kw, pulse=pulse, reporter=reporter())
    info(f"{res.as_table()}\nwrote {out}")
    if json_out:
        emit_json(res.summary())


def threshold(
    abar: float = O(0.67, "--abar"),
    zeta: float = O(0.28, "--zeta"),
    lam: float = O(0.311, "--lambda"),
    x_div: float = O(1.0, "--x-div"),
    tol: float = O(1e-9, "--tol", help="Bisection bracket width on U0."),
    json_out: bool = O(False, "--json"),
) -> None:
    """Noise-free thresholds U0_star and U0_saddle_node.

    U0_star: smallest U0 whose run from rest diverges (bisection to --tol with an exact
    energy criterion); U0_saddle_node: where x+ and x- meet (closed form).

    Example: valvectl threshold --json
    """
    from valvectl.app.sim import threshold as run

    r = run(abar=abar, zeta=zeta, lam=lam, x_div=x_div, tol=tol)
    emit_json(r.as_dict()) if json_out else info(r.as_table())


def calibrate(
    ratio: float = O(0.18, "--ratio"),
    u0_star: float = O(0.29, "--u0-star", help="Measured threshold U0_star."),
    abar: float = O(0.67, "--abar"),
    lam: float = O(None, "--lambda", help="Skip step 1 and use this lambda (e.g. 0.311)."),
    json_out: bool = O(False, "--json"),
) -> None:
    """The SI's calibration of lambda and zeta from a ratio R and U0_star.

    lambda from the saddle-node ratio at U0_star, then zeta from U0_star. The SI's own
    numbers do not agree (docs/model.md).

    Example: valvectl calibrate --ratio 0.18 --u0-star 0.29 --abar 0.67 --json

    Options:
      --ratio: Measured hump/final ratio (the SI's R; R and 1/R give the same lambda).
    """
    from valvectl.app.sim import calibrate as run

    r = run(ratio=ratio, u0_star=u0_star, abar=abar, lam=lam)
    emit_json(r.as_dict()) if json_out else info(r.as_table())


def spike_scan(
    u0: str = O("0.1:0.29:20", "--u0"),
    abar: float = O(0.67, "--abar"),
    zeta: float = O(0.28, "--zeta"),
    lam: float = O(0.311, "--lambda"),
    spike_t: float = O(None, "--spike-t", help="Spike centre (tau) [16]."),
    spike_width: float = O(1.33, "--spike-width", help="Sigma (tau)."),
    t_max: str = O("40pi", "--t-max"),
    dt: float = O(0.02, "--dt", help="rk4 step (tau)."),
    x_div: float = O(1.0, "--x-div"),
    d_max: float = O(5.0, "--d-max", help="Upper bracket of Delta/U0."),
    tol: float = O(1e-4, "--tol", help="Bisection tolerance on Delta/U0."),
    grid: str = O(None, "--grid"),
    out: Path = O(None, "--out", help="Write /spike/... to this HDF5."),
    workers: int = O(None, "--workers", min=1),
    scheduler: str = O(None, "--scheduler"),
    chunk_u0: int = O(8, "--chunk-u0", min=1),
    checkpoint: bool = O(True, "--checkpoint/--no-checkpoint"),
    json_out: bool = O(False, "--json"),
) -> None:
    """Critical spike amplitude Delta_c(U0)/U0 (bisection per U0).

    Converge below, diverge above; optional (U0, Delta) grid for the dotted map.

    Example: valvectl spike-scan --u0 0.2:0.29:10 --json

    Options:
      --u0: U0 values: comma list or START:STOP:N (a linspace: N values, both ends
        included).
      --grid: Also evaluate a Delta/U0 grid (comma list or START:STOP:N linspace) for the
        dotted map.
      --chunk-u0: U0 values per piece of work (parallel inside a piece); results do not
        depend on it.
    """
    kw = values(locals(), "json_out")
    from valvectl.app.sim import spike_scan as run

    kw.update(
        u0=parse_float_list(u0, option="--u0"),
        t_max=parse_tau(t_max),
        grid=parse_optional_list(grid, option="--grid"),
    )
    r = run(**kw, reporter=reporter())
    emit_json(r.as_dict()) if json_out else info(r.as_table())


def params(
    cone: Path = A(..., help="Cone TOML file."),
    seide_form: SeideForm = O(SeideForm.as_written, "--seide-form"),
    seide_area: SeideForm = O(
        None, "--seide-area", hidden=True, help="Deprecated name of --seide-form."
    ),
    json_out: bool = O(False, "--json"),
) -> None:
    """Dimensional bridge of a cone: omega, abar, omega L and the Seide pressure.

    abar = alpha L/r_o, U = u/(omega L), p_s = f_s / area (--seide-form).

    Example: valvectl params configs/cone_alpha20.toml --json

    Options:
      --seide-form: Reading of the SI's Seide formula: as_written f_s/(r_b^2 - r_o^2),
        annulus f_s/(pi (r_b^2 - r_o^2)), annulus_nu0 (without 1 - nu^2); docs/sensors.md.
    """
    from valvectl.app.sim import cone_params

    r = cone_params(cone, seide_form=(seide_area or seide_form).value)
    emit_json(r.as_dict()) if json_out else info(r.as_table())


def pulse_scan(
    amp: str = O(..., "--amp"),
    omega: str = O(..., "--omega"),
    phase: float = O(0.0, "--phase", help="Phase of the drive at tau = 0 (rad)."),
    abar: float = O(0.67, "--abar", help="alpha L / r_o."),
    zeta: float = O(0.28, "--zeta", help="Damping ratio."),
    lam: float = O(0.311, "--lambda", help="Nonlinearity scale ell/r_o."),
    t_max: str = O("40pi", "--t-max"),
    dt: float = O(None, "--dt", help="rk4 step (tau); default min(0.02, 0.5/Omega_max)."),
    x_div: float = O(1.0, "--x-div", help="Closure threshold on x."),
    tol: float = O(1e-6, "--tol", help="Relative tolerance of the bisection on U0."),
    scan: int = O(48, "--scan", min=2, max=100_000),
    u0_max: float = O(None, "--u0-max"),
    out: Path = O(None, "--out", help="Write /pulse/... to this HDF5 (atomic)."),
    workers: int = O(None, "--workers", min=1),
    scheduler: str = O(None, "--scheduler"),
    chunk_points: int = O(20, "--chunk-points", min=1),
    checkpoint: bool = O(True, "--checkpoint/--no-checkpoint"),
    json_out: bool = O(False, "--json", help="Print one JSON object on stdout."),
) -> None:
    """Critical mean flow U0_c(A, Omega) of the noise-free oscillator under a pulsatile flow.

    U0_c: the smallest U0 whose run from rest reaches x_div by t_max (scan, then
    bisection of the first crossing); 'monotone' is false where larger U0 on the scan
    fail to close. docs/pulsatile.md.

    Example: valvectl pulse-scan --amp 0.1,0.2,0.4 --omega 0.25:4:16 --json

    Options:
      --amp: Relative pulse amplitudes A (comma list or START:STOP:N linspace),
        0 <= A < 1: U = U0 (1 + A sin(Omega tau + phase)).
      --omega: Pulse angular frequencies Omega in tau units (comma list or START:STOP:N
        linspace), > 0.
      --scan: Scan points on (0, u0_max] before the bisection (the resolution at which a
        non-monotone closing set is seen).
      --u0-max: Top of the scan; default U0_sn/(1 - A) (every run closes above it).
      --chunk-points: (A, Omega) points per piece of work (progress, checkpoints).
      --workers: Local worker threads (default: all cores); results do not depend on it.
      --scheduler: Dask scheduler address, 'local' or 'local-threads' (needs
        valvectl[dask]); results do not depend on it.
    """
    kw = values(locals(), "scan", "out", "workers", "scheduler", "checkpoint", "json_out")
    from valvectl.app.pulse import PulseScanConfig
    from valvectl.app.pulse import pulse_scan as _scan
    from valvectl.scale.executors import resolve_scheduler

    kw.update(
        amp=tuple(parse_float_list(amp, option="--amp").tolist()),
        n_scan=scan,
        omega=tuple(parse_float_list(omega, option="--omega").tolist()),
        t_max=parse_tau(t_max),
    )
    res = _scan(
        PulseScanConfig(**kw),
        out=out,
        workers=workers,
        scheduler=resolve_scheduler(scheduler),
        checkpoint=checkpoint,
        reporter=reporter(),
    )
    emit_json(res.to_json()) if json_out else info(res.as_table())
