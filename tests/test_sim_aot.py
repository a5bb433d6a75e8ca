"""The ahead-of-time simulator kernel (valvectl/sim/aot.py): the same numbers as the njit
kernels for every noise, method, chunking and thread count; used by a warm default
``simulate`` without importing numba; the njit kernels (same numbers) when it cannot be
built."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from valvectl.sim import Noise, Params, aot, simulate_ensemble

P = Params()
TMAX = 40 * np.pi


@pytest.fixture
def numba_kernels(monkeypatch):
    """Within the test: the njit kernels (``VALVECTL_KERNEL=numba``)."""
    aot.reset()
    monkeypatch.setenv(aot.BACKEND_ENV, "numba")
    yield
    aot.reset()


def _aot():
    from valvectl.sim import aot_build

    aot.reset()
    k = aot.kernel()
    if k is None and aot_build.compiler() is None:
        pytest.skip("no C compiler: the ahead-of-time kernel cannot be built here")
    assert k is not None, aot.reason()
    return k


def test_the_scratch_layout_is_the_kernels():
    from valvectl.sim import kernel

    assert (aot.N_SCRATCH_F, aot.N_SCRATCH_U, aot.N_SCRATCH_I, aot.N_SCRATCH_B) == (
        kernel.N_SCRATCH_F,
        kernel.N_SCRATCH_U,
        kernel.N_SCRATCH_I,
        kernel.N_SCRATCH_B,
    )


# kinds: 0 none, 1 ou, 2 white, 3 spike, 4 quenched, 5 quenched+ou; methods 0 euler,
# 1 heun, 2 rk4; a block size that leaves a short last block, odd lane counts
@pytest.mark.parametrize("kind", [0, 1, 2, 3, 4, 5])
@pytest.mark.parametrize("method", [0, 1, 2])
def test_bit_identical_to_the_njit_lanes_kernel(kind, method):
    from valvectl.sim.kernel import run_chunk_lanes

    k = _aot()
    dt = 0.05 if method == 2 else 0.02
    args = (
        {0: 0.31, 3: 0.295}.get(kind, 0.28),
        3,
        17,
        17 + 537,
        12345,
        kind,
        method,
        0.1,
        1.33,
        0.4 if kind == 3 else 0.0,
        10.0,
        1.33,
        P.abar,
        P.zeta,
        P.lam,
        dt,
        int(np.ceil(TMAX / dt)),
        TMAX,
        1.0,
    )
    sq = 0.05 if kind in (4, 5) else 0.0
    for lanes, block in ((32, 128), (7, 100)):
        tw, st = run_chunk_lanes(*args, lanes, block, sq)
        for threads in (1, 2, 3):
            tw2, st2 = k.run_chunk_lanes(*args, lanes, block, sq, threads=threads)
            assert np.array_equal(tw, tw2) and np.array_equal(st, st2), (lanes, threads)
    if kind in (1, 5):  # a mixture of diverged and censored runs
        assert np.isfinite(tw).any() and np.isinf(tw).any()


@pytest.mark.parametrize(
    "noise,u0,seed",
    [
        (Noise("ou", 0.1, 1.33), [0.28, 0.3], 0),
        (Noise("white", 0.1), [0.29], 7),
        (Noise.none(), [0.25, 0.305, 0.32], 3),
    ],
)
def test_ensembles_equal_on_both_backends_any_workers_and_chunks(noise, u0, seed, monkeypatch):
    kw = dict(t_max=TMAX, dt=0.05, seed=seed)
    _aot()
    a = [
        simulate_ensemble(np.array(u0), 900, P, noise, workers=w, chunk_runs=c, **kw)
        for w, c in ((1, 900), (2, 250), (3, 77))
    ]
    aot.reset()
    monkeypatch.setenv(aot.BACKEND_ENV, "numba")
    b = simulate_ensemble(np.array(u0), 900, P, noise, workers=2, chunk_runs=300, **kw)
    aot.reset()
    for x in a:
        assert np.array_equal(x, b)


def test_the_library_needs_only_libc_and_libm():
    path = _aot().path
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("no nm")
    undef = subprocess.run([nm, "-D", "-u", str(path)], capture_output=True, text=True).stdout
    names = {ln.split()[-1].split("@")[0] for ln in undef.splitlines() if ln.strip()}
    assert not [n for n in names if n.startswith(("NRT", "Py", "numba", "_Py"))], names
    assert {"exp", "log"} <= names  # the ziggurat's slow path and the OU coefficients
    exported = subprocess.run(
        [nm, "-D", "--defined-only", str(path)], capture_output=True, text=True
    ).stdout
    assert [ln.split()[-1] for ln in exported.splitlines()] == ["valvectl_lanes_blocks"]
    info = json.loads(path.with_suffix(".json").read_text())
    assert info["entry"] == "valvectl_lanes_blocks" and info["numba"] == aot.key_info()["numba"]


def test_a_warm_default_simulate_never_imports_numba(tmp_path):
    _aot()  # the library exists
    env = dict(os.environ)
    env.pop(aot.BACKEND_ENV, None)
    out = tmp_path / "s.h5"
    r = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "valvectl.cli.app", "simulate",
         "--u0", "0.29,0.3", "--n-runs", "300", "--out", str(out)],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    imported = {ln.split("|")[-1].strip() for ln in r.stderr.splitlines() if "import time" in ln}
    assert "valvectl.sim.ensemble" in imported
    assert not [m for m in imported if m.split(".")[0] in ("numba", "llvmlite")]
    assert "kernel aot" in r.stderr
    with h5py.File(out) as f:
        assert f.attrs["kernel_backend"] == "aot"
        tw = f["sim/t_wait"][...]
    aot.reset()
    assert np.array_equal(
        tw, simulate_ensemble(np.array([0.29, 0.3]), 300, P, Noise(), t_max=TMAX, dt=0.05)
    )


def test_fallback_when_the_library_cannot_be_built(tmp_path, monkeypatch, invoke_cli):
    from valvectl.sim import aot_build

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(aot_build, "compiler", lambda: None)
    aot.reset()
    assert aot.kernel() is None and "no C compiler" in aot.reason()
    assert not aot.library_path().exists()
    code, _, err = invoke_cli(
        "simulate", "--u0", "0.29,0.3", "--n-runs", "300", "--out", tmp_path / "f.h5"
    )
    assert code == 0 and "kernel numba" in err and "no ahead-of-time kernel" in err
    with h5py.File(tmp_path / "f.h5") as f:
        assert f.attrs["kernel_backend"] == "numba"
        tw = f["sim/t_wait"][...]
    # a link failure too (the reason kept; later runs do not retry)
    monkeypatch.undo()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache2"))
    monkeypatch.setattr(aot_build, "compiler", lambda: shutil.which("false"))
    aot.reset()
    assert aot.kernel() is None and "linking failed" in aot.reason()
    aot.reset()
    assert aot.kernel() is None and "an earlier build failed" in aot.reason()
    assert aot.library_path().with_suffix(".failed").exists()
    monkeypatch.undo()
    k = _aot()
    assert str(tmp_path) not in str(k.path)
    assert np.array_equal(
        tw, simulate_ensemble(np.array([0.29, 0.3]), 300, P, Noise(), t_max=TMAX, dt=0.05)
    )


def test_first_use_builds_with_a_note_and_concurrent_builds_are_safe(tmp_path, invoke_cli):
    # two processes building into an empty cache at once, then a CLI run that uses it
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    env.pop(aot.BACKEND_ENV, None)
    code = "from valvectl.sim import aot; k = aot.kernel(note=print); print(k.path)"
    procs = [
        subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    paths = {o.strip().splitlines()[-1] for o in outs}
    assert len(paths) == 1
    assert any(o.startswith("compiling the simulator kernel (once") for o in outs)
    lib = tmp_path / "valvectl-aot"
    assert sorted(p.suffix for p in lib.iterdir()) == [".json", ".so"]  # no temporaries


def test_a_missing_library_is_built_at_first_use_with_the_note(tmp_path, monkeypatch, invoke_cli):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    aot.reset()
    args = ("simulate", "--u0", "0.3", "--n-runs", "10", "--out")
    code, _, err = invoke_cli(*args, tmp_path / "a.h5")
    assert code == 0 and "compiling the simulator kernel (once" in err and "kernel aot" in err
    aot.reset()
    code, _, err = invoke_cli(*args, tmp_path / "b.h5")
    assert code == 0 and "compiling" not in err
    monkeypatch.undo()
    aot.reset()


@pytest.mark.parametrize("value", ["fast", "numbaa", "1"])
def test_a_bad_backend_variable_is_a_config_error(monkeypatch, value):
    from valvectl.errors import ConfigError

    monkeypatch.setenv(aot.BACKEND_ENV, value)
    aot.reset()
    try:
        with pytest.raises(ConfigError, match="VALVECTL_KERNEL"):
            aot.kernel()
    finally:
        aot.reset()


def test_a_bad_backend_variable_exits_2_naming_it(invoke_cli, tmp_path, monkeypatch):
    monkeypatch.setenv(aot.BACKEND_ENV, "fast")
    aot.reset()
    out = tmp_path / "s.h5"
    try:
        code, _, err = invoke_cli("simulate", "--u0", "0.5", "--n-runs", "4", "--out", out)
    finally:
        aot.reset()
    assert code == 2, err
    assert "VALVECTL_KERNEL" in err and "Traceback" not in err
    assert not out.exists()
