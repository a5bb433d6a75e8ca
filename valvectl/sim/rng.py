"""Counter-based random numbers for the kernels (numba).

Each trajectory owns a stream identified by ``(seed, U0 index, run index)``. Its n-th
64-bit word is ``mix64(key + (n + 1) * GAMMA)`` (SplitMix64 output function applied to a
Weyl sequence, keyed by a hash of the triple). The value depends only on the triple and
the counter ``n`` — never on how trajectories are split among threads, processes or
chunks — so ensembles are bit-identical on any number of workers.

Normal deviates: Marsaglia-Tsang ziggurat (1024 layers; Doornik's ZIGNOR form). Normal
number ``k`` of a stream uses 32 bits, half ``k & 1`` of word ``k >> 1`` (as in Marsaglia
and Tsang's original 32-bit RNOR): 10 bits choose the layer, the other 22 give the
uniform (a grid of 2**-22 of each layer's width: immaterial for these ensembles). About
99.6 % of draws are accepted without any transcendental function (1024 rather than 128
or 256 layers: the rare slow path cost ~25 % of the OU step at 256). The rare rest (tail:
Marsaglia's method; wedges; rejections) draws from a sub-stream keyed by ``(key, k)``, so
normal ``k`` is a pure function of ``(key, k)``: kernels compute the fast path for many
streams at once (vectorised) and patch the rare misses.

``np.random`` is not used anywhere in the kernel path.

numba's cache alone would not notice changes here in the kernels that inline these
functions (``kernel.py``): :mod:`valvectl._numba_cache` keys the cache folder by the
sources of both.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import valvectl._numba_cache  # noqa: F401  (keyed cache folder; before any cache=True)

GAMMA = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_MASK_LAYER = np.uint64(0x3FF)
_K_U0 = np.uint64(0xD1B54A32D192ED03)
_K_RUN = np.uint64(0x8CB92BA72F3D8DD7)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53

# --- ziggurat tables (C = 1024 layers) -----------------------------------------------
# R (start of the tail) and V (area of every layer) solve the equal-area recursion so that
# the top layer ends at x = 0 (brentq, reproduces Marsaglia & Tsang's 128/256 constants).
ZIG_C = 1024
ZIG_R = 4.038849846109504
ZIG_V = 0.0012263246463530893


def _zig_tables() -> tuple[np.ndarray, np.ndarray]:
    x = np.zeros(ZIG_C + 1)
    f = math.exp(-0.5 * ZIG_R * ZIG_R)
    x[0] = ZIG_V / f
    x[1] = ZIG_R
    x[ZIG_C] = 0.0
    for i in range(2, ZIG_C):
        x[i] = math.sqrt(-2.0 * math.log(ZIG_V / x[i - 1] + f))
        f = math.exp(-0.5 * x[i] * x[i])
    r = np.zeros(ZIG_C)
    for i in range(ZIG_C):
        r[i] = x[i + 1] / x[i]
    return x, r


ZIG_X, ZIG_RATIO = _zig_tables()


@njit(cache=True, inline="always")
def mix64(z):
    """SplitMix64 finaliser (a bijection of uint64 with good avalanche)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True)
def stream_key(seed, iu, run):
    """Key of the stream for trajectory ``(seed, iu, run)`` (all non-negative ints)."""
    k = mix64(np.uint64(seed) * GAMMA + _K_U0)
    k = mix64(k ^ (np.uint64(iu) * _K_U0 + GAMMA))
    k = mix64(k ^ (np.uint64(run) * _K_RUN + _K_U0))
    return k


@njit(cache=True, inline="always")
def word(key, ctr):
    """The ``ctr``-th 64-bit word of stream ``key``."""
    return mix64(key + (ctr + np.uint64(1)) * GAMMA)


_K_SUB = np.uint64(0xA0761D6478BD642F)
_K_INIT = np.uint64(0xE7037ED1A0B428DB)
_K_QUENCH = np.uint64(0x589965CC75374CC3)
_S32 = np.uint64(32)
_S10 = np.uint64(10)
_MASK32 = np.uint64(0xFFFFFFFF)
_INV22 = 1.0 / 4194304.0  # 2**-22


@njit(cache=True, inline="always")
def _unit(w):
    """Top 53 bits of ``w`` -> uniform on the open interval (0, 1)."""
    return (np.float64(w >> _S11) + 0.5) * _INV53


