"""Labelled-data conventions (io.h5 coordinates, flags, NXdata) and valvectl.io.load:
a group of aligned datasets opens as one table with a row per sample, with xarray
and without it."""

from __future__ import annotations

import numpy as np
import pytest

from valvectl.io.h5 import attach_dims, h5_output, put, put_coord, put_table, set_flags, set_nxdata
from valvectl.io.load import load
from valvectl.provenance import Provenance


def _write(path):
    u0 = np.array([0.28, 0.29, 0.30])
    tw = np.arange(12.0).reshape(3, 4)
    with h5_output(path, Provenance.build({"seed": 3})) as f:
        g = f.create_group("sim")
        put_coord(g, "U0", u0, units="1", long_name="mean flow")
        put_coord(g, "run", np.arange(4), units="1")
        attach_dims(put(g, "t_wait", tw, units="1", long_name="waiting time"), "U0", "run")
        attach_dims(put(g, "t_laminar", u0 * 10, units="1"), "U0")
        st = attach_dims(put(g, "status", np.array([0, 1, 0], np.int8), units="1"), "U0")
        set_flags(st, {0: "ok", 1: "never diverged"})
        set_nxdata(g, "t_wait", ["U0", "run"])
        log = f.create_group("sim/log")
        put_table(log, "notes", {"line": [1, 2], "text": ["a", "b"]})
    return u0, tw


@pytest.mark.parametrize("engine", ["pandas", "xarray"])
def test_load_gives_coordinates_and_one_row_per_sample(tmp_path, engine):
    if engine == "xarray":
        pytest.importorskip("xarray")
        pytest.importorskip("h5netcdf")
    p = tmp_path / "o.h5"
    u0, tw = _write(p)
    out = load(p, engine=engine)
    assert set(out) == {"sim", "sim/log/notes"}
    assert out.attrs["config"] == {"seed": 3}
    notes = out["sim/log/notes"]
    assert list(notes["text"]) == ["a", "b"] and list(notes["line"]) == [1, 2]
    sim = out["sim"]
    if engine == "xarray":
        np.testing.assert_array_equal(sim["U0"].values, u0)
        assert sim["t_wait"].dims == ("U0", "run")
        assert sim["t_wait"].attrs["long_name"] == "waiting time"
        assert list(sim["status"].attrs["flag_meanings"].split()) == ["ok", "never_diverged"]
        df = sim["t_wait"].to_dataframe()
    else:
        df = sim
    assert len(df) == tw.size  # one row per (U0, run) sample
    np.testing.assert_array_equal(df["t_wait"].to_numpy(), tw.ravel())
    assert list(df.index.names) == ["U0", "run"]


def test_attach_dims_refuses_a_wrong_length(tmp_path):
    with h5_output(tmp_path / "x.h5", Provenance.build({})) as f:
        put_coord(f, "t", np.arange(3.0), units="s")
        ds = put(f, "p", np.zeros(4), units="Pa")
        with pytest.raises(ValueError, match="coordinate t"):
            attach_dims(ds, "t")
