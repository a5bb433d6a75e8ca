"""The identification core (valvectl.fit.identify) on synthetic truth: x(t) generated
directly with the simulator (no video), so these tests are fast.

Truth: the paper's (zeta, lambda, abar) = (0.28, 0.311, 0.67) with omega = 2.66 /s;
U0_star = 0.293599. Trials at U0/U0* spanning 0.5..1.6, 500 frames at 14 frames/s
(~15 periods), measurement noise 0.003 in x.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from valvectl.fit.identify import (
    PARAM_NAMES,
    FitOptions,
    TrialData,
    fast_u0_star,
    identify,
    model_x,
    noisy_paths,
    observe_true_x,
    si_route,
    theta_u0_star,
    x_cap,
    x_from_area,
    x_from_dS,
)

TRUTH = (2.66, 0.28, 0.311, 0.67)
U0S = 0.2935993183  # threshold(0.67, 0.28, 0.311), docs/model.md
FPS, N = 14.0, 500
SIGMA_M = 0.003


def make_trials(fractions, sigma, seed, *, observation="sqrt", q_scale=1.0, theta=TRUTH):
    """Trials from the simulator: x at the frame times, closure at the first frame at or
    beyond the closure level (what the video analysis reports), measurement noise."""
    cap = x_cap("sqrt", 0.1)
    t = np.arange(N) / FPS
    rng = np.random.default_rng(seed)
    out = []
    for i, f in enumerate(fractions):
        q = f * U0S * theta[0]
        if sigma > 0:
            x = noisy_paths(t, q, theta, sigma, 0.5, 1, cap=1.0, seed=1000 + seed, iu=i)[0]
        else:
            x, _ = model_x(t, q, theta, cap=1.0)
        k = np.flatnonzero(x >= cap)
        tc = float(t[k[0]]) if k.size else float("nan")
        xo = observe_true_x(x, observation) + rng.normal(0, SIGMA_M, N)
        out.append(TrialData(f"t{i}", t, xo, q * q_scale, tc))
    return out


def rel_err(res, theta=TRUTH):
    e = {k: res.theta[k] / v - 1 for k, v in zip(PARAM_NAMES, theta, strict=True)}
    e["U0_star"] = res.u0_star / U0S - 1
    return e


# ------------------------------------------------------------------ building blocks
def test_fast_threshold_matches_the_rigorous_one():
    # the bootstrap's compiled bisection against valvectl.sim.threshold.u0_star
    # (solve_ivp, energy criterion); both bisect to ~1e-7..1e-6
    for th in [TRUTH, (1, 0.2, 0.5, 1.4), (1, 0.35, 0.2, 0.5), (1, 0.15, 0.311, 0.67)]:
        assert fast_u0_star(th) == pytest.approx(theta_u0_star(th), abs=2e-6)


def test_model_curve_matches_solve_ivp_and_its_closure_time():
    # independent integrator: solve_ivp DOP853 at rtol 1e-10 on Eq. 3 from rest;
    # rk4 at dt = 0.05 errs by ~1e-6 here; the closure time is located linearly inside
    # a step of 0.05/omega s (error << 1e-3 s)
    from scipy.integrate import solve_ivp

    om, z, lam, a = TRUTH
    for u0 in (0.25, 0.35):
        t = np.linspace(0, 20.0, 400)
        cap = x_cap("sqrt", 0.1)
        xm, tc = model_x(t, u0 * om, TRUTH, cap=cap)

        def f(tau, s, u0=u0):
            x, y = s
            return [y, (u0 - 2 * z) * y + x * x / lam - (1 - u0 * u0) * x + u0 * u0 * a]

        def hit(tau, s, cap=cap):
            return s[0] - cap

        hit.terminal = True
        sol = solve_ivp(
            f,
            (0, om * 20.0),
            [0, 0],
            method="DOP853",
            rtol=1e-10,
            atol=1e-12,
            dense_output=True,
            events=hit,
        )
        tau = om * t
        ref = np.where(tau <= sol.t[-1], sol.sol(np.minimum(tau, sol.t[-1]))[0], cap)
        assert np.max(np.abs(xm - np.minimum(ref, cap))) < 2e-5
        if u0 > U0S:
            assert tc == pytest.approx(sol.t_events[0][0] / om, abs=1e-3)
        else:
            assert math.isnan(tc)


def test_observation_models_on_a_uniform_contraction():
    x = np.array([0.0, 0.05, 0.1, 0.2, 0.5])
    s_ref = 1234.5
    area = s_ref * (1 - x) ** 2  # a disc shrunk by h = r_o x
    dS = s_ref - area  # symmetric difference with the rest disc
    assert x_from_area(area, s_ref) == pytest.approx(x, abs=1e-12)
    # the paper's dS ~ 2 pi r_o h reads x - x^2/2: 2.5 % low at 0.05, 10 % at 0.2
    lin = x_from_dS(dS, s_ref)
    assert lin == pytest.approx(x - x * x / 2, abs=1e-12)
    assert lin[1] / x[1] == pytest.approx(0.975)
    assert lin[3] / x[3] == pytest.approx(0.90)
    assert x_cap("sqrt", 0.1) == pytest.approx(1 - math.sqrt(0.1))
    assert x_cap("linear", 0.1) == pytest.approx(0.45)


# --------------------------------------------------------------------- recovery
def test_noise_free_trials_recover_the_truth():
    # 7 trials 0.5..1.6 U0*, no flow noise, measurement noise 0.003: the requirement is
    # omega 2 %, zeta/lambda/abar 10 %, U0* 3 %; noise-free recovery is ~0.5 % (10
    # seeds: max 0.64 %), so 1 % is checked
    tr = make_trials(np.linspace(0.5, 1.6, 7), 0.0, seed=0)
    res = identify(tr, FitOptions(sigma=0.0, n_boot=0))
    e = rel_err(res)
    assert max(abs(v) for v in e.values()) < 0.01, e
    assert not res.misfit
    closed = [t.closed for t in res.trials]
    assert closed == [False] * 3 + [True] * 4
    for t, d in zip(res.trials, tr, strict=True):
        if t.closed:  # the model's closure inside the frame the data say it closed in
            assert d.t_close - 1 / FPS <= t.t_close_model_s <= d.t_close + 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_percent_flow_noise_within_the_requirement(seed):
    # 10 trials 0.5..1.6 U0*, OU flow noise 1 % (tau_c 0.5 s), noise level estimated
    # jointly (Kalman likelihood); the requirement's tolerances (omega 2 %,
    # zeta/lambda/abar 10 %, U0* 3 %)
    tr = make_trials(np.linspace(0.5, 1.6, 10), 0.01, seed=seed)
    res = identify(tr, FitOptions(sigma=None, n_boot=0, seed=seed))
    assert res.method == "kalman"
    e = rel_err(res)
    assert abs(e["omega"]) < 0.02, e
    for k in ("zeta", "lam", "abar"):
        assert abs(e[k]) < 0.10, e
    assert abs(e["U0_star"]) < 0.03, e
    assert 0.007 < res.sigma < 0.014  # the estimated flow noise, truth 0.01


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_two_percent_flow_noise_within_the_requirement(seed):
    # 7 trials, 2 % OU flow noise: over 20 seeds (0..19) the Kalman fit's largest
    # errors were omega 1.2 %, zeta 4.9 %, U0* 1.2 % with 10 trials (docs/identify.md,
    # section 3); the deterministic weighted fit (method wls) reached omega 3.6 %,
    # U0* 4.8 %. Here 3 seeds with 7 trials against the requirement
    tr = make_trials(np.linspace(0.5, 1.6, 7), 0.02, seed=seed)
    res = identify(tr, FitOptions(sigma=None, n_boot=0, seed=seed))
    e = rel_err(res)
    assert abs(e["omega"]) < 0.02, e
    for k in ("zeta", "lam", "abar"):
        assert abs(e[k]) < 0.10, e
    assert abs(e["U0_star"]) < 0.03, e
    assert 0.014 < res.sigma < 0.028


def test_kalman_likelihood_without_flow_noise_is_the_gaussian_residual_one():
    # independent check of the filter: with sigma = 0 the state is the deterministic
    # trajectory (no process noise), so the log-likelihood must be the white-noise
    # Gaussian one of x_obs - model_x (rk4 kernel + Hermite interpolation, another code
    # path), and every innovation is the plain residual / sqrt(r)
    from valvectl.fit.kalman_kernel import loglik_all

    tr = make_trials([0.6, 0.9], 0.0, seed=2)
    r = SIGMA_M**2
    arrays, ref = [], 0.0
    for d in tr:
        t = np.asarray(d.t)
        n = t.size
        # substeps fine enough that rk4 at dtau/nsub agrees with model_x's dt 0.05
        nsub = np.full(n, 8, dtype=np.int64)
        arrays.append((t, np.asarray(d.x), n, False, d.q, nsub))
        m, _ = model_x(t, d.q, TRUTH, cap=1.0)
        res = np.asarray(d.x) - m
        ref += float(np.sum(-0.5 * (math.log(2 * math.pi * r) + res**2 / r)))
    out = [(np.empty(a[0].size), np.empty(a[0].size)) for a in arrays]
    ll = loglik_all(arrays, TRUTH, 0.0, 0.5, r, cap=x_cap("sqrt", 0.1), out=out)
    assert ll == pytest.approx(ref, rel=1e-6)
    m0, _ = model_x(np.asarray(tr[0].t), tr[0].q, TRUTH, cap=1.0)
    assert out[0][0] == pytest.approx((np.asarray(tr[0].x) - m0) / SIGMA_M, abs=1e-3)


def test_kalman_innovations_are_white_at_the_truth():
    # the filter's claim: at the true parameters and noise, the standardised
    # innovations of noisy open trials are ~N(0, 1) and uncorrelated (what makes the
    # likelihood and its observed-information intervals valid). 5 % OU noise, 4 open
    # trials x 500 frames: mean square within 0.9..1.1, |lag-1 correlation| < 0.08
    # (a filter ignoring the flow noise gives a mean square of ~6 here)
    from valvectl.fit.kalman_kernel import loglik_all

    tr = make_trials([0.5, 0.6, 0.7, 0.8], 0.05, seed=8)
    arrays = []
    for d in tr:
        t = np.asarray(d.t)
        arrays.append((t, np.asarray(d.x), t.size, False, d.q, np.full(t.size, 4, np.int64)))
    cap = x_cap("sqrt", 0.1)
    for sg, lo, hi in ((0.05, 0.9, 1.1), (0.0, 3.0, np.inf)):
        out = [(np.empty(a[0].size), np.empty(a[0].size)) for a in arrays]
        loglik_all(arrays, TRUTH, sg, 0.5, SIGMA_M**2, cap=cap, out=out)
        v = np.concatenate([o[0][1:] for o in out])
        assert lo < float(np.mean(v * v)) < hi
        if sg > 0:
            lag1 = np.mean([np.corrcoef(o[0][1:-1], o[0][2:])[0, 1] for o in out])
            assert abs(lag1) < 0.08


def test_weights_remove_most_of_the_naive_bias_near_threshold():
    # method wls. 5 % flow noise: the unweighted deterministic fit (stage 1) is pulled by the
    # trials that the noise closes or keeps open (10 seeds: abar +22 %, zeta +27 % on
    # average); the flow-noise weights bring the mean back within a few % (abar +0.1 %,
    # zeta +4 %). Here 3 seeds: the weighted errors are smaller than the naive ones
    naive, weighted = [], []
    for seed in range(3):
        tr = make_trials(np.linspace(0.5, 1.6, 10), 0.05, seed=seed)
        res = identify(tr, FitOptions(sigma=0.05, n_boot=0, seed=seed, method="wls"))
        naive.append(abs(res.theta_naive["abar"] / TRUTH[3] - 1))
        weighted.append(abs(res.theta["abar"] / TRUTH[3] - 1))
    assert np.mean(weighted) < 0.5 * np.mean(naive), (naive, weighted)


def test_fixed_parameter_stays_fixed_and_has_no_interval():
    tr = make_trials(np.linspace(0.5, 1.6, 7), 0.0, seed=3)
    res = identify(tr, FitOptions(sigma=0.0, n_boot=6, fixed={"abar": 0.67}))
    assert res.theta["abar"] == 0.67 and res.lo["abar"] == res.hi["abar"] == 0.67
    assert "abar" in res.fixed
    assert res.theta["omega"] == pytest.approx(TRUTH[0], rel=0.01)


# ----------------------------------------------------------------- negative controls
def test_wrong_observation_model_is_flagged():
    # data from a uniform contraction read with the paper's linear dS relation
    # (x - x^2/2, clipped at its own closure level) while the fit is told 'sqrt':
    # the trajectories cannot be matched, the misfit z-score is far above 3
    tr = make_trials(np.linspace(0.5, 1.6, 7), 0.01, seed=4, observation="linear")
    res = identify(tr, FitOptions(sigma=0.01, n_boot=20))
    assert res.misfit, (res.chi2_z, rel_err(res))


def test_wrong_cone_radius_is_flagged_when_abar_comes_from_the_geometry():
    # r_b 10 % too large: every flow becomes U0 / 1.21. With abar fixed (as by
    # --abar-from-geometry) no (omega, zeta, lambda) fits all trials: z ~ 25
    tr = make_trials(np.linspace(0.5, 1.6, 7), 0.01, seed=5, q_scale=1 / 1.1**2)
    res = identify(tr, FitOptions(sigma=0.01, n_boot=20, fixed={"abar": TRUTH[3]}))
    assert res.misfit, (res.chi2_z, rel_err(res))


def test_wrong_cone_radius_with_abar_free_moves_abar_not_q_star():
    # identifiability: with all four free, a flow-calibration error (r_b 25 % too
    # large, U0 / 1.56) is absorbed by abar (~ x 2.5) and U0* (in the wrong units), not
    # flagged (z ~ 2.3); the threshold *flow* omega U0* / k (k the same wrong
    # calibration) stays right: Q* is what these data pin down
    k = 1 / 1.25**2
    tr = make_trials(np.linspace(0.5, 1.6, 7), 0.01, seed=5, q_scale=k)
    res = identify(tr, FitOptions(sigma=0.01, n_boot=0))
    assert res.theta["abar"] > 2 * TRUTH[3]
    q_star_ratio = (res.theta["omega"] * res.u0_star / k) / (TRUTH[0] * U0S)
    assert q_star_ratio == pytest.approx(1.0, abs=0.03)


def test_right_model_is_not_flagged():
    tr = make_trials(np.linspace(0.5, 1.6, 7), 0.01, seed=5)
    res = identify(tr, FitOptions(sigma=0.01, n_boot=20))
    assert not res.misfit, res.misfit_reasons


# -------------------------------------------------------------------- the SI route
def test_si_route_brackets_the_threshold_and_calibrates():
    tr = make_trials([0.5, 0.8, 0.97, 1.03, 1.3], 0.0, seed=6)
    s = si_route(tr, TRUTH[0], TRUTH[3])
    assert s.trial == "t2"  # the open trial nearest the threshold
    assert s.u0_star == pytest.approx(U0S, rel=0.03)  # midpoint of 0.97 and 1.03 U0*
    assert s.ratio > 1 and s.hump > s.level > 0
    assert not s.error and s.lam > 0 and s.zeta > 0
    # no bracket (every trial open): an error, no numbers
    s2 = si_route(tr[:3], TRUTH[0], TRUTH[3])
    assert s2.error and math.isnan(s2.lam)


# ----------------------------------------------------------------------- coverage
@pytest.mark.slow
def test_interval_coverage_over_seeds():
    # Kalman likelihood, intervals from the observed information, no empirical factor
    # (interval scale 1.0). 200 independent seeds (300..499), 7 trials 0.5..1.6 U0*, 2 %
    # OU flow noise (estimated jointly); 95 % intervals: expected 190 of 200 per
    # parameter; binomial(200, 0.95): P(X <= 182) = 1.2 %, so >= 183 is required of
    # every one, lambda included. Measured (docs/identify.md, section 3.3): omega 188,
    # zeta 188, lambda 187, abar 187, U0* 190, Q* 186 of 200. (The earlier 20-seed block
    # 100..119 gave lambda 16 of 20, a 1.6 % draw; the table's designs share their noise
    # streams across noise levels, so their pooled counts are not independent)
    cover = np.zeros(6, int)
    seeds = range(300, 500)
    for seed in seeds:
        tr = make_trials(np.linspace(0.5, 1.6, 7), 0.02, seed=seed)
        res = identify(tr, FitOptions(sigma=None, n_boot=0, seed=seed))
        assert res.method == "kalman" and res.interval_scale_used == 1.0
        for j, (k, v) in enumerate(zip(PARAM_NAMES, TRUTH, strict=True)):
            cover[j] += res.lo[k] <= v <= res.hi[k]
        cover[4] += res.u0_star_lo <= U0S <= res.u0_star_hi
        cover[5] += res.omega_u0_star_lo <= TRUTH[0] * U0S <= res.omega_u0_star_hi
    assert np.all(cover >= 183), cover


@pytest.mark.slow
def test_wls_interval_coverage_over_seeds():
    # the alternative (method wls: bootstrap, empirical scale 1.5) on the same design,
    # 20 seeds (100..119), 40 replicates: >= 17 of 20 each (as above)
    cover = np.zeros(5, int)
    for seed in range(100, 120):
        tr = make_trials(np.linspace(0.5, 1.6, 7), 0.02, seed=seed)
        res = identify(tr, FitOptions(sigma=None, n_boot=40, seed=seed, method="wls"))
        for j, (k, v) in enumerate(zip(PARAM_NAMES, TRUTH, strict=True)):
            cover[j] += res.lo[k] <= v <= res.hi[k]
        cover[4] += res.u0_star_lo <= U0S <= res.u0_star_hi
    assert np.all(cover >= 17), cover


# ------------------------------------------- consistency with the cone (negative control)
def _geom_opts(**kw):
    # the cone's independent knowledge: abar = alpha L / r_o and omega of the formula
    # (here the truth), with the default tolerances (10 %, 15 %)
    return FitOptions(abar_geometry=TRUTH[3], omega_formula=TRUTH[0], n_boot=0, **kw)


@pytest.mark.parametrize("rb_err", [1.10, 1.25])
def test_wrong_cone_radius_with_all_four_free_is_flagged_by_the_geometry(rb_err):
    # r_b too large by 10 % / 25 %: every U0 divided by rb_err^2. With all four free
    # the data cannot tell (abar absorbs it: +44 % / +140 %), but abar disagrees with
    # the geometry's far beyond its interval and the 10 % tolerance: flagged, with the
    # reason naming the cone radius
    tr = make_trials(np.linspace(0.5, 1.6, 7), 0.02, seed=5, q_scale=1 / rb_err**2)
    res = identify(tr, _geom_opts())
    assert res.misfit
    assert any("cone radius" in r for r in res.misfit_reasons), res.misfit_reasons
    assert res.theta["abar"] > 1.3 * TRUTH[3]


@pytest.mark.slow
def test_right_cone_radius_is_not_flagged_over_seeds():
    # false alarms of the whole misfit report (the data's own tests and the geometry /
    # formula checks) on right-model data: 20 seeds (0..19), 7 trials, 2 % noise.
    # Measured: 0 of 20 (docs/identify.md); at most 1 allowed
    n_flag = 0
    for seed in range(20):
        tr = make_trials(np.linspace(0.5, 1.6, 7), 0.02, seed=seed)
        res = identify(tr, _geom_opts(seed=seed))
        n_flag += res.misfit
    assert n_flag <= 1, n_flag


def test_kalman_mean_has_the_flow_noise_drift_of_the_simulator():
    # independent check of the filter's second-order mean (FitOptions.kalman_second_order):
    # the noise enters Eq. 3 through U and U^2, so E[x] is not the trajectory of the mean
    # flow; the filter's prediction (no updates) of the settled level must equal the mean
    # of noisy simulator paths (valvectl.sim, another code path). 5 % OU noise, 2000
    # paths, last 200 of 600 samples to tau = 60: measured at 0.85 U0* the first-order
    # mean is 1.4 % low (-17 se), the second-order one within 1 se
    from valvectl.fit.kalman_kernel import _propagate

    om, z, lam, ab = TRUTH
    u0, sg = 0.85 * U0S, 0.05
    t = np.linspace(0, 60 / om, 601)[1:]
    X = noisy_paths(t, u0 * om, TRUTH, sg, 0.5, 2000, cap=1.0, seed=7, iu=0)
    mc = X[:, -200:].mean()
    se = X[:, -200:].mean(1).std() / math.sqrt(X.shape[0])
    pred = {}
    for o2 in (False, True):
        m, P, W = np.zeros(3), np.zeros((3, 3)), np.empty((3, 3))
        su2 = (sg * u0) ** 2
        P[2, 2] = su2
        xs, tp = [], 0.0
        for tk in om * t:
            _propagate(m, P, tk - tp, 4, u0, su2, 0.5 * om, 2 * z, 1 / lam, ab, 2.0, W, o2)
            tp = tk
            xs.append(m[0])
        pred[o2] = float(np.mean(xs[-200:]))
    assert abs(pred[True] - mc) < 3 * se, (pred, mc, se)
    assert pred[False] < mc - 8 * se  # the first-order filter misses the drift


# ------------------------------------------------------ designs the data cannot support
def test_flat_data_give_no_intervals_instead_of_a_crash():
    # a valve that never moves: the likelihood is flat in most directions; the curvature
    # probe used to step thousands of log units and overflow (OverflowError)
    t = np.arange(120) / FPS
    tr = [
        TrialData("a", t, np.zeros(t.size), 0.5, float("nan")),
        TrialData("b", t, np.zeros(t.size), 0.9, float("nan")),
    ]
    res = identify(tr, FitOptions(method="kalman", n_boot=0))
    assert res.misfit
    assert any("only 2 trial(s)" in r for r in res.misfit_reasons), res.misfit_reasons
    assert any(
        "not locally quadratic" in r or "could not be computed" in r or "bound" in r
        for r in res.misfit_reasons
    ), res.misfit_reasons


def test_parameter_run_to_its_bound_has_no_interval_and_says_so():
    # one trial far below the threshold: zeta and lambda are not determined (they ran to
    # their bounds); before, their intervals were (bound, bound, bound): "certain"
    res = identify(make_trials([0.05], 0.0, seed=0), FitOptions(method="kalman", n_boot=0))
    at_bound = [
        k for k in ("zeta", "lam") if any(f"{k} ran to the bound" in r for r in res.misfit_reasons)
    ]
    assert at_bound, res.misfit_reasons
    for k in at_bound:
        assert math.isnan(res.lo[k]) and math.isnan(res.hi[k])
    assert res.misfit


@pytest.mark.parametrize("fractions", [[0.8], [1.5, 1.6], [0.5, 0.6, 0.7, 0.8]])
def test_designs_that_do_not_bracket_the_threshold_are_reported(fractions):
    res = identify(make_trials(fractions, 0.0, seed=1), FitOptions(method="kalman", n_boot=0))
    assert res.misfit
    if len(fractions) < 3:
        assert any(f"only {len(fractions)} trial(s)" in r for r in res.misfit_reasons)
    if math.isfinite(res.u0_star):
        assert any("an extrapolation" in r for r in res.misfit_reasons), res.misfit_reasons
