"""A randomised condition battery for the orifice video analysis, scored against the
rendered raster.

Each *condition* draws its scene from a seed: a closing orifice (collapse into a
three-armed slit, then complete closure) under one kind of difficulty whose strength,
size and position are random within the condition's range (glare spots far on the shell,
at the orifice edge or under the orifice; backlight and shell levels drifting separately
or together; vignetting; shell texture; sensor noise; optical blur; tracers; small and
large orifices; MJPG at several qualities; a 16-bit dark orifice; an orifice partly
outside the frame). The rest of the scene (centre, lobe orientation, flicker, the mild
default backlight tilt and noise) is random too. Second round (``NEW_CONDITIONS``; the
first round's scenes and seeds unchanged): motion blur during the fast collapse (truth =
the mean raster of the exposure's sub-frames), camera shake up to 2 px, elliptical rest
shapes, strong LED flicker (with and without exposure headroom), bubbles, tracers up to
5 px, a size sweep (r0 20-200 px in 128²-1,024² frames), and the file formats through
real files and the real readers (MJPG AVI at quality 30-90, FFV1 AVI, 12/16-bit TIFF,
``.cine`` 8-bit, 12-bit in 16 and packed 12-bit), and the orifice touching the frame
edge.

:func:`render_condition` gives the frames and the truth (the supersampled raster the
frames were rendered from: area and dS per frame); :func:`run_condition` analyses the
frames with :func:`valvectl.video.analyze.analyze` and scores it (:func:`score`):

- ``area_rms``, ``area_max``: relative area error over the frames whose true area is
  > 2% of S0 (RMS and max);
- ``ds_rms``: RMS error of dS as a fraction of the maximum true dS;
- ``closure_err``: detected minus true closure frame (first frame with S < 0.1 S0
  for the detector's 3 frames), ``None`` if one of them is missing;
- ``flagged``: fraction of the frames with a quality flag;
- ``area_rms_unflagged``, ``area_max_unflagged``: the same over the unflagged frames;
  ``warnings``: how many quality warnings the user was shown;
- ``z_rms``: RMS of the z-scores (area error / predicted ``area_sd``,
  :mod:`valvectl.video.uncertainty`) over the frames with S > 2 % S0; ``z_rms_slit``:
  over those with 2 % < S < 10 % S0 (slits, where the flag matters); ``flagged_sd``:
  fraction of the frames flagged ``area_uncertain``.

:func:`verdict`: ``yes`` (within the issue's limits), ``flagged`` / ``refused`` (not,
but honest: the frames beyond the limits flagged and warned, or the recording refused),
``no`` (wrong numbers on unflagged frames).

:func:`battery` runs conditions x seeds and keeps, per condition, the worst seed of each
number (:func:`worst_table`). ``python -m valvectl.synth.video_battery`` prints it;
``valvectl bench --only video_battery`` / :mod:`valvectl.bench.video_battery` is the
benchmark section (BENCHMARKS.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

import numpy as np

from valvectl.synth.video import Rendered, VideoScene, render

# acceptance limits of issue 13 (worst seed per condition)
AREA_RMS, AREA_MAX, DS_RMS = 0.005, 0.03, 0.02


@dataclass(frozen=True)
class Condition:
    name: str
    draw: Callable[[np.random.Generator], dict]  # scene overrides from the seed
    size: int = 160  # frame width = height (px)
    r0: tuple[float, float] = (34.0, 40.0)  # orifice radius range (px)
    codec: str = "lossless"  # "lossless" | "mjpg" (quality drawn)
    quality: tuple[int, int] = (95, 95)
    note: str = ""
    expect_flag: bool = False  # the condition must be flagged
    # --- second round (issue 13 item 1): the rest unchanged for the conditions above ---
    n_frames: int | None = None  # frames (None: the caller's, default 120)
    fmt: str = "memory"  # "memory" (ArraySource) or a real file read by the real reader:
    # "avi_mjpg" | "avi_ffv1" | "tiff" | "cine" | "cine_packed12"


def _u(rng, a, b):
    return float(rng.uniform(a, b))


def _flicker(f: float) -> dict:
    """Flicker ``f`` with the exposure lowered so that its peaks do not clip."""
    k = 1 + 1.3 * f
    return {"flicker": f, "shell_level": 0.35 / k, "orifice_level": 0.85 / k}


def _polarity(rng) -> dict:
    return {"polarity": "dark" if rng.random() < 0.5 else "bright"}


CONDITIONS: dict[str, Condition] = {
    c.name: c
    for c in [
        Condition("baseline", lambda g: {}),
        Condition(
            "glare_far",
            lambda g: {
                "glare": _u(g, 0.1, 0.3),
                "glare_dist": _u(g, 1.3, 1.8),
                "glare_size": _u(g, 0.15, 0.35),
            },
            note="glare 0.1-0.3 FS, sigma 0.15-0.35 r0, 1.3-1.8 r0 from the centre",
        ),
        Condition(
            "glare_edge",
            lambda g: {
                "glare": _u(g, 0.1, 0.25),
                "glare_dist": _u(g, 0.9, 1.1),
                "glare_size": _u(g, 0.15, 0.35),
            },
            note="glare 0.1-0.25 FS at 0.9-1.1 r0 (on the edge)",
        ),
        Condition(
            "glare_centre",
            lambda g: {
                "glare": _u(g, 0.1, 0.25),
                "glare_dist": _u(g, 0, 0.3),
                "glare_size": _u(g, 0.15, 0.35),
            },
            note="glare 0.1-0.25 FS under the orifice (appears as it closes)",
        ),
        Condition(
            "glare_saturating",
            lambda g: {
                "glare": _u(g, 0.6, 0.9),
                "glare_dist": _u(g, 0.9, 1.2),
                "glare_size": _u(g, 0.15, 0.3),
            },
            note="glare 0.6-0.9 FS at the edge: saturates (must be flagged)",
            expect_flag=True,
        ),
        Condition(
            "drift_backlight",
            lambda g: {"orifice_drift": _u(g, -0.3, 0.3)},
            note="orifice (backlight) level drifts by -30..+30% over the recording",
        ),
        Condition(
            "drift_shell",
            lambda g: {"shell_drift": _u(g, -0.3, 0.3)},
            note="shell level drifts by -30..+30%",
        ),
        Condition(
            "drift_both",
            lambda g: {"orifice_drift": _u(g, -0.3, 0.3), "shell_drift": _u(g, -0.3, 0.3)},
            note="both, independently",
        ),
        Condition(
            "vignette",
            lambda g: {"vignette": _u(g, 0.3, 0.5), "gradient": _u(g, 0.2, 0.4)},
            note="vignetting 0.3-0.5, tilt 0.2-0.4",
        ),
        Condition(
            "texture",
            lambda g: {"shell_texture": _u(g, 0.016, 0.047), "texture_px": _u(g, 1.5, 6.0)},
            note="shell texture std 4-12 grey levels (+-10-30 peak), correlation 1.5-6 px",
        ),
        Condition(
            "texture_strong",
            lambda g: {"shell_texture": _u(g, 0.06, 0.12), "texture_px": _u(g, 1.5, 6.0)},
            note="shell texture std 15-30 grey levels (must be flagged)",
            expect_flag=True,
        ),
        Condition("noise", lambda g: {"noise": _u(g, 1.0, 12.0)}, note="noise 1-12 grey levels"),
        Condition("blur", lambda g: {"blur_px": _u(g, 0.5, 3.0)}, note="optical blur 0.5-3 px"),
        Condition(
            "tracers",
            lambda g: {"n_tracers": int(g.integers(0, 41)), "tracer_radius_px": _u(g, 1.0, 3.0)},
            note="0-40 tracers, radius 1-3 px",
        ),
        Condition("small", lambda g: {}, size=96, r0=(20.0, 26.0), note="r0 20-26 px"),
        Condition(
            "large",
            lambda g: {"slit_width_px": _u(g, 3.0, 6.0)},
            size=560,
            r0=(150.0, 195.0),
            note="r0 150-195 px (slow)",
        ),
        Condition("mjpg", lambda g: {}, codec="mjpg", quality=(50, 95), note="JPEG quality 50-95"),
        Condition(
            "dark16",
            lambda g: {"polarity": "dark", "bit_depth": 16, "noise": _u(g, 100.0, 600.0)},
            note="dark orifice, 16-bit, noise 100-600",
        ),
        Condition(
            "outside",
            lambda g: {"_outside": _u(g, 0.15, 0.6)},
            note="orifice 15-60% of r0 beyond the frame edge (must be flagged or refused)",
            expect_flag=True,
        ),
    ]
}

NEW_CONDITIONS: dict[str, Condition] = {
    c.name: c
    for c in [
        Condition(
            "motion_blur",
            lambda g: {"exposure": _u(g, 0.5, 1.0), "n_frames": int(g.integers(40, 81))},
            note="shutter open 50-100% of the frame interval (8 supersampled sub-frames "
            "averaged; truth = their mean raster), 40-80 frames: the collapse takes "
            "6-12 frames, its edge moves up to ~5 px per frame",
        ),
        Condition(
            "shake",
            lambda g: {"shake_px": _u(g, 0.5, 2.0)},
            note="camera shake: whole-frame sub-pixel shift per frame, largest 0.5-2 px "
            "(25-45 Hz vibration + jitter; truth shifted with it)",
        ),
        Condition(
            "ellipse",
            lambda g: {"aspect": _u(g, 1.1, 1.4), "aspect_angle": _u(g, 0, math.pi)},
            note="elliptical rest shape, axis ratio 1.1-1.4, random orientation "
            "(area-keeping stretch of the whole shape, slit included)",
        ),
        Condition(
            "flicker_strong",
            lambda g: _flicker(_u(g, 0.08, 0.2)),
            note="LED flicker 8-20% (100 Hz + random per frame; default scenes 0-5%), "
            "exposure with headroom for its peaks (levels / (1 + 1.3 x flicker))",
        ),
        Condition(
            "flicker_clipping",
            lambda g: {"flicker": _u(g, 0.08, 0.2)},
            note="LED flicker 8-20% at the default exposure: the peaks clip the bright "
            "orifice (must be flagged)",
            expect_flag=True,
        ),
        Condition(
            "bubbles",
            lambda g: {"n_bubbles": int(g.integers(5, 31)), "bubble_radius_px": (2.0, 5.0)},
            note="5-30 bubbles: bright or dark discs, radius 2-5 px, contrast 50-90%, "
            "drifting 0.1-0.6 px/frame mostly upwards",
        ),
        Condition(
            "tracers_big",
            lambda g: {"n_tracers": int(g.integers(0, 41)), "tracer_radius_px": _u(g, 1.0, 5.0)},
            note="0-40 tracers, radius 1-5 px",
        ),
        Condition("size_128", lambda g: {}, size=128, r0=(20.0, 40.0), note="r0 20-40 px, 128x128"),
        Condition("size_256", lambda g: {}, size=256, r0=(40.0, 90.0), note="r0 40-90 px, 256x256"),
        Condition(
            "size_512",
            lambda g: {"slit_width_px": _u(g, 3.0, 6.0)},
            size=512,
            r0=(80.0, 170.0),
            n_frames=60,
            note="r0 80-170 px, 512x512, 60 frames",
        ),
        Condition(
            "size_1024",
            lambda g: {"slit_width_px": _u(g, 3.0, 6.0), "ss": 4},
            size=1024,
            r0=(100.0, 200.0),
            n_frames=40,
            note="r0 100-200 px, 1024x1024, 40 frames (supersampling 4)",
        ),
        Condition(
            "avi_mjpg",
            lambda g: {"_quality": int(g.integers(30, 91))},
            fmt="avi_mjpg",
            note="Motion-JPEG AVI file (OpenCV's own muxer), quality 30-90, read by the "
            "valvectl reader",
        ),
        Condition(
            "avi_ffv1",
            lambda g: {},
            fmt="avi_ffv1",
            note="lossless FFV1 AVI file (what OpenCV's FFmpeg writes here)",
        ),
        Condition(
            "tiff16",
            lambda g: {"bit_depth": 16, "noise": _u(g, 100.0, 500.0), **_polarity(g)},
            fmt="tiff",
            note="16-bit multi-page TIFF, noise 100-500, either polarity",
        ),
        Condition(
            "tiff12",
            lambda g: {"bit_depth": 12, "noise": _u(g, 8.0, 32.0), **_polarity(g)},
            fmt="tiff",
            note="12-bit values in a 16-bit TIFF, noise 8-32, either polarity",
        ),
        Condition(
            "cine12",
            lambda g: {"bit_depth": 12, "noise": _u(g, 8.0, 32.0), **_polarity(g)},
            fmt="cine",
            note="Phantom .cine, 12-bit in a 16-bit container (RealBPP 12), noise 8-32",
        ),
        Condition(
            "cine12_packed",
            lambda g: {"bit_depth": 12, "noise": _u(g, 8.0, 32.0), **_polarity(g)},
            fmt="cine_packed12",
            note="Phantom .cine, packed 12-bit pixels",
        ),
        Condition("cine8", lambda g: _polarity(g), fmt="cine", note="Phantom .cine, 8-bit"),
        Condition(
            "touching",
            lambda g: {"_edge_gap": _u(g, -1.0, 1.5)},
            note="the rest edge -1..+1.5 px from the frame's left edge (touching it; "
            "must be flagged or refused where the area is cut)",
            expect_flag=True,
        ),
    ]
}
FIRST_ROUND = tuple(CONDITIONS)  # the 19 conditions of the first round
CONDITIONS.update(NEW_CONDITIONS)
#: ``--conditions`` shortcuts
GROUPS = {"first": FIRST_ROUND, "second": tuple(NEW_CONDITIONS), "all": tuple(CONDITIONS)}

FAST_SUBSET = ("baseline", "glare_edge", "glare_centre", "drift_shell", "outside")


def scene_for(
    cond: Condition | str, seed: int, *, n_frames: int | None = None, size: int | None = None
) -> tuple[VideoScene, int | None]:
    """The scene of ``cond`` for ``seed`` (and the JPEG quality, None = lossless).

    ``n_frames``: None = the condition's (default 120); a condition that draws its own
    frame count keeps it."""
    if isinstance(cond, str):
        cond = CONDITIONS[cond]
    if n_frames is None:
        n_frames = cond.n_frames or 120
    rng = np.random.default_rng([seed, 13])
    size = cond.size if size is None else size
    r0 = _u(rng, *cond.r0) * (size / cond.size if size != cond.size else 1.0)
    over = cond.draw(rng)
    cx = size / 2 + _u(rng, -0.5, 0.5) * max(size - 2 * (1.4 * r0 + 6), 0) * 0.5
    cy = size / 2 + _u(rng, -0.5, 0.5) * max(size - 2 * (1.4 * r0 + 6), 0) * 0.5
    out_frac = over.pop("_outside", None)
    if out_frac is not None:  # the orifice's edge beyond the frame's left edge
        cx = r0 * (1 - out_frac)
    gap = over.pop("_edge_gap", None)
    if gap is not None:  # the rest edge ``gap`` px inside the frame's left pixel edge
        cx = r0 - 0.5 + gap
    q_file = over.pop("_quality", None)
    base = VideoScene(
        kind="closure",
        n_frames=n_frames,
        fps=1000.0,
        width=size,
        height=size,
        r0_px=r0,
        centre_px=(cx, cy),
        tube_radius_px=None,
        gradient=_u(rng, 0.1, 0.3),
        vignette=_u(rng, 0.05, 0.2),
        glare=0.0,
        glare_angle=_u(rng, 0, 2 * math.pi),
        flicker=_u(rng, 0.0, 0.05),
        noise=_u(rng, 1.0, 2.0),
        blur_px=_u(rng, 0.7, 1.2),
        n_tracers=0,
        flow_mL_s=_u(rng, 8.0, 14.0),
        slit_width_px=_u(rng, 2.5, 4.0),
        theta0=_u(rng, 0, 2 * math.pi),
        seed=int(seed),
    )
    q = int(rng.integers(cond.quality[0], cond.quality[1] + 1)) if cond.codec == "mjpg" else None
    return replace(base, **over), (q if q_file is None else q_file)


def _jpeg(frames: np.ndarray, quality: int) -> np.ndarray:
    """Each frame through a JPEG encode/decode (what a Motion-JPEG AVI holds)."""
    import cv2

    out = np.empty_like(frames)
    for i, f in enumerate(frames):
        ok, buf = cv2.imencode(".jpg", f, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
        out[i] = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
    return out


def render_condition(cond: Condition | str, seed: int, **kw) -> tuple[Rendered, np.ndarray]:
    """(rendered truth, frames as the analysis sees them: after the codec)."""
    cond = CONDITIONS[cond] if isinstance(cond, str) else cond
    sc, q = scene_for(cond, seed, **kw)
    r = render(sc)
    frames = r.frames if (q is None or cond.fmt != "memory") else _jpeg(r.frames, q)
    return r, frames


FILE_SUFFIX = {
    "avi_mjpg": ".avi",
    "avi_ffv1": ".avi",
    "tiff": ".tif",
    "cine": ".cine",
    "cine_packed12": ".cine",
}


def write_condition_file(
    fmt: str, frames: np.ndarray, folder, *, fps: float, bit_depth: int, quality: int | None
):
    """Write the rendered ``frames`` as a real file of format ``fmt`` (through
    :mod:`valvectl.io`) in ``folder``; returns its path."""
    from pathlib import Path

    path = Path(folder) / f"battery{FILE_SUFFIX[fmt]}"
    if fmt == "avi_mjpg":
        from valvectl.io.images import write_avi_mjpg_quality

        write_avi_mjpg_quality(path, frames, fps, 95 if quality is None else quality)
    elif fmt == "avi_ffv1":
        from valvectl.io.images import write_avi_lossless

        write_avi_lossless(path, frames, fps)
    elif fmt == "tiff":
        from valvectl.io.images import write_tiff_stack

        write_tiff_stack(path, frames)
    elif fmt in ("cine", "cine_packed12"):
        from valvectl.io.cine_writer import write_cine

        if fmt == "cine_packed12":
            write_cine(path, frames, packed=12, frame_rate=int(fps))
        else:
            bits = 8 if frames.dtype == np.uint8 else 16
            write_cine(path, frames, bits=bits, real_bpp=bit_depth, frame_rate=int(fps))
    else:
        raise ValueError(f"unknown battery file format {fmt!r}")
    return path


def score(
    truth: Rendered,
    area: np.ndarray,
    dS: np.ndarray,
    closure_frame: int = -1,
    quality: np.ndarray | None = None,
    area_sd: np.ndarray | None = None,
) -> dict:
    """Errors of a measured ``area``/``dS`` (px², per frame) against the raster."""
    a_t, d_t = truth.area_px2, truth.dS_px2
    sel = a_t > 0.02 * a_t[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = (area[sel] - a_t[sel]) / a_t[sel]
    rel = np.where(np.isfinite(rel), rel, 1.0)  # a NaN area counts as a 100% error
    ds = np.where(np.isfinite(dS), dS, 0.0) - d_t
    below = np.flatnonzero(a_t < 0.1 * a_t[0])
    true_close = int(below[0]) if below.size else -1
    cl_err = None if (true_close < 0 or closure_frame < 0) else closure_frame - true_close
    out = {
        "area_rms": float(np.sqrt(np.mean(rel**2))),
        "area_max": float(np.abs(rel).max()),
        "ds_rms": float(np.sqrt(np.mean(ds**2)) / max(d_t.max(), 1e-9)),
        "closure_err": cl_err,
        "true_close": true_close,
        "flagged": float(np.mean(quality != 0)) if quality is not None else float("nan"),
    }
    if quality is not None:  # the frames a user would trust: no quality flag
        ok = np.asarray(quality)[sel] == 0
        r_ok = rel[ok]
        out["n_unflagged"] = int(ok.sum())
        out["area_rms_unflagged"] = float(np.sqrt(np.mean(r_ok**2))) if r_ok.size else 0.0
        out["area_max_unflagged"] = float(np.abs(r_ok).max()) if r_ok.size else 0.0
        from valvectl.video.quality import FLAG_AREA_UNCERTAIN

        out["flagged_sd"] = float(np.mean((np.asarray(quality) & FLAG_AREA_UNCERTAIN) != 0))
    if area_sd is not None and np.asarray(area_sd).shape == area.shape:
        with np.errstate(invalid="ignore", divide="ignore"):
            z = (area - a_t) / np.asarray(area_sd, float)
        slit = sel & (a_t < 0.1 * a_t[0])
        for key, m in (("z_rms", sel), ("z_rms_slit", slit)):
            zz = z[m][np.isfinite(z[m])]
            out[key] = float(np.sqrt(np.mean(zz**2))) if zz.size else float("nan")
    return out


def run_condition(
    cond: Condition | str, seed: int, *, analyze_kw: dict | None = None, **kw
) -> dict:
    """Render, analyse and score one condition with one seed.

    ``fmt == "memory"``: the frames go to :func:`valvectl.video.analyze.analyze` through
    an ``ArraySource`` (after the in-memory JPEG round trip for ``codec="mjpg"``); any
    other format is written as a real file to a temporary folder and analysed by
    :func:`valvectl.app.video.analyze_video` (the real reader, the app's warnings).
    ``warnings``: the quality warnings a user sees (``valvectl.video.quality.warnings``
    / the app's Reporter). A refusal (``DataError``, e.g. an orifice cut by the frame
    edge) is scored as ``refused`` with the message."""
    from valvectl.errors import DataError

    cond = CONDITIONS[cond] if isinstance(cond, str) else cond
    sc, q = scene_for(cond, seed, **kw)
    truth, frames = render_condition(cond, seed, **kw)
    try:
        if cond.fmt == "memory":
            from valvectl.video.analyze import analyze
            from valvectl.video.quality import warnings
            from valvectl.video.sources import ArraySource

            res = analyze(ArraySource(frames, fps=truth.scene.fps), **(analyze_kw or {}))
            msgs = warnings(res.frame, res.quality)
        else:
            import tempfile

            from valvectl.app.report import Collecting
            from valvectl.app.video import analyze_video

            col = Collecting()
            with tempfile.TemporaryDirectory(prefix="vbattery-") as d:
                path = write_condition_file(
                    cond.fmt, frames, d, fps=sc.fps, bit_depth=sc.bit_depth, quality=q
                )
                res = analyze_video(path, reporter=col.reporter, **(analyze_kw or {})).analysis
            msgs = [m for m in col.warnings if "frames flagged" in m]
    except DataError as exc:
        return {"condition": cond.name, "seed": seed, "refused": str(exc)}
    out = score(
        truth,
        res.area_px2,
        res.dS_px2,
        res.closure.frame_close,
        getattr(res, "quality", None),
        getattr(res, "area_sd_px2", None),
    )
    return {"condition": cond.name, "seed": seed, "refused": None, **out, "warnings": len(msgs)}


def battery(names: Iterable[str], seeds: Iterable[int], **kw) -> list[dict]:
    return [run_condition(n, s, **kw) for n in names for s in seeds]


def worst_table(rows: list[dict]) -> dict[str, dict]:
    """Per condition: the worst seed of each number (largest |closure error|; any
    refusal counted); ``honest``: seeds on which every frame with an error beyond the
    limits is flagged or the recording refused (the unflagged frames within the area
    limits, and a warning printed when any frame is flagged)."""
    out: dict[str, dict] = {}
    for r in rows:
        w = out.setdefault(
            r["condition"],
            {
                "n": 0,
                "refused": 0,
                "area_rms": 0.0,
                "area_max": 0.0,
                "ds_rms": 0.0,
                "closure_err": 0,
                "closure_missed": 0,
                "flagged_min": None,
                "flagged_max": None,
                "area_rms_unflagged": 0.0,
                "area_max_unflagged": 0.0,
                "warned": 0,
                "honest": 0,
                "z_rms": float("nan"),
                "z_rms_slit": float("nan"),
                "flagged_sd_max": None,
            },
        )
        w["n"] += 1
        if r["refused"]:
            w["refused"] += 1
            w["honest"] += 1
            continue
        for k in ("area_rms", "area_max", "ds_rms"):
            w[k] = max(w[k], r[k])
        if r["closure_err"] is None:
            w["closure_missed"] += r["true_close"] >= 0
        else:
            w["closure_err"] = max(w["closure_err"], abs(r["closure_err"]))
        if np.isfinite(r["flagged"]):
            w["flagged_min"] = (
                r["flagged"] if w["flagged_min"] is None else min(w["flagged_min"], r["flagged"])
            )
            w["flagged_max"] = (
                r["flagged"] if w["flagged_max"] is None else max(w["flagged_max"], r["flagged"])
            )
        for k in ("area_rms_unflagged", "area_max_unflagged"):
            w[k] = max(w[k], r.get(k, r[k.replace("_unflagged", "")]))
        for k in ("z_rms", "z_rms_slit"):  # the worst seed (NaN: no such frames)
            v = r.get(k, float("nan"))
            if np.isfinite(v) and not (np.isfinite(w[k]) and w[k] >= v):
                w[k] = v
        if r.get("flagged_sd") is not None:
            w["flagged_sd_max"] = max(w["flagged_sd_max"] or 0.0, r["flagged_sd"])
        warned = r.get("warnings", 0) > 0
        w["warned"] += warned
        ok_unflagged = (
            r.get("area_rms_unflagged", r["area_rms"]) <= AREA_RMS
            and r.get("area_max_unflagged", r["area_max"]) <= AREA_MAX
        )
        w["honest"] += ok_unflagged and (warned or not r["flagged"])
    for w in out.values():
        w["met"] = verdict(w)
    return out


def within_limits(w: dict) -> bool:
    """The issue's limits on all frames of every seed (and closure within 1 frame)."""
    return (
        w["refused"] == 0
        and w["area_rms"] <= AREA_RMS
        and w["area_max"] <= AREA_MAX
        and w["ds_rms"] <= DS_RMS
        and w["closure_err"] <= 1
        and w["closure_missed"] == 0
    )


def verdict(w: dict) -> str:
    """``"yes"``: within the limits; ``"refused"``: every seed refused; ``"flagged"``:
    not within them, but every seed honest (refused, or the frames beyond the limits
    flagged and warned); ``"no"``: wrong numbers on unflagged frames (silently wrong)."""
    if within_limits(w):
        return "yes"
    if w["refused"] == w["n"]:
        return "refused"
    return "flagged" if w["honest"] == w["n"] else "no"


def met(name: str, w: dict) -> bool:
    """The issue's "done when" for this condition: within the limits, or (a condition
    that must be flagged) flagged/refused and warned on every seed."""
    v = w["met"] if "met" in w else verdict(w)
    return v == "yes" or (CONDITIONS[name].expect_flag and v in ("flagged", "refused"))


def format_table(worst: dict[str, dict]) -> str:
    lines = [
        "| condition | seeds | area RMS | area max | dS RMS / max dS | closure frame "
        "err (abs) | flagged (min) | area_uncertain (max) | z RMS (slit) | refused | "
        "unflagged RMS / max | warned | verdict |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for name, w in worst.items():
        fl = "-" if w["flagged_min"] is None else f"{w['flagged_min']:.0%}"
        if w.get("flagged_max") is not None and w["flagged_max"] != w["flagged_min"]:
            fl += f" ({w['flagged_max']:.0%} max)"
        cl = f"{w['closure_err']}" + (
            f" ({w['closure_missed']} missed)" if w["closure_missed"] else ""
        )
        if w["refused"] == w["n"]:
            cl, unf = "-", "-"
        else:
            unf = f"{w['area_rms_unflagged']:.2%} / {w['area_max_unflagged']:.2%}"
        fs = "-" if w.get("flagged_sd_max") is None else f"{w['flagged_sd_max']:.0%}"
        zr = w.get("z_rms", float("nan"))
        zs = w.get("z_rms_slit", float("nan"))
        zt = (
            "-"
            if not np.isfinite(zr)
            else f"{zr:.2g}" + (f" ({zs:.2g})" if np.isfinite(zs) else "")
        )
        v = w["met"]
        if name in CONDITIONS and CONDITIONS[name].expect_flag:
            v += " (must flag: met)" if met(name, w) else " (must flag: NOT met)"
        lines.append(
            f"| {name} | {w['n']} | {w['area_rms']:.2%} | {w['area_max']:.2%} | "
            f"{w['ds_rms']:.2%} | {cl} | {fl} | {fs} | {zt} | {w['refused']} | {unf} | "
            f"{w['warned']}/{w['n'] - w['refused']} | {v} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    import argparse
    import json
    import sys

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--conditions",
        default="all",
        help="comma list of conditions, or first / second / all (the rounds of issue 13)",
    )
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--n-frames", type=int, default=None, help="default: the condition's")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    rows = []
    names = [n for g in a.conditions.split(",") for n in GROUPS.get(g, (g,))]
    for name in names:
        for s in seeds:
            r = run_condition(name, s, n_frames=a.n_frames)
            rows.append(r)
            print(json.dumps(r), file=sys.stderr, flush=True)
    w = worst_table(rows)
    print(json.dumps(w) if a.json else format_table(w))


if __name__ == "__main__":
    main()
