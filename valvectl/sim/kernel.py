"""Compiled per-trajectory integrators (numba, ``cache=True``).

One loop per trajectory, early exit at divergence, ``prange`` over trajectories. The
noise of trajectory ``(iu, run)`` comes from its own counter-based stream
(:mod:`valvectl.sim.rng`), so results do not depend on threads or chunking.

Codes (see :data:`METHODS`, :data:`valvectl.sim.noise.KINDS`): method 0 = euler, 1 = heun,
2 = rk4; noise 0 = none, 1 = ou, 2 = white, 3 = spike, 4 = quenched, 5 = quenched+ou.

Quenched noise: one offset per run, ``sd_q * quenched_normal(key)``, drawn when the run
starts (:func:`run_start`) and added to ``U0`` for the whole run; ``quenched`` then runs
exactly the noise-free arithmetic at that flow, ``quenched+ou`` the OU arithmetic about
it (the OU RMS stays ``sigma * U0``).

Noise sampling grid ("sub-grid"): rk4 needs ``Xi`` at ``t, t + h/2, t + h`` (sub-step
``h/2``), euler and heun at ``t, t + h`` (sub-step ``h``). On the sub-grid the OU process
is advanced exactly, one normal per sub-step, after one initial stationary draw. Hence
rk4 at ``dt`` and heun/euler at ``dt/2`` see exactly the same OU path for the same seed.

No floating-point ``fastmath``, in particular no FMA contraction (an explicit choice,
issue 17): contraction is ~15 % faster on the rk4 + OU lanes kernel, but a fused
multiply-add rounds once where the Python twin rounds twice, so most waiting times would
change in their last bits, the twin tests would need tolerances, and results would
differ between machines with and without FMA. Without it every result is one fixed IEEE
sequence: bit-identical for any workers, chunking, lane count, vector width (256/512-bit,
:func:`valvectl._numba_cache.cpu_features`) and machine.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numba.cpython.unsafe.numbers import trailing_zeros

import valvectl._numba_cache  # noqa: F401  (keyed cache folder; before any cache=True)
from valvectl.sim import model as _model
from valvectl.sim.methods import METHOD_CODE, METHOD_ORDER, METHOD_ORDER_OU, METHODS  # noqa: F401
from valvectl.sim.noise import ou_coefficients as _ou_coefficients_py
from valvectl.sim.rng import (
    GAMMA,
    initial_normal,
    normal,
    normal_pair_fast_weyl,
    normal_slow,
    quenched_normal,
    stream_key,
)

_NONE, _OU, _WHITE, _SPIKE, _QUENCHED, _QOU = 0, 1, 2, 3, 4, 5

#: the one implementation of the exact OU transition (valvectl.sim.noise), compiled
ou_coefficients = njit(cache=True, inline="always")(_ou_coefficients_py)


@njit(cache=True, inline="always")
def ou_step_coefficients(h, tau_c, sd):
    """``(a, b)`` of the exact OU step ``Xi' = a Xi + b N`` over ``h`` for RMS ``sd``."""
    a, b = ou_coefficients(h, tau_c)
    return a, sd * b


@njit(cache=True, inline="always")
def is_random(kind, sd):
    """Whether the time-varying part draws normals (OU or white with ``sd > 0``)."""
    return (kind == _OU or kind == _WHITE or kind == _QOU) and sd > 0.0


@njit(cache=True, inline="always")
def run_start(kind, random, u0, sd, sd_q, key):
    """A run's noise at its start: its flow ``U0 + offset`` (the quenched offset, held for
    the whole run; ``U0`` itself for the other kinds) and the initial OU value."""
    ur = u0
    if (kind == _QUENCHED or kind == _QOU) and sd_q > 0.0:
        ur = u0 + sd_q * quenched_normal(key)
    xi = 0.0
    if (kind == _OU or kind == _QOU) and random:
        xi = sd * initial_normal(key)
    return ur, xi


_EULER, _HEUN, _RK4 = 0, 1, 2


#: the model's right-hand side (:func:`valvectl.sim.model.accel`), inlined into every kernel
accel = njit(cache=True, inline="always")(_model.accel)


