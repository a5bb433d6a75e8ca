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


def spectral_bound(params: Params, u_max: float, x_div: float) -> float:
    """Upper bound of the Jacobian's spectral radius over ``0<=x<=x_div``, ``|U|<=u_max``."""
    rho = 0.0
    for u in (0.0, u_max, -u_max, min(max(2 * params.zeta, -u_max), u_max)):
        g = u - 2.0 * params.zeta
        for x in (0.0, x_div):
            k = abs(2.0 * x / params.lam - (1.0 - u * u))
            rho = max(rho, abs(g) / 2.0 + math.sqrt(g * g / 4.0 + k))
    return rho


def max_dt(method: str, params: Params, u_max: float, x_div: float) -> float:
    """Largest accepted step for ``method``."""
    return DT_LIMIT[method] / spectral_bound(params, u_max, x_div)


def check_dt(method: str, dt: float, params: Params, u_max: float, x_div: float) -> None:
    """Raise ``ValueError`` with an explanation if ``dt`` is too large for ``method``."""
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number (got {dt})")
    lim = max_dt(method, params, u_max, x_div)
    if dt > lim:
        raise ValueError(
            f"dt = {dt:g} is too large for method {method!r} here: with |U| up to "
            f"{u_max:.3g} and x_div = {x_div:g} the fastest rate is "
            f"{spectral_bound(params, u_max, x_div):.3g} /tau, so dt must be <= {lim:.3g} "
            f"(dt * rate <= {DT_LIMIT[method]}); use a smaller --dt"
            + ("" if method == "rk4" else " or --method rk4"))
