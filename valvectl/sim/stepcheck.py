"""Refuse a step ``dt`` that is too large for a scheme (instead of wrong numbers).

The scheme must resolve the fastest time scale the trajectory meets before it is
declared diverged. Bound the spectral radius of the Jacobian of the system over the
region it explores, ``0 <= x <= x_div`` and ``|U| <= U_max``::

    rho = |U - 2 zeta| / 2 + sqrt((U - 2 zeta)^2 / 4 + |2 x/lambda - (1 - U^2)|)

(eigenvalues of ``[[0, 1], [2x/lambda - (1 - U^2), U - 2 zeta]]``), maximised over the
corners of that box, and at least the forcing rate ``U_max sqrt(abar / x_div)``: the
constant forcing ``U^2 abar`` is not in the Jacobian, yet it moves ``x`` from rest to
``x_div`` in ``sqrt(2 x_div / (U^2 abar))``; ignoring it let a very large ``--abar`` run
with steps far longer than the whole trajectory (t_wait 72x too long at ``abar = 1e8``,
issue 16 item 11). Measured against solve_ivp (DOP853, rtol 1e-12; U0 = 0.3 and 0.9,
abar = 1e3 .. 1e8, tests/test_hostile_options.py): at ``dt`` = 1 / that rate the noise-free
waiting time is within 2e-4, at 3 / rate within 3 %, at 10 / rate off by up to 3x.
``U_max = U0_max (1 + 3 sigma)`` for random noise (the 3-sigma
excursions; rarer ones happen when the run is diverging anyway), ``U0_max (1 + Delta)``
for a spike.

Limits on ``dt * rho`` per method (measured, docs/model.md): they keep the scheme inside
its absolute-stability region with margin and keep the per-step error of the
divergence-time location small: rk4 1.2 (stability edge 2.8), heun 0.5 (edge 2),
euler 0.15 (Euler amplifies the lightly damped oscillation unless
``dt < 2 |Re mu| / |mu|^2`` ~ 0.26 at the defaults).

Stability is not accuracy: a stable euler/heun step still adds a spurious growth to the
oscillation in the well, which matters where the physical growth or decay is slow
(``2 zeta - U0 ~ 0``). So, for every ``U0`` that has a well (below the saddle-node; past
it the run escapes without oscillating), :func:`accuracy_error` linearises the system
about the well's bottom ``x_-(U0)`` (eigenvalue ``mu``, mean flow: the noise averages
out of the slow amplitude dynamics) and takes the scheme's exact error in the growth
rate of that linear oscillation, ``delta = |ln|R(mu dt)|/dt - Re mu|`` (``R`` the
method's stability polynomial: euler ``1 + z``, heun ``1 + z + z^2/2``, rk4 to
``z^4/24``; ``delta ~ |mu|^2 dt/2``, ``|mu|^4 dt^3/8``, ``|mu|^6 dt^5/144``). The
error it accumulates over the time the run remembers it must stay below ``ACC_LIMIT``:
``delta T <= 0.05`` with ``T = min(t_max, L/Re mu)`` for a growing oscillation (``L =
max(1, ln(x_div/x_-))`` e-folds from the start at rest to divergence: ``delta T`` is then
the relative error of the waiting time) and ``T = min(t_max, 1/|Re mu|)`` for a decaying
one (its memory; ``delta T`` is the relative error of the damping). Measured: on the
noise-free stress grid (tests/test_stress_numerics.py) accepted steps keep waiting times
within 3 % + one step; with OU noise at the benchmark's U0 = 0.29 (decaying, noise-driven
escape) the error of the mean waiting time is ~0.6 ``delta T``, so <= 3 %.
rk4 is never limited by it before its stability bound at practical steps.

Quenched noise (one offset per run, held): a run is the noise-free model at its own flow
``U = U0 (1 + sigma N)``, so the mean-flow argument does not apply; the accuracy check then
runs over the flows the runs have, ``U0 (1 + q)`` for ``q`` on a grid of
``[-3 sigma, 3 sigma]`` (``u0_spread = 3 sigma``), and the stability bound uses
``U_max = U0_max (1 + 3 sigma)`` as for OU.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from valvectl.numerics import bisect
from valvectl.sim.model import Params

DT_LIMIT = {"rk4": 1.2, "heun": 0.5, "euler": 0.15}
#: OU noise: dt <= OU_LIMIT * tau_c. The schemes see the OU path only at t, t + dt/2,
#: t + dt; their quadrature of Xi over a step biases its integrated variance by ~0.06
#: (rk4), 0.17 (heun), 0.33 (euler) times dt/tau_c, and when dt >> tau_c the sampled
#: values are nearly independent and the integrated noise is inflated ~dt/(4 tau_c).
OU_LIMIT = 0.5
#: accuracy: the scheme's error in the growth/decay rate of the linear oscillation in the
#: well, times the run's memory of it, must stay below ACC_LIMIT (relative)
ACC_LIMIT = 0.05

_STABILITY_POLY = {
    "euler": (1.0, 1.0),
    "heun": (1.0, 1.0, 0.5),
    "rk4": (1.0, 1.0, 0.5, 1.0 / 6.0, 1.0 / 24.0),
}


def spectral_bound(params: Params, u_max: float, x_div: float) -> float:
    """Upper bound of the Jacobian's spectral radius over ``0<=x<=x_div``, ``|U|<=u_max``."""
    rho = 0.0
    for u in (0.0, u_max, -u_max, min(max(2 * params.zeta, -u_max), u_max)):
        g = u - 2.0 * params.zeta
        for x in (0.0, x_div):
            k = abs(2.0 * x / params.lam - (1.0 - u * u))
            rho = max(rho, abs(g) / 2.0 + math.sqrt(g * g / 4.0 + k))
    return max(rho, forcing_rate(params, u_max, x_div))