@njit(cache=True, inline="always")
def step(method, x, y, ua, um, ub, h, two_zeta, inv_lam, abar):
    """One step of size ``h`` with ``U`` at the start ``ua``, middle ``um``, end ``ub``.

    Methods and their (tested) global orders:

    - ``euler`` (0): Euler(-Maruyama) on the OU-augmented system ``(x, y, Xi)``, with the
      OU component advanced by its exact transition (the Euler-Maruyama update of Xi
      would bias the stationary variance by a factor ``1/(1 - h/(2 tau_c))``). Order 1.
    - ``heun`` (1): explicit trapezoidal predictor-corrector, ``U`` at both ends. Order 2.
    - ``rk4`` (2): classical Runge-Kutta, ``U`` sampled exactly at ``t, t + h/2, t + h``.
      Order 4.

    Orders hold for smooth forcing (noise ``none`` / ``spike``). With OU noise every
    scheme is *strong* order 1 (:data:`METHOD_ORDER_OU`): the OU path is only
    Hoelder-1/2, so any quadrature of ``U`` from point values errs by ``O(h^1.5)`` per step
    (mean zero). The waiting-time *statistics* converge much faster than that (see
    docs/model.md, work-precision).
    """
    if method == _RK4:
        k1x = y
        k1y = accel(x, y, ua, two_zeta, inv_lam, abar)
        x2 = x + 0.5 * h * k1x
        y2 = y + 0.5 * h * k1y
        k2x = y2
        k2y = accel(x2, y2, um, two_zeta, inv_lam, abar)
        x3 = x + 0.5 * h * k2x
        y3 = y + 0.5 * h * k2y
        k3x = y3
        k3y = accel(x3, y3, um, two_zeta, inv_lam, abar)
        x4 = x + h * k3x
        y4 = y + h * k3y
        k4x = y4
        k4y = accel(x4, y4, ub, two_zeta, inv_lam, abar)
        return (
            x + (h / 6.0) * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            y + (h / 6.0) * (k1y + 2.0 * k2y + 2.0 * k3y + k4y),
        )
    if method == _HEUN:
        k1y = accel(x, y, ua, two_zeta, inv_lam, abar)
        xp = x + h * y
        yp = y + h * k1y
        k2y = accel(xp, yp, ub, two_zeta, inv_lam, abar)
        return x + 0.5 * h * (y + yp), y + 0.5 * h * (k1y + k2y)
    # Euler (-Maruyama): U held at its left value over the step
    return x + h * y, y + h * accel(x, y, ua, two_zeta, inv_lam, abar)


@njit(cache=True, inline="always")
def hermite(s, x0, y0, x1, y1, h):
    """Cubic Hermite interpolant of x on a step (``s`` in [0, 1], y = dx/dtau)."""
    s2 = s * s
    s3 = s2 * s
    return (
        (2.0 * s3 - 3.0 * s2 + 1.0) * x0
        + (s3 - 2.0 * s2 + s) * h * y0
        + (-2.0 * s3 + 3.0 * s2) * x1
        + (s3 - s2) * h * y1
    )


@njit(cache=True, inline="always")
def hermite_slope(s, x0, y0, x1, y1, h):
    """``d/ds`` of :func:`hermite`."""
    s2 = s * s
    return (
        (6.0 * s2 - 6.0 * s) * x0
        + (3.0 * s2 - 4.0 * s + 1.0) * h * y0
        + (-6.0 * s2 + 6.0 * s) * x1
        + (3.0 * s2 - 2.0 * s) * h * y1
    )


#: width of the final bracket of :func:`locate` (fraction of the step)
LOCATE_EPS = 2.0**-50
#: Newton iterations before :func:`locate` falls back to bisection
LOCATE_NEWTON = 12


@njit(cache=True, error_model="numpy")  # f / slope: 0 slope -> inf -> bisect
def locate(x0, y0, x1, y1, h, x_div):
    """Fraction ``s`` of the step where the Hermite interpolant reaches ``x_div``.

    Requires ``x0 < x_div <= x1``. Returns the upper end ``hi`` of a bracket
    ``[lo, hi]`` of width <= 2**-50 with ``p(lo) < x_div <= p(hi)`` (``p`` the cubic),
    so a crossing inside the step even when the cubic is not monotone. Safeguarded
    Newton from the secant guess (steps leaving the bracket bisect it; once a step is
    below 2**-50 the other side is probed at 2**-50 to close the bracket), ~5-6
    evaluations instead of 50 bisections; after ``LOCATE_NEWTON`` iterations it
    bisects to the end (pathological cubics only).
    """
    if not (math.isfinite(x1) and math.isfinite(y1)):
        return 1.0
    lo = 0.0
    hi = 1.0
    s = (x_div - x0) / (x1 - x0)
    if not (lo < s < hi):
        s = 0.5
    for _ in range(LOCATE_NEWTON):
        f = hermite(s, x0, y0, x1, y1, h) - x_div
        if f >= 0.0:
            hi = s
        else:
            lo = s
        if hi - lo <= LOCATE_EPS:
            return hi
        sn = s - f / hermite_slope(s, x0, y0, x1, y1, h)
        if abs(sn - s) < LOCATE_EPS:  # converged: probe the other side
            sn = s - LOCATE_EPS if f >= 0.0 else s + LOCATE_EPS
        if not (lo < sn < hi):  # outside the bracket (or NaN): bisect
            sn = 0.5 * (lo + hi)
        s = sn
    while hi - lo > LOCATE_EPS:
        mid = 0.5 * (lo + hi)
        if hermite(mid, x0, y0, x1, y1, h) >= x_div:
            hi = mid
        else:
            lo = mid
    return hi


