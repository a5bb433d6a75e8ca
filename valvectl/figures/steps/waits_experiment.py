"""Measured waiting times (Fig. 4c, red and salmon markers): closure detection on every
trial video, omega t_wait, and d = (U0 - U0*)/U0* from the trial's flow rate."""

from __future__ import annotations

import math

import numpy as np

from valvectl.figures.steps._common import step_output


def distance_from_flow(flow_mL_s, r_b_mm: float, cone_params, u0_star: float):
    """``(U0, d)``: ``u = Q/(pi r_b^2)``, ``U0 = u/(omega L)`` (the cone's calibration,
    :func:`valvectl.sim.params.u0_from_velocity` with its
    :class:`~valvectl.sim.params.ConeParams`), ``d = (U0 - U0*)/U0*``."""
    from valvectl.sim.params import u0_from_velocity

    u_mm_s = np.asarray(flow_mL_s, float) * 1e3 / (math.pi * r_b_mm ** 2)
    u0 = u0_from_velocity(u_mm_s, cone_params)
    return u0, u0 / u0_star - 1.0


def closure(scene, ctx) -> None:
    """``/experiment``: per trial the measured closure time (s, the first frame with
    S < closed_frac S_ref held for 3 frames, :func:`valvectl.app.video.analyze_video`, as
    ``analyze-video``'s ``/video/closure_t``), ``omega t_wait`` (flow starts at t = 0 of
    the video), ``U0`` and ``d``. With ``truth``: ``/truth`` holds the generator's values
    for the same trials (matched by name), for the report and the tests."""
    from valvectl.app.video import analyze_video
    from valvectl.config import load_cone
    from valvectl.figures.scenes import load_scene, resolve
    from valvectl.io.h5 import put, put_table, set_attrs
    from valvectl.sim.params import from_cone
    from valvectl.sim.threshold import u0_star as threshold

    trials = scene.trial_list(ctx.scene_path)
    cones = scene.cone_table(ctx.scene_path)
    model_path = resolve(ctx.scene_path, scene.model_scene)
    model = load_scene(model_path).model
    us = threshold(model.params(), x_div=model.x_div)
    cone_par = {}
    for k, c in cones.items():
        cf = load_cone(resolve(ctx.scene_path, c.file))
        cone_par[k] = (from_cone(cf), cf)
    videos = [resolve(ctx.scene_path, t.video) for t in trials]
    cone_names = list(cones)
    n = len(trials)
    t_close, frame_close, fps, n_frames = (np.full(n, np.nan) for _ in range(4))
    u0, dist, omega = np.empty(n), np.empty(n), np.empty(n)
    for i, (t, path) in enumerate(zip(trials, videos, strict=True)):
        cp, cf = cone_par[t.cone]
        u0[i], dist[i] = distance_from_flow(t.flow_mL_s, cf.geometry.r_b_mm, cp, us)
        omega[i] = cp.omega_per_s
        res = analyze_video(path, closed_frac=scene.closed_frac).analysis
        t_close[i] = res.closure.t_close     # NaN: never closed
        frame_close[i] = res.closure.frame_close if res.closure.frame_close >= 0 else np.nan
        fps[i] = res.fps
        n_frames[i] = res.frame.size
    inputs = [model_path, *(resolve(ctx.scene_path, c.file) for c in cones.values()), *videos]
    truth = None
    if scene.truth:
        from valvectl.io.tables import read_csv_columns

        tp = resolve(ctx.scene_path, scene.truth)
        truth = read_csv_columns(tp)
        inputs.append(tp)
    with step_output(scene, ctx, "closure", inputs) as f:
        g = f.create_group("experiment")
        ci = np.array([cone_names.index(t.cone) for t in trials], np.int64)
        put(g, "cone_index", ci, units="1", description="index into attribute cones")
        put(g, "flow_mL_s", np.array([t.flow_mL_s for t in trials]), units="mL/s")
        put(g, "U0", u0, units="1", description="Q/(pi r_b^2)/(omega L)")
        put(g, "distance", dist, units="1", description="(U0 - U0*)/U0*")
        put(g, "omega", omega, units="1/s")
        put(g, "t_close", t_close, units="s",
            description="first closure (analyze-video /video/closure_t[0]); NaN: none")
        put(g, "omega_t_wait", omega * t_close, units="1",
            description="omega x closure time (flow starts at t = 0 of the video)")
        put(g, "frame_close", frame_close, units="1", description="NaN: never closed")
        put(g, "fps", fps, units="1/s", description="frame rate read from the video")
        put(g, "n_frames", n_frames, units="1")
        put_table(g, "trials", {"name": [t.name for t in trials],
                                "cone": [t.cone for t in trials],
                                "video": [str(t.video) for t in trials]},
                  units={"name": "1", "cone": "1", "video": "1"})
        set_attrs(g, {
            "U0_star": us, "model_scene": scene.model_scene, "closed_frac": scene.closed_frac,
            "synthetic": bool(scene.synthetic), "title": scene.title,
            "cones": [{"name": k, "label": c.label, "color": c.color, "file": c.file,
                       "omega_per_s": cone_par[k][0].omega_per_s,
                       "abar": cone_par[k][0].abar,
                       "r_o_mm": cone_par[k][1].geometry.r_o_mm,
                       "alpha_deg": cone_par[k][1].geometry.alpha_deg,
                       "velocity_scale_mm_s": cone_par[k][0].velocity_scale_mm_s,
                       "r_b_mm": cone_par[k][1].geometry.r_b_mm}
                      for k, c in cones.items()],
            "definition": "d = (U0 - U0*)/U0*, U0 = Q/(pi r_b^2)/(omega L) from the cone "
                          "file, U0* the noise-free threshold of model_scene's [model]"})
        if truth is not None:
            _put_truth(f, trials, truth, t_close, fps)


def _put_truth(f, trials, truth, t_close, fps) -> None:
    from valvectl.errors import DataError
    from valvectl.io.h5 import put, set_attrs

    names = list(truth["name"])
    try:
        idx = [names.index(t.name) for t in trials]
    except ValueError as exc:
        raise DataError(f"truth table has no row for a trial ({exc})") from None
    col = {k: np.asarray(v)[idx] for k, v in truth.items()}
    g = f.create_group("truth")
    t_s = col["t_wait_s"].astype(float)
    put(g, "t_wait_s", t_s, units="s", description="generator's drawn t_wait (inf: none)")
    put(g, "t_wait_tau", col["t_wait_tau"].astype(float), units="1")
    put(g, "distance", col["distance"].astype(float), units="1")
    put(g, "flow_mL_s", col["flow_mL_s"].astype(float), units="mL/s")
    put(g, "closure_frame", col["closure_frame"].astype(float), units="1",
        description="first frame drawn closed (-1: never)")
    err = np.where(np.isfinite(t_s), t_close - t_s, np.nan)
    put(g, "t_close_error", err, units="s", description="measured - drawn")
    put(g, "t_close_error_frames", err * fps, units="1")
    set_attrs(g, {"source": "generator truth (not used by the measurement)"})
