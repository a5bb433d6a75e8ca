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
``as_written``         r_b^2 - r_o^2, B with (1 - nu^2), nu = 0.5  759
``annulus``            pi (r_b^2 - r_o^2), B with (1 - nu^2)       242
``annulus_nu0``        pi (r_b^2 - r_o^2), B = E e^3 / 12          209
=====================  ==========================================  ========

Only the annulus readings (a force over the annular area between base and orifice)
come near 204 Pa; the literal formula is 3.7x larger. The default is ``as_written``
(the issue asks for p_s "as the paper writes it", and :mod:`valvectl.sim.params`, the
one implementation of the formula, defaults to it too); ``annulus_nu0`` is the closest
to 204 Pa; ``fit-c`` reports all three. ``written`` is accepted for ``as_written``.

Oscillator frequency (SI Eq. for omega)::

    omega = (1 / (2 pi)^2) sqrt(E / rho) e^{3/2} n^2 / (r_o^2 L^{1/2})

which gives 2.66 /s for the alpha = 20 deg cone (configs/cone_alpha20.toml).
"""

from __future__ import annotations

import math

from valvectl.sim import params as _params

SEIDE_FORMS = ("as_written", "annulus", "annulus_nu0")
_ALIASES = {"written": "as_written"}


def seide_force(*, E_Pa: float, thickness_m: float, nu: float, alpha_deg: float,
                poisson: bool = True) -> float:
    """f_s = 4 pi sqrt(Y B) cos^2(alpha) in N (Y = E e, B = E e^3 / (12 (1 - nu^2)));
    ``poisson=False`` drops the (1 - nu^2) factor."""
    return _params.seide_force(E_Pa, nu if poisson else 0.0, thickness_m,
                               math.radians(alpha_deg))


def seide_pressure(*, E_Pa: float, thickness_m: float, nu: float, alpha_deg: float,
                   r_b_m: float, r_o_m: float, form: str = "as_written") -> float:
    """Seide buckling pressure p_s in Pa (see the module docstring for ``form``).

    ``as_written`` and ``annulus`` are :func:`valvectl.sim.params.seide_pressure`;
    ``annulus_nu0`` is the annulus reading with nu = 0 in B.
    """
    form = _ALIASES.get(form, form)
    if form not in SEIDE_FORMS:
        raise ValueError(f"form must be one of {SEIDE_FORMS}, got {form!r}")
    area = "as_written" if form == "as_written" else "annulus"
    return _params.seide_pressure(E_Pa, 0.0 if form == "annulus_nu0" else nu, thickness_m,
                                  math.radians(alpha_deg), r_b_m, r_o_m, area=area)


def seide_from_cone(cone, form: str = "as_written") -> float:
    g, m = cone.geometry, cone.material
    return seide_pressure(E_Pa=m.E_Pa, thickness_m=g.thickness_mm * 1e-3, nu=m.nu,
                          alpha_deg=g.alpha_deg, r_b_m=g.r_b_mm * 1e-3,
                          r_o_m=g.r_o_mm * 1e-3, form=form)


def omega_rad_s(*, E_Pa: float, rho_kg_m3: float, thickness_m: float, mode_n: int,
                r_o_m: float, length_m: float) -> float:
    """SI Eq. for omega (1/s): :func:`valvectl.sim.params.omega`."""
    return _params.omega(E_Pa, rho_kg_m3, thickness_m, mode_n, r_o_m, length_m)


def omega_from_cone(cone) -> float:
    g = cone.geometry
    return omega_rad_s(E_Pa=cone.material.E_Pa, rho_kg_m3=cone.fluid.rho_kg_m3,
                       thickness_m=g.thickness_mm * 1e-3, mode_n=g.mode_n,
                       r_o_m=g.r_o_mm * 1e-3, length_m=g.length_mm * 1e-3)
