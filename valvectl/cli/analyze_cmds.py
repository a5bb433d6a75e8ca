"""``valvectl analyze-video`` (orifice S(t), dS(t), closure) and ``valvectl synth video``.

Thin shell: parse options, open the source, call :func:`valvectl.video.analyze.analyze`,
write HDF5 (and the QA overlay PNG), print a summary.
"""

from __future__ import annotations

import math
from pathlib import Path

import typer

from valvectl.cli._common import emit_json, info, parse_slice, progress, synth_app, warn
from valvectl.errors import ConfigError, DataError

_HELP = (
    "Segment the valve orifice in every analysed frame: area S(t) (sub-pixel), dS(t) "
    "(area of the symmetric difference with the reference frame: the paper's red + blue "
    "regions), dS/S_ref, closure time(s), per-frame status. Output /video/frame, /video/t "
    "(s), /video/area (mm^2, or px^2 without a scale), /video/dS, /video/dS_over_S, "
    "/video/status; attributes reference_frame, fps, mm_per_px, roi.\n\n"
    "Example: valvectl analyze-video run3.avi --out run3_video.h5 --mm-per-px 0.085 "
    "--overlay run3_qa.png\n\n"
    "Many files: valvectl analyze-video day3/*.cine --out-dir build/day3 --workers 4 "
    "(one NAME.h5 per input, in parallel; a rerun skips finished files; "
    "valvectl.scale.batch_video, docs/scale.md)"
)


