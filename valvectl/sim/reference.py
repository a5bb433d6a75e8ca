"""Plain-Python twin of the compiled kernel (slow; used by the tests).

Same streams, same ziggurat, same step formulas and the same order of floating-point
operations as :mod:`valvectl.sim.kernel` and :mod:`valvectl.sim.rng`, written
independently with Python integers (explicit ``& MASK64``) and ``math``. The test suite
demands that both engines agree.
"""

from __future__ import annotations

import math

from valvectl.sim.rng import ZIG_R, ZIG_RATIO, ZIG_X

MASK64 = (1 << 64) - 1
GAMMA = 0x9E3779B97F4A7C15
M1, M2 = 0xBF58476D1CE4E5B9, 0x94D049BB133111EB
K_U0, K_RUN = 0xD1B54A32D192ED03, 0x8CB92BA72F3D8DD7
K_SUB, K_INIT = 0xA0761D6478BD642F, 0xE7037ED1A0B428DB
K_QUENCH = 0x589965CC75374CC3
_X = [float(v) for v in ZIG_X]
_R = [float(v) for v in ZIG_RATIO]
METHOD_CODE = {"euler": 0, "heun": 1, "rk4": 2}


def mix64(z: int) -> int:
    z &= MASK64
    z = ((z ^ (z >> 30)) * M1) & MASK64
    z = ((z ^ (z >> 27)) * M2) & MASK64
    return z ^ (z >> 31)


def stream_key(seed: int, iu: int, run: int) -> int:
    k = mix64(seed * GAMMA + K_U0)
    k = mix64(k ^ ((iu * K_U0 + GAMMA) & MASK64))
    return mix64(k ^ ((run * K_RUN + K_U0) & MASK64))


def word(key: int, ctr: int) -> int:
    return mix64(key + (ctr + 1) * GAMMA)


def _unit(w: int) -> float:
    return (float(w >> 11) + 0.5) * (1.0 / 9007199254740992.0)


def _half(h: int) -> tuple[float, int]:
    return 2.0 * ((float(h >> 10) + 0.5) * (1.0 / 4194304.0)) - 1.0, h & 0x3FF


def normal(key: int, k: int) -> float:
    w = word(key, k >> 1)
    h = (w >> 32) if (k & 1) else (w & 0xFFFFFFFF)
    u, i = _half(h)
    if abs(u) < _R[i]:
        return u * _X[i]
    sub = mix64(key ^ mix64(k * GAMMA + K_SUB))
    j = 0
    while True:
        if abs(u) < _R[i]:
            return u * _X[i]
        if i == 0:
            while True:
                a = _unit(word(sub, j))
                b = _unit(word(sub, j + 1))
                j += 2
                xt = math.log(a) / ZIG_R
                yt = math.log(b)
                if -2.0 * yt >= xt * xt:
                    break
            return xt - ZIG_R if u < 0.0 else ZIG_R - xt
        x = u * _X[i]
        f0 = math.exp(-0.5 * (_X[i] * _X[i] - x * x))
        f1 = math.exp(-0.5 * (_X[i + 1] * _X[i + 1] - x * x))
        v = _unit(word(sub, j))
        j += 1
        if f1 + v * (f0 - f1) < 1.0:
            return x
        w = word(sub, j)
        j += 1
        u, i = _half(w & 0xFFFFFFFF)


def initial_normal(key: int) -> float:
    return normal(mix64(key ^ K_INIT), 0)


def quenched_normal(key: int) -> float:
    return normal(mix64(key ^ K_QUENCH), 0)


def accel(x, y, u, two_zeta, inv_lam, abar):
    return (u - two_zeta) * y + x * x * inv_lam - (1.0 - u * u) * x + u * u * abar


def step(method, x, y, ua, um, ub, h, two_zeta, inv_lam, abar):
    if method == "rk4":
        k1x, k1y = y, accel(x, y, ua, two_zeta, inv_lam, abar)
        x2, y2 = x + 0.5 * h * k1x, y + 0.5 * h * k1y
        k2x, k2y = y2, accel(x2, y2, um, two_zeta, inv_lam, abar)
        x3, y3 = x + 0.5 * h * k2x, y + 0.5 * h * k2y
        k3x, k3y = y3, accel(x3, y3, um, two_zeta, inv_lam, abar)
        x4, y4 = x + h * k3x, y + h * k3y
        k4x, k4y = y4, accel(x4, y4, ub, two_zeta, inv_lam, abar)
        return (
            x + (h / 6.0) * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            y + (h / 6.0) * (k1y + 2.0 * k2y + 2.0 * k3y + k4y),
        )
    if method == "heun":
        k1y = accel(x, y, ua, two_zeta, inv_lam, abar)
        xp, yp = x + h * y, y + h * k1y
        k2y = accel(xp, yp, ub, two_zeta, inv_lam, abar)
        return x + 0.5 * h * (y + yp), y + 0.5 * h * (k1y + k2y)
    return x + h * y, y + h * accel(x, y, ua, two_zeta, inv_lam, abar)


