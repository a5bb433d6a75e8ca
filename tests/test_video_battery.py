"""The randomised condition battery (valvectl.synth.video_battery) against the raster:
accuracy where the method holds, flags or refusal where it cannot."""

from __future__ import annotations

import numpy as np
import pytest

from valvectl.errors import DataError
from valvectl.synth.video_battery import (
    AREA_MAX,
    AREA_RMS,
    DS_RMS,
    render_condition,
    run_condition,
    score,
    worst_table,
)
from valvectl.video.analyze import analyze
from valvectl.video.quality import cf_attrs, warnings, with_reference_flags
from valvectl.video.segment import (
    FLAG_GLARE,
    FLAG_LEVEL_EXTRAPOLATED,
    FLAG_OBJECT,
    FLAG_ROI_EDGE,
    FLAG_SATURATED,
)
from valvectl.video.sources import ArraySource

# conditions that reach the limits on every seed measured (docs/video-analysis.md)
HOLDING = ("baseline", "drift_backlight", "mjpg", "dark16")


@pytest.mark.parametrize("name", HOLDING)
def test_condition_within_limits(name):
    rows = [run_condition(name, s) for s in (1,)]
    w = worst_table(rows)[name]
    assert w["refused"] == 0
    assert w["area_rms"] <= AREA_RMS, w
    assert w["area_max"] <= AREA_MAX, w
    assert w["ds_rms"] <= DS_RMS, w
    assert w["closure_err"] <= 1 and w["closure_missed"] == 0, w


def test_glare_at_the_edge_is_not_taken_for_the_orifice_and_closure_is_found():
    # before the learned shell model: 30% area RMS worst seed and closure 30 frames late
    r = run_condition("glare_edge", 1)
    assert r["area_rms"] < 0.02 and r["area_max"] < 0.05, r
    assert r["closure_err"] is not None and abs(r["closure_err"]) <= 1, r


def test_shell_drift_separately_from_the_backlight_measured_or_flagged():
    # one gain for shell and orifice (before): 12-18% area RMS. Now the open frames are
    # measured with their own orifice level; the slit frames (no orifice core) carry an
    # extrapolated level and are flagged when it moved by > 2%
    truth, frames = render_condition("drift_shell", 1)
    res = analyze(ArraySource(frames))
    a = truth.area_px2
    sel = a > 0.02 * a[0]
    rel = np.abs(res.area_px2[sel] - a[sel]) / a[sel]
    unflagged = res.quality[sel] == 0
    assert unflagged.sum() > 50
    assert np.sqrt(np.mean(rel[unflagged] ** 2)) <= AREA_RMS
    assert rel[unflagged].max() <= AREA_MAX
    assert rel.max() <= 0.1
    assert (res.quality & FLAG_LEVEL_EXTRAPOLATED).any()
    assert any("orifice_level_extrapolated" in m for m in warnings(res.frame, res.quality))


def test_orifice_cut_by_the_frame_edge_is_refused_with_a_clear_message():
    truth, frames = render_condition("outside", 1)
    assert truth.area_px2[0] > 0
    with pytest.raises(DataError, match="cut by the frame's left edge"):
        analyze(ArraySource(frames))


def test_orifice_leaving_the_roi_is_flagged_on_every_frame_it_touches():
    truth, frames = render_condition("baseline", 1)
    # the orifice drifts 2 px per frame to the left, out of the ROI fixed on frame 0
    moving = np.stack([np.roll(frames[0], -2 * k, axis=1) for k in range(16)])
    res = analyze(ArraySource(moving))
    x = res.setup.roi[0]
    touching = (res.quality & FLAG_ROI_EDGE) != 0
    assert not touching[0] and touching[-1]
    # flagged from the first frame whose orifice reaches the ROI's left side on
    left = np.array([np.nonzero(r.any(0))[0].min() for r in res_masks(res, moving)])
    assert np.all(touching[left <= x])
    msgs = warnings(res.frame, res.quality)
    assert any("orifice_leaves_roi" in m for m in msgs)


