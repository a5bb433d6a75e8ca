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


def symmetric_difference(
    cov: np.ndarray, cov_ref: np.ndarray, *, smooth_px: float = DS_SMOOTH_PX, bbox=None
) -> float:
    """dS = area of (this orifice XOR reference orifice), sub-pixel (px²).

    ``dS = sum |K * (c - c_ref)|`` with ``K`` a small Gaussian (``smooth_px``; 0 = none).
    For exact 0/1 maps this is the XOR count; on edges it counts the moved fraction of
    each pixel. ``K`` preserves the sum of any region where the difference has one sign
    (the red or the blue regions), so it changes dS only where the two outlines cross,
    but it divides the sensor noise of the edge pixels by ~2 sqrt(pi) smooth_px, and so
    the positive bias that ``|noise|`` would add along every unmoved edge.

    ``bbox = (x, y, w, h)``: a box outside which both maps are 0 (then only it is
    computed; exact, the blur's zero border is the true outside).
    """
    import cv2

    if bbox is not None:
        x, y, w, h = bbox
        cov, cov_ref = cov[y : y + h, x : x + w], cov_ref[y : y + h, x : x + w]

    d = cv2.subtract(cov, cov_ref, dtype=cv2.CV_32F)
    if smooth_px > 0:
        k = 2 * int(np.ceil(2.0 * smooth_px)) + 1
        d = cv2.GaussianBlur(d, (k, k), smooth_px, borderType=cv2.BORDER_CONSTANT)
    return float(cv2.norm(d, cv2.NORM_L1))


def union_box(a, b, shape, pad: int) -> tuple[int, int, int, int]:
    """Union of two (x, y, w, h) boxes (empty: w = 0), grown by ``pad``, clipped."""
    if a is None or a[2] <= 0 or a[3] <= 0:
        a = None
    if b is None or b[2] <= 0 or b[3] <= 0:
        b = None
    if a is None:
        if b is None:
            return (0, 0, 0, 0)
        a = b
    elif b is None:
        b = a
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    x0 = max(min(ax, bx) - pad, 0)
    y0 = max(min(ay, by) - pad, 0)
    x1 = min(max(ax + aw, bx + bw) + pad, shape[1])
    y1 = min(max(ay + ah, by + bh) + pad, shape[0])
    return (x0, y0, x1 - x0, y1 - y0)


def red_blue(cov: np.ndarray, cov_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(gained, lost) coverage vs the reference: the paper's red / blue regions."""
    d = np.subtract(cov, cov_ref, dtype=np.float32)
    return np.clip(d, 0, None), np.clip(-d, 0, None)
