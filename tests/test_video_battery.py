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
from valvectl.video.quality import cf_attrs, warnings
from valvectl.video.segment import (
    FLAG_GLARE,
    FLAG_LEVEL_EXTRAPOLATED,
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
    assert np.mean((q & (FLAG_SATURATED | FLAG_GLARE)) != 0) > 0.9
    msgs = warnings(res.frame, q)
    assert any("saturation_in_edge_band" in m or "glare_in_edge_band" in m for m in msgs)
    assert all("frames" in m for m in msgs)


def test_score_counts_nan_as_full_error_and_cf_attrs_are_consistent():
    truth, _ = render_condition("baseline", 1)
    a = truth.area_px2.copy()
    a[5] = np.nan
    s = score(truth, a, truth.dS_px2, -1)
    assert s["area_max"] == 1.0 and s["closure_err"] is None
    at = cf_attrs()
    assert len(at["flag_meanings"].split()) == at["flag_masks"].size
    assert np.all(at["flag_masks"] & (at["flag_masks"] - 1) == 0)  # one bit each


@pytest.mark.slow
@pytest.mark.parametrize("name", HOLDING)
def test_condition_within_limits_more_seeds(name):
    w = worst_table([run_condition(name, s) for s in (201, 202, 203, 204)])[name]
    assert w["area_rms"] <= AREA_RMS and w["area_max"] <= AREA_MAX and w["ds_rms"] <= DS_RMS
