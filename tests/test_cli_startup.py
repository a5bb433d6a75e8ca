"""Start-up: commands that need no compiled kernel load neither numba, scipy.linalg nor
dask (each run in a fresh interpreter; a module-presence check, not a timing), and the
bare CLI (--help, --version) not even numpy."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = ("numba", "scipy.linalg", "dask")

# run the CLI with argv, then print the loaded modules of interest as JSON on stderr's
# last line (stdout belongs to the command)
PROBE = """
import json, sys
from valvectl.cli.app import main
code = 0
try:
    main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
watch = %r
sys.stderr.write("\\nMODULES " + json.dumps({"code": code,
                 "loaded": sorted(m for m in watch if m in sys.modules)}) + "\\n")
"""

WATCH = FORBIDDEN + ("numpy", "scipy", "rich", "importlib.metadata", "h5py")


def _run(*args: str, cwd: Path) -> dict:
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run(
        [sys.executable, "-P", "-c", PROBE % (WATCH,), *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=300,
    )
    last = [ln for ln in p.stderr.splitlines() if ln.startswith("MODULES ")]
    assert last, p.stderr
    res = json.loads(last[-1][len("MODULES ") :])
    res["stderr"] = p.stderr
    return res


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("startup")
    from valvectl.cli.app import main

    log = ROOT / "sample_data" / "logs" / "soft_ramp.log"
    rig = ROOT / "sample_data" / "logs" / "rig.toml"
    try:
        main(["-q", "ingest", str(log), "--rig", str(rig), "--out", str(d / "sensors.h5")])
    except SystemExit as exc:
        assert exc.code in (0, None)
    return d


LIGHT = {
    "threshold": ("threshold", "--json"),
    "threshold-args": ("threshold", "--abar", "1.34", "--zeta", "0.3", "--lambda", "0.5", "--json"),
    "calibrate": ("calibrate", "--ratio", "0.461", "--json"),
    "params": ("params", ROOT / "configs" / "cone_alpha10.toml", "--json"),
    "video-info": ("video-info", ROOT / "sample_data" / "video" / "closure_bright.avi", "--json"),
    "help": ("--help",),
    "version": ("--version",),
    "simulate-help": ("simulate", "--help"),
}


@pytest.mark.parametrize("name", sorted(LIGHT))
def test_light_commands_load_no_kernel_linalg_or_dask(name, tmp_path):
    res = _run(*LIGHT[name], cwd=tmp_path)
    assert res["code"] in (0, None), res["stderr"]
    assert not set(res["loaded"]) & set(FORBIDDEN), res["loaded"]
    if name.startswith("threshold") or name == "calibrate":
        assert "scipy" not in res["loaded"]  # the plain-Python DOP853, no solve_ivp


def test_fit_c_loads_no_kernel_linalg_or_dask(inputs, tmp_path):
    res = _run(
        "fit-c",
        inputs / "sensors.h5",
        "--cone",
        ROOT / "configs" / "cone_alpha10.toml",
        "--json",
        cwd=tmp_path,
    )
    assert res["code"] in (0, None), res["stderr"]
    assert not set(res["loaded"]) & set(FORBIDDEN), res["loaded"]


def test_fit_wait_loads_no_kernel_linalg_or_dask(tmp_path):
    from valvectl.cli.app import main

    sim = tmp_path / "sim.h5"
    try:  # a sweep with >= 4 U0 above U0* so that the plateau power law is fitted too
        main(["-q", "simulate", "--u0", "0.296:0.34:8", "--n-runs", "300", "--out", str(sim)])
    except SystemExit as exc:
        assert exc.code in (0, None)
    res = _run("fit-wait", sim, "--json", cwd=tmp_path)
    assert res["code"] in (0, None), res["stderr"]
    assert not set(res["loaded"]) & set(FORBIDDEN), res["loaded"]
    assert "scipy" not in res["loaded"]


@pytest.mark.parametrize("args", [("--version",), ("--help",)])
def test_bare_cli_loads_no_numpy_and_no_rich_for_messages(args, tmp_path):
    res = _run(*args, cwd=tmp_path)
    assert "numpy" not in res["loaded"]
    if args == ("--version",):
        assert "rich" not in res["loaded"]


def test_simulate_loads_the_kernel_without_scipy_linalg(tmp_path, monkeypatch):
    # the ahead-of-time kernel: no numba at all (tests/test_sim_aot.py); the njit one
    # (VALVECTL_KERNEL=numba): numba without scipy.linalg
    from valvectl.sim import aot

    aot.reset()
    if aot.kernel() is None:  # built here first if missing (a warm run is measured)
        pytest.skip(f"no ahead-of-time kernel here: {aot.reason()}")
    args = ("-q", "simulate", "--u0", "0.3", "--n-runs", "5", "--out")
    res = _run(*args, tmp_path / "a.h5", cwd=tmp_path)
    assert res["code"] in (0, None), res["stderr"]
    assert "numba" not in res["loaded"]
    monkeypatch.setenv("VALVECTL_KERNEL", "numba")
    res = _run(*args, tmp_path / "s.h5", cwd=tmp_path)
    assert res["code"] in (0, None), res["stderr"]
    assert "numba" in res["loaded"]
    assert "scipy.linalg" not in res["loaded"], res["loaded"]


def test_numba_linear_algebra_still_works_after_the_hidden_probe():
    """The BLAS probe skipped at load does not disable np.dot in jitted code."""
    code = (
        "import valvectl._numba_cache, numpy as np\n"
        "from numba import njit\n"
        "f = njit(lambda a, b: np.dot(a, b))\n"
        "a = np.arange(3.0)\n"
        "print(f(a, a))\n"
    )
    p = subprocess.run(
        [sys.executable, "-P", "-c", code],
        capture_output=True,
        text=True,
        timeout=300,
        env=dict(os.environ),
    )
    assert p.returncode == 0, p.stderr
    assert float(p.stdout.strip()) == 5.0


def test_startup_bench_parses_importtime_and_renders_its_table():
    from valvectl.bench.startup import markdown, parse_importtime

    text = (
        "import time: self [us] | cumulative | imported package\n"
        "import time:       100 |        100 |   numpy.core\n"
        "import time:       300 |        400 | numpy\n"
        "import time:        50 |         50 | valvectl\n"
    )
    r = parse_importtime(text)
    assert r["import_s"] == pytest.approx(450e-6)  # top level only: 400 + 50
    assert r["top"][0] == ("numpy", pytest.approx(400e-6))
    row = {
        "command": "valvectl threshold --json",
        "floor": False,
        "wall_s": 0.4,
        "cpu_s": 0.3,
        "rc": 0,
        "modules": ["numpy", "numba"],
        "forbidden": ["numba"],
        **r,
    }
    md = markdown(
        {
            "rows": [row],
            "repeats": 3,
            "load_before": (1, 2, 3),
            "load_after": (1, 2, 3),
            "date": "d",
            "machine": "m",
            "ingest": None,
        }
    )
    assert "| `valvectl threshold --json` | 0.400 | 0.300 |" in md and "**numba**" in md
