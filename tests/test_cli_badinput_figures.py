"""Bad input to ``figures`` and ``bench``: exit 2 with a message instead of an empty
result; a failed step leaves no empty folder; messages name the final output."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "sample_data" / "logs" / "rig.toml"
LOG = ROOT / "sample_data" / "logs" / "rigid.log"
CONE = ROOT / "configs" / "cone_alpha20.toml"


def _scene(tmp_path: Path, log: Path) -> Path:
    p = tmp_path / "myscene.toml"
    p.write_text(f'kind = "pq"\ntitle = "test"\nlogs = ["{log}"]\nrig = "{RIG}"\ncone = "{CONE}"\n')
    return p


def test_report_on_a_missing_build_folder(invoke_cli, tmp_path):
    out = tmp_path / "R.md"
    code, _, err = invoke_cli(
        "figures", "report", "--build", tmp_path / "nonexistent", "--out", out
    )
    assert code == 2 and "nonexistent" in err and "--build" in err, err
    assert not out.exists()


def test_bench_only_empty_lists_the_sections(invoke_cli, tmp_path):
    from valvectl.cli.bench_cmds import SECTIONS

    out = tmp_path / "bench"
    for only in ("", " , "):
        code, _, err = invoke_cli("bench", "--only", only, "--out", out)
        assert code == 2 and "--only" in err, err
        assert all(s in err for s in SECTIONS), err
    code, _, err = invoke_cli("bench", "--only", "sim,,video", "--out", out)
    assert code == 2 and "--only" in err, err
    assert not out.exists()


def test_failed_step_leaves_no_empty_folder(invoke_cli, tmp_path):
    build = tmp_path / "build"
    scene = _scene(tmp_path, tmp_path / "missing.log")
    code, _, err = invoke_cli("figures", "step", scene, "sensors", "--build", build)
    assert code == 1 and "missing.log" in err, err
    assert not build.exists()  # neither build/myscene/ nor build/
    build.mkdir()
    (build / "keep.txt").write_text("x")
    code, _, err = invoke_cli("figures", "step", scene, "sensors", "--build", build)
    assert code == 1
    assert sorted(p.name for p in build.iterdir()) == ["keep.txt"]  # build/ kept


def test_step_messages_name_the_final_output(invoke_cli, tmp_path):
    build = tmp_path / "build"
    scene = _scene(tmp_path, LOG)
    code, _, err = invoke_cli("figures", "step", scene, "sensors", "--build", build)
    assert code == 0, err
    final = build / "myscene" / "sensors.h5"
    assert final.is_file()
    assert f"-> {final}\n" in err, err  # ingest's summary line
    assert ".tmp" not in err, err
