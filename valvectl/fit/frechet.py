"""Fréchet fits of waiting times with right-censored runs (pure: arrays in, arrays out).

The Fréchet (inverse Weibull) law of shape ``a`` and scale ``s`` (``loc = 0``; the same
as ``scipy.stats.invweibull(c=a, scale=s)``) has

    f(t) = (a/s) (t/s)^(-1-a) exp(-(t/s)^(-a)),     S(t) = 1 - exp(-(t/s)^(-a)).

(The paper's SI eq. "frechet" prints ``e^{+(t/s)^{-a}}``, which does not integrate to
one; the minus sign is the correct density. See ``docs/frechet.md``.)

A run that has not diverged by its censoring time ``t_max`` is *right-censored*: it
contributes ``log S(t_max)`` to the log-likelihood instead of ``log f(t)``. Dropping
such runs (or setting them to ``t_max``) biases ``a`` upwards and ``s`` downwards.

Three likelihoods (``likelihood=``), for the runs that did not diverge by ``t_max``:

- ``"censored"`` (default, the principled one for a fixed observation window): they
  contribute ``log S(t_max)``;
- ``"diverged"``: they are dropped and the diverged runs are fitted as a *complete*
  Fréchet sample (what the SI apparently did; biased when runs are censored);
- ``"truncated"``: the diverged runs are fitted by the Fréchet law *conditioned on*
  ``t < t_max``, ``log f(t) - log F(t_max)`` each (the principled version of keeping only
  the diverged runs: right for a population of which a fraction never diverges at all,
  e.g. quenched noise below the threshold). On uncensored data with ``t_max = inf`` all
  three are the same fit.

Units: the fit is unit-free; ``t`` and ``t_max`` share any time unit (the simulator's
``tau = omega t``, or seconds for experiments) and ``s`` and the mode come out in it.

Main entry points
-----------------
- :func:`fit_frechet` — one sample (with censoring) -> :class:`FrechetFit`.
- :func:`fit_plateau_powerlaw` — ``a(d) = a* + K d^p`` by weighted nonlinear LS.
- :func:`fit_mode_shift_log` — ``mode - t_laminar = c0 + c1 ln d`` (weighted LS).
- :func:`fit_waiting_times` — a whole ``(nU, n_runs)`` ensemble -> :class:`WaitFitResult`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "FrechetFit",
    "PowerLawFit",
    "WaitFitResult",
    "LogShiftFit",
    "LIKELIHOODS",
    "fit_frechet",
    "fit_mode_shift_log",
    "fit_plateau_powerlaw",
    "fit_waiting_times",
    "frechet_logpdf",
    "frechet_logsf",
    "frechet_mode",
    "frechet_pdf",
]

_LA_BOUNDS = (math.log(1e-3), math.log(1e3))  # shape a in [1e-3, 1e3]
_EULER_GAMMA = 0.5772156649015329


# --------------------------------------------------------------------------- the law
def frechet_logpdf(t, a, s):
    """log f(t; a, s) for t > 0 (``-inf`` for t <= 0). Broadcasts."""
    t = np.asarray(t, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        y = np.log(t) - np.log(s)
        z = np.exp(-a * y)
        out = np.log(a) - np.log(s) - (1.0 + a) * y - z
    return np.where(t > 0, out, -np.inf)


def frechet_pdf(t, a, s):
    """f(t; a, s): the Fréchet density (``scipy.stats.invweibull(c=a, scale=s).pdf``)."""
    with np.errstate(under="ignore"):
        return np.exp(frechet_logpdf(t, a, s))


def frechet_logsf(t, a, s):
    """log S(t) = log(1 - exp(-(t/s)^-a)), computed without cancellation."""
    t = np.asarray(t, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        z = np.exp(-a * (np.log(t) - np.log(s)))
        out = np.log(-np.expm1(-z))
    return np.where(t > 0, out, 0.0)


def frechet_mode(a, s):
    """Mode ``s (a/(1+a))^(1/a)`` (same unit as ``s``)."""
    a = np.asarray(a, dtype=float)
    return s * (a / (1.0 + a)) ** (1.0 / a)


# --------------------------------------------------------------------- log-likelihood
class _Sample:
    """Observed times and censoring times (both > 0), as logs, for fast evaluation.

    ``t_trunc`` (optional, one per observed time, finite): truncation times; each observed
    time then contributes ``log f(t) - log F(T) = log f(t) + (T/s)^-a`` (the law
    conditioned on ``t < T``).
    """

    def __init__(self, t_obs: np.ndarray, t_cens: np.ndarray, t_trunc: np.ndarray | None = None):
        self.lt = np.log(t_obs)
        self.lc = np.log(t_cens)
        self.n_obs = t_obs.size
        self.n_cens = t_cens.size
        self.sum_lt = float(self.lt.sum())
        self.ltr = None if t_trunc is None else np.log(np.asarray(t_trunc, dtype=float))

    def _z(self, a, ls):
        with np.errstate(over="ignore", under="ignore"):
            return np.exp(-a * (self.lt - ls)), np.exp(-a * (self.lc - ls))

    def _ztr(self, a, ls):
        with np.errstate(over="ignore", under="ignore"):
            return np.exp(-a * (self.ltr - ls))

    def loglik(self, a: float, ls: float) -> float:
        zo, zc = self._z(a, ls)
        ll = self.n_obs * (math.log(a) - ls) - (1.0 + a) * (self.sum_lt - self.n_obs * ls)
        ll -= float(zo.sum())
        if self.n_cens:
            with np.errstate(divide="ignore", under="ignore"):
                ll += float(np.log(-np.expm1(-zc)).sum())
        if self.ltr is not None:
            ll += float(self._ztr(a, ls).sum())  # - log F(T) = (T/s)^-a
        return ll if math.isfinite(ll) else -math.inf

    def score(self, a: float, ls: float) -> tuple[float, float]:
        """(d ll / d a, d ll / d ls)."""
        zo, zc = self._z(a, ls)
        yo = self.lt - ls
        ga = self.n_obs / a + float(np.sum(yo * (zo - 1.0)))
        gs = a * float(np.sum(1.0 - zo))
        if self.n_cens:
            yc = self.lc - ls
            # h = z/(e^z - 1): -> 1 as z -> 0, -> 0 as z -> inf (no inf/inf = NaN)
            h = np.ones_like(zc)
            big = zc > 700.0
            mid = (zc > 1e-300) & ~big
            h[mid] = zc[mid] / np.expm1(zc[mid])
            h[big] = 0.0
            ga -= float(np.sum(yc * h))
            gs += a * float(np.sum(h))
        if self.ltr is not None:
            zt = self._ztr(a, ls)
            ga -= float(np.sum((self.ltr - ls) * zt))
            gs += a * float(np.sum(zt))
        return ga, gs

    # Both 1-D conditional problems are concave (see docs/frechet.md), so their
    # maximisers are the unique roots of monotone scores: solved by bracketing. With
    # truncation the problem in log s stays concave (its score's derivative is
    # a^2 sum (z_T - z_i) < 0 since T >= t_i), that in a need not: argmax_a then
    # maximises the likelihood itself (bounded Brent on log a).
    def argmax_ls(self, a: float, guess: float) -> float:
        from valvectl.numerics import brentq

        def g(ls):
            return self.score(a, ls)[1]

        lo, hi = guess - 1.0, guess + 1.0
        for _ in range(60):
            if g(lo) > 0:
                break
            lo -= 2.0 * (guess - lo)
        for _ in range(60):
            if g(hi) < 0:
                break
            hi += 2.0 * (hi - guess)
        return brentq(g, lo, hi, xtol=1e-12, rtol=1e-12)

    def argmax_a(self, ls: float, guess: float) -> float:
        from valvectl.numerics import brentq

        if self.ltr is not None:
            return self._argmax_a_direct(ls, guess)

        def g(la):
            return self.score(math.exp(la), ls)[0]

        lg = math.log(guess)
        lo, hi = max(lg - 1.0, _LA_BOUNDS[0]), min(lg + 1.0, _LA_BOUNDS[1])
        while g(lo) <= 0 and lo > _LA_BOUNDS[0]:
            lo = max(lo - 2.0, _LA_BOUNDS[0])
        while g(hi) >= 0 and hi < _LA_BOUNDS[1]:
            hi = min(hi + 2.0, _LA_BOUNDS[1])
        if g(lo) <= 0:
            return math.exp(lo)
        if g(hi) >= 0:
            return math.exp(hi)
        return math.exp(brentq(g, lo, hi, xtol=1e-12, rtol=1e-12))

    def _argmax_a_direct(self, ls: float, guess: float) -> float:
        from scipy.optimize import minimize_scalar

        def nll(la):
            return -self.loglik(math.exp(la), ls)

        lg = math.log(guess)
        lo, hi = max(lg - 1.0, _LA_BOUNDS[0]), min(lg + 1.0, _LA_BOUNDS[1])
        for _ in range(20):  # widen until the maximum is inside
            r = minimize_scalar(nll, bounds=(lo, hi), method="bounded", options={"xatol": 1e-11})
            x = float(r.x)
            at_lo = x - lo < 1e-6 and lo > _LA_BOUNDS[0]
            at_hi = hi - x < 1e-6 and hi < _LA_BOUNDS[1]
            if not (at_lo or at_hi):
                return math.exp(x)
            lo = max(lo - 2.0, _LA_BOUNDS[0]) if at_lo else lo
            hi = min(hi + 2.0, _LA_BOUNDS[1]) if at_hi else hi
        return math.exp(x)


#: the likelihoods :func:`fit_frechet` offers (module docstring)
LIKELIHOODS = ("censored", "diverged", "truncated")


# ------------------------------------------------------------------------------ fit
@dataclass(frozen=True)
class FrechetFit:
    """Result of :func:`fit_frechet`. NaN values come with a ``reason``.

    ``a`` is dimensionless; ``s``, ``mode`` are in the unit of the input times.
    ``a_lo..a_hi`` and ``s_lo..s_hi`` are ``level`` confidence intervals by
    ``ci_method`` ("profile": profile likelihood; "wald": observed information on
    (log a, log s)). ``mode_lo..mode_hi`` is always the delta method on log(mode).
    ``cov_log`` is the inverse observed information of (log a, log s).
    ``ks`` is the Kolmogorov distance between the empirical CDF (all ``n`` runs, so it
    stops at ``1 - n_censored/n``) and the fitted CDF below the censoring time: a
    descriptive goodness of fit (no p-value: the parameters are estimated from the same
    data; for comparison, sampling noise alone gives ~0.5-1 / sqrt(n)). NaN when the
    censoring times differ between runs. With ``likelihood`` "diverged" / "truncated"
    ``ks`` compares the diverged runs' empirical CDF with the fitted law (truncated:
    conditioned on ``t < t_max``). ``n_censored`` always counts the runs that did not
    diverge (``likelihood`` says whether they entered the fit as censored).
    """

    a: float
    s: float
    a_lo: float
    a_hi: float
    s_lo: float
    s_hi: float
    mode: float
    mode_lo: float
    mode_hi: float
    n: int
    n_censored: int
    loglik: float
    ci_method: str
    level: float
    reason: str = ""
    cov_log: tuple[tuple[float, float], tuple[float, float]] = (
        (math.nan, math.nan),
        (math.nan, math.nan),
    )
    ks: float = math.nan
    likelihood: str = "censored"

    @property
    def ok(self) -> bool:
        return not self.reason

    @property
    def n_observed(self) -> int:
        return self.n - self.n_censored

    def as_dict(self) -> dict:
        keys = (
            "a",
            "a_lo",
            "a_hi",
            "s",
            "s_lo",
            "s_hi",
            "mode",
            "mode_lo",
            "mode_hi",
            "n",
            "n_censored",
            "loglik",
            "ks",
            "reason",
            "likelihood",
        )
        return {k: getattr(self, k) for k in keys}


def _nan_fit(n, n_cens, reason, ci_method, level, likelihood="censored") -> FrechetFit:
    nan = math.nan
    return FrechetFit(
        nan,
        nan,
        nan,
        nan,
        nan,
        nan,
        nan,
        nan,
        nan,
        int(n),
        int(n_cens),
        nan,
        ci_method,
        level,
        reason,
        likelihood=likelihood,
    )


def _split(t, censored, t_max):
    t = np.asarray(t, dtype=float).ravel()
    if censored is None:
        censored = ~np.isfinite(t)
        if np.any(np.isnan(t)):
            raise ValueError("waiting times contain NaN (use inf for censored runs)")
    else:
        censored = np.asarray(censored, dtype=bool).ravel()
        if censored.shape != t.shape:
            raise ValueError(f"censored mask shape {censored.shape} != times {t.shape}")
    obs = t[~censored]
    if not np.all(np.isfinite(obs)):
        raise ValueError("observed (uncensored) waiting times must be finite")
    if np.any(obs <= 0):
        raise ValueError("observed waiting times must be > 0")
    n_cens = int(censored.sum())
    if n_cens:
        if t_max is None:
            raise ValueError("censored runs need their censoring time t_max")
        tm = np.broadcast_to(np.asarray(t_max, dtype=float), t.shape)
        t_cens = tm[censored]
        if not np.all(np.isfinite(t_cens) & (t_cens > 0)):
            raise ValueError("censoring times t_max must be finite and > 0")
        if np.ndim(t_max) == 0 and obs.size and obs.max() > float(t_max) * (1 + 1e-9):
            raise ValueError(f"observed time {obs.max():g} exceeds t_max = {float(t_max):g}")
    else:
        t_cens = np.empty(0)
    t_obs_max = None
    if t_max is not None:
        t_obs_max = np.broadcast_to(np.asarray(t_max, dtype=float), t.shape)[~censored]
        t_obs_max = np.ascontiguousarray(t_obs_max, dtype=float)
    return obs, np.ascontiguousarray(t_cens, dtype=float), t_obs_max


def _start(obs: np.ndarray) -> tuple[float, float]:
    """Start from the log-moments: log T = log s + G/a, G standard Gumbel
    (mean gamma, sd pi/sqrt 6)."""
    lt = np.log(obs)
    sd = float(np.std(lt))
    a0 = math.pi / (math.sqrt(6.0) * sd) if sd > 0 else 10.0
    a0 = min(max(a0, 0.05), 500.0)
    return a0, float(np.mean(lt)) - _EULER_GAMMA / a0


def _grad_log(smp: _Sample, la: float, ls: float) -> np.ndarray:
    a = math.exp(la)
    ga, gs = smp.score(a, ls)
    return np.array([a * ga, gs])


def _newton(smp: _Sample, la: float, ls: float, *, max_iter: int = 100):
    """Damped Newton ascent in (log a, log s); returns (la, ls, converged)."""
    ll = smp.loglik(math.exp(la), ls)
    for _ in range(max_iter):
        g = _grad_log(smp, la, ls)
        H = _hessian_log(smp, la, ls)
        try:
            step = -np.linalg.solve(H, g)
        except np.linalg.LinAlgError:
            step = g
        if not (np.all(np.isfinite(step)) and float(step @ g) > 0):
            step = g / max(1.0, float(np.abs(g).max()))  # not ascent: gradient step
        t = 1.0
        for _ in range(60):
            la_n, ls_n = la + t * step[0], ls + t * step[1]
            if _LA_BOUNDS[0] <= la_n <= _LA_BOUNDS[1]:
                ll_n = smp.loglik(math.exp(la_n), ls_n)
                if ll_n >= ll - 1e-12 * abs(ll):
                    break
            t *= 0.5
        else:
            return la, ls, False
        converged = float(np.abs(t * step).max()) < 1e-10
        la, ls, ll = la_n, ls_n, ll_n
        if converged:
            return la, ls, True
    return la, ls, False


def _hessian_log(smp: _Sample, la: float, ls: float) -> np.ndarray:
    """Hessian of ll in (log a, log s), central differences of the analytic score."""

    def grad(v):
        a = math.exp(v[0])
        ga, gs = smp.score(a, v[1])
        return np.array([a * ga, gs])

    h = 1e-5
    H = np.empty((2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        H[:, j] = (grad(np.array([la, ls]) + e) - grad(np.array([la, ls]) - e)) / (2 * h)
    return 0.5 * (H + H.T)


def fit_frechet(
    t,
    *,
    t_max=None,
    censored=None,
    level: float = 0.95,
    ci: str = "profile",
    min_observed: int = 10,
    likelihood: str = "censored",
) -> FrechetFit:
    """Maximum-likelihood Fréchet fit with right censoring (or of the diverged runs only).

    Parameters
    ----------
    t : array_like, shape (n,)
        Waiting times (> 0). Non-finite entries (``inf``) are censored runs unless
        ``censored`` is given.
    t_max : float or array_like (n,), optional
        Censoring time (same unit as ``t``): a censored run is known only to exceed it.
        Required when any run is censored.
    censored : array_like of bool, shape (n,), optional
        Explicit censoring mask (for experiments with per-run observation windows).
    level : float
        Confidence level of the intervals (0.95).
    ci : {"profile", "wald"}
        Profile likelihood (default; respects the asymmetry at small n or heavy
        censoring) or Wald on (log a, log s) from the observed information (faster).
    min_observed : int
        Fewer uncensored runs than this -> NaN fit with a reason.
    likelihood : {"censored", "diverged", "truncated"}
        How the runs that did not diverge enter (module docstring): as right-censored
        (default); not at all, the diverged runs being a complete sample ("diverged");
        not at all, the diverged runs following the law conditioned on ``t < t_max``
        ("truncated"; ``t_max`` per run or common; an infinite one truncates nothing).

    Returns
    -------
    FrechetFit
        NaN fields and a non-empty ``reason`` when the fit is not possible
        (all runs censored, too few observed, identical times, no convergence).
    """
    from valvectl.numerics import norm_ppf

    if ci not in ("profile", "wald"):
        raise ValueError(f"ci must be 'profile' or 'wald', not {ci!r}")
    if not 0 < level < 1:
        raise ValueError("level must be in (0, 1)")
    if likelihood not in LIKELIHOODS:
        raise ValueError(f"likelihood must be one of {', '.join(LIKELIHOODS)}, not {likelihood!r}")
    lik = likelihood
    obs, t_cens, t_obs_max = _split(t, censored, t_max)
    n_cens = t_cens.size
    n = obs.size + n_cens
    if n == 0:
        return _nan_fit(0, 0, "no runs", ci, level, lik)
    if obs.size == 0:
        return _nan_fit(n, n_cens, "all runs censored (none diverged before t_max)", ci, level, lik)
    if obs.size < max(int(min_observed), 2):
        return _nan_fit(
            n,
            n_cens,
            f"only {obs.size} uncensored runs (< min_observed = {max(int(min_observed), 2)})",
            ci,
            level,
            lik,
        )
    if float(np.ptp(np.log(obs))) < 1e-12:
        return _nan_fit(n, n_cens, "all uncensored times are identical", ci, level, lik)

    t_trunc = None
    if lik == "censored":
        smp = _Sample(obs, t_cens)
    elif lik == "diverged":
        smp = _Sample(obs, np.empty(0))
    else:
        if t_obs_max is not None:
            if np.any(t_obs_max <= 0) or np.any(np.isnan(t_obs_max)):
                raise ValueError("truncation times t_max must be > 0")
            t_trunc = t_obs_max[np.isfinite(t_obs_max)]  # an infinite one truncates nothing
            if t_trunc.size == 0:
                t_trunc = None
        smp = _Sample(obs, np.empty(0), t_trunc)
    a0, ls0 = _start(obs)
    ls0 = smp.argmax_ls(a0, ls0)  # good scale for the start shape (cheap, 1-D)

    la, ls, ok = _newton(smp, math.log(a0), ls0)
    if not ok:  # fallback: quasi-Newton, then exact coordinate-wise polish
        from scipy.optimize import minimize

        def nll(v):
            a = math.exp(v[0])
            ll = smp.loglik(a, v[1])
            ga, gs = smp.score(a, v[1])
            if not math.isfinite(ll):
                return 1e300, np.zeros(2)
            return -ll / n, -np.array([a * ga, gs]) / n

        res = minimize(
            nll,
            np.array([math.log(a0), ls0]),
            jac=True,
            method="L-BFGS-B",
            bounds=[_LA_BOUNDS, (None, None)],
            options={"ftol": 1e-15, "gtol": 1e-10, "maxiter": 500},
        )
        la, ls = float(res.x[0]), float(res.x[1])
        # each 1-D conditional problem is concave: exact maximisation by bracketing
        for _ in range(200):
            a_new = smp.argmax_a(ls, math.exp(la))
            ls_new = smp.argmax_ls(a_new, ls)
            done = abs(math.log(a_new) - la) < 1e-10 and abs(ls_new - ls) < 1e-10
            la, ls = math.log(a_new), ls_new
            if done:
                break
    a = math.exp(la)
    if not (_LA_BOUNDS[0] + 1e-6 < la < _LA_BOUNDS[1] - 1e-6):
        return _nan_fit(n, n_cens, f"shape a ran to its bound ({a:.3g})", ci, level, lik)
    ll_hat = smp.loglik(a, ls)
    ga, gs = smp.score(a, ls)
    if not (math.isfinite(ll_hat) and abs(a * ga) + abs(gs) < 1e-5 * n):
        return _nan_fit(n, n_cens, "maximum-likelihood fit did not converge", ci, level, lik)

    H = _hessian_log(smp, la, ls)
    try:
        cov = np.linalg.inv(-H)
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.nan)
    if not (np.all(np.isfinite(cov)) and cov[0, 0] > 0 and cov[1, 1] > 0):
        return _nan_fit(n, n_cens, "singular observed information", ci, level, lik)
    z = norm_ppf(0.5 + level / 2)
    se_la, se_ls = math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1])

    if ci == "wald":
        a_lo, a_hi = math.exp(la - z * se_la), math.exp(la + z * se_la)
        s_lo, s_hi = math.exp(ls - z * se_ls), math.exp(ls + z * se_ls)
    else:
        thr = ll_hat - 0.5 * z * z  # chi2.ppf(level, 1) = norm.ppf((1 + level)/2)^2

        def prof_la(v):
            return smp.loglik(math.exp(v), smp.argmax_ls(math.exp(v), ls)) - thr

        def prof_ls(v):
            return smp.loglik(smp.argmax_a(v, a), v) - thr

        la_lo, la_hi = _profile_bounds(prof_la, la, se_la, _LA_BOUNDS)
        ls_lo, ls_hi = _profile_bounds(prof_ls, ls, se_ls, (ls - 50.0, ls + 50.0))
        a_lo, a_hi = math.exp(la_lo), math.exp(la_hi)
        s_lo, s_hi = math.exp(ls_lo), math.exp(ls_hi)

    # mode: log m = ls + g(a), g(a) = (log a - log(1+a))/a; delta method in (la, ls)
    lm = ls + (la - math.log1p(a)) / a
    dg_da = (1.0 / (1.0 + a) - (la - math.log1p(a))) / a**2
    J = np.array([a * dg_da, 1.0])
    se_lm = math.sqrt(max(float(J @ cov @ J), 0.0))
    ks = math.nan
    if lik == "censored" and (n_cens == 0 or np.ptp(t_cens) == 0):
        srt = np.sort(obs)
        F = np.exp(-np.exp(-a * (np.log(srt) - ls)))
        i = np.arange(1, srt.size + 1)
        ks = float(max(np.max(i / n - F), np.max(F - (i - 1) / n)))
    elif lik != "censored" and (
        t_trunc is None or (np.ptp(t_trunc) == 0 and t_trunc.size == obs.size)
    ):
        # the diverged runs against the fitted law (truncated: conditioned on t < T)
        srt = np.sort(obs)
        F = np.exp(-np.exp(-a * (np.log(srt) - ls)))
        if t_trunc is not None:
            F = F / math.exp(-math.exp(-a * (math.log(float(t_trunc[0])) - ls)))
        i = np.arange(1, srt.size + 1)
        m = srt.size
        ks = float(max(np.max(i / m - F), np.max(F - (i - 1) / m)))
    return FrechetFit(
        a=a,
        s=math.exp(ls),
        a_lo=a_lo,
        a_hi=a_hi,
        s_lo=s_lo,
        s_hi=s_hi,
        mode=math.exp(lm),
        mode_lo=math.exp(lm - z * se_lm),
        mode_hi=math.exp(lm + z * se_lm),
        n=int(n),
        n_censored=int(n_cens),
        loglik=ll_hat,
        ci_method=ci,
        level=level,
        cov_log=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
        ks=ks,
        likelihood=lik,
    )


def _profile_bounds(f, x_hat, se, bounds) -> tuple[float, float]:
    """Roots of f (profile log-lik minus threshold, > 0 at x_hat) on either side.

    Steps out in multiples of the Wald standard error; an interval that does not close
    within ``bounds`` is reported open (the bound itself).
    """
    from valvectl.numerics import brentq

    out = []
    for sign in (-1.0, 1.0):
        step = max(se, 1e-6)
        inner, outer = x_hat, x_hat + sign * 2.0 * step
        lim = bounds[0] if sign < 0 else bounds[1]
        root = lim
        for _ in range(40):
            outer = min(outer, lim) if sign > 0 else max(outer, lim)
            val = f(outer)
            if val < 0:
                root = brentq(f, min(inner, outer), max(inner, outer), xtol=1e-10)
                break
            if outer == lim:
                break
            inner, outer = outer, outer + sign * 2.0 * step
            step *= 2.0
        out.append(root)
    return out[0], out[1]


# ----------------------------------------------------------------- across U0: a*, p
@dataclass(frozen=True)
class PowerLawFit:
    """``a(d) = a_star + K d^p`` fitted by weighted nonlinear least squares.

    Intervals ``*_lo``/``*_hi`` are ``level`` Wald intervals from the covariance, which
    is scaled up by the reduced chi-square when that exceeds 1 (the scatter then exceeds
    the per-point errors). ``a_star_p15`` is ``a*`` with ``p`` fixed to 3/2 (paper).
    """

    a_star: float
    a_star_lo: float
    a_star_hi: float
    K: float
    K_lo: float
    K_hi: float
    p: float
    p_lo: float
    p_hi: float
    chi2_red: float
    n_points: int
    a_star_p15: float
    a_star_p15_lo: float
    a_star_p15_hi: float
    K_p15: float
    reason: str = ""
    d_min: float = math.nan  # range of the distances actually used
    d_max: float = math.nan

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def _wls_linear(x, y, w):
    """Weighted LS of y = c0 + c1 x -> (coef, cov with absolute weights, chi2)."""
    A = np.column_stack([np.ones_like(x), x])
    Aw = A * np.sqrt(w)[:, None]
    yw = y * np.sqrt(w)
    coef, *_ = np.linalg.lstsq(Aw, yw, rcond=None)
    cov = np.linalg.pinv(Aw.T @ Aw)
    chi2 = float(np.sum(w * (y - A @ coef) ** 2))
    return coef, cov, chi2


def _powerlaw_lsq(d, a, sig, grid, chis, *, bounds):
    """Weighted least squares of ``a = a* + K d^p`` by variable projection: for fixed
    ``p`` the problem is linear in ``(a*, K)`` (:func:`_wls_linear`), so the fit is the
    minimum of ``chi2(p)`` over ``p`` in ``bounds``, searched (golden section, to 1e-10)
    between the neighbours of the best ``p`` of ``grid``; ``pcov`` is the inverse of
    ``J^T J`` of the weighted residuals there (absolute sigma; a pseudo-inverse by SVD as
    ``scipy.optimize.curve_fit`` computes it). Same minimum as curve_fit started at the
    grid's best ``p``, without SciPy's import (tests/test_fit_frechet.py)."""
    w = 1.0 / sig**2
    i = int(np.argmin(chis))
    if not np.isfinite(chis[i]):
        raise ValueError("chi-square is not finite on the p grid")
    lo = grid[i - 1] if i > 0 else bounds[0]
    hi = grid[i + 1] if i + 1 < grid.size else bounds[1]

    def chi2(p):
        return _wls_linear(d**p, a, w)[2]

    g = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = chi2(x1), chi2(x2)
    for _ in range(200):
        if hi - lo < 1e-10 * max(1.0, abs(lo)):
            break
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = chi2(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = chi2(x2)
    cands = [(chi2(x), x) for x in (lo, 0.5 * (lo + hi), hi)] + [(chis[i], grid[i])]
    p = min(cands)[1]
    coef = _wls_linear(d**p, a, w)[0]
    dp = d**p
    J = np.column_stack([np.ones_like(d), dp, coef[1] * dp * np.log(d)]) / sig[:, None]
    _, s, vt = np.linalg.svd(J, full_matrices=False)
    keep = s > np.finfo(float).eps * max(J.shape) * s[0]
    s, vt = s[keep], vt[: keep.sum()]
    pcov = (vt.T / s**2) @ vt
    if keep.sum() < 3:
        pcov = np.full((3, 3), np.inf)
    return np.array([coef[0], coef[1], p]), pcov


def fit_plateau_powerlaw(
    distance, a, sigma, *, level: float = 0.95, d_range: tuple[float, float] | None = None
) -> PowerLawFit:
    """Fit ``a = a* + K d^p`` to per-U0 shapes.

    Parameters
    ----------
    distance : array_like (m,)
        ``d = (U0 - U0*)/U0*`` (dimensionless); only ``d > 0`` points are used.
    a : array_like (m,)
        Fitted Fréchet shapes.
    sigma : array_like (m,)
        Their standard errors (e.g. interval width / (2 * 1.96)); weights are 1/sigma^2.
    d_range : (d_min, d_max), optional
        Use only ``d_min <= d <= d_max`` (besides ``d > 0``).
    """
    from valvectl.numerics import norm_ppf

    d = np.asarray(distance, float)
    a = np.asarray(a, float)
    sig = np.asarray(sigma, float)
    keep = np.isfinite(d) & np.isfinite(a) & np.isfinite(sig) & (sig > 0) & (d > 0)
    if d_range is not None:
        keep &= (d >= d_range[0]) & (d <= d_range[1])
    d, a, sig = d[keep], a[keep], sig[keep]
    m = d.size
    nan = math.nan
    if m < 4:
        return PowerLawFit(
            *([nan] * 9),
            nan,
            m,
            nan,
            nan,
            nan,
            nan,
            reason=f"need >= 4 U0 above U0* with a finite fit, have {m}",
        )
    w = 1.0 / sig**2
    z = norm_ppf(0.5 + level / 2)

    # p fixed to 3/2: linear in (a*, K)
    c15, cov15, chi15 = _wls_linear(d**1.5, a, w)
    s15 = max(1.0, chi15 / max(m - 2, 1))
    se15 = math.sqrt(cov15[0, 0] * s15)

    # start: best p on a grid (linear in a*, K for each p)
    grid = np.linspace(0.2, 5.0, 97)
    chis = [_wls_linear(d**p, a, w)[2] for p in grid]

    def model(x, a_star, K, p):
        return a_star + K * x**p

    try:
        popt, pcov = _powerlaw_lsq(d, a, sig, grid, np.asarray(chis), bounds=(0.01, 20.0))
    except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
        return PowerLawFit(
            *([nan] * 9),
            nan,
            m,
            float(c15[0]),
            float(c15[0] - z * se15),
            float(c15[0] + z * se15),
            float(c15[1]),
            reason=f"power-law fit failed: {exc}",
            d_min=float(d.min()),
            d_max=float(d.max()),
        )
    chi2 = float(np.sum(((a - model(d, *popt)) / sig) ** 2))
    dof = m - 3
    chi2_red = chi2 / dof if dof > 0 else nan
    scale = max(1.0, chi2_red) if dof > 0 else 1.0
    se = np.sqrt(np.clip(np.diag(pcov), 0, np.inf) * scale)
    reason = "" if np.all(np.isfinite(se)) else "covariance not finite (degenerate fit)"
    return PowerLawFit(
        a_star=float(popt[0]),
        a_star_lo=float(popt[0] - z * se[0]),
        a_star_hi=float(popt[0] + z * se[0]),
        K=float(popt[1]),
        K_lo=float(popt[1] - z * se[1]),
        K_hi=float(popt[1] + z * se[1]),
        p=float(popt[2]),
        p_lo=float(popt[2] - z * se[2]),
        p_hi=float(popt[2] + z * se[2]),
        chi2_red=chi2_red,
        n_points=m,
        a_star_p15=float(c15[0]),
        a_star_p15_lo=float(c15[0] - z * se15),
        a_star_p15_hi=float(c15[0] + z * se15),
        K_p15=float(c15[1]),
        reason=reason,
        d_min=float(d.min()),
        d_max=float(d.max()),
    )


# --------------------------------------------------- the mode against t_laminar
@dataclass(frozen=True)
class LogShiftFit:
    """``mode - t_laminar = c0 + c1 ln d`` by weighted linear least squares.

    The SI says the mode "shifts logarithmically" with respect to ``t_laminar``; ``c1``
    is the shift per e-fold of the distance (time unit of the input). Intervals as for
    :class:`PowerLawFit` (Wald, scaled up by ``chi2_red`` when it exceeds 1).
    """

    c0: float
    c0_lo: float
    c0_hi: float
    c1: float
    c1_lo: float
    c1_hi: float
    chi2_red: float
    n_points: int
    reason: str = ""

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def fit_mode_shift_log(
    distance, shift, sigma, *, level: float = 0.95, d_range: tuple[float, float] | None = None
) -> LogShiftFit:
    """Fit ``shift = c0 + c1 ln d`` on ``d > 0`` (optionally within ``d_range``).

    ``sigma`` are the standard errors of the shifts (those of the modes: ``t_laminar`` is
    deterministic).
    """
    from valvectl.numerics import norm_ppf

    d = np.asarray(distance, float)
    y = np.asarray(shift, float)
    sig = np.asarray(sigma, float)
    keep = np.isfinite(d) & np.isfinite(y) & np.isfinite(sig) & (sig > 0) & (d > 0)
    if d_range is not None:
        keep &= (d >= d_range[0]) & (d <= d_range[1])
    m = int(keep.sum())
    if m < 3:
        nan = math.nan
        return LogShiftFit(
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            m,
            reason=f"need >= 3 U0 above U0* with a mode and t_laminar, have {m}",
        )
    w = 1.0 / sig[keep] ** 2
    coef, cov, chi2 = _wls_linear(np.log(d[keep]), y[keep], w)
    chi2_red = chi2 / (m - 2)
    se = np.sqrt(np.diag(cov) * max(1.0, chi2_red))
    z = norm_ppf(0.5 + level / 2)
    return LogShiftFit(
        float(coef[0]),
        float(coef[0] - z * se[0]),
        float(coef[0] + z * se[0]),
        float(coef[1]),
        float(coef[1] - z * se[1]),
        float(coef[1] + z * se[1]),
        float(chi2_red),
        m,
    )


# ------------------------------------------------------------------ whole ensemble
@dataclass
class WaitFitResult:
    """Per-U0 fits plus the across-U0 power law (see :func:`fit_waiting_times`)."""

    U0: np.ndarray
    U0_star: float
    distance: np.ndarray
    fits: list[FrechetFit]
    t_laminar: np.ndarray
    powerlaw: PowerLawFit
    level: float
    ci_method: str
    mode_log: LogShiftFit | None = None
    extras: dict = field(default_factory=dict)
    likelihood: str = "censored"

    def column(self, name: str) -> np.ndarray:
        return np.array([getattr(f, name) for f in self.fits], dtype=float)

    @property
    def mode_shift(self) -> np.ndarray:
        """mode - t_laminar (the SI figure's panel d), time unit of the input."""
        return self.column("mode") - self.t_laminar


def fit_waiting_times(
    U0,
    t_wait,
    *,
    t_max,
    U0_star: float,
    t_laminar=None,
    level: float = 0.95,
    ci: str = "profile",
    min_observed: int = 10,
    d_range: tuple[float, float] | None = None,
    progress=None,
    likelihood: str = "censored",
) -> WaitFitResult:
    """Fréchet fit per U0 and the plateau power law across U0.

    Parameters
    ----------
    U0 : array_like (nU,)
        Mean flow velocities (dimensionless).
    t_wait : array_like (nU, n_runs)
        Waiting times (``inf`` = censored at ``t_max``), tau units (or any time unit).
    t_max : float or array_like broadcastable to ``t_wait``
        Censoring time(s).
    U0_star : float
        Deterministic threshold; ``distance = (U0 - U0_star)/U0_star``.
    t_laminar : array_like (nU,), optional
        Noise-free waiting times (``inf`` if none); NaN when unknown.
    d_range : (d_min, d_max), optional
        Distance range used for the power law (all U0 are still fitted).
    progress : callable(int), optional
        Called with 1 after each U0 (for a progress bar).
    likelihood : {"censored", "diverged", "truncated"}
        How runs that did not diverge enter each fit (:func:`fit_frechet`).
    """
    U0 = np.asarray(U0, dtype=float).ravel()
    tw = np.asarray(t_wait, dtype=float)
    if tw.ndim != 2 or tw.shape[0] != U0.size:
        raise ValueError(f"t_wait must have shape (nU={U0.size}, n_runs), got {tw.shape}")
    tm = np.broadcast_to(np.asarray(t_max, dtype=float), tw.shape)
    fits = []
    for i in range(U0.size):
        fits.append(
            fit_frechet(
                tw[i],
                t_max=tm[i],
                level=level,
                ci=ci,
                min_observed=min_observed,
                likelihood=likelihood,
            )
        )
        if progress is not None:
            progress(1)
    dist = (U0 - U0_star) / U0_star
    a = np.array([f.a for f in fits])
    from valvectl.numerics import norm_ppf

    z = norm_ppf(0.5 + level / 2)
    sig = np.array([(f.a_hi - f.a_lo) / (2 * z) for f in fits])
    pl = fit_plateau_powerlaw(dist, a, sig, level=level, d_range=d_range)
    tl = (
        np.full(U0.size, np.nan)
        if t_laminar is None
        else np.asarray(t_laminar, dtype=float).ravel()
    )
    if tl.size != U0.size:
        raise ValueError(f"t_laminar has {tl.size} values for {U0.size} U0")
    mode = np.array([f.mode for f in fits])
    sig_m = np.array([(f.mode_hi - f.mode_lo) / (2 * z) for f in fits])
    with np.errstate(invalid="ignore"):
        shift = mode - tl  # inf t_laminar -> -inf, dropped by the fit
    ml = fit_mode_shift_log(dist, shift, sig_m, level=level, d_range=d_range)
    return WaitFitResult(
        U0=U0,
        U0_star=float(U0_star),
        distance=dist,
        fits=fits,
        t_laminar=tl,
        powerlaw=pl,
        level=level,
        ci_method=ci,
        mode_log=ml,
        likelihood=likelihood,
    )
