"""Identify the oscillator (main text, Eq. 3) from measured trials: omega, zeta, lambda,
abar and U0_star with intervals (pure: arrays in, arrays out; docs/identify.md).

Data of a trial: the displacement ``x(t)`` observed at the frame times ``t`` (s, from the
flow start ``t0``), the flow as ``q = Q / (pi r_b^2 L)`` (1/s), so that
``U0 = q / omega`` depends on the fitted ``omega`` exactly as ``simulate --cone`` converts
flows (``U0 = Q/(pi r_b^2)/(omega L)``), and the measured closure time (NaN: open).

Observation models (``x`` from the orifice area ``S``, reference area ``S_ref`` at rest):

- ``sqrt`` (default): a uniform radial contraction of the edge by ``h = r_o x`` leaves an
  area ``S = S_ref (1 - x)^2``, so ``x = 1 - sqrt(S/S_ref)`` (exact for that shape, no
  pixel scale needed);
- ``linear``: the paper's ``dS ~ 2 pi r_o h`` with ``S_ref = pi r_o^2``:
  ``x = dS / (2 S_ref)``. For the uniform contraction ``dS/S_ref = 2x - x^2``, so the
  linear reading is ``x - x^2/2`` (2.5 % low at x = 0.05, 10 % low at x = 0.2).

Closure: the analysis calls a frame closed when ``S < closed_frac S_ref``; the same level
in ``x`` (``x_cap``: 0.684 for sqrt, 0.45 for linear at ``closed_frac = 0.1``) is where
model and data are both clipped. The residual of a trial is ``min(x_obs, x_cap) -
min(x_model, x_cap)`` at every frame from t0 on, so the closure time enters the fit
continuously (every frame between the measured and the model closure costs
``~(x_cap - x)^2``) and a closed frame is simply ``x = x_cap``.

Fit, method ``"kalman"`` (default):

1. the deterministic least-squares fit below (stage 1) as the start;
2. maximum likelihood of the prediction-error (extended Kalman filter) likelihood of the
   noisy model (:mod:`valvectl.fit.kalman_kernel`: state ``(x, x', eta)``, ``eta`` the
   OU flow noise; measurement noise ``sigma_m``), over the free log parameters and
   ``log sigma`` (unless given); a closed trial's frames before its measured closure
   update the filter, its first closed frame contributes ``log P(x >= cap)``;
3. 95 % intervals: the observed information (Hessian of the log-likelihood in log
   space, two-pass scaled finite differences), ``U0_star`` and ``omega U0_star`` by the
   delta method; an optional observation-gain uncertainty (``gain_sd``) widens lambda
   and abar along their exact degeneracy;
4. misfit: the one-noise test (per-trial ML ``sigma_i`` against the common one,
   likelihood ratio ~ chi2(n - 1)), the innovations' mean square, and the consistency
   of abar / omega with the cone's geometry / formula (:func:`consistency_reasons`).

Fit, method ``"wls"``:

1. deterministic least squares (noise-free model from rest, the compiled rk4 kernel of
   :mod:`valvectl.sim.kernel`), parameters in log space, a few starts;
2. flow-noise weights: ``M`` noisy OU paths per trial at the stage-1 estimate give the
   pointwise variance of ``x`` the flow noise causes; weights ``1/sqrt(sigma_m^2 +
   Var)``. Near ``U0_star`` the noise decides whether and when a trial closes, the
   variance after the hump is large, and those frames stop pulling the deterministic
   model (the bias a naive fit has); the hump itself and trials far from the threshold
   keep their weight. Refit with these weights;
3. parametric bootstrap: ``B`` replicate experiments simulated at the estimate with the
   same noise (OU flow noise ``sigma``, ``tau_c``; measurement noise ``sigma_m``), the
   same frame times and flows, each refitted as in 2 (weights kept): 95 % intervals are
   basic bootstrap intervals in log space, ``exp(2 log th - q(log th*))``, which also
   correct the bias the bootstrap sees; the bias ``mean(th*) - th`` is reported.
   ``U0_star`` of each replicate comes from :func:`valvectl.sim.threshold.u0_star`.
4. misfit: the weighted residual sum of squares ``chi2`` and each trial's ``rms`` are
   compared with their bootstrap distributions (log scale z-score > 3: the data are not
   what the fitted model with its noise produces).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

OBSERVATIONS = ("sqrt", "linear")
METHODS = ("kalman", "wls")
PARAM_NAMES = ("omega", "zeta", "lam", "abar")
DEFAULT_DT = 0.05


# --------------------------------------------------------------------- observation
def x_from_area(area, s_ref: float, observation: str = "sqrt"):
    """``x`` from the orifice area ``S`` (the default observation model)."""
    a = np.asarray(area, float)
    if observation != "sqrt":
        raise ValueError("x_from_area is the sqrt model; use x_from_dS for 'linear'")
    return 1.0 - np.sqrt(np.clip(a / s_ref, 0.0, None))


def x_from_dS(dS, s_ref: float):
    """``x = dS / (2 S_ref)``: the paper's ``dS ~ 2 pi r_o h`` with ``S_ref = pi r_o^2``."""
    return np.asarray(dS, float) / (2.0 * s_ref)


def x_cap(observation: str, closed_frac: float) -> float:
    """The ``x`` at which a frame counts as closed (``S = closed_frac S_ref``)."""
    if observation == "sqrt":
        return 1.0 - math.sqrt(closed_frac)
    if observation == "linear":
        return 0.5 * (1.0 - closed_frac)
    raise ValueError(f"observation must be one of {', '.join(OBSERVATIONS)}")


def observe_true_x(x_true, observation: str):
    """What each observation model reads from a uniform contraction by ``x``."""
    x = np.asarray(x_true, float)
    return x if observation == "sqrt" else x - 0.5 * x * x


