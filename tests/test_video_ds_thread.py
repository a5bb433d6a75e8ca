"""The worker threads of a large-ROI analysis (ROIs >= LEARN_THREAD_MIN_PX): the closed
frames' shell-model update and the open frames' dS run beside the next frame and give the
same numbers as no threads; a dS that fails in its worker is one unreadable frame."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import valvectl.video.analyze as anmod
import valvectl.video.segment as segmod
from valvectl.bench.video_analyze import scene
from valvectl.synth.video import render
from valvectl.video.analyze import analyze
from valvectl.video.segment import STATUS_CLOSED, STATUS_UNREADABLE
from valvectl.video.sources import ArraySource


@pytest.fixture(scope="module")
def frames():
    # the speed bench's scene (glare at the edge, tracers, flicker): oscillation,
    # collapse and 6 closed frames; r0 95 in 288^2: a ~250^2 ROI, above the threshold
    return render(replace(scene(288, 95), n_frames=50)).frames


def test_threads_give_the_same_numbers_as_none(frames, monkeypatch):
    a = analyze(ArraySource(frames, fps=1000.0))
    x, y, w, h = a.setup.roi
    assert w * h >= segmod.LEARN_THREAD_MIN_PX
    assert np.count_nonzero(a.status == STATUS_CLOSED) >= 3
    monkeypatch.setattr(segmod, "LEARN_THREAD_MIN_PX", 10**9)
    monkeypatch.setattr(anmod, "LEARN_THREAD_MIN_PX", 10**9)
    b = analyze(ArraySource(frames, fps=1000.0))
    np.testing.assert_array_equal(a.area_px2, b.area_px2)
    np.testing.assert_array_equal(a.dS_px2, b.dS_px2)
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.quality, b.quality)
    np.testing.assert_array_equal(a.area_sd_px2, b.area_sd_px2)
    assert np.all(np.isfinite(a.dS_px2)) and a.dS_px2.max() > 0


def test_a_frame_failing_after_its_measurement_same_numbers_with_a_slow_worker(frames, monkeypatch):
    # a frame that raises after the segmenter switched its coverage buffers submits no
    # dS job: the next frame must wait for the older job still reading the buffer it
    # switches back to (a slow worker made frame 5's dS frame 7's), and the failed
    # frame's dS stays NaN (its job was submitted before the failure and filled it in)
    import time

    real_sd, real_ds = anmod.area_sd, anmod.symmetric_difference

    def run(threaded: bool):
        calls = {"n": 0}

        def failing_sd(*a, **k):
            calls["n"] += 1
            if calls["n"] == 6:
                raise RuntimeError("injected")
            return real_sd(*a, **k)

        def slow_ds(*a, **k):
            time.sleep(0.01)
            return real_ds(*a, **k)

        with monkeypatch.context() as m:
            m.setattr(anmod, "area_sd", failing_sd)
            m.setattr(anmod, "symmetric_difference", slow_ds)
            if not threaded:
                m.setattr(segmod, "LEARN_THREAD_MIN_PX", 10**9)
                m.setattr(anmod, "LEARN_THREAD_MIN_PX", 10**9)
            return analyze(ArraySource(frames, fps=1000.0))

    a, b = run(True), run(False)
    bad = np.flatnonzero(a.status == STATUS_UNREADABLE)
    assert bad.size == 1 and np.isnan(a.dS_px2[bad[0]]) and np.isnan(a.area_px2[bad[0]])
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.dS_px2, b.dS_px2)
    np.testing.assert_array_equal(a.area_px2, b.area_px2)


def test_failed_ds_in_the_worker_is_one_unreadable_frame(frames, monkeypatch):
    real = anmod.symmetric_difference
    calls = {"n": 0}

    def flaky(*a, **k):
        calls["n"] += 1
        if calls["n"] == 5:
            raise RuntimeError("injected")
        return real(*a, **k)

    monkeypatch.setattr(anmod, "symmetric_difference", flaky)
    res = analyze(ArraySource(frames, fps=1000.0))
    bad = np.flatnonzero(res.status == STATUS_UNREADABLE)
    assert bad.size == 1, res.reasons
    assert res.reasons.get("unreadable: RuntimeError") == 1
    assert sum(res.reasons.values()) == res.frame.size
    assert np.isnan(res.area_px2[bad[0]]) and np.isnan(res.dS_px2[bad[0]])
    ok = np.ones(res.frame.size, bool)
    ok[bad] = False
    assert np.all(np.isfinite(res.area_px2[ok])) and np.all(np.isfinite(res.dS_px2[ok]))
