"""``simulate --save-paths K`` (x(tau) of the first K runs per U0) and ``--seed-by value``
(each U0's noise keyed by its value, so that a sub-sweep reproduces a larger grid)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from valvectl.errors import ConfigError

T_MAX = 40.0


def _sim(u0, **kw):
    from valvectl.app.sim import simulate

    return simulate(u0=np.asarray(u0, float), n_runs=24, t_max=T_MAX, **kw)


def test_seed_by_value_a_sub_sweep_reproduces_the_larger_grid():
    grid = np.linspace(0.27, 0.31, 5)  # grid[2] is 0.29 to within an ulp
    big = _sim(grid, seed_by="value")
    alone = _sim([0.29], seed_by="value")
    np.testing.assert_array_equal(alone.t_wait[0], big.t_wait[2])
    # another sub-sweep, in another order
    two = _sim([0.31, 0.28], seed_by="value")
    np.testing.assert_array_equal(two.t_wait[0], big.t_wait[4])
    np.testing.assert_array_equal(two.t_wait[1], big.t_wait[1])
    # by index (the default) the sweep position decides: U0 = 0.29 alone is another draw
    idx = _sim(grid)
    assert not np.array_equal(_sim([0.29]).t_wait[0], idx.t_wait[2])
    assert np.isfinite(big.t_wait[2]).sum() >= 5  # the comparison is not all-censored


def test_distinct_values_get_distinct_streams():
    from valvectl.sim.ensemble import value_streams

    s = value_streams(np.linspace(0.2, 0.4, 201))
    assert len(set(s.tolist())) == 201 and (s >= 0).all()
    assert value_streams([0.1 + 0.2])[0] == value_streams([0.3])[0]  # 12 digits


@pytest.mark.parametrize("seed_by", ["index", "value"])
def test_saved_paths_are_the_runs_of_the_ensemble(seed_by):
    r = _sim([0.29, 0.31], seed_by=seed_by, save_paths=6)
    x, tau = r.paths, r.paths_tau
    assert x.shape == (2, 6, tau.size) and tau.size == int(np.ceil(T_MAX / 0.05)) + 1
    np.testing.assert_allclose(np.diff(tau), 0.05)
    n_div = 0
    for iu in range(2):
        for j in range(6):
            tw, path = r.t_wait[iu, j], x[iu, j]
            bad = np.flatnonzero(np.isnan(path))
            if np.isfinite(tw):
                # the path stops at the step in which the run crossed x_div at t_wait
                k = bad[0]
                assert tau[k - 1] < tw <= tau[k] + 1e-12
                assert np.all(np.isnan(path[k:])) and np.all(path[:k] < 1.0)
                n_div += 1
            else:
                assert bad.size == 0 and np.all(path < 1.0)
    assert n_div >= 3
    assert np.all(x[:, :, 0] == 0.0)  # from rest


def test_save_paths_is_validated():
    with pytest.raises(ConfigError, match="--save-paths"):
        _sim([0.3], save_paths=25)
    with pytest.raises(ConfigError, match="--seed-by"):
        _sim([0.3], seed_by="hash")


def test_cli_writes_sim_paths_and_the_seeding(invoke_cli, tmp_path):
    out = tmp_path / "s.h5"
    code, _, err = invoke_cli(
        "simulate",
        "--u0",
        "0.29,0.3",
        "--n-runs",
        "8",
        "--t-max",
        "20",
        "--seed-by",
        "value",
        "--save-paths",
        "2",
        "--out",
        out,
    )
    assert code == 0, err
    with h5py.File(out) as f:
        assert f["sim/paths/x"].shape[:2] == (2, 2)
        assert f["sim/paths/tau"].attrs["units"] == "1"
        assert f["sim"].attrs["seed_by"] == "value" and f["sim"].attrs["save_paths"] == 2
    code, _, err = invoke_cli(
        "simulate", "--u0", "0.3", "--n-runs", "4", "--seed-by", "x", "--out", tmp_path / "t.h5"
    )
    assert code == 2 and "--seed-by" in err