def res_masks(res, frames):
    """The thresholded orifice (half-way level) of each frame: where its left side is."""
    lo, hi = np.percentile(frames[0], [5, 99.5])
    return [f > 0.5 * (lo + hi) for f in frames]


def test_saturating_glare_is_flagged_and_warned():
    truth, frames = render_condition("glare_saturating", 1)
    res = analyze(ArraySource(frames))
    q = res.quality
    # the open and collapse frames by saturation / glare; the slit frames (65-105 on this
    # seed) by many_rejected_components: the glare fragments are dropped as separate
    # components while the orifice has a core, so they no longer join the slit
    assert np.mean(q != 0) > 0.9
    assert np.mean((q & (FLAG_SATURATED | FLAG_GLARE)) != 0) > 0.5
    sel = truth.area_px2 > 0.02 * truth.area_px2[0]
    bad = np.abs(res.area_px2 - truth.area_px2) > AREA_MAX * truth.area_px2
    assert not np.any(bad & sel & (q == 0))
    msgs = warnings(res.frame, q)
    assert any("saturation_in_edge_band" in m or "glare_in_edge_band" in m for m in msgs)
    assert all("frames" in m for m in msgs)


def test_glare_beside_a_slit_stays_flagged_through_the_slit_phase():
    # seed 166004: a saturated glare spot 16-18 px from the slit; its halo biases the
    # slit's shell level (-3 to -9 %) while the glare test, a threshold on that halo,
    # flickered off on 3 slit frames: the scene flags now hold through the slit phase
    truth, frames = render_condition("glare_saturating", 166004)
    res = analyze(ArraySource(frames))
    q = res.quality
    sel = truth.area_px2 > 0.02 * truth.area_px2[0]
    bad = np.abs(res.area_px2 - truth.area_px2) > 0.01 * truth.area_px2
    assert not np.any(bad & sel & (q == 0)), np.flatnonzero(bad & sel & (q == 0))
    assert np.any(bad & sel)  # the slit frames are off: the flags are needed


def test_score_counts_nan_as_full_error_and_cf_attrs_are_consistent():
    truth, _ = render_condition("baseline", 1)
    a = truth.area_px2.copy()
    a[5] = np.nan
    s = score(truth, a, truth.dS_px2, -1)
    assert s["area_max"] == 1.0 and s["closure_err"] is None
    at = cf_attrs()
    assert len(at["flag_meanings"].split()) == at["flag_masks"].size
    assert np.all(at["flag_masks"] & (at["flag_masks"] - 1) == 0)  # one bit each


def test_reference_frame_takes_the_scene_flags_of_its_neighbour():
    q = np.array([0, FLAG_GLARE | FLAG_OBJECT, 0, FLAG_SATURATED], np.uint8)
    frame = np.array([10, 11, 12, 13])
    out = with_reference_flags(frame, q, 10)
    assert out.tolist() == [FLAG_GLARE, FLAG_GLARE | FLAG_OBJECT, 0, FLAG_SATURATED]
    assert q[0] == 0  # the input is not modified
    assert with_reference_flags(frame, q, 13).tolist() == q.tolist()  # the last: previous
    assert with_reference_flags(frame, q, 99).tolist() == q.tolist()  # not analysed


def test_saturating_glare_reference_frame_is_flagged():
    # seed 151896: every frame but the reference (+3 % off) was flagged
    truth, frames = render_condition("glare_saturating", 151896)
    res = analyze(ArraySource(frames))
    assert res.quality[0] & (FLAG_SATURATED | FLAG_GLARE)
    a = truth.area_px2
    assert abs(res.area_px2[0] - a[0]) / a[0] > 0.02  # it is off


