"""Contraction coefficient C per p-Q branch (paper Eq. 1, SI exact form) and EOA.

Model (Eq. 1): ``Q = sqrt(2) C S sqrt(|p| / rho)``, S = orifice area. With
``x = sqrt(2) S sqrt(|p|/rho)`` (mL/s) this is a line through the origin, ``Q = C x``;
C is its least-squares slope ``sum(x Q) / sum(x^2)`` (the flow carries the noise; the
sqrt of a noisy p is unbiased to O(sigma_p^2 / p^2), negligible above a few Pa).

Interval: log samples are strongly autocorrelated (flow noise has a correlation time
of many samples), so ordinary regression errors are far too small. We use the
delete-one-block jackknife over B contiguous blocks in time: each block is a stretch
of the ramp, the spread of the leave-one-out slopes measures the real scatter
including slow fluctuations and model misfit, and the interval is
``C +- t_{0.975, B-1} * se_jack``. B = min(n_blocks (20), n / (10 tau)) but at least 4,
with tau the integrated autocorrelation time of the score ``x (Q - C x)``, so that
blocks are long compared with the noise memory. Coverage measured on synthetic rigid
logs (40 seeds each): 97% (light OU noise), 92% (white noise), 90% (5% OU noise with a
1 s correlation time, only ~10 correlation times per branch).

Exact form (SI): ``Q = sqrt(2) pi C r_o^2 / sqrt(1 - C^2 (r_o/r_b)^4) sqrt(p/rho)``;
with ``k`` the Eq.-1 slope for S = pi r_o^2 this gives ``C = k / sqrt(1 + k^2 a)``,
``a = (r_o / r_b)^4``, a monotonic map applied to the estimate and both interval ends.

Coaptation branches: the orifice is not seen, so the fitted quantity is the product
``C S`` (mm^2); ``C`` is then reported as the apparent ``C S / S_rest``.

EOA (Gorlin form, ISO 5840 style): ``EOA [cm^2] = Q_rms / (51.6 sqrt(dp))`` with Q in
mL/s and dp in mmHg. Window: all samples of the branch (its t_start .. t_end);
``Q_rms = sqrt(mean(Q^2))`` and ``dp = mean(|p|)`` over that window. 51.6 =
sqrt(2 x 133.32 Pa / 1000 kg m^-3) in cm/s per sqrt(mmHg), so for a steady
square-root branch the EOA equals Eq. 1's ``C S`` (the mean of Q^2 is K^2 mean |p|):
the two numbers must agree, a built-in check.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from valvectl.sensors.branches import Branches

MMHG_PA = 133.322387415


@dataclass
class BranchFit:
    name: str
    n: int
    C: float
    C_lo: float
    C_hi: float
    CS_mm2: float
    CS_lo_mm2: float
    CS_hi_mm2: float
    EOA_cm2: float
    t_start: float
    t_end: float
    p_min: float
    p_max: float
    exact_form: bool = False

    def as_dict(self) -> dict:
        return asdict(self)


def _slope(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.dot(x, y) / np.dot(x, x))


def _tau_int(z: np.ndarray) -> float:
    """Integrated autocorrelation time of z in samples (ACF summed to its first zero)."""
    from valvectl.sensors.noise import autocorrelation

    if z.size < 4:
        return 0.5
    R = autocorrelation(z - z.mean())
    neg = np.flatnonzero(R <= 0)
    kz = int(neg[0]) if neg.size else R.size
    return max(0.5, float(np.sum(R[:kz]) - 0.5))


def jackknife_slope(x: np.ndarray, y: np.ndarray, n_blocks: int = 20) -> tuple[float, float, int]:
    """Slope through the origin and its block-jackknife standard error.

    Returns (slope, se, number of blocks used).
    """
    k = _slope(x, y)
    n = x.size
    # blocks must be long compared with the correlation time of the score x*r,
    # or the leave-one-out slopes are correlated and the interval too short
    tau = _tau_int(x * (y - k * x))
    B = int(min(n_blocks, n // 5, max(4, n / (10.0 * tau))))
    if B < 3:
        r = y - k * x
        dof = max(n - 1, 1)
        se = math.sqrt(float(np.dot(r, r)) / dof / float(np.dot(x, x)))
        return k, se, 0
    edges = np.linspace(0, n, B + 1).astype(int)
    sxy = np.add.reduceat(x * y, edges[:-1])
    sxx = np.add.reduceat(x * x, edges[:-1])
    Sxy, Sxx = sxy.sum(), sxx.sum()
    loo = (Sxy - sxy) / (Sxx - sxx)
    se = math.sqrt((B - 1) / B * float(np.sum((loo - loo.mean()) ** 2)))
    return k, se, B


def fit_branch(
    t: np.ndarray,
    p: np.ndarray,
    Q: np.ndarray,
    *,
    S_mm2: float,
    rho_kg_m3: float = 1000.0,
    name: str = "",
    exact: bool = False,
    r_b_mm: float | None = None,
    n_blocks: int = 20,
    level: float = 0.95,
    zero_se: tuple[float, float] = (0.0, 0.0),
) -> BranchFit:
    """Fit C (and C S) on one branch.

    Parameters
    ----------
    t, p, Q : ndarray, shape (n,)
        Samples of the branch in time order: s, Pa, mL/s (sign of Q follows p).
    S_mm2 : float
        Orifice area used for C (the cone's rest area pi r_o^2 unless known).
    exact : bool
        Use the SI's exact form (needs ``r_b_mm``).
    zero_se : (float, float)
        Standard errors of the p (Pa) and Q (mL/s) zeros subtracted at calibration
        (``/sensors`` attributes ``zero_p_se_Pa``, ``zero_Q_se_mL_s``). A zero error
        shifts every sample the same way, so it is a systematic error of C: its
        effect (refit with p + se, Q + se) is added in quadrature to the interval.
    """
    from valvectl.numerics import norm_ppf, t_ppf

    p = np.asarray(p, float)
    Q = np.asarray(Q, float)
    n = p.size
    if n < 3:
        raise ValueError(f"branch {name!r} has {n} samples; need at least 3")
    x = math.sqrt(2.0) * S_mm2 * 1e-6 * np.sqrt(np.abs(p) / rho_kg_m3) * 1e6 * np.sign(Q)
    k, se, B = jackknife_slope(x, Q, n_blocks)
    dof = (B - 1) if B else max(n - 1, 1)
    h = t_ppf(0.5 + level / 2, dof) * se
    zp, zq = zero_se
    if zp > 0 or zq > 0:
        xz = math.sqrt(2.0) * S_mm2 * np.sqrt((np.abs(p) + zp) / rho_kg_m3) * np.sign(Q)
        dk_p = _slope(xz, Q) - k
        dk_q = _slope(x, Q + zq * np.sign(Q)) - k
        z = norm_ppf(0.5 + level / 2)
        h = math.sqrt(h * h + (z * dk_p) ** 2 + (z * dk_q) ** 2)
    lo, hi = k - h, k + h
    if exact:
        if r_b_mm is None:
            raise ValueError("exact form needs r_b_mm")
        a = (math.sqrt(S_mm2 / math.pi) / r_b_mm) ** 4

        def tr(v):
            return v / math.sqrt(1.0 + v * v * a)

        C, C_lo, C_hi = tr(k), tr(lo), tr(hi)
    else:
        C, C_lo, C_hi = k, lo, hi
    q_rms = float(np.sqrt(np.mean(Q**2)))
    dp_mmHg = float(np.mean(np.abs(p))) / MMHG_PA
    eoa = q_rms / (51.6 * math.sqrt(dp_mmHg)) if dp_mmHg > 0 else float("nan")
    t = np.asarray(t, float)
    return BranchFit(
        name=name,
        n=int(n),
        C=C,
        C_lo=C_lo,
        C_hi=C_hi,
        CS_mm2=k * S_mm2,
        CS_lo_mm2=lo * S_mm2,
        CS_hi_mm2=hi * S_mm2,
        EOA_cm2=eoa,
        t_start=float(t[0]),
        t_end=float(t[-1]),
        p_min=float(np.min(p)),
        p_max=float(np.max(p)),
        exact_form=exact,
    )


def rescale(
    p: np.ndarray,
    Q: np.ndarray,
    *,
    p_s: float,
    CS_mm2: np.ndarray | float,
    rho_kg_m3: float = 1000.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Fig. 3c: ``p_bar = p / p_s``, ``Q_bar = Q sqrt(rho/p_s) / (sqrt(2) C S)``.

    ``CS_mm2`` may be per sample (each branch's fitted C S).
    """
    pbar = np.asarray(p) / p_s
    CS_m2 = np.asarray(CS_mm2) * 1e-6
    Qbar = np.asarray(Q) * 1e-6 * math.sqrt(rho_kg_m3 / p_s) / (math.sqrt(2.0) * CS_m2)
    return pbar, Qbar


#: a branch with fewer samples is not fitted (reported in ``PQFit.skipped``)
MIN_BRANCH_SAMPLES = 10


@dataclass
class PQFit:
    """Every branch of one p-Q record fitted (:func:`fit_pq`).

    ``fits``: branch name -> :class:`BranchFit`, in the order of ``branches.names``
    (``transition`` and branches with fewer than :data:`MIN_BRANCH_SAMPLES` samples left
    out; ``skipped``: name -> sample count of the latter, those with at least one).
    ``CS_mm2``: each sample's branch ``C S`` (NaN off the fitted branches). With a Seide
    pressure ``p_s``: ``p_bar``, ``Q_bar`` (Fig. 3c, :func:`rescale` with each sample's
    ``C S``) and the buckling point rescaled with the impinging branch's ``C S``.
    """

    t: np.ndarray
    p: np.ndarray
    Q: np.ndarray
    branches: Branches
    fits: dict[str, BranchFit]
    skipped: dict[str, int]
    S_mm2: float
    rho_kg_m3: float
    exact_form: bool
    CS_mm2: np.ndarray
    p_s: float | None = None
    p_bar: np.ndarray | None = None
    Q_bar: np.ndarray | None = None
    p_star_bar: float | None = None
    Q_star_bar: float | None = None


def fit_pq(
    t: np.ndarray,
    p: np.ndarray,
    Q: np.ndarray,
    branches: Branches,
    *,
    S_mm2: float,
    rho_kg_m3: float = 1000.0,
    exact: bool = False,
    r_b_mm: float | None = None,
    n_blocks: int = 20,
    zero_se: tuple[float, float] = (0.0, 0.0),
    p_s: float | None = None,
) -> PQFit:
    """Fit C (:func:`fit_branch`) on every branch of ``branches``
    (:func:`valvectl.sensors.branches.segment_branches` of the same samples) and, with
    ``p_s``, rescale the record (see :class:`PQFit`)."""
    fits: dict[str, BranchFit] = {}
    skipped: dict[str, int] = {}
    for name in branches.names:
        if name == "transition":
            continue
        m = branches.mask(name)
        n = int(m.sum())
        if n < MIN_BRANCH_SAMPLES:
            if n:
                skipped[name] = n
            continue
        fits[name] = fit_branch(
            t[m],
            p[m],
            Q[m],
            S_mm2=S_mm2,
            rho_kg_m3=rho_kg_m3,
            name=name,
            exact=exact,
            r_b_mm=r_b_mm,
            n_blocks=n_blocks,
            zero_se=zero_se,
        )
    cs = np.full(t.size, np.nan)
    for name, fb in fits.items():
        cs[branches.mask(name)] = fb.CS_mm2
    res = PQFit(
        t=t,
        p=p,
        Q=Q,
        branches=branches,
        fits=fits,
        skipped=skipped,
        S_mm2=S_mm2,
        rho_kg_m3=rho_kg_m3,
        exact_form=exact,
        CS_mm2=cs,
        p_s=p_s,
    )
    if p_s is not None and fits:
        res.p_bar, res.Q_bar = rescale(p, Q, p_s=p_s, CS_mm2=cs, rho_kg_m3=rho_kg_m3)
        if branches.p_star is not None and "impinging" in fits:
            pb, qb = rescale(
                np.array([branches.p_star]),
                np.array([branches.Q_star]),
                p_s=p_s,
                CS_mm2=fits["impinging"].CS_mm2,
                rho_kg_m3=rho_kg_m3,
            )
            res.p_star_bar, res.Q_star_bar = float(pb[0]), float(qb[0])
    return res
