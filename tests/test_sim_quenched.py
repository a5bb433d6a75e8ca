"""Quenched noise (one offset per run, held for the whole run) and quenched+ou."""

from __future__ import annotations

import math

import numpy as np
import pytest

from valvectl.sim import Noise, Params, reference, simulate_ensemble
from valvectl.sim.ensemble import laminar_wait, quenched_offsets, simulate_paths, validate

P = Params()
TMAX = 40 * math.pi
QUENCHED = Noise("quenched", 0.1)
QOU = Noise("quenched+ou", 0.1, tau_c=1.33, sigma_ou=0.05)


def test_noise_spec_of_the_quenched_kinds():
    assert QUENCHED.quenched and QOU.quenched and not Noise().quenched
    assert QUENCHED.kernel_amplitudes() == (0.0, 0.1)
    assert QOU.kernel_amplitudes() == (0.05, 0.1)
    assert Noise("ou", 0.2).kernel_amplitudes() == (0.2, 0.0)
    assert QOU.ou_sigma == 0.05 and QUENCHED.ou_sigma == 0.0
    assert QOU.u_max_factor() == pytest.approx(1.45)
    with pytest.raises(ValueError, match="sigma_ou"):
        Noise("quenched+ou", 0.1, sigma_ou=-1.0)


def test_offsets_have_the_stated_normal_law():
    # Xi ~ N(0, (sigma U0)^2), independent across runs and U0 indices
    from scipy.stats import kstest, pearsonr

    u0, n = 0.3, 40000
    xi = quenched_offsets(u0, n, QUENCHED, seed=7, iu=2)
    sd = 0.1 * u0
    assert kstest(xi, "norm", args=(0.0, sd)).pvalue > 1e-3
    assert abs(xi.mean()) < 4 * sd / math.sqrt(n)
    assert xi.std() == pytest.approx(sd, rel=4 * math.sqrt(0.5 / n))
    # a sharper check than the KS test against a wrong width: 5 % too wide is rejected
    assert kstest(xi, "norm", args=(0.0, 1.05 * sd)).pvalue < 1e-3
    # neighbouring runs and another U0 index are uncorrelated
    assert abs(pearsonr(xi[:-1], xi[1:])[0]) < 4 / math.sqrt(n)
    other = quenched_offsets(u0, n, QUENCHED, seed=7, iu=3)
    assert abs(pearsonr(xi, other)[0]) < 4 / math.sqrt(n)
    # the OU component of quenched+ou does not consume them: same offsets
    assert np.array_equal(quenched_offsets(u0, 50, QOU, seed=7, iu=2), xi[:50])
    # and they are not the OU start value (own sub-stream)
    from valvectl.sim.kernel import ou_path

    start = np.array([ou_path(7, 2, r, sd, 1.33, 0.05, 1)[0] for r in range(2000)])
    assert abs(pearsonr(xi[:2000], start)[0]) < 4 / math.sqrt(2000)


def test_the_flow_is_constant_within_a_run_and_is_u0_plus_its_offset():
    runs = np.arange(40)
    paths = simulate_paths(0.3, runs, P, QUENCHED, t_max=TMAX, dt=0.05, seed=3, iu=1)
    xi = quenched_offsets(0.3, runs, QUENCHED, seed=3, iu=1)
    u = paths["u"]
    for j in range(runs.size):
        uj = u[j][np.isfinite(u[j])]
        assert uj.size > 10
        assert np.all(uj == 0.3 + xi[j])  # held, bit for bit
    # quenched+ou: U - (U0 + offset) is the OU path of the same run at RMS sigma_ou U0
    pq = simulate_paths(0.3, runs, P, QOU, t_max=TMAX, dt=0.05, seed=3, iu=1)
    po = simulate_paths(0.3, runs, P, Noise("ou", 0.05), t_max=TMAX, dt=0.05, seed=3, iu=1)
    n = min(np.isfinite(pq["u"][0]).sum(), np.isfinite(po["u"][0]).sum())
    np.testing.assert_allclose(pq["u"][0, :n] - (0.3 + xi[0]), po["u"][0, :n] - 0.3, atol=1e-14)
    assert np.ptp(pq["u"][0, :n]) > 0.01  # it does vary


def test_a_quenched_run_is_the_noise_free_run_at_its_own_flow():
    u0 = np.array([0.29, 0.3])
    tw = simulate_ensemble(u0, 300, P, QUENCHED, t_max=TMAX, dt=0.05, seed=5)
    for iu in range(2):
        flows = u0[iu] + quenched_offsets(u0[iu], 300, QUENCHED, seed=5, iu=iu)
        # the compiled noise-free kernel at each run's flow: identical
        assert np.array_equal(tw[iu], laminar_wait(flows, P, t_max=TMAX, dt=0.05))
        below = flows < 0.2935993  # U0* (docs/model.md): these never diverge
        assert below.any() and np.all(np.isinf(tw[iu][below]))
        assert np.all(np.isfinite(tw[iu][flows > 0.2937]))


