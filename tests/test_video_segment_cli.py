"""analyze-video and synth video through the CLI: HDF5 layout, units, errors, overlay,
scale, determinism; and the video plotting functions."""

from __future__ import annotations

import json
from dataclasses import replace

import h5py
import numpy as np
import pytest

from valvectl.io.images import write_avi_mjpg
from valvectl.synth.video import VideoScene, render

SCENE = VideoScene(kind="closure", n_frames=60, fps=500.0, seed=301, tube_radius_px=140.0)


@pytest.fixture(scope="module")
def avi(tmp_path_factory):
    r = render(SCENE)
    p = tmp_path_factory.mktemp("cli") / "clip.avi"
    write_avi_mjpg(p, r.frames, SCENE.fps)
    return r, p


def test_analyze_video_writes_contract_layout(avi, invoke_cli, tmp_path):
    r, p = avi
    out, png = tmp_path / "o.h5", tmp_path / "qa.png"
    code, stdout, err = invoke_cli("analyze-video", p, "--out", out, "--overlay", png, "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    with h5py.File(out) as f:
        g = f["video"]
        for name, unit in (
            ("frame", "1"),
            ("t", "s"),
            ("area", "px^2"),
            ("dS", "px^2"),
            ("dS_over_S", "1"),
            ("status", "1"),
        ):
            assert g[name].attrs["units"] == unit
            assert g[name].shape == (SCENE.n_frames,)
        assert g.attrs["reference_frame"] == 0 and "mm_per_px" not in g.attrs
        assert list(g.attrs["roi"]) == summary["roi"]
        assert np.isclose(g.attrs["fps"], SCENE.fps, rtol=1e-6)
        np.testing.assert_allclose(g["t"][:], np.arange(SCENE.n_frames) / SCENE.fps)
        np.testing.assert_allclose(g["dS_over_S"][:], g["dS"][:] / g.attrs["S_ref"])
        assert g["events/closure_t"].shape[0] >= 1
        for k in ("valvectl_version", "command", "created_utc", "inputs", "config"):
            assert k in f.attrs
        assert json.loads(f.attrs["inputs"])[0]["sha256"]
    assert png.stat().st_size > 1000
    assert summary["closure_time_s"] is not None and summary["n_unreadable"] == 0


def test_scale_options(avi, invoke_cli, tmp_path):
    r, p = avi
    code, stdout, _ = invoke_cli(
        "analyze-video",
        p,
        "--out",
        tmp_path / "a.h5",
        "--json",
        "--mm-per-px",
        "0.1",
        "--frames",
        "0:10",
    )
    assert code == 0
    s = json.loads(stdout)
    assert s["area_units"] == "mm^2" and s["n_frames"] == 10
    assert abs(s["S_ref"] / 0.01 - r.area_px2[0]) / r.area_px2[0] < 0.005
    code, stdout, _ = invoke_cli(
        "analyze-video", p, "--out", tmp_path / "b.h5", "--json", "--tube-scale", "--frames", "0:5"
    )
    assert code == 0
    # tube radius to ~0.3 px of 140 px: scale within 0.3%
    assert abs(json.loads(stdout)["mm_per_px"] / SCENE.mm_per_px - 1) < 0.003
    with h5py.File(tmp_path / "b.h5") as f:
        assert f["video"]["area"].attrs["units"] == "mm^2"
        assert f["video"].attrs["scale_from"].startswith("tube")


@pytest.mark.parametrize(
    "args",
    [
        ("--polarity", "grey"),
        ("--roi", "1,2,3"),
        ("--mm-per-px", "-1"),
        ("--frames", "a:b"),
        ("--mm-per-px", "0.1", "--tube-scale"),
    ],
)
def test_bad_options_exit_2_without_output(avi, invoke_cli, tmp_path, args):
    _, p = avi
    out = tmp_path / "x.h5"
    code, _, err = invoke_cli("analyze-video", p, "--out", out, *args)
    assert code == 2 and "Traceback" not in err and not out.exists()


def test_missing_or_unusable_video_exit_1(invoke_cli, tmp_path):
    code, _, err = invoke_cli("analyze-video", tmp_path / "none.avi", "--out", tmp_path / "o.h5")
    assert code == 1 and "Traceback" not in err
    from valvectl.io.images import write_tiff_stack

    write_tiff_stack(tmp_path / "flat.tif", np.full((3, 40, 40), 90, np.uint8))
    code, _, err = invoke_cli("analyze-video", tmp_path / "flat.tif", "--out", tmp_path / "o.h5")
    assert code == 1 and "no orifice" in err and not (tmp_path / "o.h5").exists()


def test_synth_video_is_deterministic_and_truth_matches(invoke_cli, tmp_path):
    for d in ("a", "b"):
        code, _, err = invoke_cli(
            "synth",
            "video",
            "--out",
            tmp_path / d,
            "--seed",
            "5",
            "--kind",
            "oscillation",
            "--n-frames",
            "6",
        )
        assert code == 0, err
    sums = [(tmp_path / d / "SHA256SUMS").read_text() for d in ("a", "b")]
    assert sums[0] == sums[1] and "oscillation_q04.avi" in sums[0]
    truth = np.loadtxt(tmp_path / "a" / "oscillation_q04.truth.csv", delimiter=",", skiprows=1)
    assert truth.shape == (6, 5) and truth[0, 3] == 0
    # rendered-shape truth vs the analytic polygon: fillPoly's boundary convention only
    assert np.allclose(truth[:, 2], truth[:, 4], rtol=0.005)


def test_plotting_functions_draw_on_axes():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from valvectl.plotting.video import fig1cf, fig2, fig4a

    r = render(replace(SCENE, n_frames=8))
    fig, axs = plt.subplots(1, 3)
    t = np.arange(8) / SCENE.fps
    assert fig1cf(axs[0], [(4.0, t, r.area_px2), (8.0, t, 0.9 * r.area_px2)]) is axs[0]
    cov = np.zeros((20, 20))
    cov[5:15, 5:15] = 1
    assert fig2(axs[1], r.frames[0][:20, :20], cov * 0.8, cov) is axs[1]
    assert fig4a(axs[2], [(4.0, t, r.dS_px2 / r.area_px2[0])]) is axs[2]
    assert len(axs[0].lines) == 2
    plt.close(fig)
