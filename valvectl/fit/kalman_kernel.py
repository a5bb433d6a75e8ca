"""Compiled extended Kalman filter of Eq. 3 with OU flow noise (the prediction-error
likelihood of :mod:`valvectl.fit.identify`, method ``"kalman"``; docs/identify.md).

State ``s = (x, y, e)`` in tau units: ``x' = y``, ``y' = accel(x, y, U0 + e)`` (the
model's right-hand side, :func:`valvectl.sim.model.accel`, the one implementation of it),
``e`` the OU flow noise ``de = -e/tau_c dtau + sqrt(2/tau_c) s_u dW`` with stationary RMS
``s_u = sigma U0``, started from rest ``x = y = 0`` and ``e`` from its stationary law
(as the simulator's OU). Between frames: fixed-step rk4 of the mean, with the
second-order drift term ``tr(d2 accel P) / 2`` (``order2``; the noise enters through
``U`` and ``U^2``, so the mean is not the trajectory of the mean flow), the covariance
through the step's linearisation ``Phi = exp(F h)`` (3rd-order series) plus the OU's
exact transition variance. A frame updates with the measurement ``x_obs = x + N(0, r)``.

A predicted mean that reaches the cap before the data close (the model escapes over the
saddle too early) is absorbed there: each later open frame costs ``(x_obs - cap)^2 / s``
(continuous in the parameters as the model's closure moves past frames, like the
deterministic fit's clipped residuals).

Closure is a censoring event: the frames before the measured closure update the filter;
the first closed frame contributes ``log P(x >= cap)`` under the predicted law (``1`` if
the predicted mean diverged, past x = 2, before it: the escape is then certain), and
the frames after it carry no information the filter can use (x sits at the cap).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import valvectl._numba_cache  # noqa: F401  (keyed cache folder; before any cache=True)
from valvectl.sim import model as _model

accel = njit(cache=True, inline="always")(_model.accel)

LOG2PI = math.log(2.0 * math.pi)


@njit(cache=True, inline="always")
def _rk4(x, y, e, h, u0, a_e, two_zeta, inv_lam, abar, c2):
    # e decays exactly over the step (mean of the OU): e(s) = e exp(-s/tau_c);
    # c2: the second-order (Jensen) term of the mean's drift, held over the step
    eh = e * math.sqrt(a_e)
    e1 = e * a_e
    k1x = y
    k1y = accel(x, y, u0 + e, two_zeta, inv_lam, abar) + c2
    x2 = x + 0.5 * h * k1x
    y2 = y + 0.5 * h * k1y
    k2x = y2
    k2y = accel(x2, y2, u0 + eh, two_zeta, inv_lam, abar) + c2
    x3 = x + 0.5 * h * k2x
    y3 = y + 0.5 * h * k2y
    k3x = y3
    k3y = accel(x3, y3, u0 + eh, two_zeta, inv_lam, abar) + c2
    x4 = x + h * k3x
    y4 = y + h * k3y
    k4x = y4
    k4y = accel(x4, y4, u0 + e1, two_zeta, inv_lam, abar) + c2
    xn = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
    yn = y + h / 6.0 * (k1y + 2 * k2y + 2 * k3y + k4y)
    return xn, yn, e1


@njit(cache=True)
def _propagate(m, P, dtau, n, u0, su2, tau_c, two_zeta, inv_lam, abar, x_stop, W, order2):
    """Advance mean ``m`` and covariance ``P`` (in place) by ``dtau``; returns False if
    the mean ran past ``x_stop`` (or went non-finite). ``W``: (3, 3) work array."""
    if dtau <= 0.0:
        return True
    if n < 1:
        n = 1
    h = dtau / n
    a = math.exp(-h / tau_c)
    qd = su2 * (1.0 - a * a)
    h2 = 0.5 * h * h
    h3 = h * h * h / 6.0
    c = -1.0 / tau_c
    for _ in range(n):
        x, y, e = m[0], m[1], m[2]
        u = u0 + e
        # Jacobian F of (y, accel, -e/tau_c) at the step's start:
        # F = [[0, 1, 0], [f10, f11, f12], [0, 0, c]]
        f10 = 2.0 * x * inv_lam - (1.0 - u * u)
        f11 = u - two_zeta
        f12 = y + 2.0 * u * x + 2.0 * u * abar
        # F^2 and F^3 (rows 0, 1; row 2 of Phi is exactly (0, 0, a))
        s00, s01, s02 = f10, f11, f12
        s10, s11, s12 = f11 * f10, f10 + f11 * f11, f11 * f12 + f12 * c
        # F^3 = F^2 F: row i of F^2 times F
        t00 = s01 * f10
        t01 = s00 + s01 * f11
        t02 = s01 * f12 + s02 * c
        t10 = s11 * f10
        t11 = s10 + s11 * f11
        t12 = s11 * f12 + s12 * c
        p00 = 1.0 + h2 * s00 + h3 * t00
        p01 = h + h2 * s01 + h3 * t01
        p02 = h2 * s02 + h3 * t02
        p10 = h * f10 + h2 * s10 + h3 * t10
        p11 = 1.0 + h * f11 + h2 * s11 + h3 * t11
        p12 = h * f12 + h2 * s12 + h3 * t12
        # second-order filter: E[accel(s)] ~ accel(m) + tr(d2 accel P) / 2, with the
        # only second derivatives of accel d2/dx2 = 2/lam, d2/de2 = 2 (x + abar),
        # d2/dxde = 2 U, d2/dyde = 1 (the noise enters through U and U^2)
        c2 = 0.0
        if order2:
            c2 = P[0, 0] * inv_lam + (x + abar) * P[2, 2] + 2.0 * u * P[0, 2] + P[1, 2]
        xn, yn, en = _rk4(x, y, e, h, u0, a, two_zeta, inv_lam, abar, c2)
        m[0], m[1], m[2] = xn, yn, en
        # W = Phi P
        for j in range(3):
            W[0, j] = p00 * P[0, j] + p01 * P[1, j] + p02 * P[2, j]
            W[1, j] = p10 * P[0, j] + p11 * P[1, j] + p12 * P[2, j]
            W[2, j] = a * P[2, j]
        # P = W Phi^T + Q
        q00 = W[0, 0] * p00 + W[0, 1] * p01 + W[0, 2] * p02
        q01 = W[0, 0] * p10 + W[0, 1] * p11 + W[0, 2] * p12
        q02 = W[0, 2] * a
        q11 = W[1, 0] * p10 + W[1, 1] * p11 + W[1, 2] * p12
        q12 = W[1, 2] * a
        q22 = W[2, 2] * a + qd
        P[0, 0], P[0, 1], P[0, 2] = q00, q01, q02
        P[1, 0], P[1, 1], P[1, 2] = q01, q11, q12
        P[2, 0], P[2, 1], P[2, 2] = q02, q12, q22
        if not (xn < x_stop) or not math.isfinite(yn):
            return False
    return True


@njit(cache=True, inline="always")
def _frame_term(xo, mean, s, innov, sd, k):
    """Log-likelihood of the observation ``xo`` of frame ``k`` under the predicted
    ``N(mean, s)`` (``s``: the state's variance plus the measurement's); its standardised
    innovation and sd stored at ``innov[k]``, ``sd[k]``."""
    v = xo - mean
    innov[k] = v / math.sqrt(s)
    sd[k] = math.sqrt(s)
    return -0.5 * (LOG2PI + math.log(s) + v * v / s)


@njit(cache=True)
def trial_loglik(
    tau,
    x_obs,
    n_upd,
    censor,
    u0,
    sigma,
    tau_c,
    zeta,
    lam,
    abar,
    r,
    nsub,
    cap,
    innov,
    sd,
    order2,
):
    """Log-likelihood of one trial.

    tau : (n,) frame times in tau units (>= 0, increasing); x_obs : (n,) observed x;
    n_upd : the first ``n_upd`` frames update the filter (NaN frames skipped);
    censor : the frame ``n_upd`` is the first closed one (``log P(x >= cap)``);
    nsub : (n,) int, rk4 substeps of the interval ending at each frame (fixed while
    fitting, so that the likelihood is smooth in omega);
    innov, sd : (n,) outputs, the standardised innovations and their sd (NaN where none);
    order2 : the mean's second-order drift term (False: the plain extended filter).

    Returns (loglik, number of updates).
    """
    m = np.zeros(3)
    P = np.zeros((3, 3))
    su = sigma * u0
    su2 = su * su
    P[2, 2] = su2
    W = np.empty((3, 3))
    tc = max(tau_c, 1e-9)
    two_zeta = 2.0 * zeta
    inv_lam = 1.0 / lam
    ll = 0.0
    t_prev = 0.0
    k_used = 0
    for k in range(innov.size):
        innov[k] = np.nan
        sd[k] = np.nan
    absorbed = False
    for k in range(n_upd):
        if absorbed:
            # the mean escaped over the saddle (reached the cap) before the data did:
            # it stays there; every open frame then costs (x_obs - cap)^2 / s, which
            # is continuous in the parameters as the model's closure moves past frames
            a = math.exp(-(tau[k] - t_prev) / tc)
            m[2] *= a
            P[2, 2] = a * a * P[2, 2] + su2 * (1.0 - a * a)
            t_prev = tau[k]
            xo = x_obs[k]
            if math.isfinite(xo):
                ll += _frame_term(xo, cap, P[0, 0] + r, innov, sd, k)
                k_used += 1
            continue
        ok = _propagate(
            m,
            P,
            tau[k] - t_prev,
            nsub[k],
            u0,
            su2,
            tc,
            two_zeta,
            inv_lam,
            abar,
            cap,
            W,
            order2,
        )
        t_prev = tau[k]
        if not ok:
            absorbed = True
            m[0] = cap
            m[1] = 0.0
            if not math.isfinite(P[0, 0]) or P[0, 0] > 0.01:
                P[0, 0] = 0.01
            xo = x_obs[k]
            if math.isfinite(xo):
                ll += _frame_term(xo, cap, P[0, 0] + r, innov, sd, k)
                k_used += 1
            continue
        xo = x_obs[k]
        if not math.isfinite(xo):
            continue
        s = P[0, 0] + r
        v = xo - m[0]
        ll += _frame_term(xo, m[0], s, innov, sd, k)
        k_used += 1
        K0 = P[0, 0] / s
        K1 = P[1, 0] / s
        K2 = P[2, 0] / s
        m[0] += K0 * v
        m[1] += K1 * v
        m[2] += K2 * v
        p0 = P[0, :].copy()
        for i in range(3):
            Ki = P[i, 0] / s
            for j in range(3):
                P[i, j] -= Ki * p0[j]
        # symmetrise (round-off)
        for i in range(3):
            for j in range(i + 1, 3):
                v2 = 0.5 * (P[i, j] + P[j, i])
                P[i, j] = v2
                P[j, i] = v2
    if censor and n_upd < tau.size and not absorbed:
        ok = _propagate(
            m,
            P,
            tau[n_upd] - t_prev,
            nsub[n_upd],
            u0,
            su2,
            tc,
            two_zeta,
            inv_lam,
            abar,
            2.0,
            W,
            order2,
        )
        if ok:
            s = P[0, 0] + r
            z = (m[0] - cap) / math.sqrt(s)
            p = 0.5 * math.erfc(-z / math.sqrt(2.0))
            ll += math.log(max(p, 1e-300))
    return ll, k_used


def loglik_all(arrays, theta, sigma, tau_c_s, r, *, cap, out=None, order2=True):
    """Sum of :func:`trial_loglik` over trials. ``arrays``: list of ``(t_s, x_obs,
    n_upd, censor, q, nsub)``; ``theta = (omega, zeta, lam, abar)``; ``tau_c_s`` in s;
    ``out``: optional list of ``(innov, sd)`` buffers per trial."""
    omega, zeta, lam, abar = (float(v) for v in theta)
    total = 0.0
    for i, (t, x, n_upd, censor, q, nsub) in enumerate(arrays):
        if out is not None:
            inn, sd = out[i]
        else:
            inn, sd = np.empty(t.size), np.empty(t.size)
        ll, _ = trial_loglik(
            omega * t,
            x,
            int(n_upd),
            bool(censor),
            q / omega,
            float(sigma),
            tau_c_s * omega,
            zeta,
            lam,
            abar,
            float(r),
            nsub,
            float(cap),
            inn,
            sd,
            bool(order2),
        )
        total += ll
    return total