def analyze_video(
    videos: list[Path] = typer.Argument(..., help="Video (.avi .mp4 .mkv .tif .cine) or "
                                        "image folder; several with --out-dir."),
    out: Path = typer.Option(None, "--out", help="Output HDF5 file (one VIDEO)."),
    out_dir: Path = typer.Option(None, "--out-dir", help="Batch: one NAME.h5 per VIDEO "
                                 "in this folder (names from the inputs, sanitised)."),
    workers: int = typer.Option(None, "--workers", help="Batch: parallel files (default: one "
                                "process per core)."),
    scheduler: str = typer.Option(None, "--scheduler", help="Batch: Dask scheduler "
                                  "address or 'local' (needs valvectl[dask])."),
    mm_per_px: float = typer.Option(None, "--mm-per-px", help="Scale, mm per pixel."),
    roi: str = typer.Option("auto", "--roi", help="auto, or X,Y,W,H (px) around the orifice."),
    frames: str = typer.Option(None, "--frames", help="A:B[:STEP] (0-based positions)."),
    polarity: str = typer.Option("auto", "--polarity",
                                 help="auto | bright (orifice brighter than shell) | dark."),
    overlay: Path = typer.Option(None, "--overlay", help="QA contact sheet PNG to write."),
    reference: int = typer.Option(None, "--reference",
                                  help="Reference frame position (default: first analysed)."),
    tube_scale: bool = typer.Option(False, "--tube-scale",
                                    help="Scale from the tube's inner diameter (25.4 mm)."),
    band_px: int = typer.Option(3, "--band-px", help="Edge band half-width (px) for the "
                                "sub-pixel coverage; >= 3 x the blur sigma."),
    fps: float = typer.Option(None, "--fps", help="Frame rate to use when the file has "
                              "none (TIFF stacks, image folders) or a wrong one."),
    closed_frac: float = typer.Option(0.1, "--closed-frac",
                                      help="Closed when S < this fraction of S_ref."),
    as_json: bool = typer.Option(False, "--json", help="Print the scalar results as JSON."),
) -> dict | None:
    if out_dir is not None or len(videos) != 1:  # batch: valvectl.scale.batch_video
        from valvectl.scale.batch_video import batch_command

        return batch_command(videos, out=out, out_dir=out_dir, workers=workers,
                             scheduler=scheduler, overlay=overlay, as_json=as_json,
                             options=dict(mm_per_px=mm_per_px, roi=roi, frames=frames,
                                          polarity=polarity, reference=reference,
                                          tube_scale=tube_scale, band_px=band_px,
                                          fps=fps, closed_frac=closed_frac))
    video = videos[0]
    if out is None:
        raise ConfigError("give --out OUT.h5 (one VIDEO) or --out-dir DIR (batch)")
    polarity = polarity.strip().lower()
    if polarity not in ("auto", "bright", "dark"):
        raise ConfigError(f"option --polarity = {polarity!r}: expected auto, bright or dark")
    if mm_per_px is not None and not (mm_per_px > 0 and math.isfinite(mm_per_px)):
        raise ConfigError(f"option --mm-per-px = {mm_per_px}: expected a positive number")
    if mm_per_px is not None and tube_scale:
        raise ConfigError("give either --mm-per-px or --tube-scale, not both")
    if not 1 <= band_px <= 20:
        raise ConfigError(f"option --band-px = {band_px}: expected 1..20")
    if fps is not None and not fps > 0:
        raise ConfigError(f"option --fps = {fps}: expected a positive number")
    if not 0 < closed_frac < 1:
        raise ConfigError(f"option --closed-frac = {closed_frac}: expected 0 < f < 1")
    if reference is not None and reference < 0:
        raise ConfigError(f"option --reference = {reference}: expected a frame position "
                          ">= 0")
    from valvectl.video.roi import parse_roi

    roi_box = parse_roi(roi)
    a, b, step = parse_slice(frames)
    if out.exists() and out.is_dir():
        raise ConfigError("--out is a folder, expected an HDF5 file path", path=out)
    from valvectl.io.atomic import refuse_overwriting

    refuse_overwriting(out, [video])
    if overlay is not None:
        refuse_overwriting(overlay, [video], option="--overlay")
        refuse_overwriting(overlay, [out], option="--overlay (the --out file)")
        if overlay.is_dir():
            raise ConfigError("--overlay is a folder, expected a PNG file path", path=overlay)

    import numpy as np

    from valvectl.video.analyze import analyze
    from valvectl.video.sources import open_source

    with open_source(video) as src:
        n_known = getattr(src, "n_frames_if_known", None)
        total = None
        if n_known is not None:
            total = len(range(*slice(a, b, step).indices(n_known)))
        with progress(total, "analyze-video") as advance:
            try:
                res = analyze(src, start=a, stop=b, step=step, roi=roi_box,
                              polarity=polarity, reference=reference, band_px=band_px,
                              closed_frac=closed_frac, on_frame=advance,
                              keep_n=12 if overlay is not None else 0, fps=fps)
            except DataError as exc:
                if exc.path is None:  # name the file
                    exc.path = str(video)
                raise
        short = src.shortfall()
        if short:
            warn(short + "; results cover the decoded frames")
        if getattr(res, "decoding_stopped", None):
            warn(f"{video}: decoding stopped after {res.frame.size} frames "
                 f"({res.decoding_stopped}); results cover those frames")
        from valvectl.video.quality import warnings as quality_warnings

        for msg in quality_warnings(res.frame, res.quality):
            warn(f"{video}: {msg}")
        if not np.isfinite(res.fps):
            warn(f"{video}: no frame rate in the file: /video/t counts frames (1 frame = "
                 "1 s); give --fps")
        scale_from = "option" if mm_per_px is not None else None
        if tube_scale:
            from valvectl.video.roi import tube_scale_mm_per_px

            ref = src.read(res.setup.reference_frame)
            mm_per_px = tube_scale_mm_per_px(ref, res.setup.centre, 1.3 * res.setup.r_eq_px)
            if mm_per_px is None:
                raise DataError("--tube-scale: no tube wall found around the orifice "
                                "(give --mm-per-px)", path=video)
            scale_from = "tube inner diameter 25.4 mm"
    cfg = {"video": str(video), "mm_per_px": mm_per_px, "roi": roi, "frames": frames,
           "polarity": polarity, "reference": reference, "tube_scale": tube_scale,
           "band_px": band_px, "closed_frac": closed_frac, "fps": fps}
    if overlay is None:
        _write(out, video, res, mm_per_px, scale_from, locals_cfg=cfg)
    else:
        # both or neither: the PNG's temporary is created (its folder checked) and filled
        # first, the HDF5 is committed, then the PNG is renamed into place
        from valvectl.io.atomic import atomic_path
        from valvectl.io.images import encode_png
        from valvectl.video.overlay import overlay_sheet

        png = encode_png(overlay_sheet(res))
        with atomic_path(overlay) as tmp_png:
            tmp_png.write_bytes(png)
            _write(out, video, res, mm_per_px, scale_from, locals_cfg=cfg)
    summary = _summary(res, mm_per_px)
    if as_json:
        emit_json(summary)
    else:
        u = "mm^2" if mm_per_px else "px^2"
        info(f"{video}: {summary['n_frames']} frames, ROI {list(res.setup.roi)}, "
             f"polarity {res.setup.polarity}, S_ref = {summary['S_ref']:.6g} {u}")
        for k, v in sorted(res.reasons.items()):
            info(f"  {v:6d}  {k}")
        if summary["closure_time_s"] is not None:
            info(f"  closure at t = {summary['closure_time_s']:.6g} s "
                 f"(frame {summary['closure_frame']})")
        info(f"wrote {out}")
    if summary["n_unreadable"]:
        warn(f"{summary['n_unreadable']} unreadable frame(s) (NaN in /video/area)")
    return summary


