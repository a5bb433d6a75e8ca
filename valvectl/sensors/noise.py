"""Flow-noise statistics of a steady stretch: RMS and correlation time.

In the window [A, B] (s) the flow is split into mean + fluctuation. A least-squares
line is removed first (``detrend=True``, the default) so that a slow drift of the
driving pressure is not counted as noise. Then

- ``sigma_rel = std(Q') / |mean(Q)|`` — the paper's ``sqrt(<Xi^2>) / U0`` (a ratio,
  the same in any velocity unit);
- the autocorrelation ``R(k)`` of Q' (FFT, unbiased normalisation);
- ``tau_c_s``: the integral of R up to its first zero crossing (for an OU process
  ``R = exp(-t / tau_c)`` this is tau_c); ``tau_1e_s``: the lag where R first drops
  below 1/e (linear interpolation), a second, independent reading.

Dimensionless units (with a cone file): ``U0 = u0 / (omega L)`` with
``u0 = Q / (pi r_b^2)``, the mean velocity in the tube at the cone base, and
``tau_c = omega * tau_c_s``. Why r_b and not r_o: the paper's threshold
``u0* = 2 cm/s`` (SI) is the alpha = 10 deg cone's buckling flow Q = 11.5 mL/s
(Fig. 2) divided by the tube section pi (12.7 mm)^2 = 5.07 cm^2 (2.3 cm/s); dividing by
the orifice section instead would give 8 cm/s. omega from the SI formula
(:func:`valvectl.sim.params.omega`).
"""

from __future__ import annotations

import math

import numpy as np


def autocorrelation(x: np.ndarray) -> np.ndarray:
    """Unbiased autocorrelation R(k), k = 0..n-1, R(0) = 1 (x already zero-mean)."""
    n = x.size
    m = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(x, m)
    ac = np.fft.irfft(f * np.conj(f), m)[:n]
    ac /= np.arange(n, 0, -1)
    return ac / ac[0] if ac[0] > 0 else ac


def flow_noise(t: np.ndarray, Q: np.ndarray, *, detrend: bool = True) -> dict:
    """RMS and correlation time of the flow fluctuations (see the module docstring).

    Parameters
    ----------
    t : ndarray, shape (n,), s (uniformly sampled, or nearly)
    Q : ndarray, shape (n,), mL/s
    """
    t = np.asarray(t, float)
    Q = np.asarray(Q, float)
    n = t.size
    if n < 10:
        raise ValueError(f"window has {n} samples; need at least 10")
    dt = float(np.median(np.diff(t)))
    mean = float(np.mean(Q))
    if detrend:
        A = np.vstack([t - t.mean(), np.ones(n)]).T
        coef, *_ = np.linalg.lstsq(A, Q, rcond=None)
        fl = Q - A @ coef
        slope = float(coef[0])
    else:
        fl = Q - mean
        slope = 0.0
    std = float(np.std(fl, ddof=1))
    R = autocorrelation(fl)
    neg = np.flatnonzero(R[: n // 2] <= 0)
    kz = int(neg[0]) if neg.size else n // 2
    tau_int = float(dt * (np.sum(R[:kz]) - 0.5 * R[0])) if kz > 0 else 0.0
    below = np.flatnonzero(R[: n // 2] < math.exp(-1))
    if below.size and below[0] > 0:
        k = int(below[0])
        r0, r1 = R[k - 1], R[k]
        tau_1e = float(dt * (k - 1 + (r0 - math.exp(-1)) / (r0 - r1)))
    else:
        tau_1e = float("nan")
    return {
        "n": int(n),
        "dt_s": dt,
        "t_start": float(t[0]),
        "t_end": float(t[-1]),
        "Q_mean": mean,
        "Q_std": std,
        "sigma_rel": std / abs(mean) if mean != 0 else float("inf"),
        "tau_c_s": tau_int,
        "tau_1e_s": tau_1e,
        "trend_mL_s2": slope,
        "detrended": bool(detrend),
    }


def dimensionless(stats: dict, *, omega: float, r_b_mm: float, length_mm: float) -> dict:
    """Add the simulator's units: U0, tau_c (tau units), Sigma of a 0.5 s spike."""
    u0 = stats["Q_mean"] * 1e-6 / (math.pi * (r_b_mm * 1e-3) ** 2)  # m/s
    omL = omega * length_mm * 1e-3
    return {
        "omega": omega,
        "u0_m_s": u0,
        "U0": u0 / omL,
        "Xi_rms": stats["sigma_rel"] * abs(u0 / omL),
        "tau_c": omega * stats["tau_c_s"],
        "tau_1e": omega * stats["tau_1e_s"],
        "spike_width_tau_for_0p5s": omega * 0.5,
    }
