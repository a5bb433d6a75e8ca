"""Dimensional bridge: a cone file -> the oscillator's dimensionless parameters.

- ``omega = (2 pi)^-2 sqrt(E/rho) e^(3/2) n^2 / (r_o^2 L^(1/2))`` (SI, Eq. for omega).
  With E = 0.267 MPa, rho = 1000 kg/m^3, e = 0.3 mm, n = 3, L = 27 mm the SI's
  ``omega ~ 2.66 /s`` needs ``r_o = 6.65 mm`` (6.654 mm exactly; 6.65 mm gives 2.663 /s).
- ``abar = alpha L / r_o`` (alpha in radians): 10 deg, 27 mm, 6.65 mm give 0.709 (the
  SI uses 0.67, which would need alpha = 9.45 deg or r_o = 7.03 mm).
- ``U = u / (omega L)``.
- Seide buckling pressure ``p_s``: :mod:`valvectl.fit.seide` (the one implementation;
  its names are importable from here too). ``from_cone(cone, seide_form=...)``.

All functions take SI units unless the name says otherwise; pure (no I/O).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from valvectl.fit.seide import (  # noqa: F401  (re-exported)
    SEIDE_FORMS,
    canonical_seide_form,
    form_nu,
    seide_force,
    seide_pressure,
    seide_readings,
)

#: deprecated: the forms the old ``--seide-area`` option accepted (use SEIDE_FORMS)
SEIDE_AREAS = SEIDE_FORMS[:2]


def omega(E_Pa: float, rho_kg_m3: float, e_m: float, n: int, r_o_m: float, L_m: float) -> float:
    """Characteristic frequency (1/s) of mode ``n`` (SI formula)."""
    return (
        math.sqrt(E_Pa / rho_kg_m3)
        * e_m**1.5
        * n
        * n
        / ((2 * math.pi) ** 2 * r_o_m**2 * math.sqrt(L_m))
    )


def omega_from_cone(cone) -> float:
    """:func:`omega` of a :class:`valvectl.config.Cone` (1/s)."""
    g = cone.geometry
    return omega(
        cone.material.E_Pa,
        cone.fluid.rho_kg_m3,
        g.thickness_mm * 1e-3,
        g.mode_n,
        g.r_o_mm * 1e-3,
        g.length_mm * 1e-3,
    )


def r_o_for_omega(
    omega_s: float, E_Pa: float, rho_kg_m3: float, e_m: float, n: int, L_m: float
) -> float:
    """Inverse of :func:`omega` for ``r_o`` (m)."""
    return math.sqrt(omega(E_Pa, rho_kg_m3, e_m, n, 1.0, L_m) / omega_s)


def abar(alpha_rad: float, L_m: float, r_o_m: float) -> float:
    """``alpha L / r_o`` (alpha in radians)."""
    return alpha_rad * L_m / r_o_m


@dataclass(frozen=True)
class ConeParams:
    """Dimensionless parameters and scales of a cone (units in the names)."""

    omega_per_s: float
    abar: float
    velocity_scale_mm_s: float  # omega L: U = u / (omega L)
    time_scale_s: float  # 1/omega: t = tau / omega
    p_s_Pa: float
    p_s_form: str  # the Seide form of p_s_Pa and f_s_N
    f_s_N: float
    alpha_rad: float

    def to_dict(self) -> dict:
        # p_s_area: the field's name before the Seide option was one (--seide-form)
        return {**asdict(self), "p_s_area": self.p_s_form}


def from_cone(cone, *, seide_form: str = "as_written", seide_area: str | None = None) -> ConeParams:
    """Parameters of a :class:`valvectl.config.Cone`; ``seide_area`` is the deprecated
    name of ``seide_form``."""
    form = canonical_seide_form(seide_area if seide_area is not None else seide_form)
    g, m, f = cone.geometry, cone.material, cone.fluid
    e = g.thickness_mm * 1e-3
    r_o = g.r_o_mm * 1e-3
    r_b = g.r_b_mm * 1e-3
    L = g.length_mm * 1e-3
    al = math.radians(g.alpha_deg)
    w = omega(m.E_Pa, f.rho_kg_m3, e, g.mode_n, r_o, L)
    return ConeParams(
        omega_per_s=w,
        abar=abar(al, L, r_o),
        velocity_scale_mm_s=w * L * 1e3,
        time_scale_s=1.0 / w,
        p_s_Pa=seide_pressure(m.E_Pa, m.nu, e, al, r_b, r_o, form=form),
        p_s_form=form,
        f_s_N=seide_force(m.E_Pa, form_nu(form, m.nu), e, al),
        alpha_rad=al,
    )


def u0_from_velocity(u_mm_s, cp: ConeParams):
    """Dimensionless ``U0 = u / (omega L)`` from velocities in mm/s."""
    return u_mm_s / cp.velocity_scale_mm_s