def _summary(res, mm_per_px):
    import math

    k2 = (mm_per_px or 1.0) ** 2
    cl = res.closure
    n_st = {name: int((res.status == code).sum()) for code, name in
            ((0, "ok"), (1, "closed"), (2, "unreadable"))}
    return {
        "n_frames": int(res.frame.size), "S_ref": res.setup.s_ref_px2 * k2,
        "area_units": "mm^2" if mm_per_px else "px^2", "mm_per_px": mm_per_px,
        "reference_frame": res.setup.reference_frame, "roi": list(res.setup.roi),
        "polarity": res.setup.polarity,
        "closure_time_s": None if math.isnan(cl.t_close) else cl.t_close,
        "closure_frame": None if cl.frame_close < 0 else cl.frame_close,
        "buckling_onset_s": None if math.isnan(cl.t_onset) else cl.t_onset,
        "n_ok": n_st["ok"], "n_closed": n_st["closed"], "n_unreadable": n_st["unreadable"],
        "n_flagged": int((res.quality != 0).sum()),
    }


def _write(out, video, res, mm_per_px, scale_from, locals_cfg):
    import numpy as np

    from valvectl.io.h5 import h5_output, put, set_attrs
    from valvectl.provenance import Provenance, to_json

    k2 = (mm_per_px or 1.0) ** 2
    au = "mm^2" if mm_per_px else "px^2"
    cl = res.closure
    with h5_output(out, Provenance.build(locals_cfg, [video])) as f:
        g = f.create_group("video")
        put(g, "frame", res.frame, units="1")
        put(g, "t", res.t, units="s")
        put(g, "area", res.area_px2 * k2, units=au)
        put(g, "dS", res.dS_px2 * k2, units=au)
        put(g, "dS_over_S", res.dS_over_S, units="1",
            description="dS / S_ref (S_ref: area in the reference frame)")
        put(g, "status", res.status, units="1",
            codes=to_json({"0": "ok", "1": "closed (area 0)", "2": "unreadable (NaN)"}),
            flag_values=np.asarray([0, 1, 2], np.int8), flag_meanings="ok closed unreadable")
        from valvectl.video.quality import cf_attrs

        put(g, "quality", res.quality, units="1", **cf_attrs())
        put(g, "n_components", res.n_components, units="1",
            description="separate openings (leak channels) detected")
        put(g, "closure_t", np.asarray(cl.events_t, float), units="s")
        put(g, "closure_frame", np.asarray(cl.events_frame, np.int64), units="1")
        x, y, w, h = res.setup.roi
        attrs = {
            "reference_frame": int(res.setup.reference_frame),
            "fps": float(res.fps),
            "roi": [int(x), int(y), int(w), int(h)],
            "polarity": res.setup.polarity,
            "S_ref": float(res.setup.s_ref_px2 * k2),
            "area_units": au,
            "closure_time_s": float(cl.t_close),
            "closure_frame_first": int(cl.frame_close),
            "buckling_onset_s": float(cl.t_onset),
            "closure_definition": (f"S < {cl.closed_frac} S_ref for >= {cl.hold} analysed "
                                   f"frames; onset: last dS/S_ref < {cl.onset_level} before"),
            "reasons": to_json(res.reasons),
            "n_ok": int((res.status == 0).sum()),
            "n_closed": int((res.status == 1).sum()),
            "n_unreadable": int((res.status == 2).sum()),
            "n_flagged": int((res.quality != 0).sum()),
        }
        if mm_per_px:
            attrs["mm_per_px"] = float(mm_per_px)
            attrs["scale_from"] = scale_from
        set_attrs(g, attrs)


