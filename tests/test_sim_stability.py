"""Stability: no NaN / overflow / warnings over U0 in [0, 3], sigma in [0, 1], dt <= 0.2;
a dt too large for the scheme is refused with a clear message.

pytest runs with warnings as errors, so any RuntimeWarning fails these tests.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from valvectl.sim import Noise, Params, simulate_ensemble
from valvectl.sim.ensemble import DEFAULT_DT, validate
from valvectl.sim.stepcheck import max_dt

P = Params()
TMAX = 40 * math.pi
U0 = np.array([0.0, 0.1, 0.29, 0.5, 1.0, 2.0, 3.0])


@pytest.mark.parametrize("method", ["rk4", "heun", "euler"])
@pytest.mark.parametrize("kind", ["ou", "white", "none"])
@pytest.mark.parametrize("sigma", [0.0, 0.3, 1.0])
@pytest.mark.parametrize("dt", [0.01, 0.05, 0.1, 0.2])
def test_no_nan_or_refusal_over_the_whole_range(method, kind, sigma, dt):
    nz = Noise(kind=kind, sigma=sigma)
    try:
        validate(U0, 8, P, nz, t_max=TMAX, dt=dt, x_div=1.0, seed=0, method=method)
    except ValueError as exc:
        assert "too large" in str(exc) and "--dt" in str(exc)
        return
    tw = simulate_ensemble(U0, 8, P, nz, t_max=TMAX, dt=dt, method=method)
    assert not np.any(np.isnan(tw))
    assert np.all((tw > 0) | (U0[:, None] == 0))
    assert np.all(np.isinf(tw[0]))  # U0 = 0: nothing moves


def test_default_dt_is_accepted_over_the_whole_range():
    # the default must not refuse the contract's range (rk4 limit at U0 = 3, sigma = 1)
    assert max_dt("rk4", P, 3.0 * (1 + 3 * 1.0), 1.0) >= DEFAULT_DT
    tw = simulate_ensemble(U0, 50, P, Noise(sigma=1.0), t_max=TMAX)
    assert np.isfinite(tw[1:]).all() or not np.isnan(tw).any()


def test_too_large_dt_is_refused_with_the_limit_in_the_message():
    with pytest.raises(ValueError, match=r"dt = 0.5 is too large .* dt must be <="):
        simulate_ensemble(np.array([0.3]), 4, P, Noise(), t_max=TMAX, dt=0.5)
    with pytest.raises(ValueError, match="--method rk4"):
        simulate_ensemble(np.array([0.3]), 4, P, Noise(), t_max=TMAX, dt=0.1, method="euler")


def test_accepted_coarse_steps_still_give_accurate_noise_free_times():
    # where dt = 0.2 is accepted (rk4, no noise), the waiting time is within 2.5 % of a
    # step of the converged one, even at U0 = 3 where the run diverges within ~2 steps
    # (measured: 1.8e-3): the step check does not let "wrong numbers" through
    from valvectl.sim import laminar_wait

    u0 = np.array([0.3, 0.5, 1.0, 2.0, 3.0])
    a = laminar_wait(u0, P, t_max=TMAX, dt=0.2)
    b = laminar_wait(u0, P, t_max=TMAX, dt=0.002)
    np.testing.assert_allclose(a, b, rtol=0, atol=0.025 * 0.2)


def test_dt_beyond_half_the_ou_correlation_time_is_refused():
    # the schemes sample Xi at t, t + dt/2, t + dt: with dt >> tau_c the integrated noise
    # is inflated ~dt/(4 tau_c), so such steps are refused (limit dt <= tau_c/2)
    with pytest.raises(ValueError, match=r"tau_c = 0.001.*dt must be <= 0.0005"):
        simulate_ensemble(np.array([0.28]), 4, P, Noise("ou", 0.3, 1e-3), t_max=TMAX)
    simulate_ensemble(np.array([0.28]), 4, P, Noise("ou", 0.3, 0.1), t_max=TMAX, dt=0.05)
    # no noise amplitude, no constraint
    simulate_ensemble(np.array([0.28]), 4, P, Noise("ou", 0.0, 1e-3), t_max=TMAX)
