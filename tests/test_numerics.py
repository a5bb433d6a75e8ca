"""valvectl.numerics (plain-Python stand-ins that keep SciPy out of the light commands)
against SciPy itself."""

from __future__ import annotations

import math

import numpy as np
import pytest

from valvectl.numerics import betainc, brentq, find_peaks, norm_ppf, t_ppf


@pytest.mark.parametrize("dof", [1, 2, 3, 4.5, 9, 19, 30, 100, 1000, 1e5])
@pytest.mark.parametrize("q", [0.5, 0.6, 0.8, 0.9, 0.95, 0.975, 0.995, 0.9995, 0.025])
def test_t_ppf_matches_scipy(q, dof):
    from scipy import stats

    # ~1e-13 relative: both are converged to near rounding; at very large dof the
    # lgamma(a + 1/2) - lgamma(a) of the beta function cancels ~10 digits (1e-10)
    rel = 1e-11 if dof < 1e4 else 1e-9
    assert t_ppf(q, dof) == pytest.approx(float(stats.t.ppf(q, dof)), rel=rel, abs=1e-14)


@pytest.mark.parametrize("q", [1e-10, 0.01, 0.025, 0.3, 0.5, 0.84, 0.975, 1 - 1e-10])
def test_norm_ppf_matches_scipy(q):
    from scipy import stats

    assert norm_ppf(q) == pytest.approx(float(stats.norm.ppf(q)), rel=1e-13, abs=1e-15)


@pytest.mark.parametrize("a, b", [(0.5, 0.5), (2.0, 0.5), (50.0, 0.5), (3.0, 7.0)])
def test_betainc_matches_scipy(a, b):
    from scipy import special

    x = np.linspace(0.0, 1.0, 41)
    ours = [betainc(a, b, float(v)) for v in x]
    np.testing.assert_allclose(ours, special.betainc(a, b, x), rtol=1e-12, atol=1e-15)


def test_brentq_finds_roots_to_the_requested_tolerance():
    r = brentq(lambda t: math.cos(t) - t, 0.0, 1.0, xtol=1e-15)
    assert r == pytest.approx(0.7390851332151607, abs=2e-15)
    assert brentq(lambda t: t - 2.0, 2.0, 3.0) == 2.0  # a zero at an end


@pytest.mark.parametrize("seed", range(6))
def test_find_peaks_matches_scipy(seed):
    from scipy.signal import find_peaks as sp_find_peaks

    rng = np.random.default_rng(seed)
    n = 3000
    x = np.abs(np.cumsum(rng.normal(size=n)) * 0.05 + rng.normal(size=n) * 0.2)
    # plateaus, ties and NaN-free flat stretches, as a rolling median makes them
    x = np.round(x, 1)
    x[100:140] = x[100]
    for height in (None, 0.1, 0.5):
        for distance in (None, 1, 5, 37.5):
            ours = find_peaks(x, height=height, distance=distance)
            ref = sp_find_peaks(x, height=height, distance=distance)[0]
            np.testing.assert_array_equal(ours, ref)


def test_find_peaks_edges():
    assert find_peaks(np.array([1.0, 2.0])).size == 0
    np.testing.assert_array_equal(find_peaks(np.array([0, 1, 1, 0, 2, 2, 2, 3.0])), [1])
    with pytest.raises(ValueError):
        find_peaks(np.array([0, 1, 0, 1, 0.0]), distance=0.5)


def test_bisect_brackets_a_closed_form_and_stops_at_float_resolution():
    from valvectl.numerics import bisect

    lo, hi = bisect(lambda x: x * x >= 2.0, 0.0, 2.0, tol=1e-12)
    assert hi - lo <= 1e-12 and lo < math.sqrt(2.0) <= hi
    # 10 halvings of [0, 2]: width 2 / 2**10 exactly, still bracketing
    lo, hi = bisect(lambda x: x * x >= 2.0, 0.0, 2.0, max_iter=10)
    assert hi - lo == 2.0 / 1024 and lo * lo < 2.0 <= hi * hi
    # tol 0 (below the float resolution) ends at adjacent floats instead of looping
    lo, hi = bisect(lambda x: x * x >= 2.0, 0.0, 2.0)
    assert hi == np.nextafter(lo, np.inf) and lo * lo < 2.0 <= hi * hi
    # decreasing predicates are bisected through their negation (as zeta_from_u0_star)
    lo, hi = bisect(lambda x: not math.exp(-x) > 0.25, 0.0, 5.0, tol=1e-13)
    assert lo <= math.log(4.0) <= hi and hi - lo <= 1e-13