@njit(cache=True, inline="always")
def spike_value(t, amp, t0, width):
    d = (t - t0) / width
    return amp * math.exp(-0.5 * d * d)


@njit(cache=True, inline="always")
def drive(kind, random, sub, u0, xi, key, ctr, a_s, b_s, sd, t0, dt, spike_amp, spike_t, spike_w):
    """Flow ``U`` at a step's start, middle and end, advancing the noise state.

    OU: exact transitions over ``dt / sub`` (rk4 samples the middle, ``sub = 2``);
    white: one draw per step, held over the step; spike: the deterministic pulse;
    quenched: constant (``u0`` is then the run's flow with its offset, :func:`run_start`),
    quenched+ou: OU about it. Returns ``(ua, um, ub, xi, ctr)`` (new OU value and stream
    counter).
    """
    if kind == _OU or kind == _QOU:
        ua = u0 + xi
        um = ua
        if random:
            if sub == 2:
                z = normal(key, ctr)
                ctr += np.uint64(1)
                xm = a_s * xi + b_s * z
                z = normal(key, ctr)
                ctr += np.uint64(1)
                xi = a_s * xm + b_s * z
                um = u0 + xm
            else:
                z = normal(key, ctr)
                ctr += np.uint64(1)
                xi = a_s * xi + b_s * z
                um = u0 + xi
        ub = u0 + xi
    elif kind == _WHITE:
        ua = u0
        if random:
            z = normal(key, ctr)
            ctr += np.uint64(1)
            ua = u0 + sd * z
        um = ua
        ub = ua
    elif kind == _SPIKE:
        ua = u0 + spike_value(t0, spike_amp, spike_t, spike_w)
        um = u0 + spike_value(t0 + 0.5 * dt, spike_amp, spike_t, spike_w)
        ub = u0 + spike_value(t0 + dt, spike_amp, spike_t, spike_w)
    else:
        ua = u0
        um = u0
        ub = u0
    return ua, um, ub, xi, ctr


@njit(cache=True)
def trajectory(
    u0,
    key,
    kind,
    method,
    sd,
    tau_c,
    spike_amp,
    spike_t,
    spike_w,
    abar,
    zeta,
    lam,
    dt,
    n_steps,
    t_max,
    x_div,
    sd_q=0.0,
):
    """Waiting time of one trajectory from rest.

    Parameters
    ----------
    u0 : float
        Mean flow ``U0``.
    key : uint64
        Stream key (:func:`valvectl.sim.rng.stream_key`).
    sd : float
        Absolute RMS of ``Xi`` (``sigma * U0``).
    spike_amp : float
        Absolute spike amplitude (``Delta * U0``).
    sd_q : float
        Absolute RMS of the quenched offset (``quenched``, ``quenched+ou``).

    Returns
    -------
    t_wait : float
        First tau with ``x >= x_div`` (located inside the step), ``inf`` if none by
        ``t_max``.
    steps : int
        Steps taken (useful work, for the throughput benchmark).
    """
    two_zeta = 2.0 * zeta
    inv_lam = 1.0 / lam
    sub = 2 if method == _RK4 else 1
    a_s, b_s = ou_step_coefficients(dt / sub, tau_c, sd)
    ctr = np.uint64(0)
    random = is_random(kind, sd)
    ur, xi = run_start(kind, random, u0, sd, sd_q, key)
    x = 0.0
    y = 0.0
    for n in range(n_steps):
        t0 = n * dt
        ua, um, ub, xi, ctr = drive(
            kind, random, sub, ur, xi, key, ctr, a_s, b_s, sd, t0, dt, spike_amp, spike_t, spike_w
        )
        x1, y1 = step(method, x, y, ua, um, ub, dt, two_zeta, inv_lam, abar)
        if not (x1 < x_div):
            t = t0 + dt * locate(x, y, x1, y1, dt, x_div)
            if t > t_max:
                return np.inf, n + 1
            return t, n + 1
        x = x1
        y = y1
    return np.inf, n_steps


@njit(cache=True, parallel=True)
def run_chunk(
    u0,
    iu,
    r0,
    r1,
    seed,
    kind,
    method,
    sigma,
    tau_c,
    spike_amp,
    spike_t,
    spike_w,
    abar,
    zeta,
    lam,
    dt,
    n_steps,
    t_max,
    x_div,
    sigma_q=0.0,
):
    """Runs ``r0 <= run < r1`` at one ``U0`` (index ``iu``), in parallel.

    ``sigma`` (the time-varying part), ``sigma_q`` (the quenched offset) and ``spike_amp``
    are relative to ``U0`` (as on the command line).

    Returns
    -------
    t_wait : ndarray, shape (r1 - r0,)
    steps : ndarray of int64, shape (r1 - r0,)
    """
    n = r1 - r0
    out = np.empty(n)
    steps = np.empty(n, dtype=np.int64)
    sd = sigma * abs(u0)
    sd_q = sigma_q * abs(u0)
    amp = spike_amp * u0
    for j in prange(n):
        key = stream_key(seed, iu, r0 + j)
        out[j], steps[j] = trajectory(
            u0,
            key,
            kind,
            method,
            sd,
            tau_c,
            amp,
            spike_t,
            spike_w,
            abar,
            zeta,
            lam,
            dt,
            n_steps,
            t_max,
            x_div,
            sd_q,
        )
    return out, steps