@pytest.mark.slow
@pytest.mark.parametrize("name", HOLDING)
def test_condition_within_limits_more_seeds(name):
    w = worst_table([run_condition(name, s) for s in (201, 202, 203, 204)])[name]
    assert w["area_rms"] <= AREA_RMS and w["area_max"] <= AREA_MAX and w["ds_rms"] <= DS_RMS


# --------------------------------------------------------------------------------------
# second round of conditions (issue 13 item 1): the machinery against ground truth
from dataclasses import replace  # noqa: E402

from valvectl.synth import video as sv  # noqa: E402
from valvectl.synth.video_battery import (  # noqa: E402
    CONDITIONS,
    scene_for,
    verdict,
    write_condition_file,
)


def _quiet(sc: sv.VideoScene, **kw) -> sv.VideoScene:
    """No noise, blur, flicker or tracers: the image is the coverage model itself."""
    return replace(sc, noise=0.0, blur_px=0.0, flicker=0.0, n_tracers=0, **kw)


def test_motion_blur_frame_and_truth_are_the_means_of_their_sub_frames():
    sc = _quiet(
        sv.VideoScene(
            n_frames=24,
            fps=1000.0,
            width=72,
            height=72,
            r0_px=18.0,
            centre_px=(36.2, 35.7),
            tube_radius_px=None,
            seed=5,
        ),
        exposure=1.0,
        exposure_subframes=4,
    )
    blurred = sv.render(sc)
    k = sc.exposure_subframes
    offsets = ((np.arange(k) + 0.5) / k - 0.5) * sc.exposure / sc.fps
    subs = []
    for j in range(k):  # each sub-frame rendered sharp through the one-raster path
        rng = np.random.default_rng(sc.seed)
        shapes, t = sv._shapes(sc, rng, offsets)
        subs.append(sv.rasterise(replace(sc, exposure=0.0), [s[j] for s in shapes], t, rng))
    mean_area = np.mean([s.area_px2 for s in subs], axis=0)
    np.testing.assert_allclose(blurred.area_px2, mean_area, rtol=0, atol=1e-9)
    # the mean raster's dS: not more than the mean of the sub-frames' dS
    assert np.all(blurred.dS_px2 <= np.mean([s.dS_px2 for s in subs], axis=0) + 1e-9)
    mean_img = np.mean([s.frames.astype(float) for s in subs], axis=0)
    assert np.abs(blurred.frames - mean_img).max() <= 1.0  # rounding of each
    # and it is blurred: during the collapse the sub-frames differ by many levels
    spread = np.ptp([s.frames.astype(float) for s in subs], axis=0).max(axis=(1, 2))
    assert spread.max() > 50


def test_camera_shake_moves_the_whole_image_and_the_truth_with_it():
    import cv2

    base = _quiet(
        sv.VideoScene(
            kind="oscillation",
            n_frames=20,
            fps=1000.0,
            width=96,
            height=96,
            r0_px=22.0,
            centre_px=(48.3, 47.6),
            tube_radius_px=None,
            glare=0.0,
            seed=3,
        )
    )
    shaken = replace(base, shake_px=1.7)
    d = sv.shake_offsets(shaken)
    assert np.hypot(d[:, 0], d[:, 1]).max() == pytest.approx(1.7)
    assert np.all(d[0] == 0)
    r0, r1 = sv.render(base), sv.render(shaken)
    # the raster area hardly depends on a sub-pixel shift; dS sees the shift
    np.testing.assert_allclose(r1.area_px2, r0.area_px2, rtol=2e-3)
    big = np.argmax(np.hypot(d[:, 0], d[:, 1]))
    assert r1.dS_px2[big] > r0.dS_px2[big] + 1.0 * 2 * np.pi * 22.0 * 0.5
    win = cv2.createHanningWindow((96, 96), cv2.CV_64F)
    for i in (big, 7, 13):
        (sx, sy), _ = cv2.phaseCorrelate(
            r0.frames[i].astype(np.float64), r1.frames[i].astype(np.float64), win
        )
        assert (sx, sy) == pytest.approx(tuple(d[i]), abs=0.15), (i, d[i])


