"""The per-frame area uncertainty (valvectl.video.uncertainty, /video/area_sd) against
the actual spread of the area on synthetic scenes with known noise and texture, and the
flag and warning it raises."""

from __future__ import annotations

import numpy as np
import pytest

from valvectl.video.analyze import analyze
from valvectl.video.quality import FLAG_AREA_UNCERTAIN, cf_attrs, flag_uncertain, warnings
from valvectl.video.sources import ArraySource
from valvectl.video.uncertainty import DEFAULT_MAX_AREA_SD

SHELL, ORIFICE = 90.0, 220.0


def coverage(kind: str, size: int = 128, ss: int = 8) -> np.ndarray:
    """Exact-ish pixel coverage (``ss`` x ``ss`` supersampling) of a disc of radius 30 px
    or a slit 3 x 50 px inside it, centred."""
    u = (np.arange(size * ss) + 0.5) / ss - size / 2 + 0.3
    x, y = np.meshgrid(u, u)
    if kind == "disc":
        inside = x**2 + y**2 <= 30.0**2
    else:
        inside = (np.abs(x) <= 1.5) & (np.abs(y) <= 25.0)
    return inside.reshape(size, ss, size, ss).mean(axis=(1, 3))


def frames(cov, n, noise, seed, shell=None, blur=0.9):
    """``n`` frames of the orifice ``cov`` under white noise; the first (the reference)
    shows the open disc (the orifice's level is measured on an open orifice)."""
    import cv2

    rng = np.random.default_rng(seed)
    a = np.full(cov.shape, SHELL) if shell is None else shell

    def img(c):
        i = (a + (ORIFICE - a) * c).astype(np.float32)
        return cv2.GaussianBlur(i, (0, 0), blur).astype(np.float64)

    clean = np.stack([img(coverage("disc"))] + [img(cov)] * (n - 1))
    out = clean + rng.normal(0.0, noise, clean.shape)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("kind,noise", [("disc", 8.0), ("slit", 8.0), ("slit", 3.0)])
def test_predicted_sd_matches_the_spread_of_the_area_under_white_noise(kind, noise):
    # a static orifice under independent white noise: the frame-to-frame spread of the
    # measured area is the noise part of its uncertainty (the shell is flat: no structure)
    cov = coverage(kind)
    res = analyze(ArraySource(frames(cov, 60, noise, seed=7)))
    a, sd = res.area_px2[5:], res.area_sd_px2[5:]
    assert np.all(np.isfinite(sd)) and np.all(sd > 0)
    ratio = np.std(a, ddof=1) / np.median(sd)
    # 55 frames: the sample std is known to ~10 %; the factor allowed is 1.35
    assert 1 / 1.35 < ratio < 1.35, (ratio, np.std(a), np.median(sd))
    # and the error against the exact area is within a few sigma (no large bias left)
    z = (a - cov.sum()) / sd
    assert np.sqrt(np.mean(z**2)) < 3.0, np.sqrt(np.mean(z**2))


def test_sd_scales_with_the_noise_and_with_edge_length_over_area():
    cov_d, cov_s = coverage("disc"), coverage("slit")
    sd = {}
    for kind, cov in (("disc", cov_d), ("slit", cov_s)):
        for noise in (2.0, 8.0):
            r = analyze(ArraySource(frames(cov, 12, noise, seed=3)))
            sd[kind, noise] = float(np.median(r.area_sd_px2[2:]))
    for kind in ("disc", "slit"):
        assert 3.0 < sd[kind, 8.0] / sd[kind, 2.0] < 5.0, sd  # ~ noise (4x)
    # a slit of 150 px^2 has ~1/2 of the disc's (2827 px^2) edge: relative sd ~10x
    rel_d = sd["disc", 8.0] / cov_d.sum()
    rel_s = sd["slit", 8.0] / cov_s.sum()
    assert 5.0 < rel_s / rel_d < 20.0, (rel_s, rel_d)


def texture_field(size, sigma, lc, seed):
    import cv2

    rng = np.random.default_rng(seed)
    t = cv2.GaussianBlur(rng.normal(size=(size, size)).astype(np.float32), (0, 0), lc / np.sqrt(2))
    return (t / t.std() * sigma).astype(np.float64)