def test_quenched_waiting_times_agree_with_solve_ivp_at_each_runs_flow():
    from scipy.integrate import solve_ivp

    def wait(u, x_div):
        def f(t, s):
            x, y = s
            return [y, (u - 2 * P.zeta) * y + x * x / P.lam - (1 - u * u) * x + u * u * P.abar]

        def ev(t, s):
            return s[0] - x_div

        ev.terminal, ev.direction = True, 1
        sol = solve_ivp(
            f, (0, TMAX), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14, events=ev
        )
        return sol.t_events[0][0] if sol.t_events[0].size else np.inf

    u0 = 0.3
    for x_div in (1.0, 10.0):
        tw = simulate_ensemble(
            np.array([u0]), 20, P, QUENCHED, t_max=TMAX, dt=0.002, seed=9, x_div=x_div
        )[0]
        flows = u0 + quenched_offsets(u0, 20, QUENCHED, seed=9)
        ref = np.array([wait(u, x_div) for u in flows])
        assert np.array_equal(np.isinf(tw), np.isinf(ref)) and np.isfinite(ref).sum() >= 8
        fin = np.isfinite(ref)
        np.testing.assert_allclose(tw[fin], ref[fin], rtol=1e-8)


@pytest.mark.parametrize("method,dt", [("rk4", 0.05), ("heun", 0.05), ("euler", 0.01)])
@pytest.mark.parametrize(
    "noise",
    [QUENCHED, QOU, Noise("quenched", 0.0), Noise("quenched+ou", 0.1, sigma_ou=0.0)],
    ids=["quenched", "quenched+ou", "quenched0", "quenched+ou0"],
)
def test_compiled_kernel_equals_the_python_twin(method, dt, noise):
    u0 = np.array([0.2, 0.29, 0.31])
    tw = simulate_ensemble(u0, 4, P, noise, t_max=TMAX, dt=dt, method=method, seed=11)
    tw_ref = np.array(
        [
            [
                reference.waiting_time(
                    u, iu, r, P, noise, t_max=TMAX, dt=dt, seed=11, method=method
                )
                for r in range(4)
            ]
            for iu, u in enumerate(u0)
        ]
    )
    assert np.array_equal(tw, tw_ref)


def test_zero_amplitudes_reduce_to_the_other_kinds_exactly():
    u0 = np.array([0.28, 0.3])
    kw = dict(t_max=TMAX, dt=0.05, seed=2)
    none = simulate_ensemble(u0, 200, P, Noise.none(), **kw)
    assert np.array_equal(simulate_ensemble(u0, 200, P, Noise("quenched", 0.0), **kw), none)
    ou = simulate_ensemble(u0, 200, P, Noise("ou", 0.05), **kw)
    assert np.array_equal(
        simulate_ensemble(u0, 200, P, Noise("quenched+ou", 0.0, sigma_ou=0.05), **kw), ou
    )


@pytest.mark.parametrize("noise", [QUENCHED, QOU], ids=["quenched", "quenched+ou"])
def test_same_result_for_any_workers_and_chunking(noise):
    from valvectl.sim.ensemble import serial_executor
    from valvectl.sim.kernel import METHOD_CODE
    from valvectl.sim.kernel import run_chunk as run_chunk_scalar

    u0 = np.array([0.29, 0.31])
    kw = dict(t_max=TMAX, dt=0.05, seed=3)
    a = simulate_ensemble(u0, 500, P, noise, workers=1, chunk_runs=500, **kw)
    b = simulate_ensemble(u0, 500, P, noise, workers=2, chunk_runs=37, **kw)

    def reversed_executor(func, job, chunks):
        yield from serial_executor(func, job, list(chunks)[::-1])

    c = simulate_ensemble(
        u0, 500, P, noise, workers=2, chunk_runs=100, executor=reversed_executor, **kw
    )
    assert np.array_equal(a, b) and np.array_equal(a, c)
    # the one-trajectory kernel agrees with the lane kernel
    sigma, sigma_q = noise.kernel_amplitudes()
    tw, _ = run_chunk_scalar(
        0.31,
        1,
        0,
        500,
        3,
        noise.code,
        METHOD_CODE["rk4"],
        sigma,
        noise.tau_c,
        0.0,
        16.0,
        1.33,
        P.abar,
        P.zeta,
        P.lam,
        0.05,
        2514,
        TMAX,
        1.0,
        sigma_q,
    )
    assert np.array_equal(tw, a[1])


def test_diverged_fraction_is_the_probability_of_a_flow_above_threshold():
    # a quenched run diverges iff its flow exceeds U0* (up to the slow ones near U0*
    # that need longer than t_max): P = Phi(d / (sigma (1 + d)))
    from scipy.stats import norm

    u_star = 0.2935993
    for d in (0.0, 0.05, 0.1):
        u0 = u_star * (1 + d)
        tw = simulate_ensemble(np.array([u0]), 4000, P, QUENCHED, t_max=TMAX, dt=0.05, seed=4)[0]
        p = norm.cdf(d / (0.1 * (1 + d)))
        frac = np.isfinite(tw).mean()
        assert frac <= p + 4 * math.sqrt(p * (1 - p) / 4000)
        assert frac >= p - 0.03  # the few just above U0* that diverge after t_max


