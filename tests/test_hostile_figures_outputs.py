"""``figures step/report/makefile --out`` on a file they read (issue 16, item 2): refused
with exit 2 naming the path, the file untouched (they overwrote it, exit 0)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

SCENES = Path(__file__).resolve().parents[1] / "configs" / "scenes"


@pytest.fixture
def scenes(tmp_path):
    d = tmp_path / "scenes"
    d.mkdir()
    for n in ("model.toml", "waits.toml"):
        shutil.copy(SCENES / n, d / n)
    return d


def _refused(run_cli, target: Path, *args):
    before = target.read_bytes()
    code, _, err = run_cli(*args)
    assert code == 2, err
    assert "would overwrite the input" in err and str(target) in err
    assert target.read_bytes() == before


def test_step_out_on_its_own_scene_is_refused(run_cli, scenes, tmp_path):
    scene = scenes / "model.toml"
    _refused(run_cli, scene, "figures", "step", scene, "equilibria", "--build",
             tmp_path / "b", "--out", scene)


def test_fit_step_out_on_its_upstream_artifact_is_refused(run_cli, scenes, tmp_path):
    sim = tmp_path / "b" / "waits" / "sim.h5"
    sim.parent.mkdir(parents=True)
    sim.write_bytes(b"the simulation the fit reads")
    _refused(run_cli, sim, "figures", "step", scenes / "waits.toml", "fit", "--build",
             tmp_path / "b", "--out", sim)


def test_report_out_on_a_build_artifact_is_refused(run_cli, tmp_path):
    art = tmp_path / "b" / "model" / "equilibria.h5"
    art.parent.mkdir(parents=True)
    art.write_bytes(b"an artifact the report reads")
    _refused(run_cli, art, "figures", "report", "--build", tmp_path / "b", "--out", art)


def test_makefile_out_on_a_scene_is_refused(run_cli, scenes):
    _refused(run_cli, scenes / "waits.toml", "figures", "makefile", "--scenes", scenes,
             "--out", scenes / "waits.toml")
