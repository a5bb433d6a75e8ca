"""The compiled kernel: twin agreement, determinism, convergence order, zero-noise exactness."""

from __future__ import annotations

import math

import numpy as np
import pytest

from valvectl.sim import Noise, Params, reference, simulate_ensemble
from valvectl.sim.ensemble import EnsembleJob, plan_chunks, run_chunk, serial_executor
from valvectl.sim.kernel import (
    METHOD_CODE,
    METHOD_ORDER,
    integrate_given_noise,
    ou_path,
)
from valvectl.sim.kernel import run_chunk as run_chunk_scalar

P = Params()
TMAX = 40 * math.pi

NOISES = [Noise(), Noise("white", 0.3), Noise("spike", 0.0, spike_amp=0.4), Noise.none()]


@pytest.mark.parametrize("method,dt", [("rk4", 0.05), ("heun", 0.05), ("euler", 0.01)])
@pytest.mark.parametrize("noise", NOISES, ids=lambda n: n.kind)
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
    # same operations in the same order, no fastmath: bit-identical
    assert np.array_equal(tw, tw_ref)


def test_lane_kernel_equals_the_one_trajectory_kernel():
    # the interleaved (vectorised) kernel must not change any result
    args = (
        0.29,
        2,
        0,
        700,
        4,
        1,
        2,
        0.1,
        1.33,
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
    )
    tw, st = run_chunk_scalar(*args)
    tw2, st2 = simulate_ensemble(
        np.array([0.1, 0.2, 0.29]), 700, P, Noise(), t_max=TMAX, dt=0.05, seed=4, return_steps=True
    )
    assert np.array_equal(tw, tw2[2]) and np.array_equal(st, st2[2])


# (100 lanes: bit l mod 64 of the miss mask stands for lanes l, l + 64)
@pytest.mark.parametrize("lanes,block", [(1, 50), (7, 13), (32, 300), (64, 300), (100, 300)])
@pytest.mark.parametrize("kind,n_steps", [(1, 2514), (1, 300), (0, 400), (2, 2514)])
def test_lane_kernel_equals_the_one_trajectory_kernel_for_any_lanes(lanes, block, kind, n_steps):
    # the branch-free check pass + refill of finished lanes, the fused fast-normal pass
    # and the lane drain at a block's end must not change any run: diverging, censored at
    # n_steps mid-ensemble (300 / 400 steps), noise-free (kind 0) and white (kind 2)
    from valvectl.sim.kernel import run_chunk_lanes

    args = (
        0.29,
        2,
        5,
        305,
        4,
        kind,
        2,
        0.1,
        1.33,
        0.0,
        16.0,
        1.33,
        P.abar,
        P.zeta,
        P.lam,
        0.05,
        n_steps,
        TMAX,
        1.0,
    )
    tw, st = run_chunk_scalar(*args)
    tw2, st2 = run_chunk_lanes(*args, lanes, block)
    assert np.array_equal(tw, tw2) and np.array_equal(st, st2)
    if kind == 1:
        assert np.isfinite(tw).any() and (np.isinf(tw).any() or n_steps == 2514)


def test_same_result_for_any_workers_and_chunking():
    u0 = np.array([0.28, 0.3])
    kw = dict(t_max=TMAX, dt=0.05, seed=3)
    a = simulate_ensemble(u0, 600, P, Noise(), workers=1, chunk_runs=600, **kw)
    b = simulate_ensemble(u0, 600, P, Noise(), workers=2, chunk_runs=37, **kw)

    def reversed_executor(func, job, chunks):
        yield from serial_executor(func, job, list(chunks)[::-1])

    c = simulate_ensemble(
        u0, 600, P, Noise(), workers=2, chunk_runs=100, executor=reversed_executor, **kw
    )
    assert np.array_equal(a, b) and np.array_equal(a, c)
    # a chunk computed alone (as a Dask task would) gives the same numbers
    job = EnsembleJob(tuple(u0), P, Noise(), TMAX, 0.05, 1.0, 3, "rk4")
    ch = plan_chunks(2, 600, 250)[4]
    assert np.array_equal(run_chunk(job, ch)[0], a[ch.iu, ch.r0 : ch.r1])
    # and a different seed gives different numbers
    d = simulate_ensemble(u0, 600, P, Noise(), t_max=TMAX, dt=0.05, seed=4)
    assert not np.array_equal(a, d)


