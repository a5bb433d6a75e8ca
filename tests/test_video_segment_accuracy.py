"""Orifice area S(t) and dS(t) against exact synthetic ground truth.

The tolerances are the acceptance criteria of the video issue: over frames whose true
area is > 2% of S0, area RMS relative error <= 0.5% and max <= 3%; dS RMS error <= 2% of
max dS. Seeds differ from the sample data's (``valvectl synth video --seed 1``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from valvectl.synth.video import VideoScene, render
from valvectl.video.analyze import analyze
from valvectl.video.sources import ArraySource, open_source

AREA_RMS, AREA_MAX, DS_RMS = 0.005, 0.03, 0.02

# Harsh but realistic: tilted + vignetted backlight, glare near the orifice, 4% LED
# flicker, blur, sensor noise, 8 tracers crossing the orifice.
HARSH = VideoScene(
    n_frames=160,
    fps=1000.0,
    gradient=0.3,
    vignette=0.2,
    glare=0.12,
    flicker=0.05,
    noise=2.0,
    blur_px=1.0,
    n_tracers=8,
    seed=101,
)


def errors(truth, res):
    a_t, d_t = truth.area_px2, truth.dS_px2
    sel = a_t > 0.02 * a_t[0]
    rel = (res.area_px2[sel] - a_t[sel]) / a_t[sel]
    return (
        float(np.sqrt(np.mean(rel**2))),
        float(np.abs(rel).max()),
        float(np.sqrt(np.mean((res.dS_px2 - d_t) ** 2)) / d_t.max()),
    )


def check(truth, res):
    rms, mx, ds = errors(truth, res)
    assert np.all(np.isfinite(res.area_px2)), res.reasons
    assert rms <= AREA_RMS, f"area RMS relative error {rms:.4%}"
    assert mx <= AREA_MAX, f"area max relative error {mx:.3%}"
    assert ds <= DS_RMS, f"dS RMS error {ds:.3%} of max dS"


@pytest.fixture(scope="module")
def bright_avi(tmp_path_factory):
    from valvectl.io.images import write_avi_mjpg

    sc = replace(HARSH, kind="closure", polarity="bright", seed=102)
    r = render(sc)
    p = tmp_path_factory.mktemp("vid") / "bright.avi"
    write_avi_mjpg(p, r.frames, sc.fps)
    return r, p


def test_bright_orifice_mjpg_avi_closing_to_slit(bright_avi):
    r, p = bright_avi
    with open_source(p) as src:
        res = analyze(src)
    assert res.setup.polarity == "bright"
    check(r, res)
    # fully closed frames give area 0 (status closed), not NaN
    closed = r.area_px2 == 0
    assert closed.any() and np.all(res.area_px2[closed] == 0)


def test_dark_orifice_16bit_tiff_stack(tmp_path):
    from valvectl.io.images import write_tiff_stack

    sc = replace(
        HARSH,
        kind="closure",
        polarity="dark",
        bit_depth=16,
        noise=300.0,
        seed=103,
        slit_width_px=2.5,
        theta0=1.1,
    )
    r = render(sc)
    p = tmp_path / "dark.tif"
    write_tiff_stack(p, r.frames)
    with open_source(p) as src:
        res = analyze(src)
    assert res.setup.polarity == "dark"
    check(r, res)


def test_small_oscillation_dS_not_biased_by_noise():
    # dS of a small mode-3 oscillation is a few % of S0: the |noise| bias along the
    # unmoved edge must stay well below 2% of max dS
    sc = replace(HARSH, kind="oscillation", flow_mL_s=6.0, seed=104)
    r = render(sc)
    res = analyze(ArraySource(r.frames, fps=sc.fps))
    check(r, res)
    assert r.dS_px2.max() < 0.1 * r.area_px2[0]


def test_leak_channels_add_up_and_everted_state():
    # leaks without tracers: with 8 tracers crossing the pinching channels this scene
    # reaches ~0.47% RMS, no margin (see docs/video-analysis.md, limitations)
    for kind, seed, ntr in (("leaks", 105, 0), ("everted", 106, 8)):
        sc = replace(HARSH, kind=kind, seed=seed, slit_width_px=4.0, n_tracers=ntr)
        r = render(sc)
        res = analyze(ArraySource(r.frames, fps=sc.fps))
        check(r, res)
        if kind == "leaks":
            assert res.n_components[-1] == 3


def test_binary_mask_area_would_fail_the_tolerance():
    """The check can fail: a 0/1 mask at the mid level (what cv2.contourArea-style
    measures give) misses the acceptance criteria on the same slit scene."""
    import cv2

    sc = replace(HARSH, kind="closure", n_tracers=0, seed=107)
    r = render(sc)
    res = analyze(ArraySource(r.frames, fps=sc.fps))
    rms, mx, _ = errors(r, res)
    x, y, w, h = res.setup.roi
    naive = []
    for f in r.frames:
        c = f[y : y + h, x : x + w]
        thr = 0.5 * (np.percentile(c, 99) + np.percentile(c, 20))
        cs, _ = cv2.findContours(
            (c > thr).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
        )
        naive.append(sum(cv2.contourArea(k) for k in cs))
    bad = replace(res, area_px2=np.asarray(naive, float))
    n_rms, n_max, _ = errors(r, bad)
    assert n_max > AREA_MAX or n_rms > AREA_RMS
    assert mx < n_max


def test_polarity_auto_matches_forced_and_is_detected():
    sc = replace(HARSH, kind="oscillation", n_frames=12, polarity="dark", seed=108)
    r = render(sc)
    a = analyze(ArraySource(r.frames), polarity="auto")
    b = analyze(ArraySource(r.frames), polarity="dark")
    assert a.setup.polarity == "dark"
    np.testing.assert_allclose(a.area_px2, b.area_px2)
