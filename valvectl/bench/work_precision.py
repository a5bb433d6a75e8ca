"""Work-precision of the simulator's integrators: error against run time, per method and dt.

Every method integrates the OU-augmented system ``(x, y, Xi)`` with the OU component
advanced by its exact transition (so the noise statistics never depend on dt); they
differ in how the oscillator is stepped (:func:`valvectl.sim.kernel.step`):

- ``euler``: Euler-Maruyama (``U`` held at its left value over the step), order 1;
- ``heun``: explicit trapezoidal predictor-corrector, ``U`` at both ends, order 2;
- ``rk4``: classical Runge-Kutta with ``U`` exact at ``t, t + h/2, t + h``, order 4
  (orders for smooth forcing; with OU noise every scheme is strong order 1).

Errors (all against ``rk4`` at ``dt_ref``, on the *same* noise paths: each OU path is
drawn once on the fine grid ``dt_ref / 2`` and subsampled, exact because OU is Markov):

- ``error`` (the contract's field): **weak**, the Kolmogorov-Smirnov distance
  ``sup_t |F_dt(t) - F_ref(t)|`` between the waiting-time distributions (censored runs
  at ``+inf``, so the divergence fraction counts), worst over the U0 values;
- ``mean_rel_err``: weak, relative error of the mean waiting time, censored runs
  counted at ``t_max`` (restricted mean), worst over U0;
- ``strong_x``: strong, RMS over paths of ``|x_dt - x_ref|`` at ``tau = t_strong``
  (paths that diverged before are left out), worst over U0;
- ``strong_t``: strong, mean over paths of ``|t_wait,dt - t_wait,ref|`` (tau; paths
  censored in either left out), worst over U0.

Monte Carlo floors (what a bias must beat to be visible in an ensemble of
``n_ensemble`` runs, the CLI default 5000): ``ks_floor = 1.36 sqrt(2 / n_ensemble)``
(the 95 % level of the KS distance between two independent ensembles),
``ks_floor_measured`` = KS between two independent halves of the reference ensemble,
rescaled to ``n_ensemble``; ``mean_floor = 1.96 sqrt(2) s / (sqrt(n_ensemble) m)``
(95 % level of the relative difference of two independent ensembles' means).

``seconds``: wall time of :func:`valvectl.sim.simulate_ensemble` (the production kernel,
all threads, warm) for ``len(u0) x timing_runs`` runs at that (method, dt), best of
``timing_repeats``.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

METHODS = ("rk4", "heun", "euler")


#: dt sweeps as multiples of the default dt (dyadic, so that every dt / sub is a multiple
#: of the fine noise step dt_ref / 2 = default / 64): with the default 0.05, rk4 0.4 ..
#: 0.0125, heun 0.1 .. 0.00625, euler 0.05 .. 0.003125 (0.05 is refused as inaccurate at
#: U0 = 0.29 by the step check and shows as refused) and the reference rk4 at 0.0015625
SWEEP_FACTORS = {
    "rk4": (8, 4, 2, 1, 0.5, 0.25),
    "heun": (2, 1, 0.5, 0.25, 0.125),
    "euler": (1, 0.5, 0.25, 0.125, 0.0625),
}
REF_FACTOR = 1 / 32


def sweeps_around(dt: float) -> dict[str, tuple[float, ...]]:
    """The dt sweep of each method around the default step ``dt``."""
    return {m: tuple(f * dt for f in fs) for m, fs in SWEEP_FACTORS.items()}


@dataclass(frozen=True)
class WPConfig:
    """Workload of the work-precision benchmark (dimensionless, tau units).

    ``sweeps`` and ``dt_ref`` default to :func:`sweeps_around` the simulator's default dt
    and ``default dt / 32`` (so the default is always measured, whatever it is).
    ``t_strong`` is snapped to a multiple of the largest dt of the sweep.
    """

    u0: tuple[float, ...] = (0.29, 0.3, 0.31)
    sigma: float = 0.1
    tau_c: float = 1.33
    t_max: float = 40 * math.pi
    x_div: float = 1.0
    n_paths: int = 4000
    dt_ref: float | None = None
    t_strong: float = 10.0
    sweeps: dict[str, tuple[float, ...]] | None = None
    timing_runs: int = 4000
    timing_repeats: int = 3
    n_ensemble: int = 5000
    seed: int = 2026

    def resolved(self, default_dt: float | None = None) -> WPConfig:
        """This config with ``sweeps`` / ``dt_ref`` / ``t_strong`` made concrete."""
        from dataclasses import replace

        from valvectl.sim.ensemble import DEFAULT_DT

        d = float(DEFAULT_DT if default_dt is None else default_dt)
        sweeps = self.sweeps if self.sweeps is not None else sweeps_around(d)
        dt_ref = self.dt_ref if self.dt_ref is not None else d * REF_FACTOR
        dt_max = max(max(v) for v in sweeps.values() if v)
        t_s = max(1, round(self.t_strong / dt_max)) * dt_max
        return replace(self, sweeps=sweeps, dt_ref=dt_ref, t_strong=t_s)

    @classmethod
    def quick(cls) -> WPConfig:
        return cls(n_paths=2000, timing_runs=1000, timing_repeats=2)


def ks_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sample KS statistic; ``inf`` entries (censored runs) sit at ``+inf``."""
    sa = np.sort(a)
    sb = np.sort(b)
    grid = np.concatenate([sa[np.isfinite(sa)], sb[np.isfinite(sb)]])
    if grid.size == 0:
        return 0.0
    fa = np.searchsorted(sa, grid, side="right") / sa.size
    fb = np.searchsorted(sb, grid, side="right") / sb.size
    return float(np.max(np.abs(fa - fb)))