def test_rk4_and_heun_at_half_step_see_the_same_ou_path():
    # documented alignment: sub-step k uses normal k, for every method
    from valvectl.sim.kernel import record_paths

    x, y, u = record_paths(
        0.25,
        np.array([0, 1]),
        0,
        9,
        1,
        2,
        0.2,
        1.33,
        0.0,
        16.0,
        1.33,
        P.abar,
        P.zeta,
        P.lam,
        0.1,
        50,
        1.0,
    )
    x2, y2, u2 = record_paths(
        0.25,
        np.array([0, 1]),
        0,
        9,
        1,
        1,
        0.2,
        1.33,
        0.0,
        16.0,
        1.33,
        P.abar,
        P.zeta,
        P.lam,
        0.05,
        100,
        1.0,
    )
    assert np.allclose(u[:, :-1], u2[:, :-1:2], rtol=0, atol=1e-15)


def _strong_errors(method, sigma, dts, u0=0.15, T=20.0, m=40):
    """RMS error of (x, y)(T) at each dt against dt_min/4, on the same OU paths.

    The OU path is generated on the finest grid and subsampled (exact: OU is Markov, so
    the subsampled path has exactly the law of the OU on the coarse grid).
    """
    code = METHOD_CODE[method]
    sub = 2 if method == "rk4" else 1
    d_ref = dts[-1] / 4
    hf = d_ref / sub
    nf = int(round(T / hf))
    err = np.zeros(len(dts))
    for r in range(m):
        xi = ou_path(7, 0, r, sigma * u0, 1.33, hf, nf)
        xr, yr = integrate_given_noise(
            u0, xi, code, P.abar, P.zeta, P.lam, d_ref, int(round(T / d_ref))
        )
        for i, dt in enumerate(dts):
            stride = int(round(dt / sub / hf))
            xs, ys = integrate_given_noise(
                u0, xi[::stride], code, P.abar, P.zeta, P.lam, dt, int(round(T / dt))
            )
            err[i] += (xs[-1] - xr[-1]) ** 2 + (ys[-1] - yr[-1]) ** 2
    err = np.sqrt(err / m)
    return np.polyfit(np.log(dts), np.log(err), 1)[0]


DTS = {
    "euler": [0.04, 0.02, 0.01, 0.005],
    "heun": [0.1, 0.05, 0.025, 0.0125],
    "rk4": [0.4, 0.2, 0.1, 0.05],
}


@pytest.mark.parametrize("method", ["euler", "heun", "rk4"])
def test_convergence_order_without_noise_matches_the_declared_order(method):
    # the reference is dt_min/4, which biases the fitted slope by < 0.2 (measured slopes:
    # 1.2, 2.04, 4.05); tolerance 0.25
    slope = _strong_errors(method, 0.0, np.array(DTS[method]), m=1)
    assert slope == pytest.approx(METHOD_ORDER[method], abs=0.25)


@pytest.mark.parametrize("method", ["euler", "heun", "rk4"])
def test_convergence_order_with_ou_noise_is_one(method):
    # OU paths are only Hoelder-1/2: the quadrature of U over a step errs by O(h^1.5)
    # (mean zero), so every scheme is strong order 1 (declared in kernel.METHOD_ORDER_OU).
    # 40 paths: slope s.e. ~0.05; tolerance 0.2
    from valvectl.sim.kernel import METHOD_ORDER_OU

    slope = _strong_errors(method, 0.3, np.array(DTS[method]))
    assert slope == pytest.approx(METHOD_ORDER_OU[method], abs=0.2)


