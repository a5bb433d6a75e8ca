"""``valvectl synth trials`` + ``valvectl identify`` end to end on videos, the trial
table's errors, the HDF5 output."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from valvectl.synth.trials import PRESETS

ROOT = Path(__file__).resolve().parents[1]
CONE = "configs/cone_alpha10.toml"


@pytest.fixture
def repo_root():
    return ROOT


@pytest.fixture(scope="module")
def trials_dir(tmp_path_factory):
    """A small synthetic experiment (6 trials x 110 frames, 72 px), written through the
    generator's own functions (the CLI command is tested below on the same code)."""
    from valvectl.config import load_cone
    from valvectl.io.atomic import write_text_atomic
    from valvectl.io.images import write_avi_mjpg
    from valvectl.synth.trials import draw, render, table_csv, truth_json

    out = tmp_path_factory.mktemp("trials")
    d = dataclasses.replace(
        PRESETS["sample"],
        fractions=(0.5, 0.7, 0.88, 1.1, 1.35, 1.6),
        n_frames=110,
        size_px=72,
        r0_px=22.0,
        tube_radius_px=34.0,
    )
    c = load_cone(ROOT / CONE)
    drawn = draw(d, c.geometry.r_b_mm, c.geometry.length_mm, seed=11)
    for tr, x in zip(drawn.trials, drawn.x_true, strict=True):
        write_avi_mjpg(
            out / f"{tr.name}.avi", render(tr, x, d).frames, d.fps, quality=d.jpeg_quality
        )
    write_text_atomic(out / "trials.csv", table_csv(drawn.trials))
    write_text_atomic(out / "truth.json", truth_json(drawn, CONE, 11))
    return out


