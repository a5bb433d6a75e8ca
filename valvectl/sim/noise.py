"""Noise specifications ``Xi(tau)`` for the flow ``U = U0 + Xi``.

- ``none``: ``Xi = 0``.
- ``ou``: stationary Ornstein-Uhlenbeck process with RMS ``sigma * U0`` and correlation
  time ``tau_c`` (autocorrelation ``exp(-|lag|/tau_c)``), started from its stationary law
  and advanced with the *exact* transition
  ``Xi(t+h) = a Xi(t) + sigma U0 sqrt(1 - a^2) N(0,1)``, ``a = exp(-h/tau_c)``: its
  statistics do not depend on the step.
- ``white``: ``Xi ~ N(0, (sigma U0)^2)`` redrawn every step and held over the step (the
  naive scheme, kept for comparison). Its integrated effect ``int Xi dtau`` has variance
  ``(sigma U0)^2 dt T``, which vanishes as ``dt -> 0``: the results depend on dt and tend
  to the noise-free ones (numbers in docs/model.md).
- ``spike``: deterministic pulse ``Xi = Delta U0 exp(-(tau - spike_t)^2 / (2 Sigma^2))``.
- ``quenched``: one offset ``Xi ~ N(0, (sigma U0)^2)`` per run, drawn once (from the run's
  own counter-based sub-stream) and held for the whole run: a run is the noise-free
  model at its own flow ``U = U0 + Xi``. One reading of the SI's "persistent noise"
  (inferred, not stated by the paper; docs/frechet.md).
- ``quenched+ou``: the quenched offset (RMS ``sigma U0``) plus an independent OU process
  of RMS ``sigma_ou U0`` and correlation time ``tau_c``: ``U = U0 + Xi_q + Xi_ou(tau)``
  (a run-to-run offset and fast fluctuations, as a real rig has both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

KINDS = ("none", "ou", "white", "spike", "quenched", "quenched+ou")
KIND_CODE = {k: i for i, k in enumerate(KINDS)}

#: default spike time (tau): the SI's "t = 6 s" times omega = 2.66 /s (the same omega that
#: turns the main text's Sigma = 0.5 s into the contract's default width 1.33)
DEFAULT_SPIKE_T = 16.0
DEFAULT_SPIKE_WIDTH = 1.33


@dataclass(frozen=True)
class Noise:
    """What drives ``Xi(tau)``.

    Attributes
    ----------
    kind : {"none", "ou", "white", "spike", "quenched", "quenched+ou"}
    sigma : float
        RMS of ``Xi`` relative to ``U0`` (``ou``, ``white``); of the per-run offset for
        ``quenched`` and ``quenched+ou``. Dimensionless.
    tau_c : float
        OU correlation time (tau units; ``ou``, ``quenched+ou``).
    spike_amp : float
        ``Delta`` relative to ``U0`` (``spike``).
    spike_t, spike_width : float
        Centre and Gaussian width ``Sigma`` of the spike (tau units).
    sigma_ou : float
        RMS of the OU part relative to ``U0`` (``quenched+ou`` only). Dimensionless.
    """

    kind: str = "ou"
    sigma: float = 0.1
    tau_c: float = 1.33
    spike_amp: float = 0.0
    spike_t: float = DEFAULT_SPIKE_T
    spike_width: float = DEFAULT_SPIKE_WIDTH
    sigma_ou: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"noise must be one of {', '.join(KINDS)} (got {self.kind!r})")
        for k in ("sigma", "tau_c", "spike_amp", "spike_t", "spike_width", "sigma_ou"):
            v = getattr(self, k)
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise ValueError(f"{k} must be a finite number (got {v!r})")
        if self.sigma < 0:
            raise ValueError(f"sigma must be >= 0 (got {self.sigma})")
        if self.sigma_ou < 0:
            raise ValueError(f"sigma_ou must be >= 0 (got {self.sigma_ou})")
        if self.tau_c <= 0:
            raise ValueError(f"tau_c must be > 0 (got {self.tau_c})")
        if self.spike_width <= 0:
            raise ValueError(f"spike_width must be > 0 (got {self.spike_width})")

    @property
    def code(self) -> int:
        return KIND_CODE[self.kind]

    @property
    def quenched(self) -> bool:
        """A per-run offset held for the whole run (``quenched``, ``quenched+ou``)."""
        return self.kind in ("quenched", "quenched+ou")

    @property
    def ou_sigma(self) -> float:
        """RMS (relative to ``U0``) of the OU process, 0 if there is none."""
        if self.kind == "ou":
            return self.sigma
        return self.sigma_ou if self.kind == "quenched+ou" else 0.0

    def kernel_amplitudes(self) -> tuple[float, float]:
        """``(sigma, sigma_q)`` as the kernel takes them, both relative to ``U0``: the RMS
        of the time-varying part (OU or white) and that of the per-run offset."""
        if self.kind in ("ou", "white"):
            return self.sigma, 0.0
        if self.kind == "quenched":
            return 0.0, self.sigma
        if self.kind == "quenched+ou":
            return self.sigma_ou, self.sigma
        return 0.0, 0.0

    def u_max_factor(self) -> float:
        """Bound on ``|U| / U0`` used by the step-size check (3 sigma for random noise;
        for a quenched offset also 3 sigma: a larger one is rarer than 0.3 %, and the
        rk4 limit ``dt rho <= 1.2`` has a factor 2.3 of margin to its stability edge)."""
        if self.kind in ("ou", "white", "quenched"):
            return 1.0 + 3.0 * self.sigma
        if self.kind == "quenched+ou":
            return 1.0 + 3.0 * (self.sigma + self.sigma_ou)
        if self.kind == "spike":
            return 1.0 + max(self.spike_amp, 0.0)
        return 1.0

    @staticmethod
    def none() -> Noise:
        return Noise(kind="none", sigma=0.0)


def ou_coefficients(h: float, tau_c: float) -> tuple[float, float]:
    """Exact OU transition over a step ``h``: ``Xi' = a Xi + b sd N`` -> ``(a, b)``."""
    a = math.exp(-h / tau_c)
    return a, math.sqrt(max(0.0, -math.expm1(-2.0 * h / tau_c)))
