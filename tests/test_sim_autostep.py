"""``simulate --dt auto``: the chosen step meets the requested weak error against a
fine-step reference (coupled noise paths, so the comparison has no Monte Carlo noise of
its own), is accepted by the step check, and is reported in /sim."""

from __future__ import annotations

import math

import numpy as np
import pytest

from valvectl.sim.autostep import DEFAULT_TOL, choose_dt, weak_error
from valvectl.sim.model import Params
from valvectl.sim.noise import Noise
from valvectl.sim.stepcheck import check_dt

T_MAX = 40 * math.pi


def _coupled_error(u0, sigma, tau_c, dt, n_paths):
    """Worst-over-U0 KS distance between rk4 at ``dt`` and at 0.0125 on the same OU
    paths (the work-precision benchmark's measurement), and its standard error."""
    from valvectl.bench.work_precision import WPConfig, measure_errors

    cfg = WPConfig(
        u0=tuple(u0),
        sigma=sigma,
        tau_c=tau_c,
        n_paths=n_paths,
        dt_ref=0.0125,
        sweeps={"rk4": (dt,)},
    )
    e = measure_errors(cfg, [("rk4", dt)])["pairs"][("rk4", dt)]["error"]
    return e, math.sqrt(max(e, 1.0 / n_paths) / n_paths)


def _check(u0, sigma, tau_c, tol, n_paths):
    nz = Noise("ou", sigma, tau_c=tau_c)
    pick = choose_dt("rk4", u0, Params(), nz, t_max=T_MAX, x_div=1.0, tol=tol)
    assert pick.predicted_error <= tol
    err, se = _coupled_error(u0, sigma, tau_c, pick.dt, n_paths)
    # the measured KS distance (coupled paths: discretisation error only) is within the
    # tolerance up to its own sampling error (2 s.e.: a few paths of n_paths flip)
    assert err <= tol + 2 * se, (pick, err, se)
    return pick


def test_dt_auto_meets_the_tolerance_on_the_paper_workload():
    pick = _check((0.29, 0.3, 0.31), 0.1, 1.33, DEFAULT_TOL, n_paths=1000)
    assert pick.dt == pytest.approx(0.4)  # 8x the default: the observation


@pytest.mark.parametrize(
    "u0, sigma, tau_c, tol",
    [
        ((0.2, 0.25), 0.3, 0.5, 0.02),  # strong, fast noise: limited by the OU bias
        ((0.26, 0.28), 0.2, 3.0, 0.02),  # slow noise below U0*
        ((0.29, 0.31), 0.1, 1.33, 0.01),  # a tighter tolerance
        ((0.31, 0.33, 0.36), 0.05, 1.33, 0.02),  # above the threshold
    ],
)
def test_dt_auto_meets_the_tolerance_on_a_grid(u0, sigma, tau_c, tol):
    _check(u0, sigma, tau_c, tol, n_paths=2000)


@pytest.mark.parametrize(
    "p", [Params(), Params(abar=0.67, zeta=0.3, lam=0.4), Params(abar=1.34, zeta=0.35, lam=0.5)]
)
def test_dt_auto_quenched_and_noise_free_against_a_fine_step(p):
    from valvectl.bench.work_precision import ks_distance
    from valvectl.sim import simulate_ensemble

    u0 = np.array([0.25, 0.27, 0.29])
    for nz in (Noise("quenched", 0.05), Noise("none", 0.0)):
        pick = choose_dt("rk4", u0, p, nz, t_max=T_MAX, x_div=1.0, tol=0.02)
        a = simulate_ensemble(u0, 2000, p, nz, t_max=T_MAX, dt=pick.dt, seed=3)
        b = simulate_ensemble(u0, 2000, p, nz, t_max=T_MAX, dt=0.0125, seed=3)
        # a quenched run is the noise-free model at its own drawn flow, the same draw at
        # every dt (same seed): the distributions differ by discretisation only
        # (noise-free: one waiting time per U0, for which --tol is its relative error; a
        # KS distance between two point masses is 0 or 1)
        for i in range(u0.size):
            if nz.kind == "quenched":
                # (single runs by the separatrix are sensitive without bound; the
                # distribution is what --tol is about)
                assert ks_distance(a[i], b[i]) <= 0.02
                continue
            assert np.array_equal(np.isfinite(a[i]), np.isfinite(b[i]))
            both = np.isfinite(a[i])
            if both.any():
                assert np.max(np.abs(a[i][both] / b[i][both] - 1)) <= 0.02