def test_step_check_covers_every_runs_flow():
    # a quenched run at U0 (1 + q) is the noise-free run there: euler dt = 0.03 is
    # refused at U = 0.181 noise-free, so also for quenched sigma = 0.3 at U0 = 0.29
    # (flows down to 0.29 * 0.1), though noise-free and OU at 0.29 accept it
    kw = dict(t_max=TMAX, dt=0.03, x_div=1.0, seed=0, method="euler")
    u = np.array([0.29])
    validate(u, 10, P, Noise.none(), **kw)
    validate(u, 10, P, Noise("ou", 0.3), **kw)
    with pytest.raises(ValueError, match="too large"):
        validate(np.array([0.18125]), 10, P, Noise.none(), **kw)
    with pytest.raises(ValueError, match=r"at U = 0\.18"):
        validate(u, 10, P, Noise("quenched", 0.3), **kw)
    # quenched+ou also needs dt <= tau_c / 2 (its OU part)
    with pytest.raises(ValueError, match="tau_c"):
        validate(
            u,
            10,
            P,
            Noise("quenched+ou", 0.1, tau_c=0.05, sigma_ou=0.05),
            t_max=TMAX,
            dt=0.05,
            x_div=1.0,
            seed=0,
            method="rk4",
        )
    validate(
        u,
        10,
        P,
        Noise("quenched", 0.1, tau_c=0.05),
        t_max=TMAX,
        dt=0.05,
        x_div=1.0,
        seed=0,
        method="rk4",
    )  # no OU part: tau_c irrelevant


def test_cli_simulate_quenched(invoke_cli, tmp_path):
    import h5py

    out = tmp_path / "q.h5"
    code, _, err = invoke_cli(
        "--quiet",
        "simulate",
        "--u0",
        "0.3",
        "--n-runs",
        "200",
        "--noise",
        "quenched",
        "--sigma",
        "0.1",
        "--x-div",
        "10",
        "--seed",
        "1",
        "--out",
        out,
    )
    assert code == 0, err
    with h5py.File(out) as f:
        g = f["sim"]
        assert g.attrs["noise"] == "quenched" and g.attrs["x_div"] == 10.0
        tw = g["t_wait"][0]
        assert "sigma_ou" not in g.attrs
    ref = simulate_ensemble(
        np.array([0.3]), 200, P, QUENCHED, t_max=TMAX, dt=0.05, x_div=10.0, seed=1
    )[0]
    assert np.array_equal(tw, ref)
    out2 = tmp_path / "qou.h5"
    code, _, err = invoke_cli(
        "--quiet",
        "simulate",
        "--u0",
        "0.3",
        "--n-runs",
        "50",
        "--noise",
        "quenched+ou",
        "--sigma-ou",
        "0.05",
        "--out",
        out2,
    )
    assert code == 0, err
    with h5py.File(out2) as f:
        assert f["sim"].attrs["sigma_ou"] == 0.05
    for args in (["--noise", "quenched+ou"], ["--noise", "ou", "--sigma-ou", "0.1"]):
        bad = tmp_path / "bad.h5"
        code, _, err = invoke_cli("simulate", "--u0", "0.3", "--n-runs", "10", *args, "--out", bad)
        assert code == 2 and "--sigma-ou" in err and not bad.exists()


@pytest.mark.parametrize("method", ["rk4", "heun", "euler"])
@pytest.mark.parametrize("kind", ["quenched", "quenched+ou"])
@pytest.mark.parametrize("sigma", [0.0, 0.3, 1.0])
@pytest.mark.parametrize("dt", [0.01, 0.05, 0.2])
def test_no_nan_or_refusal_over_the_whole_range(method, kind, sigma, dt):
    # as tests/test_sim_stability.py for the other kinds: accepted steps give no NaN
    # (flows down to U0 (1 - 3 sigma) < 0 and up to U0 (1 + 3 sigma) included)
    u0 = np.array([0.0, 0.1, 0.29, 0.5, 1.0, 2.0, 3.0])
    nz = Noise(kind=kind, sigma=sigma, sigma_ou=0.1 if kind == "quenched+ou" else 0.0)
    try:
        validate(u0, 8, P, nz, t_max=TMAX, dt=dt, x_div=1.0, seed=0, method=method)
    except ValueError as exc:
        assert "too large" in str(exc) and "--dt" in str(exc)
        return
    tw = simulate_ensemble(u0, 8, P, nz, t_max=TMAX, dt=dt, method=method)
    assert not np.any(np.isnan(tw))
    assert np.all((tw > 0) | (u0[:, None] == 0))
    assert np.all(np.isinf(tw[0]))  # U0 = 0: nothing moves (the offset is relative)


def test_default_dt_is_accepted_over_the_contract_range():
    u0 = np.array([0.0, 0.1, 0.29, 0.5, 1.0, 2.0, 3.0])
    for nz in (Noise("quenched", 1.0), Noise("quenched+ou", 0.5, sigma_ou=0.5)):
        validate(u0, 8, P, nz, t_max=TMAX, dt=0.05, x_div=1.0, seed=0, method="rk4")
