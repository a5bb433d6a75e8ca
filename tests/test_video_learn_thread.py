"""The segmenter's shell-model update thread (ROIs >= LEARN_THREAD_MIN_PX): a failed
update is discarded (the model as it was before it), charged to the frame that waits for
it, and the later frames are measured; the thread gives the same numbers as no thread."""

from __future__ import annotations

import numpy as np

import valvectl.video.segment as segmod
from valvectl.synth.video_battery import render_condition
from valvectl.video.analyze import analyze, setup_from_frame
from valvectl.video.segment import STATUS_UNREADABLE, Segmenter
from valvectl.video.sources import ArraySource


def _frames():
    # r0 150-195 px in 560^2: the ROI is far above the thread's threshold
    truth, frames = render_condition("large", 1, n_frames=14)
    return frames


def _flaky(monkeypatch, snap):
    real = Segmenter._learn
    calls = {"n": 0}

    def flaky(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 4:
            snap["B"] = self._B_before.copy()
            self.B[...] = 0.0  # half-written, then failing
            raise RuntimeError("injected")
        return real(self, *a, **k)

    monkeypatch.setattr(Segmenter, "_learn", flaky)


def test_failed_update_is_discarded_and_the_later_frames_measured(monkeypatch):
    frames = _frames()
    setup = setup_from_frame(frames[0], reference_frame=0)
    x, y, w, h = setup.roi
    assert w * h >= segmod.LEARN_THREAD_MIN_PX
    seg = Segmenter(setup.model)
    snap = {}
    _flaky(monkeypatch, snap)
    failed = []
    for i, f in enumerate(frames):
        try:
            seg(np.ascontiguousarray(f[y : y + h, x : x + w]))
        except RuntimeError:
            failed.append(i)
            # the model is the one from before the failed update, not the zeroed copy
            np.testing.assert_array_equal(seg.B, snap["B"])
    seg.close()
    assert len(failed) == 1


def test_failed_update_is_one_unreadable_frame_in_the_analysis(monkeypatch):
    frames = _frames()
    _flaky(monkeypatch, {})
    res = analyze(ArraySource(frames, fps=1000.0))
    bad = np.flatnonzero(res.status == STATUS_UNREADABLE)
    assert bad.size == 1, res.reasons
    assert res.reasons.get("unreadable: RuntimeError") == 1
    assert np.all(np.isfinite(res.area_px2[bad[0] + 1 :]))


def test_update_thread_gives_the_same_numbers_as_none(monkeypatch):
    frames = _frames()
    a = analyze(ArraySource(frames, fps=1000.0))
    monkeypatch.setattr(segmod, "LEARN_THREAD", False)
    b = analyze(ArraySource(frames, fps=1000.0))
    np.testing.assert_array_equal(a.area_px2, b.area_px2)
    np.testing.assert_array_equal(a.dS_px2, b.dS_px2)
    np.testing.assert_array_equal(a.quality, b.quality)
