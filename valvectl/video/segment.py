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

Per frame (a handful of vectorised cv2/numpy operations on the ROI crop):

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

from dataclasses import dataclass

import numpy as np

DETECT_LEVEL = 0.3        # detection threshold on the rough coverage
TRACER_LEVEL = -0.2      # pixels beyond the shell level by this much are tracers / specks
CLIP_LO, CLIP_HI = -0.5, 1.5

A_REFRESH_FRAMES = 8       # the local shell-level map is recomputed at least this often
A_BOX_MARGIN = 4           # px: the map is valid this far beyond the dilated orifice's box
ALLOWED_MARGIN_FRAC = 0.2   # the orifice may grow by this fraction of its radius (+4 px)

STATUS_OK, STATUS_CLOSED, STATUS_UNREADABLE = 0, 1, 2


def _cv2():
    import cv2

    return cv2


# --------------------------------------------------------------------------- helpers
def normconv(img: np.ndarray, weight: np.ndarray, sigma: float,
             fallback: np.ndarray | float) -> np.ndarray:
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
    mask: np.ndarray        # uint8 (frame-sized), filled orifice mask
    polarity: str           # "bright" | "dark"
    centre: tuple[float, float]   # (x, y) px
    r_eq: float             # radius of the equal-area disc, px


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
    return Detection(mask=filled, polarity=pol, centre=(cx, cy),
                     r_eq=float(np.sqrt(m["m00"] / np.pi)))


# --------------------------------------------------------------------------- model
@dataclass
class LevelModel:
    """Reference levels on the ROI grid, built once from the reference frame."""

    shell_ref: np.ndarray      # float32 (h, w): shell level (extrapolated under the orifice)
    orif_ref: np.ndarray       # float32 (h, w): orifice level (extrapolated a bit outward)
    inv_contrast: np.ndarray   # float32 1 / (orif_ref - shell_ref)
    allowed: np.ndarray        # uint8 where the orifice may be
    gain_idx: np.ndarray       # flat indices (ROI) of always-shell pixels
    gain_ref: float
    contrast: float            # typical |O - A| (grey levels)
    band_px: int
    polarity: str

    @property
    def shape(self):
        return self.shell_ref.shape


