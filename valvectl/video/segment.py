"""Orifice segmentation: polarity, illumination flattening, sub-pixel coverage.

Pure numerics (arrays in, arrays out). Coordinates are pixels of the region of interest
(ROI) crop; areas are px².

Method
------
The image is modelled, near the orifice edge, as ``I = A + (O - A) c`` with ``A`` the
local shell level, ``O`` the local orifice level and ``c`` in [0, 1] the fraction of the
pixel covered by the opening. Because blur (optics, motion, JPEG smoothing) conserves the
integral of ``I``, the *linear, unclipped* coverage ``c = (I - A) / (O - A)`` summed over
a band around the edge gives the area without the half-pixel-per-boundary-pixel loss of
a 0/1 mask (``cv2.contourArea``), and without the noise bias of clipping.

Per frame (vectorised cv2/numpy operations on a window of the ROI crop around the
previous orifice, see :meth:`Segmenter._window`; the edge band's levels and coverage on
the list of its pixels):

1. flicker gain ``g``: mean of a fixed set of always-shell pixels / its reference value;
2. rough coverage with the reference level maps -> detection mask (``c > 0.3``, so thin
   slits whose blurred peak is below 0.5 are still found) restricted to where the
   orifice can be; pixels beyond the shell level (tracers, dark in a bright orifice or
   bright in a dark one) are in-painted when they touch the orifice;
3. holes filled (tracers inside the orifice do not punch holes); band = dilation minus
   erosion of the filled mask by ``band_px``;
4. local shell level ``A``: normalised box convolution of the shell pixels just outside
   the band (follows uneven backlight and glare); ``O = g * O_ref``;
5. coverage map: 1 in the eroded core, ``c`` (clipped only to [-0.5, 1.5] against
   outliers) in the band, 0 outside.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

DETECT_LEVEL = 0.3  # detection threshold on the rough coverage
TRACER_LEVEL = -0.2  # pixels beyond the shell level by this much are tracers / specks
TRACER_NOISE_K = 4.5  # ... and by this many noise sigmas (per frame)
# (the shell-level box grows with the noise beyond that level, up to 2x)
CLIP_LO, CLIP_HI = -0.5, 1.5

A_REFRESH_FRAMES = 8  # the local shell-level map is recomputed at least this often
A_BOX_MARGIN = 4  # px: the map is valid this far beyond the dilated orifice's box
ALLOWED_MARGIN_FRAC = 0.2  # the orifice may grow by this fraction of its radius (+4 px)

STATUS_OK, STATUS_CLOSED, STATUS_UNREADABLE = 0, 1, 2


def _cv2():
    import cv2

    return cv2


# --------------------------------------------------------------------------- helpers
def normconv(
    img: np.ndarray, weight: np.ndarray, sigma: float, fallback: np.ndarray | float
) -> np.ndarray:
    """Gaussian normalised convolution: local weighted mean of ``img`` (float32)."""
    cv2 = _cv2()
    w = weight.astype(np.float32)
    num = cv2.GaussianBlur(img * w, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    den = cv2.GaussianBlur(w, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    out = np.empty_like(num)
    good = den > 1e-4
    np.divide(num, den, out=out, where=good)
    fb = np.broadcast_to(np.asarray(fallback, np.float32), out.shape)
    out[~good] = fb[~good]
    return out


def fill_holes(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """Fill the holes of a uint8 0/1 mask; returns (filled, number of components)."""
    cv2 = _cv2()
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    filled = np.zeros_like(mask)
    if contours:
        cv2.drawContours(filled, contours, -1, 1, thickness=-1)
    return filled, len(contours)


def otsu(values: np.ndarray) -> tuple[float, float]:
    """Otsu threshold of float values and its effectiveness ``eta = var_between / var``."""
    v = np.asarray(values, np.float64).ravel()
    lo, hi = np.percentile(v, [0.1, 99.9])
    if hi <= lo:
        return float(lo), 0.0
    hist, edges = np.histogram(np.clip(v, lo, hi), bins=256, range=(lo, hi))
    p = hist / hist.sum()
    mids = 0.5 * (edges[:-1] + edges[1:])
    w0 = np.cumsum(p)
    m = np.cumsum(p * mids)
    mt = m[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        sb = (mt * w0 - m) ** 2 / (w0 * (1 - w0))
    sb = np.nan_to_num(sb)
    k = int(np.argmax(sb))
    var = float(np.sum(p * (mids - mt) ** 2))
    return float(edges[k + 1]), float(sb[k] / var) if var > 0 else 0.0


# --------------------------------------------------------------------------- detection
@dataclass
class Detection:
    mask: np.ndarray  # uint8 (frame-sized), filled orifice mask
    polarity: str  # "bright" | "dark"
    centre: tuple[float, float]  # (x, y) px
    r_eq: float  # radius of the equal-area disc, px


def _candidates(region: np.ndarray, inside: np.ndarray, thr: float):
    """Components of both polarities that lie inside ``inside`` without touching its edge."""
    cv2 = _cv2()
    out = []
    edge = inside & ~cv2.erode(inside.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    H, W = region.shape
    border = np.zeros_like(inside)
    border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
    edge |= border & inside
    for pol, binary in (("bright", region > thr), ("dark", region < thr)):
        b = (binary & inside).astype(np.uint8)
        n, lab, stats, cent = cv2.connectedComponentsWithStats(b, connectivity=8)
        touching = set(np.unique(lab[edge]).tolist())
        for k in range(1, n):
            area = stats[k, cv2.CC_STAT_AREA]
            if area < 20 or k in touching:
                continue
            comp = (lab == k).astype(np.uint8)
            filled, _ = fill_holes(comp)
            fa = int(filled.sum())
            solidity = area / fa
            if solidity < 0.85:
                continue
            d = np.hypot(cent[k, 0] - W / 2, cent[k, 1] - H / 2) / np.hypot(W / 2, H / 2)
            score = fa * (1 - 0.8 * d)
            out.append((score, pol, filled))
    return out


def detect_orifice(frame: np.ndarray, polarity: str = "auto") -> Detection | None:
    """Find the orifice in one (open) frame: polarity, filled mask, centre, size.

    Hierarchical Otsu: split the frame, keep the best compact component that does not
    touch the frame (or the enclosing region's) edge, and split again inside it while the
    split is strongly bimodal (a tube disc containing the shell containing the orifice).
    """
    cv2 = _cv2()
    g = cv2.GaussianBlur(frame.astype(np.float32), (0, 0), 1.5)
    inside = np.ones(g.shape, bool)
    best = None
    for _level in range(4):
        vals = g[inside]
        thr, eta = otsu(vals)
        if best is not None and eta < 0.85:
            break
        cands = _candidates(g, inside, thr)
        if polarity != "auto":
            cands = [c for c in cands if c[1] == polarity]
        if not cands:
            break
        cands.sort(key=lambda c: -c[0])
        _, pol, filled = cands[0]
        if best is not None and filled.sum() > 0.98 * best[1].sum():
            break
        best = (pol, filled)
        inside = filled.astype(bool)
    if best is None:
        return None
    pol, filled = best
    m = cv2.moments(filled, binaryImage=True)
    cx, cy = m["m10"] / m["m00"], m["m01"] / m["m00"]
    return Detection(
        mask=filled, polarity=pol, centre=(cx, cy), r_eq=float(np.sqrt(m["m00"] / np.pi))
    )


def cut_by_frame_edge(frame: np.ndarray, polarity: str = "auto") -> str | None:
    """When no orifice is found: is there one cut by the frame's edge? Returns the side
    ("left", "top", "right", "bottom") of a compact component (either polarity, or the
    given one) that touches exactly one side and covers 0.05-25% of the frame, else None.
    """
    cv2 = _cv2()
    g = cv2.GaussianBlur(frame.astype(np.float32), (0, 0), 1.5)
    thr, eta = otsu(g)
    if eta < 0.5:
        return None
    H, W = g.shape
    best = None
    for pol, binary in (("bright", g > thr), ("dark", g < thr)):
        if polarity != "auto" and pol != polarity:
            continue
        n, lab, stats, _ = cv2.connectedComponentsWithStats(binary.astype(np.uint8), 8)
        for k in range(1, n):
            x, y, w, h, a = stats[k]
            if not 0.0005 * H * W <= a <= 0.25 * H * W:
                continue
            sides = [
                s
                for s, t in (
                    ("left", x == 0),
                    ("top", y == 0),
                    ("right", x + w == W),
                    ("bottom", y + h == H),
                )
                if t
            ]
            if len(sides) == 1 and (best is None or a > best[0]):
                best = (a, sides[0])
    return None if best is None else best[1]


# --------------------------------------------------------------------------- model
@dataclass
class LevelModel:
    """Reference levels on the ROI grid, built once from the reference frame."""

    shell_ref: np.ndarray  # float32 (h, w): shell level (extrapolated under the orifice)
    orif_ref: np.ndarray  # float32 (h, w): orifice level (extrapolated a bit outward)
    inv_contrast: np.ndarray  # float32 1 / (orif_ref - shell_ref)
    allowed: np.ndarray  # uint8 where the orifice may be
    gain_idx: np.ndarray  # flat indices (ROI) of always-shell pixels
    gain_ref: float
    contrast: float  # typical |O - A| (grey levels)
    band_px: int
    polarity: str
    shell_seen: np.ndarray | None = None  # uint8: shell pixels seen in the reference
    core_ref: np.ndarray | None = None  # uint8: the reference orifice core (level gain)
    shell_median: float = 0.0  # median shell level of the reference
    shell_coarse: np.ndarray | None = None  # smooth shell level (glare flag)
    gain_ref_vals: np.ndarray | None = None  # reference values of the gain pixels
    edge_sigma_px: float = float("nan")  # measured edge blur (Gaussian sigma, px)
    frame_edges: tuple[bool, bool, bool, bool] = (False, False, False, False)
    # which ROI sides (left, top, right, bottom) are the frame's edges
    noise_grey: float = float("nan")  # sensor noise of the reference's shell (grey levels)

    @property
    def shape(self):
        return self.shell_ref.shape


def shell_map(
    f: np.ndarray, shell_px: np.ndarray, r_eq: float, fallback: float, fine_sigma: float = 2.0
) -> np.ndarray:
    """Shell level keeping local structure: a fine normalised convolution (``fine_sigma``)
    where shell pixels are near, blended into a coarse one (``max(4, r_eq / 2)``) that
    extrapolates under the orifice. A glare spot or a texture on the visible shell is
    kept (the coarse map alone smooths a 20 px glare peak away)."""
    coarse = normconv(f, shell_px, max(4.0, 0.5 * r_eq), fallback)
    cv2 = _cv2()
    w = shell_px.astype(np.float32)
    num = cv2.GaussianBlur(f * w, (0, 0), fine_sigma, borderType=cv2.BORDER_REPLICATE)
    den = cv2.GaussianBlur(w, (0, 0), fine_sigma, borderType=cv2.BORDER_REPLICATE)
    fine = np.divide(num, np.maximum(den, 1e-6))
    a = np.clip(den / 0.05, 0.0, 1.0)
    w1 = cv2.GaussianBlur(w, (5, 5), 1.0)
    f1 = cv2.GaussianBlur(f * w, (5, 5), 1.0) / np.maximum(w1, 1e-3)
    out = np.where(shell_px, f1, a * fine + (1 - a) * coarse)
    return out.astype(np.float32)


def edge_sigma(frame_roi: np.ndarray, mask_roi: np.ndarray, polarity: str) -> float:
    """Gaussian blur sigma (px) of the orifice edge in the reference frame.

    A Gaussian-blurred step of height ``dI`` has its steepest gradient ``dI /
    (sqrt(2 pi) sigma)`` on the edge: along the mask's boundary, the local step (shell
    and orifice levels: normalised convolutions of the pixels 3+ px outside / inside)
    over the largest gradient magnitude within 1 px, median over the boundary (robust to
    glare, texture and tracers on part of it); the 1 px pre-smoothing against noise and
    the pixel's box (1/12 px²) come off in quadrature. (A count of the partly covered
    pixels per unit edge length, used first, read 3 px on a 16 px orifice with a glare
    spot beside it.)"""
    cv2 = _cv2()
    f = cv2.GaussianBlur(frame_roi.astype(np.float32), (0, 0), 1.0)
    k = np.ones((7, 7), np.uint8)
    dil = cv2.dilate(mask_roi, k).astype(bool)
    ero = cv2.erode(mask_roi, k).astype(bool)
    if ero.sum() < 10 or (~dil).sum() < 20:
        return float("nan")
    a = normconv(f, ~dil, 4.0, float(np.median(f[~dil])))
    o = normconv(f, ero, 4.0, float(np.median(f[ero])))
    gy, gx = np.gradient(f)
    gm = cv2.dilate(np.hypot(gx, gy).astype(np.float32), np.ones((3, 3), np.uint8))
    edge = mask_roi.astype(bool) & ~cv2.erode(mask_roi, np.ones((3, 3), np.uint8)).astype(bool)
    if edge.sum() < 10:
        return float("nan")
    with np.errstate(divide="ignore", invalid="ignore"):
        st = np.abs(o - a)[edge] / (np.sqrt(2 * np.pi) * gm[edge])
    st = st[np.isfinite(st)]
    if st.size < 10:
        return float("nan")
    s_tot = float(np.median(st))
    # central differences spread the peak like a further ~1/3 px² (calibrated on the
    # battery's renders: blur 0.7-2.6 px recovered within ~0.1 px)
    return float(np.sqrt(max(s_tot**2 - 1.0 - 1.0 / 12.0 - 1.0 / 3.0, 0.0)))


def band_for_sigma(sigma: float, band_px: int) -> int:
    """Edge band half-width: at least ``band_px`` and 2.5 sigma of the measured blur
    (+ 0.5 px)."""
    if not np.isfinite(sigma):
        return band_px
    return int(max(band_px, np.ceil(2.5 * sigma + 0.5)))


def build_model(
    frame_roi: np.ndarray,
    mask_roi: np.ndarray,
    *,
    band_px: int = 3,
    polarity: str,
    frame_edges=(False, False, False, False),
    edge_sigma_px: float = float("nan"),
) -> LevelModel:
    """Level maps from the reference frame crop and its (filled) orifice mask."""
    cv2 = _cv2()
    f = frame_roi.astype(np.float32)
    b = band_px
    k_in = np.ones((2 * b + 3, 2 * b + 3), np.uint8)
    dil = cv2.dilate(mask_roi, k_in).astype(bool)
    ero = cv2.erode(mask_roi, k_in).astype(bool)
    r_eq = np.sqrt(max(mask_roi.sum(), 1) / np.pi)
    shell_px = ~dil
    m_s = float(np.median(f[shell_px])) if shell_px.any() else float(np.median(f))
    core = ero if ero.sum() >= 10 else mask_roi.astype(bool)
    m_o = float(np.median(f[core]))
    # exclude tracers / specks from the interior estimate
    c_in = (f - m_s) / (m_o - m_s if m_o != m_s else 1.0)
    core = core & (c_in > 0.6) & (c_in < 1.4)
    if core.sum() < 5:
        core = ero if ero.any() else mask_roi.astype(bool)
    # shell pixels without tracers / specks (beyond the shell level, away from the orifice)
    shell_ok = shell_px & (c_in > TRACER_LEVEL)
    shell_ok = shell_ok & ~cv2.dilate(
        (shell_px & ~shell_ok).astype(np.uint8), np.ones((5, 5), np.uint8)
    ).astype(bool)
    if shell_ok.sum() < 0.5 * shell_px.sum():
        shell_ok = shell_px
    shell_ref = shell_map(f, shell_ok, r_eq, m_s)
    # smooth shell level (the glare flag's reference): coarse, robust to bright spots
    med = cv2.medianBlur(
        np.clip(f, 0, 65535).astype(np.uint16) if f.max() > 255 else f.astype(np.uint8), 5
    ).astype(np.float32)
    shell_coarse = normconv(med, shell_ok, max(8.0, 0.5 * r_eq), m_s)
    orif_ref = normconv(f, core, 8.0, m_o)
    contrast = orif_ref - shell_ref
    sgn = 1.0 if polarity == "bright" else -1.0
    # guard against a vanishing or inverted local contrast
    floor = 0.25 * abs(m_o - m_s)
    contrast = np.where(sgn * contrast < floor, sgn * floor, contrast).astype(np.float32)
    orif_ref = (shell_ref + contrast).astype(np.float32)
    margin = int(round(ALLOWED_MARGIN_FRAC * r_eq + 4))
    allowed = cv2.dilate(
        mask_roi, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1, 2 * margin + 1))
    )
    always_shell = ~allowed.astype(bool) & ~dil & shell_ok
    idx = np.flatnonzero(always_shell.ravel())
    if idx.size < 50:
        idx = np.flatnonzero(shell_px.ravel())
    if idx.size > 1500:
        idx = idx[:: idx.size // 1500]
    gain_ref = float(f.ravel()[idx].mean()) if idx.size else 1.0
    core_u8 = (core & ero).astype(np.uint8)
    # sensor noise: MAD of the horizontal differences of neighbouring shell pixels / sqrt 2
    pair = shell_ok[:, 1:] & shell_ok[:, :-1]
    dx = np.abs(np.diff(f, axis=1))[pair]
    noise = float(1.4826 * np.median(dx) / np.sqrt(2.0)) if dx.size >= 100 else float("nan")
    return LevelModel(
        shell_ref=shell_ref,
        orif_ref=orif_ref,
        inv_contrast=(1.0 / contrast).astype(np.float32),
        allowed=allowed,
        gain_idx=idx,
        gain_ref=gain_ref,
        contrast=abs(m_o - m_s),
        band_px=b,
        polarity=polarity,
        shell_seen=shell_ok.astype(np.uint8),
        core_ref=core_u8,
        shell_median=m_s,
        shell_coarse=shell_coarse,
        gain_ref_vals=f.ravel()[idx].astype(np.float32),
        edge_sigma_px=edge_sigma_px,
        frame_edges=tuple(bool(e) for e in frame_edges),
        noise_grey=noise,
    )


# per-frame quality flags (bits of FrameResult.flags; CF flag_masks in /video/quality)
FLAG_FRAME_EDGE = 1  # the orifice touches the frame's edge (cut: area not reliable)
FLAG_ROI_EDGE = 2  # the orifice reaches the ROI's edge or the rim of the region
#                          where it may be (it moved / grew out: area cut)
FLAG_SATURATED = 4  # saturated pixels in the edge band or the shell that sets its level
FLAG_GLARE = 8  # the shell beside the edge is much brighter / darker (glare)
FLAG_LOW_CONTRAST = 16  # low orifice-shell contrast on part of the edge band
FLAG_REJECTED = 32  # many separate components rejected (false detections)
FLAG_LEVEL_EXTRAPOLATED = 64  # orifice level extrapolated > 2% (no orifice core, drift)
FLAG_OBJECT = 128  # tracers / bubbles on the edge band (in-painted, or a blob on a slit)
FLAG_NAMES = {
    FLAG_FRAME_EDGE: "orifice_touches_frame_edge",
    FLAG_ROI_EDGE: "orifice_leaves_roi",
    FLAG_SATURATED: "saturation_in_edge_band",
    FLAG_GLARE: "glare_in_edge_band",
    FLAG_LOW_CONTRAST: "low_edge_contrast",
    FLAG_REJECTED: "many_rejected_components",
    FLAG_LEVEL_EXTRAPOLATED: "orifice_level_extrapolated",
    FLAG_OBJECT: "object_on_edge",
}

LEARN_EVERY = 1  # frames between shell-model updates (unless the area moves)
LEARN_RATE = 0.25  # update rate of the per-pixel shell level from shell pixels
LEARN_MAX_C = 0.85  # only pixels below this smoothed coverage (not seeds), not
#                          tracers (below TRACER_LEVEL) nor their 2 px halo update B
LEARN_REACH_SIG = 2.5  # learning exclusion around the seeds: this x sigma ...
LEARN_REACH_PX = 2.0  # ... + this (px)
GROW_LEVEL = 0.2  # detection: above this near a seed
SEED_LEVEL = 0.85  # detection seeds: rough coverage above this ...
RIDGE_LEVEL = 0.12  # ... or a thin ridge (top-hat) above this
RIDGE_SIGMA = 1.9  # px: under stronger blur ridge crests below GROW_LEVEL are in the
#                          mask, the ridge levels scaled as 1 / sigma (faint arms)
# the shell level of unseen pixels: a first-order (plane) extrapolation
# The extrapolation runs on a 2x coarser grid (4x fewer pixels) and always covers all
# unseen pixels, whenever shell is newly seen (only near the new ones: the unseen
# estimates go stale, +0.1 % RMS on the slit frames of the bright MJPG test scene; only
# within the measurement window: see docs/video-analysis.md, tried and dropped).
EXTRAP_SIGMA = 3.0  # px: not-yet-seen shell pixels take their seen neighbours' level
RATIO_T = 5.0  # ... and whose slope is this many standard errors (tracers in
#                          the core scatter the ratio: no noise-driven trend)
RATIO_TREND = 0.01  # relative change of the ratio over the window that is a trend
RATIO_FIT_N = 60  # frames with an orifice core whose level trend is extrapolated
RATIO_FLAG = 0.02  # extrapolated orifice level this far from the last measured: flag
REJECT_FLAG_N = 3  # rejected components in a frame that raise FLAG_REJECTED
OBJECT_FLAG_FRAC = 0.03  # in-painted object pixels on the band / area that raise
#                          FLAG_OBJECT (their coverage is the previous frame's: the
#                          error grew as ~0.1-0.2 x this fraction, battery tracers_big)
WIDE_FLAG_RUN = 3  # consecutive frames with a blob wider than the band on an orifice
#                          without core that raise FLAG_OBJECT (the battery's clean
#                          closures pass through that width in 1-2 frames)
OPEN_CORE_FRAC = 0.02  # an orifice with a core (filled mask eroded by band + 2) of at
#                          least this fraction of the reference's and 50 px is one region:
#                          separate components dropped (a valve pinches into separate
#                          channels only as a slit, without core; a bubble left behind by
#                          the collapsing edge at S = 33 % S0, core 18 % of the
#                          reference's, was kept as a component through the slit: +37 %,
#                          battery bubbles seed 424218)
BUMP_RADIUS_PX = 6  # a bump of the open outline: what an opening by a disc of this
#                          radius removes (a bubble or particle of radius <= ~5 px merged
#                          with the edge); at most r_eq / 3. Cut off the mask (the band
#                          follows the smooth outline): open-frame area RMS of the
#                          battery's bubbles 2.28 -> 1.67 % over 8 seeds
BUMP_CORE_FRAC = 0.75  # bumps are looked for while the core is at least this fraction
#                          of the reference's; a cut bump stays out of the shell learning
#                          (cut pixels learned as shell cascaded to -0.7 % on the slit of
#                          battery size_1024 seed 424201, r0 ~150 px: corners of the
#                          collapse at S = 80 % S0 were cut)
BUMP_MIN_PX = 10  # ... in pieces of at least this many pixels (not the staircase of
#                          the pixelated outline: pieces of 1-3 px, 8 once on the clean
#                          battery scenes; a 3x3 opening of the pieces, tried first, also
#                          removed the thin outer cap of a bubble merged broadly with the
#                          edge: +1.3 % unflagged, bubbles seed 424218)
BUMP_FLAG_FRAC = 0.0025  # ... and together more than this fraction of the orifice
#                          (at least BUMP_MIN_PX + 2): FLAG_OBJECT
LEARN_THREAD = True  # update the shell model in a worker thread beside the frame's rest
LEARN_THREAD_MIN_PX = 60000  # ... on ROIs of at least this many pixels (at 176x175
#                          no gain: the Python part of the calls holds the GIL)
WINDOW_MOVE_FRAC = 0.3  # motion margin of the measurement window (x the radius; 0.15:
#                          texture_strong and tracers seed 2 of the battery changed)
# closed frames are measured (and learned) on the whole ROI: learning on a window there
# left the last slit frames of the next closure -14 % off on a repeated video


@dataclass
class EdgeStats:
    """The edge band of one measured frame, for the area uncertainty
    (:mod:`valvectl.video.uncertainty`): per band pixel its flat ROI index ``idx``, the
    coverage ``c`` as summed (clipped to [CLIP_LO, CLIP_HI]), the level difference ``d`` =
    O - A (signed, floored) it was divided by, the number ``n_shell`` of shell pixels in
    its local shell level's box, and ``seen``: 1 where the shell model B there was
    learned from a shell pixel seen before this frame, 0 where it is extrapolated;
    ``half``: the box's half-width (px); ``objects``: 1 on the band pixels of in-painted
    objects (tracers, bubbles: their coverage is the previous frame's), or None."""

    idx: np.ndarray
    c: np.ndarray
    d: np.ndarray
    n_shell: np.ndarray
    seen: np.ndarray
    half: int
    objects: np.ndarray | None = None


@dataclass
class FrameResult:
    area: float  # px² (NaN if unreadable)
    status: int
    reason: str
    n_components: int
    cov: np.ndarray | None  # float32 coverage map (ROI) or None if unreadable
    mask: np.ndarray | None  # uint8 filled detection mask
    bbox: tuple[int, int, int, int] | None = None  # (x, y, w, h) holding all cov != 0
    flags: int = 0  # FLAG_* bits
    edge: EdgeStats | None = None  # the band's pixels (open frames; uncertainty.py)
    # cov and mask are the Segmenter's buffers: valid until its next-but-one call (copy
    # them to keep them; shared zero maps for closed frames: read-only)


class Segmenter:
    """Per-frame coverage measurement with a :class:`LevelModel` and a shell model that
    follows the recording.

    Levels: the shell level is ``g_s * B`` with ``g_s`` the gain of the always-shell
    pixels (flicker, exposure and shell drift) and ``B`` a per-pixel shell map that starts
    from the reference (:func:`shell_map`: local structure such as glare and texture
    kept) and is *learned* from every frame's shell pixels (outside the orifice's band,
    not tracers, close to the current shell level), so a glare spot or texture that the
    closing shell uncovers is known once seen; pixels not yet seen take the level of
    their seen neighbours (normalised convolution, ``EXTRAP_SIGMA``). The orifice level
    is ``g_o * O_ref``, ``g_o`` the gain of the orifice core (the backlight may drift
    separately from the shell), held while the orifice has no core (a slit).

    Per frame: detection ``c_rough > DETECT_LEVEL`` against these levels, holes filled,
    separate components kept only when they overlap the previous orifice and reach the
    orifice level somewhere (a glare or noise fragment does not); band = dilation minus
    erosion by ``band_px``; local shell level at a band pixel
    ``A = g_s (B + box mean of (I/g_s - B) over the shell pixels near it)``; linear
    coverage ``(I - A)/(g_o O_ref - A)`` in the band.

    All of it on a window around the previous orifice (its box grown by the operations'
    reach ``wedge`` and a motion margin ``wmove``), measured again on the whole ROI when
    the orifice comes within ``wedge`` of a window edge inside the ROI; ``n_full`` counts
    those frames. The result's ``cov`` and ``mask`` are reused buffers (see
    :class:`FrameResult`).
    """

    def __init__(self, model: LevelModel):
        cv2 = _cv2()
        self.cv2 = cv2
        self.m = model
        b = model.band_px
        self.kb = np.ones((2 * b + 1, 2 * b + 1), np.uint8)
        self.kl = np.ones((2 * b + 5, 2 * b + 5), np.uint8)  # learning exclusion: b + 2
        self.k1 = np.ones((3, 3), np.uint8)  # tracer halo (blur): 1 px
        sig0 = model.edge_sigma_px if np.isfinite(model.edge_sigma_px) else 1.0
        kr = max(5, 2 * int(np.ceil(2.0 * sig0)) + 1)  # ridge top-hat: wider than a slit
        self.kr = np.ones((kr, kr), np.uint8)
        # ridge test under strong blur: a slit arm of width w has its blurred peak at
        # ~w / (2.5 sigma): the levels scale down as 1 / sigma beyond RIDGE_SIGMA px
        # (the smoothing grows with sigma / 2 against the sensor noise)
        self.ridge_k = min(1.0, RIDGE_SIGMA / sig0)
        self.ridge_s = max(0.8, 0.5 * sig0) if self.ridge_k < 1.0 else 0.8
        sig = model.edge_sigma_px if np.isfinite(model.edge_sigma_px) else 1.0
        self.grow = int(np.ceil(2.0 * sig + 1.0))  # detection grows this far from seeds
        # learning: this far from seeds (also the width a slit hides, video.uncertainty)
        self.learn_reach = rs = int(np.ceil(LEARN_REACH_SIG * sig + LEARN_REACH_PX))
        self.ks = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * rs + 1, 2 * rs + 1))
        self.kg = cv2.getStructuringElement(
            cv2.MORPH_ELLIPSE, (2 * self.grow + 1, 2 * self.grow + 1)
        )
        # tracers' blur halo, excluded from the shell level: 2 px
        self.k2 = np.ones((5, 5), np.uint8)
        self.half = b + 2
        self.h, self.w = model.shape
        self.sgn = 1.0 if model.polarity == "bright" else -1.0
        self.cmp_in = cv2.CMP_GT if self.sgn > 0 else cv2.CMP_LT
        self.cmp_out = cv2.CMP_LT if self.sgn > 0 else cv2.CMP_GT
        self.allowed = (model.allowed > 0).astype(np.uint8)
        self.gain_mask = np.zeros(model.shape, np.uint8)
        self.gain_mask.ravel()[model.gain_idx] = 1
        self._gain_refv = None
        if model.gain_ref_vals is not None and model.gain_ref_vals.size == model.gain_idx.size:
            self._gain_refv = np.maximum(model.gain_ref_vals.astype(np.float32), 1e-3)
        self.one = np.ones(model.shape, np.uint8)
        self.box = (2 * self.half + 1, 2 * self.half + 1)
        self.floor = 0.25 * model.contrast
        # per-frame tracer test: beyond the shell level by TRACER_LEVEL, and by
        # TRACER_NOISE_K noise sigmas (at 11 grey levels of noise -0.2 took ~1 % of the
        # shell pixels for tracers: their halos out of the shell level biased it)
        nz = model.noise_grey / max(model.contrast, 1e-9)
        self.tracer_lv = TRACER_LEVEL
        if np.isfinite(nz):
            self.tracer_lv = min(TRACER_LEVEL, -TRACER_NOISE_K * nz)
            # the shell-level box grows with the noise beyond that (its mean's noise
            # held at that of ~5.7 grey levels on a 129 contrast), up to twice
            k_box = min(2.0, max(1.0, TRACER_NOISE_K * nz / -TRACER_LEVEL))
            self.half = int(np.ceil(self.half * k_box))
            self.box = (2 * self.half + 1, 2 * self.half + 1)
        self._zeros = np.zeros(model.shape, np.float32)
        self._zmask = np.zeros(model.shape, np.uint8)
        self._bufs = [[None, None, None], [None, None, None]]  # (cov, mask, window)
        self._ibuf = 0
        self.prev_cov: np.ndarray | None = None  # coverage of the previous measured frame
        self.prev_mask: np.ndarray | None = None  # the last measured orifice
        # per pixel, the orifice mask of the last frame in which the pixel was clear of
        # tracers (:meth:`_remember_mask`); _mem_win None: zero everywhere
        self._mem_mask: np.ndarray | None = None
        self._mem_win: tuple | None = None
        self._prev_open = False  # the previous frame had an orifice
        # shell model (per unit shell gain) and where it was seen
        self.B = model.shell_ref.copy()
        self.seen = (
            model.shell_seen.copy()
            if model.shell_seen is not None
            else np.zeros(model.shape, np.uint8)
        )
        self.g_ratio = 1.0  # g_o / g_s, measured on the orifice core
        self._n = 0  # frames seen
        self._hist: list = []  # (frame count, ratio) of the last frames with a core
        self._fit = None
        self._trend = None
        self._nc_k = None
        self._learn_n, self._learn_area = -LEARN_EVERY, -1.0
        self._n_learn = 0
        # the reference's edge band and interior: the plane through the seen shell
        # (follows gradients and a glare spot's slope better than the blended maps)
        self._extrapolate()
        self._core0 = None  # core size in the first frame (the reference)
        # bumps of the open outline (:meth:`_bumps`): the reference orifice's radius from
        # the region where it may be (its mask grown by ALLOWED_MARGIN_FRAC r + 4 px)
        r_ref = np.sqrt(max(int(np.count_nonzero(model.allowed)), 1) / np.pi)
        r_ref = (r_ref - 4) / (1 + ALLOWED_MARGIN_FRAC)
        rb = int(max(2, min(BUMP_RADIUS_PX, r_ref / 3)))
        self.k_bump = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * rb + 1, 2 * rb + 1))
        self._rb = rb
        dc = np.abs(model.orif_ref - model.shell_ref)
        self._inv_c = (1.0 / np.where(dc > self.floor, dc, self.floor)).astype(np.float32)
        self._sinv_c = (self.sgn * self._inv_c).astype(np.float32)
        # the measurement window: the previous orifice's box grown by the reach of the
        # per-frame operations on it (A's box, the tracer halo, the detection's blur,
        # opening and growth) and by a motion margin; a frame whose orifice comes closer
        # to the window's edge is measured again on the whole ROI
        self.wedge = max(2 * b + 6, self.grow + kr + 4, b + self.half + 4)
        r_al = np.sqrt(max(int(np.count_nonzero(model.allowed)), 1) / np.pi)
        self.wmove = max(4, int(np.ceil(WINDOW_MOVE_FRAC * r_al)))
        self._pbox = None  # box (x, y, w, h) of the previous frame's orifice
        self.n_full = 0  # frames measured again on the whole ROI
        self._wide_run = 0  # consecutive frames with a blob wider than the band, no core
        self._slit_scene = 0  # glare / saturation flags held through a slit phase
        self._seeds = None  # detection seeds of the last frame (window), and their box
        self._seeds_box = None
        self._executor = None  # the shell model's update thread (LEARN_THREAD)
        self._fut = None
        self._B_before = None  # B before the running update (restored if it fails)
        self.ratio_extrapolated = 0.0  # |extrapolated - last measured ratio|
        edges = model.frame_edges
        self.edge_px = np.zeros(model.shape, np.uint8)
        self.roi_px = np.zeros(model.shape, np.uint8)
        self.roi_px[0, :] = self.roi_px[-1, :] = self.roi_px[:, 0] = self.roi_px[:, -1] = 1
        if edges[0]:
            self.edge_px[:, 0] = 1
        if edges[1]:
            self.edge_px[0, :] = 1
        if edges[2]:
            self.edge_px[:, -1] = 1
        if edges[3]:
            self.edge_px[-1, :] = 1
        self.roi_px = cv2.subtract(self.roi_px, self.edge_px)
        # the rim of the region where the orifice may be (the reference orifice grown by
        # ALLOWED_MARGIN_FRAC): an orifice reaching it is cut there
        rim = cv2.subtract(self.allowed, cv2.erode(self.allowed, np.ones((3, 3), np.uint8)))
        self.roi_px = cv2.subtract(cv2.bitwise_or(self.roi_px, rim), self.edge_px)

    def _ratio(self) -> float:
        """g_o / g_s for this frame: measured on the previous frame's core, or, while the
        orifice has no core (a slit), the linear trend of the last measured ratios (the
        backlight and the shell may drift apart; flicker moves both)."""
        self.ratio_extrapolated = 0.0
        if not self._hist or self._hist[-1][0] == self._n - 1:
            return self.g_ratio
        if self._fit is None:
            self._fit = (0.0, self.g_ratio)
            self._trend = None
            if len(self._hist) >= 10:
                n, r = np.asarray(self._hist, float).T
                fit = np.polyfit(n - n[-1], r, 1)
                self._trend = fit
                # a trend only when the ratio moved > RATIO_TREND over the window and the
                # slope is significant (no drift: hold the mean of the last 10, not a
                # noise-driven slope)
                x = n - n[-1]
                res = r - (fit[1] + fit[0] * x)
                se = np.sqrt(
                    np.sum(res**2) / max(len(r) - 2, 1) / max(np.sum((x - x.mean()) ** 2), 1e-12)
                )
                if (
                    abs(fit[0] * (n[-1] - n[0])) > RATIO_TREND * abs(fit[1])
                    and abs(fit[0]) > RATIO_T * se
                ):
                    self._fit = fit
                else:
                    self._fit = (0.0, float(np.mean(r[-10:])))
        slope, icpt = self._fit
        gap = self._n - self._hist[-1][0]
        ratio = float(icpt + slope * gap)
        # flagged when the level used may be off by > RATIO_FLAG: extrapolated that far,
        # or held while the (sub-threshold) trend would have moved it that far
        dev = abs(ratio - self.g_ratio)
        if self._trend is not None:
            dev = max(dev, abs(float(self._trend[1] + self._trend[0] * gap) - ratio))
        self.ratio_extrapolated = dev / max(abs(self.g_ratio), 1e-9)
        return ratio

    def gain(self, f: np.ndarray) -> float:
        """Shell gain: the always-shell pixels against the reference, those within 5 %
        of the median ratio only (tracers crossing them moved the plain mean by 1-2 %
        with 35 tracers, and the orifice/shell ratio with it)."""
        refv = self._gain_refv
        if refv is None:
            return self.cv2.mean(f, mask=self.gain_mask)[0] / self.m.gain_ref
        v = f.ravel().take(self.m.gain_idx).astype(np.float32)  # take: ~2x a fancy index
        q = v / refv
        # the median (as np.median: the mean of the two middle values), by a partition
        k = q.size // 2
        if q.size % 2:
            med = float(np.partition(q, k)[k])
        else:
            med = float(np.mean(np.partition(q, (k - 1, k))[k - 1 : k + 1]))
        keep = np.abs(q - med) < 0.05 * max(abs(med), 1e-6)
        if np.count_nonzero(keep) < 0.5 * q.size:
            return float(v.sum() / refv.sum())
        return float(v[keep].sum() / refv[keep].sum())

    def _keep_components(self, filled: np.ndarray, win: tuple) -> tuple[np.ndarray, int, int]:
        """Separate openings must overlap the previous frame's orifice (not its dilation:
        leak channels pinch off the orifice; a particle that looks like the opening
        appears from nowhere; a fragment of glare or noise at the detection level beside
        the edge, once kept through a dilated overlap, sustained itself). The largest
        component is always kept. Arrays on the window ``win`` (x0, y0, x1, y1) of the ROI.
        Returns (mask, n kept, n rejected)."""
        cv2 = self.cv2
        n, lab, stats, _ = cv2.connectedComponentsWithStats(filled, connectivity=8)
        if n <= 2:
            return filled, n - 1, 0
        keep = np.zeros(n, bool)
        x0, y0, x1, y1 = win
        if self._prev_open:
            keep[np.unique(lab[self.prev_mask[y0:y1, x0:x1] > 0])] = True
        keep[0] = False
        big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        keep[big] = True
        n_keep = int(keep.sum())
        if n_keep == n - 1:
            return filled, n_keep, 0
        return keep[lab].astype(np.uint8), n_keep, n - 1 - n_keep

    def _hidden(self, ero: np.ndarray, tracer: np.ndarray, win: tuple) -> int:
        """Tracer pixels (opened by 3x3: objects, not noise) over the orifice as last
        seen clear of tracers, outside this frame's core ``ero`` (where the coverage is
        1 whatever crosses it): orifice edge hidden by a tracer, its coverage a guess.
        Counted like the band's in-painted pixels (OBJECT_FLAG_FRAC), but from the
        memory: a slow tracer resting on a slit arm's tip takes the previous frame's
        coverage, its own in-painting, so the tip is eaten frame after frame (-10 %),
        and the band's in-painted pixels, found from the first detection (without the
        tip), were too few to flag it (battery tracers_big). Window arrays; 0 without
        a memory."""
        if self._mem_win is None:
            return 0
        cv2 = self.cv2
        x0, y0, x1, y1 = win
        obj = cv2.morphologyEx(cv2.compare(tracer, 0, cv2.CMP_NE), cv2.MORPH_OPEN, self.k1)
        hid = cv2.bitwise_and(cv2.bitwise_and(obj, self._mem_mask[y0:y1, x0:x1]), 1 - ero)
        return cv2.countNonZero(hid)

    def _remember_mask(self, filled: np.ndarray, win: tuple, tracer: np.ndarray) -> None:
        """Update the memory of the orifice mask (:meth:`_hidden`) with this frame's
        ``filled`` (window ``win``) where the pixels are clear of ``tracer`` and its
        2 px halo; outside the window the mask is 0, and so is the memory."""
        cv2 = self.cv2
        x0, y0, x1, y1 = win
        wsl = (slice(y0, y1), slice(x0, x1))
        if self._mem_mask is None:
            self._mem_mask = np.zeros(self.m.shape, np.uint8)
        if self._mem_win is None:
            self._mem_mask[...] = 0
            self._mem_mask[wsl] = filled
        else:
            if self._mem_win != win:  # zero the previous window's part outside this one
                keep = self._mem_mask[wsl].copy()
                px0, py0, px1, py1 = self._mem_win
                self._mem_mask[py0:py1, px0:px1] = 0
                self._mem_mask[wsl] = keep
            clear = cv2.compare(cv2.dilate(tracer, self.k2), 0, cv2.CMP_EQ)
            cv2.copyTo(filled, clear, self._mem_mask[wsl])
        self._mem_win = win

    def _open_one_region(self, filled: np.ndarray, ncomp: int) -> tuple[np.ndarray, int]:
        """An orifice with a core is one region: when the largest component's core
        (eroded by band + 2) is at least OPEN_CORE_FRAC of the reference's (and 50 px),
        the other components are dropped (a bubble or particle that was merged with the
        edge and drifted off it, or that the collapsing edge left behind, overlaps the
        previous mask, and was kept by :meth:`_keep_components` frame after frame; a
        valve pinches into separate channels only as a slit, without core). Not applied
        without a reference core yet (the reference frame itself, or a lone frame): it
        may be taken anywhere on the collapse (``--frames`` starting mid-closure), where
        the cut took slit arms (-1 to -11 % on S_ref at S = 54-16 % S0). Arrays on the
        window."""
        cv2 = self.cv2
        if self._core0 is None:
            return filled, ncomp
        n, lab, stats, _ = cv2.connectedComponentsWithStats(filled, connectivity=8)
        if n <= 2:
            return filled, n - 1
        big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        main = (lab == big).astype(np.uint8)
        x, y, w, h = stats[big, :4]
        p = self.kl.shape[0]
        sub = (slice(max(y - p, 0), y + h + p), slice(max(x - p, 0), x + w + p))
        n_core = cv2.countNonZero(cv2.erode(main[sub], self.kl))
        if n_core < max(50, OPEN_CORE_FRAC * self._core0):
            return filled, ncomp
        return main, 1

    def _bumps(self, filled: np.ndarray) -> np.ndarray | None:
        """Bumps on the outline of an open orifice: what an opening by a disc of radius
        ``_rb`` (BUMP_RADIUS_PX, at most r / 3) removes from the mask, in pieces of at
        least BUMP_MIN_PX (not the staircase of the pixelated outline); None when there
        is none. A wide-open valve's outline is smooth on that
        scale (curvature radius ~ r); a bubble or particle of the orifice's brightness
        merged with the edge (on the shell it looks like orifice: no grey level tells it
        apart) is a bump of its own radius. ``filled``: the window's mask."""
        cv2 = self.cv2
        x, y, w, h = cv2.boundingRect(filled)
        p = self._rb + 2
        hh, ww = filled.shape
        sub = (slice(max(y - p, 0), min(y + h + p, hh)), slice(max(x - p, 0), min(x + w + p, ww)))
        f = filled[sub]
        res = cv2.subtract(f, cv2.morphologyEx(f, cv2.MORPH_OPEN, self.k_bump))
        if cv2.countNonZero(res) < BUMP_MIN_PX:
            return None
        n, lab, stats, _ = cv2.connectedComponentsWithStats(res, connectivity=8)
        keep = stats[:, cv2.CC_STAT_AREA] >= BUMP_MIN_PX
        keep[0] = False
        if not keep.any():
            return None
        out = np.zeros_like(filled)
        out[sub] = keep[lab].astype(np.uint8)
        return out

    def _cut_bumps(self, filled: np.ndarray) -> tuple[np.ndarray, int]:
        """On an open orifice (core >= BUMP_CORE_FRAC of the reference's), the bumps of
        its outline (:meth:`_bumps`) cut off the mask, so that the edge band follows
        the smooth outline and the bump's pixels beyond it count 0 (the part of a
        bubble over the orifice stays inside the outline). Not applied without a
        reference core yet (the reference frame, a lone frame: see
        :meth:`_open_one_region`). Returns (mask, bump pixels cut). The frame is
        flagged all the same: the edge under the bubble is a guess."""
        cv2 = self.cv2
        if self._core0 is None or (
            cv2.countNonZero(cv2.erode(filled, self.kl)) < BUMP_CORE_FRAC * self._core0
        ):
            return filled, 0  # no reference core yet (see the docstring), or not open
        bumps = self._bumps(filled)
        if bumps is None:
            return filled, 0
        return cv2.subtract(filled, bumps), cv2.countNonZero(bumps)

    def _detect(self, cr: np.ndarray, allowed: np.ndarray) -> np.ndarray:
        """Detection mask with hysteresis: pixels above DETECT_LEVEL within
        ``grow`` px of a seed; seeds = pixels above SEED_LEVEL, or on a thin ridge (white
        top-hat of the lightly smoothed coverage over a 5 px opening > RIDGE_LEVEL: a
        slit narrower than ~2 sigma of the blur, whose peak is below SEED_LEVEL). A broad
        plateau at the detection level (glare on the shell that the reference did not
        show) is neither: only its first ``grow`` px beside the orifice are kept, and
        those get their coverage from the local shell level. ``cr`` and ``allowed``: the
        window's."""
        cv2 = self.cv2
        det = cv2.bitwise_and(cv2.compare(cr, GROW_LEVEL, cv2.CMP_GT), allowed)
        self._seeds = np.zeros_like(det)
        self._seeds_box = None
        if not cv2.countNonZero(det):
            return det
        if self.ridge_k < 1.0:  # faint arms beyond the box of the detection level
            x, y, w, h = cv2.boundingRect(
                cv2.bitwise_and(
                    cv2.compare(cr, 0.5 * DETECT_LEVEL * self.ridge_k, cv2.CMP_GT), allowed
                )
            )
        else:
            x, y, w, h = cv2.boundingRect(det)
        p = self.grow + 3
        hh, ww = det.shape
        x0, y0 = max(x - p, 0), max(y - p, 0)
        x1, y1 = min(x + w + p, ww), min(y + h + p, hh)
        sub = (slice(y0, y1), slice(x0, x1))
        c = cr[sub]
        seeds = cv2.compare(c, SEED_LEVEL, cv2.CMP_GT)
        cs = cv2.GaussianBlur(c, (0, 0), self.ridge_s)
        th = cv2.subtract(cs, cv2.morphologyEx(cs, cv2.MORPH_OPEN, self.kr))
        ridge = cv2.bitwise_and(
            cv2.compare(th, RIDGE_LEVEL * self.ridge_k, cv2.CMP_GT),
            cv2.compare(cs, 0.5 * DETECT_LEVEL * self.ridge_k, cv2.CMP_GT),
        )
        # the ridge's crest only (not its shoulders): near the local maximum of the top-hat
        crest = cv2.compare(th, cv2.multiply(cv2.dilate(th, self.k1), 0.7), cv2.CMP_GE)
        ridge = cv2.bitwise_and(ridge, crest)
        if self.ridge_k < 1.0:
            # a crest below the detection level (an arm narrower than the blur: its
            # peak coverage ~ width / (2.5 sigma) < GROW_LEVEL) is itself part of the
            # mask, so that the band around it holds its blurred coverage
            ridge = cv2.bitwise_and(ridge, allowed[sub])
            seeds = cv2.bitwise_or(cv2.bitwise_and(seeds, det[sub]), ridge)
        else:
            seeds = cv2.bitwise_and(cv2.bitwise_or(seeds, ridge), det[sub])
        near = cv2.dilate(seeds, self.kg)
        out = np.zeros_like(det)
        out[sub] = cv2.bitwise_and(det[sub], near)
        if self.ridge_k < 1.0:
            out[sub] = cv2.bitwise_or(out[sub], seeds)
        self._seeds[sub] = seeds
        self._seeds_box = (x0, y0, x1, y1)  # the seeds are 0 outside it
        return out

    def _unreadable(self, why: str) -> FrameResult:
        return FrameResult(np.nan, STATUS_UNREADABLE, f"unreadable: {why}", 0, None, None)

    def _learn(
        self,
        cf: np.ndarray,
        g_s: float,
        filled: np.ndarray | None,
        win: tuple,
        k: int | None = None,
    ) -> None:
        """Update the shell model B from this frame's shell pixels in the window ``win``
        (``cf``, ``filled``: the window's; B elsewhere is kept: it is used only near the
        orifice, and the window holds everything within reach of it)."""
        cv2 = self.cv2
        x0, y0, x1, y1 = win
        wsl = (slice(y0, y1), slice(x0, x1))
        Bw = self.B[wsl]
        one = self.one[wsl]
        x = cv2.multiply(cf, 1.0 / g_s)
        cr = cv2.multiply(cv2.subtract(x, Bw), self._sinv_c[wsl])
        # below the seed level, and not a tracer: the limits on the smoothed coverage
        # (sigma 1 px), so that they do not truncate the sensor noise (a per-pixel
        # threshold 1-2 noise sigmas below the shell level biased B upwards: -3 % on slit
        # frames at 10 grey levels of noise)
        crs = cv2.GaussianBlur(cr, (5, 5), 1.0)
        ok = cv2.bitwise_and(
            cv2.compare(crs, LEARN_MAX_C, cv2.CMP_LT), cv2.compare(crs, TRACER_LEVEL, cv2.CMP_GT)
        )
        ok = cv2.subtract(
            cv2.bitwise_and(ok, one),
            cv2.dilate(cv2.bitwise_and(cv2.compare(crs, TRACER_LEVEL, cv2.CMP_LE), one), self.k2),
        )
        if filled is not None:
            # outside the orifice proper (the seeds) by the edge blur's reach: a glare
            # plateau that the detection grew into is learned, and leaves the mask
            self._subtract_seed_reach(ok)
        # this frame's shell level: normalised convolution (sigma 1 px) of the learnable
        # pixels (sensor noise / 3.5 per pixel; structure finer than ~2 px is smoothed)
        okf = ok.astype(np.float32)
        den = cv2.GaussianBlur(okf, (5, 5), 1.0)
        x = cv2.divide(cv2.GaussianBlur(cv2.multiply(x, okf), (5, 5), 1.0), cv2.max(den, 1e-3))
        seen = self.seen[wsl]
        new = cv2.subtract(ok, seen)
        # the rate of LEARN_RATE per frame over the frames since the last update
        if k is None:
            k = max(self._n - self._learn_n, 1) if self._learn_n >= 0 else 1
        rate = 1.0 - (1.0 - LEARN_RATE) ** k
        upd = cv2.addWeighted(Bw, 1 - rate, x, rate, 0.0)
        cv2.copyTo(upd, cv2.subtract(ok, new), Bw)  # in place: Bw is a view of B
        n_new = cv2.countNonZero(new)
        if n_new:
            cv2.copyTo(x, new, Bw)
            seen[...] = cv2.bitwise_or(seen, new)
            self._extrapolate()
        self._n_learn += 1

    def _core_gain(self, cr, cf, orif_ref, core) -> float | None:
        """Orifice-level gain from the core's pixels near the orifice level (not tracers
        nor their 2 px blur halo), or None (fewer than 30 such pixels, or a zero level).
        On the core's box (+ the halo's reach: exact, the mask is the core's)."""
        cv2 = self.cv2
        x, y, w, h = cv2.boundingRect(core)
        hh, ww = core.shape
        px0, py0, px1, py1 = max(x - 2, 0), max(y - 2, 0), min(x + w + 2, ww), min(y + h + 2, hh)
        c = (slice(y, y + h), slice(x, x + w))
        crc = cr[c]
        okc = cv2.bitwise_and(cv2.compare(crc, 0.8, cv2.CMP_GT), cv2.compare(crc, 1.25, cv2.CMP_LT))
        # tracers and their blur halo out
        halo = cv2.dilate(cv2.compare(cr[py0:py1, px0:px1], 0.8, cv2.CMP_LT), self.k2)
        okc = cv2.subtract(okc, halo[y - py0 : y - py0 + h, x - px0 : x - px0 + w])
        okc = cv2.bitwise_and(okc, core[c])
        if cv2.countNonZero(okc) < 30:
            return None
        mo = cv2.mean(orif_ref[c], mask=okc)[0]
        if not mo:
            return None
        return cv2.mean(cf[c], mask=okc)[0] / mo

    def _subtract_seed_reach(self, ok: np.ndarray) -> None:
        """``ok -= dilate(seeds, ks)`` in place (0/1 masks on the window), computed on the
        seeds' box grown by the kernel's radius only: the dilation is 0 beyond it, and
        inside it the same as on the whole window (the seeds are 0 outside their box;
        the window's own edges are the box's where it is clipped)."""
        box = self._seeds_box
        if box is None:
            return
        cv2 = self.cv2
        r = self.ks.shape[0] // 2
        hh, ww = ok.shape
        x0, y0, x1, y1 = box
        x0, y0, x1, y1 = max(x0 - r, 0), max(y0 - r, 0), min(x1 + r, ww), min(y1 + r, hh)
        sub = (slice(y0, y1), slice(x0, x1))
        ok[sub] = cv2.subtract(ok[sub], cv2.dilate(self._seeds[sub], self.ks))

    def _linear_nc(self, B, wgt, est0, den, sig=None):
        """First-order normalised convolution: the local plane through the seen pixels'
        levels (Gaussian weights, EXTRAP_SIGMA), evaluated at each pixel: follows the
        slope of a glare spot into the not-yet-seen pixels beside the orifice, where the
        zero-order mean lags it. Clamped to +-0.5 contrast of the zero-order value; the
        zero-order value where the plane is ill-conditioned. Separable filters, Cramer's
        rule."""
        cv2 = self.cv2
        sig = EXTRAP_SIGMA if sig is None else sig
        if self._nc_k is None or self._nc_k[0] != sig:
            r = int(np.ceil(3 * sig))
            u = np.arange(-r, r + 1, dtype=np.float32)
            g = np.exp(-u * u / (2 * sig**2)).astype(np.float32)
            self._nc_k = (sig, g, (u * g).astype(np.float32), (u * u * g).astype(np.float32))
        _, g, ug, uug = self._nc_k
        bw = B * wgt

        def f(img, kx, ky):  # float32 sums, Cramer's rule in float64 (it cancels)
            return cv2.sepFilter2D(img, cv2.CV_32F, kx, ky, borderType=cv2.BORDER_CONSTANT).astype(
                np.float64
            )

        s0, sx, sy = f(wgt, g, g), f(wgt, ug, g), f(wgt, g, ug)
        sxx, sxy, syy = f(wgt, uug, g), f(wgt, ug, ug), f(wgt, g, uug)
        b0, bx, by = f(bw, g, g), f(bw, ug, g), f(bw, g, ug)
        # Cramer's rule for [[s0 sx sy][sx sxx sxy][sy sxy syy]] (a, gx, gy) = (b0, bx, by)
        c00 = sxx * syy - sxy * sxy
        c01 = sxy * sy - sx * syy
        c02 = sx * sxy - sxx * sy
        det = s0 * c00 + sx * c01 + sy * c02
        num = b0 * c00 + bx * c01 + by * c02
        good = (s0 > 0.05) & (np.abs(det) > 1e-6 * np.maximum(s0, 1e-9) ** 3 * sig**4)
        sol = np.divide(num, det, out=est0.astype(np.float64), where=good)
        lim = 0.5 * self.m.contrast
        return np.clip(sol, est0 - lim, est0 + lim)

    def _extrapolate(self) -> None:
        """Not-yet-seen pixels: the level of their seen neighbours (all of them)."""
        cv2 = self.cv2
        unseen = cv2.subtract(self.one, self.seen)
        if not cv2.countNonZero(unseen):
            return
        p = int(np.ceil(3 * EXTRAP_SIGMA))
        x, y, w, h = cv2.boundingRect(unseen)
        x0, y0 = max(x - p, 0), max(y - p, 0)
        x1, y1 = min(x + w + p, self.w), min(y + h + p, self.h)
        sub = (slice(y0, y1), slice(x0, x1))
        wgt = self.seen[sub].astype(np.float32)
        Bs = self.B[sub]
        hh, ww = wgt.shape
        half = hh >= 16 and ww >= 16
        if half:
            # on a 2x coarser grid (the shell level is smooth on the 3 px scale of the
            # extrapolation; 4x fewer pixels), weights and weighted levels box-averaged
            sz = ((ww + 1) // 2, (hh + 1) // 2)
            wgt_c = cv2.resize(wgt, sz, interpolation=cv2.INTER_AREA)
            bw_c = cv2.resize(Bs * wgt, sz, interpolation=cv2.INTER_AREA)
            B_c = bw_c / np.maximum(wgt_c, 1e-6)
            sig = EXTRAP_SIGMA / 2
        else:
            wgt_c, B_c, sig = wgt, Bs, EXTRAP_SIGMA
        num = cv2.GaussianBlur(B_c * wgt_c, (0, 0), sig, borderType=cv2.BORDER_REPLICATE)
        den = cv2.GaussianBlur(wgt_c, (0, 0), sig, borderType=cv2.BORDER_REPLICATE)
        est = num / np.maximum(den, 1e-6)
        est = self._linear_nc(B_c, wgt_c, est, den, sig).astype(np.float32)
        if half:
            est = cv2.resize(est.astype(np.float32), (ww, hh), interpolation=cv2.INTER_LINEAR)
            den = cv2.resize(den.astype(np.float32), (ww, hh), interpolation=cv2.INTER_LINEAR)
        # far from any seen pixel: the previous value (the reference extrapolation)
        a = np.clip(den / 0.05, 0.0, 1.0)
        blend = a * est + (1 - a) * self.B[sub]
        upd = np.zeros_like(unseen[sub])  # the inner box: its inputs are complete
        upd[y - y0 : y - y0 + h, x - x0 : x - x0 + w] = unseen[y : y + h, x : x + w]
        cv2.copyTo(blend.astype(np.float32), upd, self.B[sub])

    def _window(self) -> tuple[int, int, int, int]:
        """The part of the ROI measured in this frame (x0, y0, x1, y1): the previous
        orifice's box grown by the reach of the per-frame operations (``wedge``) and a
        motion margin (``wmove``); the whole ROI for the first frame and on closed
        frames (an opening elsewhere)."""
        box = self._pbox
        if box is None:
            return (0, 0, self.w, self.h)
        x, y, w, h = box
        g = self.wedge + self.wmove
        return (max(x - g, 0), max(y - g, 0), min(x + w + g, self.w), min(y + h + g, self.h))

    def _inside(self, mask: np.ndarray, win: tuple) -> bool:
        """Is the window's orifice ``wedge`` px inside the window's edges (where they are
        not the ROI's)? Then everything measured about it is as on the whole ROI."""
        x0, y0, x1, y1 = win
        if (x0, y0, x1, y1) == (0, 0, self.w, self.h):
            return True
        x, y, w, h = self.cv2.boundingRect(mask)
        e = self.wedge
        return (
            (x0 == 0 or x >= e)
            and (y0 == 0 or y >= e)
            and (x1 == self.w or x + w <= (x1 - x0) - e)
            and (y1 == self.h or y + h <= (y1 - y0) - e)
        )

    def __call__(self, frame_roi: np.ndarray) -> FrameResult:
        cv2, m = self.cv2, self.m
        if frame_roi.shape != m.shape:
            return self._unreadable("frame size changed")
        crop = np.ascontiguousarray(frame_roi)
        if crop.dtype not in (np.uint8, np.uint16):
            crop = np.clip(np.nan_to_num(crop), 0, 65535).astype(np.uint16)
        g_s = self.gain(crop)
        if not np.isfinite(g_s) or g_s < 0.2 or g_s > 5.0:
            return self._unreadable("exposure far from the reference (blank frame?)")
        lo, hi, _, _ = cv2.minMaxLoc(crop)
        if hi - lo < 0.5:
            return self._unreadable("featureless frame")
        # orifice level for the detection: the previous frame's gain ratio
        self._n += 1
        g_o = self._ratio() * g_s
        win = self._window()
        try:
            self.sync()
            res = self._measure(crop, g_s, g_o, win)
            if res is None:  # the orifice reached the window's edge: the whole ROI
                self.n_full += 1
                res = self._measure(crop, g_s, g_o, (0, 0, self.w, self.h))
        except BaseException:
            try:  # no update left running (a failed one is discarded: B restored)
                self.sync()
            except BaseException:  # noqa: BLE001 - this frame's own error is raised
                pass
            raise
        return res

    def sync(self) -> None:
        """Wait for the shell model's update of the previous frame (it runs in a worker
        thread beside the rest of that frame and the caller's work on its result, until
        this frame needs the model); re-raises its exception."""
        if self._fut is not None:
            fut, self._fut = self._fut, None
            try:
                fut.result()
            except BaseException:
                # the update wrote a copy of B in place: discard the half-written copy,
                # so the frames after this one are measured with the model as it was
                self.B = self._B_before
                raise
            finally:
                self._B_before = None

    def close(self) -> None:
        """Wait for a running shell-model update (its failure is not raised: no frame
        was measured with it) and stop the update thread. The segmenter may still be
        called afterwards (the thread is restarted when needed)."""
        try:
            self.sync()
        except Exception:  # noqa: BLE001 - no measured frame depends on the last update
            pass
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    def _submit_learn(self, cf: np.ndarray, g_s: float, filled, win: tuple) -> bool:
        """Start the shell model's update of this frame in the worker thread (on ROIs of
        at least LEARN_THREAD_MIN_PX): it writes a copy of B while the rest of the frame
        reads the frame's B; joined by :meth:`sync` when the next frame needs it (same
        arithmetic, same results). False (nothing started) on small ROIs."""
        if not LEARN_THREAD or self.h * self.w < LEARN_THREAD_MIN_PX:
            return False
        self._B_before = self.B
        self.B = self.B.copy()
        k = max(self._n - self._learn_n, 1) if self._learn_n >= 0 else 1
        self._fut = self._pool().submit(self._learn, cf, g_s, filled, win, k)
        return True

    def _pool(self):
        if self._executor is None:
            self._executor = ThreadPoolExecutor(1, thread_name_prefix="valvectl-learn")
        return self._executor

    def _closed(self, cf: np.ndarray, g_s: float, win: tuple, learn: bool = True) -> FrameResult:
        self.prev_cov = self._zeros
        self._mem_win = None
        self._prev_open = False
        self._pbox = None
        self._wide_run = 0
        self._slit_scene = 0
        if learn and (self._n - self._learn_n >= LEARN_EVERY or self._learn_area > 0):
            if not self._submit_learn(cf, g_s, None, win):
                self._learn(cf, g_s, None, win)
            self._learn_n, self._learn_area = self._n, 0.0
        return FrameResult(
            0.0,
            STATUS_CLOSED,
            "closed: no orifice pixels",
            0,
            self._zeros,
            self._zmask,
            (0, 0, 0, 0),
        )

    def _measure(self, crop: np.ndarray, g_s: float, g_o: float, win: tuple):
        """Measure the frame on the window ``win``; None when the orifice comes within
        ``wedge`` of the window's edge (then the caller measures the whole ROI)."""
        cv2, m = self.cv2, self.m
        wx0, wy0, wx1, wy1 = win
        wsl = (slice(wy0, wy1), slice(wx0, wx1))
        hh, ww = wy1 - wy0, wx1 - wx0
        vmax = 255.0 if crop.dtype == np.uint8 else 65535.0  # the crop is uint8 or uint16
        crop_w = crop[wsl]
        cf = crop_w.astype(np.float32)
        one = self.one[wsl]
        orif_ref = m.orif_ref[wsl]
        Bw = self.B[wsl]
        A0 = cv2.multiply(Bw, g_s)  # shell level (per pixel)
        O = cv2.multiply(orif_ref, g_o)  # orifice level
        D0r = cv2.subtract(O, A0)
        # contrast floor (glare or drift can bring the shell to the orifice level); the
        # pixels below it are counted on the band only (low contrast flag)
        fl = self.floor * g_s
        D0 = cv2.max(D0r, fl) if self.sgn > 0 else cv2.min(D0r, -fl)
        # rough coverage against the per-pixel levels
        cr = cv2.divide(cv2.subtract(cf, A0), D0)
        mask = self._detect(cr, self.allowed[wsl])
        if cv2.countNonZero(mask) == 0:
            return self._closed(cf, g_s, win)
        tracer = cv2.compare(cr, self.tracer_lv, cv2.CMP_LT)  # 0/255 (every use masks it)
        flags = 0
        filled, ncomp = fill_holes01(mask)
        n_rej = 0
        if ncomp > 1:
            filled, ncomp, n_rej = self._keep_components(filled, win)
        dil = cv2.dilate(filled, self.kb)
        near = cv2.bitwise_and(tracer, dil)
        cthr = None
        tr_mask = None
        n_obj, o_b = 0, None
        if cv2.countNonZero(near):
            # tracers / specks at the orifice (beyond the shell level): their pixels take
            # the previous frame's coverage (the tracer moves, the orifice barely does
            # between frames; spatial in-painting for the first frame)
            tr_mask = cv2.dilate(near, self.k1)
            # objects (not single noise pixels): the tracer pixels that survive an
            # opening by 3x3, with the in-painting's 1 px halo
            obj = cv2.morphologyEx(near, cv2.MORPH_OPEN, self.k1)
            if cv2.countNonZero(obj):
                obj = cv2.dilate(obj, self.k1)
            else:
                obj = None
            cthr = cr.copy()
            if self.prev_cov is not None:
                cv2.copyTo(self.prev_cov[wsl], tr_mask, cthr)
            else:
                cthr = cv2.inpaint(cthr, tr_mask, 3, cv2.INPAINT_TELEA)
            mask = self._detect(cthr, self.allowed[wsl])
            tracer = cv2.bitwise_or(tracer, tr_mask)
            filled, ncomp = fill_holes01(mask)
            if ncomp > 1:
                filled, ncomp, n_rej2 = self._keep_components(filled, win)
                n_rej = max(n_rej, n_rej2)
            dil = cv2.dilate(filled, self.kb)
            if not cv2.countNonZero(filled):
                return self._closed(cf, g_s, win, learn=False)
        if ncomp > 1:
            n_in = ncomp
            filled, ncomp = self._open_one_region(filled, ncomp)
            n_rej += n_in - ncomp  # dropped: rejected components (FLAG_REJECTED)
        uncut = filled
        filled, n_bump = self._cut_bumps(filled)
        if n_bump:
            dil = cv2.dilate(filled, self.kb)
        if not self._inside(filled, win):
            return None
        # learning is kept away only from the seeds of the orifice as measured (a
        # rejected spot of glare or texture is learned into B and fades)
        # (a bump cut off the mask stays out of the learning: it may be orifice)
        self._seeds = cv2.bitwise_and(self._seeds, uncut)
        # the shell model's update (every open frame with LEARN_EVERY = 1) runs in a
        # worker thread beside the rest of this frame (cv2 releases the GIL): it writes a
        # copy of B, the rest reads the frame's B (same arithmetic, same results)
        B_old = self.B
        seen_w = self.seen[wsl].copy()  # before this frame's learning (the area's sd)
        if self._n - self._learn_n >= LEARN_EVERY:
            self._submit_learn(cf, g_s, filled, win)
        if n_rej >= REJECT_FLAG_N:
            flags |= FLAG_REJECTED
        if self.ratio_extrapolated > RATIO_FLAG:
            flags |= FLAG_LEVEL_EXTRAPOLATED
        ero = cv2.erode(filled, self.kb)
        # the result's ROI-sized maps: two buffers used in turn (this frame's and the
        # previous frame's, which the tracers read), zero outside the window written
        buf = self._bufs[self._ibuf]
        self._ibuf ^= 1
        if buf[0] is None:
            buf[0], buf[1] = np.zeros(m.shape, np.float32), np.zeros(m.shape, np.uint8)
        else:
            px0, py0, px1, py1 = buf[2]
            buf[0][py0:py1, px0:px1] = 0.0
            buf[1][py0:py1, px0:px1] = 0
        buf[2] = win
        cov, full_mask = buf[0], buf[1]
        full_mask[wsl] = filled
        self.prev_mask = full_mask
        self._prev_open = True
        px, py, pw, ph = cv2.boundingRect(filled)
        self._pbox = (px + wx0, py + wy0, pw, ph)
        # orifice-level gain from this frame's core (eroded by b + 2, tracers out): the
        # backlight may drift apart from the shell; held while the core is small
        core = cv2.erode(filled, self.kl)
        n_core = cv2.countNonZero(core)
        if self._core0 is None:
            self._core0 = n_core
        g_o_core = None
        if n_core >= max(50, 0.25 * self._core0):
            g_o_core = self._core_gain(cr, cf, orif_ref, core)
            if g_o_core is not None:
                g_o = g_o_core
                self.g_ratio = g_o / g_s
                self._hist.append((self._n, self.g_ratio))
                if len(self._hist) > RATIO_FIT_N:
                    del self._hist[0]
                self._fit = None
        bbox = cv2.boundingRect(dil)  # holds every band pixel (and cov != 0)
        bx, by, bw, bh = bbox
        if g_o_core is not None:  # O is read on the band's box only from here on
            ib = (slice(by, by + bh), slice(bx, bx + bw))
            O[ib] = cv2.multiply(orif_ref[ib], g_o)
        # local shell level at the band pixels: A = g_s (B + box mean of (I/g_s - B) over
        # the shell pixels: outside the band, not tracers nor their 2 px halo); the box
        # sums from integral images of the band's box, read at the band pixels only (the
        # band is a ring: per-pixel work on it scales with the edge length)
        hw = self.half
        cx0, cy0 = max(bx - hw, 0), max(by - hw, 0)
        cx1, cy1 = min(bx + bw + hw, ww), min(by + bh + hw, hh)
        sub = (slice(cy0, cy1), slice(cx0, cx1))
        ex0, ey0 = max(cx0 - 2, 0), max(cy0 - 2, 0)
        tr_h = cv2.dilate(tracer[ey0 : min(cy1 + 2, hh), ex0 : min(cx1 + 2, ww)], self.k2)[
            cy0 - ey0 : cy1 - ey0, cx0 - ex0 : cx1 - ex0
        ]
        shellw = cv2.subtract(one[sub], cv2.bitwise_or(dil[sub], tr_h))
        res = cv2.subtract(cv2.multiply(cf[sub], 1.0 / g_s), Bw[sub])
        i1 = cv2.integral(cv2.multiply(res, shellw, dtype=cv2.CV_32F), sdepth=cv2.CV_64F)
        i2 = cv2.integral(shellw, sdepth=cv2.CV_32S)
        band = cv2.subtract(dil, ero)
        pts = cv2.findNonZero(band)  # x, y on the window
        pts = np.zeros((0, 2), np.int32) if pts is None else pts.reshape(-1, 2)
        xs, ys = pts[:, 0], pts[:, 1]
        # flat indices (1-D gathers: 2-D fancy indexing costs ~5x more)
        iw = ys * ww + xs  # on the window's contiguous arrays
        ig = (ys + wy0) * self.w + (xs + wx0)  # on the ROI's
        sw, sh = cx1 - cx0, cy1 - cy0
        u, v = xs - cx0, ys - cy0
        u0, u1 = np.maximum(u - hw, 0), np.minimum(u + hw + 1, sw)
        v0, v1 = (np.maximum(v - hw, 0) * (sw + 1), np.minimum(v + hw + 1, sh) * (sw + 1))
        j11, j01, j10, j00 = v1 + u1, v0 + u1, v1 + u0, v0 + u0
        i1, i2 = i1.ravel(), i2.ravel()
        s1 = i1.take(j11) - i1.take(j01) - i1.take(j10) + i1.take(j00)
        s2 = i2.take(j11) - i2.take(j01) - i2.take(j10) + i2.take(j00)
        off = np.where(s2 < 2, 0.0, s1 / np.maximum(s2, 1)).astype(np.float32)
        A = (B_old.ravel().take(ig) + off) * np.float32(g_s)
        d1 = O.ravel().take(iw) - A
        d1 = np.maximum(d1, np.float32(fl)) if self.sgn > 0 else np.minimum(d1, np.float32(-fl))
        c = (cf.ravel().take(iw) - A) / d1
        if cthr is not None:
            t_b = tr_mask.ravel().take(iw) > 0
            c[t_b] = cthr.ravel().take(iw)[t_b]
            if obj is not None:
                o_b = obj.ravel().take(iw)
                n_obj = int(np.count_nonzero(o_b))
        c = np.clip(c, np.float32(CLIP_LO), np.float32(CLIP_HI))
        covw = cov[wsl]
        covw[...] = ero
        cov.ravel().put(ig, c)
        area = float(cv2.countNonZero(ero)) + float(c.sum(dtype=np.float64))
        # quality flags
        nb = max(xs.size, 1)
        if cv2.countNonZero(cv2.bitwise_and(filled, self.edge_px[wsl])):
            flags |= FLAG_FRAME_EDGE
        if cv2.countNonZero(cv2.bitwise_and(filled, self.roi_px[wsl])):
            flags |= FLAG_ROI_EDGE
        ib = (slice(by, by + bh), slice(bx, bx + bw))
        dil_b = dil[ib]
        # saturation in the band or among the shell pixels that set its local level A
        # (within the box half-width of the band: a clipped glare spot beside the edge
        # biases A without a clipped band pixel)
        crop_s = crop_w[sub]
        mn, mx, _, _ = cv2.minMaxLoc(crop_s)
        if mn <= 0 or mx >= vmax:
            sat = cv2.bitwise_or(
                cv2.compare(crop_s, vmax, cv2.CMP_GE), cv2.compare(crop_s, 0, cv2.CMP_LE)
            )
            reach = cv2.dilate(dil[sub], np.ones(self.box, np.uint8))
            if cv2.countNonZero(cv2.bitwise_and(sat, reach)) > max(3, 0.002 * nb):
                flags |= FLAG_SATURATED
        # glare: the shell beside the edge far above its smooth level, or orifice pixels
        # beyond the orifice level (a specular spot taken for the orifice)
        tg = 0.25 * m.contrast * g_s
        if self.sgn > 0:
            beyond = cv2.compare(cv2.subtract(cf[ib], O[ib]), tg, cv2.CMP_GT)
        else:
            beyond = cv2.compare(cv2.subtract(cf[ib], O[ib]), -tg, cv2.CMP_LT)
        n_glare = cv2.countNonZero(cv2.bitwise_and(beyond, dil_b))
        glare_b = self.sgn * (A - m.shell_coarse.ravel().take(ig) * np.float32(g_s)) > tg
        on_b = beyond.ravel().take((ys - by) * bw + (xs - bx))
        n_glare += int(np.count_nonzero(glare_b & (on_b == 0)))
        if n_glare > max(3, 0.01 * nb):
            flags |= FLAG_GLARE
        # on a slit (no core) the scene beside it is static from frame to frame: glare or
        # saturation found beside the slit holds until the orifice reopens or closes
        # (the tests are thresholds on a halo that fades slowly with the distance to
        # the edge: at 16-18 px from a saturated spot they flickered, while the slit's
        # shell level stayed 3-9 % off; battery glare_saturating seed 166004)
        scene = flags & (FLAG_GLARE | FLAG_SATURATED)
        if n_core == 0:
            flags |= self._slit_scene
            self._slit_scene |= scene
        else:
            self._slit_scene = 0
        # a blob wider than the band on an orifice without core (a bright bubble on a
        # slit, taken for orifice): pieces survive the erosion by the band while the
        # erosion by band + 2 is empty; a closing orifice passes through that width in
        # a frame or two, a blob stays
        if n_core == 0 and cv2.countNonZero(ero):
            self._wide_run += 1
        elif n_core == 0:  # a blob narrowing below the band's width for a frame
            self._wide_run = max(self._wide_run - 1, 0)
        else:
            self._wide_run = 0
        if n_obj > OBJECT_FLAG_FRAC * max(area, 1.0) or self._wide_run >= WIDE_FLAG_RUN:
            flags |= FLAG_OBJECT
        elif self._hidden(ero, tracer, win) > OBJECT_FLAG_FRAC * max(area, 1.0):
            flags |= FLAG_OBJECT
        elif n_bump >= max(BUMP_MIN_PX + 2, BUMP_FLAG_FRAC * area):
            flags |= FLAG_OBJECT
        lowc = (self.sgn * d1 < 0.5 * m.contrast * g_s) | (self.sgn * D0r.ravel().take(iw) < fl)
        if np.count_nonzero(lowc) > 0.1 * nb:
            flags |= FLAG_LOW_CONTRAST
        self._remember_mask(filled, win, tracer)
        self.prev_cov = cov
        # the shell model is updated every LEARN_EVERY frames, and on every frame while
        # the orifice changes fast (collapse: shell is uncovered every frame)
        if self._fut is not None:  # joined when the next frame needs B (sync())
            self._learn_n, self._learn_area = self._n, area
        elif self._n - self._learn_n >= LEARN_EVERY or abs(area - self._learn_area) > 0.03 * max(
            self._learn_area, 1.0
        ):
            self._learn(cf, g_s, filled, win)
            self._learn_n, self._learn_area = self._n, area
        bbox = (bx + wx0, by + wy0, bw, bh)
        edge = EdgeStats(ig, c, d1, s2, seen_w.ravel().take(iw), hw, o_b)
        return FrameResult(area, STATUS_OK, "ok", ncomp, cov, full_mask, bbox, flags, edge)


def fill_holes01(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """Fill the holes of a 0/1 uint8 mask; returns (filled 0/1, outer components).

    Only the holes are drawn (``RETR_CCOMP``: two-level hierarchy), so a mask without
    holes costs one contour pass."""
    cv2 = _cv2()
    contours, hier = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return mask, 0
    parent = hier[0][:, 3]
    holes = [c for c, p in zip(contours, parent, strict=True) if p >= 0]
    n_outer = len(contours) - len(holes)
    if holes:
        mask = mask.copy()
        cv2.drawContours(mask, holes, -1, 1, thickness=-1)
    return mask, n_outer