# ----------------------------------------------------------------------- the data
@dataclass(frozen=True)
class TrialData:
    """One trial, ready for the fit.

    t : (n,) s from the flow start (>= 0); x : (n,) observed x (NaN: unreadable frame);
    q : ``Q / (pi r_b^2 L)`` in 1/s (``U0 = q / omega``); t_close : measured closure
    time from the flow start (s; NaN: did not close).
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    q: float
    t_close: float = float("nan")

    @property
    def closed(self) -> bool:
        return bool(np.isfinite(self.t_close))


@dataclass(frozen=True)
class FitOptions:
    observation: str = "sqrt"
    closed_frac: float = 0.1
    fixed: dict = field(default_factory=dict)  # name -> value (not fitted)
    start: dict = field(default_factory=dict)  # name -> initial value
    sigma: float | None = None  # OU flow noise RMS / U0 (None: estimate from residuals)
    tau_c_s: float = 0.5  # OU correlation time, s (main text: ~0.5 s)
    sigma_m: float | None = None  # measurement noise of x (None: from the data)
    sigma_m_floor: float = 0.0025  # least measurement error of x: the segmentation's
    #                                area error budget (~0.4-0.5 % RMS, docs/video) is
    #                                ~0.2-0.25 % in x and partly frame-to-frame correlated
    n_weight_paths: int = 24
    n_boot: int = 60
    seed: int = 0
    dt: float = DEFAULT_DT
    level: float = 0.95
    misfit_z: float = 3.0  # misfit: z-score of log chi2 (or a trial's rms) above
    misfit_ratio: float = 1.3  # this and chi2 (rms^2) above this x the bootstrap median
    misfit_p: float = 1e-3  # kalman: p-value of the one-noise test below which a misfit
    #                         is flagged (docs/identify.md: right-model p over seeds)
    boot_full: bool = False  # refit each replicate with the whole procedure (5x
    #                               slower; gave the same widths on the synthetic design)
    interval_scale: float | None = None  # widen the half-widths (log scale); None: 1.0
    #                               for "kalman", 1.5 for "wls" (its raw bootstrap
    #                               under-covers: docs/identify.md, coverage)
    method: str = "kalman"  # "kalman" (prediction-error likelihood) | "wls"
    abar_geometry: float | None = None  # alpha L / r_o of the cone (consistency check)
    omega_formula: float | None = None  # omega of the cone formula, 1/s (consistency)
    geometry_tol: float = 0.10  # how well abar_geometry is known (relative)
    formula_tol: float = 0.15  # how well the Seide-type formula's omega is known
    kalman_h: float = 0.05  # largest rk4 substep of the filter (tau units)
    kalman_second_order: bool = True  # the filter's mean with the second-order (Jensen)
    #                       drift term of the flow noise (docs/identify.md, section 3.1)
    gain_sd: float = 0.0  # kalman: relative sd of the observation gain (x -> g x), added
    #                       to the lambda and abar intervals (docs/identify.md, section 4)

    @property
    def scale(self) -> float:
        if self.interval_scale is not None:
            return float(self.interval_scale)
        return 1.0 if self.method == "kalman" else 1.5

    @property
    def cap(self) -> float:
        return x_cap(self.observation, self.closed_frac)


# ---------------------------------------------------------------------- the model
_ZEROS: dict[int, np.ndarray] = {}


def _zeros(n: int) -> np.ndarray:
    z = _ZEROS.get(n)
    if z is None:
        z = _ZEROS[n] = np.zeros(n)
    return z


def _clip_path(xs: np.ndarray, cap: float) -> tuple[np.ndarray, int]:
    """Clip ``xs`` at ``cap`` from its first crossing on (divergence -> inf/NaN too)."""
    bad = ~(xs < cap)
    if not bad.any():
        return xs, -1
    k = int(np.argmax(bad))
    xs = xs.copy()
    xs[k:] = cap
    return xs, k


def model_x(
    t: np.ndarray, q: float, theta, *, cap: float, dt: float = DEFAULT_DT
) -> tuple[np.ndarray, float]:
    """Noise-free ``x`` from rest at times ``t`` (s), clipped at ``cap``, and the model's
    closure time (s; first crossing of ``cap``, linear in the step; NaN: none)."""
    from valvectl.sim.kernel import integrate_given_noise

    omega, zeta, lam, abar = (float(v) for v in theta)
    u0 = q / omega
    tau = omega * np.asarray(t, float)
    n = max(1, int(math.ceil(float(np.max(tau, initial=0.0)) / dt)) + 1)
    xs, ys = integrate_given_noise(u0, _zeros(2 * n + 1), 2, abar, zeta, lam, dt, n)
    x_raw = xs
    xs, k = _clip_path(xs, cap)
    grid = np.arange(n + 1) * dt
    t_close = float("nan")
    if k > 0:
        x0, x1 = float(x_raw[k - 1]), float(x_raw[k])
        frac = (cap - x0) / (x1 - x0) if math.isfinite(x1) and x1 > x0 else 1.0
        t_close = (grid[k - 1] + dt * frac) / omega
    elif k == 0:
        t_close = 0.0
    if k < 0:
        return _hermite(tau, dt, xs, ys, cap), t_close
    # the crossing step interpolates the unclipped end (exact crossing), after it: cap
    xi, yi = xs.copy(), ys.copy()
    if math.isfinite(float(x_raw[k])) and math.isfinite(float(ys[k])):
        xi[k] = x_raw[k]
    else:
        yi[k] = 0.0
    yi[k + 1 :] = 0.0
    v = _hermite(tau, dt, xi, yi, cap)
    v[tau >= grid[k]] = cap
    return v, t_close


def _hermite(tau: np.ndarray, dt: float, xs: np.ndarray, ys: np.ndarray, cap: float):
    """Cubic Hermite interpolation of the step-end states (x, x') at ``tau`` (4th order,
    like rk4), clipped at ``cap``."""
    j = np.clip((tau / dt).astype(np.int64), 0, xs.size - 2)
    s = tau / dt - j
    x0, x1, y0, y1 = xs[j], xs[j + 1], ys[j] * dt, ys[j + 1] * dt
    s2 = s * s
    s3 = s2 * s
    v = (
        (2 * s3 - 3 * s2 + 1) * x0
        + (s3 - 2 * s2 + s) * y0
        + (-2 * s3 + 3 * s2) * x1
        + (s3 - s2) * y1
    )
    return np.minimum(v, cap)


def theta_u0_star(theta) -> float:
    """``U0_star`` (noise-free threshold from rest) of ``(omega, zeta, lam, abar)``:
    :func:`valvectl.sim.threshold.u0_star` (rigorous, solve_ivp; ~0.2 s)."""
    from valvectl.sim.model import Params
    from valvectl.sim.threshold import u0_star

    _, zeta, lam, abar = theta
    return u0_star(Params(abar=float(abar), zeta=float(zeta), lam=float(lam)), tol=1e-7)


def fast_u0_star(theta, *, tol: float = 1e-6, dt: float = 0.02, t_end: float = 150.0) -> float:
    """``U0_star`` for the bootstrap replicates (~100x faster than :func:`theta_u0_star`):
    the same bisection and the same exact decision (energy below the saddle's barrier on
    the well's side: trapped; ``x >= 1``: diverged), but each run is the compiled rk4
    kernel (:func:`valvectl.sim.kernel.integrate_given_noise`) over a fixed ``t_end``;
    a run still undecided at ``t_end`` (within ~1e-9 of the threshold) and ``U0 >= 2
    zeta`` (no energy decrease) fall back to the rigorous solver. Tested against it."""
    from valvectl.numerics import bisect
    from valvectl.sim.kernel import integrate_given_noise
    from valvectl.sim.model import Params, equilibria, saddle_node_u0
    from valvectl.sim.threshold import diverges_from_rest, u0_star

    _, zeta, lam, abar = (float(v) for v in theta)
    p = Params(abar=abar, zeta=zeta, lam=lam)
    usn = saddle_node_u0(p)
    if usn >= 2.0 * zeta:
        return u0_star(p, tol=tol)
    n = int(math.ceil(t_end / dt))
    z = _zeros(2 * n + 1)

    def div(u0):
        xm, xp = equilibria(np.array([u0]), p)
        xs_ = float(xp[0])
        xs, ys = integrate_given_noise(u0, z, 2, abar, zeta, lam, dt, n)
        if not np.all(xs < 1.0):
            return True
        x, y = float(xs[-1]), float(ys[-1])
        e = 0.5 * y * y - (x**3 / (3 * lam) - (1 - u0 * u0) * x * x / 2 + u0 * u0 * abar * x)
        barrier = -(xs_**3 / (3 * lam) - (1 - u0 * u0) * xs_**2 / 2 + u0 * u0 * abar * xs_)
        if e < barrier and x < xs_:
            return False
        return diverges_from_rest(u0, p)

    lo, hi = bisect(div, 0.0, usn, tol=tol)
    return 0.5 * (lo + hi)


# ------------------------------------------------------------------------ the fit
def _obs_clipped(tr: TrialData, cap: float) -> np.ndarray:
    x = np.minimum(np.asarray(tr.x, float), cap)
    if tr.closed:
        x = np.where(np.asarray(tr.t) >= tr.t_close, cap, x)
    return x


def _valid(tr: TrialData) -> np.ndarray:
    return np.isfinite(np.asarray(tr.x, float)) & (np.asarray(tr.t) >= 0)


class _Problem:
    """Residuals of all trials for the free parameters (log space)."""

    def __init__(self, trials, opts: FitOptions, weights=None):
        self.trials = trials
        self.opts = opts
        self.cap = opts.cap
        self.free = [p for p in PARAM_NAMES if p not in opts.fixed]
        self.fixed = dict(opts.fixed)
        self.masks = [_valid(tr) for tr in trials]
        self.obs = [_obs_clipped(tr, self.cap)[m] for tr, m in zip(trials, self.masks, strict=True)]
        self.ts = [np.asarray(tr.t, float)[m] for tr, m in zip(trials, self.masks, strict=True)]
        self.w = weights if weights is not None else [np.ones(o.size) for o in self.obs]

    def theta(self, p):
        vals = dict(self.fixed)
        vals.update({k: math.exp(v) for k, v in zip(self.free, p, strict=True)})
        return tuple(vals[k] for k in PARAM_NAMES)

    def curves(self, theta):
        return [
            model_x(t, tr.q, theta, cap=self.cap, dt=self.opts.dt)
            for t, tr in zip(self.ts, self.trials, strict=True)
        ]

    def residuals(self, p, obs=None):
        theta = self.theta(p)
        obs = self.obs if obs is None else obs
        out = []
        for t, tr, o, w in zip(self.ts, self.trials, obs, self.w, strict=True):
            m, _ = model_x(t, tr.q, theta, cap=self.cap, dt=self.opts.dt)
            out.append(w * (o - m))
        return np.concatenate(out)


def _solve(prob: _Problem, p0, obs=None, *, max_nfev=200):
    from scipy.optimize import least_squares

    if not prob.free:
        r = prob.residuals(np.zeros(0), obs)
        return np.zeros(0), float(r @ r), True
    lo = np.array([_LOG_BOUNDS[k][0] for k in prob.free])
    hi = np.array([_LOG_BOUNDS[k][1] for k in prob.free])
    p0 = np.clip(np.asarray(p0, float), lo + 1e-9, hi - 1e-9)
    sol = least_squares(
        prob.residuals,
        p0,
        args=(obs,) if obs is not None else (),
        bounds=(lo, hi),
        diff_step=1e-4,
        x_scale=1.0,
        max_nfev=max_nfev,
        method="trf",
    )
    return sol.x, float(2.0 * sol.cost), bool(sol.status > 0)


# log-space bounds (physical ranges wide enough for any cone of this family)
_LOG_BOUNDS = {
    "omega": (math.log(1e-3), math.log(1e4)),
    "zeta": (math.log(1e-3), math.log(5.0)),
    "lam": (math.log(1e-3), math.log(50.0)),
    "abar": (math.log(1e-4), math.log(50.0)),
}


def measurement_noise(trials) -> float:
    """Frame-to-frame noise of ``x``: MAD of second differences of open frames / sqrt(6)
    (a smooth signal sampled densely contributes little to second differences)."""
    d2 = []
    for tr in trials:
        x = np.asarray(tr.x, float)
        ok = _valid(tr)
        if tr.closed:
            ok &= np.asarray(tr.t) < tr.t_close
        xv = x[ok]
        if xv.size >= 5:
            d2.append(np.diff(xv, 2))
    if not d2:
        return 1e-3
    d = np.concatenate(d2)
    return max(1.4826 * float(np.median(np.abs(d - np.median(d)))) / math.sqrt(6.0), 1e-5)


def noisy_paths(
    t: np.ndarray,
    q: float,
    theta,
    sigma: float,
    tau_c_s: float,
    n: int,
    *,
    cap: float,
    seed: int,
    iu: int,
    dt: float = DEFAULT_DT,
) -> np.ndarray:
    """``n`` paths of the noisy model (OU flow noise ``sigma``, correlation ``tau_c_s``)
    from rest, sampled at ``t`` (s), clipped at ``cap``: shape ``(n, t.size)``."""
    # from the submodules, not the lazy package names: the figure pipeline's Make
    # prerequisites follow imports (valvectl.figures.codedeps)
    from valvectl.sim.ensemble import simulate_paths
    from valvectl.sim.model import Params
    from valvectl.sim.noise import Noise

    omega, zeta, lam, abar = (float(v) for v in theta)
    tau = omega * np.asarray(t, float)
    t_max = max(float(np.max(tau, initial=0.0)), dt) + dt
    noise = Noise("ou", float(sigma), max(tau_c_s * omega, 1e-6)) if sigma > 0 else Noise.none()
    pa = simulate_paths(
        q / omega,
        n,
        Params(abar=abar, zeta=zeta, lam=lam),
        noise,
        t_max=t_max,
        dt=dt,
        x_div=max(1.0, cap + 1e-9),
        seed=int(seed),
        iu=int(iu),
    )
    out = np.empty((n, tau.size))
    for j in range(n):
        xs, _ = _clip_path(np.where(np.isfinite(pa["x"][j]), pa["x"][j], np.inf), cap)
        out[j] = np.interp(tau, pa["t"], xs)
    return out


@dataclass
class TrialResult:
    name: str
    U0: float
    closed: bool
    t_close_s: float  # measured (from t0), NaN if open
    t_close_model_s: float  # the fitted noise-free model's, NaN if it stays open
    x_final: float  # measured settled level (mean of the last 3 periods)
    x_minus_model: float  # x_-(U0) of the fit (NaN past the saddle-node)
    rms: float  # RMS of x_obs - x_model (clipped, unweighted)
    rms_z: float  # its z-score against the bootstrap
    misfit: bool


@dataclass
class IdentifyResult:
    theta: dict  # name -> estimate
    lo: dict
    hi: dict
    bias: dict  # bootstrap mean - estimate (what remains after weights)
    fixed: tuple
    u0_star: float
    u0_star_lo: float
    u0_star_hi: float
    omega_u0_star: float  # omega U0_star (1/s): Q_star = this * pi r_b^2 L
    omega_u0_star_lo: float
    omega_u0_star_hi: float
    trials: list[TrialResult]
    chi2: float
    chi2_z: float
    chi2_ratio: float  # chi2 / median of the bootstrap's chi2
    misfit: bool
    misfit_reasons: list[str]
    sigma: float  # flow noise used (given or estimated)
    sigma_estimated: bool
    sigma_m: float
    tau_c_s: float
    observation: str
    cap: float
    n_boot: int
    n_boot_ok: int
    method: str
    boot: np.ndarray  # (n_ok, 5): omega, zeta, lam, abar, U0_star
    theta_naive: dict  # the unweighted deterministic fit (stage 1)
    curves: list[np.ndarray]  # fitted model x at each trial's frame times
    weights: list[np.ndarray]  # wls: the fit's weights; kalman: 1/sd of each innovation
    cov_log: np.ndarray | None = None  # kalman: (4, 4) covariance of log theta
    sigma_sd_log: float = float("nan")  # kalman: sd of log sigma (estimated sigma)
    loglik: float = float("nan")  # kalman: the maximised log-likelihood
    sigma_trials: list | None = None  # kalman: each trial's own ML flow noise (theta held)
    one_noise_p: float = float("nan")  # kalman: p-value of "one sigma for all trials"
    interval_scale_used: float = float("nan")


def _with_obs(prob: _Problem, obs, sigma_m: float) -> _Problem:
    """A copy of ``prob`` fitting other observations (same trials, times, flows),
    unweighted (1/sigma_m)."""
    import copy

    pr = copy.copy(prob)
    pr.obs = list(obs)
    pr.w = [np.full(o.size, 1.0 / sigma_m) for o in pr.obs]
    return pr


def _weighted_stage(prob0: _Problem, p1, sigma: float, sigma_m: float, opts):
    """Stage 2: flow-noise weights at the stage-1 estimate, refit; with noise, the
    weights once more at the refined estimate and a last refit."""
    import copy

    prob = copy.copy(prob0)
    prob.w = _weights(prob0, prob0.theta(p1), sigma, sigma_m, opts)
    p2, _, _ = _solve(prob, p1)
    if sigma > 0:
        prob.w = _weights(prob, prob.theta(p2), sigma, sigma_m, opts)
        p2, _, _ = _solve(prob, p2)
    return prob, p2


def _fit_multi(prob: _Problem, starts):
    best = None
    for p0 in starts:
        p, chi2, _ = _solve(prob, p0)
        if best is None or chi2 < best[1]:
            best = (p, chi2)
    return best


def _start_points(prob: _Problem, opts: FitOptions):
    base = {"omega": 3.0, "zeta": 0.28, "lam": 0.311, "abar": 0.67}
    base.update(opts.start)
    pts = []
    for dz, dl in ((1.0, 1.0), (0.6, 1.5), (1.5, 0.7)):
        v = dict(base, zeta=base["zeta"] * dz, lam=base["lam"] * dl)
        pts.append([math.log(v[k]) for k in prob.free])
    return pts


def estimate_sigma(
    prob: _Problem,
    theta,
    sigma_m: float,
    *,
    tau_c_s: float,
    seed: int,
    sigma_ref: float = 0.03,
    n: int = 16,
) -> float:
    """Moment estimate of the OU flow noise from the stage-1 residuals of the trials
    that neither the data, the model nor any of ``n`` simulated paths (at
    ``sigma_ref``) close: there the response of x to the noise is ~linear, so
    ``sigma^2 = sigma_ref^2 (sum r^2 - N sigma_m^2) / sum Var_ref``. (Including the
    pre-closure frames of closing trials was tried: their nonlinear response biased the
    estimate low by up to 2x.)"""
    num = den = 0.0
    curves = prob.curves(theta)
    for i, (t, tr, o, (m, tcm)) in enumerate(
        zip(prob.ts, prob.trials, prob.obs, curves, strict=True)
    ):
        if tr.closed or np.isfinite(tcm):
            continue
        paths = noisy_paths(
            t,
            tr.q,
            theta,
            sigma_ref,
            tau_c_s,
            n,
            cap=prob.cap,
            seed=seed + 7919,
            iu=i,
            dt=prob.opts.dt,
        )
        if np.any(paths >= prob.cap):
            continue
        num += float(np.sum((o - m) ** 2)) - o.size * sigma_m**2
        den += float(np.sum(paths.var(axis=0)))
    if den <= 0:
        return 0.0
    return sigma_ref * math.sqrt(max(num, 0.0) / den)


def _weights(prob: _Problem, theta, sigma, sigma_m, opts: FitOptions):
    out = []
    for i, (t, tr) in enumerate(zip(prob.ts, prob.trials, strict=True)):
        var = np.zeros(t.size)
        if sigma > 0:
            paths = noisy_paths(
                t,
                tr.q,
                theta,
                sigma,
                opts.tau_c_s,
                opts.n_weight_paths,
                cap=prob.cap,
                seed=opts.seed + 104729,
                iu=i,
                dt=opts.dt,
            )
            var = paths.var(axis=0)
        out.append(1.0 / np.sqrt(sigma_m**2 + var))
    return out


def _settled_level(tr: TrialData, omega: float) -> float:
    if tr.closed:
        return float("nan")
    t = np.asarray(tr.t, float)
    x = np.asarray(tr.x, float)
    ok = _valid(tr)
    if not ok.any():
        return float("nan")
    t_end = float(t[ok].max())
    win = ok & (t >= t_end - 3 * 2 * math.pi / omega) & (t >= 0.5 * t_end)
    return float(np.nanmean(x[win])) if win.any() else float("nan")


def _basic_interval(v: float, sample: np.ndarray, a: float, scale: float):
    """Basic bootstrap interval in log space, ``log v - scale (q - log v)`` at the
    quantiles ``a`` and ``1 - a`` of ``log sample`` (``scale = 1``: the textbook
    ``2 log v - q``)."""
    lv = math.log(v)
    ql, qh = np.quantile(np.log(sample), [a, 1 - a])
    return math.exp(lv - scale * (qh - lv)), math.exp(lv - scale * (ql - lv))


def _z(value: float, sample: np.ndarray) -> float:
    s = np.log(np.asarray(sample, float)[np.asarray(sample) > 0])
    if s.size < 3 or not value > 0:
        return float("nan")
    sd = float(s.std(ddof=1))
    return (math.log(value) - float(s.mean())) / max(sd, 1e-12)


# ------------------------------------------------------------ the Kalman likelihood
_LOG_SIGMA_BOUNDS = (math.log(1e-4), math.log(0.5))


class _KalmanProblem:
    """Prediction-error likelihood of all trials (:mod:`valvectl.fit.kalman_kernel`)
    over the free log parameters and, when estimated, ``log sigma``."""

    def __init__(
        self,
        prob: _Problem,
        opts: FitOptions,
        sigma_m: float,
        omega_ref: float,
        sigma: float | None,
    ):
        self.prob = prob
        self.opts = opts
        self.r = sigma_m**2
        self.sigma = sigma  # None: estimated (last coordinate of p)
        self.free = list(prob.free)
        self.arrays = []
        for tr, t, o in zip(prob.trials, prob.ts, prob.obs, strict=True):
            x = np.asarray(o, float)
            if tr.closed:
                n = int(np.sum(t < tr.t_close))
                censor = n < t.size
            else:
                n, censor = t.size, False
            dts = np.diff(np.concatenate(([0.0], t)))
            # substeps fixed while fitting (a ceil() of omega dt would jump with omega)
            nsub = np.maximum(1, np.ceil(dts * 1.3 * omega_ref / opts.kalman_h)).astype(np.int64)
            self.arrays.append((t, x, n, censor, tr.q, nsub))

    @property
    def n_par(self) -> int:
        return len(self.free) + (self.sigma is None)

    def split(self, p):
        th = self.prob.theta(p[: len(self.free)])
        sg = math.exp(p[-1]) if self.sigma is None else float(self.sigma)
        return th, sg

    def loglik(self, p, out=None) -> float:
        from valvectl.fit.kalman_kernel import loglik_all

        th, sg = self.split(p)
        return loglik_all(
            self.arrays,
            th,
            sg,
            self.opts.tau_c_s,
            self.r,
            cap=self.prob.cap,
            out=out,
            order2=self.opts.kalman_second_order,
        )

    def bounds(self):
        b = [_LOG_BOUNDS[k] for k in self.free]
        if self.sigma is None:
            b.append(_LOG_SIGMA_BOUNDS)
        return b

    def innovations(self, p):
        out = [(np.empty(a[0].size), np.empty(a[0].size)) for a in self.arrays]
        ll = self.loglik(p, out)
        return ll, out


def _kalman_solve(kp: _KalmanProblem, p0):
    """Maximise the likelihood: Nelder-Mead (robust to the rare divergence penalty),
    then L-BFGS-B from its end (bounded, polishes)."""
    from scipy.optimize import minimize

    b = kp.bounds()
    lo = np.array([x[0] for x in b])
    hi = np.array([x[1] for x in b])
    p0 = np.clip(np.asarray(p0, float), lo + 1e-6, hi - 1e-6)

    def nll(p):
        if np.any(p < lo) or np.any(p > hi):
            return 1e12
        return -kp.loglik(p)

    if p0.size == 0:
        return p0, -nll(p0)
    sol = minimize(
        nll,
        p0,
        method="Nelder-Mead",
        options={"xatol": 1e-5, "fatol": 1e-4, "maxfev": 400 * p0.size, "adaptive": True},
    )
    sol2 = minimize(
        nll,
        sol.x,
        method="L-BFGS-B",
        bounds=list(zip(lo, hi, strict=True)),
        options={"eps": 1e-6, "maxiter": 200},
    )
    best = sol2 if sol2.fun <= sol.fun else sol
    return np.asarray(best.x, float), -float(best.fun)


def _hessian(f, p, h=1e-3):
    n = p.size
    H = np.zeros((n, n))
    f0 = f(p)
    for i in range(n):
        ei = np.zeros(n)
        ei[i] = h
        H[i, i] = (f(p + ei) - 2 * f0 + f(p - ei)) / (h * h)
        for j in range(i + 1, n):
            ej = np.zeros(n)
            ej[j] = h
            H[i, j] = H[j, i] = (
                f(p + ei + ej) - f(p + ei - ej) - f(p - ei + ej) + f(p - ei - ej)
            ) / (4 * h * h)
    return H


def _scaled_hessian(f, p):
    """Hessian of ``f`` at its minimum ``p`` in two passes: a small-step one (1e-4, right
    for the stiff directions), then again in its own principal axes scaled so that a
    unit step changes ``f`` by ~0.5 (steps 0.3 there): the (log) parameters are strongly
    correlated (condition numbers ~1e4) and one step size cannot suit every direction."""
    H0 = _hessian(f, p, 1e-4)
    w, V = np.linalg.eigh(0.5 * (H0 + H0.T))
    w = np.maximum(np.abs(w), 1e-6 * max(float(np.max(np.abs(w))), 1e-12))
    T = V / np.sqrt(w)  # p = p_hat + T z
    # a flat direction (no curvature: data that do not see a parameter) would make the
    # 0.3 probe a step of thousands in log units (exp overflows): cap each axis at 3
    # (a probe of <= ~1.3 in log units); the back-transform below accounts for it
    T = T * np.minimum(1.0, 3.0 / np.maximum(np.linalg.norm(T, axis=0), 1e-300))

    def g(z):
        return f(p + T @ z)

    Hz = _hessian(g, np.zeros(p.size), 0.3)
    Ti = np.linalg.pinv(T)
    return Ti.T @ Hz @ Ti


def _log_u0_star_grad(theta, h=1e-3):
    """d log U0_star / d log (omega, zeta, lam, abar) by central differences of
    :func:`fast_u0_star` (bisection to 1e-9)."""
    g = np.zeros(4)
    for j in range(1, 4):
        tp = list(theta)
        tm = list(theta)
        tp[j] *= math.exp(h)
        tm[j] *= math.exp(-h)
        g[j] = (math.log(fast_u0_star(tp, tol=1e-9)) - math.log(fast_u0_star(tm, tol=1e-9))) / (
            2 * h
        )
    return g


def _kalman_stage(prob: _Problem, p1, sigma0: float, sigma_m: float, opts: FitOptions):
    """Maximum-likelihood fit with the Kalman likelihood from the stage-1 estimate;
    covariance of the log parameters from the observed information."""
    theta1 = prob.theta(p1)
    kp = _KalmanProblem(prob, opts, sigma_m, theta1[0], opts.sigma)
    start = list(p1)
    if opts.sigma is None:
        start.append(math.log(min(max(sigma0, 0.005), 0.3)))
    p, ll = _kalman_solve(kp, np.array(start, float))
    # observed information over the coordinates not at a bound (a flow noise driven to
    # its lower bound, i.e. none, is held there)
    b = kp.bounds()
    inner = np.array([b[i][0] + 1e-2 < p[i] < b[i][1] - 1e-2 for i in range(p.size)], dtype=bool)
    cov = np.zeros((p.size, p.size))
    notes = []
    ii = np.flatnonzero(inner)
    if ii.size:

        def f(q):
            full = p.copy()
            full[ii] = q
            return -kp.loglik(full)

        try:
            H = _scaled_hessian(f, p[ii])
            if not np.all(np.isfinite(H)):
                raise np.linalg.LinAlgError("non-finite curvature")
            w, V = np.linalg.eigh(H)
            if not np.all(w > 0):
                notes.append(
                    "the likelihood is not locally quadratic at the estimate (a flat or "
                    "negative curvature): the intervals are unreliable"
                )
                w = np.maximum(w, 1e-12 * max(float(np.max(np.abs(w))), 1.0))
            cov[np.ix_(ii, ii)] = (V / w) @ V.T
        except (np.linalg.LinAlgError, OverflowError, FloatingPointError, ValueError):
            cov[np.ix_(ii, ii)] = np.nan
            notes.append("the observed information could not be computed: no intervals")
    # a free parameter driven to its bound has no interval from the curvature: say so
    for i, k in enumerate(kp.free):
        if not inner[i]:
            cov[i, :] = cov[:, i] = np.nan
            notes.append(
                f"{k} ran to the bound of its search range ({math.exp(p[i]):.4g}): the "
                "data do not determine it, and its interval (and those that depend on it) "
                "is not given"
            )
    return kp, p, ll, cov, notes


def _design_notes(trials, theta, u0s: float) -> list[str]:
    """What the trial design cannot support: fewer than 3 trials (one noise level and
    four parameters from one or two curves: the intervals are not to be trusted), or
    trials that do not bracket the threshold (U0* is then an extrapolation)."""
    out = []
    if len(trials) < 3:
        out.append(
            f"only {len(trials)} trial(s): too few to identify four parameters and the "
            "flow noise (use >= 5 trials spanning ~0.5-1.6 U0*)"
        )
    u0 = np.array([tr.q / theta[0] for tr in trials], float)
    if math.isfinite(u0s) and u0.size and (np.all(u0 < u0s) or np.all(u0 > u0s)):
        side = "below" if np.all(u0 < u0s) else "above"
        out.append(
            f"every trial is {side} the fitted threshold U0* = {u0s:.4g}: the threshold "
            "and its interval are an extrapolation of the model (record trials on both "
            "sides of it)"
        )
    return out


def _trial_result(tr: TrialData, theta, t_close_model, rms, rms_z, misfit) -> TrialResult:
    """One trial's row of the result at the estimate ``theta`` (both methods)."""
    from valvectl.sim.model import Params, equilibria

    u0 = tr.q / theta[0]
    xm, _ = equilibria(np.array([u0]), Params(abar=theta[3], zeta=theta[1], lam=theta[2]))
    return TrialResult(
        name=tr.name,
        U0=float(u0),
        closed=tr.closed,
        t_close_s=float(tr.t_close),
        t_close_model_s=float(t_close_model),
        x_final=_settled_level(tr, theta[0]),
        x_minus_model=float(xm[0]),
        rms=rms,
        rms_z=rms_z,
        misfit=misfit,
    )


def _result(opts: FitOptions, theta, theta1, curves, boot, reasons, **fields) -> IdentifyResult:
    """The result: what both methods derive alike from the estimate ``theta``, the
    stage-1 fit ``theta1``, the model ``curves``, the draws ``boot``, the misfit
    ``reasons`` and the options; the rest (intervals, misfit tallies, ...) in ``fields``."""
    return IdentifyResult(
        theta=dict(zip(PARAM_NAMES, theta, strict=True)),
        fixed=tuple(k for k in PARAM_NAMES if k in opts.fixed),
        misfit=bool(reasons),
        misfit_reasons=reasons,
        sigma_estimated=opts.sigma is None,
        tau_c_s=opts.tau_c_s,
        observation=opts.observation,
        n_boot=int(opts.n_boot),
        n_boot_ok=int(boot.shape[0]),
        boot=boot,
        theta_naive=dict(zip(PARAM_NAMES, theta1, strict=True)),
        curves=[m for m, _ in curves],
        interval_scale_used=opts.scale,
        **fields,
    )


def _identify_kalman(trials, opts, prob0, p1, theta1, sigma0, sigma_m, tick):
    kp, p, ll, cov, notes = _kalman_stage(prob0, p1, sigma0, sigma_m, opts)
    tick(1)
    nf = len(kp.free)
    theta, sigma = kp.split(p)
    try:
        u0s = theta_u0_star(theta)
    except (ValueError, RuntimeError) as exc:
        u0s = float("nan")
        notes.append(f"no threshold at the estimate ({exc})")
    # covariance of the four log parameters (fixed: zero)
    C = np.zeros((4, 4))
    idx = [PARAM_NAMES.index(k) for k in kp.free]
    C[np.ix_(idx, idx)] = cov[:nf, :nf]
    # the observation gain: x -> g x maps (lambda, abar) -> (g lambda, g abar) exactly
    # (Eq. 3 is invariant; U0_star is not moved), so the data cannot see a gain error of
    # the segmentation; its relative sd (gain_sd) widens lambda and abar along (1, 1)
    if opts.gain_sd > 0:
        v = np.array([0.0, 0.0, 1.0, 1.0])
        v[[PARAM_NAMES.index(k) for k in opts.fixed if k in ("lam", "abar")]] = 0.0
        if v[2] and v[3]:
            C = C + opts.gain_sd**2 * np.outer(v, v)
    zq = _norm_ppf(0.5 + opts.level / 2.0) * opts.scale
    lo, hi, bias = {}, {}, {}
    for j, k in enumerate(PARAM_NAMES):
        sd = min(math.sqrt(max(C[j, j], 0.0)), 50.0)
        lo[k] = theta[j] * math.exp(-zq * sd)
        hi[k] = theta[j] * math.exp(zq * sd)
        bias[k] = 0.0 if k in opts.fixed else float("nan")
    try:
        g = _log_u0_star_grad(theta) if math.isfinite(u0s) else np.full(4, np.nan)
    except (ValueError, RuntimeError):
        g = np.full(4, np.nan)
    sd_u = min(math.sqrt(max(float(g @ C @ g), 0.0)), 50.0)
    gq = g.copy()
    gq[0] += 1.0
    sd_q = min(math.sqrt(max(float(gq @ C @ gq), 0.0)), 50.0)
    wu_est = theta[0] * u0s
    us_lo, us_hi = u0s * math.exp(-zq * sd_u), u0s * math.exp(zq * sd_u)
    wu_lo, wu_hi = wu_est * math.exp(-zq * sd_q), wu_est * math.exp(zq * sd_q)
    sd_sigma = math.sqrt(max(cov[-1, -1], 0.0)) if opts.sigma is None and cov.size else 0.0

    # draws from the asymptotic normal law of the log parameters (figures; "boot")
    B = int(opts.n_boot)
    boot = np.zeros((0, 5))
    if B > 0 and np.all(np.isfinite(C)):
        rng = np.random.default_rng(opts.seed + 2)
        L = np.linalg.cholesky(C[np.ix_(idx, idx)] + 1e-18 * np.eye(len(idx))) if idx else None
        rows = []
        for _ in range(B):
            lt = np.log(np.array(theta, float))
            if idx:
                lt[idx] += L @ rng.standard_normal(len(idx))
            th_b = tuple(float(v) for v in np.exp(lt))
            try:
                us = fast_u0_star(th_b)
            except (ValueError, RuntimeError):
                us = float("nan")
            rows.append((*th_b, us))
        boot = np.array(rows, float)
        boot = boot[np.all(np.isfinite(boot), axis=1)]

    # misfit: standardised innovations are iid N(0, 1) under the model
    _, buf = kp.innovations(p)
    # the misfit tallies leave out the last period before a measured closure: the escape
    # over the saddle is where the linearised filter's innovation law is least accurate
    # (false alarms on right-model data otherwise)
    period = 2 * math.pi / theta[0]
    inn = []
    for tr, t, bb in zip(trials, kp.prob.ts, buf, strict=True):
        v = bb[0].copy()
        if tr.closed:
            v[t > tr.t_close - period] = np.nan
        inn.append(v)
    allv = np.concatenate([v[np.isfinite(v)] for v in inn]) if inn else np.zeros(0)
    n_in = max(allv.size, 1)
    chi2 = float(allv @ allv)
    chi2_ratio = chi2 / n_in
    chi2_z = (chi2 - n_in) / math.sqrt(2.0 * n_in)
    reasons = list(notes) + _design_notes(trials, theta, u0s)
    if chi2_z > opts.misfit_z and chi2_ratio > opts.misfit_ratio:
        reasons.append(
            f"the Kalman innovations' mean square is {chi2_ratio:.2f} ({chi2_z:.1f} sd above "
            "1): the data are not what the fitted model and its noise produce"
        )
    # misfit 2: one flow noise for all trials. A model error is absorbed into the
    # estimated sigma, but unevenly (the trials near the threshold need more "noise"
    # than those far from it): the likelihood ratio of a per-trial sigma_i against the
    # common one is ~chi2(n - 1) at the estimate under the model
    het_lr, het_i, sig_i = _sigma_heterogeneity(kp, theta, sigma)
    het_df = max(len(trials) - 1, 1)
    het_p = _chi2_sf(het_lr, het_df)
    if len(trials) > 1 and het_p < opts.misfit_p:
        reasons.append(
            f"the trials need different flow noises (per-trial sigma "
            f"{', '.join(f'{v:.3g}' for v in sig_i)} against {sigma:.3g}; likelihood ratio "
            f"{het_lr:.1f} on {het_df} degrees of freedom, p = {het_p:.1e}): the model does "
            "not describe the trials with one noise"
        )
    curves = prob0.curves(theta)
    per = []
    for i, (tr, o, (m, tcm)) in enumerate(zip(trials, prob0.obs, curves, strict=True)):
        v = inn[i][np.isfinite(inn[i])]
        ni = max(v.size, 1)
        ri = float(v @ v) / ni
        rz = (float(v @ v) - ni) / math.sqrt(2.0 * ni)
        bad = bool(rz > opts.misfit_z and ri > opts.misfit_ratio)
        if bad:
            reasons.append(
                f"trial {tr.name}: innovations' mean square {ri:.2f} ({rz:.1f} sd above 1)"
            )
        if het_i[i] > _chi2_isf(opts.misfit_p / len(trials), 1) and het_p < opts.misfit_p:
            bad = True
        rms = float(np.sqrt(np.mean((o - m) ** 2))) if o.size else float("nan")
        per.append(_trial_result(tr, theta, tcm, rms, rz, bad))
    weights = [np.where(np.isfinite(b[1]), 1.0 / b[1], 0.0) for b in buf]
    return _result(
        opts,
        theta,
        theta1,
        curves,
        boot,
        reasons,
        lo=lo,
        hi=hi,
        bias=bias,
        u0_star=u0s,
        u0_star_lo=us_lo,
        u0_star_hi=us_hi,
        omega_u0_star=wu_est,
        omega_u0_star_lo=wu_lo,
        omega_u0_star_hi=wu_hi,
        trials=per,
        chi2=chi2,
        chi2_z=chi2_z,
        chi2_ratio=chi2_ratio,
        sigma=float(sigma),
        sigma_m=sigma_m,
        cap=prob0.cap,
        method="kalman",
        weights=weights,
        cov_log=C,
        sigma_sd_log=sd_sigma,
        loglik=ll,
        sigma_trials=sig_i,
        one_noise_p=het_p,
    )


def _sigma_heterogeneity(kp: _KalmanProblem, theta, sigma: float):
    """Likelihood ratio of a flow noise per trial against the common ``sigma`` (theta
    held): ``(2 sum_i [max ll_i - ll_i(sigma)], per-trial terms, per-trial sigma_i)``."""
    from scipy.optimize import minimize_scalar

    from valvectl.fit.kalman_kernel import loglik_all

    lo, hi = _LOG_SIGMA_BOUNDS
    terms, sig = [], []
    for a in kp.arrays:

        def f(ls, a=a):
            return -loglik_all(
                [a],
                theta,
                math.exp(ls),
                kp.opts.tau_c_s,
                kp.r,
                cap=kp.prob.cap,
                order2=kp.opts.kalman_second_order,
            )

        f0 = f(math.log(min(max(sigma, math.exp(lo)), math.exp(hi))))
        o = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-3})
        best = min(float(o.fun), f0)
        terms.append(max(2.0 * (f0 - best), 0.0))
        sig.append(math.exp(float(o.x)))
    return float(sum(terms)), terms, sig


