"""The simulator's commands: outputs per the contract, --json, errors (exit 2, no file)."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

CONE = """
[geometry]
r_o_mm = 6.65
r_b_mm = 12.7
alpha_deg = 10.0
length_mm = 27.0
thickness_mm = 0.3
mode_n = 3
[material]
E_Pa = 267000.0
nu = 0.5
"""


def test_simulate_writes_the_contract_datasets(invoke_cli, tmp_path):
    out = tmp_path / "sim.h5"
    code, stdout, stderr = invoke_cli(
        "--quiet", "simulate", "--u0", "0.29:0.31:3", "--n-runs", "300", "--seed", "2", "--out", out
    )
    assert code == 0, stderr
    assert stdout == ""
    with h5py.File(out) as f:
        g = f["sim"]
        assert g["U0"].attrs["units"] == "1" and g["t_wait"].attrs["units"] == "1"
        assert g["t_wait"].shape == (3, 300)
        assert g["t_laminar"].shape == (3,)
        tw = g["t_wait"][...]
        assert not np.isnan(tw).any() and np.isfinite(tw).mean() > 0.9
        for k in (
            "abar",
            "zeta",
            "lambda",
            "noise",
            "sigma",
            "tau_c",
            "spike_amp",
            "spike_t",
            "spike_width",
            "t_max",
            "dt",
            "x_div",
            "seed",
            "method",
            "n_runs",
        ):
            assert k in g.attrs, k
        assert g.attrs["t_max"] == pytest.approx(40 * np.pi)
        assert "config" in f.attrs and "command" in f.attrs
    # same seed, same result
    out2 = tmp_path / "sim2.h5"
    assert (
        invoke_cli(
            "--quiet",
            "simulate",
            "--u0",
            "0.29:0.31:3",
            "--n-runs",
            "300",
            "--seed",
            "2",
            "--workers",
            "1",
            "--out",
            out2,
        )[0]
        == 0
    )
    with h5py.File(out) as a, h5py.File(out2) as b:
        assert np.array_equal(a["sim/t_wait"][...], b["sim/t_wait"][...])


def test_simulate_with_dimensional_velocities(invoke_cli, tmp_path):
    cone = tmp_path / "cone.toml"
    cone.write_text(CONE)
    out = tmp_path / "s.h5"
    code, _, stderr = invoke_cli(
        "--quiet", "simulate", "--cone", cone, "--u0-mm-s", "20,22", "--n-runs", "10", "--out", out
    )
    assert code == 0, stderr
    with h5py.File(out) as f:
        omega_l = 2.66376 * 27.0  # mm/s
        np.testing.assert_allclose(f["sim/U0"][...], np.array([20, 22]) / omega_l, rtol=1e-4)
        assert f["sim"].attrs["abar"] == pytest.approx(np.radians(10) * 27 / 6.65)
        assert f["sim/u0_mm_s"].attrs["units"] == "mm/s"


@pytest.mark.parametrize(
    "args,msg",
    [
        (("--u0", "0.3", "--dt", "0.5"), "too large"),
        (("--u0", "0.3", "--noise", "pink"), "noise"),
        (("--u0", "0.3", "--u0-mm-s", "3"), "exactly one"),
        (
            (
                "--u0-mm-s",
                "3",
            ),
            "--cone",
        ),
        (("--u0", "a,b"), "--u0"),
        (("--u0", "0.3", "--t-max", "-1"), "--t-max"),
        (("--u0", "0.3", "--method", "rk45"), "method"),
        (("--u0", "0.3", "--lambda", "0"), "lambda"),
        (("--u0", "0.3", "--out", "/nonexistent-dir/x.h5"), "--out"),
        (("--u0", "0.3", "--dt", "0"), "dt must be a positive"),
        (("--u0", "0.3", "--dt", "1e-9"), "too many"),
    ],
)
def test_simulate_errors_exit_2_without_output(invoke_cli, tmp_path, args, msg):
    out = tmp_path / "bad.h5"
    if "--out" not in args:
        args = (*args, "--out", out)
    code, stdout, stderr = invoke_cli("simulate", *args)
    assert code == 2
    assert msg in stderr and "Traceback" not in stderr
    assert not out.exists()


def test_threshold_json(invoke_cli):
    code, stdout, stderr = invoke_cli("threshold", "--json")
    assert code == 0, stderr
    res = json.loads(stdout)
    assert set(res) == {"U0_star", "U0_saddle_node"}
    assert res["U0_star"] == pytest.approx(0.2935993, abs=1e-6)
    assert res["U0_saddle_node"] == pytest.approx(0.3082791, abs=1e-6)


def test_params_json(invoke_cli, tmp_path):
    cone = tmp_path / "cone.toml"
    cone.write_text(CONE)
    code, stdout, stderr = invoke_cli("params", cone, "--json")
    assert code == 0, stderr
    res = json.loads(stdout)
    assert res["omega_per_s"] == pytest.approx(2.66, abs=0.01)
    assert res["abar"] == pytest.approx(0.7086, abs=1e-3)
    code, stdout, _ = invoke_cli("params", cone, "--json", "--seide-area", "annulus")
    assert json.loads(stdout)["p_s_Pa"] == pytest.approx(265.4, abs=0.5)


def test_calibrate_and_spike_scan_json(invoke_cli):
    code, stdout, stderr = invoke_cli("calibrate", "--lambda", "0.311", "--json")
    assert code == 0, stderr
    assert json.loads(stdout)["zeta"] == pytest.approx(0.2505, abs=1e-3)
    code, stdout, stderr = invoke_cli("calibrate", "--json")  # the SI's R = 0.18
    # an impossible calibration: exit 1 with the reason, no JSON
    assert code == 1 and stdout == "" and "no zeta" in stderr
    code, stdout, stderr = invoke_cli("spike-scan", "--u0", "0.2,0.3", "--json")
    assert code == 0, stderr
    dc = json.loads(stdout)["delta_c"]
    assert dc[0] == pytest.approx(0.814, abs=2e-3) and dc[1] == 0.0