def build_model(frame_roi: np.ndarray, mask_roi: np.ndarray, *, band_px: int = 3,
                polarity: str) -> LevelModel:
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
    shell_ref = normconv(f, shell_px, max(4.0, 0.5 * r_eq), m_s)
    orif_ref = normconv(f, core, 8.0, m_o)
    contrast = orif_ref - shell_ref
    sgn = 1.0 if polarity == "bright" else -1.0
    # guard against a vanishing or inverted local contrast
    floor = 0.25 * abs(m_o - m_s)
    contrast = np.where(sgn * contrast < floor, sgn * floor, contrast).astype(np.float32)
    orif_ref = (shell_ref + contrast).astype(np.float32)
    margin = int(round(ALLOWED_MARGIN_FRAC * r_eq + 4))
    allowed = cv2.dilate(mask_roi, cv2.getStructuringElement(
        cv2.MORPH_ELLIPSE, (2 * margin + 1, 2 * margin + 1)))
    always_shell = ~allowed.astype(bool) & ~dil
    idx = np.flatnonzero(always_shell.ravel())
    if idx.size < 50:
        idx = np.flatnonzero(shell_px.ravel())
    if idx.size > 1500:
        idx = idx[:: idx.size // 1500]
    gain_ref = float(f.ravel()[idx].mean()) if idx.size else 1.0
    return LevelModel(shell_ref=shell_ref, orif_ref=orif_ref,
                      inv_contrast=(1.0 / contrast).astype(np.float32), allowed=allowed,
                      gain_idx=idx, gain_ref=gain_ref, contrast=abs(m_o - m_s),
                      band_px=b, polarity=polarity)


@dataclass
class FrameResult:
    area: float               # px² (NaN if unreadable)
    status: int
    reason: str
    n_components: int
    cov: np.ndarray | None    # float32 coverage map (ROI) or None if unreadable
    mask: np.ndarray | None   # uint8 filled detection mask
    bbox: tuple[int, int, int, int] | None = None   # (x, y, w, h) holding all cov != 0


class Segmenter:
    """Per-frame coverage measurement with a fixed :class:`LevelModel`.

    The fast path works on 0/1 uint8 masks with cv2 (morphology, contours, box
    filters) and evaluates the linear coverage only on the band pixels; the local shell
    level at a band pixel is the mean of the shell pixels (outside the band, not tracers
    nor their 2 px blur halo) in a ``(2b+5)²`` box around it (two unnormalised box
    filters; small, so that gradients and glare beside the edge bias it little: only
    pixels with c near 0 need an accurate shell level, dc/dA = -(1 - c) / (O - A)).
    """

    def __init__(self, model: LevelModel):
        cv2 = _cv2()
        self.cv2 = cv2
        self.m = model
        b = model.band_px
        self.kb = np.ones((2 * b + 1, 2 * b + 1), np.uint8)
        self.k1 = np.ones((3, 3), np.uint8)   # tracer halo (blur): 1 px
        # tracers' blur halo, excluded from the shell level: 2 px (optical blur ~1 px and
        # JPEG smoothing spread a particle ~2 sigma beyond its TRACER_LEVEL contour; left
        # in, the halo pulls the shell level towards the particle's and biases the
        # coverage of every band pixel whose box holds it: +0.5-1% on a 3 px slit)
        self.k2 = np.ones((5, 5), np.uint8)
        self.half = b + 2
        self.h, self.w = model.shape
        self.sgn = 1.0 if model.polarity == "bright" else -1.0
        self.cmp_in = cv2.CMP_GT if self.sgn > 0 else cv2.CMP_LT
        self.cmp_out = cv2.CMP_LT if self.sgn > 0 else cv2.CMP_GT
        con = model.orif_ref - model.shell_ref
        self.t_det = (model.shell_ref + DETECT_LEVEL * con).astype(np.float32)
        self.t_tr = (model.shell_ref + TRACER_LEVEL * con).astype(np.float32)
        self.allowed = (model.allowed > 0).astype(np.uint8)
        self.gain_mask = np.zeros(model.shape, np.uint8)
        self.gain_mask.ravel()[model.gain_idx] = 1
        self._dtype = None
        self._a_map: bool | None = None            # cached local shell level / gain:
        self._a1 = self._inv_d = None               # A and 1/(O - A) on the valid box
        self._a_age, self._a_n = 0, 0
        self._a_box = (0, 0, 0, 0)                 # (x0, y0, x1, y1) where _a_map is valid
        self.prev_dil: np.ndarray | None = None    # dilated orifice of the previous frame
        self.one = np.ones(model.shape, np.uint8)
        self.box = (2 * self.half + 1, 2 * self.half + 1)
        self.shell_flat = model.shell_ref.ravel()
        self.orif_flat = model.orif_ref.ravel()
        self.floor = 0.25 * model.contrast
        self._zeros = np.zeros(model.shape, np.float32)
        self._buf = np.empty(model.shape, np.float32)
        self.prev_cov: np.ndarray | None = None   # coverage of the previous measured frame

    def gain(self, f: np.ndarray) -> float:
        return self.cv2.mean(f, mask=self.gain_mask)[0] / self.m.gain_ref

    def _drop_newcomers(self, filled: np.ndarray, ncomp: int) -> tuple[np.ndarray, int]:
        """Separate openings must overlap the previous frame's (dilated) orifice: leak
        channels pinch off the orifice, a particle that looks like the opening appears
        from nowhere and is dropped."""
        cv2 = self.cv2
        n, lab = cv2.connectedComponents(filled, connectivity=8)
        keep = np.unique(lab[self.prev_dil > 0])
        keep = keep[keep > 0]
        if keep.size == n - 1 or keep.size == 0:
            return filled, ncomp
        return np.isin(lab, keep).astype(np.uint8), int(keep.size)

    def _unreadable(self, why: str) -> FrameResult:
        return FrameResult(np.nan, STATUS_UNREADABLE, f"unreadable: {why}", 0, None, None)

    def __call__(self, frame_roi: np.ndarray) -> FrameResult:
        cv2, m = self.cv2, self.m
        if frame_roi.shape != m.shape:
            return self._unreadable("frame size changed")
        crop = np.ascontiguousarray(frame_roi)
        if crop.dtype not in (np.uint8, np.uint16):
            crop = np.clip(np.nan_to_num(crop), 0, 65535).astype(np.uint16)
        if crop.dtype != self._dtype:
            vmax = float(np.iinfo(crop.dtype).max)
            self.t_det_i = np.clip(np.rint(self.t_det), 0, vmax).astype(crop.dtype)
            self.t_tr_i = np.clip(np.rint(self.t_tr), 0, vmax).astype(crop.dtype)
            self._dtype = crop.dtype
        g = self.gain(crop)
        if not np.isfinite(g) or g < 0.2 or g > 5.0:
            return self._unreadable("exposure far from the reference (blank frame?)")
        lo, hi, _, _ = cv2.minMaxLoc(crop)
        if hi - lo < 0.2 * m.contrast * g:
            return self._unreadable("featureless frame")
        # flicker-normalised frame (rounded to the stored integer type: the detection
        # masks do not need sub-level precision) against the fixed level maps
        if crop.dtype == np.uint8:
            # = LUT of the rounded ramp (same per-pixel rounding), without the table
            fn = cv2.convertScaleAbs(crop, alpha=1.0 / g)
        else:
            fn = cv2.multiply(crop, 1.0 / g, dtype=-1)
        mask = cv2.bitwise_and(cv2.compare(fn, self.t_det_i, self.cmp_in), self.allowed)
        if cv2.countNonZero(mask) == 0:
            self.prev_cov = self._zeros
            self.prev_dil = None
            return FrameResult(0.0, STATUS_CLOSED, "closed: no orifice pixels", 0,
                               self._zeros, mask, (0, 0, 0, 0))
        tracer = cv2.bitwise_and(cv2.compare(fn, self.t_tr_i, self.cmp_out), self.one)
        filled, ncomp = fill_holes01(mask)
        if ncomp > 1 and self.prev_dil is not None:
            filled, ncomp = self._drop_newcomers(filled, ncomp)
        dil = cv2.dilate(filled, self.kb)
        near = cv2.bitwise_and(tracer, dil)
        cthr = None
        if cv2.countNonZero(near):
            # tracers / specks at the orifice (beyond the shell level): their pixels take
            # the previous frame's coverage (the tracer moves, the orifice barely does
            # between frames; spatial in-painting for the first frame), so they neither
            # punch bays into the mask nor hide part of a thin slit
            tr_mask = cv2.dilate(near, self.k1)
            cthr = cv2.addWeighted(crop, 1.0 / g, m.shell_ref, -1.0, 0.0, dtype=cv2.CV_32F)
            cthr = cv2.multiply(cthr, m.inv_contrast, dst=cthr)
            if self.prev_cov is not None:
                cv2.copyTo(self.prev_cov, tr_mask, cthr)
            else:
                cthr = cv2.inpaint(cthr, tr_mask, 3, cv2.INPAINT_TELEA)
            mask = cv2.bitwise_and(cv2.compare(cthr, DETECT_LEVEL, cv2.CMP_GT), self.allowed)
            tracer = cv2.bitwise_or(tracer, tr_mask)
            filled, ncomp = fill_holes01(mask)
            if ncomp > 1 and self.prev_dil is not None:
                filled, ncomp = self._drop_newcomers(filled, ncomp)
            dil = cv2.dilate(filled, self.kb)
        ero = cv2.erode(filled, self.kb)
        self.prev_dil = dil
        n_fill = cv2.countNonZero(filled)
        bbox = cv2.boundingRect(dil)     # holds every band pixel (and cov != 0)
        bx, by, bw, bh = bbox
        ax0, ay0, ax1, ay1 = self._a_box
        if (self._a_map is None or self._a_age >= A_REFRESH_FRAMES or cthr is not None
                or abs(n_fill - self._a_n) > 0.02 * self._a_n + 10
                or bx < ax0 or by < ay0 or bx + bw > ax1 or by + bh > ay1):
            # local shell level map (per unit gain), refreshed when the orifice changed,
            # when tracers are at the orifice, when the band leaves the box where the map
            # is valid, or every A_REFRESH_FRAMES frames; the reference shell level where
            # no shell pixel is near. Computed only on the dilated orifice's box grown by
            # A_BOX_MARGIN (valid box) and by the filter half-width (inputs): inside the
            # valid box the box sums are those of the whole crop
            hw = self.half
            vx0, vy0 = max(bx - A_BOX_MARGIN, 0), max(by - A_BOX_MARGIN, 0)
            vx1 = min(bx + bw + A_BOX_MARGIN, self.w)
            vy1 = min(by + bh + A_BOX_MARGIN, self.h)
            cx0, cy0 = max(vx0 - hw, 0), max(vy0 - hw, 0)
            cx1, cy1 = min(vx1 + hw, self.w), min(vy1 + hw, self.h)
            sub = (slice(cy0, cy1), slice(cx0, cx1))
            # the halo dilation on the inputs' box grown by its 2 px (exact at the edges)
            ex0, ey0 = max(cx0 - 2, 0), max(cy0 - 2, 0)
            tr_h = cv2.dilate(tracer[ey0:min(cy1 + 2, self.h), ex0:min(cx1 + 2, self.w)],
                              self.k2)[cy0 - ey0:cy1 - ey0, cx0 - ex0:cx1 - ex0]
            shellw = cv2.subtract(self.one[sub], cv2.bitwise_or(dil[sub], tr_h))
            fw = cv2.multiply(crop[sub], shellw, dtype=cv2.CV_32F, scale=1.0 / g)
            s1 = cv2.boxFilter(fw, -1, self.box, normalize=False,
                               borderType=cv2.BORDER_CONSTANT)
            s2 = cv2.boxFilter(shellw, cv2.CV_32F, self.box, normalize=False,
                               borderType=cv2.BORDER_CONSTANT)
            a_sub = cv2.divide(s1, cv2.max(s2, 1.0))
            cv2.copyTo(m.shell_ref[sub], cv2.compare(s2, 2.0, cv2.CMP_LT), a_sub)
            val = (slice(vy0, vy1), slice(vx0, vx1))
            a1 = a_sub[vy0 - cy0:vy1 - cy0, vx0 - cx0:vx1 - cx0]
            # per unit gain: c = (I - g A)/(g D) = (I/g - A)/D, D = O_ref - A clamped to
            # the contrast floor; kept as A and 1/D on the valid box
            d1 = cv2.subtract(m.orif_ref[val], a1)
            if self.sgn > 0:
                d1 = cv2.max(d1, self.floor, dst=d1)
            else:
                d1 = cv2.min(d1, -self.floor, dst=d1)
            self._a1 = a1
            self._inv_d = cv2.divide(1.0, d1, dst=d1)
            self._a_map, self._a_age, self._a_n = True, 0, n_fill
            self._a_box = (vx0, vy0, vx1, vy1)
        else:
            self._a_age += 1
        band = cv2.subtract(dil, ero)
        cov = ero.astype(np.float32)
        # linear coverage on the band, computed densely on the dilated orifice's box
        # (which holds every band pixel, and lies inside the valid box of the maps)
        ax0, ay0 = self._a_box[0], self._a_box[1]
        ib = (slice(by, by + bh), slice(bx, bx + bw))
        iv = (slice(by - ay0, by - ay0 + bh), slice(bx - ax0, bx - ax0 + bw))
        c = cv2.addWeighted(crop[ib], 1.0 / g, self._a1[iv], -1.0, 0.0, dtype=cv2.CV_32F)
        c = cv2.multiply(c, self._inv_d[iv], dst=c)
        if cthr is not None:
            c = cv2.copyTo(cthr[ib], tr_mask[ib], c)
        c = cv2.min(cv2.max(c, CLIP_LO, dst=c), CLIP_HI, dst=c)
        cov_b = cov[ib]
        cv2.copyTo(c, band[ib], cov_b)           # in place: cov_b is a view of cov
        # cov is 0 outside the box; numpy's sum, not cv2.sumElems: the latter's last bit
        # depends on the array's address (runs would differ by 1e-16)
        area = float(cov_b.sum(dtype=np.float64))
        self.prev_cov = cov
        return FrameResult(area, STATUS_OK, "ok", ncomp, cov, filled, bbox)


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
