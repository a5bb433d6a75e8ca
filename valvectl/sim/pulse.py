"""Pulsatile flow (issue 15): the noise-free oscillator under ``U(tau) = U0 (1 + A sin(Omega
tau + phi))`` and its critical mean flow ``U0c(A, Omega)``.

The drive is evaluated exactly at every stage time of the scheme (``t, t + h/2, t + h``
for rk4): it is smooth, so the schemes keep their orders (tests/test_sim_pulse.py).
The integrator step, the Hermite location of ``x = x_div`` and the schemes themselves are
those of :mod:`valvectl.sim.kernel` (inlined), so this module is in
``valvectl._numba_cache.SOURCES`` and imports the keyed cache first.

``U0c`` is the smallest ``U0`` whose run from rest reaches ``x_div`` before ``t_max``.
Under a periodic drive the set of closing ``U0`` need not be an interval (a run may
close at one ``U0`` and, at a larger one, reach the saddle in a phase of the cycle where
the flow is weak and fall back), so :func:`critical_mean_flow` first *scans* a uniform
grid ``0 < U0 <= u_max`` (all points, to see the whole set at the grid's resolution),
then bisects between the last open and the first closing grid point, and reports whether
the closing grid points formed one unbroken tail (``monotone``). ``u_max =
U0_sn / (1 - A)`` by default: above it the flow never falls below the saddle-node, the
force ``x^2/lambda - (1 - U^2) x + U^2 abar`` is positive for every ``x >= 0`` and every
run closes.

Numbers in docs/pulsatile.md (the model, the quasi-static and fast limits, accuracy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

import valvectl._numba_cache  # noqa: F401  (keyed cache folder; before any cache=True)
from valvectl.sim.kernel import locate, step
from valvectl.sim.model import Params, saddle_node_u0

_RK4 = 2
#: default rk4 step (tau) of pulse-scan (smaller where Omega needs it, :func:`auto_dt`);
#: the step error of U0c is ~1e-10 relative there (order 4, docs/pulsatile.md, tests)
DEFAULT_DT = 0.02
#: the drive must be resolved: Omega dt <= OMEGA_DT_LIMIT (rk4; ~13 steps per period).
#: Measured (A <= 0.4, Omega 4..64): the relative error of U0c is <= 4e-8 there, 2e-6
#: at Omega dt = 1, and falls like (Omega dt)^4..5 (docs/pulsatile.md, section 5).
OMEGA_DT_LIMIT = 0.5
#: grid points of the scan (uniform on (0, u_max]) before the bisection
DEFAULT_SCAN = 48
#: the relative tolerance cannot go below float64 rounding of U0 (plus margin)
TOL_FLOOR = 1e-12


# --------------------------------------------------------------------------- kernels
@njit(cache=True, inline="always")
def pulse_u(t, u0, amp, omega, phase):
    """``U(t) = U0 (1 + A sin(Omega t + phi))``."""
    return u0 * (1.0 + amp * math.sin(omega * t + phase))


@njit(cache=True)
def pulse_wait(u0, amp, omega, phase, method, abar, zeta, lam, dt, n_steps, t_max, x_div):
    """Waiting time (tau) of the noise-free run from rest under the sinusoidal drive.

    ``U`` is evaluated at the stage times ``t = n dt, n dt + dt/2, (n + 1) dt`` (the
    step-end value is reused as the next start, computed from ``(n + 1) dt``, so it is the
    same number). ``inf`` if ``x`` has not reached ``x_div`` by ``t_max``.
    """
    two_zeta = 2.0 * zeta
    inv_lam = 1.0 / lam
    x = 0.0
    y = 0.0
    ua = pulse_u(0.0, u0, amp, omega, phase)
    for n in range(n_steps):
        t0 = n * dt
        um = pulse_u(t0 + 0.5 * dt, u0, amp, omega, phase)
        ub = pulse_u((n + 1) * dt, u0, amp, omega, phase)
        x1, y1 = step(method, x, y, ua, um, ub, dt, two_zeta, inv_lam, abar)
        if not (x1 < x_div):
            t = t0 + dt * locate(x, y, x1, y1, dt, x_div)
            return t if t <= t_max else np.inf
        x = x1
        y = y1
        ua = ub
    return np.inf


@njit(cache=True)
def pulse_path(u0, amp, omega, phase, method, abar, zeta, lam, dt, n_steps):
    """``x, y`` at the step ends (no divergence stop; convergence-order tests)."""
    two_zeta = 2.0 * zeta
    inv_lam = 1.0 / lam
    xs = np.zeros(n_steps + 1)
    ys = np.zeros(n_steps + 1)
    x = 0.0
    y = 0.0
    ua = pulse_u(0.0, u0, amp, omega, phase)
    for n in range(n_steps):
        um = pulse_u(n * dt + 0.5 * dt, u0, amp, omega, phase)
        ub = pulse_u((n + 1) * dt, u0, amp, omega, phase)
        x, y = step(method, x, y, ua, um, ub, dt, two_zeta, inv_lam, abar)
        xs[n + 1] = x
        ys[n + 1] = y
        ua = ub
    return xs, ys


@njit(cache=True)
def _critical_one(
    amp, omega, phase, u_max, n_scan, tol, abar, zeta, lam, dt, n_steps, t_max, x_div
):
    """(U0c, monotone, n_breaks) for one (A, Omega): scan, then bisect the first crossing.

    ``n_breaks``: number of open grid points above the first closing one (0 = monotone).
    U0c = inf if no grid point closes.
    """
    closes = np.zeros(n_scan + 1, dtype=np.bool_)
    first = -1
    for j in range(1, n_scan + 1):
        u = u_max * j / n_scan
        closes[j] = (
            pulse_wait(u, amp, omega, phase, _RK4, abar, zeta, lam, dt, n_steps, t_max, x_div)
            < np.inf
        )
        if closes[j] and first < 0:
            first = j
    if first < 0:
        return np.inf, True, 0
    breaks = 0
    for j in range(first + 1, n_scan + 1):
        if not closes[j]:
            breaks += 1
    lo = u_max * (first - 1) / n_scan
    hi = u_max * first / n_scan
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        if not (lo < mid < hi):
            break
        if (
            pulse_wait(mid, amp, omega, phase, _RK4, abar, zeta, lam, dt, n_steps, t_max, x_div)
            < np.inf
        ):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi), breaks == 0, breaks


@njit(cache=True, parallel=True)
def critical_points(
    amps, omegas, phase, u_maxs, n_scan, tol, abar, zeta, lam, dt, n_steps, t_max, x_div
):
    """:func:`_critical_one` for each point ``(amps[i], omegas[i])``, in parallel."""
    n = amps.shape[0]
    u0c = np.empty(n)
    mono = np.empty(n, dtype=np.bool_)
    breaks = np.empty(n, dtype=np.int64)
    for i in prange(n):
        u0c[i], mono[i], breaks[i] = _critical_one(
            amps[i],
            omegas[i],
            phase,
            u_maxs[i],
            n_scan,
            tol,
            abar,
            zeta,
            lam,
            dt,
            n_steps,
            t_max,
            x_div,
        )
    return u0c, mono, breaks


# --------------------------------------------------------------------- step check
def max_pulse_dt(omega: float) -> float:
    """Largest step that resolves the drive: ``OMEGA_DT_LIMIT / Omega``."""
    return math.inf if omega <= 0 else OMEGA_DT_LIMIT / omega


def auto_dt(omega_max: float) -> float:
    """The default step: ``min(DEFAULT_DT, OMEGA_DT_LIMIT / Omega_max)``."""
    return min(DEFAULT_DT, max_pulse_dt(omega_max))


def check_pulse_dt(
    method: str, dt: float, params: Params, u_max: float, x_div: float, omega: float
) -> None:
    """``ValueError`` if ``dt`` is too large: the scheme's own limits
    (:func:`valvectl.sim.stepcheck.check_dt` with ``|U| <= u_max``, the peak flow) and
    ``Omega dt <= OMEGA_DT_LIMIT``; the message gives the largest accepted step."""
    from valvectl.sim.stepcheck import _down, check_dt, max_dt

    check_dt(method, dt, params, u_max, x_div)
    lim = max_pulse_dt(omega)
    if dt > lim:
        both = min(lim, max_dt(method, params, u_max, x_div))
        raise ValueError(
            f"dt = {dt:g} is too large for the pulsatile drive with (highest) frequency "
            f"Omega = {omega:g}: "
            f"the scheme samples the drive at the step's ends and middle, so Omega dt must "
            f"be <= {OMEGA_DT_LIMIT:g} (~{2 * math.pi / OMEGA_DT_LIMIT:.0f} steps per "
            f"period), i.e. dt <= {_down(both)}; use a smaller --dt"
        )


# ------------------------------------------------------------------------ pulse-scan
@dataclass(frozen=True)
class PulseScanJob:
    """Everything a block of points of a pulse scan needs (picklable)."""

    amp: tuple[float, ...]
    omega: tuple[float, ...]
    params: Params
    phase: float
    t_max: float
    dt: float
    x_div: float
    tol: float
    n_scan: int
    u_max: tuple[float, ...]

    @property
    def n_steps(self) -> int:
        return int(math.ceil(self.t_max / self.dt - 1e-9))


def default_u_max(amp: float, params: Params) -> float:
    """Top of the scan: ``U0_sn / (1 - A)`` (every run closes above it), for ``A < 1``."""
    if not 0 <= amp < 1:
        raise ValueError(f"amp = {amp}: expected 0 <= amp < 1 (the flow must stay positive)")
    return saddle_node_u0(params) / (1.0 - amp)


def run_pulse_block(job: PulseScanJob, chunk) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(U0c, monotone, n_breaks)`` for points ``chunk.r0 <= i < chunk.r1`` (each point
    independent: any blocking gives the same numbers)."""
    sl = slice(chunk.r0, chunk.r1)
    u0c, mono, brk = critical_points(
        np.asarray(job.amp[sl], dtype=float),
        np.asarray(job.omega[sl], dtype=float),
        float(job.phase),
        np.asarray(job.u_max[sl], dtype=float),
        int(job.n_scan),
        float(job.tol),
        job.params.abar,
        job.params.zeta,
        job.params.lam,
        float(job.dt),
        job.n_steps,
        float(job.t_max),
        float(job.x_div),
    )
    return u0c, mono.astype(np.int8), brk


