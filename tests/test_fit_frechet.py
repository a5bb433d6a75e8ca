"""Censored Fréchet fits (valvectl.fit.frechet): recovery, coverage, censoring bias,
edge cases, and the a* / p power law across U0."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.stats import invweibull

from valvectl.fit.frechet import (
    fit_frechet,
    fit_plateau_powerlaw,
    fit_waiting_times,
    frechet_logpdf,
    frechet_logsf,
    frechet_mode,
    frechet_pdf,
)

A, S = 5.6, 10.0  # the paper's plateau shape; an arbitrary scale (tau)


def _t_cut(frac_censored, a=A, s=S):
    """t_max such that a fraction ``frac_censored`` of the law lies beyond it."""
    return s * (-math.log(1.0 - frac_censored)) ** (-1.0 / a)


def _sample(n, rng, frac_censored=0.2, a=A, s=S):
    t = invweibull(c=a, scale=s).rvs(size=n, random_state=rng)
    t_max = _t_cut(frac_censored, a, s)
    return np.where(t > t_max, np.inf, t), t_max


# Asymptotic sds for *uncensored* samples (Weibull/Fréchet Fisher information):
# sd(a_hat) = sqrt(6)/pi * a / sqrt(n), sd(log s_hat) = sqrt(1 + 6(1-gamma)^2/pi^2)/(a sqrt n).
def _sd_a(n, a=A):
    return math.sqrt(6.0) / math.pi * a / math.sqrt(n)


def _sd_logs(n, a=A):
    return math.sqrt(1 + 6 * (1 - 0.5772156649) ** 2 / math.pi**2) / (a * math.sqrt(n))


# ------------------------------------------------------------------------- the law
def test_density_matches_scipy_invweibull():
    # from t = 3 up: below, scipy's logpdf underflows to -inf (ours stays finite)
    t = np.geomspace(3.0, 100, 200)
    # identical formula up to rounding: 1e-12 is ~1e3 ulps of log-densities of size ~10
    np.testing.assert_allclose(
        frechet_logpdf(t, 3.2, 7.0), invweibull(c=3.2, scale=7.0).logpdf(t), rtol=1e-12, atol=1e-12
    )
    assert np.all(np.isfinite(frechet_logpdf(np.geomspace(0.5, 3, 20), 3.2, 7.0)))
    np.testing.assert_allclose(
        frechet_logsf(t, 3.2, 7.0), invweibull(c=3.2, scale=7.0).logsf(t), rtol=1e-10, atol=1e-13
    )


def test_density_integrates_to_one_but_papers_printed_formula_does_not():
    # ours: quad accuracy ~1e-8 on this smooth integrand
    total, _ = integrate.quad(lambda t: frechet_pdf(t, A, S), 0, np.inf, limit=200)
    assert total == pytest.approx(1.0, abs=1e-7)

    # SI eq. (frechet) as printed: exp(+(t/s)^-a). Its integral diverges at t -> 0;
    # on [s/2, inf) alone it already exceeds 1 by orders of magnitude.
    def printed(t):
        return A / S * (t / S) ** (-1 - A) * np.exp((t / S) ** (-A))

    part, _ = integrate.quad(printed, S / 2, np.inf, limit=200)
    assert part > 100.0


def test_mode_is_argmax_of_density():
    t = np.linspace(5, 15, 200001)
    t_num = t[np.argmax(frechet_pdf(t, A, S))]
    assert frechet_mode(A, S) == pytest.approx(t_num, abs=1e-4)  # grid spacing 5e-5


# ---------------------------------------------------------------------- recovery
def test_uncensored_fit_is_the_mle_scipy_finds():
    rng = np.random.default_rng(3)
    t = invweibull(c=3.0, scale=2.0).rvs(size=1000, random_state=rng)
    fit = fit_frechet(t)
    c, _, sc = invweibull.fit(t, floc=0)
    ll_scipy = invweibull(c=c, scale=sc).logpdf(t).sum()
    # ours is at least as high as scipy's optimum (tiny slack for rounding)
    assert fit.loglik >= ll_scipy - 1e-8
    assert fit.loglik == pytest.approx(invweibull(c=fit.a, scale=fit.s).logpdf(t).sum(), abs=1e-8)
    assert fit.a == pytest.approx(c, rel=1e-3) and fit.s == pytest.approx(sc, rel=1e-4)
    assert fit.n_censored == 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_censored_fit_recovers_known_parameters(seed):
    n = 4000
    t, t_max = _sample(n, np.random.default_rng(seed), 0.2)
    n_cens = int(np.sum(~np.isfinite(t)))
    assert 0.17 * n < n_cens < 0.23 * n  # the cut really censors ~20%
    fit = fit_frechet(t, t_max=t_max)
    assert fit.ok and fit.n == n and fit.n_censored == n_cens
    # 4 sd of the uncensored asymptotic law, x1.5 for the information lost to 20%
    # censoring (the fit's own se is ~1.1x the uncensored one): fails w.p. < 1e-4.
    assert abs(fit.a - A) < 4 * 1.5 * _sd_a(n)
    assert abs(math.log(fit.s / S)) < 4 * 1.5 * _sd_logs(n)
    assert fit.a_lo < fit.a < fit.a_hi and fit.s_lo < fit.s < fit.s_hi
    assert fit.mode_lo < fit.mode < fit.mode_hi


def test_ignoring_censoring_is_biased():
    n = 4000
    t, t_max = _sample(n, np.random.default_rng(10), 0.2)
    good = fit_frechet(t, t_max=t_max)
    dropped = fit_frechet(t[np.isfinite(t)])  # censored runs thrown away
    at_tmax = fit_frechet(np.where(np.isfinite(t), t, t_max))  # set to t_max as if seen
    tol = 4 * 1.5 * _sd_a(n)  # as in the recovery test (~0.25)
    assert abs(good.a - A) < tol
    # dropping the slow tail makes the law look narrower: a far too large, s too small
    assert dropped.a - A > 3 * tol and dropped.s < good.s_lo
    assert abs(at_tmax.a - A) > 2 * tol


@pytest.mark.parametrize("ci", ["profile", "wald"])
def test_interval_coverage(ci):
    # 50 samples of n = 300, 20% censored. With true 95% coverage the number of hits is
    # Binomial(50, 0.95): mean 47.5, P(<= 42) = 0.2%. Also the intervals must not be
    # trivially wide: mean width within 25% of 2*1.96*(asymptotic sd)*1.1 (censoring).
    rng = np.random.default_rng(123)
    n, reps = 300, 50
    hit_a = hit_s = 0
    widths = []
    for _ in range(reps):
        t, t_max = _sample(n, rng, 0.2)
        f = fit_frechet(t, t_max=t_max, ci=ci)
        hit_a += f.a_lo <= A <= f.a_hi
        hit_s += f.s_lo <= S <= f.s_hi
        widths.append(f.a_hi - f.a_lo)
    assert hit_a >= 43 and hit_s >= 43
    expect = 2 * 1.96 * _sd_a(n) * 1.1
    assert np.mean(widths) == pytest.approx(expect, rel=0.25)


def test_profile_and_wald_agree_for_large_samples():
    t, t_max = _sample(5000, np.random.default_rng(5), 0.2)
    p = fit_frechet(t, t_max=t_max, ci="profile")
    w = fit_frechet(t, t_max=t_max, ci="wald")
    assert p.a == w.a and p.s == w.s
    # asymptotically equal; at n = 5000 the profile asymmetry is ~1/sqrt(n) of the width
    width = p.a_hi - p.a_lo
    assert abs(p.a_lo - w.a_lo) < 0.05 * width and abs(p.a_hi - w.a_hi) < 0.05 * width
    width = p.s_hi - p.s_lo
    assert abs(p.s_lo - w.s_lo) < 0.05 * width and abs(p.s_hi - w.s_hi) < 0.05 * width


def test_per_run_censoring_times_and_explicit_mask():
    # experiments: each run has its own observation window
    rng = np.random.default_rng(8)
    n = 3000
    t = invweibull(c=A, scale=S).rvs(size=n, random_state=rng)
    window = rng.uniform(9.0, 14.0, size=n)
    cens = t > window
    obs_or_window = np.where(cens, window, t)
    fit = fit_frechet(obs_or_window, t_max=window, censored=cens)
    assert fit.n_censored == int(cens.sum()) > 0.1 * n
    assert abs(fit.a - A) < 4 * 1.5 * _sd_a(n)  # as in the recovery test


# --------------------------------------------------------------------- edge cases
def test_all_censored_gives_nan_with_reason():
    f = fit_frechet(np.full(50, np.inf), t_max=3.0)
    assert math.isnan(f.a) and math.isnan(f.s) and "all runs censored" in f.reason
    assert f.n == 50 and f.n_censored == 50 and not f.ok


def test_too_few_observed_and_degenerate_samples():
    t = np.r_[np.full(95, np.inf), np.linspace(1, 2, 5)]
    f = fit_frechet(t, t_max=3.0, min_observed=10)
    assert math.isnan(f.a) and "only 5 uncensored" in f.reason
    f = fit_frechet(np.full(20, 2.5))
    assert math.isnan(f.a) and "identical" in f.reason


def test_none_censored_needs_no_t_max():
    t = invweibull(c=A, scale=S).rvs(size=500, random_state=np.random.default_rng(1))
    assert fit_frechet(t).ok


@pytest.mark.parametrize(
    "bad, msg",
    [
        (np.array([1.0, np.nan, 2.0]), "NaN"),
        (np.array([1.0, -1.0, 2.0]), "> 0"),
    ],
)
def test_invalid_times_raise(bad, msg):
    with pytest.raises(ValueError, match=msg):
        fit_frechet(bad)


def test_censored_without_t_max_raises():
    with pytest.raises(ValueError, match="t_max"):
        fit_frechet(np.array([1.0, 2.0, np.inf]))


# ----------------------------------------------------------------- the power law
def _synthetic_a(d, a_star=5.6, K=20.0, p=1.5):
    return a_star + K * d**p


def test_powerlaw_exact_data_recovered_exactly():
    d = np.geomspace(0.01, 0.5, 10)
    pl = fit_plateau_powerlaw(d, _synthetic_a(d), np.full(d.size, 0.1))
    # noise-free data: only the optimiser's tolerance remains
    assert pl.a_star == pytest.approx(5.6, abs=1e-6)
    assert pl.p == pytest.approx(1.5, abs=1e-6) and pl.K == pytest.approx(20.0, rel=1e-6)
    assert pl.a_star_p15 == pytest.approx(5.6, abs=1e-9)


def test_powerlaw_noisy_data_recovers_a_star_and_p_within_errors():
    rng = np.random.default_rng(4)
    d = np.geomspace(0.01, 0.5, 12)
    sig = 0.05 + 0.02 * _synthetic_a(d)  # larger a -> larger error, as in the fits
    hits = 0
    for _ in range(20):
        a = _synthetic_a(d) + sig * rng.standard_normal(d.size)
        pl = fit_plateau_powerlaw(d, a, sig)
        assert not pl.reason
        se_a = (pl.a_star_hi - pl.a_star_lo) / (2 * 1.96)
        se_p = (pl.p_hi - pl.p_lo) / (2 * 1.96)
        assert abs(pl.a_star - 5.6) < 4.5 * se_a and abs(pl.p - 1.5) < 4.5 * se_p
        hits += (pl.a_star_lo <= 5.6 <= pl.a_star_hi) and (pl.p_lo <= 1.5 <= pl.p_hi)
    # joint coverage of two 95% intervals >= ~90%: 20 trials, expect ~18; >= 14 has
    # probability > 99% under a correct method
    assert hits >= 14


def test_powerlaw_needs_four_points_above_threshold():
    pl = fit_plateau_powerlaw([-0.1, 0.0, 0.1, 0.2, 0.3], [6, 6, 6, 7, 8], [0.1] * 5)
    assert math.isnan(pl.a_star) and "need >= 4" in pl.reason


def test_fit_waiting_times_ensemble_recovers_the_law():
    rng = np.random.default_rng(11)
    u_star = 0.3
    d = np.array([0.02, 0.05, 0.1, 0.2, 0.3, 0.5])
    a_true = _synthetic_a(d)
    s_true = 30.0 / (1 + 5 * d)
    t_max = 40 * math.pi
    tw = np.array(
        [
            invweibull(c=a, scale=s).rvs(size=3000, random_state=rng)
            for a, s in zip(a_true, s_true, strict=True)
        ]
    )
    tw[tw > 0.98 * s_true[:, None] * 1.1] = np.inf  # censor the top ~15-25% per row
    tw[tw > t_max] = np.inf
    t_cut = np.minimum(0.98 * s_true * 1.1, t_max)[:, None]
    res = fit_waiting_times(
        u_star * (1 + d), tw, t_max=t_cut, U0_star=u_star, t_laminar=s_true * 0.9, ci="wald"
    )
    assert np.all(res.column("n_censored") > 0)
    np.testing.assert_allclose(res.distance, d, rtol=1e-12)
    se = (res.column("a_hi") - res.column("a_lo")) / (2 * 1.96)
    assert np.all(np.abs(res.column("a") - a_true) < 4 * se)
    pl = res.powerlaw
    assert pl.a_star_lo - 0.1 < 5.6 < pl.a_star_hi + 0.1
    assert pl.p_lo - 0.1 < 1.5 < pl.p_hi + 0.1
    np.testing.assert_allclose(res.mode_shift, res.column("mode") - s_true * 0.9)


def test_ks_distance_small_for_frechet_data_large_for_shifted_data():
    rng = np.random.default_rng(21)
    n = 4000
    t, t_max = _sample(n, rng, 0.2)
    good = fit_frechet(t, t_max=t_max, ci="wald")
    # KS with known parameters: P(sqrt(n) D > 1.63) = 1%; estimating them only lowers D
    assert good.ks < 1.63 / math.sqrt(n)
    # a law with a dead time (t = 5 + Fréchet), as simulated waiting times near U0* are
    shifted = 5.0 + invweibull(c=1.5, scale=5.0).rvs(size=n, random_state=rng)
    bad = fit_frechet(shifted, ci="wald")
    assert bad.ks > 3 / math.sqrt(n)  # measured 4/sqrt(n); Fréchet data stay below 1.6


def test_mode_shift_log_law_recovered():
    from valvectl.fit.frechet import fit_mode_shift_log

    d = np.geomspace(0.001, 0.1, 8)
    rng = np.random.default_rng(2)
    sig = np.full(d.size, 0.05)
    shift = -2.0 + 1.5 * np.log(d) + sig * rng.standard_normal(d.size)
    fit = fit_mode_shift_log(np.r_[d, -0.01], np.r_[shift, 0.0], np.r_[sig, 0.05])
    assert fit.n_points == d.size  # d <= 0 dropped
    # 4.5 standard errors (interval half-width / 1.96): a false failure has p < 1e-5
    assert abs(fit.c1 - 1.5) < 4.5 * (fit.c1_hi - fit.c1_lo) / 3.92
    assert abs(fit.c0 + 2.0) < 4.5 * (fit.c0_hi - fit.c0_lo) / 3.92
    assert "need >= 3" in fit_mode_shift_log(d[:2], shift[:2], sig[:2]).reason


def test_random_small_heavily_censored_samples_never_crash():
    # shapes 0.4..20, scales 0.05..150, n 2..300, censoring 0..99.9%: every fit either
    # succeeds with ordered intervals or returns NaN with a reason (no exception, and no
    # warning: pytest turns warnings into errors)
    rng = np.random.default_rng(99)
    for _ in range(30):
        a, s = math.exp(rng.uniform(-1, 3)), math.exp(rng.uniform(-3, 5))
        n, frac = int(rng.integers(2, 300)), rng.uniform(0, 0.999)
        t, t_max = _sample(n, rng, frac, a, s)
        for ci in ("profile", "wald"):
            f = fit_frechet(t, t_max=t_max, ci=ci, min_observed=2)
            if f.reason:
                assert math.isnan(f.a)
            else:
                assert f.a_lo <= f.a <= f.a_hi and f.s_lo <= f.s <= f.s_hi


@pytest.mark.parametrize("seed", range(5))
def test_plateau_powerlaw_matches_scipy_curve_fit(seed):
    """The variable-projection fit (no SciPy) against curve_fit from the grid's best p
    (what the fit used before): the same minimum and covariance."""
    from scipy.optimize import curve_fit

    from valvectl.fit.frechet import _wls_linear

    rng = np.random.default_rng(seed)
    d = np.sort(rng.uniform(0.01, 0.5, 9))
    sig = rng.uniform(0.1, 0.4, d.size)
    a = _synthetic_a(d, a_star=5.6, K=20.0, p=rng.uniform(0.8, 2.5)) + rng.normal(0, sig)
    pl = fit_plateau_powerlaw(d, a, sig)
    w = 1 / sig**2
    grid = np.linspace(0.2, 5.0, 97)
    p0 = float(grid[int(np.argmin([_wls_linear(d**p, a, w)[2] for p in grid]))])
    c0 = _wls_linear(d**p0, a, w)[0]
    popt, pcov = curve_fit(
        lambda x, s, k, p: s + k * x**p,
        d,
        a,
        p0=[c0[0], c0[1], p0],
        sigma=sig,
        absolute_sigma=True,
        bounds=([-np.inf, -np.inf, 0.01], [np.inf, np.inf, 20.0]),
        max_nfev=20000,
        xtol=1e-14,
        ftol=1e-14,
        gtol=1e-14,
    )
    # both at the least-squares minimum: ~1e-7 (the flat direction of chi2 in p)
    assert pl.p == pytest.approx(popt[2], rel=1e-6, abs=1e-7)
    assert pl.a_star == pytest.approx(popt[0], rel=1e-6, abs=1e-6)
    assert pl.K == pytest.approx(popt[1], rel=1e-6, abs=1e-6)
    chi2_red = max(1.0, pl.chi2_red)
    se = np.sqrt(np.diag(pcov) * chi2_red)
    z = 1.959963984540054
    assert (pl.a_star_hi - pl.a_star) == pytest.approx(z * se[0], rel=1e-5)
    assert (pl.p_hi - pl.p) == pytest.approx(z * se[2], rel=1e-5)
