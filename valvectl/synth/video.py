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


def _shapes(sc: VideoScene, rng: np.random.Generator):
    """Per frame: list of polygons (each (m, 2) float, px, pixel centres at integers)."""
    n = sc.n_frames
    t = np.arange(n) / sc.fps
    omega = 2 * np.pi * 60.0  # oscillation angular frequency, rad/s
    r0 = sc.r0_px
    cx, cy = sc.centre_px
    eps_q = 0.012 * sc.flow_mL_s / 10.0  # amplitude grows with the flow rate
    phase_noise = np.cumsum(rng.normal(0, 0.02, n))
    out = []
    T = n / sc.fps
    for i in range(n):
        ti = t[i]
        contraction = 0.03 * (sc.flow_mL_s / 10.0) * (ti / (0.15 * T)) * np.exp(1 - ti / (0.15 * T))
        eps = eps_q * (1 - np.exp(-ti / (0.1 * T))) * np.sin(omega * ti + phase_noise[i])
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
            eps_g = eps_q * grow * np.sin(omega * ti + phase_noise[i])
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
                polys = (
                    [np.stack([cx + r * np.cos(th), cy + r * np.sin(th)], 1)]
                    if r.max() > 0.05
                    else []
                )
            else:
                # pinch: the slit splits into three separate elliptic leak channels
                u = np.linspace(0, 2 * np.pi, 256, endpoint=False)
                for k in range(3):
                    phi = sc.theta0 + np.pi / 3 + 2 * np.pi * k / 3
                    a = 0.3 * r0 * (1 - 0.4 * p) * (1 + 0.1 * k)
                    b = half_w * (1 - 0.3 * p)
                    ex = (
                        0.5 * r0 * np.cos(phi)
                        + a * np.cos(u) * np.cos(phi)
                        - b * np.sin(u) * np.sin(phi)
                    )
                    ey = (
                        0.5 * r0 * np.sin(phi)
                        + a * np.cos(u) * np.sin(phi)
                        + b * np.sin(u) * np.cos(phi)
                    )
                    polys.append(np.stack([cx + ex, cy + ey], 1))
            out.append(polys)
            continue
        out.append([np.stack([cx + r * np.cos(th), cy + r * np.sin(th)], 1) for r in polys])
    return out, t


