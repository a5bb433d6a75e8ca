"""``simulate --dt auto``: the largest step whose predicted weak error of the waiting-time
distribution stays below ``--tol`` and that the step check accepts.

Candidates: ``dt = DEFAULT_DT * 2^k`` (k = -6 .. 5, i.e. 0.00078 .. 1.6 at the default
0.05). The largest candidate is taken that

1. passes :func:`valvectl.sim.stepcheck.check_dt` for the parameters at hand (stability
   over the region the runs explore, the OU sampling limit ``dt <= tau_c/2``, the
   growth-rate accuracy in the well at every ``U0``), and
2. has a predicted weak error :func:`weak_error` ``<= tol``: the Kolmogorov-Smirnov
   distance between the waiting-time distribution at ``dt`` and at ``dt -> 0``.

The error model adds the two discretisation errors that move waiting times:

- the spurious growth/decay of the oscillation in the well
  (:func:`valvectl.sim.stepcheck.accuracy_error`, worst over the flows the runs have):
  a relative error ``eps`` of the waiting times moves their CDF by at most
  ``eps sup_t t f(t)``, and ``sup_t t f(t) <= 1`` for the unimodal, right-skewed
  distributions of escape times (Frechet shape ``a``: ``a/e``, with ``a`` of order 1);
- the scheme's quadrature of the OU noise over a step, which biases the integrated
  noise variance by ``c dt / tau_c`` (``c``: rk4 0.06, heun 0.17, euler 0.33, as in
  stepcheck's OU_LIMIT note); taken as a KS error of the same size (a relative change
  ``beta`` of the noise intensity changes a noise-driven escape rate by a relative
  ``~beta`` for barriers of order the noise intensity, which is the regime where the
  noise matters at all).
- spike noise: the spike (a Gaussian of width ``Sigma``) must be resolved: ``dt <=
  Sigma / 4`` is added to the check (the rk4 quadrature error of a Gaussian pulse is then
  below 1e-4 of its area).

The model is conservative against the work-precision benchmark (paper workload, OU
sigma 0.1, tau_c 1.33: predicted 0.018 at dt = 0.4 where the measured KS distance on
coupled paths is 0.0058) and tests/test_sim_autostep.py checks ``--dt auto`` against a
fine-step reference on a grid of parameters. White noise is not supported (its weak
error depends on the scheme's treatment of the increments, not modelled here): give
``--dt``. Without noise there is one waiting time per ``U0`` and ``tol`` is its
relative error (the growth-rate term alone).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from valvectl.sim.model import Params
from valvectl.sim.noise import Noise
from valvectl.sim.stepcheck import accuracy_error, accuracy_flows, check_dt

#: KS error per unit dt/tau_c from the OU quadrature (integrated-variance bias)
OU_BIAS = {"rk4": 0.06, "heun": 0.17, "euler": 0.33}
#: candidates: DEFAULT_DT * 2**k for these k
POWERS = tuple(range(5, -7, -1))
#: spike noise: dt <= SPIKE_RESOLUTION * spike_width
SPIKE_RESOLUTION = 0.25
#: default --tol: below the 95 % Monte Carlo KS floor of a 5,000-run ensemble (0.027)
DEFAULT_TOL = 0.02
SUPPORTED = ("none", "ou", "spike", "quenched", "quenched+ou")


@dataclass(frozen=True)
class AutoStep:
    dt: float
    predicted_error: float
    rule: str  # the /sim attribute dt_rule


def weak_error(
    method: str, dt: float, u0, params: Params, noise: Noise, *, t_max: float, x_div: float
) -> float:
    """Predicted KS distance of the waiting-time distribution at ``dt`` from ``dt -> 0``
    (module docstring), worst over ``u0``."""
    spread = 3.0 * noise.sigma if noise.quenched else 0.0
    flows = accuracy_flows(np.asarray(u0, dtype=float), spread)
    e_growth = max(
        (accuracy_error(method, dt, float(u), params, t_max=t_max, x_div=x_div) for u in flows),
        default=0.0,
    )
    e_ou = OU_BIAS[method] * dt / noise.tau_c if noise.ou_sigma > 0 else 0.0
    return e_growth + e_ou


def choose_dt(
    method: str,
    u0,
    params: Params,
    noise: Noise,
    *,
    t_max: float,
    x_div: float,
    tol: float = DEFAULT_TOL,
    default_dt: float = 0.05,
) -> AutoStep:
    """The largest candidate step accepted by the step check and the error model.

    Raises ``ValueError`` (naming ``--tol`` or the noise) when no candidate is accepted
    or the noise kind is not supported.
    """
    if noise.kind not in SUPPORTED:
        raise ValueError(
            f"--dt auto does not support --noise {noise.kind} (no error "
            f"model; supported: {', '.join(SUPPORTED)}); give --dt"
        )
    if not (np.isfinite(tol) and 0 < tol < 1):
        raise ValueError(f"--tol = {tol!r}: expected a KS distance in (0, 1)")
    u0 = np.atleast_1d(np.asarray(u0, dtype=float))
    u_max = float(np.max(u0)) * noise.u_max_factor()
    ou = noise.ou_sigma > 0 and float(np.max(u0)) > 0
    for k in POWERS:
        dt = default_dt * 2.0**k
        if t_max / dt > 5e7:
            break
        if noise.kind == "spike" and dt > SPIKE_RESOLUTION * noise.spike_width:
            continue
        try:
            check_dt(
                method,
                dt,
                params,
                u_max,
                x_div,
                tau_c=noise.tau_c if ou else None,
                u0=u0,
                t_max=t_max,
                u0_spread=3.0 * noise.sigma if noise.quenched else 0.0,
            )
        except ValueError:
            continue
        err = weak_error(method, dt, u0, params, noise, t_max=t_max, x_div=x_div)
        if err <= tol:
            return AutoStep(
                dt,
                err,
                f"auto: largest of {default_dt:g}*2^k accepted by "
                f"the step check with predicted KS error {err:.2g} "
                f"<= tol {tol:g}",
            )
    raise ValueError(
        f"--dt auto: no step down to {default_dt * 2.0 ** POWERS[-1]:g} "
        f"meets --tol {tol:g} here (predicted weak error); give a larger "
        "--tol or an explicit --dt"
    )
