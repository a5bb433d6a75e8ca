"""Outputs never destroy inputs or earlier results: --out (or --overlay) naming an input
is refused, an unwritable or folder output path is a clear exit-2 error, and a failed
overlay leaves the earlier --out untouched (found by a QA pass that overwrote logs,
rig files, HDF5 inputs and videos with exit 0)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "sample_data" / "logs"
VIDEO = ROOT / "sample_data" / "video" / "leaks.avi"


def _digest(p: Path) -> bytes:
    return p.read_bytes()


@pytest.fixture
def logdir(tmp_path):
    d = tmp_path / "in put"  # a space in the path on purpose
    d.mkdir()
    shutil.copy(LOGS / "rigid.log", d / "r.log")
    shutil.copy(LOGS / "rig.toml", d / "rig.toml")
    return d


@pytest.mark.parametrize("target", ["r.log", "rig.toml", "./sub/../r.log"])
def test_ingest_refuses_an_output_that_is_one_of_its_inputs(invoke_cli, logdir, target):
    (logdir / "sub").mkdir()
    before = {p.name: _digest(p) for p in logdir.iterdir() if p.is_file()}
    out = logdir / target
    code, stdout, err = invoke_cli(
        "ingest", logdir / "r.log", "--rig", logdir / "rig.toml", "--out", out
    )
    assert code == 2, err
    assert "would overwrite the input" in err and "Traceback" not in err
    assert {p.name: _digest(p) for p in logdir.iterdir() if p.is_file()} == before


def test_fit_wait_refuses_to_overwrite_its_simulation(invoke_cli, tmp_path):
    sim = tmp_path / "s.h5"
    code, _, err = invoke_cli("simulate", "--u0", "0.3", "--n-runs", "20", "--out", sim)
    assert code == 0, err
    before = _digest(sim)
    code, _, err = invoke_cli("fit-wait", sim, "--out", sim)
    assert code == 2 and "would overwrite the input" in err
    assert _digest(sim) == before


def test_extract_refuses_to_overwrite_the_video(invoke_cli, tmp_path):
    v = tmp_path / "v.avi"
    shutil.copy(VIDEO, v)
    code, _, err = invoke_cli("extract", v, "--frames", "0:3", "--out", v)
    assert code == 2 and "would overwrite the input" in err
    assert _digest(v) == _digest(VIDEO)


def test_figures_step_refuses_an_output_that_is_an_input(invoke_cli, tmp_path):
    log = tmp_path / "rigid.log"
    shutil.copy(LOGS / "rigid.log", log)
    scene = tmp_path / "s.toml"
    text = (ROOT / "configs" / "scenes" / "pq_rigid.toml").read_text()
    text = text.replace('"sample_data/logs/rigid.log"', f'"{log}"')
    for rel in ("sample_data/logs/rig.toml", "configs/cone_rigid.toml"):
        text = text.replace(f'"{rel}"', f'"{ROOT / rel}"')
    scene.write_text(text)
    assert str(log) in scene.read_text()
    code, _, err = invoke_cli("figures", "step", scene, "sensors", "--out", log)
    assert code == 2, err
    assert "would overwrite the input" in err
    assert _digest(log) == _digest(LOGS / "rigid.log")


def test_analyze_video_overlay_may_not_overwrite_the_video_or_the_result(invoke_cli, tmp_path):
    v = tmp_path / "v.avi"
    shutil.copy(VIDEO, v)
    out = tmp_path / "o.h5"
    for overlay in (v, out):
        code, _, err = invoke_cli(
            "analyze-video", v, "--frames", "0:5", "--out", out, "--overlay", overlay
        )
        assert code == 2 and "--overlay" in err and "would overwrite" in err, err
    assert _digest(v) == _digest(VIDEO) and not out.exists()


def test_failed_overlay_leaves_the_earlier_result_untouched(invoke_cli, tmp_path):
    out = tmp_path / "o.h5"
    out.write_bytes(b"earlier result")
    blocker = tmp_path / "afile"
    blocker.write_text("a file where a folder is needed")
    code, _, err = invoke_cli(
        "analyze-video", VIDEO, "--frames", "0:5", "--out", out, "--overlay", blocker / "x.png"
    )
    assert code == 2, err
    assert "cannot write" in err and "internal error" not in err
    assert out.read_bytes() == b"earlier result"
    # and with a good overlay path both are written
    code, _, err = invoke_cli(
        "analyze-video", VIDEO, "--frames", "0:5", "--out", out, "--overlay", tmp_path / "x.png"
    )
    assert code == 0, err
    assert out.read_bytes()[:8] == b"\x89HDF\r\n\x1a\n"
    assert (tmp_path / "x.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("where", ["folder", "under_a_file", "empty"])
def test_unusable_output_path_is_a_clear_error(invoke_cli, logdir, where):
    out = {"folder": logdir, "under_a_file": logdir / "r.log" / "o.h5", "empty": ""}[where]
    code, _, err = invoke_cli(
        "ingest", logdir / "r.log", "--rig", logdir / "rig.toml", "--out", out
    )
    assert code == 2, err
    assert "internal error" not in err and "Traceback" not in err
    assert ("folder" in err) or ("cannot write" in err), err
    assert [p.name for p in logdir.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize(("opt", "val"), [("--mm-per-px", "inf"), ("--reference", "-1")])
def test_analyze_video_refuses_nonsense_options(invoke_cli, tmp_path, opt, val):
    out = tmp_path / "o.h5"
    code, _, err = invoke_cli("analyze-video", VIDEO, "--frames", "0:5", "--out", out, opt, val)
    assert code == 2 and opt in err and not out.exists()


def test_analyze_video_data_errors_name_the_file(invoke_cli, tmp_path):
    png = tmp_path / "flat.avi"
    # a valid AVI with featureless frames: no orifice to find
    import numpy as np

    from valvectl.io.images import write_avi_mjpg

    write_avi_mjpg(png, np.full((4, 64, 64), 128, np.uint8), 25.0)
    code, _, err = invoke_cli("analyze-video", png, "--out", tmp_path / "o.h5")
    assert code == 1 and str(png) in err and "orifice" in err


def test_synth_video_refuses_a_negative_seed_before_writing(invoke_cli, tmp_path):
    out = tmp_path / "sv"
    code, _, err = invoke_cli("synth", "video", "--out", out, "--seed", "-1", "--n-frames", "3")
    assert code == 2 and "--seed" in err and not out.exists()
