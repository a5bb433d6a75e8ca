"""The slit frames of a closing orifice under strong blur and noise (issue 13 item 2):
against the rendered raster of the battery's scenes."""

import numpy as np

from valvectl.synth.video_battery import render_condition, run_condition
from valvectl.video.analyze import setup_from_frame
from valvectl.video.segment import Segmenter


def test_faint_blurred_slit_arms_are_measured():
    # blur seed 1: sigma 2.8 px; on the last slit frame (S = 2.5 % S0) the arms are
    # ~1.3 px wide, their blurred peak ~0.15 of the contrast (below the 0.2 growth
    # level): they were lost (-48 %) until the ridge crests joined the mask
    r = run_condition("blur", 1)
    assert r["area_max"] < 0.10, r
    assert r["area_rms"] < 0.015, r


def test_noise_measured_and_tracer_test_above_it():
    truth, frames = render_condition("noise", 1)  # 11.1 grey levels of sensor noise
    setup = setup_from_frame(frames[0], reference_frame=0)
    assert abs(setup.model.noise_grey - truth.scene.noise) < 0.15 * truth.scene.noise
    seg = Segmenter(setup.model)
    # 4.5 noise sigmas beyond the shell level, not the fixed -0.2 (~1 % of the shell
    # pixels at this noise, whose halos biased the local shell level)
    assert np.isclose(seg.tracer_lv, -4.5 * setup.model.noise_grey / setup.model.contrast)
    assert seg.tracer_lv < -0.3
    # and the box of the local shell level grows with it (up to 2x)
    assert 2 * (seg.m.band_px + 2) >= seg.half >= 1.8 * (seg.m.band_px + 2)
    low = render_condition("baseline", 1)[1]
    seg0 = Segmenter(setup_from_frame(low[0], reference_frame=0).model)
    assert seg0.tracer_lv == -0.2
    assert seg0.half == seg0.m.band_px + 2


def test_a_lone_slit_frame_is_measured_by_a_fresh_segmenter():
    # a Segmenter without history (the figure step's stills: one frame each) on a slit
    # frame: the open-outline bump rule (the first frame is open by definition) took the
    # whole slit, thinner than its 6 px disc, for bumps and cut the mask to nothing
    truth, frames = render_condition("baseline", 1)
    setup = setup_from_frame(frames[0], reference_frame=0)
    a = truth.area_px2
    x, y, w, h = setup.roi
    slit = np.flatnonzero((a > 0.03 * a[0]) & (a < 0.15 * a[0]))
    assert slit.size
    for j in slit[:: max(slit.size // 4, 1)]:
        r = Segmenter(setup.model)(frames[j][y : y + h, x : x + w])
        assert r.cov is not None and r.area > 0, (j, r.reason)
        assert abs(r.area - a[j]) < 0.15 * a[j], (j, r.area, a[j])


def test_a_reference_on_the_collapse_keeps_its_arms():
    # the reference is the first analysed frame (--frames may start mid-closure): the
    # open-outline rules (one region, bump cut) must not cut its thin arms (they took
    # -1 to -11 % of S_ref at S = 54-16 % S0, and every dS/S with it)
    from valvectl.video.analyze import analyze
    from valvectl.video.sources import ArraySource

    truth, frames = render_condition("baseline", 1)
    rel = truth.area_px2 / truth.area_px2[0]
    for f in (0.5, 0.3, 0.16):
        k = int(np.argmin(np.abs(rel - f)))
        res = analyze(ArraySource(frames[k:], fps=1000.0))
        assert abs(res.area_px2[0] / truth.area_px2[k] - 1) < 0.01, (f, k, res.area_px2[0])
