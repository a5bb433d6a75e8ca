"""Areas from coverage maps: orifice area S and symmetric-difference area dS.

A coverage map holds, per pixel, the fraction covered by the opening (1 inside, 0 on the
shell, fractional on the edge; see :mod:`valvectl.video.segment`). Areas are px².
"""

from __future__ import annotations

import numpy as np

DS_SMOOTH_PX = 2.5


def coverage_area(cov: np.ndarray) -> float:
    """S = sum of the coverage (px²)."""
    return float(np.sum(cov, dtype=np.float64))


def symmetric_difference(cov: np.ndarray, cov_ref: np.ndarray, *,
                         smooth_px: float = DS_SMOOTH_PX) -> float:
    """dS = area of (this orifice XOR reference orifice), sub-pixel (px²).

    ``dS = sum |K * (c - c_ref)|`` with ``K`` a small Gaussian (``smooth_px``; 0 = none).
    For exact 0/1 maps this is the XOR count; on edges it counts the moved fraction of
    each pixel. ``K`` preserves the sum of any region where the difference has one sign
    (the red or the blue regions), so it changes dS only where the two outlines cross,
    but it divides the sensor noise of the edge pixels by ~2 sqrt(pi) smooth_px, and so
    the positive bias that ``|noise|`` would add along every unmoved edge.
    """
    import cv2

    d = cv2.subtract(cov, cov_ref, dtype=cv2.CV_32F)
    if smooth_px > 0:
        k = 2 * int(np.ceil(2.0 * smooth_px)) + 1
        d = cv2.GaussianBlur(d, (k, k), smooth_px, borderType=cv2.BORDER_CONSTANT)
    return float(cv2.norm(d, cv2.NORM_L1))


def red_blue(cov: np.ndarray, cov_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(gained, lost) coverage vs the reference: the paper's red / blue regions."""
    d = np.subtract(cov, cov_ref, dtype=np.float32)
    return np.clip(d, 0, None), np.clip(-d, 0, None)