@njit(cache=True)
def integrate_given_noise(u0, xi, method, abar, zeta, lam, dt, n_steps):
    """Integrate from rest with a prescribed noise path on the method's sub-grid.

    Parameters
    ----------
    xi : ndarray, shape (sub * n_steps + 1,)
        ``Xi`` at ``k * dt / sub``, ``sub = 2`` for rk4 and 1 otherwise.

    Returns
    -------
    x, y : ndarray, shape (n_steps + 1,)
        The state at the step ends (no divergence stop: used by the convergence tests).
    """
    two_zeta = 2.0 * zeta
    inv_lam = 1.0 / lam
    sub = 2 if method == _RK4 else 1
    xs = np.empty(n_steps + 1)
    ys = np.empty(n_steps + 1)
    x = 0.0
    y = 0.0
    xs[0] = 0.0
    ys[0] = 0.0
    for n in range(n_steps):
        ua = u0 + xi[sub * n]
        ub = u0 + xi[sub * n + sub]
        um = u0 + xi[sub * n + 1] if sub == 2 else ub
        x, y = step(method, x, y, ua, um, ub, dt, two_zeta, inv_lam, abar)
        xs[n + 1] = x
        ys[n + 1] = y
    return xs, ys


@njit(cache=True)
def ou_path(seed, iu, run, sd, tau_c, h, n):
    """The OU path a trajectory's stream produces on a grid of step ``h`` (n + 1 points)."""
    key = stream_key(seed, iu, run)
    a, b = ou_step_coefficients(h, tau_c, sd)
    out = np.empty(n + 1)
    ctr = np.uint64(0)
    xi = sd * initial_normal(key)
    out[0] = xi
    for k in range(n):
        z = normal(key, ctr)
        ctr += np.uint64(1)
        xi = a * xi + b * z
        out[k + 1] = xi
    return out


@njit(cache=True)
def record_paths(
    u0,
    runs,
    iu,
    seed,
    kind,
    method,
    sigma,
    tau_c,
    spike_amp,
    spike_t,
    spike_w,
    abar,
    zeta,
    lam,
    dt,
    n_steps,
    x_div,
    sigma_q=0.0,
):
    """x, y and U at the step ends for a few trajectories (for plots).

    Uses the same noise streams as :func:`run_chunk` (trajectory ``(iu, run)``). After
    divergence (``x >= x_div``) the remaining entries are NaN.

    Returns
    -------
    x, y, u : ndarray, shape (len(runs), n_steps + 1)
    """
    m = runs.shape[0]
    xs = np.full((m, n_steps + 1), np.nan)
    ys = np.full((m, n_steps + 1), np.nan)
    us = np.full((m, n_steps + 1), np.nan)
    two_zeta = 2.0 * zeta
    inv_lam = 1.0 / lam
    sd = sigma * abs(u0)
    sd_q = sigma_q * abs(u0)
    amp = spike_amp * u0
    sub = 2 if method == _RK4 else 1
    a_s, b_s = ou_step_coefficients(dt / sub, tau_c, sd)
    random = is_random(kind, sd)
    for j in range(m):
        key = stream_key(seed, iu, runs[j])
        ctr = np.uint64(0)
        ur, xi = run_start(kind, random, u0, sd, sd_q, key)
        x = 0.0
        y = 0.0
        xs[j, 0] = 0.0
        ys[j, 0] = 0.0
        for n in range(n_steps):
            t0 = n * dt
            ua, um, ub, xi, ctr = drive(
                kind, random, sub, ur, xi, key, ctr, a_s, b_s, sd, t0, dt, amp, spike_t, spike_w
            )
            us[j, n] = ua
            x, y = step(method, x, y, ua, um, ub, dt, two_zeta, inv_lam, abar)
            if not (x < x_div):
                break
            xs[j, n + 1] = x
            ys[j, n + 1] = y
    return xs, ys, us