@njit(cache=True, inline="always")
def _zig_half(h):
    """Ziggurat fast path from 32 random bits ``h``: bits 0-9 pick the layer, bits 10-31
    (22 bits, disjoint from the index as in Doornik's ZIGNOR) give the signed uniform."""
    u = 2.0 * ((np.float64(h >> _S10) + 0.5) * _INV22) - 1.0
    i = np.int64(h & _MASK_LAYER)
    return u, i


@njit(cache=True, inline="always")
def normal_pair_fast(key, m):
    """Fast path for normals ``2m`` and ``2m + 1`` (low / high half of word ``m``).

    Returns ``(z0, ok0, z1, ok1)``; where ``ok`` is False (~0.4 % each) use
    :func:`normal_slow`. Branch-free, so loops over many streams vectorise.
    """
    w = word(key, m)
    u0, i0 = _zig_half(w & _MASK32)
    u1, i1 = _zig_half(w >> _S32)
    return (u0 * ZIG_X[i0], abs(u0) < ZIG_RATIO[i0], u1 * ZIG_X[i1], abs(u1) < ZIG_RATIO[i1])


@njit(cache=True, inline="always")
def normal_pair_fast_weyl(weyl):
    """:func:`normal_pair_fast` from the Weyl state ``weyl = key + (m + 1) * GAMMA``
    (lets a loop advance ``weyl += GAMMA`` instead of multiplying; same numbers)."""
    w = mix64(weyl)
    u0, i0 = _zig_half(w & _MASK32)
    u1, i1 = _zig_half(w >> _S32)
    return (u0 * ZIG_X[i0], abs(u0) < ZIG_RATIO[i0], u1 * ZIG_X[i1], abs(u1) < ZIG_RATIO[i1])


@njit(cache=True)
def normal_slow(key, k):
    """Full ziggurat for normal number ``k`` (tail / wedge / rejection). Extra uniforms
    come from a sub-stream keyed by ``(key, k)``, so normal ``k`` stays a pure function
    of ``(key, k)`` whatever happened to the other normals."""
    w = word(key, k >> np.uint64(1))
    h = (w >> _S32) if (k & np.uint64(1)) else (w & _MASK32)
    u, i = _zig_half(h)
    sub = mix64(key ^ mix64(k * GAMMA + _K_SUB))
    j = np.uint64(0)
    one = np.uint64(1)
    while True:
        if abs(u) < ZIG_RATIO[i]:
            return u * ZIG_X[i]
        if i == 0:
            # Marsaglia's tail method beyond ZIG_R
            while True:
                a = _unit(word(sub, j))
                b = _unit(word(sub, j + one))
                j += np.uint64(2)
                xt = math.log(a) / ZIG_R
                yt = math.log(b)
                if -2.0 * yt >= xt * xt:
                    break
            if u < 0.0:
                return xt - ZIG_R
            return ZIG_R - xt
        x = u * ZIG_X[i]
        f0 = math.exp(-0.5 * (ZIG_X[i] * ZIG_X[i] - x * x))
        f1 = math.exp(-0.5 * (ZIG_X[i + 1] * ZIG_X[i + 1] - x * x))
        v = _unit(word(sub, j))
        j += one
        if f1 + v * (f0 - f1) < 1.0:
            return x
        w = word(sub, j)
        j += one
        u, i = _zig_half(w & _MASK32)


@njit(cache=True)
def normal(key, k):
    """Standard normal number ``k`` (uint64) of stream ``key``: a pure function of
    ``(key, k)`` (half ``k & 1`` of word ``k >> 1``)."""
    w = word(key, k >> np.uint64(1))
    h = (w >> _S32) if (k & np.uint64(1)) else (w & _MASK32)
    u, i = _zig_half(h)
    if abs(u) < ZIG_RATIO[i]:
        return u * ZIG_X[i]
    return normal_slow(key, k)


@njit(cache=True)
def initial_normal(key):
    """The normal used for a trajectory's stationary initial noise (its own sub-stream,
    so that sub-step ``k`` of the noise path uses normal ``k`` of the main stream)."""
    return normal(mix64(key ^ _K_INIT), np.uint64(0))


@njit(cache=True)
def quenched_normal(key):
    """The normal of a trajectory's quenched (per-run) offset: its own sub-stream, so
    ``quenched+ou`` leaves the OU path (initial and sub-step normals) untouched."""
    return normal(mix64(key ^ _K_QUENCH), np.uint64(0))


@njit(cache=True)
def normals(seed, iu, run, n):
    """Normals ``0 .. n-1`` of the stream of trajectory ``(seed, iu, run)``."""
    key = stream_key(seed, iu, run)
    out = np.empty(n)
    for k in range(n):
        out[k] = normal(key, np.uint64(k))
    return out
