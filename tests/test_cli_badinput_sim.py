"""Bad input to the model commands: absurd numbers are refused (exit 2) or computed in
bounded time, impossible calibrations exit 1, a damaged checkpoint chunk is recomputed;
never an internal error, never an output file or checkpoint folder left behind."""

from __future__ import annotations

import json
import time

import h5py
import numpy as np
import pytest

from valvectl.scale.checkpoint import checkpoint_dir
from valvectl.sim.model import Params, equilibria, saddle_node_u0
from valvectl.sim.threshold import diverges_from_rest, u0_star


def _no_internal_error(err: str) -> None:
    assert "internal error" not in err and "Traceback" not in err, err


# ------------------------------------------------------------------ 1. absurd numbers
def test_spike_scan_tol_below_float_resolution_is_refused(invoke_cli, tmp_path):
    out = tmp_path / "s.h5"
    t0 = time.perf_counter()
    code, stdout, err = invoke_cli(
        "spike-scan", "--u0", "0.2", "--tol", "1e-20", "--workers", "1", "--out", out
    )
    # refused before any computation: well under a second of work (5 s: a loaded machine)
    assert time.perf_counter() - t0 < 5
    assert code == 2 and "--tol" in err and "1e-20" in err, err
    assert stdout == "" and not out.exists() and not checkpoint_dir(out).exists()
    code, _, err = invoke_cli("spike-scan", "--u0", "0.2", "--d-max", "inf")
    assert code == 2 and "--d-max" in err, err


def test_threshold_tol_below_float_resolution_is_refused(invoke_cli):
    code, stdout, err = invoke_cli("threshold", "--tol", "1e-20")
    assert code == 2 and "--tol" in err and stdout == "", err


def test_threshold_numbers_out_of_float_range(invoke_cli):
    code, stdout, err = invoke_cli("threshold", "--lambda", "1e300", "--json")
    _no_internal_error(err)
    # refused before any overflow: x_div = 1 lies inside a well whose saddle is ~1e300
    assert code == 2 and "--lambda" in err and stdout == "", err
    code, stdout, err = invoke_cli("threshold", "--lambda", "1e300", "--x-div", "1e301", "--json")
    _no_internal_error(err)
    assert code == 2 and "--lambda" in err and "overflow" in err and stdout == "", err


@pytest.mark.parametrize("zeta", [1.0, 3.0, 10.0, 100.0])
def test_threshold_strong_damping_is_fast_and_equals_the_saddle_node(invoke_cli, zeta):
    t0 = time.perf_counter()
    code, stdout, err = invoke_cli("threshold", "--zeta", str(zeta), "--json")
    # was 8 s at zeta = 1 and minutes above; now each run is decided at tau = 0
    # (10 s: generous for a loaded CI machine and the scipy import)
    assert time.perf_counter() - t0 < 10
    assert code == 0, err
    res = json.loads(stdout)
    # overdamped well: the run from rest creeps into x_- for every U0 below the
    # saddle-node, so U0_star is the saddle-node to the bisection's 1e-9
    assert res["U0_star"] == pytest.approx(res["U0_saddle_node"], abs=2e-9)


def test_trapped_decision_agrees_with_a_long_integration():
    """The overdamped-triangle test says 'converges' at tau = 0; a plain long run from
    rest (no early stop) must indeed settle at x_-."""
    from scipy.integrate import solve_ivp

    for zeta in (1.0, 3.0):
        p = Params(zeta=zeta)
        u = saddle_node_u0(p) * (1 - 1e-3)
        assert not diverges_from_rest(u, p)
        xm = equilibria(np.array([u]), p)[0][0]

        def f(t, s, u=u, p=p):
            x, y = s
            return [y, (u - 2 * p.zeta) * y + x * x / p.lam - (1 - u * u) * x + u * u * p.abar]

        sol = solve_ivp(f, (0, 4000), [0.0, 0.0], method="LSODA", rtol=1e-10, atol=1e-12)
        # the slow rate near the node is ~ (x_+ - x_-)/(lambda c) ~ 5e-3..1e-2 /tau:
        # after 4000 tau within 1e-4 of x_-, and x never passed it
        assert sol.y[0, -1] == pytest.approx(xm, abs=1e-4)
        assert sol.y[0].max() <= xm + 1e-9


def test_trapping_test_respects_a_low_x_div():
    """With x_div below x_- a run creeping into the well does reach x_div: 'diverges'."""
    p = Params(zeta=3.0)
    u = saddle_node_u0(p) * (1 - 1e-3)
    assert equilibria(np.array([u]), p)[0][0] > 0.1
    assert diverges_from_rest(u, p, x_div=0.01)
    assert not diverges_from_rest(u, p, x_div=1.0)


def test_moderate_damping_unchanged_by_the_trapping_test():
    """Where the energy test decides (default zeta = 0.28), U0_star is what it was."""
    assert u0_star(Params(), tol=1e-9) == pytest.approx(0.2935993496, abs=2e-9)


def test_simulate_refuses_a_result_larger_than_memory(invoke_cli, tmp_path):
    out = tmp_path / "OUT.h5"
    t0 = time.perf_counter()
    code, stdout, err = invoke_cli(
        "simulate", "--u0", "0.3", "--n-runs", "1000000000000", "--t-max", "1", "--out", out
    )
    assert time.perf_counter() - t0 < 10
    assert code == 2 and "--n-runs" in err and "memory" in err and "GB" in err, err
    assert not out.exists() and not checkpoint_dir(out).exists()


def test_spike_scan_grid_larger_than_memory_is_refused(invoke_cli, tmp_path):
    out = tmp_path / "s.h5"
    code, _, err = invoke_cli(
        "spike-scan", "--u0", "0.1:0.2:1000000", "--grid", "0:1:1000000", "--out", out
    )  # 8 TB of t_wait
    assert code == 2 and "--grid" in err and "memory" in err, err
    assert not out.exists() and not checkpoint_dir(out).exists()