@njit(cache=True, parallel=True)
def spike_critical(u0s, spike_t, spike_w, abar, zeta, lam, dt, n_steps, t_max, x_div, d_hi, tol):
    """Critical relative spike amplitude ``Delta_c(U0)`` by bisection, per U0 in parallel.

    A run "diverges" if ``x >= x_div`` before ``t_max``. ``Delta_c`` is bracketed in
    ``[0, d_hi]``; returns 0 where the noise-free run already diverges and ``inf`` where
    even ``d_hi`` does not make it diverge. Bisection stops when the bracket is < ``tol``
    (absolute, in units of Delta/U0); the midpoint is returned.
    """
    n = u0s.shape[0]
    out = np.empty(n)
    key = np.uint64(0)
    for i in prange(n):
        u0 = u0s[i]
        t0, _ = trajectory(
            u0,
            key,
            _SPIKE,
            _RK4,
            0.0,
            1.0,
            0.0,
            spike_t,
            spike_w,
            abar,
            zeta,
            lam,
            dt,
            n_steps,
            t_max,
            x_div,
        )
        if t0 < np.inf:
            out[i] = 0.0
            continue
        th, _ = trajectory(
            u0,
            key,
            _SPIKE,
            _RK4,
            0.0,
            1.0,
            d_hi * u0,
            spike_t,
            spike_w,
            abar,
            zeta,
            lam,
            dt,
            n_steps,
            t_max,
            x_div,
        )
        if th == np.inf:
            out[i] = np.inf
            continue
        lo = 0.0
        hi = d_hi
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            tm, _ = trajectory(
                u0,
                key,
                _SPIKE,
                _RK4,
                0.0,
                1.0,
                mid * u0,
                spike_t,
                spike_w,
                abar,
                zeta,
                lam,
                dt,
                n_steps,
                t_max,
                x_div,
            )
            if tm < np.inf:
                hi = mid
            else:
                lo = mid
        out[i] = 0.5 * (lo + hi)
    return out


@njit(cache=True)
def _new_run(
    run,
    seed,
    iu,
    kind,
    random,
    sd,
    keys,
    ctrs,
    xis,
    xs,
    ys,
    ns,
    run_of,
    l,
    weyls,
    u0,
    sd_q,
    u0s,
    uas,
    ums,
    ubs,
):
    key = stream_key(seed, iu, run)
    weyls[l] = key + GAMMA  # Weyl state of word 0
    ctr = np.uint64(0)
    ur, xi = run_start(kind, random, u0, sd, sd_q, key)
    u0s[l] = ur  # the run's flow (U0 + its quenched offset), held for the whole run
    uas[l] = ur
    ums[l] = ur
    ubs[l] = ur
    keys[l] = key
    ctrs[l] = ctr
    xis[l] = xi
    xs[l] = 0.0
    ys[l] = 0.0
    ns[l] = 0
    run_of[l] = run


@njit(cache=True)
def _lanes(
    u0,
    iu,
    r0,
    r1,
    out,
    steps,
    base,
    lanes,
    seed,
    kind,
    method,
    sd,
    tau_c,
    amp,
    spike_t,
    spike_w,
    abar,
    zeta,
    lam,
    dt,
    n_steps,
    t_max,
    x_div,
    sd_q,
):
    """Runs ``r0 <= run < r1`` carried by ``lanes`` interleaved trajectories: the
    scratch arrays of :func:`lanes_body` allocated here (the ahead-of-time kernel,
    :mod:`valvectl.sim.aot`, passes its own)."""
    L = lanes
    f = np.empty((N_SCRATCH_F, L))
    u = np.empty((N_SCRATCH_U, L), dtype=np.uint64)
    i = np.empty((N_SCRATCH_I, L), dtype=np.int64)
    b = np.empty((N_SCRATCH_B, L), dtype=np.bool_)
    lanes_body(
        u0,
        iu,
        r0,
        r1,
        out,
        steps,
        base,
        lanes,
        seed,
        kind,
        method,
        sd,
        tau_c,
        amp,
        spike_t,
        spike_w,
        abar,
        zeta,
        lam,
        dt,
        n_steps,
        t_max,
        x_div,
        sd_q,
        f,
        u,
        i,
        b,
    )


#: rows of the scratch arrays of :func:`lanes_body` (float64, uint64, int64, bool)
N_SCRATCH_F, N_SCRATCH_U, N_SCRATCH_I, N_SCRATCH_B = 11, 3, 2, 3