def _poly_area(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


# --------------------------------------------------------------------------- render
def render(sc: VideoScene) -> Rendered:
    """Render the scene; returns frames and the exact per-frame ground truth."""
    rng = np.random.default_rng(sc.seed)
    shapes, t = _shapes(sc, rng)
    return rasterise(sc, shapes, t, rng)


def rasterise(sc: VideoScene, shapes, t: np.ndarray, rng: np.random.Generator) -> Rendered:
    """Frames and exact truth for given per-frame polygons ``shapes`` (list of lists of
    (m, 2) px arrays) at times ``t`` (s): the image model of the module docstring, with
    the scene's light, glare, tube wall, flicker, tracers, blur and noise drawn from
    ``rng`` (after the shapes). Other generators (:mod:`valvectl.synth.waits`) supply
    their own shapes."""
    import cv2

    ss, shift = sc.ss, 6
    cx, cy = sc.centre_px
    half = int(np.ceil(1.4 * sc.r0_px)) + 4
    x0, y0 = int(round(cx)) - half, int(round(cy)) - half
    box = 2 * half
    # an orifice (with its 40% margin) partly outside the frame: rendered on a padded
    # grid, the truth counts only the supersamples inside the frame
    pad = max(0, -x0, -y0, x0 + box - sc.width, y0 + box - sc.height)

    H, W = sc.height, sc.width
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    u, v = (xx - W / 2) / W, (yy - H / 2) / H
    light = (1 + sc.gradient * (0.8 * u + 0.6 * v)) * (1 - sc.vignette * 2 * (u * u + v * v))
    gx, gy = cx + 1.45 * sc.r0_px * np.cos(2.2), cy + 1.45 * sc.r0_px * np.sin(2.2)
    gd, ga = sc.glare_dist * sc.r0_px, sc.glare_angle
    gx, gy = (
        (cx + 1.45 * sc.r0_px * np.cos(2.2), cy + 1.45 * sc.r0_px * np.sin(2.2))
        if (sc.glare_dist, ga) == (1.45, 2.2)
        else (cx + gd * np.cos(ga), cy + gd * np.sin(ga))
    )
    glare = sc.glare * np.exp(
        -((xx - gx) ** 2 + (yy - gy) ** 2) / (2 * (sc.glare_size * sc.r0_px) ** 2)
    )
    if sc.polarity == "bright":
        lev_shell, lev_orif = sc.shell_level, sc.orifice_level
    else:
        # exposure with headroom above the lit shell (glare, bright tracers)
        lev_shell, lev_orif = 0.82 * sc.orifice_level, sc.shell_level * 0.4
    wall = np.ones((H, W))
    if sc.tube_radius_px is not None:
        rr = np.hypot(xx - cx, yy - cy)
        wall = 0.35 + 0.65 * np.clip(sc.tube_radius_px + 0.5 - rr, 0, 1)
    fl = 1 + sc.flicker * (0.7 * np.sin(2 * np.pi * 100 * t) + 0.3 * rng.standard_normal(t.size))
    full = 2**sc.bit_depth - 1
    dtype = np.uint8 if sc.bit_depth <= 8 else np.uint16

    # tracers: straight lines across the orifice region
    tr_p0 = rng.uniform(-1, 1, (sc.n_tracers, 2)) * sc.r0_px * 1.2 + [cx, cy]
    ang = rng.uniform(0, 2 * np.pi, sc.n_tracers)
    speed = rng.uniform(0.5, 2.0, sc.n_tracers) * sc.r0_px / (0.1 * sc.n_frames)
    tr_v = np.stack([np.cos(ang), np.sin(ang)], 1) * speed[:, None]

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
    for i, polys in enumerate(shapes):
        can[:] = 0
        if polys:
            pts = [
                np.round((((p - [x0, y0]) + 0.5) * ss - 0.5) * (1 << shift)).astype(np.int32)
                for p in polys
            ]
            cv2.fillPoly(can, pts, 1, lineType=cv2.LINE_8, shift=shift)
        area_poly[i] = sum(_poly_area(p) for p in polys)
        if ref_mask is None:
            ref_mask = can.copy()
        if pad == 0:
            area[i] = can.sum(dtype=np.int64) / ss**2
            dS[i] = np.count_nonzero(can != ref_mask) / ss**2
            c = np.zeros((H, W))
            c[y0 : y0 + box, x0 : x0 + box] = can.reshape(box, ss, box, ss).sum((1, 3)) / ss**2
        else:
            cp = np.zeros((H + 2 * pad, W + 2 * pad))
            xp = np.zeros_like(cp)
            cp[y0 + pad : y0 + pad + box, x0 + pad : x0 + pad + box] = can.reshape(
                box, ss, box, ss
            ).sum((1, 3), dtype=np.int64)
            xp[y0 + pad : y0 + pad + box, x0 + pad : x0 + pad + box] = (
                (can != ref_mask).reshape(box, ss, box, ss).sum((1, 3), dtype=np.int64)
            )
            c = cp[pad : pad + H, pad : pad + W] / ss**2
            area[i] = cp[pad : pad + H, pad : pad + W].sum() / ss**2
            dS[i] = xp[pad : pad + H, pad : pad + W].sum() / ss**2
        if area[i] == 0 and closure_frame is None:
            closure_frame = i
        if extra:
            ls = lev_shell * (1 + sc.shell_drift * ramp[i]) + tex
            lo = lev_orif * (1 + sc.orifice_drift * ramp[i])
            img = light * fl[i] * (ls * (1 - c) + lo * c) * wall + glare * (1 - c)
        else:
            img = light * fl[i] * (lev_shell + (lev_orif - lev_shell) * c) * wall + glare * (1 - c)
        if sc.n_tracers:
            pos = tr_p0 + tr_v * (i - sc.n_frames / 2)
            for px, py in pos:
                ix, iy = int(px), int(py)
                if not (-10 < ix < W + 10 and -10 < iy < H + 10):
                    continue
                a0, a1 = max(iy - 6, 0), min(iy + 7, H)
                b0, b1 = max(ix - 6, 0), min(ix + 7, W)
                if a1 <= a0 or b1 <= b0:
                    continue
                d = np.hypot(xx[a0:a1, b0:b1] - px, yy[a0:a1, b0:b1] - py)
                cov_t = np.clip(sc.tracer_radius_px + 0.5 - d, 0, 1)
                if sc.polarity == "bright":
                    img[a0:a1, b0:b1] *= 1 - 0.85 * cov_t
                else:  # front-lit white particles: brighter than the shell
                    img[a0:a1, b0:b1] += (0.98 - img[a0:a1, b0:b1]) * 0.9 * cov_t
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


def scene_dict(sc: VideoScene) -> dict:
    return asdict(sc)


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
