"""Numerical stress tests of the simulator over the whole parameter box.

U0 in [0, 3], sigma in [0, 1], tau_c in [1e-3, 1e2], lambda and zeta near zero, dt from
1e-4 to 0.5, all three methods: every call either returns waiting times (no NaN, no
overflow, no warning -- pytest turns warnings into errors; ``inf`` only for censored runs,
finite times inside (0, t_max]) that agree with a finer dt, or is refused with a clear
message (``ValueError`` from the API, exit status 2 from the CLI). A numerically unstable
dt is never reported as a physical waiting time: where the noise-free system does not
diverge, no accepted dt makes it diverge.

Plus property tests (hypothesis) of the noise-free kernel: the waiting time decreases
monotonically with U0, the divergence threshold is U0* (threshold.u0_star) and the
waiting time is continuous above it, growing like ``-ln(U0/U0* - 1) / mu`` with ``mu``
the saddle's unstable eigenvalue.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from valvectl.sim import Noise, Params, laminar_wait, simulate_ensemble
from valvectl.sim.ensemble import validate
from valvectl.sim.model import equilibria
from valvectl.sim.stepcheck import max_dt
from valvectl.sim.threshold import u0_star

METHODS = ("rk4", "heun", "euler")
P = Params()
U0_GRID = (0.0, 0.1, 0.29, 0.5, 1.0, 3.0)
DT_GRID = (1e-4, 0.01, 0.05, 0.2, 0.5)
PARAMS = {
    "paper": P,
    "zeta~0": Params(zeta=1e-6),
    "lambda~0": Params(lam=1e-3),
    "both~0": Params(zeta=1e-6, lam=1e-3),
}
NOISES = {
    "none": Noise.none(),
    "ou s=0.3 tc=1e-3": Noise("ou", 0.3, 1e-3),
    "ou s=1 tc=1.33": Noise("ou", 1.0, 1.33),
    "ou s=0.3 tc=1e2": Noise("ou", 0.3, 1e2),
    "white s=0.3": Noise("white", 0.3),
}


def _t_max(dt: float) -> float:
    # keep the 1e-4 cases fast: 20 tau = 2e5 steps; elsewhere the contract's 40 pi
    return 20.0 if dt < 1e-3 else 40 * math.pi


def _run_or_refuse(u0, n, params, noise, *, dt, method, t_max):
    """Waiting times, or None if refused; a refusal must say what to do."""
    try:
        validate(
            np.atleast_1d(np.asarray(u0, float)),
            n,
            params,
            noise,
            t_max=t_max,
            dt=dt,
            x_div=1.0,
            seed=0,
            method=method,
        )
    except ValueError as exc:
        msg = str(exc)
        assert "too large" in msg and "dt must be <=" in msg and "--dt" in msg, msg
        return None
    return simulate_ensemble(
        np.atleast_1d(np.asarray(u0, float)),
        n,
        params,
        noise,
        t_max=t_max,
        dt=dt,
        method=method,
        workers=1,
    )


@pytest.mark.parametrize("pname", list(PARAMS))
@pytest.mark.parametrize("nname", list(NOISES))
@pytest.mark.parametrize("method", METHODS)
def test_whole_box_gives_clean_numbers_or_a_refusal(pname, nname, method):
    params, noise = PARAMS[pname], NOISES[nname]
    n_ok = 0
    for u0, dt in itertools.product(U0_GRID, DT_GRID):
        t_max = _t_max(dt)
        with np.errstate(all="raise"):  # any floating-point trouble in numpy code raises
            tw = _run_or_refuse(u0, 4, params, noise, dt=dt, method=method, t_max=t_max)
        if tw is None:
            continue
        n_ok += 1
        assert tw.shape == (1, 4)
        assert not np.isnan(tw).any(), (u0, dt)
        fin = np.isfinite(tw)
        assert np.all(np.isposinf(tw[~fin])), (u0, dt)  # only +inf = censored
        assert np.all((tw[fin] > 0) & (tw[fin] <= t_max)), (u0, dt, tw)
        if u0 == 0.0:
            assert not fin.any()  # U = 0 (noise is relative to U0): nothing moves
    # the smallest step is accepted everywhere except for lambda ~ 0 at large U0
    assert n_ok > 0


# (before the accuracy part of the step check, euler dt=0.01 and heun dt=0.2 were
# accepted at zeta ~ 0, U0 = 0.1 and diverged one period early: 65.4 / 66.6 vs 72.43)
_ACCURACY_CASES = [(m, pn) for m in METHODS for pn in PARAMS]


@pytest.mark.parametrize(("method", "pname"), _ACCURACY_CASES)
def test_accepted_steps_agree_with_a_finer_step_without_noise(method, pname):
    # noise-free waiting times at every accepted dt against rk4 at dt/8 (or 1e-4):
    # within 3 % + one step (euler at its largest accepted step errs by ~1 %) and the
    # same censoring unless the reference diverges within 5 % of t_max
    params = PARAMS[pname]
    u0 = np.array([0.1, 0.29, 0.3, 0.5, 1.0, 3.0])
    for dt in DT_GRID[1:]:
        for u in u0:
            tw = _run_or_refuse(
                u, 1, params, Noise.none(), dt=dt, method=method, t_max=40 * math.pi
            )
            if tw is None:
                continue
            ref = laminar_wait(
                np.array([u]), params, t_max=40 * math.pi, dt=min(dt / 8, 0.005), method="rk4"
            )[0]
            t = tw[0, 0]
            if math.isfinite(ref) and math.isfinite(t):
                assert abs(t - ref) <= 0.03 * ref + dt, (u, dt, t, ref)
            elif math.isfinite(ref) != math.isfinite(t):
                assert min(t, ref) > 0.95 * 40 * math.pi, (u, dt, t, ref)


@pytest.mark.parametrize("method", ["euler", "heun"])
def test_nearly_undamped_oscillation_accepts_only_accurate_steps(method):
    # zeta ~ 0, U0 = 0.1: a slowly growing oscillation (0.05 /tau at frequency ~1), where
    # a stable step can still be inaccurate. On a dense dt sweep every accepted step must
    # reproduce the waiting time (3 % + one step, as above) and the too-large ones must be
    # refused by the accuracy part of the check (the stability bound accepts them all up
    # to ~0.06 / 0.2): at least one refusal of each kind of message
    params = Params(zeta=1e-6)
    t_max = 40 * math.pi
    ref = laminar_wait(np.array([0.1]), params, t_max=t_max, dt=5e-4, method="rk4")[0]
    assert 70 < ref < 75  # 72.43: it diverges, slowly
    n_acc, n_ref_acc = 0, 0
    for dt in np.geomspace(2.5e-4, 0.3, 16):
        try:
            validate(
                np.array([0.1]),
                1,
                params,
                Noise.none(),
                t_max=t_max,
                dt=float(dt),
                x_div=1.0,
                seed=0,
                method=method,
            )
        except ValueError as exc:
            if "spurious growth" in str(exc):
                n_ref_acc += 1
                assert dt <= max_dt(method, params, 0.1, 1.0)  # stable, but inaccurate
            continue
        n_acc += 1
        t = laminar_wait(np.array([0.1]), params, t_max=t_max, dt=float(dt), method=method)[0]
        assert abs(t - ref) <= 0.03 * ref + dt, (dt, t, ref)
    assert n_acc >= 2 and n_ref_acc >= 1, (n_acc, n_ref_acc)


@pytest.mark.parametrize(
    ("method", "leading"),
    [
        ("euler", lambda w, h: w**2 * h / 2),
        ("heun", lambda w, h: w**4 * h**3 / 8),
        ("rk4", lambda w, h: w**6 * h**5 / 144),
    ],
)
def test_spurious_growth_rate_matches_the_closed_form_leading_term(method, leading):
    # zeta = U0/2: the linearised oscillation in the well is undamped (Re mu = 0), so
    # accuracy_error / t_max is the scheme's spurious rate |ln|R(i w h)|| / h, whose
    # leading terms are w^2 h/2, w^4 h^3/8, w^6 h^5/144 (Taylor series of the stability
    # polynomials); the next term is O(h^2) relative, hence 1 % at w h <= 0.05
    from valvectl.sim.stepcheck import accuracy_error, well_eigenvalue

    u0 = 0.2
    params = Params(zeta=u0 / 2)
    mu, _ = well_eigenvalue(u0, params)
    assert abs(mu.real) < 1e-12
    w = mu.imag
    for h in (0.05, 0.02, 0.01):
        h = h / w
        rate = accuracy_error(method, h, u0, params, t_max=100.0, x_div=1.0) / 100.0
        assert rate == pytest.approx(leading(w, h), rel=0.01), (h, rate)


def test_accuracy_refusal_reaches_the_cli_with_the_limit(invoke_cli, tmp_path):
    out = tmp_path / "s.h5"
    code, stdout, err = invoke_cli(
        "simulate",
        "--u0",
        "0.1",
        "--n-runs",
        "2",
        "--zeta",
        "0",
        "--method",
        "euler",
        "--dt",
        "0.01",
        "--out",
        out,
    )
    assert code == 2 and not out.exists() and stdout == ""
    assert "spurious growth" in err and "dt must be <=" in err and "Traceback" not in err
    # the suggested limit is accepted
    lim = float(err.split("dt must be <= ")[1].split(";")[0])
    assert 1e-3 < lim < 0.01
    code, _, err = invoke_cli(
        "simulate",
        "--u0",
        "0.1",
        "--n-runs",
        "2",
        "--zeta",
        "0",
        "--method",
        "euler",
        "--dt",
        f"{lim:.3g}",
        "--out",
        out,
    )
    assert code == 0, err
    assert out.exists()


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("pname", ["paper", "zeta=0.2", "lambda~0"])
def test_unstable_steps_are_never_reported_as_divergence(method, pname):
    # below U0* the noise-free system stays in its well forever (needs positive damping
    # 2 zeta > U0: zeta ~ 0 is undamped and diverges physically); a dt that is
    # unstable for the scheme (euler/heun blow up an oscillation whose true amplitude
    # decays) must be refused, never turned into a "waiting time"
    params = {"paper": P, "zeta=0.2": Params(zeta=0.2), "lambda~0": Params(lam=1e-3)}[pname]
    u_star = u0_star(params)
    for u in (0.0, 0.5 * u_star, 0.9 * u_star):
        assert laminar_wait(np.array([u]), params, t_max=200.0, dt=0.002)[0] == np.inf
        for dt in np.geomspace(1e-3, 0.5, 12):
            tw = _run_or_refuse(
                u, 1, params, Noise.none(), dt=float(dt), method=method, t_max=200.0
            )
            if tw is not None:
                assert tw[0, 0] == np.inf, (u, dt, tw)


def test_refusal_reaches_the_cli_as_exit_2_without_output(invoke_cli, tmp_path):
    out = tmp_path / "s.h5"
    code, stdout, err = invoke_cli(
        "simulate", "--u0", "0.3", "--n-runs", "4", "--dt", "0.5", "--out", out
    )
    assert code == 2
    assert "too large" in err and "--dt" in err and "Traceback" not in err
    assert stdout == "" and not out.exists()
    code, _, err = invoke_cli(
        "simulate", "--u0", "0.3", "--n-runs", "4", "--lambda", "0", "--out", out
    )
    assert code == 2 and "lambda" in err and not out.exists()


@pytest.mark.parametrize("tau_c", [1e2, 1.33, 0.1])
def test_ou_statistics_agree_with_a_finer_step(tau_c):
    # noisy ensembles at the default dt against dt/16 (different noise streams, so a
    # Monte Carlo comparison): KS distance below 0.2 (the 95 % level for two samples of
    # 300 is 0.11) and divergence fractions within 0.1
    from valvectl.bench.work_precision import ks_distance

    nz = Noise("ou", 0.3, tau_c)
    u = np.array([0.28])
    a = simulate_ensemble(u, 300, P, nz, t_max=40 * math.pi, dt=0.05)[0]
    b = simulate_ensemble(u, 300, P, nz, t_max=40 * math.pi, dt=0.05 / 16, seed=1)[0]
    assert ks_distance(a, b) < 0.2
    assert abs(np.isfinite(a).mean() - np.isfinite(b).mean()) < 0.1


def test_short_correlation_time_is_refused_or_accurate_at_the_default_dt():
    # with dt >> tau_c the OU values at t, t+h/2, t+h are nearly independent and the
    # quadrature inflates the integrated noise ~dt/(4 tau_c): before the step check knew
    # tau_c, U0=0.28, sigma=0.3, tau_c=1e-3 at dt=0.05 diverged in 40 % of runs against
    # 6-9 % at dt <= 3e-3 (found by this test; now refused, dt <= tau_c/2)
    nz = Noise("ou", 0.3, 1e-3)
    u = np.array([0.28])
    try:
        validate(u, 400, P, nz, t_max=40 * math.pi, dt=0.05, x_div=1.0, seed=0, method="rk4")
    except ValueError:
        return  # refused: fine
    a = simulate_ensemble(u, 400, P, nz, t_max=40 * math.pi, dt=0.05)[0]
    b = simulate_ensemble(u, 400, P, nz, t_max=40 * math.pi, dt=0.003125, seed=1)[0]
    # Monte Carlo s.e. of each fraction <= 0.025: 0.1 is 3 combined s.e.
    assert abs(np.isfinite(a).mean() - np.isfinite(b).mean()) < 0.1


def test_parameters_at_zero_are_refused_with_their_name():
    with pytest.raises(ValueError, match="lambda"):
        Params(lam=0.0)
    with pytest.raises(ValueError, match="zeta"):
        Params(zeta=-1e-9)
    with pytest.raises(ValueError, match="tau_c"):
        Noise("ou", 0.1, 0.0)
    with pytest.raises(ValueError, match="sigma"):
        Noise("ou", -0.1, 1.0)


def test_step_limit_shrinks_as_lambda_goes_to_zero():
    # the fastest rate grows like sqrt(2 x_div / lambda): the accepted dt must follow
    lims = [max_dt("rk4", Params(lam=lam), 0.3, 1.0) for lam in (0.311, 1e-2, 1e-4, 1e-6)]
    assert all(b < a for a, b in itertools.pairwise(lims))
    assert lims[-1] * math.sqrt(2e6) <= 1.2 + 1e-12


# --- property tests of the noise-free kernel ----------------------------------------

U_STAR = u0_star(P, tol=1e-12)


@settings(max_examples=40, deadline=None)
@given(a=st.floats(0.0, 3.0), b=st.floats(0.0, 3.0), method=st.sampled_from(METHODS))
def test_noise_free_waiting_time_decreases_with_u0(a, b, method):
    lo, hi = min(a, b), max(a, b)
    dt = {"rk4": 0.01, "heun": 0.005, "euler": 0.002}[method]
    t = laminar_wait(np.array([lo, hi]), P, t_max=40 * math.pi, dt=dt, method=method)
    # a stronger flow never takes longer; slack of a hundredth of a step for the
    # in-step location (it is exact only to the interpolant)
    assert t[1] <= t[0] + 0.01 * dt


@settings(max_examples=25, deadline=None)
@given(eps=st.floats(1e-7, 1e-3))
def test_threshold_is_u0_star_and_the_waiting_time_is_continuous_above_it(eps):
    # just below U0*: no divergence; just above: a finite time that follows the saddle
    # passage law t = c - ln(eps) / mu (mu: unstable eigenvalue of the saddle at U0*),
    # c fitted once at eps = 1e-5. Tolerance 0.06 tau: the law's curvature reaches
    # 0.04 tau at eps = 1e-3 (measured; dt = 0.005 adds < 1e-4)
    below = max(eps, 1e-4)  # the kernel's threshold matches U0* to ~1e-6 (dt = 0.005)
    u = np.array([U_STAR * (1 - below), U_STAR * (1 + eps), U_STAR * (1 + 1e-5)])
    t = laminar_wait(u, P, t_max=400 * math.pi, dt=0.005)
    assert t[0] == np.inf
    _, xp = equilibria(np.array([U_STAR]), P)
    g = U_STAR - 2 * P.zeta
    k = 2 * xp[0] / P.lam - (1 - U_STAR**2)
    mu = 0.5 * (g + math.sqrt(g * g + 4 * k))
    assert math.isfinite(t[1])
    assert t[1] == pytest.approx(t[2] - (math.log(eps) - math.log(1e-5)) / mu, abs=0.06)


@settings(max_examples=20, deadline=None)
@given(u=st.floats(0.3, 3.0), method=st.sampled_from(METHODS))
def test_waiting_time_converges_as_dt_halves(u, method):
    # successive halvings of dt change the waiting time by less and less (a blow-up or
    # a scheme artefact would not converge); differences measured <= 1e-2 at the
    # coarsest pair
    dts = {
        "rk4": (0.04, 0.02, 0.01),
        "heun": (0.01, 0.005, 0.0025),
        "euler": (0.002, 0.001, 0.0005),
    }[method]
    lim = max_dt(method, P, u, 1.0)
    dts = tuple(d for d in dts if d <= lim)
    if len(dts) < 3:
        return
    t = [laminar_wait(np.array([u]), P, t_max=40 * math.pi, dt=d, method=method)[0] for d in dts]
    assert all(math.isfinite(x) for x in t)
    d1, d2 = abs(t[0] - t[1]), abs(t[1] - t[2])
    assert d2 <= d1 + 1e-9 or d2 < 1e-9


@pytest.mark.parametrize(
    ("u0", "params"),
    [
        (4.0, Params(zeta=2.0)),  # second branch of equilibria (x+- < 0): escapes at once
        (0.1, Params(abar=0.0, zeta=0.0)),  # abar = 0: the start is a fixed point, nothing moves
    ],
)
def test_accuracy_check_only_where_there_is_an_oscillating_well(u0, params):
    # (a review found both refused as 'inaccurate' for euler at dt = 0.005 / 0.01)
    from valvectl.sim.stepcheck import well_eigenvalue

    assert well_eigenvalue(u0, params) is None
    dt = 0.005 if u0 > 1 else 0.01
    validate(
        np.array([u0]),
        1,
        params,
        Noise.none(),
        t_max=40 * math.pi,
        dt=dt,
        x_div=1.0,
        seed=0,
        method="euler",
    )
