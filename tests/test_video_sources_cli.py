"""``video-info`` and ``extract`` per the contract (JSON keys, exact frames, atomic output)."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from valvectl.io.cine_writer import write_cine

KEYS = {
    "n_frames",
    "width",
    "height",
    "bit_depth",
    "fps_nominal",
    "fps_measured",
    "first_frame_number",
    "format",
}


@pytest.fixture
def cine12(tmp_path):
    rng = np.random.default_rng(7)
    frames = rng.integers(0, 4096, size=(20, 12, 16)).astype(np.uint16)
    trigger = 1.7e9
    times = (np.arange(20) - 8) / 9000.0  # header says 90000 (decimated)
    p = write_cine(
        tmp_path / "run.cine",
        frames,
        packed=12,
        first_image_no=-8,
        frame_rate=90000,
        times=times,
        trigger_time=trigger,
    )
    return p, frames


def test_video_info_json(invoke_cli, cine12):
    p, _ = cine12
    code, out, err = invoke_cli("video-info", p, "--json")
    assert code == 0, err
    rec = json.loads(out)
    assert set(rec) == KEYS
    assert rec["n_frames"] == 20 and (rec["width"], rec["height"]) == (16, 12)
    assert rec["bit_depth"] == 12 and rec["format"] == "cine"
    assert rec["first_frame_number"] == -8
    assert rec["fps_nominal"] == 90000.0
    assert rec["fps_measured"] == pytest.approx(9000.0, rel=1e-6)  # 2**-32 s rounding


def test_video_info_human_goes_to_stderr(invoke_cli, cine12):
    code, out, err = invoke_cli("video-info", cine12[0])
    assert code == 0 and out == "" and "n_frames" in err


def test_extract_selected_frames_exactly(invoke_cli, cine12, tmp_path):
    p, frames = cine12
    out = tmp_path / "x.h5"
    code, _, err = invoke_cli("extract", p, "--out", out, "--frames", "2:17:5")
    assert code == 0, err
    with h5py.File(out, "r") as f:
        np.testing.assert_array_equal(f["frames"][()], frames[2:17:5])
        assert f["frames"].dtype == np.uint16 and f["frames"].attrs["units"] == "1"
        np.testing.assert_array_equal(f["frame_number"][()], [-6, -1, 4])
        # t = 0 at frame number 0 (the trigger); 32.32 rounding: 2**-32 s
        np.testing.assert_allclose(f["t"][()], np.array([-6, -1, 4]) / 9000.0, atol=1e-9)
        assert f["t"].attrs["units"] == "s"
        assert f.attrs["command"].startswith("valvectl")
        assert str(p) in f.attrs["inputs"]


def test_extract_real_cine_matches_pims(invoke_cli, shared_dir, tmp_path):
    pims = pytest.importorskip("pims")
    p = shared_dir / "data" / "cine" / "pims_cine_legacy.cine"
    out = tmp_path / "legacy.h5"
    code, _, err = invoke_cli("extract", p, "--out", out, "--frames", "-10::3")
    assert code == 0, err
    ref = pims.Cine(str(p))
    with h5py.File(out, "r") as f:
        np.testing.assert_array_equal(f["frame_number"][()], -7722 + np.arange(87, 97, 3))
        for k, pos in enumerate(range(87, 97, 3)):
            np.testing.assert_array_equal(f["frames"][k], np.asarray(ref.get_frame(pos)))
    ref.close()


def test_extract_errors_leave_no_output(invoke_cli, tmp_path, cine12):
    out = tmp_path / "o.h5"
    code, _, err = invoke_cli("extract", tmp_path / "missing.cine", "--out", out)
    assert code == 1 and "not found" in err and "Traceback" not in err
    bad = tmp_path / "bad.cine"
    bad.write_bytes(cine12[0].read_bytes()[:5000])  # truncated
    code, _, err = invoke_cli("extract", bad, "--out", out)
    assert code == 1 and str(bad) in err and "Traceback" not in err
    code, _, err = invoke_cli("extract", cine12[0], "--out", out, "--frames", "50:60")
    assert code == 2 and "selects no frames" in err
    code, _, err = invoke_cli("extract", cine12[0], "--out", out, "--frames", "a:b")
    assert code == 2
    assert not out.exists()
    assert not list(tmp_path.glob(".o.h5.*"))  # no temporary left behind


def test_video_info_avi_and_tiff(invoke_cli, tmp_path):
    import cv2
    import tifffile

    g = np.full((64, 48), 100, np.uint8)
    p = tmp_path / "v.avi"
    vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 300.0, (48, 64), isColor=False)
    for _ in range(17):
        vw.write(g)
    vw.release()
    code, out, err = invoke_cli("video-info", p, "--json")
    assert code == 0, err
    rec = json.loads(out)
    assert (rec["n_frames"], rec["width"], rec["height"]) == (17, 48, 64)
    assert rec["format"] == "avi" and rec["fps_nominal"] == rec["fps_measured"] == 300.0
    t = tmp_path / "s.tif"
    tifffile.imwrite(t, np.zeros((5, 8, 8), np.uint16), photometric="minisblack")
    code, out, err = invoke_cli("video-info", t, "--json")
    rec = json.loads(out)
    assert code == 0 and rec["n_frames"] == 5 and rec["bit_depth"] == 16
    assert rec["fps_nominal"] is None and rec["fps_measured"] is None  # unknown, valid JSON
