"""numba's on-disk cache is keyed by the sources of every compiled function, so a change
to sim/rng.py alone (inlined into the kernels of sim/kernel.py) cannot leave stale
kernels in use (valvectl/_numba_cache.py)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

from valvectl import _numba_cache

PKG = Path(_numba_cache.__file__).resolve().parent


def test_every_cached_numba_module_is_a_keyed_source_and_imports_the_keying():
    cached = {
        p.relative_to(PKG).as_posix()
        for p in PKG.rglob("*.py")
        if re.search(r"njit\([^)]*cache\s*=\s*True", p.read_text())
    }
    assert cached == set(_numba_cache.SOURCES) - set(_numba_cache.INLINED)
    for rel in cached:
        assert "import valvectl._numba_cache" in (PKG / rel).read_text(), rel
    # a plain-Python source compiled into a cached kernel must be imported by one
    for rel in _numba_cache.INLINED:
        mod = "valvectl." + rel.removesuffix(".py").replace("/", ".")
        pkg, name = mod.rsplit(".", 1)
        assert any(
            f"from {mod} import" in (PKG / c).read_text()
            or f"from {pkg} import {name}" in (PKG / c).read_text()
            for c in cached
        ), rel


def test_the_key_changes_with_any_source(tmp_path, monkeypatch):
    for rel in _numba_cache.SOURCES + _numba_cache.INLINED:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(PKG / rel, tmp_path / rel)
    monkeypatch.setattr(_numba_cache, "_PKG", tmp_path)
    k0 = _numba_cache.cache_key()
    assert k0 == _numba_cache.cache_key()  # deterministic
    assert k0 == Path(_numba_cache.CACHE_DIR).name.removeprefix("valvectl-")
    seen = {k0}
    for rel in _numba_cache.SOURCES + _numba_cache.INLINED:
        p = tmp_path / rel
        old = p.read_bytes()
        p.write_bytes(old + b"\n# edited\n")
        k = _numba_cache.cache_key()
        assert k not in seen, rel
        seen.add(k)
        p.write_bytes(old)
    assert _numba_cache.cache_key() == k0


def test_compiled_code_lands_in_the_keyed_folder(tmp_path):
    # a small cached function (the 10-bit unpacker) compiled in a fresh process
    code = (
        "import numpy as np, numba\n"
        "from valvectl.video.sources import _unpack_nb as u\n"
        "print(numba.config.CACHE_DIR)\n"
        "u.unpack_10bit(np.zeros(10, np.uint8))\n"
    )
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    r = subprocess.run(
        [sys.executable, "-c", code],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    folder = Path(r.stdout.strip())
    assert folder == tmp_path / f"valvectl-{_numba_cache.cache_key()}"
    assert list(folder.rglob("*unpack_10bit*.nbi")), sorted(tmp_path.rglob("*"))
    # nothing outside the keyed folder
    assert [p for p in tmp_path.iterdir()] == [folder]


def test_the_keyed_folder_survives_numba_reloading_its_config(monkeypatch):
    # numba re-reads NUMBA_* variables at every compilation when one has changed (e.g.
    # NUMBA_NUM_THREADS set by a worker): the keyed folder must come back, not the base
    import numba
    from numba.core import config

    assert numba.config.CACHE_DIR == _numba_cache.CACHE_DIR
    monkeypatch.setenv("NUMBA_NUM_THREADS", str(numba.config.NUMBA_NUM_THREADS))
    monkeypatch.setenv("NUMBA_OPT", "3")
    config.reload_config()
    assert numba.config.CACHE_DIR == _numba_cache.CACHE_DIR
    _numba_cache.configure()  # configuring twice does not stack the hook
    monkeypatch.setenv("NUMBA_OPT", "2")
    config.reload_config()
    assert numba.config.CACHE_DIR == _numba_cache.CACHE_DIR


def test_importing_the_kernels_leaves_the_environment_alone(tmp_path):
    # numba.config.CACHE_DIR is keyed, os.environ is what it was (children get the
    # folder explicitly: child_env, passed by the executors)
    code = (
        "import os, json, numba\n"
        "before = dict(os.environ)\n"
        "import valvectl.sim.kernel, valvectl._numba_cache as c\n"
        "print(json.dumps([dict(os.environ) == before, numba.config.CACHE_DIR,\n"
        "                  c.child_env()]))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    r = subprocess.run(
        [sys.executable, "-c", code],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    import json

    same, folder, child = json.loads(r.stdout)
    keyed = str(tmp_path / "valvectl" / "numba" / f"valvectl-{_numba_cache.cache_key()}")
    assert same and folder == keyed and child == {"NUMBA_CACHE_DIR": keyed}


def test_a_child_process_keeps_the_same_keyed_folder(tmp_path):
    keyed = tmp_path / f"valvectl-{_numba_cache.cache_key()}"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(keyed))  # what a child inherits
    r = subprocess.run(
        [sys.executable, "-c", "import valvectl._numba_cache as c; print(c.CACHE_DIR)"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert Path(r.stdout.strip()) == keyed  # not keyed twice