def critical_mean_flow(
    amp,
    omega,
    params: Params,
    *,
    phase: float = 0.0,
    t_max: float = 40 * math.pi,
    dt: float | None = None,
    x_div: float = 1.0,
    tol: float = 1e-6,
    n_scan: int = DEFAULT_SCAN,
    u_max=None,
) -> tuple[np.ndarray, np.ndarray]:
    """``U0c`` and ``monotone`` for each point ``(amp[i], omega[i])`` (broadcast).

    Accuracy: the bisection bracket is ``< tol * U0c``; the rk4 step error is far below
    it at the default ``dt`` (:func:`auto_dt`) and wherever ``Omega dt <= OMEGA_DT_LIMIT``
    (tests). ``u_max``: top of the scan per point (default :func:`default_u_max`).
    """
    from valvectl.sim.ensemble import Chunk

    a, w = np.broadcast_arrays(np.asarray(amp, dtype=float), np.asarray(omega, dtype=float))
    a, w = a.ravel(), w.ravel()
    um = (
        np.array([default_u_max(float(v), params) for v in a])
        if u_max is None
        else np.broadcast_to(np.asarray(u_max, dtype=float), a.shape)
    )
    dt = auto_dt(float(w.max())) if dt is None else float(dt)
    check_pulse_dt("rk4", dt, params, float(np.max(um * (1 + a))), x_div, float(w.max()))
    job = PulseScanJob(
        tuple(a),
        tuple(w),
        params,
        float(phase),
        float(t_max),
        float(dt),
        float(x_div),
        float(tol),
        int(n_scan),
        tuple(float(v) for v in um),
    )
    u0c, mono, _ = run_pulse_block(job, Chunk(0, 0, a.size))
    return u0c, mono.astype(bool)


