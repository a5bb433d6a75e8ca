"""Closed / unreadable frames, closure time, reference choice, ROI, tube scale."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from valvectl.errors import DataError
from valvectl.synth.video import VideoScene, render
from valvectl.video.analyze import analyze
from valvectl.video.closure import detect_closure
from valvectl.video.roi import parse_roi, tube_radius_px
from valvectl.video.segment import STATUS_CLOSED, STATUS_OK, STATUS_UNREADABLE
from valvectl.video.sources import ArraySource

SCENE = VideoScene(kind="closure", n_frames=120, fps=1000.0, seed=201)


@pytest.fixture(scope="module")
def closing():
    return render(SCENE)


def test_blank_and_shell_only_frames_are_nan_and_zero_with_reasons(closing):
    fr = closing.frames.copy()
    fr[10] = 0  # dropped (black) frame: unreadable
    fr[11] = fr[-1]  # all shell: closed
    fr[12] = 128  # featureless grey: unreadable
    res = analyze(ArraySource(fr))
    assert np.isnan(res.area_px2[10]) and res.status[10] == STATUS_UNREADABLE
    assert np.isnan(res.area_px2[12]) and res.status[12] == STATUS_UNREADABLE
    assert res.area_px2[11] == 0 and res.status[11] == STATUS_CLOSED
    assert res.status[0] == STATUS_OK
    assert sum(v for k, v in res.reasons.items() if k.startswith("unreadable")) == 2
    assert sum(res.reasons.values()) == fr.shape[0]


def test_closure_time_matches_truth(closing):
    res = analyze(ArraySource(closing.frames, fps=SCENE.fps))
    s0 = closing.area_px2[0]
    true_first = int(np.argmax(closing.area_px2 < 0.1 * s0))
    # the slit is ~5% of S0: closure (coaptation) within 2 frames of the truth
    assert abs(res.closure.frame_close - true_first) <= 2
    assert res.closure.t_onset < res.closure.t_close
    assert np.isclose(res.closure.t_close, res.closure.frame_close / SCENE.fps)


def test_closure_detector_needs_a_sustained_collapse():
    t = np.arange(10) / 100.0
    area = np.array([10, 10, 0.5, 10, 10, 0.5, 0.4, 0.3, 0.2, 0.1])
    cl = detect_closure(t, np.arange(10), area, 10 - area, 10.0, hold=3)
    assert cl.frame_close == 5 and cl.events_frame == [5]


def test_reference_frame_and_frame_selection(closing):
    res = analyze(ArraySource(closing.frames), start=4, stop=60, step=2, reference=20)
    assert res.frame[0] == 4 and res.frame[-1] == 58
    assert res.setup.reference_frame == 20
    i = int(np.flatnonzero(res.frame == 20)[0])
    assert res.dS_px2[i] < 1.0
    truth_ref = closing.area_px2[20]
    assert abs(res.setup.s_ref_px2 - truth_ref) / truth_ref < 0.005


def test_no_orifice_in_reference_is_a_data_error(closing):
    with pytest.raises(DataError):
        analyze(ArraySource(np.full((3, 64, 64), 100, np.uint8)))


def test_user_roi_parsing_and_use(closing):
    assert parse_roi("auto") is None
    assert parse_roi("10,20,100,90") == (10, 20, 100, 90)
    from valvectl.errors import ConfigError

    with pytest.raises(ConfigError):
        parse_roi("10,20,100")
    res = analyze(ArraySource(closing.frames[:5]), roi=(70, 70, 180, 180))
    assert res.setup.roi == (70, 70, 180, 180)
    assert abs(res.area_px2[0] - closing.area_px2[0]) / closing.area_px2[0] < 0.005


def test_tube_scale_from_inner_diameter():
    sc = replace(SCENE, n_frames=1, tube_radius_px=131.3)
    r = render(sc)
    rad = tube_radius_px(r.frames[0], sc.centre_px, 1.3 * sc.r0_px)
    # an isolated sharp circular step: the fitted radius is good to ~0.1 px
    assert abs(rad - 131.3) < 0.3
    no_tube = render(replace(sc, tube_radius_px=None))
    assert tube_radius_px(no_tube.frames[0], sc.centre_px, 1.3 * sc.r0_px) is None


def test_reader_failing_mid_stream_keeps_what_was_measured(closing):
    class Broken(ArraySource):
        def _iter(self, start, stop, step):
            for i, f in super()._iter(start, stop, step):
                if i == 7:
                    raise OSError("truncated file")
                yield i, f

    res = analyze(Broken(closing.frames))
    assert res.frame.size == 7 and res.decoding_stopped == "truncated file"
    assert any(k.startswith("decoding stopped") for k in res.reasons)


def test_particle_looking_like_the_opening_beside_it_is_not_counted():
    """A dark particle (orifice-dark) sitting on the shell next to a dark orifice is a
    separate component that never overlapped the orifice: dropped, not a leak channel."""
    import cv2

    sc = replace(SCENE, kind="oscillation", polarity="dark", n_frames=40, n_tracers=0, seed=202)
    r = render(sc)
    fr = r.frames.copy()
    cx, cy = sc.centre_px
    for i in range(10, 40):
        cv2.circle(fr[i], (int(cx + 70), int(cy)), 2, int(fr[i][int(cy), int(cx)]), -1)
    res = analyze(ArraySource(fr))
    assert res.n_components.max() == 1
    rel = (res.area_px2 - r.area_px2) / r.area_px2
    # the particle (~13 px², 0.1% of S0) would otherwise be added to every frame
    assert np.abs(rel).max() < 0.001
