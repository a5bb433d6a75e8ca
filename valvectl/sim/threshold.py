"""Deterministic thresholds: ``U0_star`` (diverges from rest), ``U0_saddle_node``, and
the SI's calibration of ``lambda`` and ``zeta``.

Criterion for "diverges from rest" (rigorous, not a time-out): for constant ``U < 2 zeta``
the energy ``E = y^2/2 + V(x)``, ``V(x) = -(x^3/(3 lambda) - (1 - U^2) x^2/2 + U^2 abar x)``,
decreases along trajectories (``dE/dtau = (U - 2 zeta) y^2 <= 0``). ``V`` has its barrier
(local maximum) at the saddle ``x_+``. Once ``E < V(x_+)``, a trajectory left of the
saddle is trapped in the well of ``x_-`` forever and one right of it runs off to
``+inf``. So we integrate from rest (DOP853 at rtol 1e-12, :func:`valvectl.sim.ode.dop853`:
the method of ``scipy.integrate.solve_ivp(method="DOP853")`` in plain Python, without
SciPy's ~0.4 s import)
until ``E`` crosses ``V(x_+)`` (decide by the side) or ``x`` reaches ``x_div``. Near
``U0_star`` the run lingers by the saddle only ``~ log(1/|U0 - U0_star|)/mu_+``, so no
arbitrary time-out decides the answer. ``U0_star`` is then found by bisection on
``[0, U0_saddle_node]`` (beyond the saddle-node there is no well: every run diverges).

Strong damping (``(2 zeta - U)^2/4 >= (x_+ - x)/lambda``: an overdamped well) would make
that energy test slow: the run creeps monotonically towards ``x_-`` and ``E`` nears
``V(x_+)`` only as ``x_+ - x_- -> 0`` (minutes of integration per run near the
saddle-node at ``zeta >= 1``). A second rigorous test decides it at once: with
``c = 2 zeta - U`` and ``m = c/2``, the triangle ``{x0 <= x <= x_-, 0 <= y <= m (x_- - x)}``
is positively invariant when ``(x_+ - x0)/lambda <= c^2/4`` (on its slanted side
``y' + m x' = (x_- - x)[(x_+ - x)/lambda - (c - m) m] <= 0``, on ``y = 0`` the force
pushes up, on ``x = x0`` the flow moves right), and it lies left of the saddle: a run
that enters it converges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from valvectl.numerics import bisect
from valvectl.sim.model import Params, accel, equilibria, potential, saddle_node_u0
from valvectl.sim.ode import Event, dop853


class UndecidedError(RuntimeError):
    """The run from rest was neither decided to diverge nor to converge by ``t_limit``
    (a degenerate case: the run ends on the saddle itself)."""


def diverges_from_rest(
    u0: float, params: Params, *, x_div: float = 1.0, rtol: float = 1e-12, t_limit: float = 1e5
) -> bool:
    """Does the noise-free trajectory from ``x = y = 0`` at flow ``u0`` diverge?"""
    p = params
    if u0 >= 2.0 * p.zeta:
        raise ValueError(f"U0 = {u0} >= 2 zeta: no damping, the energy criterion fails")
    xm, xp = equilibria(np.array([u0]), p)
    if not np.isfinite(xp[0]):
        return True  # past the saddle-node: no well
    xs = float(xp[0])
    barrier = potential(xs, u0, p)
    if barrier > 0.0:
        return False  # starts (E = 0) below the barrier, left of the saddle: trapped
    two_zeta, a, lam = 2.0 * p.zeta, p.abar, p.lam
    xw = float(xm[0])
    c = two_zeta - u0
    m = 0.5 * c
    reach = lam * c * c / 4.0  # trapped needs x_+ - x <= reach (the overdamped triangle)

    def trapped(x: float, y: float) -> float:
        """>= 0 inside the invariant triangle left of x_- (see the module doc); never
        when x_div <= x_- (a run creeping to x_- would reach x_div: 'diverges')."""
        if not xw < x_div:
            return -1.0
        return min(y, m * (xw - x) - y, xw - x, reach - (xs - x))

    if trapped(0.0, 0.0) >= 0.0:
        return False  # strongly damped: the run from rest creeps into the well of x_-

    inv_lam = 1.0 / lam

    def f(t, s):
        x, y = s
        return (y, accel(x, y, u0, two_zeta, inv_lam, a))

    def hit(t, s):
        return s[0] - x_div

    def below(t, s):
        return 0.5 * s[1] ** 2 + potential(s[0], u0, p) - barrier

    def inside(t, s):
        return trapped(s[0], s[1])

    try:
        res = dop853(
            f,
            0.0,
            (0.0, 0.0),
            t_limit,
            rtol=rtol,
            atol=1e-14,
            events=(Event(hit, +1), Event(below, -1), Event(inside, +1)),
        )
    except RuntimeError as exc:  # the step fell below float spacing
        raise UndecidedError(f"undecided at U0 = {u0}: {exc}") from None
    if res.event == 0:
        return True
    if res.event == 1:
        return bool(res.y[0] > xs)
    if res.event == 2:
        return False
    raise UndecidedError(
        f"undecided at U0 = {u0} after tau = {t_limit:g} (the run "
        "from rest neither diverged nor fell below the saddle's energy)"
    )


def u0_saddle_node(params: Params) -> float:
    """Closed form, see :func:`valvectl.sim.model.saddle_node_u0`."""
    return saddle_node_u0(params)


def u0_star(params: Params, *, tol: float = 1e-9, x_div: float = 1.0) -> float:
    """Smallest ``U0`` whose noise-free trajectory from rest diverges (bisection).

    Returns the midpoint of the final bracket (width < ``tol``, or the float
    resolution of ``U0`` if ``tol`` is below it).
    """
    if not x_div > params.lam:
        # the energy/barrier criteria decide on which side of the saddle x+ the run ends;
        # x+ <= lambda for every U0 below the saddle-node, so x_div > lambda keeps
        # "reaches x_div" and "escapes the well" the same event
        raise ValueError(
            f"x_div = {x_div:g} must be above the saddle for the threshold (x_div > lambda "
            f"= {params.lam:g}, the largest x+): a lower x_div is crossed inside the well"
        )
    lo, hi = 0.0, u0_saddle_node(params)
    if hi >= 2.0 * params.zeta:
        hi = 2.0 * params.zeta * (1.0 - 1e-12)
        if not diverges_from_rest(hi, params, x_div=x_div):
            raise ValueError(
                f"no U0_star below 2 zeta = {2 * params.zeta:g} (the energy criterion "
                "needs positive damping 2 zeta - U0)"
            )
    if diverges_from_rest(lo, params, x_div=x_div):
        return 0.0
    lo, hi = bisect(lambda u: diverges_from_rest(u, params, x_div=x_div), lo, hi, tol=tol)
    return 0.5 * (lo + hi)


# ------------------------------------------------------------------ calibration (SI)
def lambda_from_ratio(ratio: float, u0_star_value: float, abar: float) -> float:
    """``lambda`` such that the equilibria at ``U0_star`` have the given ratio.

    The SI defines ``R = x_+/x_-`` (>= 1 by construction) yet quotes ``R = 0.18``; the two
    readings ``x_-/x_+ = r`` and ``x_+/x_- = 1/r`` give the same ``lambda``, so the ratio
    is used as ``rho = min(R, 1/R)``. With ``s = (1 - rho)/(1 + rho)`` the closed form is
    ``lambda = 4 U^2 abar / ((1 - U^2)^2 (1 - s^2)) = U^2 abar (1 + rho)^2 / ((1 - U^2)^2 rho)``.
    """
    if not ratio > 0:
        raise ValueError(f"ratio must be > 0 (got {ratio})")
    rho = min(ratio, 1.0 / ratio)
    u2 = u0_star_value**2
    return u2 * abar * (1.0 + rho) ** 2 / ((1.0 - u2) ** 2 * rho)


def zeta_from_u0_star(u0_star_value: float, abar: float, lam: float, *, tol: float = 1e-9) -> float:
    """``zeta`` such that ``U0_star(abar, zeta, lambda)`` equals the measured value.

    Equivalent to the SI's "adjust zeta to put the initial condition onto the
    separatrix at U0 = U0_star": bisection on ``zeta`` of "diverges from rest at
    ``U0_star``" (more damping -> converges), on ``(U0_star/2, 5]``.
    """
    usn = saddle_node_u0(Params(abar=abar, zeta=1.0, lam=lam))
    if not 0 < u0_star_value < usn:
        raise ValueError(
            f"U0_star = {u0_star_value} must lie in (0, U0_saddle_node = {usn:.6f}) for "
            f"lambda = {lam}"
        )
    lo, hi = 0.5 * u0_star_value * (1.0 + 1e-9), 5.0

    def div(z):
        return diverges_from_rest(u0_star_value, Params(abar=abar, zeta=z, lam=lam))

    if not div(lo):
        raise ValueError(
            f"no zeta gives U0_star = {u0_star_value} with lambda = {lam:.6g}, abar = "
            f"{abar:g}: even with vanishing net damping (zeta -> U0/2) the run from rest "
            "stays in the well of x_- (its energy never reaches the saddle's barrier)"
        )
    if div(hi):
        raise ValueError(f"U0_star = {u0_star_value}: the run diverges even at zeta = 5")
    lo, hi = bisect(lambda z: not div(z), lo, hi, tol=tol)
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class Calibration:
    ratio: float
    u0_star: float
    abar: float
    lam: float
    zeta: float
    x_minus: float
    x_plus: float


def calibrate(
    ratio: float, u0_star_value: float, abar: float, *, lam: float | None = None
) -> Calibration:
    """The SI's procedure: ``lambda`` from the saddle-node ratio at ``U0_star``, then
    ``zeta`` from ``U0_star``. Pass ``lam`` to skip the first step (e.g. the SI's 0.311).
    """
    lam_v = lambda_from_ratio(ratio, u0_star_value, abar) if lam is None else float(lam)
    zeta = zeta_from_u0_star(u0_star_value, abar, lam_v)
    xm, xp = equilibria(np.array([u0_star_value]), Params(abar=abar, zeta=zeta, lam=lam_v))
    return Calibration(ratio, u0_star_value, abar, lam_v, zeta, float(xm[0]), float(xp[0]))