# --------------------------------------------------------------- the two limits
def averaged_params(u0: float, amp: float):
    """Coefficients of the fast-drive averaged equation (docs/pulsatile.md, section 3):
    damping ``2 zeta - <U> = 2 zeta - U0``, stiffness and force with
    ``<U^2> = U0^2 (1 + A^2/2)``. Returns ``(U_lin, W)`` = ``(U0, <U^2>)``."""
    return u0, u0 * u0 * (1.0 + 0.5 * amp * amp)


def quasi_static_limit(amp: float, params: Params) -> float:
    """``Omega -> 0``: the peak flow must reach the saddle-node, ``U0_sn / (1 + A)``."""
    return saddle_node_u0(params) / (1.0 + amp)


def quasi_static_slope(amp: float, params: Params) -> float:
    """First correction of the quasi-static limit: ``U0c (1 + A) = U0_sn + s Omega + ...``
    with ``s = sqrt(A U0 / (2 a b))`` (``U0 = U0_sn/(1 + A)``; ``a``, ``b`` the
    coefficients of the slow normal form ``xi' = a (U - U_sn) + b xi^2`` at the fold,
    docs/pulsatile.md section 2). Returns ``s`` (in U units per unit Omega)."""
    usn = saddle_node_u0(params)
    c = 2.0 * params.zeta - usn
    xsn = 0.5 * params.lam * (1.0 - usn * usn)
    a = 2.0 * usn * (xsn + params.abar) / c
    b = 1.0 / (params.lam * c)
    u0 = usn / (1.0 + amp)
    return math.sqrt(amp * u0 / (2.0 * a * b))


