"""Per-frame standard uncertainty of the orifice area S (``/video/area_sd``).

Pure numerics. The area is ``S = N_core + sum_i c_i`` over the edge band, with the linear
coverage ``c_i = (I_i - A_i) / D_i``, ``D_i = O_i - A_i`` (valvectl.video.segment). To
first order in the errors of the pixel value ``I``, the shell level ``A`` and the orifice
level ``O``::

    dS = sum_i [ dI_i - (1 - c_i) dA_i - c_i dO_i ] / D_i

Independent parts, each from what the recording itself shows (derivation and
validation: docs/video-analysis.md "Area uncertainty"; nothing is fitted to the battery):

1. sensor noise of the band pixels (white; ``sigma_A`` on the shell, ``sigma_O`` in the
   orifice, measured on the reference frame)::

       V_noise = sum_i [(1 - c_i) sigma_A^2 + c_i sigma_O^2] / D_i^2

2. noise of the local shell level: ``A_i`` carries the box mean over the ``n_i`` shell
   pixels of a ``L = 2 h + 1`` box, error ``sigma_A / sqrt(n_i)``; two band pixels share
   the overlap of their boxes, ``T = (1 - |dx| / L)(1 - |dy| / L)``::

       V_level = sum_ij m_i m_j T_ij,   m_i = (1 - c_i) sigma_A / (|D_i| sqrt(n_i))

3. shell structure the shell model B does not hold: where B was learned from a seen
   shell pixel, the structure finer than its 1 px smoothing (``sigma_s``, white); where
   B is extrapolated (shell hidden under the orifice since the reference: the band of a
   slit), the extrapolation error ``sigma_u`` with a Gaussian correlation of length
   ``l_c``, measured by the segmenter's own extrapolation into a hidden strip of the
   reference's shell (:func:`scene_noise`)::

       V_u = sigma_u^2 sum_ij a_i a_j exp(-r_ij^2 / 2 l_c^2),   a_i = (1 - c_i) / |D_i|

4. the orifice level map's error (inside the reference core / extrapolated beyond it,
   measured the same way), weights ``c_i / |D_i|``;
5. the band's outer rim, where c is 0 up to the noise: a mean beyond 3 sigma of the
   modelled errors is evidence of a shell level off across the band
   (:func:`rim_excess`);
6. in-painted objects on the band (:func:`objects_variance`).

For a straight edge of length ``P`` and band half-width ``b`` the sum is ``~ P [2 b
sigma^2 + b^2 sigma^2 / n + b^2 sigma_u^2 sqrt(2 pi) l_c + ...] / D^2``: a fixed area per
unit edge length, so the relative uncertainty grows like ``P / S`` on slits, as the
battery's errors do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: default of ``analyze-video --max-area-sd``: frames whose predicted relative area
#: uncertainty sd(S) / S exceeds 1 % are flagged. Issue 13's limits are 0.5 % RMS and 3 %
#: max over a recording: an unflagged frame then errs by less than 3 % at 3 sigma, and
#: the RMS over a recording, dominated by its open frames (sd ~0.1-0.3 %), stays below
#: 0.5 % unless most frames sit near the threshold.
DEFAULT_MAX_AREA_SD = 0.01
#: the band's outer rim counts when its mean coverage is this many of its own standard
#: deviations from 0 (a 3-sigma test: 0.3 % of the frames by chance)
RIM_K = 3.0

#: 1 - 2 k0 + sum k^2 of the 5x5 Gaussian (sigma 1 px) that smooths the shell model: the
#: share of the pixel noise variance left in (frame - smoothed frame)
_G1_NOISE = None


def _g1_noise_share() -> float:
    global _G1_NOISE
    if _G1_NOISE is None:
        import cv2

        k = cv2.getGaussianKernel(5, 1.0).ravel()
        k2 = np.outer(k, k)
        _G1_NOISE = float(1.0 - 2.0 * k2[2, 2] + np.sum(k2**2))
    return _G1_NOISE


@dataclass(frozen=True)
class SceneNoise:
    """What the reference frame shows about the measurement's error sources (grey
    levels, px)."""

    sigma_shell: float  # sensor noise on the shell
    sigma_orifice: float  # sensor noise in the orifice core
    sigma_seen: float  # shell structure finer than the shell model's smoothing
    sigma_extrap: float  # error of the shell model where it is extrapolated
    corr_len: float  # correlation length (px) of that error
    n_strip: int = 0  # pixels of the hidden strip it was measured on
    sigma_orif_in: float = 0.0  # orifice level map's error inside the reference core
    sigma_orif_ext: float = 0.0  # ... and beyond it (extrapolated into the band)
    corr_len_orif: float = 1.0  # correlation length (px) of the orifice level's error
    core: np.ndarray | None = None  # uint8 ROI map: the reference's core (O measured)

    def as_attrs(self) -> dict:
        """The scalars, as attributes of ``/video/area_sd`` (grey levels of the file's
        depth, px)."""
        return {
            "sigma_shell_grey": self.sigma_shell,
            "sigma_orifice_grey": self.sigma_orifice,
            "sigma_seen_grey": self.sigma_seen,
            "sigma_extrap_grey": self.sigma_extrap,
            "corr_len_px": self.corr_len,
            "sigma_orifice_level_in_grey": self.sigma_orif_in,
            "sigma_orifice_level_ext_grey": self.sigma_orif_ext,
            "corr_len_orifice_px": self.corr_len_orif,
        }


def pair_noise(f: np.ndarray, ok: np.ndarray) -> float:
    """Sensor noise (grey levels): RMS of the differences of horizontal neighbours both in
    ``ok``, / sqrt 2 (structure smoother than a pixel cancels), without the differences
    beyond 5 RMS (an edge, a tracer); at least the rounding's 1 / sqrt 12 grey level; NaN
    below 100 pairs. (Not the median absolute difference: on integer grey levels with
    ~1 level of noise, MJPG above all, more than half the neighbours are equal and it
    reads 0.)"""
    pair = ok[:, 1:] & ok[:, :-1]
    dx = np.diff(np.asarray(f, np.float64), axis=1)[pair]
    if dx.size < 100:
        return float("nan")
    ms = float(np.mean(dx * dx))
    for _ in range(2):
        keep = dx * dx <= 25.0 * ms
        if keep.any():
            ms = float(np.mean(dx[keep] ** 2))
    return float(np.sqrt(max(ms / 2.0, 1.0 / 12.0)))


def scene_noise(crop: np.ndarray, model, segmenter_cls=None) -> SceneNoise:
    """Measure :class:`SceneNoise` on the reference frame's ROI ``crop`` with its
    :class:`~valvectl.video.segment.LevelModel` (``shell_seen``, ``core_ref``,
    ``shell_ref``, ``noise_grey``, ``edge_sigma_px``, ``band_px``)."""
    import cv2

    from valvectl.video import segment as sg

    f = np.asarray(crop, np.float32)
    seen = (
        model.shell_seen.astype(bool)
        if model.shell_seen is not None
        else np.zeros(model.shape, bool)
    )
    # (the segmenter's own estimate, model.noise_grey, is a median absolute difference:
    # 0 on quantised low-noise frames; see pair_noise)
    sig_a = pair_noise(f, seen)
    if not np.isfinite(sig_a):
        sig_a = float(model.noise_grey) if np.isfinite(model.noise_grey) else 0.0
    core = model.core_ref.astype(bool) if model.core_ref is not None else np.zeros_like(seen)
    sig_o = pair_noise(f, core)
    if not np.isfinite(sig_o):
        sig_o = sig_a
    # structure finer than B's smoothing: the seen shell's residual (frame - B), its noise
    # share removed; on pixels whose 5x5 neighbourhood is all seen
    inner = cv2.erode(seen.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    sig_s = 0.0
    if inner.sum() >= 50:
        r = (f - model.shell_ref)[inner]
        v = _robust_ms(r) - _g1_noise_share() * sig_a**2
        sig_s = float(np.sqrt(max(v, 0.0)))
    sig_u, lc, n_strip = _extrapolation_error(f, model, seen, sig_a, segmenter_cls or sg.Segmenter)
    o_in, o_ex, lc_o = _orifice_level_error(f, model, sig_o)
    return SceneNoise(sig_a, sig_o, sig_s, sig_u, lc, n_strip, o_in, o_ex, lc_o, model.core_ref)


def _robust_ms(r: np.ndarray) -> float:
    """Mean square of ``r`` without the values beyond 5 robust sigmas (a tracer, a
    speck)."""
    r = np.asarray(r, np.float64)
    if r.size == 0:
        return 0.0
    s = 1.4826 * np.median(np.abs(r - np.median(r))) + 1e-9
    keep = np.abs(r) <= 5.0 * max(s, np.sqrt(np.mean(r**2)) * 0.2)
    return float(np.mean(r[keep] ** 2)) if keep.any() else float(np.mean(r**2))


def _extrapolation_error(f, model, seen, sig_a, segmenter_cls):
    """``(sigma_u, l_c, n)``: hide a strip of the seen shell around the reference orifice,
    as wide as a slit's hidden band (the learning reach ``rs`` on both sides of a line:
    ``2 rs + 1``), 3 px beyond the seen shell's inner edge; let the segmenter extrapolate
    its shell model into it from the rest of the seen shell; compare with the frame."""
    import cv2

    seg = segmenter_cls(model)
    rs = seg.learn_reach
    # distance of each seen pixel from the unseen region (the orifice and its band)
    dist = cv2.distanceTransform(seen.astype(np.uint8), cv2.DIST_L2, 3)
    strip = seen & (dist > 3.0) & (dist <= 3.0 + 2 * rs + 1)
    n = int(strip.sum())
    if n < 50:
        return 0.0, 1.0, n
    seg.B = model.shell_ref.copy()
    seg.seen = (seen & ~strip).astype(np.uint8)
    seg._extrapolate()
    r_map = np.where(strip, f - seg.B, 0.0).astype(np.float64)
    sig_u, lc = _lag_stats(r_map, strip, sig_a**2)
    return sig_u, lc, n


def _lag_stats(r_map: np.ndarray, ok: np.ndarray, noise_var: float) -> tuple[float, float]:
    """``(sigma, l_c)`` of a residual map on ``ok``: its structure's standard deviation
    and Gaussian correlation length, without its white noise.

    The lag-1 and lag-2 autocovariances (horizontal and vertical pairs in ``ok``) hold no
    white noise; for a correlation ``exp(-d^2 / 2 l^2)``: ``C2 / C1 = exp(-3 / 2 l^2)``,
    ``sigma^2 = C1 exp(1 / 2 l^2)`` (capped by the mean square). No correlated
    structure (``C1 <= 0``): the mean square less ``noise_var``, white (``l = 0.5``).
    (A pixel-noise estimate from neighbour differences takes part of a texture: it is
    not needed here.) The products are not centred: a mean offset counts, as a structure
    of long correlation."""
    ms, c1, c2 = _sector_stats(r_map, ok)
    if c1 <= 0.0:
        v = ms - noise_var
        return (float(np.sqrt(v)), 0.5) if v > 0 else (0.0, 1.0)
    if c2 <= 0.0:  # shorter than ~1 px
        lc = 0.6
    elif c2 >= c1:
        lc = 12.0
    else:
        lc = float(np.sqrt(-3.0 / (2.0 * np.log(c2 / c1))))
    lc = float(np.clip(lc, 0.5, 12.0))
    v = min(c1 * np.exp(1.0 / (2.0 * lc**2)), ms)
    return float(np.sqrt(max(v, 0.0))), lc


def _orifice_level_error(f, model, sig_o):
    """``(sigma_in, sigma_ext, l_c)`` of the orifice level map ``orif_ref`` (a normalised
    convolution, sigma 8 px, of the reference's core, extrapolated into the band):
    inside the core, the orifice's structure finer than the smoothing; beyond it, the
    extrapolation's error, measured by hiding the core's outer ``2 b + 1`` px (the reach
    from the core's edge to the band's outer edge) and extrapolating from the rest."""
    import cv2

    from valvectl.video.segment import normconv

    if model.core_ref is None:
        return 0.0, 0.0, 1.0
    core = model.core_ref.astype(bool)
    if core.sum() < 50:
        return 0.0, 0.0, 1.0
    r_in = np.where(core, f - model.orif_ref, 0.0).astype(np.float64)
    s_in, _ = _lag_stats(r_in, core, sig_o**2)
    dist = cv2.distanceTransform(core.astype(np.uint8), cv2.DIST_L2, 3)
    strip = core & (dist <= 2 * model.band_px + 1)
    rest = core & ~strip
    if rest.sum() < 30 or strip.sum() < 50:
        return s_in, s_in, 1.0
    o_ext = normconv(f, rest, 8.0, float(np.median(f[rest])))
    r_ex = np.where(strip, f - o_ext, 0.0).astype(np.float64)
    s_ex, lc = _lag_stats(r_ex, strip, sig_o**2)
    return s_in, s_ex, lc


SECTORS = 8  # angular sectors of a strip: its statistics are their medians


def _sector_stats(r_map: np.ndarray, ok: np.ndarray) -> tuple[float, float, float]:
    """``(mean square, C1, C2)`` of ``r_map`` on ``ok``: the medians over :data:`SECTORS`
    angular sectors around the strip's centre (those with >= 30 pixels), so that one
    localised spot (a glare spot on part of the ring) does not stand for the whole shell
    while a texture (the same everywhere) gives its mean; the whole strip when fewer
    than 3 sectors have enough pixels."""
    yy, xx = np.nonzero(ok)
    if yy.size == 0:
        return 0.0, 0.0, 0.0
    ang = np.arctan2(yy - yy.mean(), xx - xx.mean())
    sec = np.minimum(((ang + np.pi) / (2 * np.pi) * SECTORS).astype(int), SECTORS - 1)
    lab = np.full(ok.shape, -1, np.int16)
    lab[yy, xx] = sec
    stats = []
    for k in range(SECTORS):
        m = lab == k
        if m.sum() >= 30:
            stats.append((_robust_ms(r_map[m]), _lag_cov(r_map, m, 1), _lag_cov(r_map, m, 2)))
    if len(stats) < 3:
        return _robust_ms(r_map[ok]), _lag_cov(r_map, ok, 1), _lag_cov(r_map, ok, 2)
    a = np.asarray(stats)
    return tuple(float(v) for v in np.median(a, axis=0))


def _lag_cov(r_map: np.ndarray, ok: np.ndarray, k: int) -> float:
    """Mean product of the values ``k`` px apart (horizontal and vertical pairs, both in
    ``ok``)."""
    ph = ok[:, k:] & ok[:, :-k]
    pv = ok[k:, :] & ok[:-k, :]
    prods = np.concatenate([(r_map[:, k:] * r_map[:, :-k])[ph], (r_map[k:, :] * r_map[:-k, :])[pv]])
    return float(np.mean(prods)) if prods.size else 0.0


def area_sd(
    edge, noise: SceneNoise | None, shape: tuple[int, int], mask: np.ndarray | None = None
) -> float:
    """Standard uncertainty (px^2) of one frame's area from its band (``edge``: a
    :class:`~valvectl.video.segment.EdgeStats`), the scene's :class:`SceneNoise` and, with
    the frame's filled detection ``mask`` (ROI), the band's outer rim (:func:`rim_excess`);
    NaN without a band (closed or unreadable frames) or without ``noise``."""
    if edge is None or noise is None or edge.idx.size == 0:
        return float("nan")
    v = sum(variances(edge, noise, shape))
    if mask is not None:
        v += rim_excess(edge, noise, shape, mask)
    v += objects_variance(edge, shape)
    return float(np.sqrt(max(v, 0.0)))


def objects_variance(edge, shape: tuple[int, int]) -> float:
    """In-painted objects on the band (px^4): their pixels take the previous frame's
    coverage, a guess known only to lie in [0, 1] (standard deviation ``1 / sqrt 12``),
    one guess per object (the pixels of one 8-connected object share it):
    ``sum_k (n_k / sqrt 12)^2``."""
    o = getattr(edge, "objects", None)
    if o is None or not np.any(o):
        return 0.0
    import cv2

    h, w = shape
    sel = np.asarray(o) > 0
    ys, xs = np.divmod(np.asarray(edge.idx, np.int64)[sel], w)
    y0, x0 = int(ys.min()), int(xs.min())
    m = np.zeros((int(ys.max()) - y0 + 1, int(xs.max()) - x0 + 1), np.uint8)
    m[ys - y0, xs - x0] = 1
    n, lab = cv2.connectedComponents(m, connectivity=8)
    counts = np.bincount(lab[ys - y0, xs - x0], minlength=n)[1:]
    return float(np.sum(counts.astype(np.float64) ** 2) / 12.0)


def rim_excess(edge, noise: SceneNoise, shape: tuple[int, int], mask: np.ndarray) -> float:
    """The shell-level error the frame shows on its band's outer rim (px^4).

    On the rim (band pixels beside a shell pixel outside the band) the coverage is 0 up
    to the noise: a shell level off by ``dA`` uniformly across the band reads ``m =
    -dA / D`` there, and moves the area by ``W m``, ``W = sum_band (1 - c)``. Counted:
    ``W^2 (m^2 - E m^2)`` where it exceeds what the noise and the modelled structure
    give the rim's mean (``E m^2 = V(rim) / n_rim^2``, :func:`variances` on the rim),
    and only with evidence: ``m^2 > RIM_K^2 E m^2`` (else a noise-driven excess would
    raise the sd, and the flag, on a random ~1/3 of the frames)."""
    import cv2

    h, w = shape
    ys, xs = np.divmod(np.asarray(edge.idx, np.int64), w)
    x0, y0 = max(int(xs.min()) - 1, 0), max(int(ys.min()) - 1, 0)
    x1, y1 = min(int(xs.max()) + 2, w), min(int(ys.max()) + 2, h)
    band = np.zeros((y1 - y0, x1 - x0), np.uint8)
    yy, xx = ys - y0, xs - x0
    band[yy, xx] = 1
    outside = ((band == 0) & (np.asarray(mask[y0:y1, x0:x1]) == 0)).astype(np.uint8)
    k4 = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)
    near_out = cv2.dilate(outside, k4)[yy, xx] > 0
    n_rim = int(near_out.sum())
    if n_rim < 10:
        return 0.0
    c = np.asarray(edge.c, np.float64)
    m = float(np.mean(c[near_out]))
    # the pixel noise alone is a lower bound of E m^2: most frames end here
    e_noise = noise.sigma_shell**2 * float(np.sum(np.asarray(edge.d, np.float64)[near_out] ** -2.0))
    if m * m <= RIM_K**2 * e_noise / n_rim**2:
        return 0.0
    d_r = np.asarray(edge.d, np.float64)[near_out]
    e_m2 = (
        sum(
            _variances(
                ys[near_out],
                xs[near_out],
                np.zeros(n_rim),  # coverage 0 by construction: the weights of shell pixels
                1.0 / np.maximum(np.abs(d_r), 1e-9),
                np.asarray(edge.n_shell)[near_out],
                np.asarray(edge.seen)[near_out],
                edge.half,
                noise,
                None,
            )
        )
        / n_rim**2
    )
    if m * m <= RIM_K**2 * e_m2:  # no evidence beyond the modelled errors
        return 0.0
    W = float(np.sum(np.clip(1.0 - c, 0.0, 1.0)))
    return W**2 * (m * m - e_m2)


def variances(edge, noise: SceneNoise, shape: tuple[int, int]) -> tuple[float, float, float]:
    """``(V_noise, V_level, V_struct)`` (px^4) of :func:`area_sd`."""
    ys, xs = np.divmod(np.asarray(edge.idx, np.int64), shape[1])
    c = np.clip(np.asarray(edge.c, np.float64), 0.0, 1.0)
    inv_d = 1.0 / np.maximum(np.abs(np.asarray(edge.d, np.float64)), 1e-9)
    in_core = np.asarray(noise.core).ravel().take(edge.idx) > 0 if noise.core is not None else None
    return _variances(ys, xs, c, inv_d, edge.n_shell, edge.seen, edge.half, noise, in_core)


def _variances(ys, xs, c, inv_d, n_shell, seen, half, noise, in_core):
    """:func:`variances` on arrays: band pixel rows/columns, clipped coverage, 1 / |D|."""
    import cv2

    one_c = 1.0 - c
    sa, so = noise.sigma_shell, noise.sigma_orifice
    inv_d2 = inv_d * inv_d
    v_noise = float(sa * sa * np.dot(one_c, inv_d2) + so * so * np.dot(c, inv_d2))
    # 2. the local shell level's box mean: box * box (unnormalised) / L^2
    L = 2 * int(half) + 1
    n = np.asarray(n_shell, np.float64)
    m_l = np.where(n >= 2, one_c * inv_d * (sa / np.sqrt(np.maximum(n, 1.0))), 0.0)
    v_level = 0.0
    if sa > 0:
        M, yy, xx = _scatter(m_l, ys, xs, L, 1)
        box = (L, L)
        BB = cv2.boxFilter(M, -1, box, normalize=False, borderType=cv2.BORDER_CONSTANT)
        BB = cv2.boxFilter(BB, -1, box, normalize=False, borderType=cv2.BORDER_CONSTANT)
        v_level = float(np.dot(m_l, BB[yy, xx])) / L**2
    # 3. shell structure: extrapolated (correlated) and seen (white)
    seen_b = np.asarray(seen) > 0
    w_c = one_c * inv_d
    v_struct = noise.sigma_seen**2 * float(np.dot(w_c[seen_b], w_c[seen_b]))
    if noise.sigma_extrap > 0 and not seen_b.all():
        v_struct += noise.sigma_extrap**2 * _corr_sum(
            np.where(seen_b, 0.0, w_c), ys, xs, noise.corr_len
        )
    # 4. the orifice level: dc = -c dO / D; measured (core) or extrapolated (beyond it)
    if (noise.sigma_orif_ext > 0 or noise.sigma_orif_in > 0) and c.any():
        if in_core is None:
            so_i = noise.sigma_orif_ext
        else:
            so_i = np.where(in_core, noise.sigma_orif_in, noise.sigma_orif_ext)
        v_struct += _corr_sum(c * so_i * inv_d, ys, xs, noise.corr_len_orif)
    return v_noise, v_level, v_struct


def _scatter(vals, ys, xs, pad: int, cell: int):
    """``vals`` summed into a map of ``cell`` x ``cell`` px cells around their box (with
    ``pad`` cells of zeros); returns (map float32, cell rows, cell columns)."""
    cy, cx = ys // cell, xs // cell
    y0, x0 = int(cy.min()) - pad, int(cx.min()) - pad
    yy, xx = (cy - y0).astype(np.intp), (cx - x0).astype(np.intp)
    mh, mw = int(yy.max()) + pad + 1, int(xx.max()) + pad + 1
    m = np.bincount(yy * mw + xx, weights=vals, minlength=mh * mw)
    return m.reshape(mh, mw).astype(np.float32), yy, xx


def _corr_sum(vals, ys, xs, lc: float) -> float:
    """``sum_ij v_i v_j exp(-r_ij^2 / 2 lc^2)`` over the band pixels at (ys, xs): a
    separable Gaussian filter of the scattered values; beyond lc = 2 px on cells of
    ``floor(lc / 2)`` px (the values summed per cell: the pairs within a cell taken at
    distance 0, an error ~ (cell / lc)^2 / 12 of the sum)."""
    import cv2

    lc = max(float(lc), 0.5)
    cell = max(1, int(lc // 2))
    r = int(np.ceil(3.0 * lc / cell))
    M, yy, xx = _scatter(np.asarray(vals, np.float64), ys, xs, r + 1, cell)
    u = np.arange(-r, r + 1, dtype=np.float64) * cell
    g = np.exp(-(u**2) / (2.0 * lc**2)).astype(np.float32)
    K = cv2.sepFilter2D(M, cv2.CV_32F, g, g, borderType=cv2.BORDER_CONSTANT)
    return float(np.sum(M.astype(np.float64) * K))
