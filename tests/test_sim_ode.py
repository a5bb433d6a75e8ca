"""The plain-Python DOP853 (valvectl.sim.ode) against closed forms and against
scipy.integrate.solve_ivp(method="DOP853"), and the thresholds it gives against the
thresholds solve_ivp gives (the integrator the threshold search used before)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from valvectl.sim import threshold as thr
from valvectl.sim.model import Params, accel
from valvectl.sim.ode import Event, Result, dop853


def _damped(omega0: float, gamma: float):
    """x'' + 2 gamma x' + omega0^2 x = 0, x(0) = 1, x'(0) = 0: closed form."""
    wd = math.sqrt(omega0**2 - gamma**2)

    def exact(t):
        e = math.exp(-gamma * t)
        x = e * (math.cos(wd * t) + gamma / wd * math.sin(wd * t))
        v = -e * (omega0**2 / wd) * math.sin(wd * t)
        return x, v

    def f(t, s):
        return (s[1], -2.0 * gamma * s[1] - omega0**2 * s[0])

    return f, exact, wd


def test_dop853_matches_the_closed_form_at_rtol_1e_12():
    f, exact, _ = _damped(1.3, 0.1)
    res = dop853(f, 0.0, (1.0, 0.0), 20.0, rtol=1e-12, atol=1e-14)
    assert res.event is None and res.t == 20.0
    xe, ve = exact(20.0)
    # global error of an 8th-order method at rtol 1e-12 over ~4 periods: ~1e-12
    assert res.y[0] == pytest.approx(xe, abs=1e-11)
    assert res.y[1] == pytest.approx(ve, abs=1e-11)


def test_events_are_located_on_the_dense_output_with_direction_and_terminal():
    f, exact, wd = _damped(1.3, 0.1)
    gamma = 0.1
    # x' = 0 (turning points) at t = k pi / wd: take every zero of v (direction 0,
    # non-terminal; v(0) = 0 counts, as in solve_ivp) and stop at the first up-crossing
    # of x through 0.5 (terminal)
    t_turn = [k * math.pi / wd for k in range(0, 6)]
    res = dop853(
        f,
        0.0,
        (1.0, 0.0),
        100.0,
        events=(Event(lambda t, s: s[1], 0, terminal=False), Event(lambda t, s: s[0] - 0.5, +1)),
    )
    turns = [t for i, t, _ in res.events if i == 0]
    assert res.event == 1
    assert 0 < len(turns) <= len(t_turn)
    # the dense output is 7th order: event times to ~1e-11
    np.testing.assert_allclose(turns, t_turn[: len(turns)], atol=1e-10)
    x_at, _ = exact(res.t)
    assert x_at == pytest.approx(0.5, abs=1e-10) and res.y[0] == pytest.approx(0.5, abs=1e-10)
    # the up-crossing of 0.5 is after the first minimum (x = -exp(-gamma pi/wd) < 0.5)
    assert t_turn[1] < res.t < t_turn[2]
    assert math.exp(-gamma * t_turn[1]) > 0.5


def _scipy_dop853(f, t0, y0, t_bound, *, rtol, atol, events=()):
    """The same call through solve_ivp (the reference)."""
    from scipy.integrate import solve_ivp

    fns = []
    for ev in events:

        def g(t, s, _g=ev.g):
            return _g(t, (float(s[0]), float(s[1])))

        g.terminal, g.direction = ev.terminal, ev.direction
        fns.append(g)
    sol = solve_ivp(
        lambda t, s: list(f(t, (float(s[0]), float(s[1])))),
        (t0, t_bound),
        list(y0),
        method="DOP853",
        rtol=rtol,
        atol=atol,
        events=fns,
    )
    hits = [(sol.t_events[i][0], i) for i in range(len(fns)) if sol.t_events[i].size]
    if not hits:
        return Result(None, float(sol.t[-1]), tuple(sol.y[:, -1]), sol.nfev, sol.t.size - 1, ())
    t, i = min(hits)
    y = tuple(float(v) for v in sol.y_events[i][0])
    return Result(i, float(t), y, sol.nfev, sol.t.size - 1, ())


@pytest.mark.parametrize("u0", [0.25, 0.2935, 0.2937, 0.30])
def test_dop853_takes_the_steps_solve_ivp_takes(u0):
    p = Params()
    tz, il = 2 * p.zeta, 1 / p.lam

    def f(t, s):
        return (s[1], accel(s[0], s[1], u0, tz, il, p.abar))

    ev = (Event(lambda t, s: s[0] - 1.0, +1), Event(lambda t, s: s[1] if t > 0 else 1, -1))
    ours = dop853(f, 0.0, (0.0, 0.0), 200.0, rtol=1e-12, atol=1e-14, events=ev)
    ref = _scipy_dop853(f, 0.0, (0.0, 0.0), 200.0, rtol=1e-12, atol=1e-14, events=ev)
    assert ours.event == ref.event
    # same method, same controller: the same number of steps (rounding in the stage
    # sums could change it by one in rare cases), and the same event to ~rtol
    assert abs(ours.nsteps - ref.nsteps) <= 1
    assert ours.t == pytest.approx(ref.t, rel=1e-10)
    np.testing.assert_allclose(ours.y, ref.y, rtol=1e-9, atol=1e-11)


GRID = [
    Params(),  # the paper's
    Params(abar=0.67, zeta=0.2505276, lam=0.311),  # the calibration's zeta (U0* = 0.29)
    Params(abar=1.34, zeta=0.3, lam=0.5),
    Params(abar=0.2, zeta=0.45, lam=2.0),
    Params(abar=0.4, zeta=0.35, lam=0.8),
    Params(abar=0.67, zeta=0.9, lam=0.311),  # strongly damped: the triangle criterion
]


@pytest.mark.parametrize("p", GRID, ids=lambda p: f"{p.abar}-{p.zeta}-{p.lam}")
def test_u0_star_equals_the_solve_ivp_threshold(p, monkeypatch):
    x_div = max(1.0, 2.0 * p.lam)  # above every saddle x+ <= lambda
    ours = thr.u0_star(p, x_div=x_div)
    monkeypatch.setattr(thr, "dop853", _scipy_dop853)
    ref = thr.u0_star(p, x_div=x_div)
    # both bisect to a 1e-9 bracket; the decisions differ only where the two
    # integrations' rounding puts U0 on different sides of the separatrix (~1e-12)
    assert ours == pytest.approx(ref, abs=1e-9)


def test_calibrated_zeta_equals_the_solve_ivp_one(monkeypatch):
    ours = thr.zeta_from_u0_star(0.29, 0.67, 0.311)
    monkeypatch.setattr(thr, "dop853", _scipy_dop853)
    ref = thr.zeta_from_u0_star(0.29, 0.67, 0.311)
    assert ours == pytest.approx(ref, abs=1e-9)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="t_bound"):
        dop853(lambda t, s: (0.0,), 1.0, (0.0,), 0.5)
    with pytest.raises(ValueError, match="rtol"):
        dop853(lambda t, s: (0.0,), 0.0, (0.0,), 1.0, rtol=0.0)
