"""The top-level Python API: lazily exported (``import valvectl`` stays light and changes
no environment), path-based stage functions returning labelled data."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_import_valvectl_is_light_and_exports_lazily():
    code = (
        "import json, os, sys\n"
        "before = dict(os.environ)\n"
        "import valvectl\n"
        "light = [m for m in ('numpy', 'h5py', 'numba', 'xarray', 'pandas')\n"
        "         if m in sys.modules]\n"
        "from valvectl.io.load import load\n"
        "ok = valvectl.load is load and 'simulate' in dir(valvectl)\n"
        "import valvectl.sim.kernel\n"
        "print(json.dumps([light, ok, dict(os.environ) == before]))\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    light, ok, env_same = json.loads(r.stdout)
    assert light == [] and ok and env_same
    import valvectl

    with pytest.raises(AttributeError):
        valvectl.no_such_name  # noqa: B018


def test_stage_results_are_labelled_with_and_without_xarray(tmp_path):
    import valvectl

    logs = ROOT / "sample_data" / "logs"
    r = valvectl.ingest(logs / "rigid.log", rig=logs / "rig.toml", engine="pandas")
    df = r.to_dataframe()
    assert df.index.name == "t" and len(df) == r.summary()["n_samples"]
    np.testing.assert_array_equal(df["p"].to_numpy(), r.result.result.p)
    assert r.out is None  # a temporary file, deleted
    s = valvectl.simulate(u0=0.3, n_runs=5, t_max=20.0, out=tmp_path / "s.h5")
    assert s.out == tmp_path / "s.h5" and s.out.is_file()
    assert s.t_wait.shape == (1, 5)  # the app result's attributes
    pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    ds = s.to_xarray()
    np.testing.assert_array_equal(ds["t_wait"].values, s.t_wait)
    with pytest.raises(ValueError, match="out=PATH"):
        valvectl.fit_wait(valvectl.simulate(u0=0.3, n_runs=5, t_max=20.0))
