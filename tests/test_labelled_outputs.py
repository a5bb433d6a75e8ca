"""Every output product opens as labelled data (issue 12, CONTRACT "Labelled data"):
``xarray.open_dataset(path, group=G, engine="h5netcdf")`` has the natural coordinates,
no phony dimensions (h5netcdf warns about those: warnings are errors here), and
``.to_dataframe()`` one row per sample, with the values the application layer computed.
Each product is written through the application functions (what the CLI calls)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

xr = pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "sample_data" / "logs"
VIDEO = ROOT / "sample_data" / "video"


def _open(path, group=None):
    with xr.open_dataset(path, group=group, engine="h5netcdf") as ds:
        return ds.load()


def _every_dataset_has(path, attr):
    missing = []

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and attr not in obj.attrs:
            missing.append(name)

    with h5py.File(path) as f:
        f.visititems(visit)
    return missing


@pytest.fixture(scope="module")
def sensors_h5(tmp_path_factory):
    from valvectl.app.sensors import ingest
    from valvectl.io.sensors_h5 import write_sensors

    out = tmp_path_factory.mktemp("lab") / "sensors.h5"
    r = ingest([LOGS / "rigid.log"], rig=LOGS / "rig.toml")
    write_sensors(out, r.result, r.provenance())
    return out, r.result


def test_sensors_has_t_and_one_row_per_sample(sensors_h5):
    out, res = sensors_h5
    ds = _open(out, "sensors")
    assert list(ds.dims) == ["t"] and ds.sizes["t"] == res.t.size
    np.testing.assert_array_equal(ds["t"].values, res.t)
    for name in ("p", "Q", "clipped", "segment", "source_line"):
        assert ds[name].dims == ("t",)
    np.testing.assert_array_equal(ds["p"].values, res.p)
    assert ds["Q"].attrs["units"] == "mL/s" and ds["p"].attrs["long_name"] == "pressure"
    df = ds.to_dataframe()
    assert len(df) == res.t.size  # was 22,724 rows for 988 samples
    np.testing.assert_array_equal(df["Q"].to_numpy(), res.Q)
    with h5py.File(out) as f:
        assert "rejected" not in f["sensors"] and "segments" not in f["sensors"]
        assert len(f["sensors/log/rejected"]) == res.n_rejected
        assert len(f["sensors/log/segments"]) == len(res.segments)
        assert f["sensors"].attrs["NX_class"] == "NXdata"
        assert f["sensors"].attrs["signal"] == "p"
    assert _every_dataset_has(out, "units") == []


def test_pq_has_t_branch_flags_and_tables_in_a_subgroup(sensors_h5, tmp_path):
    from valvectl.app.sensors import fit_c
    from valvectl.io.sensors_h5 import read_pq, write_pq

    sensors, _ = sensors_h5
    r = fit_c(sensors, cone=ROOT / "configs" / "cone_rigid.toml")
    out = tmp_path / "fit.h5"
    write_pq(out, r.fit, r.provenance(), p_s_form=r.seide_form, results=r.results)
    ds = _open(out, "pq")
    assert list(ds.dims) == ["t"] and len(ds.to_dataframe()) == r.fit.t.size
    np.testing.assert_array_equal(ds["Q"].values, r.fit.Q)
    br = ds["branch"]
    values = list(br.attrs["flag_values"])
    meanings = br.attrs["flag_meanings"].split()
    assert values[0] == -1 and meanings[0] == "rest_or_clipped"
    assert meanings[1:] == [n.replace(" ", "_") for n in r.fit.branches.names]
    assert set(np.unique(br.values)) <= set(values)
    with h5py.File(out) as f:
        assert "fits" not in f["pq"] and "jumps" not in f["pq"]
        assert len(f["pq/tables/fits"]) == len(r.fit.fits)
        assert len(f["pq/tables/jumps"]) == len(r.fit.branches.jumps)
    back = read_pq(out)
    assert list(back.fits["branch"]) == list(r.fit.fits)
    assert _every_dataset_has(out, "units") == []


def test_pq_reader_reads_the_old_layout_too(sensors_h5, tmp_path):
    # a fit-c output written before issue 12 (tables in /pq): still read
    from valvectl.app.sensors import fit_c
    from valvectl.io.sensors_h5 import read_pq, write_pq

    sensors, _ = sensors_h5
    r = fit_c(sensors, cone=ROOT / "configs" / "cone_rigid.toml")
    out = tmp_path / "old.h5"
    write_pq(out, r.fit, r.provenance(), p_s_form=r.seide_form, results=r.results)
    new = read_pq(out)
    with h5py.File(out, "r+") as f:
        f.move("pq/tables/fits", "pq/fits")
        f.move("pq/tables/jumps", "pq/jumps")
        del f["pq/tables"]
    old = read_pq(out)
    for k in new.fits:
        np.testing.assert_array_equal(old.fits[k], new.fits[k])
    assert {k: list(v) for k, v in old.jumps.items()} == {k: list(v) for k, v in new.jumps.items()}


def test_video_frame_dimension_t_coordinate_status_flags_events(tmp_path):
    from valvectl.app.video import analyze_video_to_file
    from valvectl.io.video_h5 import read_video

    out = tmp_path / "v.h5"
    r = analyze_video_to_file(VIDEO / "closure_bright.avi", out, mm_per_px=0.05)
    a = r.analysis
    ds = _open(out, "video")
    assert list(ds.dims) == ["frame"] and ds.sizes["frame"] == a.frame.size
    assert set(ds.coords) == {"frame", "t"}  # t: a coordinate on frame
    np.testing.assert_array_equal(ds["t"].values, a.t)
    np.testing.assert_array_equal(ds["frame"].values, a.frame)
    np.testing.assert_array_equal(ds["area"].values, a.area_px2 * 0.05**2)
    st = ds["status"]
    assert list(st.attrs["flag_values"]) == [0, 1, 2]
    assert st.attrs["flag_meanings"].split() == ["ok", "closed_(area_0)", "unreadable_(NaN)"]
    df = ds.to_dataframe()
    assert len(df) == a.frame.size  # was 0 rows (closure_frame)
    ev = _open(out, "video/events")
    assert list(ev.dims) == ["event"] and ev.sizes["event"] == len(a.closure.events_t) >= 1
    np.testing.assert_array_equal(ev["closure_frame"].values, a.closure.events_frame)
    back = read_video(out)
    np.testing.assert_array_equal(back.closure_t, a.closure.events_t)
    with h5py.File(out, "r+") as f:  # the old layout (events in /video) reads too
        f.move("video/events/closure_t", "video/closure_t")
        f.move("video/events/closure_frame", "video/closure_frame")
        del f["video/events"]
    old = read_video(out)
    np.testing.assert_array_equal(old.closure_frame, a.closure.events_frame)
    assert _every_dataset_has(out, "units") == []


def test_extract_frames_on_frame_y_x(tmp_path):
    from valvectl.app.video import extract
    from valvectl.io.video_h5 import read_frames
    from valvectl.video.sources import open_source

    out = tmp_path / "x.h5"
    extract(VIDEO / "closure_dark.tif", out, frames="2:12:3")
    ds = _open(out)
    assert ds["frames"].dims == ("frame", "y", "x")
    np.testing.assert_array_equal(ds["frame"].values, [2, 5, 8, 11])
    with open_source(VIDEO / "closure_dark.tif") as src:
        raw = np.stack([src.read(i) for i in (2, 5, 8, 11)])
        h, w = src.height, src.width
    np.testing.assert_array_equal(ds["frames"].values, raw)
    assert ds["t"].dims == ("frame",) and "t" in ds["frames"].coords
    assert len(ds.to_dataframe()) == 4 * h * w  # one row per pixel sample
    assert len(ds[["t", "frame_number"]].to_dataframe()) == 4
    np.testing.assert_array_equal(read_frames(out).position, [2, 5, 8, 11])


def test_sim_has_u0_run_and_paths(tmp_path):
    from valvectl.app.sim import simulate

    out = tmp_path / "s.h5"
    r = simulate(
        u0=np.array([0.29, 0.31]), n_runs=16, t_max=30.0, out=out, checkpoint=False, save_paths=3
    )
    ds = _open(out, "sim")
    assert dict(ds.sizes) == {"U0": 2, "run": 16}
    np.testing.assert_array_equal(ds["U0"].values, [0.29, 0.31])
    np.testing.assert_array_equal(ds["run"].values, np.arange(16))
    assert ds["t_wait"].dims == ("U0", "run") and ds["t_laminar"].dims == ("U0",)
    df = ds.to_dataframe()
    assert len(df) == 2 * 16
    np.testing.assert_array_equal(df["t_wait"].to_numpy(), r.t_wait.ravel())
    p = _open(out, "sim/paths")
    assert p["x"].dims == ("U0", "run", "tau") and p.sizes["run"] == 3
    np.testing.assert_allclose(p["tau"].values, np.arange(p.sizes["tau"]) * 0.05)
    assert len(p.to_dataframe()) == 2 * 3 * p.sizes["tau"]


def test_fit_has_u0(tmp_path):
    from valvectl.app.fits import fit_wait
    from valvectl.app.sim import simulate

    sim = tmp_path / "s.h5"
    simulate(u0=np.array([0.3, 0.31, 0.32]), n_runs=30, t_max=40.0, out=sim, checkpoint=False)
    out = tmp_path / "f.h5"
    r = fit_wait(sim, u0_star=0.29, min_observed=5, out=out)
    ds = _open(out, "fit")
    assert list(ds.dims) == ["U0"] and len(ds.to_dataframe()) == 3
    np.testing.assert_array_equal(ds["a"].values, r.fit.column("a"))
    assert all(ds[k].dims == ("U0",) for k in ds.data_vars)
    assert ds["a"].attrs["long_name"] == "Frechet shape a"


def test_spike_has_u0_delta_grid_and_the_map_in_a_subgroup(tmp_path):
    from valvectl.app.sim import SpikeMap, spike_scan
    from valvectl.io.sim_h5 import read_spike

    out = tmp_path / "sp.h5"
    m = SpikeMap(
        np.array([0.8, 0.9, 1.0]),
        np.array([0.0, 0.5]),
        np.array([[np.inf, 10.0, 9.0], [20.0, 8.0, 7.0]]),
    )
    r = spike_scan(
        u0=np.array([0.26, 0.28]),
        grid=np.array([0.0, 1.0, 2.0]),
        t_max=30.0,
        tol=1e-2,
        out=out,
        checkpoint=False,
        spike_map=m,
    )
    ds = _open(out, "spike")
    assert dict(ds.sizes) == {"U0": 2, "delta_grid": 3}
    assert ds["t_wait"].dims == ("delta_grid", "U0") and ds["delta_c"].dims == ("U0",)
    np.testing.assert_array_equal(ds["delta_c"].values, r.delta_c)
    assert len(ds.to_dataframe()) == 2 * 3
    mp = _open(out, "spike/map")
    assert mp["map_t_wait"].dims == ("map_delta_over_u0_star", "map_u0_over_star")
    assert len(mp.to_dataframe()) == 6
    back = read_spike(out)
    np.testing.assert_array_equal(back.map_t_wait, m.t_wait)
    assert "NX_class" not in back.attrs


def test_load_gives_every_group(sensors_h5):
    from valvectl.io.load import load

    out, res = sensors_h5
    o = load(out)
    assert set(o) == {"sensors", "sensors/log/rejected", "sensors/log/segments"}
    assert len(o["sensors"].to_dataframe()) == res.t.size
    assert len(o["sensors/log/rejected"]) == res.n_rejected
    p = load(out, engine="pandas")["sensors"]
    assert len(p) == res.t.size and p.index.name == "t"


def test_pulse_has_amp_and_omega(tmp_path):
    from valvectl.app.pulse import PulseScanConfig, pulse_scan
    from valvectl.io.pulse_h5 import read_pulse_scan

    out = tmp_path / "p.h5"
    cfg = PulseScanConfig(amp=(0.0, 0.2), omega=(0.5, 1.0, 2.0), tol=1e-3, n_scan=8)
    r = pulse_scan(cfg, out=out, checkpoint=False)
    ds = _open(out, "pulse")
    assert set(ds.dims) == {"amp", "omega"}
    np.testing.assert_array_equal(ds["amp"].values, [0.0, 0.2])
    np.testing.assert_array_equal(ds["omega"].values, [0.5, 1.0, 2.0])
    assert ds["U0_c"].dims == ("amp", "omega") and len(ds.to_dataframe()) == 6
    np.testing.assert_array_equal(ds["U0_c"].values, r.u0_c)
    back = read_pulse_scan(out)  # the reader ignores the NXdata attributes
    assert "NX_class" not in back.attrs and back.u0_c.shape == (2, 3)
