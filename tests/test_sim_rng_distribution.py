"""The kernel's normal generator tested as a distribution (issue 12, item 7).

What is tested, on the streams the kernels actually use (``stream_key(seed, iu, run)``,
normal number ``k`` = the ``k``-th normal a trajectory draws; rk4 + OU draws ``2n`` and
``2n + 1`` in step ``n``):

- fast, exact: the distribution the ziggurat *can* produce, computed from its own tables
  and its 22-bit uniform grid, has tail masses P(|z| > c) equal to the normal's to a few
  parts in 1e6 (so the 22-bit uniforms are invisible below ~1e16 draws; docs/model.md);
- slow, Monte Carlo: a KS test against ``scipy.stats.norm`` on 1e7 draws (and on 1e6
  first draws of distinct keys), tail counts beyond 3, 4, 5 (and 6) sigma in 1e8 draws
  within 4 binomial standard errors, a chi-square over 1000 equiprobable bins, and
  correlations between neighbouring keys, lags and the sub-streams. A negative control
  (the ziggurat's rectangles without the wedge/tail correction) must fail the same
  chi-square test, so the test can fail.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from valvectl.sim import rng as R


# --- exact distribution of the generator (fast) ---------------------------------------
def _u_grid_positive() -> np.ndarray:
    """The positive half of the ziggurat's signed uniforms, as ``rng._zig_half`` makes
    them: ``u = 2 (m + 1/2) 2**-22 - 1`` for the 22-bit ``m`` (exact in float64)."""
    m = np.arange(1 << 21, 1 << 22, dtype=np.float64)
    return 2.0 * ((m + 0.5) * 2.0**-22) - 1.0


def exact_tail_masses(cs) -> dict:
    """P(|z| > c) of the distribution the generator produces (not a sample): each of the
    1024 layers x 2**22 uniforms is equally likely; a rectangle point is returned, a wedge
    point with its acceptance probability (else a fresh draw), the base layer's outer
    points go to Marsaglia's tail method (53-bit uniforms: the exact normal tail beyond
    R up to ~2**-53). Float arithmetic as in ``rng.normal_slow``."""
    from scipy.stats import norm

    u = _u_grid_positive()
    j = u.size
    cs = np.asarray(cs, dtype=float)
    above = np.zeros(cs.size)
    acc = 0.0
    n_tail = 0
    for i in range(R.ZIG_C):
        x_i = R.ZIG_X[i]
        nin = int(np.searchsorted(u, R.ZIG_RATIO[i], "left"))  # u < ratio: rectangle
        acc += nin
        if x_i > cs.min():
            x = u[:nin] * x_i
            above += [np.count_nonzero(x > c) for c in cs]
        if i == 0:
            n_tail = j - nin
            continue
        xw = u[nin:] * x_i
        f0 = np.exp(-0.5 * (x_i * x_i - xw * xw))
        f1 = np.exp(-0.5 * (R.ZIG_X[i + 1] * R.ZIG_X[i + 1] - xw * xw))
        p = (1.0 - f0) / (f1 - f0)  # P(f1 + v (f0 - f1) < 1), v uniform
        acc += p.sum()
        above += [p[xw > c].sum() for c in cs]
    total = acc + n_tail
    out = {}
    for k, c in enumerate(cs):
        if c >= R.ZIG_R:
            out[float(c)] = n_tail * norm.sf(c) / norm.sf(R.ZIG_R) / total
        else:
            out[float(c)] = (above[k] + n_tail) / total
    return out


def test_uniform_grid_is_the_generators():
    # the grid above is what rng._zig_half returns (so the exact masses are the kernel's)
    rs = np.random.default_rng(1)
    for h in rs.integers(0, 1 << 32, 200, dtype=np.uint64):
        u, i = R._zig_half(np.uint64(h))
        m = int(h) >> 10
        assert i == int(h) & 0x3FF
        assert u == 2.0 * ((m + 0.5) * 2.0**-22) - 1.0


def test_exact_tail_masses_of_the_22_bit_ziggurat_match_the_normal():
    from scipy.stats import norm

    cs = (3.0, 3.5, 4.0, R.ZIG_R, 5.0, 6.0)
    g = exact_tail_masses(cs)
    for c in cs:
        exact = 2 * norm.sf(c)
        rel = g[c] / exact - 1
        # measured: -4e-8 (3), +3.1e-6 (4), -3.9e-6 (R and beyond): one 22-bit grid point
        # of the base layer is 8.7e-6 of the tail mass; to see 4e-6 at 3 binomial s.e.
        # needs n = 9 / (P rel^2) ~ 1e16 draws
        assert abs(rel) < 1e-5, (c, g[c], exact)
        assert 9.0 / (exact * rel * rel) > 1e15


def test_largest_normal_is_bounded_by_the_53_bit_tail_uniforms():
    # Marsaglia's tail: x = -log(a) / R accepted if -2 log(b) >= x^2; a, b >= 2**-54
    # (53-bit uniforms on the open interval), so |z| <= R + sqrt(2 * 54 ln 2) = 12.69:
    # P(|z| > 12.69) ~ 1e-36, far beyond any ensemble
    from scipy.stats import norm

    z_max = R.ZIG_R + math.sqrt(2 * 54 * math.log(2))
    assert 12.6 < z_max < 12.7
    assert 2 * norm.sf(z_max) < 1e-35
    # the smallest uniform the tail can use
    assert R._unit(np.uint64(0)) == 2.0**-54


# --- Monte Carlo tests on the kernel's streams (slow) ---------------------------------
def _drivers():
    from numba import njit

    zx = R.ZIG_X
    normal, stream_key, word = R.normal, R.stream_key, R.word
    zig_half = R._zig_half
    inv_sqrt2 = 1.0 / math.sqrt(2.0)

    @njit
    def tails_and_bins(seed, n_keys, n_per_key, thresholds, n_bins, mode):
        """Counts of |z| > thresholds, of z > 0 beyond them, and of the ``n_bins``
        equiprobable bins of Phi(z), over the first ``n_per_key`` normals of keys
        ``(seed, 0, run)``. ``mode`` 0: the kernel's normal(); 1: negative control
        (the ziggurat's fast path ``u X[i]`` always, no wedge/tail correction)."""
        nt = thresholds.shape[0]
        cnt = np.zeros(nt, dtype=np.int64)
        cnt_pos = np.zeros(nt, dtype=np.int64)
        bins = np.zeros(n_bins, dtype=np.int64)
        for r in range(n_keys):
            key = stream_key(seed, 0, r)
            for k in range(n_per_key):
                if mode == 0:
                    z = normal(key, np.uint64(k))
                else:
                    w = word(key, np.uint64(k >> 1))
                    h = (w >> np.uint64(32)) if (k & 1) else (w & np.uint64(0xFFFFFFFF))
                    u, i = zig_half(h)
                    z = u * zx[i]
                a = abs(z)
                for t in range(nt):
                    if a > thresholds[t]:
                        cnt[t] += 1
                        if z > 0:
                            cnt_pos[t] += 1
                p = 0.5 * math.erfc(-z * inv_sqrt2)
                b = int(p * n_bins)
                if b >= n_bins:
                    b = n_bins - 1
                bins[b] += 1
        return cnt, cnt_pos, bins

    @njit
    def lanes_path_equals_normal(seed, n_keys, n_pairs):
        """The rk4 lanes kernel's normals (fast pair from the Weyl state + slow patch)
        equal ``normal(key, k)``; returns the number of mismatches and of slow cases."""
        bad = 0
        slow = 0
        for r in range(n_keys):
            key = stream_key(seed, 0, r)
            weyl = key + R.GAMMA
            for m in range(n_pairs):
                z1, ok1, z2, ok2 = R.normal_pair_fast_weyl(weyl)
                weyl += R.GAMMA
                k = np.uint64(2 * m)
                if not ok1:
                    z1 = R.normal_slow(key, k)
                    slow += 1
                if not ok2:
                    z2 = R.normal_slow(key, k + np.uint64(1))
                    slow += 1
                bad += (z1 != normal(key, k)) + (z2 != normal(key, k + np.uint64(1)))
        return bad, slow

    @njit
    def correlations(n, lags):
        """Sample correlations of z (and of |z|) between pairs of streams / draws, over
        ``n`` pairs each: neighbouring runs, U0 indices and seeds at the same counter,
        lags within a stream, and the initial / quenched sub-stream draws against the
        first normal of the same run (over n runs)."""
        nl = lags.shape[0]
        npair = 3 + nl + 2
        sx = np.zeros(npair)
        sy = np.zeros(npair)
        sxx = np.zeros(npair)
        syy = np.zeros(npair)
        sxy = np.zeros(npair)
        ax = np.zeros(npair)
        ay = np.zeros(npair)
        axx = np.zeros(npair)
        ayy = np.zeros(npair)
        axy = np.zeros(npair)
        m = np.zeros(npair)
        n_keys = 100
        per = n // n_keys
        for r in range(n_keys):
            k0 = stream_key(7, 3, r)
            kr = stream_key(7, 3, r + 1)
            ki = stream_key(7, 4, r)
            ks = stream_key(8, 3, r)
            for k in range(per):
                c = np.uint64(k)
                z0 = normal(k0, c)
                others = (normal(kr, c), normal(ki, c), normal(ks, c))
                for p in range(3):
                    x, y = z0, others[p]
                    sx[p] += x
                    sy[p] += y
                    sxx[p] += x * x
                    syy[p] += y * y
                    sxy[p] += x * y
                    ax[p] += abs(x)
                    ay[p] += abs(y)
                    axx[p] += x * x
                    ayy[p] += y * y
                    axy[p] += abs(x) * abs(y)
                    m[p] += 1
                for t in range(nl):
                    p = 3 + t
                    y = normal(k0, c + np.uint64(lags[t]))
                    x = z0
                    sx[p] += x
                    sy[p] += y
                    sxx[p] += x * x
                    syy[p] += y * y
                    sxy[p] += x * y
                    ax[p] += abs(x)
                    ay[p] += abs(y)
                    axx[p] += x * x
                    ayy[p] += y * y
                    axy[p] += abs(x) * abs(y)
                    m[p] += 1
        for r in range(n):
            key = stream_key(9, 0, r)
            z0 = normal(key, np.uint64(0))
            for q in range(2):
                p = 3 + nl + q
                y = R.initial_normal(key) if q == 0 else R.quenched_normal(key)
                x = z0
                sx[p] += x
                sy[p] += y
                sxx[p] += x * x
                syy[p] += y * y
                sxy[p] += x * y
                ax[p] += abs(x)
                ay[p] += abs(y)
                axx[p] += x * x
                ayy[p] += y * y
                axy[p] += abs(x) * abs(y)
                m[p] += 1
        rho = np.empty(npair)
        rho_abs = np.empty(npair)
        for p in range(npair):
            vx = sxx[p] / m[p] - (sx[p] / m[p]) ** 2
            vy = syy[p] / m[p] - (sy[p] / m[p]) ** 2
            rho[p] = (sxy[p] / m[p] - sx[p] / m[p] * sy[p] / m[p]) / math.sqrt(vx * vy)
            wx = axx[p] / m[p] - (ax[p] / m[p]) ** 2
            wy = ayy[p] / m[p] - (ay[p] / m[p]) ** 2
            rho_abs[p] = (axy[p] / m[p] - ax[p] / m[p] * ay[p] / m[p]) / math.sqrt(wx * wy)
        return rho, rho_abs, m

    @njit
    def first_draws(seed, n):
        out = np.empty(n)
        for r in range(n):
            out[r] = normal(stream_key(seed, 0, r), np.uint64(0))
        return out

    return tails_and_bins, lanes_path_equals_normal, correlations, first_draws


@pytest.fixture(scope="module")
def drivers():
    return _drivers()


@pytest.mark.slow
def test_normals_pass_ks_against_scipy_norm_at_1e7_draws(drivers):
    from scipy import stats

    # 10 streams x 1e6: the first 1e6 normals a trajectory would draw (5e5 rk4 steps)
    z = np.concatenate([R.normals(0, 0, r, 1_000_000) for r in range(10)])
    res = stats.kstest(z, stats.norm.cdf)
    # KS statistic's scale at n = 1e7: 1.36 / sqrt(n) = 4.3e-4 is the 5 % critical value
    assert res.pvalue > 1e-3, res  # measured: D = 3.0e-4, p = 0.34
    # the first normal of 1e6 distinct keys (the key hashing, across runs)
    res1 = stats.kstest(drivers[3](11, 1_000_000), stats.norm.cdf)
    assert res1.pvalue > 1e-3, res1  # measured: p = 0.30
    # the lanes kernel's fast/slow split gives exactly these numbers
    bad, slow = drivers[1](0, 4, 250_000)
    assert bad == 0 and slow > 0.004 * 2e6


def _tail_violations(cnt, cnt_pos, n, th) -> list:
    """Tail counts outside 4 binomial s.e. of ``n P(|z| > c)`` (or, where fewer than 20
    are expected, a count of 4 or more where P(Poisson(mu) >= 4) < 1e-4), and sign
    splits outside 4 s.e. of binomial(count, 1/2)."""
    from scipy import stats

    bad = []
    for t, c in enumerate(th):
        p = 2 * stats.norm.sf(c)
        mu, se = n * p, math.sqrt(n * p * (1 - p))
        if mu > 20:
            if abs(cnt[t] - mu) >= 4 * se:
                bad.append((float(c), int(cnt[t]), mu, se))
            if abs(cnt_pos[t] - cnt[t] / 2) >= 4 * math.sqrt(cnt[t] / 4):
                bad.append((float(c), "sign", int(cnt_pos[t]), int(cnt[t])))
        elif cnt[t] >= 4:
            bad.append((float(c), int(cnt[t]), mu))
    return bad


@pytest.mark.slow
def test_tail_frequencies_at_3_4_5_sigma_within_binomial_errors(drivers):
    from scipy import stats

    tails_and_bins = drivers[0]
    n_keys, per = 100, 1_000_000
    n = n_keys * per  # 1e8 draws
    th = np.array([3.0, 4.0, R.ZIG_R, 4.5, 5.0, 6.0])
    cnt, cnt_pos, bins = tails_and_bins(2, n_keys, per, th, 1000, 0)
    # expected counts n P(|z| > c) and binomial s.e. sqrt(n P (1 - P)):
    #   3 sigma: 269 980 +- 519;  4 sigma: 6 334 +- 80;  R = 4.04: 5 371 +- 73;
    #   4.5 sigma: 680 +- 26;  5 sigma: 57.3 +- 7.6;  6 sigma: 0.197 (Poisson: < 4)
    # tolerance: 4 s.e. (false alarm ~6e-5 per count); each sign gets half (4 s.e.)
    # measured (seed 2): 269 516, 6 271, 5 329, 54 (5 sigma), 0 (6 sigma): all within 1 s.e.
    assert _tail_violations(cnt, cnt_pos, n, th) == []
    # 1000 equiprobable bins of Phi(z) (expected 1e5 each): chi-square
    chi2 = float(((bins - n / 1000) ** 2).sum() / (n / 1000))
    p_chi2 = stats.chi2.sf(chi2, 999)
    assert p_chi2 > 1e-3, (chi2, p_chi2)  # measured: chi2 = 930, p = 0.94
    # negative control (the test can fail): the ziggurat's rectangles without the
    # wedge / tail correction: on 1e7 draws 28 419 beyond 3 sigma (26 998 +- 164
    # expected), 735 beyond 4 (633 +- 25) and none beyond X[0] = 4.27 (68 +- 8 beyond
    # 4.5): flagged
    cb, cpb, _ = tails_and_bins(2, 10, 1_000_000, th, 1000, 1)
    bad = _tail_violations(cb, cpb, 10_000_000, th)
    assert {3.0, 4.0, 4.5} <= {b[0] for b in bad}, bad


@pytest.mark.slow
def test_normals_are_independent_across_keys_lags_and_sub_streams(drivers):
    correlations = drivers[2]
    lags = np.array([1, 2, 3, 64, 1000])
    n = 10_000_000
    rho, rho_abs, m = correlations(n, lags)
    # pairs: (run, run + 1), (iu, iu + 1), (seed, seed + 1) at the same counter; lags
    # 1 (the other half of the same 64-bit word for even k), 2, 3, 64, 1000 within a
    # stream; over 1e7 pairs each, s.e. 1 / sqrt(n) = 3.2e-4 for z and for |z|
    # (then initial / quenched sub-stream vs the run's normal 0, over 1e7 runs)
    for p in range(rho.size):
        se = 1.0 / math.sqrt(m[p])
        assert abs(rho[p]) < 5 * se, (p, rho[p], se)
        assert abs(rho_abs[p]) < 5 * se, (p, rho_abs[p], se)
