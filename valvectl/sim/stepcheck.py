"""Refuse a step ``dt`` that is too large for a scheme (instead of wrong numbers).

The scheme must resolve the fastest time scale the trajectory meets before it is
declared diverged. Bound the spectral radius of the Jacobian of the system over the
region it explores, ``0 <= x <= x_div`` and ``|U| <= U_max``::

    rho = |U - 2 zeta| / 2 + sqrt((U - 2 zeta)^2 / 4 + |2 x/lambda - (1 - U^2)|)

(eigenvalues of ``[[0, 1], [2x/lambda - (1 - U^2), U - 2 zeta]]``), maximised over the
corners of that box. ``U_max = U0_max (1 + 3 sigma)`` for random noise (the 3-sigma
excursions; rarer ones happen when the run is diverging anyway), ``U0_max (1 + Delta)``
for a spike.

Limits on ``dt * rho`` per method (measured, docs/model.md): they keep the scheme inside
its absolute-stability region with margin and keep the per-step error of the
divergence-time location small: rk4 1.2 (stability edge 2.8), heun 0.5 (edge 2),
euler 0.15 (Euler amplifies the lightly damped oscillation unless
``dt < 2 |Re mu| / |mu|^2`` ~ 0.26 at the defaults).
"""

from __future__ import annotations

import math

from valvectl.sim.model import Params

DT_LIMIT = {"rk4": 1.2, "heun": 0.5, "euler": 0.15}
#: OU noise: dt <= OU_LIMIT * tau_c. The schemes see the OU path only at t, t + dt/2,
#: t + dt; their quadrature of Xi over a step biases its integrated variance by ~0.06
#: (rk4), 0.17 (heun), 0.33 (euler) times dt/tau_c, and when dt >> tau_c the sampled
#: values are nearly independent and the integrated noise is inflated ~dt/(4 tau_c).
OU_LIMIT = 0.5


def spectral_bound(params: Params, u_max: float, x_div: float) -> float:
    """Upper bound of the Jacobian's spectral radius over ``0<=x<=x_div``, ``|U|<=u_max``."""
    rho = 0.0
    for u in (0.0, u_max, -u_max, min(max(2 * params.zeta, -u_max), u_max)):
        g = u - 2.0 * params.zeta
        for x in (0.0, x_div):
            k = abs(2.0 * x / params.lam - (1.0 - u * u))
            rho = max(rho, abs(g) / 2.0 + math.sqrt(g * g / 4.0 + k))
    return rho


def max_dt(method: str, params: Params, u_max: float, x_div: float, *,
           tau_c: float | None = None) -> float:
    """Largest accepted step for ``method`` (with ``tau_c``: also ``<= OU_LIMIT tau_c``)."""
    lim = DT_LIMIT[method] / spectral_bound(params, u_max, x_div)
    return lim if tau_c is None else min(lim, OU_LIMIT * tau_c)


def check_dt(method: str, dt: float, params: Params, u_max: float, x_div: float, *,
             tau_c: float | None = None) -> None:
    """Raise ``ValueError`` with an explanation if ``dt`` is too large for ``method``.

    ``tau_c``: the OU correlation time when the noise is OU (None otherwise).
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number (got {dt})")
    if tau_c is not None and dt > OU_LIMIT * tau_c:
        raise ValueError(
            f"dt = {dt:g} is too large for OU noise with tau_c = {tau_c:g}: the scheme "
            f"samples the noise only at the step's ends/middle, so dt must be <= "
            f"{OU_LIMIT * tau_c:.3g} (dt <= {OU_LIMIT} tau_c); use a smaller --dt")
    lim = max_dt(method, params, u_max, x_div)
    if dt > lim:
        raise ValueError(
            f"dt = {dt:g} is too large for method {method!r} here: with |U| up to "
            f"{u_max:.3g} and x_div = {x_div:g} the fastest rate is "
            f"{spectral_bound(params, u_max, x_div):.3g} /tau, so dt must be <= {lim:.3g} "
            f"(dt * rate <= {DT_LIMIT[method]}); use a smaller --dt"
            + ("" if method == "rk4" else " or --method rk4"))
