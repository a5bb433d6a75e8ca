"""Pulsatile drive (issue 15): U0c(A, Omega) against an independent solve_ivp reference,
A = 0 against ``threshold``, the quasi-static and fast limits of docs/pulsatile.md, the
schemes' orders with the drive, the non-monotone report, the step check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from valvectl.sim import pulse
from valvectl.sim.model import Params, saddle_node_u0

P = Params()
TMAX = 40 * math.pi


# ------------------------------------------------------------ independent reference
def ref_closes(u0, amp, omega, phase=0.0, *, t_max=TMAX, x_div=1.0, p=P):
    """Does the run from rest reach x_div by t_max? DOP853, rtol 1e-11 (no shared code
    with the kernel: its own right-hand side, adaptive steps, event location)."""
    from scipy.integrate import solve_ivp

    def f(t, s):
        u = u0 * (1.0 + amp * math.sin(omega * t + phase))
        x, y = s
        return [y, (u - 2 * p.zeta) * y + x * x / p.lam - (1 - u * u) * x + u * u * p.abar]

    def hit(t, s):
        return s[0] - x_div

    hit.terminal = True
    hit.direction = 1
    sol = solve_ivp(
        f, (0.0, t_max), [0.0, 0.0], method="DOP853", rtol=1e-11, atol=1e-13, events=hit
    )
    return sol.t_events[0].size > 0


def ref_bisect(lo, hi, closes, tol=1e-8):
    assert not closes(lo) and closes(hi), (lo, hi)
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        if closes(mid):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def ref_critical(amp, omega, phase=0.0, *, n_scan=pulse.DEFAULT_SCAN, t_max=TMAX):
    """The same definition (first crossing of the same scan grid), all by solve_ivp."""
    u_max = pulse.default_u_max(amp, P)
    grid = u_max * np.arange(1, n_scan + 1) / n_scan
    first = next(j for j, u in enumerate(grid) if ref_closes(u, amp, omega, phase, t_max=t_max))
    lo = grid[first - 1] if first else 0.0
    return ref_bisect(lo, grid[first], lambda u: ref_closes(u, amp, omega, phase, t_max=t_max))


# ------------------------------------------------------------ agreement, A = 0
def test_a0_reproduces_threshold_to_the_tolerance():
    from valvectl.sim.threshold import u0_star

    us = u0_star(P, tol=1e-10)
    for tol in (1e-6, 1e-9):
        u, mono = pulse.critical_mean_flow([0.0, 0.0], [0.25, 4.0], P, tol=tol)
        # the bracket is < tol U0c; the rk4 error at dt = 0.02 is ~1e-10 (order 4, below)
        assert np.all(np.abs(u - us) <= tol * us + 2e-10), (u, us)
        assert mono.all()


@pytest.mark.parametrize("amp,omega", [(0.2, 1.0), (0.4, 4.0), (0.4, 0.25)])
def test_agrees_with_the_solve_ivp_reference_fast_subset(amp, omega):
    u, mono = pulse.critical_mean_flow([amp], [omega], P, tol=1e-8)
    # reference bisection on the kernel's scan bracket (the full reference scan: slow test)
    grid_step = pulse.default_u_max(amp, P) / pulse.DEFAULT_SCAN
    j = math.ceil(u[0] / grid_step - 1e-9)
    ref = ref_bisect((j - 1) * grid_step, j * grid_step, lambda v: ref_closes(v, amp, omega))
    assert abs(u[0] - ref) <= 1e-6 * ref, (u[0], ref)  # target 1e-3; measured ~1e-9
    assert mono[0]


@pytest.mark.slow
def test_agrees_with_the_reference_on_the_grid():
    amps = [0.0, 0.1, 0.2, 0.3, 0.4]
    omegas = [0.25, 0.5, 1.0, 2.0, 4.0]
    a, w = np.meshgrid(amps, omegas, indexing="ij")
    u, mono = pulse.critical_mean_flow(a, w, P, tol=1e-8)
    worst = 0.0
    for k, (ak, wk) in enumerate(zip(a.ravel(), w.ravel(), strict=True)):
        ref = ref_critical(float(ak), float(wk))
        worst = max(worst, abs(u[k] - ref) / ref)
    assert worst <= 1e-3, worst  # the bar; measured worst ~ 3e-9 (docs)
    assert worst <= 1e-6, worst


def test_scheme_step_error_of_u0c_is_order_4():
    amps, omegas = np.array([0.2, 0.4]), np.array([1.0, 4.0])
    ref, _ = pulse.critical_mean_flow(amps, omegas, P, dt=0.005, tol=1e-13)
    errs = []
    for dt in (0.0625, 0.03125):
        u, _ = pulse.critical_mean_flow(amps, omegas, P, dt=dt, tol=1e-13)
        errs.append(np.max(np.abs(u - ref) / ref))
    order = math.log2(errs[0] / errs[1])
    assert 3.3 < order < 4.7, (errs, order)
    # at the default step the step error is far below the default tolerance 1e-6
    u, _ = pulse.critical_mean_flow(amps, omegas, P, tol=1e-13)
    assert np.max(np.abs(u - ref) / ref) < 1e-8


# -------------------------------------------------------- convergence orders with the drive
@pytest.mark.parametrize("method,code,order", [("euler", 0, 1), ("heun", 1, 2), ("rk4", 2, 4)])
def test_schemes_keep_their_orders_with_the_drive(method, code, order):
    from scipy.integrate import solve_ivp

    u0, amp, omega, phase, t_end = 0.2, 0.4, 2.0, 0.7, 20.0

    def f(t, s):
        u = u0 * (1.0 + amp * math.sin(omega * t + phase))
        return [
            s[1],
            (u - 2 * P.zeta) * s[1] + s[0] ** 2 / P.lam - (1 - u * u) * s[0] + u * u * P.abar,
        ]

    ref = solve_ivp(f, (0, t_end), [0.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
    dts = {"euler": (0.01, 0.005, 0.0025), "heun": (0.04, 0.02, 0.01), "rk4": (0.1, 0.05, 0.025)}[
        method
    ]
    errs = []
    for dt in dts:
        n = round(t_end / dt)
        xs, ys = pulse.pulse_path(u0, amp, omega, phase, code, P.abar, P.zeta, P.lam, dt, n)
        errs.append(math.hypot(xs[-1] - ref[0], ys[-1] - ref[1]))
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert abs(slope - order) < 0.25, (errs, slope)


# ------------------------------------------------------------------ the two limits
@pytest.mark.parametrize("amp", [0.2, 0.4])
def test_quasi_static_limit(amp):
    """Omega -> 0: U0c (1 + A) = U0_sn + s Omega + O(Omega^2) (docs/pulsatile.md 2)."""
    usn = saddle_node_u0(P)
    s = pulse.quasi_static_slope(amp, P)
    qs = pulse.quasi_static_limit(amp, P)
    dev = []
    for w in (0.02, 0.01, 0.005):
        u, mono = pulse.critical_mean_flow([amp], [w], P, t_max=2 * math.pi / w, tol=1e-9)
        assert mono[0]
        # leading order: U0c -> U0_sn/(1 + A) with an O(Omega) relative error
        assert 0 < (u[0] - qs) / qs < 1.2 * s * w / usn
        dev.append((u[0] * (1 + amp) - usn) / (s * w) - 1.0)
    # the slope of the first correction, with a remainder shrinking like Omega
    assert all(abs(d) < 0.4 * w for d, w in zip(dev, (0.02, 0.01, 0.005), strict=True)), dev
    assert abs(dev[2]) < 0.7 * abs(dev[0]), dev


def _averaged_closes(u0, amp, v0):
    from scipy.integrate import solve_ivp

    ul, wsq = pulse.averaged_params(u0, amp)

    def f(t, s):
        return [
            s[1],
            (ul - 2 * P.zeta) * s[1] + s[0] ** 2 / P.lam - (1 - wsq) * s[0] + wsq * P.abar,
        ]

    def hit(t, s):
        return s[0] - 1.0

    hit.terminal = True
    hit.direction = 1
    sol = solve_ivp(f, (0, TMAX), [0.0, v0], method="DOP853", rtol=1e-11, atol=1e-13, events=hit)
    return sol.t_events[0].size > 0


def averaged_threshold(amp, omega=None, phase=0.0):
    def kick(u):
        return 0.0 if omega is None else pulse.fast_kick(u, amp, omega, phase, P)

    return ref_bisect(0.25, 0.31, lambda u: _averaged_closes(u, amp, kick(u)), tol=1e-10)


@pytest.mark.parametrize("amp,phase", [(0.4, 0.0), (0.3, math.pi)])
def test_fast_limit_is_the_averaged_equation(amp, phase):
    """Omega -> inf: the averaged equation (<U^2> = U0^2 (1 + A^2/2)) with the initial
    kick of the fast motion; its error is O(Omega^-2) (docs/pulsatile.md 3)."""
    a0 = averaged_threshold(amp)
    r1 = []
    for w in (16.0, 32.0, 64.0):
        u, _ = pulse.critical_mean_flow([amp], [w], P, phase=phase, tol=1e-11)
        rel0 = abs(u[0] - a0) / a0
        assert rel0 < 0.05 / w  # leading order: O(1/Omega) at most
        a1 = averaged_threshold(amp, w, phase)
        r1.append((u[0] - a1) / a1 * w * w)
    # first order: the error times Omega^2 settles to a constant (O(Omega^-2))
    assert max(abs(v) for v in r1) < 0.02, r1
    assert abs(r1[2] - r1[1]) < 0.35 * abs(r1[1]), r1


def test_averaging_coefficients():
    u, wsq = pulse.averaged_params(0.3, 0.4)
    t = np.linspace(0, 2 * math.pi, 100001)[:-1]
    uu = 0.3 * (1 + 0.4 * np.sin(t + 0.3))
    assert u == pytest.approx(uu.mean(), rel=1e-12)
    assert wsq == pytest.approx((uu**2).mean(), rel=1e-12)


# ------------------------------------------------------------------ non-monotone sets
def test_non_monotone_closing_set_is_reported_and_real():
    amp, omega, phase = 0.35, 0.925, math.pi / 2
    um = pulse.default_u_max(amp, P)
    u0c, mono, brk = pulse.critical_points(
        np.array([amp]),
        np.array([omega]),
        phase,
        np.array([um]),
        pulse.DEFAULT_SCAN,
        1e-8,
        P.abar,
        P.zeta,
        P.lam,
        0.02,
        round(TMAX / 0.02),
        TMAX,
        1.0,
    )
    assert not mono[0] and brk[0] >= 1
    grid = um * np.arange(1, pulse.DEFAULT_SCAN + 1) / pulse.DEFAULT_SCAN
    closes = [
        pulse.pulse_wait(
            g, amp, omega, phase, 2, P.abar, P.zeta, P.lam, 0.02, round(TMAX / 0.02), TMAX, 1.0
        )
        < np.inf
        for g in grid
    ]
    first = closes.index(True)
    gap = [g for g, c in zip(grid[first:], closes[first:], strict=True) if not c]
    # the reference agrees that a larger U0 of the scan stays open, and on the crossing
    assert gap and not ref_closes(gap[0], amp, omega, phase)
    assert ref_closes(u0c[0] * (1 + 1e-6), amp, omega, phase)
    assert not ref_closes(u0c[0] * (1 - 1e-6), amp, omega, phase)


# ------------------------------------------------------------------ step check
def test_step_check_accounts_for_omega():
    pulse.check_pulse_dt("rk4", 0.02, P, 0.5, 1.0, 4.0)
    with pytest.raises(ValueError, match=r"Omega = 40.*dt <= 0\.0125"):
        pulse.check_pulse_dt("rk4", 0.02, P, 0.5, 1.0, 40.0)
    lim = pulse.max_pulse_dt(40.0)
    pulse.check_pulse_dt("rk4", lim, P, 0.5, 1.0, 40.0)  # the printed limit is accepted
    with pytest.raises(ValueError, match="too large for method 'rk4'"):
        pulse.check_pulse_dt("rk4", 1.0, P, 0.5, 1.0, 0.1)
    assert pulse.auto_dt(4.0) == pulse.DEFAULT_DT
    assert pulse.auto_dt(100.0) == pytest.approx(0.005)
    # accepted steps at the limit keep U0c within 1e-7 of a fine step (measured 4e-8)
    pulse.OMEGA_DT_LIMIT  # noqa: B018
    for w in (16.0,):
        ref, _ = pulse.critical_mean_flow([0.4], [w], P, dt=0.02 / w, tol=1e-13)
        u, _ = pulse.critical_mean_flow([0.4], [w], P, dt=pulse.max_pulse_dt(w), tol=1e-13)
        assert abs(u[0] - ref[0]) / ref[0] < 1e-7