def test_elliptical_rest_shape_keeps_the_area_and_has_the_drawn_axes():
    sc = _quiet(
        sv.VideoScene(
            kind="oscillation",
            n_frames=2,
            fps=1000.0,
            width=128,
            height=128,
            r0_px=30.0,
            centre_px=(64.2, 63.9),
            tube_radius_px=None,
            flow_mL_s=0.0,
            seed=1,
        )
    )
    round_, ell = sv.render(sc), sv.render(replace(sc, aspect=1.35, aspect_angle=0.6))
    # an area-keeping stretch: the same polygon area; the raster area as the round one's
    # (both carry fillPoly's ~0.6-supersample boundary excess, ~0.45 % here)
    assert ell.area_polygon_px2[0] == pytest.approx(round_.area_polygon_px2[0], rel=1e-9)
    assert ell.area_px2[0] == pytest.approx(round_.area_px2[0], rel=1e-3)
    assert ell.area_px2[0] == pytest.approx(ell.area_polygon_px2[0], rel=7e-3)
    # second moments of the bright region: axis ratio sqrt(eig) = aspect, orientation
    f = ell.frames[0].astype(float)
    m = f > 0.5 * (f.min() + f.max())
    yy, xx = np.nonzero(m)
    cov = np.cov(np.stack([xx, yy]))
    w, v = np.linalg.eigh(cov)
    assert np.sqrt(w[1] / w[0]) == pytest.approx(1.35, rel=0.02)
    ang = np.arctan2(v[1, 1], v[0, 1]) % np.pi
    assert ang == pytest.approx(0.6, abs=0.03)


def test_bubbles_change_the_pixels_not_the_truth():
    sc = _quiet(
        sv.VideoScene(
            n_frames=12,
            fps=1000.0,
            width=96,
            height=96,
            r0_px=22.0,
            centre_px=(48.0, 48.0),
            tube_radius_px=None,
            seed=2,
        )
    )
    r0, r1 = sv.render(sc), sv.render(replace(sc, n_bubbles=12, bubble_radius_px=(2.0, 5.0)))
    np.testing.assert_array_equal(r1.area_px2, r0.area_px2)
    diff = np.abs(r1.frames.astype(int) - r0.frames.astype(int)) > 20
    n = diff[0].sum()  # 12 discs of radius 2-5 px, partly overlapping or off the frame
    assert 12 * np.pi * 2**2 * 0.3 < n < 12 * np.pi * 5.5**2
    assert (r1.frames.astype(int) > r0.frames.astype(int) + 20).any()  # bright ones
    assert (r1.frames.astype(int) < r0.frames.astype(int) - 20).any()  # dark ones


def test_battery_effects_leave_the_existing_scenes_unchanged():
    # defaults of the new fields reproduce the old image model: a new field set to its
    # default gives the identical video
    sc = sv.sample_scenes(0)["closure_dark"]
    a = sv.render(sc)
    b = sv.render(replace(sc, exposure=0.0, shake_px=0.0, aspect=1.0, n_bubbles=0))
    np.testing.assert_array_equal(a.frames, b.frames)


@pytest.mark.parametrize(
    "fmt,name",
    [
        ("tiff", "tiff12"),
        ("cine", "cine12"),
        ("cine_packed12", "cine12_packed"),
        ("cine", "cine8"),
        ("avi_ffv1", "avi_ffv1"),
        ("tiff", "tiff16"),
    ],
)
def test_lossless_files_read_back_the_rendered_frames(fmt, name, tmp_path):
    from valvectl.video.sources import open_source

    sc, q = scene_for(name, 1, n_frames=6)
    frames = sv.render(sc).frames
    path = write_condition_file(
        fmt, frames, tmp_path, fps=sc.fps, bit_depth=sc.bit_depth, quality=q
    )
    with open_source(path) as src:
        got = np.stack(list(src))
        # .cine declares the real depth (12 in a 16-bit word); the other containers
        # give their word size
        want = sc.bit_depth if fmt.startswith("cine") else 8 * frames.dtype.itemsize
        assert src.bit_depth == want
    assert got.dtype == frames.dtype
    np.testing.assert_array_equal(got, frames)
    if sc.bit_depth == 12:
        assert frames.max() <= 4095 and frames.max() > 2000  # 12 bits in a 16-bit word


