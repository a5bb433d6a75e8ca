"""The installed package (a non-editable wheel in a fresh venv) runs every command that
does not need the repository's configs/ or sample_data/ (issue 11, item 7).

The wheel is built from a copy of the package sources (not the checkout, so nothing of
it is written into the repository's build/), installed without dependencies into a
fresh venv whose dependencies are this environment's (a ``.pth`` line: no download, works
offline), and every command runs from an empty working directory outside the checkout.
Slow (building the wheel, numba compiling into an empty cache): ``make test-packaging``,
which CI runs (.ci/run).
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd, *, cwd, env, check=True, timeout=600):
    r = subprocess.run(
        [str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    if check:
        assert r.returncode == 0, f"{cmd}: exit {r.returncode}\n{r.stdout}\n{r.stderr}"
    return r


@pytest.fixture(scope="module")
def inst(tmp_path_factory):
    """``(bin_dir, work_dir, env)`` of a fresh venv with the wheel installed."""
    d = tmp_path_factory.mktemp("pkg")
    src = d / "src"
    shutil.copytree(
        ROOT / "valvectl", src / "valvectl", ignore=shutil.ignore_patterns("__pycache__", "*.pyc")
    )
    for f in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / f, src / f)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", d / "dist", src],
        cwd=d,
        env=env,
    )
    (wheel,) = (d / "dist").glob("valvectl-*.whl")
    venv = d / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=d, env=env)
    py = venv / "bin" / "python"
    purelib = _run(
        [py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=d, env=env
    ).stdout.strip()
    # the dependencies (numpy, numba, h5py, ...) from this environment; a path line of a
    # .pth is only put on sys.path (its own .pth files, e.g. the editable install of the
    # checkout, are not run), after the venv's own site-packages
    Path(purelib, "_deps_from_test_env.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            py,
            "install",
            "--no-deps",
            "--no-index",
            "--quiet",
            wheel,
        ],
        cwd=d,
        env=env,
    )
    work = d / "work"
    work.mkdir()
    env = {
        **env,
        "NUMBA_CACHE_DIR": str(d / "numba_cache"),
        "MPLBACKEND": "Agg",
        "PATH": f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}",
    }
    return venv / "bin", work, env


def test_the_installed_package_is_the_wheel_not_the_checkout(inst):
    bindir, work, env = inst
    r = _run(
        [
            bindir / "python",
            "-c",
            "import sys, valvectl; print(valvectl.__file__); "
            "print(valvectl.__version__); print(sys.path)",
        ],
        cwd=work,
        env=env,
    )
    path, version, _ = r.stdout.splitlines()
    assert Path(path).is_relative_to(bindir.parent), path
    assert version == "0.1.0"
    assert (
        _run([bindir / "valvectl", "--version"], cwd=work, env=env).stdout.strip()
        == "valvectl 0.1.0"
    )


_WALK = """
import json
import typer
from valvectl.cli.app import app, main

paths = []

def walk(cmd, prefix):
    paths.append(prefix)
    for name, sub in sorted(getattr(cmd, "commands", {}).items()):
        walk(sub, [*prefix, name])

walk(typer.main.get_command(app), [])
codes = {}
for p in paths:
    try:
        main([*p, "--help"])
    except SystemExit as exc:
        codes[" ".join(p)] = exc.code