def test_identify_end_to_end_json_and_h5(trials_dir, invoke_cli, repo_root, tmp_path):
    truth = json.loads((trials_dir / "truth.json").read_text())
    out = tmp_path / "ident.h5"
    code, stdout, stderr = invoke_cli(
        "identify",
        trials_dir / "trials.csv",
        "--cone",
        repo_root / CONE,
        "--json",
        "--bootstrap",
        "20",
        "--out",
        out,
        "--plot",
        tmp_path / "ident.png",
    )
    assert code == 0, stderr
    d = json.loads(stdout)
    for k in (
        "omega",
        "omega_lo",
        "omega_hi",
        "zeta",
        "zeta_lo",
        "zeta_hi",
        "lam",
        "lam_lo",
        "lam_hi",
        "abar",
        "abar_lo",
        "abar_hi",
        "U0_star",
        "U0_star_lo",
        "U0_star_hi",
        "Q_star_mL_s",
        "per_trial",
        "observation",
        "method",
    ):
        assert k in d, k
    assert d["observation"] == "sqrt" and not d["misfit"]
    assert (tmp_path / "ident.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    p = truth["parameters"]
    # 5 short trials (110 frames), 2 % flow noise: a coarse check (the accuracy
    # requirement is tested on simulator data, tests/test_fit_identify.py)
    assert d["omega"] == pytest.approx(p["omega"], rel=0.05)
    assert d["U0_star"] == pytest.approx(truth["U0_star"], rel=0.08)
    assert d["Q_star_mL_s"] == pytest.approx(truth["Q_star_mL_s"], rel=0.08)
    fps = truth["design"]["fps"]
    for pt, tt in zip(d["per_trial"], truth["trials"], strict=True):
        assert pt["U0"] == pytest.approx(tt["U0"] * p["omega"] / d["omega"], rel=1e-9)
        assert pt["closed"] == (tt["closure_frame"] >= 0)
        if pt["closed"]:
            # closure time from t0 within 2 frames of the frame the video closes in
            assert abs(pt["t_close_s"] - tt["closure_frame_t_s"]) <= 2 / fps + 1e-9
        else:
            assert pt["t_close_s"] is None and pt["x_final"] > 0
    with h5py.File(out) as f:
        assert "valvectl_version" in f.attrs and "config" in f.attrs

        def units(name, obj):
            if isinstance(obj, h5py.Dataset):
                assert "units" in obj.attrs, name

        f.visititems(units)
        assert f["identify/trials/000/t"].attrs["units"] == "s"
        assert f["identify/estimate"].shape == (4,)
        # the Kalman method's per-trial flow noises and the one-noise test's p-value
        sig = f["identify/sigma_trial"][()]
        assert sig.shape == (len(d["per_trial"]),)
        np.testing.assert_allclose(sig, d["sigma_trials"], rtol=1e-12)
        assert f["identify"].attrs["one_noise_p"] == pytest.approx(d["one_noise_p"])
    from valvectl.io.identify_h5 import read_identify

    r = read_identify(out)
    assert r["omega"] == pytest.approx(d["omega"])
    assert len(r["trials_data"]) == 6


def test_identify_reads_analyze_video_outputs(trials_dir, invoke_cli, repo_root, tmp_path):
    # the same trials through analyze-video HDF5 files: the same parameters
    rows = (trials_dir / "trials.csv").read_text().splitlines()
    lines = [rows[0]]
    for r in rows[1:3]:
        video, q, t0 = r.split(",")
        h5 = tmp_path / video.replace(".avi", ".h5")
        code, _, err = invoke_cli("analyze-video", trials_dir / video, "--out", h5)
        assert code == 0, err
        lines.append(f"{h5.name},{q},{t0}")
    for r in rows[3:]:
        video, q, t0 = r.split(",")
        lines.append(f"{trials_dir / video},{q},{t0}")
    (tmp_path / "t.csv").write_text("\n".join(lines) + "\n")
    code, so, err = invoke_cli(
        "identify", tmp_path / "t.csv", "--cone", repo_root / CONE, "--json", "--bootstrap", "0"
    )
    assert code == 0, err
    code2, so2, _ = invoke_cli(
        "identify",
        trials_dir / "trials.csv",
        "--cone",
        repo_root / CONE,
        "--json",
        "--bootstrap",
        "0",
    )
    a, b = json.loads(so), json.loads(so2)
    assert a["omega"] == pytest.approx(b["omega"], rel=1e-9)
    assert a["abar"] == pytest.approx(b["abar"], rel=1e-9)


def test_fixing_parameters(trials_dir, invoke_cli, repo_root):
    code, so, err = invoke_cli(
        "identify",
        trials_dir / "trials.csv",
        "--cone",
        repo_root / CONE,
        "--json",
        "--bootstrap",
        "0",
        "--abar-from-geometry",
        "--zeta",
        "0.28",
    )
    assert code == 0, err
    d = json.loads(so)
    assert d["abar_fixed"] and d["zeta_fixed"] and not d["omega_fixed"]
    assert d["abar"] == pytest.approx(d["abar_geometry"]) and d["zeta"] == 0.28


@pytest.mark.parametrize(
    "table, code_expected, words",
    [
        ("video,Q_mL_s,t0_s,comment\na.avi,1,0\n", 2, ["unknown column", "'comment'"]),
        ("video,t0_s\na.avi,0\n", 2, ["Q_mL_s", "sensors"]),
        ("video,Q_mL_s,t0_s\nmissing.avi,3,0.5\n", 1, ["line 2", "missing.avi"]),
        ("video,Q_mL_s,t0_s\na.avi,abc,0.5\n", 1, ["line 2", "Q_mL_s", "abc"]),
        ("video,Q_mL_s,t0_s\na.avi,-3,0\n", 1, ["line 2", "> 0"]),
        ("", 1, ["empty"]),
    ],
)
def test_bad_trial_tables(tmp_path, invoke_cli, repo_root, table, code_expected, words):
    p = tmp_path / "t.csv"
    p.write_text(table)
    code, so, err = invoke_cli("identify", p, "--cone", repo_root / CONE, "--json")
    assert code == code_expected, err
    assert so == "" and "Traceback" not in err
    assert str(p) in err
    for w in words:
        assert w in err, (w, err)


def test_empty_t0_needs_a_trigger(trials_dir, invoke_cli, repo_root, tmp_path):
    # an AVI has no pre-trigger frames and the row has no sensors: nothing gives t0
    video = (trials_dir / "trials.csv").read_text().splitlines()[1].split(",")[0]
    p = tmp_path / "t.csv"
    p.write_text(f"video,Q_mL_s,t0_s\n{trials_dir / video},3,\n")
    code, so, err = invoke_cli("identify", p, "--cone", repo_root / CONE)
    assert code == 1 and "line 2" in err and "t0_s" in err and video in err


def test_unreadable_video_names_row_and_file(tmp_path, invoke_cli, repo_root):
    bad = tmp_path / "broken.avi"
    bad.write_bytes(b"not a video at all" * 100)
    p = tmp_path / "t.csv"
    p.write_text("video,Q_mL_s,t0_s\nbroken.avi,3,0.5\n")
    out = tmp_path / "o.h5"
    code, so, err = invoke_cli("identify", p, "--cone", repo_root / CONE, "--out", out)
    assert code == 1 and "line 2" in err and "broken.avi" in err and "Traceback" not in err
    assert not out.exists()


def test_bad_options(trials_dir, invoke_cli, repo_root):
    code, _, err = invoke_cli(
        "identify",
        trials_dir / "trials.csv",
        "--cone",
        repo_root / CONE,
        "--omega",
        "2",
        "--omega-from-cone",
    )
    assert code == 2 and "--omega" in err
    code, _, err = invoke_cli(
        "identify", trials_dir / "trials.csv", "--cone", repo_root / CONE, "--observation", "cubic"
    )
    assert code == 2
    code, _, err = invoke_cli(
        "identify", trials_dir / "trials.csv", "--cone", repo_root / CONE, "--method", "mcmc"
    )
    assert code == 2 and "--method" in err
    code, _, err = invoke_cli(
        "identify", trials_dir / "trials.csv", "--cone", repo_root / CONE, "--gain-sd", "-1"
    )
    assert code == 2 and "--gain-sd" in err


def test_both_methods_on_the_same_videos(trials_dir, invoke_cli, repo_root):
    # the default (kalman) and the earlier wls + bootstrap on the same files: both cover
    # omega's truth coarsely; the JSON says which method and how the intervals were made
    truth = json.loads((trials_dir / "truth.json").read_text())
    out = {}
    for m, extra in (("kalman", ["--bootstrap", "0"]), ("wls", ["--bootstrap", "8"])):
        code, stdout, stderr = invoke_cli(
            "identify",
            trials_dir / "trials.csv",
            "--cone",
            repo_root / CONE,
            "--json",
            "--method",
            m,
            *extra,
        )
        assert code == 0, stderr
        out[m] = json.loads(stdout)
        assert out[m]["method"] == m
        assert out[m]["omega"] == pytest.approx(truth["parameters"]["omega"], rel=0.05)
    assert out["kalman"]["interval"].startswith("observed information")
    assert out["kalman"]["one_noise_p"] > 1e-3 and len(out["kalman"]["sigma_trials"]) == 6
    assert out["wls"]["interval"].startswith("basic bootstrap")


def test_synth_trials_cli_is_reproducible(tmp_path, invoke_cli, repo_root, monkeypatch):
    # a tiny design through the command itself: same seed, same bytes
    import valvectl.synth.trials as st

    tiny = dataclasses.replace(
        PRESETS["sample"],
        fractions=(0.6, 1.4),
        n_frames=30,
        size_px=64,
        r0_px=18.0,
        tube_radius_px=29.0,
    )
    monkeypatch.setitem(st.PRESETS, "sample", tiny)
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        code, _, err = invoke_cli(
            "synth", "trials", "--out", d, "--seed", "4", "--cone", repo_root / CONE
        )
        assert code == 0, err
    assert (a / "SHA256SUMS").read_text() == (b / "SHA256SUMS").read_text()
    head = (a / "trials.csv").read_text().splitlines()[0]
    assert head == "video,Q_mL_s,t0_s"
    truth = json.loads((a / "truth.json").read_text())
    assert len(truth["trials"]) == 2 and math.isclose(truth["parameters"]["omega"], 3.0)
    assert np.all(np.diff(truth["frame_t_s"]) > 0)


def _ingest_like(path, t, q):
    """A minimal ingest output (/sensors/t, /sensors/Q with units)."""
    with h5py.File(path, "w") as f:
        f.create_dataset("sensors/t", data=t).attrs["units"] = "s"
        f.create_dataset("sensors/Q", data=q).attrs["units"] = "mL/s"


def test_flows_from_sensors_with_and_without_t0(trials_dir, invoke_cli, repo_root, tmp_path):
    # each trial's flow from an ingest file on the camera's clock: Q = 0 before the
    # flow start, then the trial's flow with 2 % white meter noise. With t0_s given the
    # mean after t0 is used; with t0_s empty the start is found in Q (first sample above
    # half the final mean: within one sensor sample, 0.01 s, of the true t0)
    rows = (trials_dir / "trials.csv").read_text().splitlines()
    rng = np.random.default_rng(0)
    with_t0, without = [rows[0].replace("Q_mL_s", "sensors")], ["video,sensors,t0_s"]
    for j, r in enumerate(rows[1:]):
        video, q, t0 = r.split(",")
        ts = np.arange(0, 12.0, 0.01)
        qs = np.where(ts >= float(t0), float(q), 0.0) * (1 + 0.02 * rng.standard_normal(ts.size))
        _ingest_like(tmp_path / f"s{j}.h5", ts, qs)
        with_t0.append(f"{trials_dir / video},s{j}.h5,{t0}")
        without.append(f"{trials_dir / video},s{j}.h5,")
    (tmp_path / "a.csv").write_text("\n".join(with_t0) + "\n")
    (tmp_path / "b.csv").write_text("\n".join(without) + "\n")
    code, so, err = invoke_cli(
        "identify", tmp_path / "a.csv", "--cone", repo_root / CONE, "--json", "--bootstrap", "0"
    )
    assert code == 0, err
    a = json.loads(so)
    truth = json.loads((trials_dir / "truth.json").read_text())
    for p, tt in zip(a["per_trial"], truth["trials"], strict=True):
        # mean of 1150 samples with 2 % noise: 0.06 % s.e.
        assert p["Q_mL_s"] == pytest.approx(tt["flow_mL_s"], rel=3e-3)
    assert a["sigma"] == pytest.approx(0.02, rel=0.1)  # the meter's relative RMS
    assert not a["sigma_estimated"]
    code, so, err = invoke_cli(
        "identify", tmp_path / "b.csv", "--cone", repo_root / CONE, "--json", "--bootstrap", "0"
    )
    assert code == 0, err
    b = json.loads(so)
    for p, q in zip(b["per_trial"], a["per_trial"], strict=True):
        assert p["closed"] == q["closed"]
        if p["closed"]:
            assert p["t_close_s"] == pytest.approx(q["t_close_s"], abs=0.011)


def test_sensors_without_flow_is_a_data_error(trials_dir, invoke_cli, repo_root, tmp_path):
    video = (trials_dir / "trials.csv").read_text().splitlines()[1].split(",")[0]
    _ingest_like(tmp_path / "s.h5", np.arange(0, 5, 0.01), np.zeros(500))
    (tmp_path / "t.csv").write_text(f"video,sensors,t0_s\n{trials_dir / video},s.h5,\n")
    code, _, err = invoke_cli("identify", tmp_path / "t.csv", "--cone", repo_root / CONE)
    assert code == 1 and "line 2" in err and "s.h5" in err and "flow start" in err


def test_sample_data_trials_is_what_the_generator_makes():
    # sample_data/trials (make sample-data: seed 3, preset sample): the committed truth
    # is the generator's (a generator change must regenerate the sample), the table
    # names every video, and the files match SHA256SUMS
    import hashlib

    from valvectl.config import load_cone
    from valvectl.synth.trials import draw, table_csv, truth_json

    d = ROOT / "sample_data" / "trials"
    c = load_cone(ROOT / CONE)
    drawn = draw(PRESETS["sample"], c.geometry.r_b_mm, c.geometry.length_mm, seed=3)
    assert (d / "trials.csv").read_text() == table_csv(drawn.trials)
    assert json.loads((d / "truth.json").read_text()) == json.loads(truth_json(drawn, CONE, 3))
    for line in (d / "SHA256SUMS").read_text().splitlines():
        digest, name = line.split()
        assert hashlib.sha256((d / name).read_bytes()).hexdigest() == digest, name
    assert sum((d / n).stat().st_size for n in os.listdir(d)) < 1_000_000