def _chi2_sf(x: float, df: int) -> float:
    from scipy.stats import chi2

    return float(chi2.sf(x, df))


def _chi2_isf(p: float, df: int) -> float:
    from scipy.stats import chi2

    return float(chi2.isf(p, df))


def _norm_ppf(q: float) -> float:
    from statistics import NormalDist

    return NormalDist().inv_cdf(q)


def identify(
    trials: list[TrialData], opts: FitOptions = FitOptions(), *, progress=None
) -> IdentifyResult:
    """Fit Eq. 3 from rest to all trials jointly (see the module docstring), then check
    the fitted abar and omega against the cone's geometry and formula (if given)."""
    res = _identify_core(trials, opts, progress=progress)
    extra = consistency_reasons(res, opts)
    if extra:
        res.misfit_reasons.extend(extra)
        res.misfit = True
    return res


def consistency_reasons(res: IdentifyResult, opts: FitOptions) -> list[str]:
    """Misfit reasons from independent knowledge: the fitted ``abar`` against ``alpha L
    / r_o`` of the cone geometry, the fitted ``omega`` against the cone formula's. A
    disagreement counts when the fitted 95 % interval misses the reference widened by
    its own tolerance (``geometry_tol``, ``formula_tol``: how well the geometry / the
    Seide-type formula are known). With all four parameters free a flow-scale error
    (wrong cone radius r_b: every U0 times k) is absorbed by ``abar`` (~ x 1/k^2), not by
    the residuals; this check is what catches it."""
    out = []
    checks = (
        (
            "abar",
            opts.abar_geometry,
            opts.geometry_tol,
            "abar from the cone geometry",
            "cone radius r_b or flow calibration wrong? (a flow-scale error k moves abar "
            "by ~1/k^2)",
        ),
        (
            "omega",
            opts.omega_formula,
            opts.formula_tol,
            "omega from the cone formula",
            "the cone's elastic data / r_o, the frame rate or the flow calibration wrong?",
        ),
    )
    for k, ref, tol, what, hint in checks:
        if ref is None or k in res.fixed or not (ref > 0):
            continue
        lo, hi = res.lo.get(k, float("nan")), res.hi.get(k, float("nan"))
        if not (math.isfinite(lo) and math.isfinite(hi)):
            lo = hi = res.theta[k]
        r_lo, r_hi = ref / (1.0 + tol), ref * (1.0 + tol)
        if hi < r_lo or lo > r_hi:
            out.append(
                f"{k} = {res.theta[k]:.4g} [{lo:.4g}, {hi:.4g}] disagrees with {what} "
                f"{ref:.4g} (beyond its interval and the reference's {100 * tol:.0f} % "
                f"tolerance): {hint}"
            )
    return out