def forcing_rate(params: Params, u_max: float, x_div: float) -> float:
    """``U_max sqrt(abar / x_div)``: the inverse of the time the forcing ``U^2 abar``
    takes to move ``x`` from rest to ``x_div`` (up to sqrt 2); inf if it overflows."""
    with np.errstate(over="ignore"):
        r = float(np.float64(u_max) * np.sqrt(np.float64(params.abar) / x_div))
    return r if math.isfinite(r) else math.inf


def well_eigenvalue(u0: float, params: Params) -> tuple[complex, float] | None:
    """Eigenvalue ``mu`` (growing or least-damped) of the linearisation about the well's
    bottom ``x_-(U0)`` and ``x_-`` itself; None where there is no well (past the
    saddle-node) or nothing moves (``U0 = 0``, or ``abar = 0``: the start is a fixed
    point)."""
    from valvectl.sim.model import equilibria, saddle_node_u0

    if not 0 < u0 < saddle_node_u0(params):  # past it (and on the U0 > 1 branch of
        return None  # equilibria, x+- < 0) the run escapes
    xm = float(equilibria(np.array([u0]), params)[0][0])
    if not (math.isfinite(xm) and xm > 0):  # abar = 0: the start is a fixed point
        return None
    g = u0 - 2.0 * params.zeta
    k = 2.0 * xm / params.lam - (1.0 - u0 * u0)
    return g / 2.0 + cmath.sqrt(g * g / 4.0 + k), xm


def accuracy_error(
    method: str, dt: float, u0: float, params: Params, *, t_max: float, x_div: float
) -> float:
    """Relative amplitude error ``delta T`` the scheme's spurious growth rate
    accumulates over the run's memory (module docstring); 0 where there is no well."""
    w = well_eigenvalue(u0, params)
    if w is None:
        return 0.0
    mu, xm = w
    r = 0.0j
    z = mu * dt
    for c in reversed(_STABILITY_POLY[method]):
        r = r * z + c
    delta = abs(math.log(abs(r)) / dt - mu.real) if abs(r) > 0 else math.inf
    if mu.real > 0:  # growing: the error accumulates until divergence, ~L e-folds
        big_l = max(1.0, math.log(x_div / xm)) if xm > 0 else 1.0
        horizon = min(t_max, big_l / mu.real)
    elif mu.real < 0:  # decaying: the error at t weighs t exp(Re mu t), at most 1/|Re mu|
        horizon = min(t_max, 1.0 / -mu.real)
    else:
        horizon = t_max
    return delta * horizon


def max_accurate_dt(
    method: str, u0: float, params: Params, *, t_max: float, x_div: float, hi: float
) -> float:
    """Largest ``dt <= hi`` with ``accuracy_error <= ACC_LIMIT`` (bisection; the error
    grows with dt below the stability bound)."""

    def ok(h):
        return accuracy_error(method, h, u0, params, t_max=t_max, x_div=x_div) <= ACC_LIMIT

    if ok(hi):
        return hi
    lo, _ = bisect(lambda h: not (h > 0 and ok(h)), 0.0, hi, max_iter=60)
    return lo


