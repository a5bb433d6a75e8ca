"""Counter-based normals and the OU noise: distribution, independence, dt-invariance."""

from __future__ import annotations

import numpy as np
import pytest

from valvectl.sim import reference as ref
from valvectl.sim.kernel import ou_path
from valvectl.sim.rng import normals


def test_normals_match_the_python_twin_including_the_slow_path():
    # 100000 draws contain ~430 wedge/tail cases (0.43 %) and ~5 beyond the tail start
    # R = 4.04: both engines must agree exactly
    from valvectl.sim.rng import ZIG_R

    key = ref.stream_key(3, 1, 4)
    z_ref = np.array([ref.normal(key, k) for k in range(100000)])
    z = normals(3, 1, 4, 100000)
    assert np.array_equal(z, z_ref)
    assert np.any(np.abs(z) > ZIG_R)  # the tail branch was exercised


def test_normals_have_the_standard_normal_moments():
    n = 2_000_000
    z = np.concatenate([normals(0, 0, r, n // 4) for r in range(4)])
    # Monte Carlo standard errors: mean 1/sqrt(n) = 7e-4, var sqrt(2/n) = 1e-3,
    # 4th moment sqrt(96/n) = 7e-3; 5 sigma bounds
    assert abs(z.mean()) < 5 * 7.1e-4
    assert abs(z.var() - 1) < 5 * 1.0e-3
    assert abs((z**4).mean() - 3) < 5 * 6.9e-3
    # tail probability P(|z| > 3) = 2.70e-3, binomial s.e. 3.7e-5
    assert abs(np.mean(np.abs(z) > 3) - 2.6998e-3) < 5 * 3.7e-5


def test_streams_are_uncorrelated():
    a = normals(0, 0, 0, 200_000)
    b = normals(0, 0, 1, 200_000)
    c = normals(0, 1, 0, 200_000)
    d = normals(1, 0, 0, 200_000)
    # correlation s.e. 1/sqrt(n) = 2.2e-3; 5 sigma
    for x in (b, c, d):
        assert abs(np.corrcoef(a, x)[0, 1]) < 0.011
    assert abs(np.corrcoef(a[:-1], a[1:])[0, 1]) < 0.011


@pytest.mark.parametrize("h", [0.02, 0.2, 1.0])
def test_ou_stationary_variance_and_autocorrelation_do_not_depend_on_dt(h):
    sd, tau_c, T = 0.3, 1.33, 40.0
    n = int(round(T / h))
    paths = np.array([ou_path(5, 0, r, sd, tau_c, h, n) for r in range(4000)])
    # stationary from the start: the variance at t = 0 and at t = T is sd^2
    # (4000 samples: relative s.e. of a variance sqrt(2/4000) = 2.2 %; 5 sigma)
    for col in (0, n // 2, n):
        assert paths[:, col].var() == pytest.approx(sd**2, rel=0.11)
    # autocorrelation at lags ~ tau_c/2, tau_c, 2 tau_c equals exp(-lag/tau_c)
    # (estimator pooled over 4000 x ~n pairs; s.e. < 0.01; tolerance 0.03)
    for lag_tau in (0.6, 1.4, 2.6):
        k = max(1, int(round(lag_tau / h)))
        lag = k * h
        a, b = paths[:, :-k].ravel(), paths[:, k:].ravel()
        rho = np.mean(a * b) / sd**2
        assert rho == pytest.approx(np.exp(-lag / tau_c), abs=0.03)
