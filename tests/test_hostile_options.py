"""Hostile option values and data files (issue 16, items 9, 10, 11, 14): each was an
internal error or, worse, a silent wrong number with exit 0."""

from __future__ import annotations

import contextlib
import io
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CONE = ROOT / "configs" / "cone_alpha10.toml"
LOGS = ROOT / "sample_data" / "logs"


# ------------------------------------------------------------- item 10: spike-scan
@pytest.mark.parametrize(
    "args, option",
    [
        (["--x-div", "nan"], "--x-div"),
        (["--x-div", "-1"], "--x-div"),
        (["--x-div", "0"], "--x-div"),
        (["--x-div", "0.2"], "--x-div"),
        (["--spike-width", "nan"], "--spike-width"),
        (["--spike-width", "inf"], "--spike-width"),
        (["--spike-t", "nan"], "--spike-t"),
        (["--spike-t", "inf"], "--spike-t"),
        (["--spike-t", "-1"], "--spike-t"),
        (["--spike-t", "200", "--t-max", "100"], "--spike-t"),
    ],
)
def test_spike_scan_refuses_nan_and_meaningless_values(invoke_cli, args, option):
    code, out, err = invoke_cli("spike-scan", "--u0", "0.2", *args, "--json")
    assert code == 2, (out, err)
    assert option in err and "internal error" not in err and out == ""


def test_spike_scan_default_still_gives_a_positive_delta_c(invoke_cli):
    import json

    code, out, err = invoke_cli("-q", "spike-scan", "--u0", "0.2", "--json")
    assert code == 0, err
    dc = json.loads(out)["delta_c"][0]
    assert 0 < dc < 5  # below U0* a spike is needed (0 was the NaN answer)


# ---------------------------------------------------------- item 11: very large abar
def _solve_ivp_wait(u0: float, abar: float, zeta=0.28, lam=0.311, x_div=1.0) -> float:
    from scipy.integrate import solve_ivp

    def f(_t, z):
        x, y = z
        return [y, (u0 - 2 * zeta) * y + x * x / lam - (1 - u0 * u0) * x + u0 * u0 * abar]

    def hit(_t, z):
        return z[0] - x_div

    hit.terminal = True
    s = solve_ivp(f, (0, 100), [0.0, 0.0], events=hit, rtol=1e-12, atol=1e-14, method="DOP853")
    return float(s.t_events[0][0])


@pytest.mark.parametrize("abar", [1e8, 1e10, 1e300])
def test_simulate_very_large_abar_default_dt_is_refused_naming_the_forcing(
    invoke_cli, tmp_path, abar
):
    code, _, err = invoke_cli(
        "simulate", "--u0", "0.3", "--n-runs", "10", "--abar", str(abar), "--out", tmp_path / "o.h5"
    )
    assert code == 2, err
    assert "forcing" in err and "--dt" in err
    assert not (tmp_path / "o.h5").exists()


@pytest.mark.parametrize("abar", [1e3, 1e8])
def test_simulate_large_abar_at_the_accepted_dt_matches_solve_ivp(invoke_cli, tmp_path, abar):
    """t_wait was 72x too long at abar = 1e8 with the default dt; at the largest dt the
    step check now accepts, the noise-free wait is within 1e-3 of solve_ivp (measured
    2e-4 at dt = 1/rate; the limit is 1.2/rate)."""
    from valvectl.sim.model import Params
    from valvectl.sim.stepcheck import max_dt

    u0 = 0.3
    dt = max_dt("rk4", Params(abar=abar, zeta=0.28, lam=0.311), u0 * 1.3, 1.0) * 0.999
    out = tmp_path / "o.h5"
    code, _, err = invoke_cli(
        "simulate",
        "--u0",
        str(u0),
        "--n-runs",
        "1",
        "--abar",
        str(abar),
        "--dt",
        repr(dt),
        "--t-max",
        "10",
        "--out",
        out,
    )
    assert code == 0, err
    with h5py.File(out) as f:
        t_lam = float(f["sim/t_laminar"][0])
    ref = _solve_ivp_wait(u0, abar)
    assert t_lam == pytest.approx(ref, rel=1e-3)


def test_spike_scan_very_large_abar_is_refused(invoke_cli):
    code, _, err = invoke_cli("spike-scan", "--u0", "0.2", "--abar", "1e8")
    assert code == 2 and "forcing" in err


# ------------------------------------------------------- sensors files (items 9, 14)
@pytest.fixture(scope="module")
def sensors(tmp_path_factory):
    from valvectl.cli._common import STATE
    from valvectl.cli.app import main

    if not (LOGS / "soft_ramp.log").is_file():
        pytest.skip("sample_data/logs is absent")
    d = tmp_path_factory.mktemp("sensors")
    out = d / "soft.h5"
    with contextlib.redirect_stderr(io.StringIO()), pytest.raises(SystemExit) as exc:
        main(
            [
                "-q",
                "ingest",
                str(LOGS / "soft_ramp.log"),
                "--rig",
                str(LOGS / "rig.toml"),
                "--out",
                str(out),
            ]
        )
    STATE.quiet = False
    assert exc.value.code in (0, None)
    return out


def _variant(src: Path, tmp_path: Path, edit) -> Path:
    dst = tmp_path / "edited.h5"
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        edit(f)
    return dst


def _set_t(values):
    def edit(f):
        f["sensors/t"][...] = values(f["sensors/t"][()])

    return edit


def _nan_at_5(t):
    t = t.copy()
    t[5] = np.nan
    return t