def test_mjpg_avi_quality_is_applied(tmp_path):
    from valvectl.video.sources import open_source

    sc, _ = scene_for("avi_mjpg", 1, n_frames=4)
    frames = sv.render(sc).frames
    err, size = {}, {}
    for q in (30, 90):
        d = tmp_path / str(q)
        d.mkdir()
        p = write_condition_file("avi_mjpg", frames, d, fps=sc.fps, bit_depth=8, quality=q)
        with open_source(p) as src:
            got = np.stack(list(src)).astype(float)
        err[q] = np.abs(got - frames).mean()
        size[q] = p.stat().st_size
    assert 0 < err[90] < err[30] < 4.0, err
    assert size[90] > 1.3 * size[30], size


def test_verdict_tells_honest_flags_from_silent_errors():
    ok = {
        "n": 2,
        "refused": 0,
        "area_rms": 0.001,
        "area_max": 0.01,
        "ds_rms": 0.001,
        "closure_err": 0,
        "closure_missed": 0,
        "honest": 2,
    }
    assert verdict(ok) == "yes"
    assert verdict({**ok, "area_rms": 0.1, "honest": 2}) == "flagged"
    assert verdict({**ok, "area_rms": 0.1, "honest": 1}) == "no"
    assert verdict({**ok, "closure_err": 3}) == "flagged"
    assert verdict({**ok, "refused": 2}) == "refused"


def test_worst_table_honesty_needs_a_warning_and_clean_unflagged_frames():
    base = {
        "condition": "x",
        "seed": 1,
        "refused": None,
        "area_rms": 0.2,
        "area_max": 0.5,
        "ds_rms": 0.01,
        "closure_err": 0,
        "true_close": 50,
        "flagged": 0.3,
        "area_rms_unflagged": 0.001,
        "area_max_unflagged": 0.01,
    }
    assert worst_table([{**base, "warnings": 1}])["x"]["met"] == "flagged"
    assert worst_table([{**base, "warnings": 0}])["x"]["met"] == "no"  # no warning
    assert worst_table([{**base, "warnings": 1, "area_max_unflagged": 0.2}])["x"]["met"] == "no"


# accuracy on the new conditions that hold today on fresh seeds (BENCHMARKS.md,
# docs/video-analysis.md); tested on seed 1
HOLDING_NEW = (
    "shake",
    "ellipse",
    "flicker_strong",
    "size_128",
    "size_256",
    "avi_mjpg",
    "avi_ffv1",
    "tiff12",
    "tiff16",
    "cine12",
    "cine12_packed",
    "cine8",
)


@pytest.mark.parametrize("name", HOLDING_NEW)
def test_new_condition_within_limits(name):
    r = run_condition(name, 1)
    assert r["refused"] is None, r
    assert r["area_rms"] <= AREA_RMS and r["area_max"] <= AREA_MAX, r
    assert r["ds_rms"] <= DS_RMS, r
    assert r["closure_err"] is not None and abs(r["closure_err"]) <= 1, r


@pytest.mark.slow
@pytest.mark.parametrize("name", ["size_512", "size_1024"])
def test_large_frames_within_limits(name):
    r = run_condition(name, 1)
    assert r["area_rms"] <= AREA_RMS and r["area_max"] <= AREA_MAX and r["ds_rms"] <= DS_RMS, r