_SYNTH_HELP = (
    "Render synthetic orifice videos with exact ground truth (area and dS per frame, from "
    "the rendered shape itself): mode-3 oscillation (amplitude grows with flow rate), "
    "buckling and collapse into a three-armed coaptation slit, eversion, leak channels; "
    "uneven backlight, glare, LED flicker, blur, noise, tracers; bright and dark polarity; "
    "MJPG AVI (8-bit) and TIFF stacks. Writes NAME.avi|.tif, NAME.truth.csv, "
    "NAME.scene.json and SHA256SUMS in DIR.\n\n"
    "Example: valvectl synth video --out sample_data/video --seed 1"
)


def synth_video(
    out: Path = typer.Option(..., "--out", help="Output folder."),
    seed: int = typer.Option(0, "--seed", help="Random seed (everything follows from it)."),
    kind: str = typer.Option("all", "--kind",
                             help="all | oscillation | closure | everted | leaks"),
    fmt: str = typer.Option("auto", "--format",
                            help="auto (AVI for 8-bit, TIFF for 16-bit) | avi | tiff | both"),
    n_frames: int = typer.Option(None, "--n-frames", help="Frames per video (default 200)."),
) -> None:
    from dataclasses import replace

    from valvectl.synth.video import KINDS, sample_scenes

    if kind != "all" and kind not in KINDS:
        raise ConfigError(f"option --kind = {kind!r}: expected all or one of {', '.join(KINDS)}")
    if fmt not in ("auto", "avi", "tiff", "both"):
        raise ConfigError(f"option --format = {fmt!r}: expected auto, avi, tiff or both")
    if n_frames is not None and not 2 <= n_frames <= 100000:
        raise ConfigError(f"option --n-frames = {n_frames}: expected 2..100000")
    if not 0 <= seed < 2**32:
        raise ConfigError(f"option --seed = {seed}: expected 0 <= seed < 2**32")
    if out.exists() and not out.is_dir():
        raise ConfigError("--out is a file, expected a folder", path=out)
    scenes = sample_scenes(seed)
    if kind != "all":
        scenes = {k: v for k, v in scenes.items() if v.kind == kind}
    if n_frames is not None:
        scenes = {k: replace(v, n_frames=n_frames) for k, v in scenes.items()}
    written = _render_scenes(out, scenes, fmt)
    info(f"wrote {len(written)} files to {out}")


def _render_scenes(out: Path, scenes: dict, fmt: str) -> list[Path]:
    import hashlib
    import json

    import numpy as np

    from valvectl.io.atomic import write_text_atomic
    from valvectl.io.images import write_avi_mjpg, write_tiff_stack
    from valvectl.synth.video import render, scene_dict

    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    with progress(len(scenes), "synth video") as advance:
        for name, sc in scenes.items():
            r = render(sc)
            want = {"auto": ["avi"] if sc.bit_depth == 8 else ["tiff"], "avi": ["avi"],
                    "tiff": ["tiff"], "both": ["avi", "tiff"]}[fmt]
            if sc.bit_depth > 8 and "avi" in want:
                want = [w for w in want if w != "avi"] or ["tiff"]
            for w in want:
                p = out / f"{name}.{'avi' if w == 'avi' else 'tif'}"
                if w == "avi":
                    write_avi_mjpg(p, r.frames, sc.fps)
                else:
                    write_tiff_stack(p, r.frames, compress=True)
                written.append(p)
            tab = r.truth_table()
            lines = ["frame,t_s,area_px2,dS_px2,area_polygon_px2"]
            lines += [f"{int(i)},{t:.9g},{a:.6f},{d:.6f},{ap:.6f}" for i, t, a, d, ap in
                      zip(tab["frame"], tab["t_s"], tab["area_px2"], tab["dS_px2"],
                          tab["area_polygon_px2"], strict=True)]
            p = out / f"{name}.truth.csv"
            write_text_atomic(p, "\n".join(lines) + "\n")
            written.append(p)
            meta = {"scene": scene_dict(sc), "mm_per_px": sc.mm_per_px,
                    "closure_frame": r.closure_frame, "S0_px2": float(r.area_px2[0]),
                    "truth": "area/dS of the rendered (supersampled) shape, px^2; dS vs "
                             "frame 0"}
            p = out / f"{name}.scene.json"
            write_text_atomic(p, json.dumps(meta, indent=1, sort_keys=True,
                                            default=lambda o: None if o is np.nan else o))
            written.append(p)
            advance(1)
    sums = [f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.name}"
            for p in sorted(out.iterdir()) if p.is_file() and p.name != "SHA256SUMS"]
    write_text_atomic(out / "SHA256SUMS", "\n".join(sums) + "\n")
    return written


