"""Cone scales: the Seide buckling pressure ``p_s`` and the oscillator frequency ``omega``.

Seide pressure (main text, after Fig. 3)::

    f_s = 4 pi sqrt(Y B) cos^2(alpha),  Y = E e,  B = E e^3 / (12 (1 - nu^2))
    p_s = f_s / (r_b^2 - r_o^2)                                   ("as written")

The paper quotes ``p_s ~ 204 Pa`` for its alpha = 20 deg cone (E = 0.267 MPa,
e = 0.3 mm, r_b = 12.7 mm). With r_o = 6.65 mm (the radius that reproduces the SI's
omega = 2.66 /s) the readings give:

=====================  ==========================================  ========
form                   denominator, bending modulus                p_s (Pa)
=====================  ==========================================  ========
``written``            r_b^2 - r_o^2, B with (1 - nu^2), nu = 0.5  759
``annulus``            pi (r_b^2 - r_o^2), B with (1 - nu^2)       242
``annulus_nu0``        pi (r_b^2 - r_o^2), B = E e^3 / 12          209
=====================  ==========================================  ========

Only the annulus readings (a force over the annular area between base and orifice)
come near 204 Pa; the literal formula is 3.7x larger. We default to ``annulus``
(the formula as written plus the pi of an area, keeping the plate bending modulus);
``annulus_nu0`` is closest to 204 Pa; all three are reported by ``fit-c``.

Oscillator frequency (SI Eq. for omega)::

    omega = (1 / (2 pi)^2) sqrt(E / rho) e^{3/2} n^2 / (r_o^2 L^{1/2})

which gives 2.66 /s for the alpha = 20 deg cone (configs/cone_alpha20.toml).
"""

from __future__ import annotations

import math

SEIDE_FORMS = ("written", "annulus", "annulus_nu0")


def seide_force(*, E_Pa: float, thickness_m: float, nu: float, alpha_deg: float,
                poisson: bool = True) -> float:
    """f_s = 4 pi sqrt(Y B) cos^2(alpha) in N (Y = E e in N/m, B in N m)."""
    Y = E_Pa * thickness_m
    B = E_Pa * thickness_m**3 / (12.0 * ((1.0 - nu * nu) if poisson else 1.0))
    return 4.0 * math.pi * math.sqrt(Y * B) * math.cos(math.radians(alpha_deg)) ** 2


def seide_pressure(*, E_Pa: float, thickness_m: float, nu: float, alpha_deg: float,
                   r_b_m: float, r_o_m: float, form: str = "annulus") -> float:
    """Seide buckling pressure p_s in Pa (see the module docstring for ``form``)."""
    if form not in SEIDE_FORMS:
        raise ValueError(f"form must be one of {SEIDE_FORMS}, got {form!r}")
    f = seide_force(E_Pa=E_Pa, thickness_m=thickness_m, nu=nu, alpha_deg=alpha_deg,
                    poisson=form != "annulus_nu0")
    area = r_b_m**2 - r_o_m**2
    if form != "written":
        area *= math.pi
    return f / area


def seide_from_cone(cone, form: str = "annulus") -> float:
    g, m = cone.geometry, cone.material
    return seide_pressure(E_Pa=m.E_Pa, thickness_m=g.thickness_mm * 1e-3, nu=m.nu,
                          alpha_deg=g.alpha_deg, r_b_m=g.r_b_mm * 1e-3,
                          r_o_m=g.r_o_mm * 1e-3, form=form)


def omega_rad_s(*, E_Pa: float, rho_kg_m3: float, thickness_m: float, mode_n: int,
                r_o_m: float, length_m: float) -> float:
    """SI Eq. for omega (1/s)."""
    return (math.sqrt(E_Pa / rho_kg_m3) * thickness_m**1.5 * mode_n**2
            / (r_o_m**2 * math.sqrt(length_m)) / (2.0 * math.pi) ** 2)


def omega_from_cone(cone) -> float:
    g = cone.geometry
    return omega_rad_s(E_Pa=cone.material.E_Pa, rho_kg_m3=cone.fluid.rho_kg_m3,
                       thickness_m=g.thickness_mm * 1e-3, mode_n=g.mode_n,
                       r_o_m=g.r_o_mm * 1e-3, length_m=g.length_mm * 1e-3)
