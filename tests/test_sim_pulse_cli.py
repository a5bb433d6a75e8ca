"""pulse-scan (issue 15): the contract's JSON and HDF5, errors (exit 2, nothing written),
results independent of workers/chunks, checkpoints."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pytest


def test_json_and_hdf5(invoke_cli, tmp_path):
    out = tmp_path / "scan.h5"
    code, stdout, err = invoke_cli(
        "-q", "pulse-scan", "--amp", "0,0.2", "--omega", "1,4", "--json", "--out", out
    )
    assert code == 0, err
    d = json.loads(stdout)
    assert [(p["amp"], p["omega"]) for p in d["points"]] == [(0, 1), (0, 4), (0.2, 1), (0.2, 4)]
    assert all(p["monotone"] is True for p in d["points"])
    assert d["U0_star"] == pytest.approx(0.2935993, abs=1e-7)
    assert d["points"][0]["U0_c"] == pytest.approx(d["U0_star"], rel=2e-6)
    assert d["points"][2]["U0_c"] == pytest.approx(0.2794521, rel=1e-6)
    with h5py.File(out) as f:
        g = f["pulse"]
        assert g["U0_c"].shape == (2, 2)
        for k in ("amp", "omega", "U0_c", "monotone", "n_breaks", "U0_c_over_U0_star"):
            assert "units" in g[k].attrs
        assert np.allclose(g["U0_c"][...].ravel(), [p["U0_c"] for p in d["points"]])
        assert g.attrs["phase_units"] == "rad" and "valvectl_version" in f.attrs
    assert not (tmp_path / "scan.h5.partial").exists()
    from valvectl.io.pulse_h5 import read_pulse_scan

    r = read_pulse_scan(out)
    assert r.u0_c.shape == (2, 2) and r.monotone.all()


@pytest.mark.parametrize(
    "args,msg",
    [
        (["--amp", "1.0", "--omega", "1"], "--amp = 1"),
        (["--amp", "-0.1", "--omega", "1"], "--amp = -0.1"),
        (["--amp", "0.2", "--omega", "0"], "--omega = 0"),
        (["--amp", "0.2", "--omega", "1", "--tol", "0"], "--tol"),
        (["--amp", "0.2", "--omega", "40", "--dt", "0.02"], "too large for the pulsatile drive"),
        (["--amp", "0.2", "--omega", "4", "--dt", "0.2"], "dt <= 0.125"),
        (["--amp", "0.2", "--omega", "1", "--x-div", "0.2"], "--x-div"),
        (["--amp", "0.2", "--omega", "1", "--t-max", "-3"], "--t-max"),
        (["--amp", "x", "--omega", "1"], "--amp"),
    ],
)
def test_bad_options_exit_2_and_write_nothing(invoke_cli, tmp_path, args, msg):
    out = tmp_path / "scan.h5"
    code, stdout, err = invoke_cli("pulse-scan", *args, "--out", out)
    assert code == 2 and msg in err, err
    assert not out.exists() and not (tmp_path / "scan.h5.partial").exists()
    assert "Traceback" not in err


def test_out_in_a_missing_folder(invoke_cli, tmp_path):
    code, _, err = invoke_cli(
        "pulse-scan", "--amp", "0.2", "--omega", "1", "--out", tmp_path / "no" / "s.h5"
    )
    assert code == 2 and "--out" in err


def test_results_do_not_depend_on_workers_or_chunks():
    from valvectl.app.pulse import PulseScanConfig, pulse_scan

    cfg = dict(amp=(0.1, 0.3), omega=(0.5, 2.0, 3.0))
    a = pulse_scan(PulseScanConfig(**cfg, chunk_points=1), workers=1)
    b = pulse_scan(PulseScanConfig(**cfg, chunk_points=20))
    assert np.array_equal(a.u0_c, b.u0_c) and np.array_equal(a.monotone, b.monotone)


def test_checkpoint_resumes(tmp_path, monkeypatch):
    monkeypatch.setenv("VALVECTL_CHECKPOINT_AFTER", "0")  # every piece saved at once
    from valvectl.app import pulse as ap
    from valvectl.app.report import Collecting

    cfg = ap.PulseScanConfig(amp=(0.1, 0.3), omega=(0.5, 2.0), chunk_points=1)
    out = tmp_path / "s.h5"
    first, ck = ap._scan(
        cfg, workers=None, scheduler=None, out=out, checkpoint=True, reporter=Collecting().reporter
    )
    assert ck.saved == 4 and (tmp_path / "s.h5.partial").is_dir()  # as if killed now
    c = Collecting()
    res = ap.pulse_scan(cfg, out=out, reporter=c.reporter)
    assert any("reused 4 of 4" in m for m in c.infos), c.infos
    assert np.array_equal(res.u0_c, first.u0_c)
    assert out.exists() and not (tmp_path / "s.h5.partial").exists()


def test_non_monotone_is_warned():
    from valvectl.app.pulse import PulseScanConfig, pulse_scan
    from valvectl.app.report import Collecting

    c = Collecting()
    r = pulse_scan(
        PulseScanConfig(amp=(0.35,), omega=(0.925,), phase=math.pi / 2), reporter=c.reporter
    )
    assert not r.monotone[0, 0] and r.points()[0]["monotone"] is False
    assert any("non-monotone" in w for w in c.warnings)


def test_short_t_max_is_warned():
    from valvectl.app.pulse import PulseScanConfig, pulse_scan
    from valvectl.app.report import Collecting

    c = Collecting()
    pulse_scan(PulseScanConfig(amp=(0.2,), omega=(0.02,)), reporter=c.reporter)
    assert any("shorter than one period" in w for w in c.warnings), c.warnings