def _solve_ivp_wait(u0, x_div=1.0, t_max=TMAX):
    from scipy.integrate import solve_ivp

    def f(t, s):
        x, y = s
        return [y, (u0 - 2 * P.zeta) * y + x * x / P.lam - (1 - u0 * u0) * x + u0 * u0 * P.abar]

    def ev(t, s):
        return s[0] - x_div

    ev.terminal, ev.direction = True, 1
    sol = solve_ivp(f, (0, t_max), [0.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-15, events=ev)
    return sol.t_events[0][0] if sol.t_events[0].size else np.inf


def test_zero_noise_waiting_times_agree_with_solve_ivp():
    u0 = np.array([0.2, 0.2937, 0.295, 0.3, 0.35, 0.6, 1.5, 3.0])
    from valvectl.sim import laminar_wait

    tw = laminar_wait(u0, P, t_max=TMAX, dt=0.002)
    ref = np.array([_solve_ivp_wait(u) for u in u0])
    assert np.array_equal(np.isinf(tw), np.isinf(ref))
    fin = np.isfinite(ref)
    # rk4 at dt = 0.002 (error ~ C dt^4 ~ 1e-12) with a 4th-order Hermite location:
    # the contract's rtol 1e-10
    np.testing.assert_allclose(tw[fin], ref[fin], rtol=1e-10)


def test_divergence_is_located_inside_the_step():
    # at a coarse dt the located time is far closer than a step to the fine answer
    t_fine = _solve_ivp_wait(0.31)
    from valvectl.sim import laminar_wait

    t = laminar_wait(np.array([0.31]), P, t_max=TMAX, dt=0.1)[0]
    assert abs(t - t_fine) < 0.01 * 0.1  # < 1 % of a step (rk4 + Hermite: O(dt^4))


def test_sample_paths_follow_the_ensemble_runs():
    from valvectl.sim import simulate_paths

    u0 = np.array([0.27, 0.29])
    tw = simulate_ensemble(u0, 5, P, Noise(), t_max=TMAX, dt=0.05, seed=2)
    paths = simulate_paths(0.29, 5, P, Noise(), t_max=TMAX, dt=0.05, seed=2, iu=1)
    for r in range(5):
        x = paths["x"][r]
        last = np.flatnonzero(np.isfinite(x))[-1]
        if np.isfinite(tw[1, r]):
            # diverges within the step after the last recorded point
            assert paths["t"][last] <= tw[1, r] <= paths["t"][last] + 0.05
            assert x[last] < 1.0
        else:
            assert last == x.size - 1


@pytest.mark.slow
def test_default_dt_statistics_match_a_fine_dt_ensemble():
    # independent ensembles (different seeds), 5000 runs: the default dt must be
    # indistinguishable from dt = 0.005 (two-sample KS at the 0.1 % level)
    from scipy.stats import ks_2samp

    from valvectl.sim import DEFAULT_DT

    u0 = np.array([0.285, 0.29, 0.3, 0.31])
    a = simulate_ensemble(u0, 5000, P, Noise(), t_max=TMAX, dt=DEFAULT_DT, seed=1)
    b = simulate_ensemble(u0, 5000, P, Noise(), t_max=TMAX, dt=0.005, seed=2)
    for i in range(u0.size):
        big = 1e6  # censored runs compared as one large value
        assert ks_2samp(np.minimum(a[i], big), np.minimum(b[i], big)).pvalue > 1e-3


@pytest.mark.slow
def test_256_and_512_bit_builds_give_bit_identical_ensembles(tmp_path):
    # valvectl._numba_cache lets LLVM use 512-bit vectors on AVX-512 hosts; the width
    # must not change a single number (no fastmath: lanes are vectorised, not sums).
    # A child compiles with LLVM's default width (VALVECTL_VECTOR_BITS=256) in its own
    # cache and must reproduce this process's ensemble bit for bit.
    import os
    import subprocess
    import sys

    from valvectl._numba_cache import cpu_features

    if cpu_features() is None:  # no AVX-512 (or the user chose the CPU): one width only
        pytest.skip("both builds would be LLVM's default width on this host")
    if os.environ.get("NUMBA_CPU_NAME") or os.environ.get("NUMBA_CPU_FEATURES"):
        pytest.skip("NUMBA_CPU_* set by the user: valvectl does not choose the width")
    u0 = np.array([0.29, 0.3, 0.31])
    here = {}
    for kind in ("ou", "white", "quenched+ou"):
        nz = Noise(kind, 0.1, 1.33, sigma_ou=0.05) if kind == "quenched+ou" else Noise(kind, 0.1)
        here[kind] = simulate_ensemble(u0, 300, Params(), nz, t_max=60.0)
    code = (
        "import sys, numpy as np, numba\n"
        "from valvectl.sim import Noise, Params, simulate_ensemble\n"
        "assert numba.config.CPU_FEATURES is None\n"
        "u0 = np.array([0.29, 0.3, 0.31]); out = {}\n"
        "for kind in ('ou', 'white', 'quenched+ou'):\n"
        "    nz = Noise(kind, 0.1, 1.33, sigma_ou=0.05) if kind == 'quenched+ou' "
        "else Noise(kind, 0.1)\n"
        "    out[kind] = simulate_ensemble(u0, 300, Params(), nz, t_max=60.0)\n"
        "np.savez(sys.argv[1], **out)\n"
    )
    env = dict(os.environ, VALVECTL_VECTOR_BITS="256", NUMBA_CACHE_DIR=str(tmp_path / "c"))
    f = tmp_path / "w256.npz"
    subprocess.run([sys.executable, "-c", code, str(f)], check=True, env=env)
    there = np.load(f)
    for kind, tw in here.items():
        assert np.array_equal(tw, there[kind]), kind
    assert cpu_features().endswith("-prefer-256-bit")