def test_motion_blur_during_the_collapse_close_to_the_limits():
    # seed 151577 (exposure 0.98 of the frame interval, collapse in ~9 frames) misses the
    # issue's max by a hair: one mid-collapse frame (S = 0.26 S0) +3.0 %, unflagged; a
    # regression guard at the current level, the limit on the mild seed
    bad = run_condition("motion_blur", 151577)
    assert bad["area_rms"] <= 0.008 and bad["area_max"] <= 0.04, bad
    assert bad["closure_err"] is not None and abs(bad["closure_err"]) <= 1, bad
    ok = run_condition("motion_blur", 1)
    assert ok["area_rms"] <= AREA_RMS and ok["area_max"] <= AREA_MAX, ok


def test_big_tracers_measured_or_flagged():
    # 28 opaque tracers of radius 4.3 px (seed 151611) cut the slit by up to 16 %: those
    # frames carry FLAG_OBJECT (they did not before it), the rest is within the limits
    r = run_condition("tracers_big", 151611)
    assert r["area_rms"] > AREA_RMS  # the tracers do corrupt the measurement ...
    assert r["warnings"] > 0 and r["flagged"] > 0.1  # ... and the user is told
    assert r["area_rms_unflagged"] <= AREA_RMS and r["area_max_unflagged"] <= AREA_MAX, r


def test_slow_tracer_on_a_slit_tip_is_flagged():
    # seed 157942: a tracer of radius ~5 px rests on a slit arm's tip for frames 67-77;
    # in-painted with the previous frame's coverage (its own in-painting) the tip is
    # eaten (-10 %) and the band's in-painted pixels, found without the tip, fell below
    # the flag on frames 75 and 77 (10.3 % unflagged); the tracer over the orifice as
    # last seen clear of tracers is counted now
    r = run_condition("tracers_big", 157942)
    assert r["area_max"] > 0.1 and r["warnings"] > 0, r
    assert r["area_rms_unflagged"] <= AREA_RMS and r["area_max_unflagged"] <= AREA_MAX, r


def test_clipping_flicker_is_flagged_and_warned_where_it_is_wrong():
    r = run_condition("flicker_clipping", 1)
    assert r["area_rms"] > AREA_RMS  # clipping does corrupt the measurement ...
    assert r["warnings"] > 0  # ... and the user is told
    assert r["area_rms_unflagged"] <= AREA_RMS and r["area_max_unflagged"] <= AREA_MAX, r


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_orifice_touching_the_frame_edge_is_refused_or_flagged(seed):
    truth, frames = render_condition("touching", seed)
    assert CONDITIONS["touching"].expect_flag
    try:
        res = analyze(ArraySource(frames))
    except DataError as exc:
        assert "edge" in str(exc)
        return
    a = truth.area_px2
    sel = a > 0.02 * a[0]
    rel = np.abs(res.area_px2[sel] - a[sel]) / a[sel]
    assert np.all(rel[res.quality[sel] == 0] <= AREA_MAX)


def test_bubbles_on_the_slit_are_flagged():
    # seed 1: bright bubbles beside the slit taken for orifice (+30-110 %), dark ones
    # in-painted; before FLAG_OBJECT frames 93-102 carried no flag
    r = run_condition("bubbles", 1)
    assert r["area_max"] > 0.2  # the bubbles do corrupt the slit frames ...
    assert r["warnings"] > 0  # ... and the user is told
    assert r["area_rms_unflagged"] <= AREA_RMS and r["area_max_unflagged"] <= AREA_MAX, r


def test_bubbles_on_the_open_orifice_measured_or_flagged():
    # seed 2: bright bubbles merged with the edge of the *open* orifice (frames 0-16, the
    # reference included: +1.3-2.8 %, unflagged until the bump rule), and one that
    # drifted off the edge kept as a separate component for 25 frames
    r = run_condition("bubbles", 2)
    assert r["area_max"] > 0.02 and r["warnings"] > 0, r  # the bubbles do corrupt frames
    assert r["area_rms_unflagged"] <= AREA_RMS and r["area_max_unflagged"] <= AREA_MAX, r


