"""Video steps: render the synthetic runs of a scene, then segment every run."""

from __future__ import annotations

import json

import numpy as np

from valvectl.figures.scenes import resolve
from valvectl.figures.steps._common import step_output


def _video_dir(ctx):
    return ctx.build / ctx.scene_name / "videos"


def render(scene, ctx) -> None:
    """Render the ``synth`` runs to ``build/SCENE/videos/NAME.avi`` (MJPG) and write
    their exact truth (area, dS per frame) to the step's HDF5."""
    from valvectl.io.h5 import put, set_attrs
    from valvectl.io.images import write_avi_mjpg
    from valvectl.synth.video import VideoScene
    from valvectl.synth.video import render as render_video

    rd = scene.render
    c = rd.size_px / 2 + 0.4
    vdir = _video_dir(ctx)
    vdir.mkdir(parents=True, exist_ok=True)
    with step_output(scene, ctx, "videos") as f:
        top = f.create_group("videos")
        for r in scene.video_runs(ctx.scene_path):
            if not r.synth:
                continue
            vs = VideoScene(kind=r.synth, n_frames=rd.n_frames, fps=rd.fps, width=rd.size_px,
                            height=rd.size_px, centre_px=(c, c - 0.8), r0_px=rd.r0_px,
                            tube_radius_px=rd.tube_radius_px, polarity=rd.polarity,
                            flow_mL_s=r.flow_mL_s, ss=rd.supersample, seed=r.seed)
            out = render_video(vs)
            write_avi_mjpg(vdir / f"{r.name}.avi", out.frames, vs.fps)
            g = top.create_group(r.name)
            put(g, "t", out.t_s, units="s")
            put(g, "area_true", out.area_px2, units="px^2")
            put(g, "dS_true", out.dS_px2, units="px^2")
            set_attrs(g, {"video": str(vdir / f"{r.name}.avi"), "mm_per_px": vs.mm_per_px,
                          "scene": json.dumps({k: v for k, v in vs.__dict__.items()},
                                              default=str)})


def _video_path(scene, ctx, r):
    return resolve(ctx.scene_path, r.video) if r.video else _video_dir(ctx) / f"{r.name}.avi"


def analyze(scene, ctx) -> None:
    """Segment every run with the application layer, exactly as ``analyze-video``
    (:func:`valvectl.app.video.analyze_source`; ``--tube-scale`` where the scene says so):
    ``/runs/NAME/{t, area, dS, dS_over_S, status}`` and, for the scene's stills, the
    frame crop, the orifice coverage and the reference coverage."""
    from valvectl.app.video import AnalyzeOptions, analyze_source
    from valvectl.errors import ConfigError
    from valvectl.io.h5 import put, set_attrs
    from valvectl.video.sources import open_source

    runs = scene.video_runs(ctx.scene_path)
    stills = scene.still_list(ctx.scene_path)
    if any(r.synth for r in runs):
        ctx.require("videos")
    inputs = [_video_path(scene, ctx, r) for r in runs]
    opts = AnalyzeOptions(closed_frac=scene.closed_frac, tube_scale=scene.tube_scale)
    with step_output(scene, ctx, "analysis", inputs) as f:
        top = f.create_group("runs")
        for r, path in zip(runs, inputs, strict=True):
            with open_source(path) as src:   # kept open: the stills are read from it
                vr = analyze_source(src, opts)
                res, mm = vr.analysis, vr.mm_per_px
                k2 = (mm or 1.0) ** 2
                g = top.create_group(r.name)
                put(g, "frame", res.frame, units="1")
                put(g, "t", res.t, units="s")
                put(g, "area", res.area_px2 * k2, units=vr.area_units)
                put(g, "dS", res.dS_px2 * k2, units=vr.area_units)
                put(g, "dS_over_S", res.dS_over_S, units="1", description="dS / S_ref")
                put(g, "status", res.status, units="1", description="0 ok, 1 closed, 2 bad")
                cl = res.closure
                set_attrs(g, {"flow_mL_s": r.flow_mL_s, "label": r.label or r.name,
                              "video": str(path), "mm_per_px": mm,
                              "area_units": vr.area_units,
                              "S_ref": float(res.setup.s_ref_px2 * k2),
                              "closure_time_s": float(cl.t_close),
                              "buckling_onset_s": float(cl.t_onset),
                              "synthetic": bool(r.synth) or "synth" in str(path)
                              or "sample_data/video" in str(path)})
                for j, st in enumerate(s for s in stills if s.run == r.name):
                    if not 0 <= st.frame <= int(res.frame.max()):
                        raise ConfigError(f"stills: frame {st.frame} of run '{r.name}' is "
                                          f"outside 0..{int(res.frame.max())}",
                                          path=ctx.scene_path)
                    x, y, w, h = res.setup.roi
                    fr = src.read(st.frame)
                    seg = _segment_one(res, fr[y:y + h, x:x + w])
                    sg = g.create_group(f"still_{j}")
                    put(sg, "crop", fr[y:y + h, x:x + w], units="1", description="grey")
                    put(sg, "cov", seg, units="1", description="orifice coverage 0..1")
                    put(sg, "cov_ref", res.setup.cov_ref, units="1")
                    set_attrs(sg, {"frame": st.frame, "label": st.label,
                                   "t_s": float(res.t[np.searchsorted(res.frame, st.frame)])})


def _segment_one(res, crop):
    from valvectl.video.segment import Segmenter

    out = Segmenter(res.setup.model)(crop)
    return np.zeros_like(res.setup.cov_ref) if out.cov is None else out.cov