def fast_kick(u0: float, amp: float, omega: float, phase: float, params: Params) -> float:
    """Initial velocity of the averaged (slow) motion: the fast part of the response to
    ``U^2 abar`` starts at ``xi'(0) = -(2 U0^2 A abar/Omega) cos(phi) - (U0^2 A^2 abar /
    (4 Omega)) sin(2 phi)`` so the slow part starts at ``X'(0) = -xi'(0)``
    (docs/pulsatile.md section 3)."""
    return (
        u0
        * u0
        * params.abar
        * (2.0 * amp * math.cos(phase) + 0.25 * amp * amp * math.sin(2.0 * phase))
        / omega
    )


# ------------------------------------------------ the drive of simulate (with noise)
@dataclass(frozen=True)
class Pulse:
    """A periodic flow ``U(tau) = U0 (1 + P(theta)) + Xi(tau)``, ``theta = Omega tau +
    phase``, ``P(theta) = sum_k cos_k cos(k theta) + sin_k sin(k theta)`` (k = 1..K;
    relative to the mean flow ``U0``). The sinusoid of the contract is ``sin_1 = A``
    (:meth:`sine`); a measured waveform gives K harmonics (:func:`from_waveform`).
    ``theta`` is the phase of the cycle reported at closure (``/sim/closure_phase``).
    """

    omega: float
    phase: float = 0.0
    cos: tuple[float, ...] = ()
    sin: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if len(self.cos) != len(self.sin):
            raise ValueError("pulse: as many cosine as sine coefficients")
        for v in (self.omega, self.phase, *self.cos, *self.sin):
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise ValueError(f"pulse: expected finite numbers (got {v!r})")
        if not self.omega > 0:
            raise ValueError(f"pulse omega must be > 0 (got {self.omega})")

    @staticmethod
    def sine(amp: float, omega: float, phase: float = 0.0) -> Pulse:
        if not (math.isfinite(amp) and amp >= 0):
            raise ValueError(f"pulse amplitude must be >= 0 (got {amp})")
        return Pulse(float(omega), float(phase), (0.0,), (float(amp),))

    @property
    def n_harmonics(self) -> int:
        return len(self.sin)

    def peak_factor(self) -> float:
        """Bound of ``|1 + P|`` (for the step check): ``1 + sum |cos_k| + |sin_k|``."""
        return 1.0 + sum(abs(c) for c in self.cos) + sum(abs(s) for s in self.sin)

    def top_omega(self) -> float:
        """Highest angular frequency present (``K Omega`` for the last nonzero k)."""
        k = max(
            (i + 1 for i, (c, s) in enumerate(zip(self.cos, self.sin, strict=True)) if c or s),
            default=0,
        )
        return k * self.omega

    def relative(self, tau) -> np.ndarray:
        """``P(theta(tau))`` (NumPy; the kernel evaluates the same sum)."""
        th = self.omega * np.asarray(tau, dtype=float) + self.phase
        out = np.zeros_like(th)
        for k, (c, s) in enumerate(zip(self.cos, self.sin, strict=True), start=1):
            out = out + c * np.cos(k * th) + s * np.sin(k * th)
        return out

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.cos, dtype=float), np.asarray(self.sin, dtype=float)

    def to_attrs(self) -> dict:
        return {
            "pulse_omega": self.omega,
            "pulse_phase": self.phase,
            "pulse_cos": list(self.cos),
            "pulse_sin": list(self.sin),
        }


