"""Dimensional bridge: a cone file -> the oscillator's dimensionless parameters.

- ``omega = (2 pi)^-2 sqrt(E/rho) e^(3/2) n^2 / (r_o^2 L^(1/2))`` (SI, Eq. for omega).
  With E = 0.267 MPa, rho = 1000 kg/m^3, e = 0.3 mm, n = 3, L = 27 mm the SI's
  ``omega ~ 2.66 /s`` needs ``r_o = 6.65 mm`` (6.654 mm exactly; 6.65 mm gives 2.663 /s).
- ``abar = alpha L / r_o`` (alpha in radians): 10 deg, 27 mm, 6.65 mm give 0.709 (the
  SI uses 0.67, which would need alpha = 9.45 deg or r_o = 7.03 mm).
- ``U = u / (omega L)``.
- Seide buckling pressure ``p_s = f_s / A`` with ``f_s = 4 pi sqrt(Y B) cos^2 alpha``,
  ``Y = E e`` (stretching), ``B = E e^3 / (12 (1 - nu^2))`` (bending). The main text writes
  ``A = r_b^2 - r_o^2`` ("as_written"); the physical annulus is ``pi (r_b^2 - r_o^2)``
  ("annulus"). Neither reading reproduces the quoted ~204 Pa with the paper's cone
  (table in docs/model.md): the choice is an option, default "as_written".

All functions take SI units unless the name says otherwise; pure (no I/O).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

SEIDE_AREAS = ("as_written", "annulus")


def omega(E_Pa: float, rho_kg_m3: float, e_m: float, n: int, r_o_m: float,
          L_m: float) -> float:
    """Characteristic frequency (1/s) of mode ``n`` (SI formula)."""
    return (math.sqrt(E_Pa / rho_kg_m3) * e_m ** 1.5 * n * n
            / ((2 * math.pi) ** 2 * r_o_m ** 2 * math.sqrt(L_m)))


def r_o_for_omega(omega_s: float, E_Pa: float, rho_kg_m3: float, e_m: float, n: int,
                  L_m: float) -> float:
    """Inverse of :func:`omega` for ``r_o`` (m)."""
    return math.sqrt(omega(E_Pa, rho_kg_m3, e_m, n, 1.0, L_m) / omega_s)


def abar(alpha_rad: float, L_m: float, r_o_m: float) -> float:
    """``alpha L / r_o`` (alpha in radians)."""
    return alpha_rad * L_m / r_o_m


def seide_force(E_Pa: float, nu: float, e_m: float, alpha_rad: float) -> float:
    """``f_s = 4 pi sqrt(Y B) cos^2 alpha`` (N), ``Y = E e``, ``B = E e^3/(12(1-nu^2))``."""
    Y = E_Pa * e_m
    B = E_Pa * e_m ** 3 / (12.0 * (1.0 - nu * nu))
    return 4.0 * math.pi * math.sqrt(Y * B) * math.cos(alpha_rad) ** 2


def seide_pressure(E_Pa: float, nu: float, e_m: float, alpha_rad: float, r_b_m: float,
                   r_o_m: float, *, area: str = "as_written") -> float:
    """Seide buckling pressure ``p_s`` (Pa).

    Parameters
    ----------
    area : {"as_written", "annulus"}
        ``r_b^2 - r_o^2`` as printed in the paper, or ``pi (r_b^2 - r_o^2)``.
    """
    if area not in SEIDE_AREAS:
        raise ValueError(f"area must be one of {', '.join(SEIDE_AREAS)} (got {area!r})")
    a = r_b_m ** 2 - r_o_m ** 2
    if area == "annulus":
        a *= math.pi
    return seide_force(E_Pa, nu, e_m, alpha_rad) / a


@dataclass(frozen=True)
class ConeParams:
    """Dimensionless parameters and scales of a cone (units in the names)."""

    omega_per_s: float
    abar: float
    velocity_scale_mm_s: float  # omega L: U = u / (omega L)
    time_scale_s: float         # 1/omega: t = tau / omega
    p_s_Pa: float
    p_s_area: str
    f_s_N: float
    alpha_rad: float

    def to_dict(self) -> dict:
        return asdict(self)


def from_cone(cone, *, seide_area: str = "as_written") -> ConeParams:
    """Parameters of a :class:`valvectl.config.Cone`."""
    g, m, f = cone.geometry, cone.material, cone.fluid
    e = g.thickness_mm * 1e-3
    r_o = g.r_o_mm * 1e-3
    r_b = g.r_b_mm * 1e-3
    L = g.length_mm * 1e-3
    al = math.radians(g.alpha_deg)
    w = omega(m.E_Pa, f.rho_kg_m3, e, g.mode_n, r_o, L)
    return ConeParams(
        omega_per_s=w, abar=abar(al, L, r_o), velocity_scale_mm_s=w * L * 1e3,
        time_scale_s=1.0 / w,
        p_s_Pa=seide_pressure(m.E_Pa, m.nu, e, al, r_b, r_o, area=seide_area),
        p_s_area=seide_area, f_s_N=seide_force(m.E_Pa, m.nu, e, al), alpha_rad=al)


def u0_from_velocity(u_mm_s, cp: ConeParams):
    """Dimensionless ``U0 = u / (omega L)`` from velocities in mm/s."""
    return u_mm_s / cp.velocity_scale_mm_s


def seide_readings(E_Pa: float, nu: float, e_m: float, r_b_m: float, r_o_m: float,
                   alphas_deg=(10.0, 20.0)) -> list[dict]:
    """``p_s`` for each reading (area x alpha), to document the ambiguity."""
    out = []
    for a in alphas_deg:
        for area in SEIDE_AREAS:
            out.append({"alpha_deg": a, "area": area,
                        "p_s_Pa": seide_pressure(E_Pa, nu, e_m, math.radians(a), r_b_m,
                                                 r_o_m, area=area)})
    return out
