"""Synthetic orifice videos with exact ground truth (area and dS per frame).

The orifice is drawn as polygons (a polar curve ``r(theta)`` sampled densely, or a few
separate leak-channel ellipses) on a canvas supersampled ``ss`` times, rasterised with
``cv2.fillPoly`` (sub-pixel vertices through ``shift`` bits), then box-averaged down to
the frame grid. The ground truth is *the rendered shape itself*: area = number of filled
supersamples / ss², dS = number of supersamples in exactly one of (this frame, reference
frame) / ss². It is therefore exact for the image that was written, whatever the
rasteriser's boundary convention (``fillPoly`` fills ~0.6 supersample beyond the ideal
polygon; the analytic polygon area is kept too, as ``area_polygon_px2``).

Image model (per frame, before quantisation), with ``c`` the orifice coverage:
``I = L(x, y) * f(t) * (shell + (orifice - shell) * c) + glare(x, y) * (1 - c)``,
tracers multiply ``I`` by ``1 - 0.85 * tracer_coverage`` (bright orifice: opaque
particles against the backlight) or lift it towards 0.98 of full scale (dark orifice:
front-lit white particles, brighter than the shell), then an optical Gaussian blur,
additive Gaussian sensor noise, rounding to uint8 / uint16. ``L`` is a tilted, vignetted
backlight, ``f`` a flicker (LED) factor, ``glare`` a bright spot on the shell.
A visible tube wall (inner diameter 25.4 mm) is drawn at ``tube_radius_px``.

Battery effects (issue 13; off by default, and then the pixels are those of the model
above): motion blur (``exposure``: the coverage is the mean of ``exposure_subframes``
supersampled sub-frame rasters spread over that fraction of the frame interval; the truth
is that mean raster), camera shake (``shake_px``: the whole image shifted per frame, the
truth with it), elliptical rest shapes (``aspect``, ``aspect_angle``: the orifice
stretched by an area-keeping linear map about its centre) and drifting bubbles
(``n_bubbles``: bright or dark discs of radius ``bubble_radius_px``, like tracers on top
of the scene). Each draws from its own random stream, so the other draws do not change.

Kinds
-----
``oscillation``  mode-3 oscillation around a slightly contracted rest shape; amplitude
                 grows with the flow rate ``flow_mL_s``.
``closure``      growing oscillation, buckling of one lobe and collapse into a
                 three-armed coaptation slit (arms ``slit_width_px`` wide), which then
                 closes completely for the last frames (area 0).
``everted``      oscillation, then a snap to the larger everted orifice.
``leaks``        collapse into a slit that pinches into three separate leak channels.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

KINDS = ("oscillation", "closure", "everted", "leaks")
TUBE_DIAMETER_MM = 25.4


@dataclass(frozen=True)
class VideoScene:
    """Everything that defines one synthetic video (pixels, frames, grey levels)."""

    kind: str = "closure"
    n_frames: int = 240
    fps: float = 2000.0
    width: int = 320
    height: int = 320
    r0_px: float = 60.0
    centre_px: tuple[float, float] = (160.3, 158.7)
    polarity: str = "bright"  # orifice brighter ("bright") or darker than shell
    bit_depth: int = 8
    shell_level: float = 0.35  # fraction of full scale
    orifice_level: float = 0.85
    gradient: float = 0.25  # backlight tilt, relative change across the frame
    vignette: float = 0.15  # relative drop of the backlight at the corners
    glare: float = 0.10  # glare spot amplitude (fraction of full scale)
    flicker: float = 0.04  # relative LED flicker amplitude
    noise: float = 1.5  # sensor noise, grey levels (of the output depth)
    blur_px: float = 0.9  # optical blur, Gaussian sigma in pixels
    n_tracers: int = 6  # seeding particles crossing the frame
    tracer_radius_px: float = 2.0
    flow_mL_s: float = 10.0  # sets the oscillation amplitude
    slit_width_px: float = 3.0  # coaptation slit arm width
    tube_radius_px: float | None = 140.0  # inner tube wall radius (None: not visible)
    ss: int = 8  # supersampling factor
    seed: int = 0
    theta0: float = field(default=0.3)  # orientation of the mode-3 lobes
    # --- conditions of the robustness battery (defaults: the original image model) ---
    glare_dist: float = 1.45  # glare spot centre, distance from the orifice
    glare_angle: float = 2.2  # centre (r0 units) and direction (rad)
    glare_size: float = 0.25  # glare spot Gaussian sigma (r0 units)
    orifice_drift: float = 0.0  # relative change of the orifice (backlight)
    shell_drift: float = 0.0  # and of the shell level over the recording
    shell_texture: float = 0.0  # shell texture std (fraction of full scale)
    texture_px: float = 3.0  # texture correlation length (px)
    # --- issue 13 battery, second round (defaults: off, the pixels above unchanged) ---
    exposure: float = 0.0  # motion blur: shutter open this fraction of the frame interval
    exposure_subframes: int = 8  # supersampled sub-frames averaged over the exposure
    shake_px: float = 0.0  # camera shake: whole-frame shift amplitude per frame (px)
    aspect: float = 1.0  # elliptical rest shape: axis ratio (axes r0 sqrt(a), r0 / sqrt(a))
    aspect_angle: float = 0.0  # orientation of the long axis (rad)
    n_bubbles: int = 0  # drifting bright/dark discs (bubbles in the fluid)
    bubble_radius_px: tuple[float, float] = (2.0, 5.0)  # radius range

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if self.polarity not in ("bright", "dark"):
            raise ValueError("polarity must be 'bright' or 'dark'")

    @property
    def mm_per_px(self) -> float | None:
        return None if self.tube_radius_px is None else TUBE_DIAMETER_MM / (2 * self.tube_radius_px)


@dataclass
class Rendered:
    frames: np.ndarray  # (n, height, width) uint8 | uint16
    area_px2: np.ndarray  # (n,) exact area of the rendered orifice
    dS_px2: np.ndarray  # (n,) exact symmetric-difference area vs frame 0
    area_polygon_px2: np.ndarray
    t_s: np.ndarray
    closure_frame: int | None  # first frame of complete closure (area 0), if any
    scene: VideoScene

    def truth_table(self) -> dict[str, np.ndarray]:
        return {
            "frame": np.arange(self.area_px2.size),
            "t_s": self.t_s,
            "area_px2": self.area_px2,
            "dS_px2": self.dS_px2,
            "area_polygon_px2": self.area_polygon_px2,
        }


# --------------------------------------------------------------------------- shapes
_NTH = 2048
_TH = np.linspace(0.0, 2 * np.pi, _NTH, endpoint=False)


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def polar_polygon(cx: float, cy: float, r) -> np.ndarray:
    """(2048, 2) polygon of the polar radius ``r`` (px; a number, or one per angle of
    the module's angle grid) about ``(cx, cy)``."""
    return np.stack([cx + r * np.cos(_TH), cy + r * np.sin(_TH)], 1)


def closure_scene(design, **fields) -> VideoScene:
    """A trial video of a generated experiment (:mod:`valvectl.synth.trials`,
    :mod:`valvectl.synth.waits`): a ``closure`` scene with the ``design``'s camera and
    cone (its ``size_px`` square frame, ``r0_px``, ``tube_radius_px``, ``supersample``),
    the orifice centred off the pixel grid at ``(size/2 + 0.3, size/2 - 0.3)``, optical
    blur 0.8 px; ``fields``: the trial's other :class:`VideoScene` fields."""
    s = design.size_px
    c = s / 2 + 0.3
    return VideoScene(
        kind="closure",
        width=s,
        height=s,
        centre_px=(c, c - 0.6),
        r0_px=design.r0_px,
        tube_radius_px=design.tube_radius_px,
        ss=design.supersample,
        blur_px=0.8,
        **fields,
    )


def _slit_r(theta, theta0, arm_len, half_w):
    """Polar radius of the union of three rectangles (arms) from the centre."""
    r = np.zeros_like(theta)
    for k in range(3):
        beta = np.angle(np.exp(1j * (theta - theta0 - 2 * np.pi * k / 3)))
        cb, sb = np.cos(beta), np.abs(np.sin(beta))
        with np.errstate(divide="ignore"):
            side = np.where(sb > 0, half_w / np.maximum(sb, 1e-300), np.inf)
            end = np.where(cb > 0, arm_len / np.maximum(cb, 1e-300), 0.0)
        rk = np.where(cb > 0, np.minimum(side, end), 0.0)
        r = np.maximum(r, rk)
    return r


def _shapes(sc: VideoScene, rng: np.random.Generator, offsets=None):
    """Per frame: list of polygons (each (m, 2) float, px, pixel centres at integers).

    ``offsets`` (s, relative to each frame's time): per frame a list, one polygon list
    per offset instead (the sub-frames of a motion-blurred exposure; the phase noise is
    the frame's)."""
    n = sc.n_frames
    t = np.arange(n) / sc.fps
    phase_noise = np.cumsum(rng.normal(0, 0.02, n))
    if offsets is None:
        out = [_polys_at(sc, t[i], phase_noise[i]) for i in range(n)]
    else:
        out = [[_polys_at(sc, t[i] + o, phase_noise[i]) for o in offsets] for i in range(n)]
    return out, t


def _polys_at(sc: VideoScene, ti: float, phase: float) -> list:
    """The orifice's polygons at time ``ti`` (s) with the oscillation phase noise
    ``phase`` (rad); the elliptical stretch (``aspect``) applied about the centre."""
    polys = _polys_round(sc, ti, phase)
    if sc.aspect != 1.0 and polys:
        ca, sa = np.cos(sc.aspect_angle), np.sin(sc.aspect_angle)
        rot = np.array([[ca, -sa], [sa, ca]])
        m = rot @ np.diag([np.sqrt(sc.aspect), 1 / np.sqrt(sc.aspect)]) @ rot.T  # det 1
        c = np.asarray(sc.centre_px)
        polys = [(p - c) @ m.T + c for p in polys]
    return polys


def _polys_round(sc: VideoScene, ti: float, phase: float) -> list:
    n = sc.n_frames
    omega = 2 * np.pi * 60.0  # oscillation angular frequency, rad/s
    r0 = sc.r0_px
    cx, cy = sc.centre_px
    eps_q = 0.012 * sc.flow_mL_s / 10.0  # amplitude grows with the flow rate
    T = n / sc.fps
    contraction = 0.03 * (sc.flow_mL_s / 10.0) * (ti / (0.15 * T)) * np.exp(1 - ti / (0.15 * T))
    eps = eps_q * (1 - np.exp(-ti / (0.1 * T))) * np.sin(omega * ti + phase)
    th = _TH
    polys = []
    if sc.kind == "oscillation" or (sc.kind == "everted" and ti < 0.5 * T):
        r = r0 * (
            1
            - contraction
            + eps * np.cos(3 * (th - sc.theta0))
            + 0.3 * eps * np.cos(2 * (th - 1.0))
        )
        polys = [r]
    elif sc.kind == "everted":
        s = _smoothstep((ti - 0.5 * T) / (0.08 * T))
        r_ev = r0 * (1.12 + 0.5 * eps * np.cos(3 * (th - sc.theta0 - 0.5)))
        r_n = r0 * (1 - contraction + eps * np.cos(3 * (th - sc.theta0)))
        polys = [(1 - s) * r_n + s * r_ev]
    else:  # closure / leaks
        grow = np.exp(3.0 * ti / T) - 1.0
        eps_g = eps_q * grow * np.sin(omega * ti + phase)
        r_osc = r0 * (
            1
            - contraction
            + eps_g * np.cos(3 * (th - sc.theta0))
            - 0.15
            * _smoothstep((ti - 0.35 * T) / (0.1 * T))
            * np.clip(np.cos(th - sc.theta0 - np.pi / 3), 0, None) ** 4
        )
        s = _smoothstep((ti - 0.45 * T) / (0.15 * T))
        half_w = 0.5 * sc.slit_width_px
        if sc.kind == "closure":
            # the slit closes completely over the last ~12% of the video
            half_w *= 1 - _smoothstep((ti - 0.80 * T) / (0.08 * T))
        r_y = _slit_r(th, sc.theta0 + np.pi / 3, 0.9 * r0, half_w)
        p = _smoothstep((ti - 0.62 * T) / (0.1 * T)) if sc.kind == "leaks" else 0.0
        if p <= 0:
            r = (1 - s) * r_osc + s * r_y
            if r.max() <= 0.05:
                return []
            return [polar_polygon(cx, cy, r)]
        # pinch: the slit splits into three separate elliptic leak channels
        u = np.linspace(0, 2 * np.pi, 256, endpoint=False)
        for k in range(3):
            phi = sc.theta0 + np.pi / 3 + 2 * np.pi * k / 3
            a = 0.3 * r0 * (1 - 0.4 * p) * (1 + 0.1 * k)
            b = half_w * (1 - 0.3 * p)
            ex = 0.5 * r0 * np.cos(phi) + a * np.cos(u) * np.cos(phi) - b * np.sin(u) * np.sin(phi)
            ey = 0.5 * r0 * np.sin(phi) + a * np.cos(u) * np.sin(phi) + b * np.sin(u) * np.cos(phi)
            polys.append(np.stack([cx + ex, cy + ey], 1))
        return polys
    return [polar_polygon(cx, cy, r) for r in polys]


def _poly_area(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


# --------------------------------------------------------------------------- render
def render(sc: VideoScene) -> Rendered:
    """Render the scene; returns frames and the exact per-frame ground truth."""
    rng = np.random.default_rng(sc.seed)
    if sc.exposure > 0:
        k = max(int(sc.exposure_subframes), 1)
        offsets = ((np.arange(k) + 0.5) / k - 0.5) * sc.exposure / sc.fps
        sub, t = _shapes(sc, rng, offsets)
        return rasterise(sc, sub, t, rng, subframes=True)
    shapes, t = _shapes(sc, rng)
    return rasterise(sc, shapes, t, rng)


def shake_offsets(sc: VideoScene) -> np.ndarray:
    """(n, 2) whole-frame shift (dx, dy) in px of each frame (camera shake): a 25-45 Hz
    vibration plus jitter, scaled so that the largest shift is ``shake_px``; zeros
    without shake. Its own random stream (the scene's other draws are unchanged)."""
    n = sc.n_frames
    if sc.shake_px <= 0:
        return np.zeros((n, 2))
    g = np.random.default_rng([sc.seed, 11])
    t = np.arange(n) / sc.fps
    f = g.uniform(25.0, 45.0, 2)
    ph = g.uniform(0, 2 * np.pi, 2)
    d = 0.7 * np.sin(2 * np.pi * f * t[:, None] + ph) + 0.3 * g.standard_normal((n, 2))
    d -= d[0]  # the reference (first) frame unshifted
    return d * (sc.shake_px / max(float(np.hypot(d[:, 0], d[:, 1]).max()), 1e-12))


def _light_fields(sc: VideoScene, xx, yy, lev_cx, lev_cy):
    """Backlight (tilt, vignetting), glare spot and tube wall on the pixel grid ``xx``,
    ``yy`` (shifted by the camera shake when there is one)."""
    H, W = sc.height, sc.width
    cx, cy = lev_cx, lev_cy
    u, v = (xx - W / 2) / W, (yy - H / 2) / H
    light = (1 + sc.gradient * (0.8 * u + 0.6 * v)) * (1 - sc.vignette * 2 * (u * u + v * v))
    gd, ga = sc.glare_dist * sc.r0_px, sc.glare_angle
    gx, gy = (
        (cx + 1.45 * sc.r0_px * np.cos(2.2), cy + 1.45 * sc.r0_px * np.sin(2.2))
        if (sc.glare_dist, ga) == (1.45, 2.2)
        else (cx + gd * np.cos(ga), cy + gd * np.sin(ga))
    )
    glare = sc.glare * np.exp(
        -((xx - gx) ** 2 + (yy - gy) ** 2) / (2 * (sc.glare_size * sc.r0_px) ** 2)
    )
    wall = np.ones((H, W))
    if sc.tube_radius_px is not None:
        rr = np.hypot(xx - cx, yy - cy)
        wall = 0.35 + 0.65 * np.clip(sc.tube_radius_px + 0.5 - rr, 0, 1)
    return light, glare, wall


def _discs(img, xx, yy, pos, radius, fn):
    """Apply ``fn(patch, coverage)`` in place around each disc centre of ``pos``."""
    H, W = img.shape
    for (px, py), rad in zip(pos, radius, strict=True):
        ix, iy = int(px), int(py)
        m = int(np.ceil(rad)) + 2
        a0, a1 = max(iy - m, 0), min(iy + m + 1, H)
        b0, b1 = max(ix - m, 0), min(ix + m + 1, W)
        if a1 <= a0 or b1 <= b0:
            continue
        d = np.hypot(xx[a0:a1, b0:b1] - px, yy[a0:a1, b0:b1] - py)
        cov = np.clip(rad + 0.5 - d, 0, 1)
        img[a0:a1, b0:b1] = fn(img[a0:a1, b0:b1], cov)


def rasterise(
    sc: VideoScene,
    shapes,
    t: np.ndarray,
    rng: np.random.Generator,
    *,
    subframes: bool = False,
) -> Rendered:
    """Frames and exact truth for given per-frame polygons ``shapes`` (list of lists of
    (m, 2) px arrays) at times ``t`` (s): the image model of the module docstring, with
    the scene's light, glare, tube wall, flicker, tracers, blur and noise drawn from
    ``rng`` (after the shapes). Other generators (:mod:`valvectl.synth.waits`) supply
    their own shapes.

    ``subframes``: each ``shapes[i]`` is a list of polygon lists, the sub-frames of one
    exposure (motion blur): the frame's coverage is their mean, and so is its truth
    (area = mean sub-frame raster area; dS = sum of |mean raster - reference's mean
    raster|). Camera shake (``sc.shake_px``) shifts the whole image of each frame
    (orifice, light, glare, wall, texture, tracers, bubbles) by :func:`shake_offsets`;
    the truth moves with it (dS counts the shift against the unshifted reference)."""
    import cv2

    ss, shift = sc.ss, 6
    cx, cy = sc.centre_px
    half = int(np.ceil(1.4 * sc.r0_px)) + 4
    if sc.aspect != 1.0:  # the stretched shape needs room along its long axis
        half = int(np.ceil(1.4 * sc.r0_px * np.sqrt(sc.aspect))) + 4
    shk = shake_offsets(sc)
    if sc.shake_px > 0:
        half += int(np.ceil(sc.shake_px)) + 1
    x0, y0 = int(round(cx)) - half, int(round(cy)) - half
    box = 2 * half
    # an orifice (with its 40% margin) partly outside the frame: rendered on a padded
    # grid, the truth counts only the supersamples inside the frame
    pad = max(0, -x0, -y0, x0 + box - sc.width, y0 + box - sc.height)

    H, W = sc.height, sc.width
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    light, glare, wall = _light_fields(sc, xx, yy, cx, cy)
    if sc.polarity == "bright":
        lev_shell, lev_orif = sc.shell_level, sc.orifice_level
    else:
        # exposure with headroom above the lit shell (glare, bright tracers)
        lev_shell, lev_orif = 0.82 * sc.orifice_level, sc.shell_level * 0.4
    fl = 1 + sc.flicker * (0.7 * np.sin(2 * np.pi * 100 * t) + 0.3 * rng.standard_normal(t.size))
    full = 2**sc.bit_depth - 1
    dtype = np.uint8 if sc.bit_depth <= 8 else np.uint16

    # tracers: straight lines across the orifice region
    tr_p0 = rng.uniform(-1, 1, (sc.n_tracers, 2)) * sc.r0_px * 1.2 + [cx, cy]
    ang = rng.uniform(0, 2 * np.pi, sc.n_tracers)
    speed = rng.uniform(0.5, 2.0, sc.n_tracers) * sc.r0_px / (0.1 * sc.n_frames)
    tr_v = np.stack([np.cos(ang), np.sin(ang)], 1) * speed[:, None]

    if sc.n_bubbles:  # their own random stream (the draws above are unchanged)
        brng = np.random.default_rng([sc.seed, 12])
        nb = sc.n_bubbles
        bu_p0 = brng.uniform(-1, 1, (nb, 2)) * sc.r0_px * 1.3 + [cx, cy]
        bu_r = brng.uniform(*sc.bubble_radius_px, nb)
        b_ang = -np.pi / 2 + brng.uniform(-1.0, 1.0, nb)  # buoyant: mostly upwards
        b_speed = brng.uniform(0.1, 0.6, nb)
        bu_v = np.stack([np.cos(b_ang), np.sin(b_ang)], 1) * b_speed[:, None]
        bu_bright = brng.random(nb) < 0.5
        bu_c = brng.uniform(0.5, 0.9, nb)  # contrast

    extra = sc.orifice_drift != 0 or sc.shell_drift != 0 or sc.shell_texture != 0
    tex = 0.0
    if sc.shell_texture:
        # fixed shell texture (its own random stream: the other draws are unchanged)
        trng = np.random.default_rng([sc.seed, 7])
        tex = cv2.GaussianBlur(trng.standard_normal((H, W)), (0, 0), sc.texture_px)
        tex *= sc.shell_texture / max(float(tex.std()), 1e-12)
    ramp = np.arange(sc.n_frames) / max(sc.n_frames - 1, 1)

    frames = np.empty((sc.n_frames, H, W), dtype)
    area = np.zeros(sc.n_frames)
    area_poly = np.zeros(sc.n_frames)
    dS = np.zeros(sc.n_frames)
    ref_mask = None
    can = np.zeros((box * ss, box * ss), np.uint8)
    closure_frame = None

    def fill(polys, dx, dy):
        can[:] = 0
        if polys:
            pts = [
                np.round((((p + [dx, dy] - [x0, y0]) + 0.5) * ss - 0.5) * (1 << shift)).astype(
                    np.int32
                )
                for p in polys
            ]
            cv2.fillPoly(can, pts, 1, lineType=cv2.LINE_8, shift=shift)

    for i, polys in enumerate(shapes):
        dx, dy = shk[i]
        if subframes:
            k = len(polys)
            acc = np.zeros(can.shape, np.uint16)
            for sub in polys:
                fill(sub, dx, dy)
                acc += can
            area_poly[i] = np.mean([sum(_poly_area(p) for p in sub) for sub in polys])
            acc_i = acc
        else:
            k = 1
            fill(polys, dx, dy)
            area_poly[i] = sum(_poly_area(p) for p in polys)
            acc_i = can
        den = k * ss**2
        if ref_mask is None:
            ref_mask = acc_i.copy()
        if subframes:
            diff = np.abs(acc_i.astype(np.int32) - ref_mask)
        else:
            diff = acc_i != ref_mask
        if pad == 0:
            area[i] = acc_i.sum(dtype=np.int64) / den
            dS[i] = (diff.sum(dtype=np.int64) if subframes else np.count_nonzero(diff)) / den
            c = np.zeros((H, W))
            c[y0 : y0 + box, x0 : x0 + box] = acc_i.reshape(box, ss, box, ss).sum((1, 3)) / den
        else:
            cp = np.zeros((H + 2 * pad, W + 2 * pad))
            xp = np.zeros_like(cp)
            cp[y0 + pad : y0 + pad + box, x0 + pad : x0 + pad + box] = acc_i.reshape(
                box, ss, box, ss
            ).sum((1, 3), dtype=np.int64)
            xp[y0 + pad : y0 + pad + box, x0 + pad : x0 + pad + box] = diff.reshape(
                box, ss, box, ss
            ).sum((1, 3), dtype=np.int64)
            c = cp[pad : pad + H, pad : pad + W] / den
            area[i] = cp[pad : pad + H, pad : pad + W].sum() / den
            dS[i] = xp[pad : pad + H, pad : pad + W].sum() / den
        if area[i] == 0 and closure_frame is None:
            closure_frame = i
        if dx or dy:  # camera shake: the whole image moves with the orifice
            light_i, glare_i, wall_i = _light_fields(sc, xx - dx, yy - dy, cx, cy)
            tex_i = tex
            if sc.shell_texture:
                m = np.float64([[1, 0, dx], [0, 1, dy]])
                tex_i = cv2.warpAffine(
                    tex, m, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
                )
        else:
            light_i, glare_i, wall_i, tex_i = light, glare, wall, tex
        if extra:
            ls = lev_shell * (1 + sc.shell_drift * ramp[i]) + tex_i
            lo = lev_orif * (1 + sc.orifice_drift * ramp[i])
            img = light_i * fl[i] * (ls * (1 - c) + lo * c) * wall_i + glare_i * (1 - c)
        else:
            img = light_i * fl[i] * (lev_shell + (lev_orif - lev_shell) * c) * wall_i + glare_i * (
                1 - c
            )
        if sc.n_tracers:
            pos = tr_p0 + tr_v * (i - sc.n_frames / 2) + [dx, dy]
            for px, py in pos:
                ix, iy = int(px), int(py)
                if not (-10 < ix < W + 10 and -10 < iy < H + 10):
                    continue
                m = 6 if sc.tracer_radius_px <= 5 else int(np.ceil(sc.tracer_radius_px)) + 2
                a0, a1 = max(iy - m, 0), min(iy + m + 1, H)
                b0, b1 = max(ix - m, 0), min(ix + m + 1, W)
                if a1 <= a0 or b1 <= b0:
                    continue
                d = np.hypot(xx[a0:a1, b0:b1] - px, yy[a0:a1, b0:b1] - py)
                cov_t = np.clip(sc.tracer_radius_px + 0.5 - d, 0, 1)
                if sc.polarity == "bright":
                    img[a0:a1, b0:b1] *= 1 - 0.85 * cov_t
                else:  # front-lit white particles: brighter than the shell
                    img[a0:a1, b0:b1] += (0.98 - img[a0:a1, b0:b1]) * 0.9 * cov_t
        if sc.n_bubbles:
            pos = bu_p0 + bu_v * i + [dx, dy]
            for j in range(sc.n_bubbles):
                cj = bu_c[j]
                if bu_bright[j]:  # a bright disc (light focused by the bubble)
                    fn = lambda p, cov, cj=cj: p + (0.98 - p) * cj * cov  # noqa: E731
                else:  # a dark disc (light scattered away)
                    fn = lambda p, cov, cj=cj: p * (1 - cj * cov)  # noqa: E731
                _discs(img, xx, yy, pos[j : j + 1], bu_r[j : j + 1], fn)
        if sc.blur_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), sc.blur_px)
        img = img * full + rng.normal(0, sc.noise, img.shape)
        frames[i] = np.clip(np.rint(img), 0, full).astype(dtype)
    return Rendered(
        frames=frames,
        area_px2=area,
        dS_px2=dS,
        area_polygon_px2=area_poly,
        t_s=t,
        closure_frame=closure_frame,
        scene=sc,
    )


