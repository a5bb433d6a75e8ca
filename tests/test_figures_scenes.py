"""Scene files: every committed scene validates; bad keys name the file and the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from valvectl.errors import ConfigError
from valvectl.figures.scenes import load_scene, resolve, scene_files, scene_root

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted((ROOT / "configs" / "scenes").glob("*.toml"))


def test_there_are_scenes():
    assert len(SCENES) >= 10


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_committed_scene_loads_and_its_input_files_exist(path):
    sc = load_scene(path)
    for f in scene_files(sc):
        assert resolve(path, f).is_file(), f"{path.name}: {f} missing"


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, key",
    [
        ('kind = "waits"\ndistances = [0.1]\nn_run = 5\n', "n_run"),
        ('kind = "waits"\ndistances = [0.1]\n[model]\nlambda = 0.3\n', "model.lambda"),
        ('kind = "pq"\nlogs = ["a"]\nrig = "r"\ncone = "c"\nseide = "x"\n', "seide"),
        (
            'kind = "video_set"\n[[runs]]\nname = "a"\nvideo = "v.avi"\nflow_mL_s = 1.0\nfps = 3\n',
            "runs[0].fps",
        ),
    ],
)
def test_unknown_key_is_a_config_error_naming_file_and_key(tmp_path, text, key):
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as ei:
        load_scene(p)
    msg = ei.value.format()
    assert str(p) in msg
    assert f"'{key}'" in msg


def test_wrong_type_and_unknown_kind_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="n_runs"):
        load_scene(_write(tmp_path, 'kind = "waits"\ndistances = [0.1]\nn_runs = "many"\n'))
    with pytest.raises(ConfigError, match="kind"):
        load_scene(_write(tmp_path, 'kind = "movie"\n'))
    with pytest.raises(ConfigError, match="exactly one of video"):
        load_scene(_write(tmp_path, 'kind = "video_set"\n[[runs]]\nname = "a"\nflow_mL_s = 1.0\n'))


def test_scene_objects_are_frozen():
    sc = load_scene(ROOT / "configs" / "scenes" / "waits.toml")
    with pytest.raises(AttributeError):
        sc.n_runs = 3  # type: ignore[misc]


def test_relative_paths_are_anchored_at_the_scenes_root():
    # the committed scenes say root = "../..": the repository
    p = ROOT / "configs" / "scenes" / "pq_rigid.toml"
    assert scene_root(p) == ROOT
    assert resolve(p, "sample_data/logs/rigid.log") == ROOT / "sample_data/logs/rigid.log"
    assert resolve(p, "/abs/x.log") == Path("/abs/x.log")


def test_without_root_paths_are_relative_to_the_scene_file_and_no_checkout_is_assumed(tmp_path):
    # no pyproject.toml is looked for: a scene anywhere works the same
    (tmp_path / "pyproject.toml").write_text("")
    d = tmp_path / "a" / "b"
    d.mkdir(parents=True)
    p = _write(d, 'kind = "pq"\nlogs = ["x.log"]\nrig = "r.toml"\ncone = "c.toml"\n')
    assert load_scene(p).root == ""
    assert resolve(p, "x.log") == d / "x.log"
    p.write_text('kind = "pq"\nroot = ".."\nlogs = ["x.log"]\nrig = "r"\ncone = "c"\n')
    assert load_scene(p).root == ".."
    assert resolve(p, "x.log") == tmp_path / "a" / "x.log"
    p.write_text('kind = "pq"\nroot = 3\nlogs = ["x.log"]\nrig = "r"\ncone = "c"\n')
    with pytest.raises(ConfigError, match="root"):
        load_scene(p)
    with pytest.raises(ConfigError, match="root"):
        resolve(p, "x.log")


def test_step_with_a_bad_scene_exits_2_and_writes_nothing(tmp_path, invoke_cli):
    p = _write(tmp_path, 'kind = "model"\ncolour = "red"\n')
    code, out, err = invoke_cli("figures", "step", p, "equilibria", "--build", tmp_path / "b")
    assert code == 2
    assert "colour" in err and str(p) in err
    assert not (tmp_path / "b").exists()


def test_unknown_step_is_a_config_error(tmp_path, invoke_cli):
    code, _, err = invoke_cli(
        "figures", "step", ROOT / "configs/scenes/model.toml", "nope", "--build", tmp_path
    )
    assert code == 2 and "equilibria" in err


def test_command_step_output_carries_the_scene_provenance(tmp_path):
    import h5py

    from valvectl.figures.steps import run_step
    from valvectl.provenance import sha256_file

    scene = ROOT / "configs" / "scenes" / "pq_rigid.toml"
    out = run_step(scene, "sensors", build=tmp_path)
    assert out == tmp_path / "pq_rigid" / "sensors.h5"
    assert [p.name for p in out.parent.iterdir()] == ["sensors.h5"]  # no temporaries left
    with h5py.File(out) as f:
        assert f.attrs["scene_sha256"] == sha256_file(scene)
        assert f.attrs["step"] == "sensors"
        assert "valvectl_version" in f.attrs and "inputs" in f.attrs
        assert f["sensors/t"].attrs["units"] == "s"


def test_direct_step_output_carries_the_same_scene_attributes(tmp_path):
    # steps that write their own HDF5 (not wrapping a command) get the same root
    # attributes as the wrapped ones (docs/figures.md)
    import json

    import h5py

    from valvectl.figures.steps import run_step
    from valvectl.provenance import sha256_file

    scene = ROOT / "configs" / "scenes" / "model.toml"
    out = run_step(scene, "phase", build=tmp_path)
    with h5py.File(out) as f:
        assert f.attrs["scene_sha256"] == sha256_file(scene)
        assert f.attrs["step"] == "phase"
        assert f.attrs["scene_file"] == str(scene)
        assert json.loads(f.attrs["scene"])["kind"] == "model"
        assert "valvectl_version" in f.attrs and "inputs" in f.attrs


def test_list_json_names_the_fifteen_figures(invoke_cli):
    import json

    code, out, _ = invoke_cli("figures", "list", "--json")
    assert code == 0 and len(json.loads(out)) == 19  # 15 of the paper + fig6 + 3 identify