def _inf_q(f):
    q = f["sensors/Q"][()]
    q[100:110] = np.inf  # inside the noise window
    f["sensors/Q"][...] = q


def _huge(name):
    def edit(f):
        del f[f"sensors/{name}"]
        f["sensors"].create_dataset(name, shape=(10**11,), dtype="f8", chunks=(2**20,))

    return edit


@pytest.mark.parametrize(
    "edit, needle",
    [
        (_set_t(np.zeros_like), "not strictly increasing"),  # constant t
        (_set_t(_nan_at_5), "non-finite"),  # NaN t
        (_set_t(lambda t: t[::-1].copy()), "not strictly increasing"),  # reversed: tau_c < 0
        (lambda f: f["sensors"].attrs.__setitem__("zero_p_se_Pa", np.nan), "zero_p_se_Pa"),
        (_huge("Q"), "/sensors/Q declares"),  # 10^11 elements, 64 kB
    ],
    ids=["constant-t", "nan-t", "reversed-t", "nan-zero-se", "huge-Q"],
)
@pytest.mark.parametrize("command", ["fit-c", "noise"])
def test_sensors_analyses_refuse_unusable_records(
    invoke_cli, sensors, tmp_path, edit, needle, command
):
    bad = _variant(sensors, tmp_path, edit)
    extra = ["--cone", CONE] if command == "fit-c" else ["--window", "1:30"]
    code, out, err = invoke_cli(command, bad, *extra, "--json")
    assert code == 1, (out, err)
    assert needle in err and str(bad) in err and "internal error" not in err
    assert out == ""


def test_noise_refuses_infinite_flow_in_the_window(invoke_cli, sensors, tmp_path):
    bad = _variant(sensors, tmp_path, _inf_q)
    code, out, err = invoke_cli("noise", bad, "--window", "1:30", "--json")
    assert code == 1 and "/sensors/Q" in err and "non-finite" in err, (out, err)


@pytest.mark.parametrize(
    "args, option",
    [
        (["--area-mm2", "inf"], "--area-mm2"),
        (["--area-mm2", "nan"], "--area-mm2"),
        (["--window-s", "inf"], "--window-s"),
        (["--jump-log", "inf"], "--jump-log"),
    ],
)
def test_fit_c_refuses_infinite_options(invoke_cli, sensors, args, option):
    code, out, err = invoke_cli("fit-c", sensors, "--cone", CONE, *args, "--json")
    assert code == 2 and option in err and "internal error" not in err, (out, err)


def test_fit_wait_refuses_a_huge_declared_dataset_before_reading(invoke_cli, tmp_path):
    p = tmp_path / "sim.h5"
    with h5py.File(p, "w") as f:
        f["sim/U0"] = np.array([0.3])
        f["sim"].create_dataset("t_wait", shape=(1, 10**11), dtype="f8", chunks=(1, 2**20))
    assert p.stat().st_size < 1e6
    code, _, err = invoke_cli("fit-wait", p, "--u0-star", "0.29", "--out", tmp_path / "f.h5")
    assert code == 1 and "/sim/t_wait declares" in err and "GB" in err, err


def test_read_size_check_names_the_dataset_and_the_limit(tmp_path):
    from valvectl.errors import DataError
    from valvectl.io.h5 import check_read_sizes

    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        f["a"] = np.zeros(1000)
    with h5py.File(p) as f:
        check_read_sizes(f, ["a", "missing"], limit_bytes=8000)  # exactly fits
        with pytest.raises(DataError, match=r"/a declares \(1000,\)"):
            check_read_sizes(f, ["a"], path=p, limit_bytes=7999)


# ------------------------------------- what the option fuzzer (test_fuzz_options) found
@pytest.mark.parametrize(
    "args, needle",
    [
        (["threshold", "--lambda", "1e-320"], "--lambda"),
        (["threshold", "--abar", "0"], "--abar"),
        (["calibrate", "--abar", "1e-320"], "--abar"),
        (
            ["simulate", "--u0", "0.3", "--n-runs", "3", "--x-div", "nan", "--out", "{tmp}/s.h5"],
            "--x-div",
        ),
        (
            ["simulate", "--u0", "0.3", "--n-runs", "3", "--sigma", "-1", "--out", "{tmp}/s.h5"],
            "--sigma",
        ),
        (["spike-scan", "--u0", "0.2", "--t-max", "1e308"], "--t-max"),
        (["fit-c", "{sensors}", "--cone", str(CONE), "--area-mm2", "5e-324"], "--area-mm2"),
        (["fit-c", "{sensors}", "--cone", str(CONE), "--jump-log", "5e-324"], "--jump-log"),
        (["fit-c", "{sensors}", "--cone", str(CONE), "--window-s", "1e308"], "--window-s"),
    ],
)
def test_fuzzer_findings_are_refusals_naming_the_option(
    invoke_cli, sensors, tmp_path, args, needle
):
    code, out, err = invoke_cli(*[a.format(tmp=tmp_path, sensors=sensors) for a in args])
    assert code == 2, err
    assert needle in err and "internal error" not in err


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--level", "5e-324"], "--level"),
        (["--u0-star", "1e-300"], "is beyond"),
    ],
)
def test_fit_wait_fuzzer_findings(invoke_cli, tmp_path, args, needle):
    sim = tmp_path / "w.h5"
    assert invoke_cli("-q", "simulate", "--u0", "0.3,0.32", "--n-runs", "50", "--out", sim)[0] == 0
    code, _, err = invoke_cli("fit-wait", sim, *args, "--json")
    assert code in (1, 2) and needle in err and "internal error" not in err, err
