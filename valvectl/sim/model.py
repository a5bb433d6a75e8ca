"""The paper's oscillator (main text, Eq. 3) and its noise-free structure.

Model (dimensionless: ``x = h/r_o``, ``tau = omega t``, ``U = u/(omega L)``)::

    x'' + (2 zeta - U) x' - x**2/lambda + (1 - U**2) x - U**2 abar = 0,   U = U0 + Xi(tau)

as a first-order system ``x' = y``, ``y' = (U - 2 zeta) y + x**2/lambda - (1 - U**2) x
+ U**2 abar``, started from rest ``x = y = 0``.

The SI writes the first-order form (its Eq. S7) with ``(U - 2 zeta)`` *without* the factor
``y``; that is a typo (it is dimensionally a different model: a constant force instead of
a damping term). We implement the main text's equation.

Everything here is plain NumPy/closed form (no numba import), used by the application
layer, the threshold search, the calibration, the phase portraits and the tests; the
compiled kernels inline :func:`accel`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: smallest non-zero parameter accepted (float64 keeps 1/x, x/lambda finite above it)
PARAM_MIN = 1e-150


@dataclass(frozen=True)
class Params:
    """Oscillator parameters (all dimensionless).

    Attributes
    ----------
    abar : float
        ``alpha L / r_o`` (alpha in radians): the geometric forcing. Paper: 0.67.
    zeta : float
        Damping ratio. Paper: 0.28.
    lam : float
        ``lambda = ell / r_o``, the scale of the quadratic (softening) nonlinearity.
        Paper: 0.311.
    """

    abar: float = 0.67
    zeta: float = 0.28
    lam: float = 0.311

    def __post_init__(self) -> None:
        for k in ("abar", "zeta", "lam"):
            v = getattr(self, k)
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise ValueError(f"{k} must be a finite number (got {v!r})")
        if self.lam <= 0:
            raise ValueError(f"lambda must be > 0 (got {self.lam})")
        if self.abar < 0:
            raise ValueError(f"abar must be >= 0 (got {self.abar})")
        if self.zeta < 0:
            raise ValueError(f"zeta must be >= 0 (got {self.zeta})")
        for k in ("abar", "zeta", "lam"):  # 1/lam, abar/lam, ... overflow on subnormals
            v = getattr(self, k)
            if 0 < abs(v) < PARAM_MIN:
                raise ValueError(
                    f"{'lambda' if k == 'lam' else k} = {v!r} is below "
                    f"{PARAM_MIN:g} (subnormal or nearly: 1/lambda, "
                    "abar/lambda overflow float64); expected "
                    f"{'' if k == 'lam' else '0 or '}>= {PARAM_MIN:g}"
                )


def accel(x, y, u, two_zeta, inv_lam, abar):
    """``y' = (U - 2 zeta) y + x^2/lambda - (1 - U^2) x + U^2 abar``: the model's
    right-hand side (``x' = y``), the one implementation of it.

    Plain arithmetic on floats or NumPy arrays (broadcasting); the compiled kernels inline
    it (``njit(inline="always")`` in :mod:`valvectl.sim.kernel`). Takes ``2 zeta`` and
    ``1/lambda`` precomputed (as the kernels do once per trajectory), so every caller does
    the same floating-point operations in the same order.
    """
    return (u - two_zeta) * y + x * x * inv_lam - (1.0 - u * u) * x + u * u * abar


def potential(x, u, params: Params):
    """``V(x) = -(x^3/(3 lambda) - (1 - U^2) x^2/2 + U^2 abar x)`` at constant ``U``:
    ``x'' = -V'(x) + (U - 2 zeta) x'``; its barrier (local maximum) is at the saddle
    ``x_+``. Floats or NumPy arrays."""
    p = params
    return -(x**3 / (3.0 * p.lam) - (1.0 - u * u) * x * x / 2.0 + u * u * p.abar * x)


def discriminant(u0, params: Params):
    """``(1 - U0^2)^2 - 4 U0^2 abar / lambda``: equilibria exist where it is >= 0."""
    u0 = np.asarray(u0, dtype=float)
    return (1.0 - u0 * u0) ** 2 - 4.0 * u0 * u0 * params.abar / params.lam


def equilibria(u0, params: Params):
    """Noise-free equilibria ``x_-`` (stable node/focus) and ``x_+`` (saddle).

    ``x_pm = (lambda/2) [1 - U0^2 pm sqrt((1 - U0^2)^2 - 4 U0^2 abar/lambda)]``.

    Parameters
    ----------
    u0 : array_like, shape (n,)
        Mean flow.

    Returns
    -------
    x_minus, x_plus : ndarray, shape (n,)
        NaN where there are no real equilibria (``U0`` past the saddle-node), so callers
        can mask; use :func:`has_equilibria` to test.
    """
    u0 = np.asarray(u0, dtype=float)
    d = discriminant(u0, params)
    ok = d >= 0
    s = np.sqrt(np.where(ok, d, 0.0))
    b = 1.0 - u0 * u0
    xm = np.where(ok, 0.5 * params.lam * (b - s), np.nan)
    xp = np.where(ok, 0.5 * params.lam * (b + s), np.nan)
    return xm, xp


def has_equilibria(u0, params: Params):
    return discriminant(u0, params) >= 0


def saddle_node_u0(params: Params) -> float:
    """Smallest ``U0 > 0`` where ``x_+`` and ``x_-`` meet (closed form).

    The discriminant vanishes where ``1 - U^2 = 2 U sqrt(abar/lambda)`` (the root with
    ``U < 1``), i.e. ``U^2 + 2 c U - 1 = 0`` with ``c = sqrt(abar/lambda)``:
    ``U0_sn = sqrt(c^2 + 1) - c``. For (0.67, 0.311): 0.30832. For large ``c`` that
    difference cancels (``--abar 1e16`` gave 0): there the equal
    ``1 / (sqrt(c^2 + 1) + c)`` is used (``c > 8``: the paper's c = 1.47 keeps the
    printed form, bit for bit).
    """
    c = math.sqrt(params.abar / params.lam)
    if c > 8.0:
        return 1.0 / (math.hypot(c, 1.0) + c)
    return math.sqrt(c * c + 1.0) - c


def jacobian(x, u, params: Params):
    """Jacobian of ``(x', y')`` at ``(x, y)`` for constant ``U`` (does not depend on y).

    Returns
    -------
    ndarray, shape (..., 2, 2)
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float) + 0.0 * x
    j = np.zeros(x.shape + (2, 2))
    j[..., 0, 1] = 1.0
    j[..., 1, 0] = 2.0 * x / params.lam - (1.0 - u * u)
    j[..., 1, 1] = u - 2.0 * params.zeta
    return j


def classify(x, u, params: Params) -> str:
    """Classify the equilibrium at ``x`` (for the phase portraits).

    Returns one of ``"saddle"``, ``"stable node"``, ``"stable focus"``, ``"unstable node"``,
    ``"unstable focus"``, ``"center"``.
    """
    j = jacobian(float(x), float(u), params)
    tr = j[0, 0] + j[1, 1]
    det = j[0, 0] * j[1, 1] - j[0, 1] * j[1, 0]
    if det < 0:
        return "saddle"
    disc = tr * tr - 4 * det
    if tr == 0:
        return "center"
    kind = "node" if disc >= 0 else "focus"
    return ("stable " if tr < 0 else "unstable ") + kind


def saddle_ratio(u0: float, params: Params) -> float:
    """``x_- / x_+`` (<= 1) at ``u0``; the SI writes ``R = x_+/x_-`` (the inverse)."""
    xm, xp = equilibria(np.array([u0]), params)
    return float(xm[0] / xp[0])