def test_the_chosen_step_is_accepted_by_the_step_check_and_is_the_largest():
    p, nz, u0 = Params(), Noise("ou", 0.1, tau_c=1.33), np.array([0.29, 0.3, 0.31])
    pick = choose_dt("rk4", u0, p, nz, t_max=T_MAX, x_div=1.0, tol=0.02)
    check_dt("rk4", pick.dt, p, 0.31 * nz.u_max_factor(), 1.0, tau_c=1.33, u0=u0, t_max=T_MAX)
    nxt = 2 * pick.dt
    try:
        check_dt("rk4", nxt, p, 0.31 * nz.u_max_factor(), 1.0, tau_c=1.33, u0=u0, t_max=T_MAX)
    except ValueError:
        pass  # refused by the step check
    else:
        assert weak_error("rk4", nxt, u0, p, nz, t_max=T_MAX, x_div=1.0) > 0.02
    # a tighter tolerance never gives a larger step
    assert choose_dt("rk4", u0, p, nz, t_max=T_MAX, x_div=1.0, tol=0.005).dt <= pick.dt


def test_dt_auto_refuses_what_it_cannot_model():
    p, u0 = Params(), np.array([0.3])
    with pytest.raises(ValueError, match="white"):
        choose_dt("rk4", u0, p, Noise("white", 0.1), t_max=T_MAX, x_div=1.0)
    with pytest.raises(ValueError, match="--tol"):
        choose_dt("rk4", u0, p, Noise("ou", 0.1), t_max=T_MAX, x_div=1.0, tol=1e-9)
    with pytest.raises(ValueError, match="--tol"):
        choose_dt("rk4", u0, p, Noise("ou", 0.1), t_max=T_MAX, x_div=1.0, tol=float("nan"))


def test_cli_dt_auto_writes_dt_and_dt_rule(invoke_cli, tmp_path):
    from valvectl.io.sim_h5 import read_sim

    out = tmp_path / "auto.h5"
    code, _, err = invoke_cli(
        "simulate",
        "--u0",
        "0.29,0.31",
        "--n-runs",
        "50",
        "--dt",
        "auto",
        "--tol",
        "0.02",
        "--out",
        out,
    )
    assert code == 0, err
    attrs = read_sim(out).attrs
    assert attrs["dt"] == pytest.approx(0.4)
    assert str(attrs["dt_rule"]).startswith("auto:") and attrs["dt_tol"] == 0.02
    # without --dt auto: the default and no rule (checkpoint keys of fixed-dt runs as
    # before)
    code, _, err = invoke_cli(
        "simulate", "--u0", "0.3", "--n-runs", "5", "--out", tmp_path / "f.h5"
    )
    assert code == 0, err
    a2 = read_sim(tmp_path / "f.h5").attrs
    assert a2["dt"] == 0.05 and "dt_rule" not in a2


@pytest.mark.parametrize(
    "args, msg",
    [
        (("--dt", "fast"), "expected a number"),
        (("--dt", "0.05", "--tol", "0.1"), "only used with --dt auto"),
        (("--dt", "auto", "--noise", "white"), "white"),
        (("--dt", "auto", "--tol", "1e-9"), "--tol"),
    ],
)
def test_cli_dt_auto_bad_options(invoke_cli, tmp_path, args, msg):
    out = tmp_path / "x.h5"
    code, _, err = invoke_cli("simulate", "--u0", "0.3", "--n-runs", "5", *args, "--out", out)
    assert code == 2 and msg in err and "Traceback" not in err, err
    assert not out.exists()
