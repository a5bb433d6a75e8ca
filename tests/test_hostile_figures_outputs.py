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


def _refused(invoke_cli, target: Path, *args):
    before = target.read_bytes()
    code, _, err = invoke_cli(*args)
    assert code == 2, err
    assert "would overwrite the input" in err and str(target) in err
    assert target.read_bytes() == before


def test_step_out_on_its_own_scene_is_refused(invoke_cli, scenes, tmp_path):
    scene = scenes / "model.toml"
    _refused(
        invoke_cli,
        scene,
        "figures",
        "step",
        scene,
        "equilibria",
        "--build",
        tmp_path / "b",
        "--out",
        scene,
    )


def test_fit_step_out_on_its_upstream_artifact_is_refused(invoke_cli, scenes, tmp_path):
    sim = tmp_path / "b" / "waits" / "sim.h5"
    sim.parent.mkdir(parents=True)
    sim.write_bytes(b"the simulation the fit reads")
    _refused(
        invoke_cli,
        sim,
        "figures",
        "step",
        scenes / "waits.toml",
        "fit",
        "--build",
        tmp_path / "b",
        "--out",
        sim,
    )


def test_report_out_on_a_build_artifact_is_refused(invoke_cli, tmp_path):
    art = tmp_path / "b" / "model" / "equilibria.h5"
    art.parent.mkdir(parents=True)
    art.write_bytes(b"an artifact the report reads")
    _refused(invoke_cli, art, "figures", "report", "--build", tmp_path / "b", "--out", art)


def test_makefile_out_on_a_scene_is_refused(invoke_cli, scenes):
    _refused(
        invoke_cli,
        scenes / "waits.toml",
        "figures",
        "makefile",
        "--scenes",
        scenes,
        "--out",
        scenes / "waits.toml",
    )


# ------------------------------------------------- item 9: hostile artifacts and scenes
@pytest.fixture(scope="module")
def equilibria(tmp_path_factory):
    import contextlib
    import io

    from valvectl.cli._common import STATE
    from valvectl.cli.app import main

    b = tmp_path_factory.mktemp("build")
    with contextlib.redirect_stderr(io.StringIO()), pytest.raises(SystemExit) as exc:
        main(["-q", "figures", "step", str(SCENES / "model.toml"), "equilibria", "--build", str(b)])
    STATE.quiet = False
    assert exc.value.code in (0, None)
    return b


def _edited_build(src: Path, tmp_path: Path, edit) -> Path:
    import h5py

    b = tmp_path / "b"
    shutil.copytree(src, b)
    with h5py.File(b / "model" / "equilibria.h5", "r+") as f:
        edit(f)
    return b


def _all_nan(f):
    f["model/x_minus"][...] = float("nan")


def _wrong_shape(f):
    import numpy as np

    del f["model/x_plus"]
    f["model/x_plus"] = np.zeros((3, 4))


@pytest.mark.parametrize(
    "edit, needle",
    [(_all_nan, "/model/x_minus is all NaN"), (_wrong_shape, "cannot draw it")],
    ids=["nan", "shape"],
)
def test_figures_plot_on_a_damaged_artifact_is_one_line(
    invoke_cli, equilibria, tmp_path, edit, needle
):
    b = _edited_build(equilibria, tmp_path, edit)
    code, _, err = invoke_cli(
        "figures", "plot", "figS_saddle_node", "--build", b, "--out", tmp_path / "figs"
    )
    assert code == 1, err
    assert needle in err and "equilibria.h5" in err and "internal error" not in err
    assert not (tmp_path / "figs" / "figS_saddle_node.png").exists()
    code, _, err = invoke_cli(
        "figures", "plot", "figS_saddle_node", "--build", equilibria, "--out", tmp_path / "figs"
    )  # the intact artifact still plots
    assert code == 0, err


def test_scene_laminar_n_1e11_is_refused_naming_the_scene(invoke_cli, tmp_path):
    scene = tmp_path / "waits.toml"
    scene.write_text((SCENES / "waits.toml").read_text().replace("\nn = 60", "\nn = 100000000000"))
    assert "100000000000" in scene.read_text()
    code, _, err = invoke_cli("figures", "step", scene, "laminar", "--build", tmp_path / "b")
    assert code == 2 and str(scene) in err and "[laminar] n" in err, err


def test_scene_value_refused_by_the_app_layer_names_the_scene(invoke_cli, tmp_path):
    scene = tmp_path / "waits.toml"
    scene.write_text((SCENES / "waits.toml").read_text().replace("\ndt = 0.05", "\ndt = 5.0"))
    assert "dt = 5.0" in scene.read_text()
    code, _, err = invoke_cli("figures", "step", scene, "sim", "--build", tmp_path / "b")
    assert code == 2 and f"{scene}:step sim: " in err and "dt = 5 is too large" in err, err
    assert not (tmp_path / "b").exists()