@njit(cache=True)
def lanes_body(
    u0,
    iu,
    r0,
    r1,
    out,
    steps,
    base,
    lanes,
    seed,
    kind,
    method,
    sd,
    tau_c,
    amp,
    spike_t,
    spike_w,
    abar,
    zeta,
    lam,
    dt,
    n_steps,
    t_max,
    x_div,
    sd_q,
    f,
    u,
    i,
    b,
):
    """Runs ``r0 <= run < r1`` carried by ``lanes`` interleaved trajectories.

    ``f``, ``u``, ``i``, ``b``: scratch (``N_SCRATCH_* x lanes``, float64, uint64, int64,
    bool; any content: set here), so that this function allocates nothing.

    Structure of arrays, one step of all lanes at a time: (1) the noise of each lane
    (scalar: counter-based normals), (2) the integrator step over all lanes (a branch-free
    loop that LLVM vectorises), (3) divergence / end checks: a branch-free pass advances
    the lanes that go on and flags the finished ones (~+16 % over a branchy loop,
    docs/bench-sim.md), then only flagged lanes are visited and refilled with the next
    run. The arithmetic of a run is exactly that of :func:`trajectory`
    (no fastmath, no FMA contraction), so results do not depend on the lane or block a
    run lands in. The single-trajectory loop is latency-bound; this is ~3x faster.
    Misses of the ziggurat's fast path (0.43 % of normals) are flagged in a bitmask
    (bit ``l mod 64``) and only the flagged lanes are patched.
    """
    two_zeta = 2.0 * zeta
    inv_lam = 1.0 / lam
    sub = 2 if method == _RK4 else 1
    a_s, b_s = ou_step_coefficients(dt / sub, tau_c, sd)
    random = is_random(kind, sd)
    ou = (kind == _OU or kind == _QOU) and random
    L = lanes
    xs = f[0]
    ys = f[1]
    x1s = f[2]
    y1s = f[3]
    xis = f[4]
    uas = f[5]
    ums = f[6]
    ubs = f[7]
    u0s = f[8]  # per-lane flow: U0 plus the run's quenched offset
    z1s = f[9]
    z2s = f[10]
    keys = u[0]
    ctrs = u[1]
    weyls = u[2]
    ns = i[0]
    run_of = i[1]
    ok1 = b[0]
    ok2 = b[1]
    fin = b[2]
    for l in range(L):
        xs[l] = 0.0
        ys[l] = 0.0
        x1s[l] = 0.0
        y1s[l] = 0.0
        xis[l] = 0.0
        uas[l] = u0
        ums[l] = u0
        ubs[l] = u0
        u0s[l] = u0
        z1s[l] = 0.0
        z2s[l] = 0.0
        keys[l] = 0
        ctrs[l] = 0
        weyls[l] = 0
        ns[l] = 0
        run_of[l] = -1
        ok1[l] = True
        ok2[l] = True
        fin[l] = False
    one = np.uint64(1)
    two = np.uint64(2)
    nxt = r0
    active = 0
    for l in range(L):
        if nxt < r1:
            _new_run(
                nxt,
                seed,
                iu,
                kind,
                random,
                sd,
                keys,
                ctrs,
                xis,
                xs,
                ys,
                ns,
                run_of,
                l,
                weyls,
                u0,
                sd_q,
                u0s,
                uas,
                ums,
                ubs,
            )
            nxt += 1
            active += 1
    while active > 0:
        # (1) noise at the start, middle and end of this step, per lane
        if ou:
            # fast path of the normals for all lanes (vectorised), then patch misses
            if sub == 2:
                # normals 2n, 2n + 1 = both halves of word n (ctr = 2n is even)
                # bit (l mod 64) of `bad` flags a miss of lane l (an OR reduction the
                # loop vectorises); the patch visits only the flagged lanes (scanning
                # all lanes whenever one of the 64 normals missed, ~1 step in 4, was
                # ~4 % slower)
                bad = np.uint64(0)
                for l in range(L):
                    z1, o1, z2, o2 = normal_pair_fast_weyl(weyls[l])
                    z1s[l] = z1
                    z2s[l] = z2
                    ok1[l] = o1
                    ok2[l] = o2
                    miss = np.uint64((not o1) | (not o2))
                    bad |= miss << np.uint64(l & 63)
                    weyls[l] += GAMMA
                while bad != 0:
                    b = trailing_zeros(bad)
                    bad &= bad - one
                    for l in range(b, L, 64):
                        if not ok1[l]:
                            z1s[l] = normal_slow(keys[l], ctrs[l])
                        if not ok2[l]:
                            z2s[l] = normal_slow(keys[l], ctrs[l] + one)
            else:
                for l in range(L):
                    z1s[l] = normal(keys[l], ctrs[l])
            if sub == 2:
                for l in range(L):
                    xi = xis[l]
                    xm = a_s * xi + b_s * z1s[l]
                    xn = a_s * xm + b_s * z2s[l]
                    uas[l] = u0s[l] + xi
                    ums[l] = u0s[l] + xm
                    ubs[l] = u0s[l] + xn
                    xis[l] = xn
                    ctrs[l] += two
            else:
                for l in range(L):
                    xi = xis[l]
                    xn = a_s * xi + b_s * z1s[l]
                    uas[l] = u0s[l] + xi
                    ums[l] = u0s[l] + xn
                    ubs[l] = u0s[l] + xn
                    xis[l] = xn
                    ctrs[l] += one
        elif kind == _WHITE and random:
            for l in range(L):
                if run_of[l] < 0:
                    continue
                z = normal(keys[l], ctrs[l])
                ctrs[l] += np.uint64(1)
                uas[l] = u0 + sd * z
                ums[l] = uas[l]
                ubs[l] = uas[l]
        elif kind == _SPIKE:
            for l in range(L):
                t0 = ns[l] * dt
                uas[l] = u0 + spike_value(t0, amp, spike_t, spike_w)
                ums[l] = u0 + spike_value(t0 + 0.5 * dt, amp, spike_t, spike_w)
                ubs[l] = u0 + spike_value(t0 + dt, amp, spike_t, spike_w)
        # (2) the step, all lanes (vectorised)
        if method == _RK4:
            for l in range(L):
                x1s[l], y1s[l] = step(
                    _RK4, xs[l], ys[l], uas[l], ums[l], ubs[l], dt, two_zeta, inv_lam, abar
                )
        elif method == _HEUN:
            for l in range(L):
                x1s[l], y1s[l] = step(
                    _HEUN, xs[l], ys[l], uas[l], ums[l], ubs[l], dt, two_zeta, inv_lam, abar
                )
        else:
            for l in range(L):
                x1s[l], y1s[l] = step(
                    _EULER, xs[l], ys[l], uas[l], ums[l], ubs[l], dt, two_zeta, inv_lam, abar
                )
        # (3) checks and refills: a branch-free pass (advance the lanes that go on,
        # flag the finished ones), then the finished lanes only
        ndone = 0
        for l in range(L):
            act = run_of[l] >= 0
            n = ns[l] + 1
            x1 = x1s[l]
            go = (x1 < x_div) & (n < n_steps)
            upd = act & go
            xs[l] = x1 if upd else xs[l]
            ys[l] = y1s[l] if upd else ys[l]
            ns[l] = n if upd else ns[l]
            f = act & (not go)
            fin[l] = f
            ndone += f
        if ndone == 0:
            continue
        for l in range(L):
            if not fin[l]:
                continue
            r = run_of[l]
            n = ns[l] + 1
            x1 = x1s[l]
            if not (x1 < x_div):
                t = (n - 1) * dt + dt * locate(xs[l], ys[l], x1, y1s[l], dt, x_div)
                out[r - base] = t if t <= t_max else np.inf
            else:
                out[r - base] = np.inf
            steps[r - base] = n
            if nxt < r1:
                _new_run(
                    nxt,
                    seed,
                    iu,
                    kind,
                    random,
                    sd,
                    keys,
                    ctrs,
                    xis,
                    xs,
                    ys,
                    ns,
                    run_of,
                    l,
                    weyls,
                    u0,
                    sd_q,
                    u0s,
                    uas,
                    ums,
                    ubs,
                )
                nxt += 1
            else:
                run_of[l] = -1
                xs[l] = 0.0
                ys[l] = 0.0
                active -= 1