#: the battery's fields (issue 13): written only when set, so that ``synth video``
#: writes the same scene.json bytes as before they existed (sample_data/video/SHA256SUMS)
_OPTIONAL = (
    "glare_dist",
    "glare_angle",
    "glare_size",
    "orifice_drift",
    "shell_drift",
    "shell_texture",
    "texture_px",
    "exposure",
    "exposure_subframes",
    "shake_px",
    "aspect",
    "aspect_angle",
    "n_bubbles",
    "bubble_radius_px",
)


def scene_dict(sc: VideoScene) -> dict:
    d = asdict(sc)
    default = VideoScene()
    for k in _OPTIONAL:
        if d[k] == getattr(default, k):
            del d[k]
    return d


def sample_scenes(seed: int) -> dict[str, VideoScene]:
    """The scenes of ``valvectl synth video`` (names -> scenes), small enough for git
    (sample_data/video: ~3 MB in all)."""
    base = VideoScene(
        n_frames=200,
        fps=1000.0,
        width=256,
        height=256,
        centre_px=(128.4, 127.6),
        r0_px=50.0,
        tube_radius_px=115.0,
        seed=seed,
    )
    scenes = {}
    for j, q in enumerate((4.0, 8.0, 12.0)):
        scenes[f"oscillation_q{int(q):02d}"] = replace(
            base, kind="oscillation", flow_mL_s=q, n_frames=120, seed=seed + j
        )
    scenes["closure_bright"] = replace(base, kind="closure", flow_mL_s=12.0, seed=seed + 10)
    scenes["closure_dark"] = replace(
        base,
        kind="closure",
        polarity="dark",
        bit_depth=12,
        noise=12.0,
        flow_mL_s=12.0,
        seed=seed + 11,
        width=128,
        height=128,
        centre_px=(64.3, 63.8),
        r0_px=30.0,
        tube_radius_px=60.0,
        n_frames=60,
        slit_width_px=3.0,
    )
    scenes["everted"] = replace(base, kind="everted", n_frames=150, seed=seed + 12)
    scenes["leaks"] = replace(base, kind="leaks", seed=seed + 13, slit_width_px=4.0)
    return scenes