def closure_phase(t_wait: np.ndarray, pulse: Pulse) -> np.ndarray:
    """``theta`` at closure, ``(Omega t_wait + phase) mod 2 pi`` in [0, 2 pi); NaN where
    the run did not close (``t_wait = inf``)."""
    t = np.asarray(t_wait, dtype=float)
    out = np.full(t.shape, np.nan)
    ok = np.isfinite(t)
    out[ok] = np.mod(pulse.omega * t[ok] + pulse.phase, 2.0 * math.pi)
    return out


def waveform_period(t: np.ndarray, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Period of one-period samples: closed (the last sample repeats the first, within
    1e-6 of max |Q|): ``T = t_last - t_first`` and the repeat dropped; else the next
    period starts one (median) sample after the last: ``T = span + median dt``."""
    t = np.asarray(t, dtype=float) - float(t[0])
    q = np.asarray(q, dtype=float)
    if abs(q[-1] - q[0]) <= 1e-6 * float(np.max(np.abs(q))) and t.size > 3:
        return float(t[-1]), t[:-1], q[:-1]
    return float(t[-1] + np.median(np.diff(t))), t, q


def from_waveform(
    t_s: np.ndarray,
    q: np.ndarray,
    *,
    omega_per_s: float,
    q_to_u: float,
    n_harmonics: int = 10,
    phase: float = 0.0,
    period: float | None = None,
) -> tuple[float, Pulse, float]:
    """Mean flow ``U0`` and the :class:`Pulse` of a measured period (least-squares
    Fourier fit, ``n_harmonics`` capped at (samples - 1)/2).

    ``t_s`` (s) strictly increasing, ``q`` the flow in any unit, ``q_to_u`` the factor
    that turns it into ``U`` (for mL/s: ``1e3 / (pi r_b^2 [mm^2]) / (omega L [mm/s])``).
    ``period`` (s): given (a window of a longer record; ``t_s`` then measured from the
    window's start), else :func:`waveform_period` (``t_s`` from its first sample).
    Returns ``(U0, pulse, rms residual of the fit relative to U0)``; ``ValueError`` for
    unusable samples (the caller names the file).
    """
    t_s = np.asarray(t_s, dtype=float)
    q = np.asarray(q, dtype=float)
    if t_s.ndim != 1 or t_s.size < 4 or t_s.shape != q.shape:
        raise ValueError("expected at least 4 samples of t and Q")
    if not (np.all(np.isfinite(t_s)) and np.all(np.isfinite(q))):
        raise ValueError("t and Q must be finite numbers")
    if not np.all(np.diff(t_s) > 0):
        raise ValueError("t must be strictly increasing")
    if period is None:
        period, t, qq = waveform_period(t_s, q)
    else:
        # t_s measured from the start of the period (the window's start)
        if not (math.isfinite(period) and t_s[0] >= 0 and t_s[-1] < period):
            raise ValueError(f"samples must lie in [0, period = {period:g} s)")
        t, qq = t_s, q
    k_max = max(1, min(int(n_harmonics), (t.size - 1) // 2))
    th = 2.0 * math.pi * t / period
    cols = [np.ones_like(th)]
    for k in range(1, k_max + 1):
        cols += [np.cos(k * th), np.sin(k * th)]
    m = np.stack(cols, axis=1)
    coef, *_ = np.linalg.lstsq(m, qq, rcond=None)
    mean = float(coef[0])
    if not mean > 0:
        raise ValueError(f"the mean flow over the period is {mean:g}: expected > 0")
    rel = coef[1:] / mean
    # drop the top harmonics that carry nothing (< 1e-9 of the mean): they would only
    # lower the step the drive needs (the step check uses the highest harmonic present)
    amp_k = np.abs(rel[0::2]) + np.abs(rel[1::2])
    keep = int(np.max(np.flatnonzero(amp_k >= 1e-9), initial=0)) + 1
    rel = rel[: 2 * keep]
    u0 = mean * q_to_u
    resid = float(np.sqrt(np.mean((m @ coef - qq) ** 2)) / mean)
    omega_tau = 2.0 * math.pi / (period * omega_per_s)
    return (
        u0,
        Pulse(
            omega_tau,
            float(phase),
            tuple(float(v) for v in rel[0::2]),
            tuple(float(v) for v in rel[1::2]),
        ),
        resid,
    )