def _hermite(s, x0, y0, x1, y1, h):
    s2 = s * s
    s3 = s2 * s
    return (
        (2.0 * s3 - 3.0 * s2 + 1.0) * x0
        + (s3 - 2.0 * s2 + s) * h * y0
        + (-2.0 * s3 + 3.0 * s2) * x1
        + (s3 - s2) * h * y1
    )


def _slope(s, x0, y0, x1, y1, h):
    s2 = s * s
    return (
        (6.0 * s2 - 6.0 * s) * x0
        + (3.0 * s2 - 4.0 * s + 1.0) * h * y0
        + (-6.0 * s2 + 6.0 * s) * x1
        + (3.0 * s2 - 2.0 * s) * h * y1
    )


_EPS_S = 2.0**-50


def _locate(x0, y0, x1, y1, h, x_div):
    # safeguarded Newton with a closing probe, then bisection (as kernel.locate)
    if not (math.isfinite(x1) and math.isfinite(y1)):
        return 1.0
    lo, hi = 0.0, 1.0
    s = (x_div - x0) / (x1 - x0)
    if not (lo < s < hi):
        s = 0.5
    for _ in range(12):
        f = _hermite(s, x0, y0, x1, y1, h) - x_div
        if f >= 0.0:
            hi = s
        else:
            lo = s
        if hi - lo <= _EPS_S:
            return hi
        d = _slope(s, x0, y0, x1, y1, h)
        if d != 0.0:
            sn = s - f / d
        else:
            sn = math.nan
        if abs(sn - s) < _EPS_S:
            sn = s - _EPS_S if f >= 0.0 else s + _EPS_S
        if not (lo < sn < hi):
            sn = 0.5 * (lo + hi)
        s = sn
    while hi - lo > _EPS_S:
        mid = 0.5 * (lo + hi)
        if _hermite(mid, x0, y0, x1, y1, h) >= x_div:
            hi = mid
        else:
            lo = mid
    return hi


def waiting_time(u0, iu, run, params, noise, *, t_max, dt, x_div=1.0, seed=0, method="rk4"):
    """Waiting time (tau, ``inf`` if censored) of trajectory ``(seed, iu, run)``."""
    two_zeta, inv_lam, abar = 2.0 * params.zeta, 1.0 / params.lam, params.abar
    n_steps = int(math.ceil(t_max / dt - 1e-9))
    kind = noise.kind
    key = stream_key(seed, iu, run)
    if kind in ("quenched", "quenched+ou"):
        # one offset per run, held: the run is the noise-free (or OU) run at u0 + offset
        sd_q = noise.sigma * abs(u0)
        sd = noise.sigma_ou * abs(u0) if kind == "quenched+ou" else 0.0
        kind = "ou" if kind == "quenched+ou" else "none"
        if sd_q > 0.0:
            u0 = u0 + sd_q * quenched_normal(key)
    else:
        sd = noise.sigma * abs(u0)
    amp = noise.spike_amp * u0
    sub = 2 if method == "rk4" else 1
    hs = dt / sub
    a_s = math.exp(-hs / noise.tau_c)
    b_s = sd * math.sqrt(max(0.0, -math.expm1(-2.0 * hs / noise.tau_c)))
    random = kind in ("ou", "white") and sd > 0.0
    xi = sd * initial_normal(key) if (kind == "ou" and random) else 0.0
    k = 0
    x = y = 0.0

    def spike(t):
        d = (t - noise.spike_t) / noise.spike_width
        return amp * math.exp(-0.5 * d * d)

    for n in range(n_steps):
        t0 = n * dt
        if kind == "ou":
            ua = um = u0 + xi
            if random:
                if sub == 2:
                    xm = a_s * xi + b_s * normal(key, k)
                    xi = a_s * xm + b_s * normal(key, k + 1)
                    k += 2
                    um = u0 + xm
                else:
                    xi = a_s * xi + b_s * normal(key, k)
                    k += 1
                    um = u0 + xi
            ub = u0 + xi
        elif kind == "white":
            ua = u0
            if random:
                ua = u0 + sd * normal(key, k)
                k += 1
            um = ub = ua
        elif kind == "spike":
            ua, um, ub = u0 + spike(t0), u0 + spike(t0 + 0.5 * dt), u0 + spike(t0 + dt)
        else:
            ua = um = ub = u0
        x1, y1 = step(method, x, y, ua, um, ub, dt, two_zeta, inv_lam, abar)
        if not (x1 < x_div):
            t = t0 + dt * _locate(x, y, x1, y1, dt, x_div)
            return t if t <= t_max else math.inf
        x, y = x1, y1
    return math.inf