@pytest.mark.parametrize("lc", [2.0, 4.0])
def test_texture_hidden_under_the_orifice_is_in_the_predicted_sd(lc):
    # shell texture (8 grey levels, Gaussian correlation of length lc) that the reference
    # frame hides under a slit: the area error it causes is a per-recording constant;
    # over 12 textures the RMS of error / predicted sd is 1 within a factor 2 (measured
    # 0.98 and 0.82; 12 grey levels: 1.8, the tracer test then takes the texture's
    # darkest pixels, a bias the model does not hold)
    cov = coverage("slit")
    z, rel_sd = [], []
    for seed in range(12):
        shell = SHELL + texture_field(cov.shape[0], 8.0, lc, seed)
        fr = frames(cov, 4, 1.0, seed=seed, shell=shell)
        res = analyze(ArraySource(fr))
        err = res.area_px2[1:] - cov.sum()
        z.append(np.mean(err) / np.mean(res.area_sd_px2[1:]))
        rel_sd.append(np.mean(res.area_sd_px2[1:]) / cov.sum())
    z_rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.5 < z_rms < 2.0, (z_rms, z)
    assert np.median(rel_sd) > DEFAULT_MAX_AREA_SD  # flagged: the texture dominates
    # without texture the same slit is well below the threshold
    res0 = analyze(ArraySource(frames(cov, 4, 1.0, seed=1)))
    assert np.median(res0.area_sd_px2 / cov.sum()) < 0.5 * DEFAULT_MAX_AREA_SD


def test_uncertain_frames_are_flagged_and_warned_and_the_threshold_is_the_users():
    cov = coverage("slit")
    fr = frames(cov, 10, 10.0, seed=5)
    res = analyze(ArraySource(fr))
    rel = res.area_sd_px2 / res.area_px2
    assert rel[0] < DEFAULT_MAX_AREA_SD  # the open reference
    assert np.all(rel[1:] > DEFAULT_MAX_AREA_SD)  # 10 grey levels on a 3 px slit
    assert not res.quality[0] & FLAG_AREA_UNCERTAIN
    assert np.all(res.quality[1:] & FLAG_AREA_UNCERTAIN)
    msgs = [m for m in warnings(res.frame, res.quality) if "area_uncertain" in m]
    assert len(msgs) == 1 and "frames 1-9" in msgs[0] and "/video/area_sd" in msgs[0]
    named = warnings(res.frame, res.quality, res.max_area_sd)
    assert any("--max-area-sd (1 %)" in m for m in named)
    loose = analyze(ArraySource(fr), max_area_sd=float(np.max(rel)) * 1.01)
    assert not np.any(loose.quality & FLAG_AREA_UNCERTAIN)
    never = analyze(ArraySource(fr), max_area_sd=float("inf"))
    assert not np.any(never.quality & FLAG_AREA_UNCERTAIN)
    np.testing.assert_array_equal(never.area_px2, res.area_px2)  # the measurement is the same


def test_flag_uncertain_keeps_the_other_bits_and_skips_closed_frames():
    q = np.array([0, 128, 1, 0], np.uint8)
    area = np.array([100.0, 100.0, 0.0, 50.0])
    out = flag_uncertain(q, area, np.array([2.0, 0.5, np.nan, 0.1]), 0.01)
    assert out.dtype == np.uint16
    assert out.tolist() == [256, 128, 1, 0]
    at = cf_attrs()
    assert at["flag_masks"].dtype == np.uint16 and 256 in at["flag_masks"].tolist()
    assert at["flag_meanings"].split()[-1] == "area_uncertain"
    assert len(at["flag_meanings"].split()) == at["flag_masks"].size


def test_cli_default_is_the_cores():
    import inspect

    from valvectl.app.video import AnalyzeOptions
    from valvectl.cli.analyze_cmds import analyze_video

    default = inspect.signature(analyze_video).parameters["max_area_sd"].default.default
    assert default == 100 * DEFAULT_MAX_AREA_SD == AnalyzeOptions().max_area_sd


def test_battery_scores_z_against_the_raster():
    from valvectl.synth.video_battery import render_condition, score

    truth, _ = render_condition("baseline", 1)
    a = truth.area_px2
    rng = np.random.default_rng(0)
    sd = np.full(a.shape, 2.0)
    noisy = a + rng.normal(0, 2.0, a.shape)
    s = score(truth, noisy, truth.dS_px2, -1, np.zeros(a.size, np.uint16), sd)
    assert 0.8 < s["z_rms"] < 1.2 and 0.6 < s["z_rms_slit"] < 1.5
    assert s["flagged_sd"] == 0.0
    s2 = score(truth, a + 6.0, truth.dS_px2, -1, None, sd)
    assert abs(s2["z_rms"] - 3.0) < 1e-9
