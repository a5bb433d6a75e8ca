"""A randomised condition battery for the orifice video analysis, scored against the
rendered raster.

Each *condition* draws its scene from a seed: a closing orifice (collapse into a
three-armed slit, then complete closure) under one kind of difficulty whose strength,
size and position are random within the condition's range (glare spots far on the shell,
at the orifice edge or under the orifice; backlight and shell levels drifting separately
or together; vignetting; shell texture; sensor noise; optical blur; tracers; small and
large orifices; MJPG at several qualities; a 16-bit dark orifice; an orifice partly
outside the frame). The rest of the scene (centre, lobe orientation, flicker, the mild
default backlight tilt and noise) is random too.

:func:`render_condition` gives the frames and the truth (the supersampled raster the
frames were rendered from: area and dS per frame); :func:`run_condition` analyses the
frames with :func:`valvectl.video.analyze.analyze` and scores it (:func:`score`):

- ``area_rms``, ``area_max``: relative area error over the frames whose true area is
  > 2% of S0 (RMS and max);
- ``ds_rms``: RMS error of dS as a fraction of the maximum true dS;
- ``closure_err``: detected minus true closure frame (first frame with S < 0.1 S0
  for the detector's 3 frames), ``None`` if one of them is missing;
- ``flagged``: fraction of the frames with a quality flag.

:func:`battery` runs conditions x seeds and keeps, per condition, the worst seed of each
number (:func:`worst_table`). ``python -m valvectl.synth.video_battery`` prints it.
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


def _u(rng, a, b):
    return float(rng.uniform(a, b))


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

FAST_SUBSET = ("baseline", "glare_edge", "glare_centre", "drift_shell", "outside")


def scene_for(
    cond: Condition | str, seed: int, *, n_frames: int = 120, size: int | None = None
) -> tuple[VideoScene, int | None]:
    """The scene of ``cond`` for ``seed`` (and the JPEG quality, None = lossless)."""
    if isinstance(cond, str):
        cond = CONDITIONS[cond]
    rng = np.random.default_rng([seed, 13])
    size = cond.size if size is None else size
    r0 = _u(rng, *cond.r0) * (size / cond.size if size != cond.size else 1.0)
    over = cond.draw(rng)
    cx = size / 2 + _u(rng, -0.5, 0.5) * max(size - 2 * (1.4 * r0 + 6), 0) * 0.5
    cy = size / 2 + _u(rng, -0.5, 0.5) * max(size - 2 * (1.4 * r0 + 6), 0) * 0.5
    out_frac = over.pop("_outside", None)
    if out_frac is not None:  # the orifice's edge beyond the frame's left edge
        cx = r0 * (1 - out_frac)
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
    return replace(base, **over), q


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
    sc, q = scene_for(cond, seed, **kw)
    r = render(sc)
    frames = r.frames if q is None else _jpeg(r.frames, q)
    return r, frames


def score(
    truth: Rendered,
    area: np.ndarray,
    dS: np.ndarray,
    closure_frame: int = -1,
    quality: np.ndarray | None = None,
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
    return {
        "area_rms": float(np.sqrt(np.mean(rel**2))),
        "area_max": float(np.abs(rel).max()),
        "ds_rms": float(np.sqrt(np.mean(ds**2)) / max(d_t.max(), 1e-9)),
        "closure_err": cl_err,
        "true_close": true_close,
        "flagged": float(np.mean(quality != 0)) if quality is not None else float("nan"),
    }


def run_condition(
    cond: Condition | str, seed: int, *, analyze_kw: dict | None = None, **kw
) -> dict:
    """Render, analyse (in memory) and score one condition with one seed.

    A refusal (``DataError``, e.g. an orifice cut by the frame edge) is scored as
    ``refused`` with the message."""
    from valvectl.errors import DataError
    from valvectl.video.analyze import analyze
    from valvectl.video.sources import ArraySource

    cond = CONDITIONS[cond] if isinstance(cond, str) else cond
    truth, frames = render_condition(cond, seed, **kw)
    try:
        res = analyze(ArraySource(frames, fps=truth.scene.fps), **(analyze_kw or {}))
    except DataError as exc:
        return {"condition": cond.name, "seed": seed, "refused": str(exc)}
    out = score(
        truth, res.area_px2, res.dS_px2, res.closure.frame_close, getattr(res, "quality", None)
    )
    return {"condition": cond.name, "seed": seed, "refused": None, **out}


def battery(names: Iterable[str], seeds: Iterable[int], **kw) -> list[dict]:
    return [run_condition(n, s, **kw) for n in names for s in seeds]


def worst_table(rows: list[dict]) -> dict[str, dict]:
    """Per condition: the worst seed of each number (largest |closure error|; any
    refusal counted)."""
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
            },
        )
        w["n"] += 1
        if r["refused"]:
            w["refused"] += 1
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
    return out


def format_table(worst: dict[str, dict]) -> str:
    lines = [
        "| condition | seeds | area RMS | area max | dS RMS / max dS | closure "
        "|frame err| | flagged (min) | refused |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, w in worst.items():
        fl = "-" if w["flagged_min"] is None else f"{w['flagged_min']:.0%}"
        cl = f"{w['closure_err']}" + (
            f" ({w['closure_missed']} missed)" if w["closure_missed"] else ""
        )
        lines.append(
            f"| {name} | {w['n']} | {w['area_rms']:.2%} | {w['area_max']:.2%} | "
            f"{w['ds_rms']:.2%} | {cl} | {fl} | {w['refused']} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    import argparse
    import json
    import sys

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--conditions", default=",".join(CONDITIONS))
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--n-frames", type=int, default=120)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    rows = []
    for name in a.conditions.split(","):
        for s in seeds:
            r = run_condition(name, s, n_frames=a.n_frames)
            rows.append(r)
            print(json.dumps(r), file=sys.stderr, flush=True)
    w = worst_table(rows)
    print(json.dumps(w) if a.json else format_table(w))


if __name__ == "__main__":
    main()