_SYNTH_WAITS_HELP = (
    "A synthetic waiting-time experiment (Fig. 4c's measured points): for two cones and a "
    "few flow rates each, every trial's waiting time is one run of the paper's noisy "
    "oscillator (OU noise, the waits scene's parameters) converted to seconds with the "
    "cone's omega, rendered as a small closure video (flow starts at frame 0; the orifice "
    "follows the run's x(t) and snaps into a coaptation slit at t_wait). Writes NAME.avi "
    "per trial, trials.csv (truth), truth.json, README.md and SHA256SUMS in DIR; the same "
    "seed gives identical files (valvectl.synth.waits).\n\n"
    "Example: valvectl synth waits --out sample_data/waits --seed 2"
)


def synth_waits(
    out: Path = typer.Option(..., "--out", help="Output folder."),
    seed: int = typer.Option(2, "--seed", help="Random seed (model noise and rendering)."),
    cone_a10: Path = typer.Option(Path("configs/cone_alpha10.toml"), "--cone-a10",
                                  help="Cone file of the first cone (omega ~ 2.66 /s)."),
    cone_a20: Path = typer.Option(Path("configs/cone_alpha20_fig4c.toml"), "--cone-a20",
                                  help="Cone file of the second cone (omega ~ 6.45 /s)."),
) -> None:
    from valvectl.config import load_cone
    from valvectl.io.atomic import write_text_atomic
    from valvectl.io.images import write_avi_mjpg
    from valvectl.sim.model import Params
    from valvectl.sim.params import from_cone
    from valvectl.sim.threshold import u0_star
    from valvectl.synth.waits import (
        DEFAULT_DISTANCES,
        WaitsCone,
        WaitsDesign,
        draw,
        readme_text,
        render_trial,
        trials_csv,
        truth_json,
    )

    if not 0 <= seed < 2**40:
        raise ConfigError(f"option --seed = {seed}: expected 0 <= seed < 2**40")
    des = WaitsDesign()
    cones, files = [], {}
    for name, path in (("a10", cone_a10), ("a20", cone_a20)):
        c = load_cone(path)
        cp = from_cone(c)
        cones.append(WaitsCone(name, cp.omega_per_s, cp.velocity_scale_mm_s,
                               c.geometry.r_b_mm, c.geometry.alpha_deg,
                               DEFAULT_DISTANCES[name]))
        files[name] = str(path)
    us = u0_star(Params(abar=des.abar, zeta=des.zeta, lam=des.lam), x_div=des.x_div)
    drawn = draw(des, cones, us, seed)
    omega = {c.name: c.omega_per_s for c in cones}
    out.mkdir(parents=True, exist_ok=True)
    with progress(len(drawn.trials), "synth waits") as advance:
        for tr in drawn.trials:
            r = render_trial(tr, drawn.paths[tr.name], des, omega[tr.cone])
            write_avi_mjpg(out / f"{tr.name}.avi", r.frames, tr.fps)
            advance(1)
    write_text_atomic(out / "trials.csv", trials_csv(drawn.trials))
    write_text_atomic(out / "truth.json", truth_json(drawn, des, cones, files, seed))
    write_text_atomic(out / "README.md", readme_text(drawn.trials, cones, seed))
    _write_sha256sums(out)
    info(f"wrote {len(drawn.trials)} trials to {out}")


def _write_sha256sums(out: Path) -> None:
    import hashlib

    from valvectl.io.atomic import write_text_atomic

    sums = [f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.name}"
            for p in sorted(out.iterdir()) if p.is_file() and p.name != "SHA256SUMS"]
    write_text_atomic(out / "SHA256SUMS", "\n".join(sums) + "\n")


def register(app: typer.Typer) -> None:
    app.command("analyze-video", help=_HELP)(analyze_video)
    synth_app.command("video", help=_SYNTH_HELP)(synth_video)
    synth_app.command("waits", help=_SYNTH_WAITS_HELP)(synth_waits)
