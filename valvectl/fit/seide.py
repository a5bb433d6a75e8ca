"""The Seide buckling pressure ``p_s`` of a cone: the one implementation of the formula
(``fit-c``, ``params`` and :func:`valvectl.sim.params.from_cone` call it).

Main text, after Fig. 3::

    f_s = 4 pi sqrt(Y B) cos^2(alpha),  Y = E e,  B = E e^3 / (12 (1 - nu^2))
    p_s = f_s / A

The paper quotes ``p_s ~ 204 Pa`` for its alpha = 20 deg cone (E = 0.267 MPa,
e = 0.3 mm, r_b = 12.7 mm, nu = 0.5). With r_o = 6.65 mm (the radius that reproduces the
SI's omega = 2.66 /s) the readings, the *form* (option ``--seide-form`` of ``fit-c`` and
``params``), give:

=====================  ==========================================  ========
form                   A, bending modulus                          p_s (Pa)
=====================  ==========================================  ========
``as_written``         r_b^2 - r_o^2, B with (1 - nu^2)            759
``annulus``            pi (r_b^2 - r_o^2), B with (1 - nu^2)       242
``annulus_nu0``        pi (r_b^2 - r_o^2), B = E e^3 / 12          209
=====================  ==========================================  ========

Only the annulus readings (a force over the annular area between base and orifice)
come near 204 Pa; the literal formula is 3.7x larger. The default is ``as_written``
(the formula as the paper prints it); ``annulus_nu0`` is the closest to 204 Pa; ``fit-c``
reports all three. ``written`` is accepted for ``as_written``. SI units, alpha in
radians (the cone file's degrees are converted by :func:`seide_from_cone`); pure.
"""

from __future__ import annotations

import enum
import math

#: the readings of the Seide formula (see the module docstring)
SEIDE_FORMS = ("as_written", "annulus", "annulus_nu0")
#: other accepted names of a form
SEIDE_ALIASES = {"written": "as_written"}


class SeideForm(enum.StrEnum):
    """A Seide form as a command-line choice (``written`` is accepted for
    ``as_written``)."""

    as_written = "as_written"
    annulus = "annulus"
    annulus_nu0 = "annulus_nu0"
    written = "written"


def canonical_seide_form(form: str) -> str:
    """The canonical name of a Seide form, a plain ``str`` (``ValueError`` for an unknown
    one)."""
    name = SEIDE_ALIASES.get(str(form), str(form))
    if name not in SEIDE_FORMS:
        raise ValueError(f"Seide form must be one of {', '.join(SEIDE_FORMS)} (got {form!r})")
    return name


def seide_force(E_Pa: float, nu: float, e_m: float, alpha_rad: float) -> float:
    """``f_s = 4 pi sqrt(Y B) cos^2 alpha`` (N), ``Y = E e``, ``B = E e^3/(12(1-nu^2))``."""
    Y = E_Pa * e_m
    B = E_Pa * e_m**3 / (12.0 * (1.0 - nu * nu))
    return 4.0 * math.pi * math.sqrt(Y * B) * math.cos(alpha_rad) ** 2


def form_nu(form: str, nu: float) -> float:
    """The Poisson ratio a form puts in B (0 for ``annulus_nu0``)."""
    return 0.0 if canonical_seide_form(form) == "annulus_nu0" else nu


def seide_pressure(
    E_Pa: float,
    nu: float,
    e_m: float,
    alpha_rad: float,
    r_b_m: float,
    r_o_m: float,
    *,
    form: str = "as_written",
) -> float:
    """Seide buckling pressure ``p_s`` (Pa) in one of :data:`SEIDE_FORMS`:
    ``as_written`` ``f_s / (r_b^2 - r_o^2)``, ``annulus`` ``f_s / (pi (r_b^2 - r_o^2))``,
    ``annulus_nu0`` the annulus with nu = 0 in B."""
    form = canonical_seide_form(form)
    a = r_b_m**2 - r_o_m**2
    if form != "as_written":
        a *= math.pi
    return seide_force(E_Pa, form_nu(form, nu), e_m, alpha_rad) / a


def seide_from_cone(cone, form: str = "as_written") -> float:
    """:func:`seide_pressure` of a :class:`valvectl.config.Cone` (Pa)."""
    g, m = cone.geometry, cone.material
    return seide_pressure(
        m.E_Pa,
        m.nu,
        g.thickness_mm * 1e-3,
        math.radians(g.alpha_deg),
        g.r_b_mm * 1e-3,
        g.r_o_mm * 1e-3,
        form=form,
    )


def seide_readings(
    E_Pa: float, nu: float, e_m: float, r_b_m: float, r_o_m: float, alphas_deg=(10.0, 20.0)
) -> list[dict]:
    """``p_s`` for each form x alpha, to document the ambiguity (``area``: the key's
    name before ``form``, kept for old readers)."""
    return [
        {
            "alpha_deg": a,
            "form": f,
            "area": f,
            "p_s_Pa": seide_pressure(E_Pa, nu, e_m, math.radians(a), r_b_m, r_o_m, form=f),
        }
        for a in alphas_deg
        for f in SEIDE_FORMS
    ]