def pareto_front(seconds: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Mask of the points no other point beats in both time and error."""
    s = np.asarray(seconds, dtype=float)
    e = np.asarray(error, dtype=float)
    on = np.ones(s.size, dtype=bool)
    for i in range(s.size):
        dom = (s <= s[i]) & (e <= e[i]) & ((s < s[i]) | (e < e[i]))
        on[i] = not dom.any()
    return on


def robust_front(
    seconds: np.ndarray, error: np.ndarray, error_se: np.ndarray, *, time_tol: float = 0.1
) -> np.ndarray:
    """Pareto front that ignores wins within the measurement noise: another point
    dominates only if it is at least as good in one coordinate and *significantly*
    better in the other (faster by more than ``time_tol``, relative: run-to-run timing
    noise on a shared machine; or lower in error by more than 2 combined standard
    errors)."""
    s = np.asarray(seconds, dtype=float)
    e = np.asarray(error, dtype=float)
    se = np.asarray(error_se, dtype=float)
    on = np.ones(s.size, dtype=bool)
    for i in range(s.size):
        tol_e = 2.0 * np.hypot(se, se[i])
        dom = ((s < (1 - time_tol) * s[i]) & (e <= e[i])) | ((e < e[i] - tol_e) & (s <= s[i]))
        dom[i] = False
        on[i] = not dom.any()
    return on


def accepted_pairs(cfg: WPConfig, methods=METHODS) -> tuple[list[tuple[str, float]], list]:
    """(method, dt) pairs the simulator accepts for this workload, and those it refuses."""
    from valvectl.sim import Noise, Params
    from valvectl.sim.ensemble import validate

    p = Params()
    cfg = cfg.resolved()
    nz = Noise("ou", cfg.sigma, cfg.tau_c)
    ok, refused = [], []
    for m in methods:
        for dt in cfg.sweeps.get(m, ()):
            try:  # the simulator's own check, whatever it considers
                validate(
                    np.asarray(cfg.u0, dtype=float),
                    1,
                    p,
                    nz,
                    t_max=cfg.t_max,
                    dt=float(dt),
                    x_div=cfg.x_div,
                    seed=0,
                    method=m,
                )
            except ValueError:
                refused.append((m, float(dt)))
            else:
                ok.append((m, float(dt)))
    return ok, refused


def measure_errors(cfg: WPConfig, pairs: list[tuple[str, float]]) -> dict:
    """Coupled error measures of every pair (see the module docstring).

    Returns
    -------
    dict with ``"pairs"``: ``{(method, dt): {error measures}}`` and ``"floors"``.
    """
    from valvectl.bench._coupled import coupled_runs, fine_grid
    from valvectl.sim import Params
    from valvectl.sim.kernel import METHOD_CODE

    p = Params()
    cfg = cfg.resolved()
    meths = ["rk4"] + [m for m, _ in pairs]
    dts = [cfg.dt_ref] + [dt for _, dt in pairs]
    h_fine, n_fine, strides = fine_grid(dts, meths, cfg.dt_ref, cfg.t_max)
    codes = np.array([METHOD_CODE[m] for m in meths], dtype=np.int64)
    n_steps = np.array([int(math.ceil(cfg.t_max / dt - 1e-9)) for dt in dts], dtype=np.int64)
    k_strong = np.array([int(round(cfg.t_strong / dt)) for dt in dts], dtype=np.int64)
    for dt, k in zip(dts, k_strong, strict=True):
        if abs(k * dt - cfg.t_strong) > 1e-9 * max(1.0, cfg.t_strong):
            raise ValueError(f"t_strong = {cfg.t_strong} is not a multiple of dt = {dt}")
    keys = ("error", "mean_rel_err", "strong_x", "strong_t")
    res = {pr: dict.fromkeys(keys, 0.0) for pr in pairs}
    ks_half, mean_floor, frac_div, t_mean = [], [], [], []
    n = cfg.n_paths
    for iu, u in enumerate(cfg.u0):
        tw, xs = coupled_runs(
            float(u),
            cfg.seed,
            iu,
            n,
            cfg.sigma * u,
            cfg.tau_c,
            h_fine,
            n_fine,
            codes,
            np.array(strides, dtype=np.int64),
            np.array(dts),
            n_steps,
            k_strong,
            p.abar,
            p.zeta,
            p.lam,
            cfg.t_max,
            cfg.x_div,
        )
        ref = tw[:, 0]
        rm_ref = np.minimum(ref, cfg.t_max)
        m_ref = float(rm_ref.mean())
        t_mean.append(m_ref)
        frac_div.append(float(np.isfinite(ref).mean()))
        h = n // 2
        ks_half.append(ks_distance(ref[:h], ref[h : 2 * h]) * math.sqrt(h / cfg.n_ensemble))
        mean_floor.append(
            1.96 * math.sqrt(2.0) * float(rm_ref.std()) / math.sqrt(cfg.n_ensemble) / m_ref
        )
        for j, pr in enumerate(pairs, start=1):
            t = tw[:, j]
            r = res[pr]
            r["error"] = max(r["error"], ks_distance(t, ref))
            r["mean_rel_err"] = max(
                r["mean_rel_err"], abs(float(np.minimum(t, cfg.t_max).mean()) - m_ref) / m_ref
            )
            ok = np.isfinite(xs[:, j]) & np.isfinite(xs[:, 0])
            if ok.any():
                r["strong_x"] = max(
                    r["strong_x"], float(np.sqrt(np.mean((xs[ok, j] - xs[ok, 0]) ** 2)))
                )
            both = np.isfinite(t) & np.isfinite(ref)
            if both.any():
                r["strong_t"] = max(r["strong_t"], float(np.mean(np.abs(t[both] - ref[both]))))
    floors = {
        "ks_floor": 1.36 * math.sqrt(2.0 / cfg.n_ensemble),
        "ks_floor_measured": float(max(ks_half)),
        "mean_floor": float(min(mean_floor)),
        "fraction_diverged_ref": frac_div,
        "mean_t_wait_ref": t_mean,
        "h_fine": h_fine,
        "n_fine": int(n_fine),
    }
    return {"pairs": res, "floors": floors}


def time_pairs(
    cfg: WPConfig, pairs: list[tuple[str, float]], *, workers: int | None = None
) -> dict[tuple[str, float], dict]:
    """Best-of wall time (s) and useful steps of ``simulate_ensemble`` per pair."""
    from valvectl.sim import Noise, Params, simulate_ensemble

    p, nz = Params(), Noise("ou", cfg.sigma, cfg.tau_c)
    u0 = np.asarray(cfg.u0, dtype=float)
    simulate_ensemble(u0[:1], 4, p, nz, t_max=cfg.t_max, dt=0.05, workers=workers)  # warm
    out = {}
    for m, dt in pairs:
        best, steps = math.inf, 0
        for _ in range(cfg.timing_repeats):
            t0 = time.perf_counter()
            _, st = simulate_ensemble(
                u0,
                cfg.timing_runs,
                p,
                nz,
                t_max=cfg.t_max,
                dt=dt,
                method=m,
                x_div=cfg.x_div,
                workers=workers,
                return_steps=True,
            )
            best = min(best, time.perf_counter() - t0)
            steps = int(st.sum())
        out[(m, dt)] = {"seconds": best, "useful_steps": steps}
    return out


METRIC = (
    "error = weak error of the waiting-time distribution: Kolmogorov-Smirnov distance "
    "sup_t|F_dt(t) - F_ref(t)| (censored runs at +inf) between the ensemble at (method, dt) "
    "and rk4 at dt_ref on the same OU paths (drawn on the grid dt_ref/2 with the exact OU "
    "transition and subsampled), worst over the U0 values; mean_rel_err = weak: relative "
    "error of the mean waiting time (censored runs counted at t_max), worst over U0; "
    "strong_x = strong: RMS over paths of |x_dt - x_ref| at tau = t_strong; strong_t = "
    "strong: mean over paths of |t_wait,dt - t_wait,ref| (tau); ks_floor = 1.36*sqrt(2/n) "
    "and mean_floor = 1.96*sqrt(2)*std/(sqrt(n)*mean), the 95% Monte Carlo levels of the "
    "difference between two independent n-run ensembles (n = n_ensemble); ks_floor_measured "
    "= KS between two independent halves of the reference, rescaled to n; seconds = wall "
    "time of simulate_ensemble (warm, all threads) for len(u0) x timing_runs runs, best of "
    "timing_repeats."
)


def run(
    cfg: WPConfig | None = None,
    *,
    default_method: str | None = None,
    default_dt: float | None = None,
    workers: int | None = None,
    progress=None,
) -> dict:
    """Measure the whole work-precision table.

    Returns
    -------
    dict with ``runs`` (contract records), ``metric``, ``config``, ``floors``,
    ``refused`` and ``verdict`` (is the default on the Pareto front, the cheapest run
    below the Monte Carlo floor).
    """
    from valvectl.sim.ensemble import DEFAULT_DT, DEFAULT_METHOD

    dm = default_method or DEFAULT_METHOD
    dd = float(DEFAULT_DT if default_dt is None else default_dt)
    cfg = (cfg or WPConfig()).resolved(dd)
    pairs, refused = accepted_pairs(cfg)  # a refused default: "not measured" in the verdict
    pick = auto_pick(cfg)  # reported when its dt is in the sweep (the default sweep has it)
    t0 = time.perf_counter()
    err = measure_errors(cfg, pairs)
    t_err = time.perf_counter() - t0
    if progress:
        progress("errors", t_err)
    t0 = time.perf_counter()
    tim = time_pairs(cfg, pairs, workers=workers)
    if progress:
        progress("timing", time.perf_counter() - t0)
    fl = err["floors"]
    runs = []
    for m, dt in pairs:
        e = err["pairs"][(m, dt)]
        tt = tim[(m, dt)]
        runs.append(
            {
                "method": m,
                "dt": dt,
                "error": e["error"],
                "seconds": tt["seconds"],
                "default": bool(m == dm and math.isclose(dt, dd)),
                "mean_rel_err": e["mean_rel_err"],
                "strong_x": e["strong_x"],
                "strong_t": e["strong_t"],
                "ks_floor": fl["ks_floor"],
                "ks_floor_measured": fl["ks_floor_measured"],
                "mean_floor": fl["mean_floor"],
                "useful_steps": tt["useful_steps"],
                "steps_per_s": tt["useful_steps"] / tt["seconds"],
                "error_se": math.sqrt(max(e["error"], 1.0 / cfg.n_paths) / cfg.n_paths),
                "n_paths": cfg.n_paths,
                "dt_ref": cfg.dt_ref,
            }
        )
    sec = np.array([r["seconds"] for r in runs])
    er = np.array([r["error"] for r in runs])
    front = pareto_front(sec, er)
    # errors below the floor are indistinguishable from zero in an n_ensemble-run ensemble
    front_floor = pareto_front(sec, np.maximum(er, fl["ks_floor"]))
    front_robust = robust_front(sec, er, np.array([r["error_se"] for r in runs]))
    for r, f, g, h in zip(runs, front, front_floor, front_robust, strict=True):
        r["pareto"] = bool(f)
        r["pareto_within_noise"] = bool(h)
        r["pareto_at_floor"] = bool(g)
    return {
        "runs": runs,
        "metric": METRIC,
        "config": _cfg_dict(cfg),
        "floors": fl,
        "refused": [{"method": m, "dt": dt} for m, dt in refused],
        "verdict": verdict(runs, fl),
        "seconds_errors": t_err,
        "auto": auto_row(pick, runs, fl),
    }


def auto_pick(cfg: WPConfig, tol: float | None = None):
    """What ``simulate --dt auto`` (rk4, ``--tol`` default) chooses for this workload;
    None if it refuses."""
    from valvectl.sim import Noise, Params
    from valvectl.sim.autostep import DEFAULT_TOL, choose_dt

    try:
        return choose_dt(
            "rk4",
            cfg.u0,
            Params(),
            Noise("ou", cfg.sigma, tau_c=cfg.tau_c),
            t_max=cfg.t_max,
            x_div=cfg.x_div,
            tol=DEFAULT_TOL if tol is None else tol,
        )
    except ValueError:
        return None


def auto_row(pick, runs: list[dict], floors: dict) -> dict | None:
    """The ``--dt auto`` row: its measured error and time against the default's."""
    if pick is None:
        return None
    a = next((r for r in runs if r["method"] == "rk4" and math.isclose(r["dt"], pick.dt)), None)
    d = next((r for r in runs if r["default"]), None)
    if a is None:
        return {
            "dt": pick.dt,
            "rule": pick.rule,
            "predicted_error": pick.predicted_error,
            "error": None,
        }
    out = {
        "dt": pick.dt,
        "rule": pick.rule,
        "predicted_error": pick.predicted_error,
        "error": a["error"],
        "seconds": a["seconds"],
        "ks_floor": floors["ks_floor"],
    }
    if d is not None:
        out.update(
            {
                "default_dt": d["dt"],
                "default_error": d["error"],
                "default_seconds": d["seconds"],
                "speedup": d["seconds"] / a["seconds"],
            }
        )
    return out


def auto_text(a: dict | None) -> str:
    """One sentence for BENCHMARKS.md."""
    if not a:
        return "`--dt auto`: not measured (refused for this workload)."
    if a.get("error") is None:
        return f"`--dt auto` chooses dt = {a['dt']:g} here: not in the sweep, not measured."
    s = (
        f"`--dt auto` (rk4, --tol {a['rule'].rsplit('tol ', 1)[-1]}) chooses dt = "
        f"{a['dt']:g} here (predicted KS error {a['predicted_error']:.2g}): measured KS "
        f"{a['error']:.2g}, {a['seconds']:.3g} s"
    )
    if "speedup" in a:
        s += (
            f", against the default dt = {a['default_dt']:g}: KS {a['default_error']:.2g}, "
            f"{a['default_seconds']:.3g} s, so **{a['speedup']:.2g}x faster** with both "
            f"errors below the Monte Carlo floor {a['ks_floor']:.2g} of a 5000-run "
            "ensemble"
            if max(a["error"], a["default_error"]) <= a["ks_floor"]
            else f", against the default dt = {a['default_dt']:g}: KS {a['default_error']:.2g}, "
            f"{a['default_seconds']:.3g} s ({a['speedup']:.2g}x faster)"
        )
    return s + "."


def _cfg_dict(cfg: WPConfig) -> dict:
    d = asdict(cfg)
    d["sweeps"] = {k: list(v) for k, v in cfg.sweeps.items()}
    d["u0"] = list(cfg.u0)
    return d


def verdict(runs: list[dict], floors: dict) -> dict:
    """Is the default on the Pareto front? Which run is the cheapest below the floor?"""
    d = [r for r in runs if r["default"]]
    below = [r for r in runs if r["error"] <= floors["ks_floor"]]
    cheapest = min(below, key=lambda r: r["seconds"]) if below else None
    out: dict = {"default_measured": bool(d)}
    if d:
        r = d[0]
        dominated_by = [
            f"{o['method']} dt={o['dt']:g}"
            for o in runs
            if o is not r
            and o["seconds"] <= r["seconds"]
            and o["error"] <= r["error"]
            and (o["seconds"] < r["seconds"] or o["error"] < r["error"])
        ]
        out.update(
            {
                "method": r["method"],
                "dt": r["dt"],
                "error": r["error"],
                "seconds": r["seconds"],
                "on_pareto_front": r["pareto"],
                "on_pareto_front_within_noise": r["pareto_within_noise"],
                "on_pareto_front_at_floor": r["pareto_at_floor"],
                "dominated_by": dominated_by,
                "below_floor": r["error"] <= floors["ks_floor"],
                "error_over_floor": r["error"] / floors["ks_floor"],
            }
        )
    if cheapest is not None:
        out["cheapest_below_floor"] = {
            "method": cheapest["method"],
            "dt": cheapest["dt"],
            "error": cheapest["error"],
            "seconds": cheapest["seconds"],
        }
    return out


def verdict_text(v: dict) -> str:
    """One human paragraph from :func:`verdict`."""
    if not v.get("default_measured"):
        return "The default (method, dt) was not measured (refused or not in the sweep)."
    s = (
        f"Default {v['method']} dt={v['dt']:g}: KS error {v['error']:.2g} "
        f"({v['error_over_floor']:.2g} x the 95% Monte Carlo floor of two 5000-run "
        f"ensembles), {v['seconds']:.3g} s; "
    )
    s += (
        "on the Pareto front"
        if v["on_pareto_front"]
        else "NOT strictly on the Pareto front (dominated by " + ", ".join(v["dominated_by"]) + ")"
    )
    s += (
        "; "
        + ("on" if v["on_pareto_front_within_noise"] else "NOT on")
        + " the front within the measurement noise (2 s.e. in error, 10 % in time)"
    )
    s += (
        "; "
        + ("on" if v["on_pareto_front_at_floor"] else "not on")
        + " the front when errors below the floor count as equal"
    )
    c = v.get("cheapest_below_floor")
    if c:
        s += (
            f". Cheapest run below the floor: {c['method']} dt={c['dt']:g} "
            f"(KS {c['error']:.2g}, {c['seconds']:.3g} s)."
        )
    else:
        s += ". No run is below the floor."
    return s


def contract_json(result: dict) -> dict:
    """The contract's ``work_precision.json`` object (``runs`` and ``metric``)."""
    return {"runs": result["runs"], "metric": result["metric"]}