print(json.dumps(codes))
"""


def test_help_of_every_command(inst):
    bindir, work, env = inst
    r = _run([bindir / "python", "-c", _WALK], cwd=work, env=env)
    codes = json.loads(r.stdout.strip().splitlines()[-1])
    for cmd in (
        "",
        "simulate",
        "threshold",
        "calibrate",
        "spike-scan",
        "params",
        "fit-wait",
        "ingest",
        "fit-c",
        "noise",
        "video-info",
        "extract",
        "analyze-video",
        "bench",
        "figures",
        "figures step",
        "figures plot",
        "figures makefile",
        "synth",
        "synth logs",
        "synth video",
        "synth waits",
    ):
        assert cmd in codes, cmd
    assert all(c == 0 for c in codes.values()), codes
    assert "Usage: valvectl simulate" in r.stdout


def test_numerical_commands(inst, tmp_path):
    import h5py

    bindir, work, env = inst
    vc = bindir / "valvectl"
    thr = json.loads(_run([vc, "threshold", "--json"], cwd=work, env=env).stdout)
    c = np.sqrt(0.67 / 0.311)  # closed form of the saddle-node
    assert thr["U0_saddle_node"] == pytest.approx(np.sqrt(c * c + 1) - c, rel=1e-9)
    assert 0.29 < thr["U0_star"] < thr["U0_saddle_node"]
    out = tmp_path / "sim.h5"
    _run(
        [vc, "-q", "simulate", "--u0", "0.15,0.4", "--n-runs", "16", "--t-max", "30", "--out", out],
        cwd=work,
        env=env,
    )
    with h5py.File(out) as f:
        tw = f["sim/t_wait"][()]
        assert tw.shape == (2, 16) and f["sim/t_wait"].attrs["units"]
    assert np.all(np.isinf(tw[0]))  # far below U0*: nothing diverges
    assert np.all(np.isfinite(tw[1]))  # above the saddle-node: all diverge
    cone = tmp_path / "cone.toml"
    cone.write_text(
        "[geometry]\nr_o_mm = 6.65\nr_b_mm = 12.7\nalpha_deg = 20.0\n"
        "length_mm = 27.0\nthickness_mm = 0.3\nmode_n = 3\n"
        "[material]\nE_Pa = 267000.0\nnu = 0.5\n[fluid]\nrho_kg_m3 = 1000.0\n"
    )
    par = json.loads(_run([vc, "params", cone, "--json"], cwd=work, env=env).stdout)
    assert par["abar"] == pytest.approx(np.deg2rad(20.0) * 27.0 / 6.65, rel=1e-9)


def test_synth_logs_then_ingest(inst, tmp_path):
    import h5py

    bindir, work, env = inst
    vc = bindir / "valvectl"
    logs = tmp_path / "logs"
    _run(
        [
            vc,
            "-q",
            "synth",
            "logs",
            "--out",
            logs,
            "--kind",
            "rigid",
            "--rate",
            "25",
            "--duration-scale",
            "0.2",
        ],
        cwd=work,
        env=env,
    )
    assert (logs / "rigid.log").is_file() and (logs / "rig.toml").is_file()
    out = tmp_path / "sensors.h5"
    _run(
        [vc, "-q", "ingest", logs / "rigid.log", "--rig", logs / "rig.toml", "--out", out],
        cwd=work,
        env=env,
    )
    with h5py.File(out) as f:
        assert f["sensors/t"].size > 10 and f["sensors/p"].attrs["units"] == "Pa"


def test_video_info_and_extract_on_a_video_made_here(inst, tmp_path):
    import cv2
    import h5py

    bindir, work, env = inst
    vc = bindir / "valvectl"
    video = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 100.0, (64, 48), False)
    for k in range(12):
        w.write(np.full((48, 64), 20 * k, np.uint8))
    w.release()
    info = json.loads(_run([vc, "video-info", video, "--json"], cwd=work, env=env).stdout)
    assert (info["n_frames"], info["width"], info["height"]) == (12, 64, 48)
    assert info["fps_nominal"] == pytest.approx(100.0)
    out = tmp_path / "frames.h5"
    _run([vc, "-q", "extract", video, "--out", out, "--frames", "2:5"], cwd=work, env=env)
    with h5py.File(out) as f:
        frames = f["frames"][()]
    assert frames.shape == (3, 48, 64)
    assert np.allclose(frames.mean(axis=(1, 2)), [40, 60, 80], atol=3)  # MJPG is lossy


def test_figures_without_a_checkout(inst, tmp_path):
    """A scene outside any checkout (no pyproject.toml above it), its step, its figure,
    and Make prerequisites that point into the installed package."""
    bindir, work, env = inst
    vc = bindir / "valvectl"
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    (scenes / "model.toml").write_text(
        'kind = "model"\n[saddle_node]\nn = 41\n[phase]\ngrid = 21\nt_max = 20.0\n'
    )
    build, figs = tmp_path / "build", tmp_path / "figs"
    _run(
        [vc, "-q", "figures", "step", scenes / "model.toml", "equilibria", "--build", build],
        cwd=work,
        env=env,
    )
    _run(
        [
            vc,
            "-q",
            "figures",
            "plot",
            "figS_saddle_node",
            "--build",
            build,
            "--out",
            figs,
            "--dpi",
            "40",
        ],
        cwd=work,
        env=env,
    )
    assert (figs / "figS_saddle_node.png").stat().st_size > 1000
    listing = json.loads(_run([vc, "figures", "list", "--json"], cwd=work, env=env).stdout)
    from valvectl.figures.registry import FIGURES

    assert len(listing) == len(FIGURES) >= 15  # the paper's 15 and those beyond it
    mk = _run(
        [vc, "figures", "makefile", "--scenes", scenes, "--build", build], cwd=work, env=env
    ).stdout
    rule = next(x for x in mk.splitlines() if x.startswith(f"{build}/model/equilibria.h5:"))
    code = [p for p in rule.split() if p.endswith(".py")]
    assert code and all(Path(p).is_relative_to(bindir.parent) for p in code), rule
    assert any(p.endswith("valvectl/figures/steps/model.py") for p in code)


def test_docs_api_examples_run_with_the_installed_wheel(inst, tmp_path):
    """docs/api.md's blocks, in one script, by the wheel's interpreter, in a folder
    outside the checkout holding only sample_data/ and configs/ (issue 12)."""
    import re

    bindir, _work, env = inst
    probe = "import xarray, h5netcdf"
    if _run([bindir / "python", "-c", probe], cwd=tmp_path, env=env, check=False).returncode:
        pytest.skip("xarray/h5netcdf not installed beside the wheel")
    root = Path(__file__).resolve().parents[1]
    doc = (root / "docs" / "api.md").read_text()
    blocks = re.findall(r"^```python\n(.*?)^```", doc, flags=re.S | re.M)
    assert blocks
    for d in ("sample_data", "configs"):
        (tmp_path / d).symlink_to(root / d)
    (tmp_path / "out").mkdir()
    script = tmp_path / "api_walk.py"
    script.write_text("\n\n".join(blocks))
    r = _run([bindir / "python", script], cwd=tmp_path, env=env)
    assert "mL/s" in r.stdout and "mm^2" in r.stdout
    assert (tmp_path / "out" / "quicklook.png").stat().st_size > 5000
    assert (tmp_path / "out" / "sim.h5").exists() and (tmp_path / "out" / "rigid.h5").exists()