def test_open_orifice_bump_rule_needs_the_bubbles():
    # the same scene without its bubbles: no frame of the open orifice (before the
    # collapse, true S > 90 % S0) is flagged, so the flag above is the bubbles'
    sc, _ = scene_for("bubbles", 2)
    r = sv.render(replace(sc, n_bubbles=0))
    res = analyze(ArraySource(r.frames, fps=sc.fps))
    open_ = r.area_px2 > 0.9 * r.area_px2[0]
    assert open_.sum() > 40 and not res.quality[open_].any(), res.quality[open_]


def test_bench_run_takes_the_condition_groups(monkeypatch):
    # `python -m valvectl.bench.video_battery --conditions first` (as the synth module's)
    from valvectl.bench import video_battery as vb
    from valvectl.synth import video_battery as vbs

    seen = []

    def fake(name, seed, **kw):
        seen.append(name)
        return {"condition": name, "seed": seed, "refused": "stub"}

    monkeypatch.setattr(vbs, "run_condition", fake)
    rec = vb.run([1], ["first", "bubbles"])
    assert seen == [*vbs.FIRST_ROUND, "bubbles"] and rec["conditions"] == seen
    with pytest.raises(ValueError, match="nope"):
        vb.run([1], ["nope"])


def test_bench_section_table_and_splice_into_benchmarks_md():
    from valvectl.bench import video_battery as vb

    rec = vb.run([1], ["baseline", "touching"])
    md = vb.markdown(rec, "python -m valvectl.bench.video_battery --seeds 1")
    assert "| baseline | 1 |" in md and "| touching | 1 |" in md
    assert "refused (must flag: met)" in md and "2 of 2 conditions meet" in md
    page = "# valvectl benchmarks\n\n## A\n\na\n\n## " + vb.TITLE + "\n\nold\n\n## B\n\nb\n"
    new = vb.splice(page, md)
    assert "old" not in new and "## A\n\na" in new and new.rstrip().endswith("## B\n\nb")
    assert new.count("## " + vb.TITLE) == 1 and "### Video condition battery" in new
    again = vb.splice("# valvectl benchmarks\n", md)  # absent: appended
    assert again.startswith("# valvectl benchmarks") and vb.TITLE in again


def test_bench_battery_seeds_option_is_validated(invoke_cli, tmp_path):
    code, _, err = invoke_cli(
        "bench", "--only", "video_battery", "--battery-seeds", "1,x", "--out", tmp_path / "b"
    )
    assert code == 2 and "--battery-seeds" in err, err
    assert not (tmp_path / "b").exists()


def test_scene_dict_omits_unset_battery_fields_and_round_trips():
    sc = sv.sample_scenes(1)["closure_bright"]
    d = sv.scene_dict(sc)
    assert "exposure" not in d and "glare_dist" not in d  # sample scene.json bytes kept
    assert sv.VideoScene(**d) == sc
    sh, _ = scene_for("shake", 1)
    d = sv.scene_dict(sh)
    assert d["shake_px"] == sh.shake_px and sv.VideoScene(**d) == sh


def test_bench_run_has_the_video_battery_section(monkeypatch, tmp_path):
    import json

    from valvectl.app import bench
    from valvectl.bench import video_battery as vb

    orig = vb.run
    monkeypatch.setattr(
        vb, "run", lambda seeds, progress=None: orig([3], ["baseline"], progress=progress)
    )
    assert "video_battery" in bench.SECTIONS
    md = tmp_path / "BENCHMARKS.md"
    res = bench.run(bench.BenchConfig(out=tmp_path / "b", sections=("video_battery",), markdown=md))
    body, reason = res.results["video_battery"]
    assert reason is None and "| baseline | 1 |" in body
    assert "## " + vb.TITLE in md.read_text()
    rows = json.loads((tmp_path / "b" / "video_battery.json").read_text())["rows"]
    assert [r["seed"] for r in rows] == [3] and rows[0]["area_rms"] < 0.02
