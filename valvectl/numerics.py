"""Small numerical routines in plain Python (no SciPy import): a bracketing root finder
and a bisection, the normal and Student-t quantiles, and scipy.signal.find_peaks'
``height``/``distance`` selection.

They exist so that the light commands (``threshold``, ``calibrate``, ``fit-c``) start
without SciPy (~0.4-0.8 s of imports that pull scipy.linalg); tests/test_numerics.py
checks each against SciPy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from statistics import NormalDist

import numpy as np


def brentq(
    g: Callable[[float], float],
    a: float,
    b: float,
    *,
    xtol: float = 2e-12,
    rtol: float = 8.881784197001252e-16,
    maxiter: int = 100,
) -> float:
    """A root of ``g`` in ``[a, b]`` (a sign change, or a zero at an end) by Brent's
    method (inverse quadratic interpolation / secant / bisection, as in SciPy's
    ``brentq``)."""
    fa, fb = g(a), g(b)
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    if (fa > 0.0) == (fb > 0.0):
        raise ValueError("f(a) and f(b) must have different signs")
    xpre, xcur, fpre, fcur = a, b, fa, fb
    xblk = fblk = spre = scur = 0.0
    for _ in range(maxiter):
        if fpre != 0.0 and fcur != 0.0 and (fpre > 0.0) != (fcur > 0.0):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = 0.5 * (xtol + rtol * abs(xcur))
        sbis = 0.5 * (xblk - xcur)
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # secant
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # inverse quadratic interpolation
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):
                spre, scur = scur, stry  # accept the interpolation
            else:
                spre, scur = sbis, sbis  # bisect
        else:
            spre, scur = sbis, sbis
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0 else -delta)
        fcur = g(xcur)
    return xcur


def bisect(
    pred: Callable[[float], bool],
    lo: float,
    hi: float,
    *,
    tol: float = 0.0,
    max_iter: int | None = None,
) -> tuple[float, float]:
    """The bracket ``(lo, hi)`` of the point where ``pred`` turns true (false at ``lo``,
    true at ``hi``, monotone between; neither end is evaluated), halved at its midpoint
    while ``hi - lo > tol`` and at most ``max_iter`` times, and no further once the
    midpoint is no longer strictly inside (the float resolution: a ``tol`` below it
    ends there instead of looping)."""
    n = 0
    while hi - lo > tol and (max_iter is None or n < max_iter):
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        if pred(mid):
            hi = mid
        else:
            lo = mid
        n += 1
    return lo, hi


def norm_ppf(q: float) -> float:
    """Quantile of the standard normal (``statistics.NormalDist``, Wichura's AS241:
    ~1e-16 relative)."""
    return NormalDist().inv_cdf(q)


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the regularised incomplete beta (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 10_000):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        de = d * c
        h *= de
        if abs(de - 1.0) < 1e-16:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """Regularised incomplete beta ``I_x(a, b)`` (continued fraction, ~1e-15)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    lbt = (
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    )
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(lbt) * _betacf(a, b, x) / a
    return 1.0 - math.exp(lbt) * _betacf(b, a, 1.0 - x) / b


def t_sf(t: float, dof: float) -> float:
    """Survival function ``P(T > t)`` of Student's t for ``t >= 0``."""
    return 0.5 * betainc(0.5 * dof, 0.5, dof / (dof + t * t))


def t_ppf(q: float, dof: float) -> float:
    """Quantile of Student's t with ``dof`` degrees of freedom (``dof > 0``, ``0 < q <
    1``): the root of the survival function, bracketed and solved by :func:`brentq`
    (~1e-13 relative; ~1e-10 at dof ~ 1e5, where the log-beta function cancels)."""
    if not 0.0 < q < 1.0:
        raise ValueError(f"q must be in (0, 1) (got {q})")
    if not dof > 0:
        raise ValueError(f"dof must be > 0 (got {dof})")
    if q == 0.5:
        return 0.0
    if q < 0.5:
        return -t_ppf(1.0 - q, dof)
    p = 1.0 - q
    hi = max(1.0, 2.0 * norm_ppf(q))
    while t_sf(hi, dof) > p:
        hi *= 2.0
    return brentq(lambda t: t_sf(t, dof) - p, 0.0, hi, xtol=1e-300, rtol=4e-16)


def find_peaks(
    x: np.ndarray, *, height: float | None = None, distance: float | None = None
) -> np.ndarray:
    """Indices of the local maxima of ``x`` as ``scipy.signal.find_peaks(x,
    height=height, distance=distance)[0]`` finds them: a flat peak (plateau) counts once,
    at its middle (the left one of two middles); then peaks lower than ``height`` are
    dropped; then, from the highest down, every peak closer than ``distance`` samples to
    a kept one is dropped (ties in height ordered by ``np.argsort``, as SciPy does)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 3:
        return np.zeros(0, dtype=np.intp)
    # runs of equal values: [start, end]
    change = np.flatnonzero(x[1:] != x[:-1]) + 1
    start = np.concatenate(([0], change))
    end = np.concatenate((change - 1, [n - 1]))
    ok = (start > 0) & (end < n - 1)
    s, e = start[ok], end[ok]
    peak = (x[s - 1] < x[s]) & (x[e + 1] < x[s])
    peaks = ((s[peak] + e[peak]) // 2).astype(np.intp)
    if height is not None:
        peaks = peaks[height <= x[peaks]]
    if distance is not None and peaks.size > 1:
        if not distance >= 1:
            raise ValueError("distance must be >= 1")
        d = math.ceil(distance)
        keep = np.ones(peaks.size, dtype=bool)
        order = np.argsort(x[peaks])
        for i in range(peaks.size - 1, -1, -1):
            j = order[i]
            if not keep[j]:
                continue
            k = j - 1
            while k >= 0 and peaks[j] - peaks[k] < d:
                keep[k] = False
                k -= 1
            k = j + 1
            while k < peaks.size and peaks[k] - peaks[j] < d:
                keep[k] = False
                k += 1
        peaks = peaks[keep]
    return peaks
