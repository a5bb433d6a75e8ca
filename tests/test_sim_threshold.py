"""Noise-free structure: equilibria, saddle-node, U0_star, calibration, spike threshold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from valvectl.sim import Noise, Params, simulate_ensemble
from valvectl.sim.model import classify, discriminant, equilibria, saddle_node_u0
from valvectl.sim.threshold import (
    calibrate,
    diverges_from_rest,
    lambda_from_ratio,
    u0_star,
    zeta_from_u0_star,
)

P = Params()


def test_equilibria_solve_the_noise_free_equation():
    u = np.linspace(0.0, 0.3, 31)
    xm, xp = equilibria(u, P)
    for x in (xm, xp):
        res = x * x / P.lam - (1 - u * u) * x + u * u * P.abar
        np.testing.assert_allclose(res, 0, atol=1e-14)  # closed form: rounding only
    assert classify(xp[10], u[10], P) == "saddle"
    assert classify(xm[10], u[10], P).startswith("stable")


@pytest.mark.parametrize(
    "p", [Params(), Params(abar=1.34, zeta=0.3, lam=0.5), Params(abar=0.2, zeta=0.1, lam=2.0)]
)
def test_saddle_node_closed_form_matches_numerical_root(p):
    from scipy.optimize import brentq

    root = brentq(lambda u: discriminant(u, p), 0.0, 1.0, xtol=1e-15)
    assert saddle_node_u0(p) == pytest.approx(root, abs=1e-12)
    xm, xp = equilibria(np.array([root * (1 - 1e-12)]), p)
    assert xp[0] - xm[0] < 1e-4  # they meet there


def _turning_point_u0_star(p: Params) -> float:
    """Independent U0_star: the root of g(U0) = (x at the first turning point - x_+) if
    the run from rest turns before the saddle, else (y when it passes x = x_+) > 0. Both
    tend to 0 as the run tends to the saddle, so g is continuous through U0_star."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    def g(u):
        xs = equilibria(np.array([u]), p)[1][0]

        def f(t, s):
            x, y = s
            return [y, (u - 2 * p.zeta) * y + x * x / p.lam - (1 - u * u) * x + u * u * p.abar]

        def turn(t, s):
            return s[1] if t > 0 else 1.0

        turn.terminal, turn.direction = True, -1

        def cross(t, s):
            return s[0] - xs

        cross.terminal, cross.direction = True, 1
        sol = solve_ivp(
            f, (0, 1e4), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14, events=(turn, cross)
        )
        if sol.t_events[1].size:
            return sol.y_events[1][0][1]
        return sol.y_events[0][0][0] - xs

    return brentq(g, 0.2, saddle_node_u0(p) - 1e-6, xtol=1e-12)


def test_u0_star_agrees_with_an_independent_turning_point_criterion():
    us = u0_star(P, tol=1e-9)
    # two independent computations; both converged to ~1e-9; the contract asks 5e-4
    assert us == pytest.approx(_turning_point_u0_star(P), abs=1e-7)
    assert us < saddle_node_u0(P)
    assert not diverges_from_rest(us - 1e-6, P) and diverges_from_rest(us + 1e-6, P)


def test_u0_star_matches_the_kernel_at_fine_dt():
    us = u0_star(P, tol=1e-9)
    tw = simulate_ensemble(
        np.array([us - 2e-5, us + 2e-5]), 1, P, Noise.none(), t_max=400.0, dt=0.01
    )[:, 0]
    assert np.isinf(tw[0]) and np.isfinite(tw[1])


def test_paper_calibration_numbers():
    # with lambda = 0.311 the equilibria at U0 = 0.29 have x_-/x_+ = 0.461, not 0.18
    xm, xp = equilibria(np.array([0.29]), P)
    assert xm[0] / xp[0] == pytest.approx(0.461, abs=1e-3)
    assert lambda_from_ratio(0.461040, 0.29, 0.67) == pytest.approx(0.311, abs=1e-4)
    # R = 0.18 (either reading) gives lambda = 0.5196 ...
    assert lambda_from_ratio(0.18, 0.29, 0.67) == pytest.approx(0.51960, abs=1e-4)
    assert lambda_from_ratio(1 / 0.18, 0.29, 0.67) == lambda_from_ratio(0.18, 0.29, 0.67)
    # ... for which no zeta makes U0_star = 0.29
    with pytest.raises(ValueError, match="no zeta"):
        zeta_from_u0_star(0.29, 0.67, 0.5196)


def test_zeta_calibration_round_trips():
    z = zeta_from_u0_star(0.29, 0.67, 0.311)
    assert z == pytest.approx(0.25053, abs=1e-4)  # the SI quotes 0.28 (docs/model.md)
    assert u0_star(Params(abar=0.67, zeta=z, lam=0.311)) == pytest.approx(0.29, abs=1e-7)
    cal = calibrate(0.461040, 0.29, 0.67)
    assert cal.lam == pytest.approx(0.311, abs=1e-4)
    assert cal.zeta == pytest.approx(z, abs=1e-4)


def test_spike_critical_amplitude_separates_converging_and_diverging_runs():
    from valvectl.sim.spike import critical_amplitude

    u0 = np.array([0.2, 0.26, 0.29])
    tol = 1e-4
    dc = critical_amplitude(u0, P, tol=tol, dt=0.02)
    assert np.all(np.diff(dc) < 0)  # a larger base flow needs a smaller spike
    for u, d in zip(u0, dc, strict=True):
        lo = Noise("spike", 0.0, spike_amp=d - tol)
        hi = Noise("spike", 0.0, spike_amp=d + tol)
        tl = simulate_ensemble(np.array([u]), 1, P, lo, t_max=40 * math.pi, dt=0.02)
        th = simulate_ensemble(np.array([u]), 1, P, hi, t_max=40 * math.pi, dt=0.02)
        assert np.isinf(tl[0, 0]) and np.isfinite(th[0, 0])
    # the rk4 error of Delta_c at dt = 0.02 is below the tolerance (4th order)
    dc_fine = critical_amplitude(u0, P, tol=tol, dt=0.005)
    np.testing.assert_allclose(dc, dc_fine, atol=2 * tol)
    # above U0_star the spike is not needed
    assert critical_amplitude(np.array([0.3]), P)[0] == 0.0
