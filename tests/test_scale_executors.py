"""Executors give bit-identical results for any split; Dask is optional and its absence is
a clear ConfigError."""

from __future__ import annotations

import builtins

import numpy as np
import pytest

from valvectl.errors import ConfigError
from valvectl.scale.executors import local_executor, open_executor, resolve_scheduler
from valvectl.sim import Noise, Params
from valvectl.sim.ensemble import simulate_ensemble

U0 = np.array([0.27, 0.29, 0.3])
KW = dict(t_max=30.0, dt=0.05, seed=3)


def _ens(executor=None, chunk_runs=97, workers=None):
    return simulate_ensemble(
        U0,
        300,
        Params(),
        Noise("ou", 0.1, 1.33),
        executor=executor,
        chunk_runs=chunk_runs,
        workers=workers,
        **KW,
    )


@pytest.fixture(scope="module")
def reference():
    return _ens(chunk_runs=300, workers=1)


def test_local_executor_any_chunking_and_threads_bit_identical(reference):
    for chunk_runs, workers in ((1000, 1), (97, 2), (13, None)):
        got = _ens(local_executor(workers), chunk_runs=chunk_runs, workers=workers)
        np.testing.assert_array_equal(got, reference)  # exact: per-trajectory streams


def test_open_executor_local_processes_bit_identical(reference):
    # spawned processes (one numba thread each): same numbers as one thread in-process
    with open_executor(workers=2, scheduler=None, local="processes") as (ex, where):
        got = _ens(ex, chunk_runs=150)
    assert "2 local processes" in where
    np.testing.assert_array_equal(got, reference)


def test_dask_localcluster_threads_bit_identical(reference):
    pytest.importorskip("distributed")
    with open_executor(workers=2, scheduler="local-threads") as (ex, where):
        got = _ens(ex, chunk_runs=61)
    assert "LocalCluster" in where
    np.testing.assert_array_equal(got, reference)


def test_spike_blocks_equal_one_call():
    from valvectl.sim.spike import (
        SpikeScanJob,
        critical_amplitude,
        diverge_map,
        plan_u0_blocks,
        run_spike_block,
    )

    u0 = np.linspace(0.15, 0.29, 7)
    deltas = (0.0, 0.5, 1.5)
    job = SpikeScanJob(tuple(u0), Params(), 16.0, 1.33, 40.0, 0.02, 1.0, 5.0, 1e-3, deltas)
    dc = np.full(u0.size, np.nan)
    tw = np.full((3, u0.size), np.nan)
    for c, (d, t) in local_executor(1)(run_spike_block, job, plan_u0_blocks(u0.size, 3)):
        dc[c.r0 : c.r1], tw[:, c.r0 : c.r1] = d, t
    np.testing.assert_array_equal(dc, critical_amplitude(u0, Params(), t_max=40.0, tol=1e-3))
    np.testing.assert_array_equal(tw, diverge_map(u0, np.array(deltas), Params(), t_max=40.0))


def test_scheduler_resolution(monkeypatch):
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS", raising=False)
    assert resolve_scheduler(None) is None
    assert resolve_scheduler("none") is None
    pytest.importorskip("distributed")
    assert resolve_scheduler("LOCAL") == "local"
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://10.0.0.1:8786")
    assert resolve_scheduler(None) == "tcp://10.0.0.1:8786"
    assert resolve_scheduler("none") is None  # the option overrides the environment


def test_scheduler_without_dask_is_a_config_error(monkeypatch):
    real_import = builtins.__import__

    def no_dask(name, *a, **k):
        if name.split(".")[0] in ("distributed", "dask"):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    with pytest.raises(ConfigError, match=r"install valvectl\[dask\]"):
        resolve_scheduler("local")


def test_cli_scheduler_without_dask_exit_2(invoke_cli, tmp_path, monkeypatch):
    real_import = builtins.__import__

    def no_dask(name, *a, **k):
        if name.split(".")[0] in ("distributed", "dask"):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    out = tmp_path / "o.h5"
    code, _, err = invoke_cli(
        "simulate", "--u0", "0.29", "--n-runs", "10", "--scheduler", "local", "--out", out
    )
    assert code == 2 and "valvectl[dask]" in err and "Traceback" not in err
    assert not out.exists()


def test_cli_unreachable_scheduler_exit_2(invoke_cli, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr("valvectl.scale.executors.CONNECT_TIMEOUT", "1s")  # test speed
    out = tmp_path / "o.h5"
    code, _, err = invoke_cli(
        "simulate",
        "--u0",
        "0.29",
        "--n-runs",
        "10",
        "--scheduler",
        "tcp://127.0.0.1:1",
        "--out",
        out,
    )
    assert code == 2 and "cannot connect" in err
    assert not out.exists()
    assert not (tmp_path / "o.h5.partial").exists()
