"""Region of interest: found once on the reference frame, then every frame is cropped.

Also the optional automatic scale from the tube's inner diameter (25.4 mm).
"""

from __future__ import annotations

import numpy as np

from valvectl.errors import ConfigError
from valvectl.video.segment import Detection, detect_orifice

TUBE_DIAMETER_MM = 25.4


def parse_roi(text: str | None) -> tuple[int, int, int, int] | None:
    """``"auto"``/None -> None; ``"X,Y,W,H"`` -> tuple (pixels, top-left origin)."""
    if text is None or text.strip().lower() == "auto":
        return None
    try:
        vals = tuple(int(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 4 or vals[2] <= 0 or vals[3] <= 0 or vals[0] < 0 or vals[1] < 0:
        raise ConfigError(
            f"option --roi = {text!r}: expected auto or X,Y,W,H "
            "(non-negative integers, W and H > 0)"
        )
    return vals  # type: ignore[return-value]


def clip_roi(roi, width: int, height: int) -> tuple[int, int, int, int]:
    x, y, w, h = roi
    x0, y0 = max(int(x), 0), max(int(y), 0)
    x1, y1 = min(int(x + w), width), min(int(y + h), height)
    if x1 - x0 < 8 or y1 - y0 < 8:
        raise ConfigError(f"--roi {roi} leaves less than 8x8 pixels of the {width}x{height} frame")
    return x0, y0, x1 - x0, y1 - y0


def auto_roi(
    det: Detection, width: int, height: int, *, band_px: int = 3
) -> tuple[int, int, int, int]:
    """Bounding box of the detected orifice, grown by the margin in which it may grow
    (oscillation, eversion), the edge band and the shell-level box."""
    from valvectl.video.segment import ALLOWED_MARGIN_FRAC

    ys, xs = np.nonzero(det.mask)
    m = int(np.ceil(ALLOWED_MARGIN_FRAC * det.r_eq)) + 4 + 2 * band_px + 4
    x0, x1 = xs.min() - m, xs.max() + 1 + m
    y0, y1 = ys.min() - m, ys.max() + 1 + m
    return clip_roi((x0, y0, x1 - x0, y1 - y0), width, height)


def locate(frame: np.ndarray, roi=None, polarity: str = "auto") -> Detection | None:
    """Detect the orifice in the whole frame or inside a user ROI (frame coordinates)."""
    if roi is None:
        return detect_orifice(frame, polarity)
    x, y, w, h = roi
    det = detect_orifice(frame[y : y + h, x : x + w], polarity)
    if det is None:
        return None
    full = np.zeros(frame.shape, np.uint8)
    full[y : y + h, x : x + w] = det.mask
    return Detection(
        mask=full,
        polarity=det.polarity,
        centre=(det.centre[0] + x, det.centre[1] + y),
        r_eq=det.r_eq,
    )


def tube_radius_px(frame: np.ndarray, centre: tuple[float, float], r_min: float) -> float | None:
    """Radius (px) of the tube's inner wall: the strongest circular intensity step
    around the orifice centre beyond ``r_min`` (angular-average radial profile, then a
    least-squares circle through the steepest point of each of 72 rays)."""
    import cv2

    H, W = frame.shape
    cx, cy = centre
    r_max = min(cx, cy, W - 1 - cx, H - 1 - cy)
    if r_max <= r_min + 5:
        return None
    f = cv2.GaussianBlur(frame.astype(np.float32), (0, 0), 1.0)
    n_r = int((r_max - 1) * 2)
    rs = np.arange(n_r) * 0.5
    th = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    mx = (cx + rs[None, :] * np.cos(th)[:, None]).astype(np.float32)
    my = (cy + rs[None, :] * np.sin(th)[:, None]).astype(np.float32)
    prof = cv2.remap(f, mx, my, cv2.INTER_LINEAR)  # (72, n_r)
    grad = np.abs(np.gradient(prof, axis=1))
    mean = grad.mean(0)
    valid = rs > r_min
    if not valid.any():
        return None
    k = int(np.argmax(np.where(valid, mean, -1)))
    # the step must stand out of the profile's noise
    if mean[k] < 5 * np.median(mean[valid]) or mean[k] <= 0:
        return None
    win = np.abs(rs - rs[k]) < 6
    pts = []
    for j in range(th.size):
        gj = np.where(win, grad[j], 0)
        i = int(np.argmax(gj))
        if 0 < i < n_r - 1:
            y0, y1, y2 = gj[i - 1], gj[i], gj[i + 1]
            den = y0 - 2 * y1 + y2
            di = 0.5 * (y0 - y2) / den if den != 0 else 0.0
            r = (i + di) * 0.5
            pts.append((cx + r * np.cos(th[j]), cy + r * np.sin(th[j])))
    if len(pts) < 20:
        return None
    p = np.asarray(pts)
    A = np.c_[2 * p, np.ones(len(p))]
    sol, *_ = np.linalg.lstsq(A, (p**2).sum(1), rcond=None)
    a, b, c = sol
    return float(np.sqrt(c + a * a + b * b))


def tube_scale_mm_per_px(frame, centre, r_min) -> float | None:
    r = tube_radius_px(frame, centre, r_min)
    return None if r is None else TUBE_DIAMETER_MM / (2 * r)