def _identify_core(trials: list[TrialData], opts: FitOptions, *, progress=None) -> IdentifyResult:
    if not trials:
        raise ValueError("no trials")
    if opts.observation not in OBSERVATIONS:
        raise ValueError(f"observation must be one of {', '.join(OBSERVATIONS)}")
    if opts.method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}")
    tick = progress or (lambda n=1: None)
    sigma_m_raw = measurement_noise(trials) if opts.sigma_m is None else float(opts.sigma_m)
    sigma_m = max(sigma_m_raw, opts.sigma_m_floor)
    # stage 1: deterministic, unweighted (weights 1/sigma_m)
    prob0 = _Problem(trials, opts)
    starts = _start_points(prob0, opts)
    prob0.w = [np.full(o.size, 1.0 / sigma_m) for o in prob0.obs]
    p1, _ = _fit_multi(prob0, starts)
    theta1 = prob0.theta(p1)
    sigma = opts.sigma
    est = sigma is None
    if est:
        # the white frame-to-frame noise (not the floor) is what the residuals contain
        # besides the flow noise's response
        sigma = estimate_sigma(prob0, theta1, sigma_m_raw, tau_c_s=opts.tau_c_s, seed=opts.seed)
    if opts.method == "kalman":
        return _identify_kalman(trials, opts, prob0, p1, theta1, sigma, sigma_m, tick)
    # stage 2: flow-noise weights, refit (twice: the weights at the refined estimate)
    prob, p2 = _weighted_stage(prob0, p1, sigma, sigma_m, opts)
    theta = prob.theta(p2)
    tick(1)
    r = prob.residuals(p2)
    chi2 = float(r @ r)
    curves = prob.curves(theta)
    rms = [
        float(np.sqrt(np.mean((o - m) ** 2))) if o.size else float("nan")
        for o, (m, _) in zip(prob.obs, curves, strict=True)
    ]
    u0s = theta_u0_star(theta)

    # stage 3: parametric bootstrap
    B = int(opts.n_boot)
    reps = np.full((B, len(PARAM_NAMES) + 1), np.nan)
    chi2_b = np.full(B, np.nan)
    rms_b = np.full((B, len(trials)), np.nan)
    if B > 0:
        sims = [
            noisy_paths(
                t,
                tr.q,
                theta,
                sigma,
                opts.tau_c_s,
                B,
                cap=prob.cap,
                seed=opts.seed + 1,
                iu=i,
                dt=opts.dt,
            )
            for i, (t, tr) in enumerate(zip(prob.ts, prob.trials, strict=True))
        ]
        rng = np.random.default_rng(opts.seed + 2)
        for b in range(B):
            obs_b = []
            for s in sims:
                xb = s[b] + rng.normal(0.0, sigma_m, s.shape[1])
                closed_at = np.flatnonzero(s[b] >= prob.cap)
                if closed_at.size:
                    xb[closed_at[0] :] = prob.cap
                obs_b.append(np.minimum(xb, prob.cap))
            if opts.boot_full:
                pr_b = _with_obs(prob0, obs_b, sigma_m)
                pb1, _ = _fit_multi(pr_b, starts)
                pr_b, pb = _weighted_stage(pr_b, pb1, sigma, sigma_m, opts)
                rb = pr_b.residuals(pb)
                c2, wb = float(rb @ rb), pr_b.w
            else:
                pb, c2, _ = _solve(prob, p2, obs_b)
                rb = prob.residuals(pb, obs_b)
                wb = prob.w
            tick(1)
            th_b = prob.theta(pb)
            try:
                us = fast_u0_star(th_b)
            except (ValueError, RuntimeError):
                us = float("nan")
            reps[b] = (*th_b, us)
            chi2_b[b] = c2
            k0 = 0
            for i, o in enumerate(obs_b):
                w = wb[i]
                seg = rb[k0 : k0 + o.size] / w
                rms_b[b, i] = float(np.sqrt(np.mean(seg**2))) if o.size else np.nan
                k0 += o.size
    good = np.all(np.isfinite(reps), axis=1)
    boot = reps[good]
    a = (1.0 - opts.level) / 2.0
    est_all = (*theta, u0s)

    def basic(j):
        v = est_all[j]
        if boot.shape[0] < 5 or not v > 0:
            return float("nan"), float("nan")
        return _basic_interval(v, boot[:, j], a, opts.scale)

    lo, hi, bias = {}, {}, {}
    for j, k in enumerate(PARAM_NAMES):
        if k in opts.fixed:
            lo[k] = hi[k] = theta[j]
            bias[k] = 0.0
        else:
            lo[k], hi[k] = basic(j)
            bias[k] = float(boot[:, j].mean() - theta[j]) if boot.size else float("nan")
    us_lo, us_hi = basic(4)
    wu = boot[:, 0] * boot[:, 4] if boot.size else np.zeros(0)
    wu_est = theta[0] * u0s
    if wu.size >= 5:
        wu_lo, wu_hi = _basic_interval(wu_est, wu, a, opts.scale)
    else:
        wu_lo = wu_hi = float("nan")

    # misfit
    chi2_z = _z(chi2, chi2_b[good])
    chi2_ratio = chi2 / float(np.median(chi2_b[good])) if good.any() else float("nan")
    reasons = _design_notes(trials, theta, u0s)
    if np.isfinite(chi2_z) and chi2_z > opts.misfit_z and chi2_ratio > opts.misfit_ratio:
        reasons.append(
            f"chi2 = {chi2:.4g} is {chi2_ratio:.2f} x the bootstrap's median "
            f"({chi2_z:.1f} sd on a log scale): the data are not what the fitted "
            "model and its noise produce"
        )
    per = []
    for i, (tr, (_m, tcm)) in enumerate(zip(trials, curves, strict=True)):
        rz = _z(rms[i], rms_b[good, i])
        rr = (rms[i] / float(np.median(rms_b[good, i]))) ** 2 if good.any() else np.nan
        bad = bool(np.isfinite(rz) and rz > opts.misfit_z and rr > opts.misfit_ratio)
        if bad:
            reasons.append(
                f"trial {tr.name}: rms {rms[i]:.3g} is {rz:.1f} sd above the bootstrap's"
            )
        per.append(_trial_result(tr, theta, tcm, rms[i], rz, bad))
    if boot.shape[0] < max(5, B // 2) and B > 0:
        reasons.append(f"only {boot.shape[0]} of {B} bootstrap refits succeeded")
    return _result(
        opts,
        theta,
        theta1,
        curves,
        boot,
        reasons,
        lo=lo,
        hi=hi,
        bias=bias,
        u0_star=u0s,
        u0_star_lo=us_lo,
        u0_star_hi=us_hi,
        omega_u0_star=wu_est,
        omega_u0_star_lo=wu_lo,
        omega_u0_star_hi=wu_hi,
        trials=per,
        chi2=chi2,
        chi2_z=chi2_z,
        chi2_ratio=chi2_ratio,
        sigma=float(sigma),
        sigma_m=sigma_m,
        cap=prob.cap,
        method="wls",
        weights=prob.w,
    )


# ----------------------------------------------------------- the SI's own procedure
@dataclass
class SIRoute:
    """The SI's calibration, automated: hump/level ratio of the trial nearest below
    the threshold, the threshold bracketed by the open and closed trials."""

    trial: str
    hump: float  # x_+,exp: the maximum of x over the first 1.5 periods after t0
    level: float  # x_-,exp: mean of x over the last 3 periods
    ratio: float  # hump / level (fed to calibrate as R; min(R, 1/R) is used)
    u0_star: float  # midpoint of the largest open and the smallest closed U0
    abar: float
    omega: float
    lam: float = float("nan")
    zeta: float = float("nan")
    error: str = ""


def si_route(trials: list[TrialData], omega: float, abar: float) -> SIRoute:
    """``omega`` and ``abar`` as the SI takes them (the cone formula and geometry)."""
    from valvectl.sim.threshold import calibrate

    u0 = np.array([tr.q / omega for tr in trials])
    closed = np.array([tr.closed for tr in trials])
    nan = float("nan")
    if closed.all() or not closed.any():
        return SIRoute(
            "",
            nan,
            nan,
            nan,
            nan,
            abar,
            omega,
            error="needs open and closed trials to bracket the threshold",
        )
    i_open = int(np.flatnonzero(~closed)[np.argmax(u0[~closed])])
    u_closed = float(u0[closed].min())
    u_star = 0.5 * (float(u0[i_open]) + u_closed) if u_closed > u0[i_open] else nan
    tr = trials[i_open]
    t = np.asarray(tr.t, float)
    x = np.asarray(tr.x, float)
    period = 2 * math.pi / omega
    ok = _valid(tr)
    early = ok & (t <= 1.5 * period)
    hump = float(np.nanmax(x[early])) if early.any() else nan
    level = _settled_level(tr, omega)
    ratio = hump / level if level > 0 else nan
    out = SIRoute(tr.name, hump, level, ratio, u_star, abar, omega)
    if not (np.isfinite(ratio) and np.isfinite(u_star)):
        out.error = "no hump/level ratio or no bracket of the threshold"
        return out
    try:
        cal = calibrate(ratio, u_star, abar)
        out.lam, out.zeta = cal.lam, cal.zeta
    except ValueError as exc:
        out.error = str(exc)
    return out


__all__ = [
    "TrialData",
    "FitOptions",
    "IdentifyResult",
    "TrialResult",
    "SIRoute",
    "identify",
    "si_route",
    "model_x",
    "noisy_paths",
    "x_from_area",
    "x_from_dS",
    "x_cap",
    "observe_true_x",
    "theta_u0_star",
    "fast_u0_star",
    "OBSERVATIONS",
    "PARAM_NAMES",
]