@njit(cache=True, parallel=True)
def run_chunk_lanes(
    u0,
    iu,
    r0,
    r1,
    seed,
    kind,
    method,
    sigma,
    tau_c,
    spike_amp,
    spike_t,
    spike_w,
    abar,
    zeta,
    lam,
    dt,
    n_steps,
    t_max,
    x_div,
    lanes,
    block,
    sigma_q=0.0,
):
    """Like :func:`run_chunk`, with ``lanes`` interleaved trajectories per block of
    ``block`` runs; blocks run in parallel. Bit-identical to :func:`run_chunk`."""
    n = r1 - r0
    out = np.empty(n)
    steps = np.empty(n, dtype=np.int64)
    sd = sigma * abs(u0)
    sd_q = sigma_q * abs(u0)
    amp = spike_amp * u0
    nb = (n + block - 1) // block
    for b in prange(nb):
        a = r0 + b * block
        e = min(r1, a + block)
        _lanes(
            u0,
            iu,
            a,
            e,
            out,
            steps,
            r0,
            lanes,
            seed,
            kind,
            method,
            sd,
            tau_c,
            amp,
            spike_t,
            spike_w,
            abar,
            zeta,
            lam,
            dt,
            n_steps,
            t_max,
            x_div,
            sd_q,
        )
    return out, steps


@njit(cache=True)
def wait_given_noise(u0, xi, method, abar, zeta, lam, dt, n_steps, t_max, x_div):
    """Waiting time from rest with a prescribed noise path (coupled work-precision runs).

    ``xi`` as in :func:`integrate_given_noise`; the divergence is located as in
    :func:`trajectory`.
    """
    two_zeta = 2.0 * zeta
    inv_lam = 1.0 / lam
    sub = 2 if method == _RK4 else 1
    x = 0.0
    y = 0.0
    for n in range(n_steps):
        ua = u0 + xi[sub * n]
        ub = u0 + xi[sub * n + sub]
        um = u0 + xi[sub * n + 1] if sub == 2 else ub
        x1, y1 = step(method, x, y, ua, um, ub, dt, two_zeta, inv_lam, abar)
        if not (x1 < x_div):
            t = n * dt + dt * locate(x, y, x1, y1, dt, x_div)
            return t if t <= t_max else np.inf
        x = x1
        y = y1
    return np.inf


