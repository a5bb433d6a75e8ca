"""``valvectl fit-wait`` end to end on files in the simulator's format (written here, so
these tests do not depend on ``simulate``), and its errors on foreign/corrupt input."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pytest
from scipy.stats import invweibull

U_STAR = 0.3
D = np.array([0.02, 0.05, 0.1, 0.2, 0.3, 0.5])
T_MAX = 40 * math.pi


def _a(d):
    return 5.6 + 20.0 * d**1.5


def _s(d):
    return 30.0 / (1 + 5 * d)


def write_sim(
    path, *, n_runs=1500, seed=0, t_laminar=True, t_max=T_MAX, extra=None, u0_star_attr=None
):
    """A /sim file as `valvectl simulate` writes it, with Fréchet waiting times of known
    (a, s) per U0 and censoring at t_max (chosen to cut ~10-25% of the runs)."""
    rng = np.random.default_rng(seed)
    U0 = U_STAR * (1 + D)
    tw = np.array([invweibull(c=_a(d), scale=_s(d)).rvs(size=n_runs, random_state=rng) for d in D])
    tw[tw > t_max] = np.inf
    with h5py.File(path, "w") as f:
        g = f.create_group("sim")
        g.create_dataset("U0", data=U0).attrs["units"] = "1"
        g.create_dataset("t_wait", data=tw).attrs["units"] = "tau"
        if t_laminar:
            g.create_dataset("t_laminar", data=0.9 * _s(D)).attrs["units"] = "tau"
        attrs = dict(
            t_max=t_max,
            abar=0.67,
            zeta=0.28,
            sigma=0.1,
            tau_c=1.33,
            noise="ou",
            dt=0.01,
            x_div=1.0,
            seed=seed,
            n_runs=n_runs,
        )
        attrs["lambda"] = 0.311
        if u0_star_attr is not None:
            attrs["U0_star"] = u0_star_attr
        attrs.update(extra or {})
        for k, v in attrs.items():
            g.attrs[k] = v
    return tw


def test_fit_wait_json_and_out(invoke_cli, tmp_path):
    sim = tmp_path / "w.h5"
    # t_max cut so that the slowest rows are partly censored (the smallest d have s=27)
    tw = write_sim(sim, t_max=32.0)
    n_cens = (~np.isfinite(tw)).sum(axis=1)
    assert n_cens[0] > 0.1 * tw.shape[1]  # the test really exercises censoring
    out = tmp_path / "fits.h5"
    code, stdout, stderr = invoke_cli("fit-wait", sim, "--json", "--out", out, "--u0-star", U_STAR)
    assert code == 0, stderr
    res = json.loads(stdout)  # exactly one JSON object on stdout
    per = res["per_u0"]
    assert len(per) == D.size
    for row, d, nc in zip(per, D, n_cens, strict=True):
        assert row["n"] == tw.shape[1] and row["n_censored"] == nc
        assert row["distance"] == pytest.approx(d, rel=1e-9)
        # the truth lies within 4 half-widths of the 95% interval (~8 sd): robust
        half = (row["a_hi"] - row["a_lo"]) / 2
        assert abs(row["a"] - _a(d)) < 4 * half
        assert row["a_lo"] < row["a"] < row["a_hi"] and row["s_lo"] < row["s"] < row["s_hi"]
        assert row["t_laminar"] == pytest.approx(0.9 * _s(d))
    # a* and p: within 2 interval half-widths of the truth (~4 sd)
    assert abs(res["a_star"] - 5.6) < (res["a_star_hi"] - res["a_star_lo"])
    assert abs(res["p"] - 1.5) < (res["p_hi"] - res["p_lo"])
    assert res["U0_star"] == U_STAR and res["t_laminar_source"] == "/sim/t_laminar"
    assert "a [lo, hi]" in stderr and "a* =" in stderr

    with h5py.File(out) as f:
        for k in (
            "U0",
            "distance",
            "a",
            "a_lo",
            "a_hi",
            "s",
            "s_lo",
            "s_hi",
            "mode",
            "t_laminar",
            "mode_shift",
            "n",
            "n_censored",
        ):
            assert "units" in f["fit"][k].attrs, k
        assert f["fit/s"].attrs["units"] == "tau" and f["fit/a"].attrs["units"] == "1"
        np.testing.assert_allclose(f["fit/a"][()], [r["a"] for r in per])
        assert f["fit"].attrs["a_star"] == pytest.approx(res["a_star"])
        inputs = json.loads(f.attrs["inputs"])
        assert inputs[0]["path"] == str(sim) and len(inputs[0]["sha256"]) == 64
        for k in ("valvectl_version", "command", "created_utc", "config"):
            assert k in f.attrs


def test_u0_star_from_attribute_and_missing_t_laminar(invoke_cli, tmp_path):
    sim = tmp_path / "w.h5"
    write_sim(sim, n_runs=300, t_laminar=False, u0_star_attr=U_STAR)
    code, stdout, stderr = invoke_cli("fit-wait", sim, "--json", "--ci", "wald")
    assert code == 0, stderr
    res = json.loads(stdout)
    assert res["U0_star"] == U_STAR and res["U0_star_source"] == "/sim attribute U0_star"
    # not in the file: computed by the simulator's laminar_wait if it offers one
    tl = [row["t_laminar"] for row in res["per_u0"]]
    if "laminar_wait" in res["t_laminar_source"]:
        assert all(t == "inf" or t > 0 for t in tl)
    else:
        assert "missing" in res["t_laminar_source"] and "t_laminar" in stderr
        assert all(t is None for t in tl)


def test_u0_star_unknown_is_a_usage_error(invoke_cli, tmp_path):
    import importlib.util

    sim = tmp_path / "w.h5"
    write_sim(sim, n_runs=100)
    with h5py.File(sim, "a") as f:  # no parameters: the threshold cannot be computed
        for k in ("abar", "zeta", "lambda"):
            del f["sim"].attrs[k]
    code, stdout, stderr = invoke_cli("fit-wait", sim)
    assert code == 2 and "--u0-star" in stderr and stdout == ""
    if importlib.util.find_spec("valvectl.sim.threshold") is None:
        write_sim(sim, n_runs=100)  # with parameters but no threshold function
        code, _, stderr = invoke_cli("fit-wait", sim)
        assert code == 2 and "--u0-star" in stderr


def test_all_censored_row_is_reported_not_fatal(invoke_cli, tmp_path):
    sim = tmp_path / "w.h5"
    write_sim(sim, n_runs=300)
    with h5py.File(sim, "a") as f:
        tw = f["sim/t_wait"][()]
        tw[0] = np.inf
        f["sim/t_wait"][...] = tw
    code, stdout, stderr = invoke_cli("fit-wait", sim, "--json", "--u0-star", U_STAR)
    assert code == 0, stderr
    row = json.loads(stdout)["per_u0"][0]
    assert row["a"] is None and "all runs censored" in row["reason"]
    assert row["n_censored"] == 300


def _write(path, build):
    with h5py.File(path, "w") as f:
        build(f)


@pytest.mark.parametrize(
    "name, build, msg",
    [
        ("no_t_wait", lambda f: f.create_dataset("sim/U0", data=[0.3, 0.31]), "/sim/t_wait"),
        ("foreign", lambda f: f.create_dataset("sensors/p", data=[1.0]), "/sim/U0"),
        (
            "shape",
            lambda f: (
                f.create_dataset("sim/U0", data=[0.3, 0.31]),
                f.create_dataset("sim/t_wait", data=np.ones((3, 5))),
            ),
            "shape",
        ),
        (
            "one_d",
            lambda f: (
                f.create_dataset("sim/U0", data=[0.3]),
                f.create_dataset("sim/t_wait", data=np.ones(5)),
            ),
            "shape",
        ),
        (
            "strings",
            lambda f: (
                f.create_dataset("sim/U0", data=[0.3]),
                f.create_dataset("sim/t_wait", data=[["a", "b"]]),
            ),
            "numeric",
        ),
        (
            "nan",
            lambda f: (
                f.create_dataset("sim/U0", data=[0.3]),
                f.create_dataset("sim/t_wait", data=[[1.0, np.nan]]),
            ),
            "NaN",
        ),
        (
            "no_tmax",
            lambda f: (
                f.create_dataset("sim/U0", data=[0.3]),
                f.create_dataset("sim/t_wait", data=[[1.0, np.inf]]),
            ),
            "t_max",
        ),
    ],
)
def test_foreign_or_corrupt_hdf5_is_a_data_error(invoke_cli, tmp_path, name, build, msg):
    p = tmp_path / f"{name}.h5"
    _write(p, build)
    out = tmp_path / "fits.h5"
    code, stdout, stderr = invoke_cli("fit-wait", p, "--u0-star", "0.3", "--out", out)
    assert code == 1, stderr
    assert "Traceback" not in stderr and msg in stderr and str(p) in stderr
    assert stdout == "" and not out.exists()


@pytest.mark.parametrize(
    "content", [b"U0,t_wait\n0.3,1.0\n", b"\x89HDF\r\n\x1a\n" + b"\0" * 64, b""]
)
def test_not_hdf5_is_a_data_error(invoke_cli, tmp_path, content):
    p = tmp_path / "sim.h5"
    p.write_bytes(content)
    code, _, stderr = invoke_cli("fit-wait", p, "--u0-star", "0.3")
    assert code == 1 and "not a readable HDF5 file" in stderr and "Traceback" not in stderr


def test_missing_file_and_bad_options(invoke_cli, tmp_path):
    code, _, stderr = invoke_cli("fit-wait", tmp_path / "nope.h5", "--u0-star", "0.3")
    assert code == 1 and "file not found" in stderr
    sim = tmp_path / "w.h5"
    write_sim(sim, n_runs=100)
    code, _, stderr = invoke_cli("fit-wait", sim, "--ci", "bootstrap", "--u0-star", "0.3")
    assert code == 2 and "--ci" in stderr
    code, _, stderr = invoke_cli("fit-wait", sim, "--u0-star", "-1")
    assert code == 2 and "--u0-star" in stderr


def test_u0_star_from_the_simulators_threshold(invoke_cli, tmp_path):
    thr = pytest.importorskip("valvectl.sim.threshold")
    from valvectl.sim import Params

    sim = tmp_path / "w.h5"
    write_sim(sim, n_runs=100)
    code, stdout, stderr = invoke_cli("fit-wait", sim, "--json", "--ci", "wald")
    assert code == 0, stderr
    res = json.loads(stdout)
    expect = thr.u0_star(Params(abar=0.67, zeta=0.28, lam=0.311), x_div=1.0)
    assert res["U0_star"] == pytest.approx(expect, rel=1e-12)
    assert "threshold" in res["U0_star_source"]


def test_simulate_then_fit_wait(invoke_cli, tmp_path):
    """The real producer: `simulate` output is accepted as is (skipped without it)."""
    pytest.importorskip("valvectl.cli.sim_cmds")
    sim = tmp_path / "w.h5"
    code, _, stderr = invoke_cli(
        "-q", "simulate", "--u0", "0.30,0.31,0.33,0.36,0.40", "--n-runs", "200", "--out", sim
    )
    assert code == 0, stderr
    code, stdout, stderr = invoke_cli("fit-wait", sim, "--json", "--ci", "wald")
    assert code == 0, stderr
    res = json.loads(stdout)
    assert res["t_laminar_source"] == "/sim/t_laminar"
    assert "threshold" in res["U0_star_source"]
    rows = res["per_u0"]
    assert [r["n"] for r in rows] == [200] * 5
    # farther from threshold -> narrower law (larger a): robust at 200 runs per U0
    assert rows[0]["a"] < rows[-1]["a"]
    assert all(r["t_laminar"] not in (None, "inf") and r["mode"] < r["t_laminar"] + 1 for r in rows)


def test_bad_u0_star_attribute_is_a_data_error(invoke_cli, tmp_path):
    sim = tmp_path / "w.h5"
    write_sim(sim, n_runs=100, u0_star_attr="abc")
    code, stdout, stderr = invoke_cli("fit-wait", sim)
    assert code == 1 and "U0_star" in stderr and "Traceback" not in stderr
    code, _, stderr = invoke_cli("fit-wait", sim, "--u0-star", "0.3")  # the option overrides
    assert code == 0, stderr


def test_damaged_hdf5_internals_become_a_data_error(tmp_path, monkeypatch, invoke_cli):
    """libhdf5 errors from deep inside h5py (what byte flips in metadata produce) are
    reported as unusable data naming the file, exit 1, never an internal error."""
    import valvectl.io.sim_h5 as fc

    p = tmp_path / "sim.h5"
    p.write_bytes(b"placeholder")

    def boom(path):
        raise OSError("Can't read data (wrong B-tree signature)")

    monkeypatch.setattr(fc, "_read_sim_checked", boom)
    code, out, err = invoke_cli("fit-wait", str(p))
    assert code == 1
    assert str(p) in err and "damaged or foreign HDF5" in err
    assert "internal error" not in err and "Traceback" not in err