def max_dt(
    method: str, params: Params, u_max: float, x_div: float, *, tau_c: float | None = None
) -> float:
    """Largest accepted step for ``method`` (with ``tau_c``: also ``<= OU_LIMIT tau_c``)."""
    lim = DT_LIMIT[method] / spectral_bound(params, u_max, x_div)
    return lim if tau_c is None else min(lim, OU_LIMIT * tau_c)


def _down(x: float) -> str:
    """``x`` rounded *down* to 3 significant digits (a printed limit must be accepted)."""
    if not (math.isfinite(x) and x > 0):
        return f"{x:g}"
    e = math.floor(math.log10(x)) - 2
    return f"{math.floor(x / 10.0**e) * 10.0**e:.3g}"


def accuracy_flows(u0, u0_spread: float = 0.0) -> np.ndarray:
    """The flows the accuracy check visits: each ``u0``, and with a quenched offset of
    relative half-width ``u0_spread`` also ``u0 (1 + q)``, ``q`` on a 25-point grid of
    ``[-u0_spread, u0_spread]`` (negative flows dropped)."""
    u = np.unique(np.asarray(u0, dtype=float))
    if u0_spread > 0:
        q = np.linspace(-u0_spread, u0_spread, 25)
        u = np.unique(np.concatenate([u, (u[:, None] * (1.0 + q[None, :])).ravel()]))
        u = u[u >= 0]
    return u


def check_dt(
    method: str,
    dt: float,
    params: Params,
    u_max: float,
    x_div: float,
    *,
    tau_c: float | None = None,
    u0=None,
    t_max: float | None = None,
    u0_spread: float = 0.0,
) -> None:
    """Raise ``ValueError`` with an explanation if ``dt`` is too large for ``method``.

    ``tau_c``: the OU correlation time when the noise is OU (None otherwise).
    ``u0`` and ``t_max`` (both or neither): also check accuracy at every mean flow
    ``u0`` (the spurious growth of the oscillation in the well, module docstring).
    ``u0_spread``: relative half-width of a quenched offset (``3 sigma``): the accuracy
    check then covers every flow a run may have (:func:`accuracy_flows`).
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number (got {dt})")
    if tau_c is not None and dt > OU_LIMIT * tau_c:
        raise ValueError(
            f"dt = {dt:g} is too large for OU noise with tau_c = {tau_c:g}: the scheme "
            f"samples the noise only at the step's ends/middle, so dt must be <= "
            f"{_down(OU_LIMIT * tau_c)} (dt <= {OU_LIMIT} tau_c); use a smaller --dt"
        )
    lim = max_dt(method, params, u_max, x_div)
    if dt > lim:
        raise ValueError(
            f"dt = {dt:g} is too large for method {method!r} here: with |U| up to "
            f"{u_max:.3g} and x_div = {x_div:g} the fastest rate is "
            f"{spectral_bound(params, u_max, x_div):.3g} /tau"
            + (
                " (set by the forcing U^2 abar, which takes x from rest to x_div in ~1/rate)"
                if forcing_rate(params, u_max, x_div) >= spectral_bound(params, u_max, x_div)
                else ""
            )
            + f", so dt must be <= {_down(lim)} "
            f"(dt * rate <= {DT_LIMIT[method]}); use a smaller --dt"
            + ("" if method == "rk4" else " or --method rk4")
        )
    if u0 is None or t_max is None:
        return
    errs = [
        (accuracy_error(method, dt, float(u), params, t_max=t_max, x_div=x_div), float(u))
        for u in accuracy_flows(u0, u0_spread)
    ]
    err, u_bad = max(errs)
    if err > ACC_LIMIT:
        acc = max_accurate_dt(method, u_bad, params, t_max=t_max, x_div=x_div, hi=dt)
        mu, _ = well_eigenvalue(u_bad, params)
        raise ValueError(
            f"dt = {dt:g} is too large for method {method!r} here: at "
            f"{'U' if u0_spread > 0 else 'U0'} = {u_bad:g} the "
            f"oscillation in the well {'grows' if mu.real >= 0 else 'decays'} at only "
            f"{abs(mu.real):.3g} /tau and the "
            f"scheme's spurious growth would shift that rate by {100 * err:.0f} % over the "
            f"run's memory (limit {100 * ACC_LIMIT:.0f} %), so dt must be <= {_down(acc)}; "
            "use a smaller --dt" + ("" if method == "rk4" else " or --method rk4")
        )