def test_result_memory_check_uses_the_available_memory():
    from valvectl.app.runner import check_result_memory
    from valvectl.errors import ConfigError

    check_result_memory(10, 5000, available=10**9)  # 400 kB of 1 GB: fine
    with pytest.raises(ConfigError, match="--n-runs.*at most 6,250,000 per U0"):
        check_result_memory(10, 10**8, available=10**9)  # 8 GB of 1 GB


# ---------------------------------------------------------- 2. damaged checkpoint chunk
def test_corrupt_checkpoint_chunk_is_reported_and_recomputed(
    invoke_cli, tmp_path, monkeypatch, interrupt_after
):
    import valvectl.sim.ensemble as ens

    args = [
        "simulate",
        "--u0",
        "0.28,0.3",
        "--n-runs",
        "200",
        "--chunk-runs",
        "100",
        "--t-max",
        "30",
        "--seed",
        "3",
    ]
    out = tmp_path / "OUT.h5"
    real = interrupt_after(ens, "run_chunk", 2)
    assert invoke_cli(*args, "--out", out)[0] == 130
    monkeypatch.setattr(ens, "run_chunk", real)
    chunks = sorted(checkpoint_dir(out).glob("chunk-*.npz"))
    assert len(chunks) == 2
    bad = chunks[0]
    bad.write_bytes(bad.read_bytes()[: bad.stat().st_size // 2])  # truncated
    code, _, err = invoke_cli(*args, "--out", out)
    _no_internal_error(err)
    assert code == 0, err
    assert "warning" in err and bad.name in err and "recomputing" in err, err
    assert "reused 1 of 4 chunks" in err, err
    ref = tmp_path / "ref.h5"
    assert invoke_cli(*args, "--no-checkpoint", "--out", ref)[0] == 0
    with h5py.File(out) as a, h5py.File(ref) as b:
        np.testing.assert_array_equal(a["sim/t_wait"][:], b["sim/t_wait"][:])
    assert not checkpoint_dir(out).exists()


# ------------------------------------------------------------------------- 3. calibrate
@pytest.mark.parametrize(
    "args, option",
    [
        (["--ratio", "0.18", "--u0-star", "5"], "--u0-star"),
        (["--ratio", "0.18", "--u0-star", "0"], "--u0-star"),
        (["--ratio", "0.18", "--u0-star", "0", "--json"], "--u0-star"),
        (["--ratio", "1"], "--ratio"),
        (["--ratio", "0"], "--ratio"),
        (["--ratio", "nan"], "--ratio"),
        (["--abar", "0"], "--abar"),
        (["--lambda", "-1"], "--lambda"),
        (["--lambda", "0.311", "--u0-star", "0.31"], "--u0-star"),  # past its saddle-node
        (["--u0-star", "1e-300"], "--u0-star"),  # lambda from the ratio underflows to 0
        (["--lambda", "1e300"], "--abar"),  # the potential overflows float64
    ],
)
def test_calibrate_bad_options_exit_2_naming_the_option(invoke_cli, args, option):
    code, stdout, err = invoke_cli("calibrate", *args)
    _no_internal_error(err)
    assert code == 2 and option in err and stdout == "", err


def test_calibrate_impossible_exits_1_with_the_reason(invoke_cli):
    code, stdout, err = invoke_cli("calibrate", "--ratio", "0.18", "--u0-star", "0.29", "--json")
    _no_internal_error(err)
    # R = 0.18 gives lambda = 0.519596, and no zeta reaches U0_star = 0.29 (docs/model.md)
    assert code == 1 and "no zeta" in err and "lambda = 0.519596" in err, err
    assert stdout == ""  # no JSON with an "error" field


def test_calibrate_possible_still_works(invoke_cli):
    code, stdout, err = invoke_cli("calibrate", "--lambda", "0.311", "--json")
    assert code == 0, err
    res = json.loads(stdout)
    assert res["zeta"] == pytest.approx(0.2505, abs=1e-3) and "error" not in res


# --------------------------------------------------------------------- 5. empty list item
@pytest.mark.parametrize("text", ["0.3,,0.4", "0.3,", ",0.3", "", " , "])
def test_empty_item_in_a_float_list_is_refused(invoke_cli, tmp_path, text):
    out = tmp_path / "o.h5"
    code, _, err = invoke_cli("simulate", "--u0", text, "--n-runs", "10", "--out", out)
    assert code == 2 and "--u0" in err, err
    assert not out.exists() and not checkpoint_dir(out).exists()


def test_parse_float_list_rules():
    from valvectl.cli._common import parse_float_list
    from valvectl.errors import ConfigError

    np.testing.assert_array_equal(parse_float_list(" 0.3, 0.4 ", option="--u0"), [0.3, 0.4])
    with pytest.raises(ConfigError, match="empty item"):
        parse_float_list("0.3,,0.4", option="--u0")
    with pytest.raises(ConfigError, match="at most"):
        parse_float_list("0:1:100000000000", option="--u0")  # 800 GB of U0


def test_threshold_refuses_an_x_div_inside_the_well(invoke_cli):
    # the threshold's exact criteria decide on which side of the saddle x+ a run ends;
    # x_div <= lambda (>= every x+) would be crossed inside the well: refused (a review
    # found threshold --x-div 0.05 printing 0.2787 while the kernel diverges at 0.8 U0*)
    code, _, err = invoke_cli("threshold", "--x-div", "0.1")
    assert code == 2 and "--x-div = 0.1" in err and "above the" in err
    code, _, err = invoke_cli("threshold", "--x-div", "0.32", "--json")
    assert code == 0, err
