"""Batch ``analyze-video`` (many files, ``--out-dir``): same outputs as single runs, safe
output names, skip-on-rerun, a failing file does not stop the others."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from valvectl.errors import ConfigError
from valvectl.scale.batch_video import plan_outputs, safe_name

ROOT = Path(__file__).resolve().parents[1]
VIDEOS = ROOT / "sample_data" / "video"


@pytest.fixture
def inputs(tmp_path):
    src = tmp_path / "in"
    (src / "sub").mkdir(parents=True)
    for name in ("leaks.avi", "everted.avi"):
        if not (VIDEOS / name).is_file():
            pytest.skip("sample_data/video is absent")
        shutil.copy(VIDEOS / name, src / name)
    shutil.copy(VIDEOS / "leaks.avi", src / "sub" / "leaks.avi")  # same name, other folder
    shutil.copy(VIDEOS / "everted.avi", src / "../ odd;name$(x).avi")
    return [
        src / "leaks.avi",
        src / "everted.avi",
        src / "sub" / "leaks.avi",
        tmp_path / " odd;name$(x).avi",
    ]


def _arrays(p: Path) -> dict:
    out = {}
    with h5py.File(p) as f:
        f["video"].visititems(
            lambda k, o: out.__setitem__(k, o[:]) if isinstance(o, h5py.Dataset) else None
        )
        return out, f.attrs["config"]


def test_safe_names_stay_in_the_folder(tmp_path):
    assert safe_name("../../etc/passwd") == "passwd"
    assert safe_name("/abs/run 3;rm -rf.cine") == "run_3_rm_-rf"
    assert safe_name("..") not in ("", ".", "..")
    assert safe_name(".hidden.avi") == "hidden"
    assert safe_name("frames/") == "frames"
    items = plan_outputs(["a/x.avi", "b/x.avi", "../../y.tif", "frames_dir"], tmp_path / "o")
    outs = [Path(i.out) for i in items]
    assert len(set(outs)) == 4
    assert all(o.parent == (tmp_path / "o").resolve() for o in outs)
    with pytest.raises(ConfigError, match="twice"):
        plan_outputs(["a/x.avi", "a/x.avi"], tmp_path / "o")


def test_batch_equals_single_runs_and_rerun_skips(invoke_cli, tmp_path, inputs):
    out_dir = tmp_path / "out"
    code, _, err = invoke_cli("analyze-video", *inputs, "--out-dir", out_dir, "--workers", "2")
    assert code == 0, err
    outs = sorted(out_dir.iterdir())
    assert len(outs) == 4 and all(p.suffix == ".h5" and p.parent == out_dir for p in outs)
    assert (out_dir / "odd_name_x.h5").is_file()
    single = tmp_path / "single.h5"
    assert invoke_cli("analyze-video", inputs[1], "--out", single)[0] == 0
    a, cfg_a = _arrays(single)
    b, cfg_b = _arrays(out_dir / "everted.h5")
    assert cfg_a == cfg_b and a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])  # the same command ran: exact
    before = {p: p.stat().st_mtime_ns for p in outs}
    code, _, err = invoke_cli("analyze-video", *inputs, "--out-dir", out_dir, "--workers", "1")
    assert code == 0 and "4 skipped" in err
    assert {p: p.stat().st_mtime_ns for p in outs} == before
    # another option: every file is redone
    code, _, err = invoke_cli(
        "analyze-video", *inputs[:2], "--out-dir", out_dir, "--workers", "1", "--band-px", "4"
    )
    assert code == 0 and "2 analysed" in err


def test_a_bad_file_does_not_stop_the_batch(invoke_cli, tmp_path, inputs):
    bad = tmp_path / "broken.avi"
    bad.write_bytes(b"not a video at all")
    out_dir = tmp_path / "out"
    code, _, err = invoke_cli(
        "analyze-video", inputs[1], bad, "--out-dir", out_dir, "--workers", "1"
    )
    assert code == 1 and "1 of 2 file(s) failed" in err and "Traceback" not in err
    assert (out_dir / "everted.h5").is_file() and not (out_dir / "broken.h5").exists()
    assert not list(out_dir.glob(".*"))  # no temporaries left


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--out", "x.h5"], "not both"),
        (["--polarity", "purple"], "polarity"),
        (["--overlay", "qa.png"], "--overlay"),
    ],
)
def test_batch_option_errors(invoke_cli, tmp_path, inputs, args, needle):
    code, _, err = invoke_cli("analyze-video", *inputs[:2], "--out-dir", tmp_path / "o", *args)
    assert code == 2 and needle in err
    assert not (tmp_path / "o").exists()


def test_several_videos_need_out_dir(invoke_cli, tmp_path, inputs):
    code, _, err = invoke_cli("analyze-video", *inputs[:2], "--out", tmp_path / "x.h5")
    assert code == 2 and "--out-dir" in err


def test_batch_on_dask_equals_local(invoke_cli, tmp_path, inputs):
    pytest.importorskip("distributed")
    local, dask = tmp_path / "local", tmp_path / "dask"
    assert invoke_cli("analyze-video", *inputs[:2], "--out-dir", local, "--workers", "1")[0] == 0
    code, _, err = invoke_cli(
        "analyze-video",
        *inputs[:2],
        "--out-dir",
        dask,
        "--scheduler",
        "local-threads",
        "--workers",
        "2",
    )
    assert code == 0 and "2 analysed" in err, err
    for name in ("leaks.h5", "everted.h5"):
        a, _ = _arrays(local / name)
        b, _ = _arrays(dask / name)
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