@njit(cache=True)
def quenched_offsets(seed, iu, runs, sd_q):
    """The quenched offsets ``Xi`` (absolute, RMS ``sd_q``) of runs ``runs`` at U0 index
    ``iu``: the same numbers :func:`run_chunk` adds to ``U0`` for those runs."""
    out = np.empty(runs.shape[0])
    for j in range(runs.shape[0]):
        out[j] = sd_q * quenched_normal(stream_key(seed, iu, runs[j]))
    return out


# ====================================================================================
# Pulsatile drive (issue 15): a separate code path, used only when a pulse is given
# (``EnsembleJob.pulse``); pulse-free runs never enter it, so they stay bit-identical.
# U = U0 (1 + P(theta)) + Xi with theta = omega t + phase and P a sum of harmonics
# (``pcos[k-1] cos(k theta) + psin[k-1] sin(k theta)``), evaluated at the stage times;
# the noise Xi comes from :func:`drive` called with a zero mean flow.
# ====================================================================================
@njit(cache=True, inline="always")
def pulse_rel(t, omega, phase, pcos, psin):
    th = omega * t + phase
    s = 0.0
    for k in range(pcos.shape[0]):
        if pcos[k] != 0.0:  # (a sinusoid has no cosine: skip the call)
            s += pcos[k] * math.cos((k + 1) * th)
        if psin[k] != 0.0:
            s += psin[k] * math.sin((k + 1) * th)
    return s


@njit(cache=True)
def trajectory_pulse(
    u0,
    key,
    kind,
    method,
    sd,
    tau_c,
    spike_amp,
    spike_t,
    spike_w,
    omega,
    phase,
    pcos,
    psin,
    abar,
    zeta,
    lam,
    dt,
    n_steps,
    t_max,
    x_div,
    sd_q=0.0,
):
    """:func:`trajectory` with the pulsatile mean flow (same noise stream per key; a
    quenched offset, RMS ``sd_q``, is added to the pulsing flow like the OU part)."""
    two_zeta = 2.0 * zeta
    inv_lam = 1.0 / lam
    sub = 2 if method == _RK4 else 1
    a_s, b_s = ou_step_coefficients(dt / sub, tau_c, sd)
    ctr = np.uint64(0)
    random = is_random(kind, sd)
    q, xi = run_start(kind, random, 0.0, sd, sd_q, key)  # q: the run's offset alone
    x = 0.0
    y = 0.0
    pa = u0 * (1.0 + pulse_rel(0.0, omega, phase, pcos, psin))
    for n in range(n_steps):
        t0 = n * dt
        na, nm, nb, xi, ctr = drive(
            kind, random, sub, q, xi, key, ctr, a_s, b_s, sd, t0, dt, spike_amp, spike_t, spike_w
        )
        pm = u0 * (1.0 + pulse_rel(t0 + 0.5 * dt, omega, phase, pcos, psin))
        pb = u0 * (1.0 + pulse_rel((n + 1) * dt, omega, phase, pcos, psin))
        x1, y1 = step(method, x, y, pa + na, pm + nm, pb + nb, dt, two_zeta, inv_lam, abar)
        if not (x1 < x_div):
            t = t0 + dt * locate(x, y, x1, y1, dt, x_div)
            if t > t_max:
                return np.inf, n + 1
            return t, n + 1
        x = x1
        y = y1
        pa = pb
    return np.inf, n_steps


@njit(cache=True, parallel=True)
def run_chunk_pulse(
    u0,
    iu,
    r0,
    r1,
    seed,
    kind,
    method,
    sigma,
    tau_c,
    spike_amp,
    spike_t,
    spike_w,
    omega,
    phase,
    pcos,
    psin,
    abar,
    zeta,
    lam,
    dt,
    n_steps,
    t_max,
    x_div,
    sigma_q=0.0,
):
    """:func:`run_chunk` with the pulsatile drive (runs in parallel; same streams)."""
    n = r1 - r0
    out = np.empty(n)
    steps = np.empty(n, dtype=np.int64)
    sd = sigma * abs(u0)
    sd_q = sigma_q * abs(u0)
    amp = spike_amp * u0
    for j in prange(n):
        key = stream_key(seed, iu, r0 + j)
        out[j], steps[j] = trajectory_pulse(
            u0,
            key,
            kind,
            method,
            sd,
            tau_c,
            amp,
            spike_t,
            spike_w,
            omega,
            phase,
            pcos,
            psin,
            abar,
            zeta,
            lam,
            dt,
            n_steps,
            t_max,
            x_div,
            sd_q,
        )
    return out, steps
