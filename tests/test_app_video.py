"""The video application layer (:mod:`valvectl.app.video`) and the video HDF5 products
(:mod:`valvectl.io.video_h5`) without the CLI: results against the rendered truth,
validation naming the option, warnings through the reporter (never printed), writer and
reader round trips, the batch's one config."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from valvectl.app import video as app
from valvectl.app.report import Collecting
from valvectl.errors import ConfigError, DataError
from valvectl.io.images import write_avi_mjpg, write_tiff_stack
from valvectl.io.video_h5 import read_frames, read_video
from valvectl.synth.video import VideoScene, render

SCENE = VideoScene(kind="closure", n_frames=40, fps=500.0, seed=17, tube_radius_px=140.0)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    r = render(SCENE)
    d = tmp_path_factory.mktemp("appvideo")
    avi, tif = d / "clip.avi", d / "clip.tif"
    write_avi_mjpg(avi, r.frames, SCENE.fps)
    write_tiff_stack(tif, r.frames)  # no frame rate in the file
    return r, avi, tif


def test_analyze_video_measures_the_rendered_area(clip):
    r, avi, _ = clip
    res = app.analyze_video(avi)
    a = res.analysis
    assert a.frame.tolist() == list(range(SCENE.n_frames))
    open_ = r.area_px2 > 0.2 * r.area_px2[0]
    # open frames: sub-pixel area to 1% of the rendered truth (MJPG 8-bit; the accuracy
    # suite pins it tighter on cleaner scenes)
    np.testing.assert_allclose(a.area_px2[open_], r.area_px2[open_], rtol=0.01)
    assert res.mm_per_px is None and res.area_units == "px^2"
    s = res.summary()
    assert s["n_frames"] == SCENE.n_frames and s["closure_time_s"] is not None
    # the truth's closure by the same definition (S < 0.1 S_ref for 3 frames): the
    # measured first closed frame is that frame or its neighbour (slit frames: +-1 px)
    low = r.area_px2 < 0.1 * r.area_px2[0]
    first = next(i for i in range(low.size - 2) if low[i : i + 3].all())
    assert abs(s["closure_frame"] - first) <= 1
    assert res.options.config(avi)["video"] == str(avi)


def test_tube_scale_and_option_scale(clip):
    _, avi, _ = clip
    res = app.analyze_video(avi, tube_scale=True, frames="0:5")
    assert res.scale_from.startswith("tube") and abs(res.mm_per_px / SCENE.mm_per_px - 1) < 0.003
    assert res.summary()["area_units"] == "mm^2" and res.analysis.frame.size == 5
    res = app.analyze_video(avi, mm_per_px=0.1, frames="0:3")
    assert res.scale_from == "option" and res.mm_per_px == 0.1


@pytest.mark.parametrize(
    "kw,option",
    [
        ({"polarity": "grey"}, "--polarity"),
        ({"mm_per_px": -1.0}, "--mm-per-px"),
        ({"mm_per_px": float("nan")}, "--mm-per-px"),
        ({"band_px": 0}, "--band-px"),
        ({"fps": 0.0}, "--fps"),
        ({"closed_frac": 1.0}, "--closed-frac"),
        ({"reference": -2}, "--reference"),
        ({"roi": "1,2,3"}, "--roi"),
        ({"frames": "a:b"}, "--frames"),
        ({"frames": "0:9:0"}, "--frames"),
        ({"mm_per_px": 0.1, "tube_scale": True}, "--tube-scale"),
        ({"max_area_sd": 0.0}, "--max-area-sd"),
        ({"max_area_sd": float("nan")}, "--max-area-sd"),
    ],
)
def test_options_are_validated_once_naming_the_option(kw, option):
    with pytest.raises(ConfigError, match=option):
        app.AnalyzeOptions(**kw)


def test_polarity_is_normalised():
    assert app.AnalyzeOptions(polarity=" Bright ").polarity == "bright"


def test_warnings_go_to_the_reporter_not_stderr(clip, capsys):
    _, _, tif = clip
    col = Collecting()
    res = app.analyze_video(tif, frames="0:4", reporter=col.reporter)
    assert not np.isfinite(res.analysis.fps)
    assert any("no frame rate" in w for w in col.warnings)
    np.testing.assert_array_equal(res.analysis.t, np.arange(4.0))  # frames as seconds
    app.analyze_video(tif, frames="0:4")  # SILENT default
    assert capsys.readouterr() == ("", "")


def test_no_orifice_is_a_data_error_naming_the_file(tmp_path):
    p = tmp_path / "flat.tif"
    write_tiff_stack(p, np.full((3, 40, 40), 90, np.uint8))
    with pytest.raises(DataError, match="no orifice") as exc:
        app.analyze_video(p)
    assert exc.value.path == str(p)


def test_write_and_read_video_round_trip(clip, tmp_path):
    _, avi, _ = clip
    out, png = tmp_path / "o.h5", tmp_path / "qa.png"
    res = app.analyze_video_to_file(
        avi, out, overlay=png, mm_per_px=0.05, root_attrs={"step": "test"}
    )
    v = read_video(out)
    np.testing.assert_array_equal(v.frame, res.analysis.frame)
    np.testing.assert_array_equal(v.area, res.analysis.area_px2 * 0.05**2)
    np.testing.assert_array_equal(v.dS_over_S, res.analysis.dS_over_S)
    assert v.area_units == "mm^2" and v.attrs["mm_per_px"] == 0.05
    assert v.attrs["roi"] == list(res.analysis.setup.roi)
    assert v.root["config"] == res.options.config(avi) and v.root["step"] == "test"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with h5py.File(out) as f:
        ds = []
        f["video"].visititems(lambda _n, o: ds.append(o) if isinstance(o, h5py.Dataset) else None)
        assert len(ds) >= 10 and all("units" in d.attrs for d in ds)  # events/ too


def test_outputs_are_refused_before_any_work(clip, tmp_path):
    _, avi, _ = clip
    with pytest.raises(ConfigError, match="--out"):
        app.analyze_video_to_file(avi, avi)
    with pytest.raises(ConfigError, match="--overlay"):
        app.analyze_video_to_file(avi, tmp_path / "o.h5", overlay=tmp_path / "o.h5")
    with pytest.raises(ConfigError, match="folder"):
        app.analyze_video_to_file(avi, tmp_path)
    assert sorted(tmp_path.iterdir()) == []


def test_read_video_refuses_other_files(tmp_path):
    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        f["a"] = 1
    with pytest.raises(DataError, match="analyze-video output"):
        read_video(p)


def test_extract_round_trip_is_exact(clip, tmp_path):
    r, _, tif = clip
    out = tmp_path / "f.h5"
    res = app.extract(tif, out, frames="3:30:4")
    fr = read_frames(out)
    np.testing.assert_array_equal(fr.frames, r.frames[3:30:4])
    np.testing.assert_array_equal(fr.position, np.arange(3, 30, 4))
    assert res.n_frames == 7 and fr.attrs["n_frames_in_file"] == SCENE.n_frames
    assert np.isnan(fr.t).all()  # a TIFF without a rate: t unknown
    with pytest.raises(ConfigError, match="selects no frames"):
        app.extract(tif, tmp_path / "g.h5", frames="50:60")
    assert not (tmp_path / "g.h5").exists()


def test_video_info_counts_and_reports(clip):
    _, avi, _ = clip
    info = app.video_info(avi)
    assert info.record["n_frames"] == SCENE.n_frames and info.record["format"] == "avi"
    assert info.record["fps_nominal"] == pytest.approx(SCENE.fps)
    assert set(info.record) == set(app.INFO_KEYS)


def test_batch_uses_one_config_and_skips_finished_files(clip, tmp_path):
    """The batch's skip check and the written file use the same config, also with
    --tube-scale (the scale measured from the tube is /video's mm_per_px, not an option)."""
    _, avi, _ = clip
    out = tmp_path / "out"
    col = Collecting()
    b = app.analyze_videos(
        [avi], out, workers=1, tube_scale=True, frames="0:6", reporter=col.reporter
    )
    assert b.summary()["n_done"] == 1 and b.files[0]["mm_per_px"] > 0
    with h5py.File(out / "clip.h5") as f:
        assert json.loads(f.attrs["config"]) == app.AnalyzeOptions(
            tube_scale=True, frames="0:6"
        ).config(str(avi))
    b = app.analyze_videos([avi], out, workers=1, tube_scale=True, frames="0:6")
    assert b.count("skipped") == 1
    assert any("1 file(s)" in m for m in col.infos)


def test_batch_option_errors_before_any_output(clip, tmp_path):
    _, avi, _ = clip
    for kw, option in (({"workers": 0}, "--workers"), ({"polarity": "x"}, "--polarity")):
        with pytest.raises(ConfigError, match=option):
            app.analyze_videos([avi], tmp_path / "o", **kw)
    with pytest.raises(ConfigError, match="not found"):
        app.analyze_videos([tmp_path / "none.avi"], tmp_path / "o")
    assert not (tmp_path / "o").exists()


def test_synth_waits_reproduces_the_sample_data(tmp_path, monkeypatch):
    """The committed sample_data/waits is this function's output for seed 2, byte for
    byte (its SHA256SUMS; truth.json records the default cones as configs/...), run from a
    folder outside the repository: the default cone files are packaged (issue 16 item 18;
    before, the relative default configs/cone_alpha10.toml was not found there)."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    sums = root / "sample_data" / "waits" / "SHA256SUMS"
    if not sums.is_file():
        pytest.skip("sample_data/waits is absent")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    col = Collecting()
    res = app.synth_waits(tmp_path / "w", seed=2, reporter=col.reporter)
    tmp_path = tmp_path / "w"
    assert (tmp_path / "SHA256SUMS").read_text() == sums.read_text()
    assert res.n_items == len(list(tmp_path.glob("*.avi"))) and not col.warnings


def test_synth_options_name_the_option(tmp_path):
    for kw, option in (
        ({"kind": "x"}, "--kind"),
        ({"fmt": "gif"}, "--format"),
        ({"n_frames": 1}, "--n-frames"),
        ({"seed": -1}, "--seed"),
    ):
        with pytest.raises(ConfigError, match=option):
            app.synth_videos(tmp_path / "v", **kw)
    with pytest.raises(ConfigError, match="--seed"):
        app.synth_waits(tmp_path / "w", seed=-1)
    assert not (tmp_path / "v").exists() and not (tmp_path / "w").exists()


def test_decoding_benchmark_writes_cine_clips_from_the_package(tmp_path):
    """bench/video_decode needs no tests/ folder: its .cine clips come from
    valvectl.io.cine_writer, and they decode to the frames written."""
    from valvectl.bench.video_decode import _frames, make_clips
    from valvectl.video.sources import open_source

    clips = dict(make_clips(tmp_path, 4, 32))
    assert {"cine 8-bit", "cine packed 12-bit"} <= set(clips)
    with open_source(clips["cine 8-bit"]) as src:
        got = np.stack([f for _, f in src.iter_frames()])
    np.testing.assert_array_equal(got, _frames(4, 32, np.uint8))


def test_area_sd_is_written_labelled_in_the_area_units_and_old_files_read(clip, tmp_path):
    from valvectl.video.quality import FLAG_AREA_UNCERTAIN

    _, avi, _ = clip
    out = tmp_path / "sd.h5"
    res = app.analyze_video_to_file(avi, out, mm_per_px=0.05, max_area_sd=0.5)
    a = res.analysis
    v = read_video(out)
    np.testing.assert_allclose(v.area_sd, a.area_sd_px2 * 0.05**2)
    ok = a.status == 0
    assert np.all(np.isfinite(v.area_sd[ok])) and np.all(v.area_sd[ok] > 0)
    assert np.all(np.isnan(v.area_sd[a.status == 1]))  # closed: no edge, no estimate
    assert v.quality.dtype == np.uint16
    np.testing.assert_array_equal(v.quality, a.quality)
    rel = a.area_sd_px2 / a.area_px2
    np.testing.assert_array_equal((v.quality & FLAG_AREA_UNCERTAIN) != 0, ok & (rel > 0.005))
    assert res.options.config(avi)["max_area_sd"] == 0.5
    with h5py.File(out) as f:
        sd, q = f["video/area_sd"], f["video/quality"]
        assert sd.attrs["units"] == f["video/area"].attrs["units"] == "mm^2"
        assert "method" in sd.attrs and sd.attrs["long_name"]
        assert sd.attrs["max_area_sd"] == 0.005
        assert sd.attrs["sigma_shell_grey"] == a.setup.noise.sigma_shell > 0
        assert q.dtype == np.uint16 and 256 in q.attrs["flag_masks"].tolist()
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    with xr.open_dataset(out, group="video", engine="h5netcdf") as ds:
        assert ds["area_sd"].dims == ("frame",) == ds["area"].dims
        assert "t" in ds["area_sd"].coords
    # a file written before the uncertainty: no area_sd, quality uint8; one before the
    # flags: no quality either
    with h5py.File(out, "r+") as f:
        del f["video/area_sd"]
        q8 = f["video/quality"][()].astype(np.uint8)
        del f["video/quality"]
        f["video/quality"] = q8
    old = read_video(out)
    assert np.all(np.isnan(old.area_sd)) and old.area_sd.size == old.frame.size
    assert old.quality.dtype == np.uint16
    with h5py.File(out, "r+") as f:
        del f["video/quality"]
    older = read_video(out)
    assert older.quality.size == older.frame.size and not older.quality.any()
