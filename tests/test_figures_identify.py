"""The identification in the figure pipeline (issue 14 item 6): scene kind ``identify``,
steps ``identify`` and ``band``, figures fig4ab_identified, figS_identify,
fig4ci_identified, and the REPRODUCTION.md rows — built once (module fixture) from
sample_data/trials with a small bootstrap, checked against the generator's truth
(sample_data/trials/truth.json) and independent computations (the cone formula,
the identified threshold)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from valvectl.errors import DataError
from valvectl.figures.scenes import load_scene, resolve, scene_files

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "configs" / "scenes" / "identify.toml"
TRUTH = json.loads((ROOT / "sample_data" / "trials" / "truth.json").read_text())

_RUN = """
import json, sys
from valvectl.figures.steps import run_step
run_step({scene!r}, {step!r}, build={build!r})
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] == "valvectl")))
"""


def _run_step(scene: Path, step: str, build: Path, cwd: Path) -> set[Path]:
    """Run the step in a fresh interpreter; the source files of the modules it loaded."""
    from valvectl.figures.codedeps import module_file

    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run(
        [sys.executable, "-c", _RUN.format(scene=str(scene), step=step, build=str(build))],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    mods = json.loads(r.stdout.strip().splitlines()[-1])
    return {module_file(m) for m in mods} - {None}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """build/identify/{identify,band}.h5 from the committed trials with a small bootstrap
    (B = 16) and band (300 runs at 4 distances); scene root: the repository."""
    d = tmp_path_factory.mktemp("ident")
    text = SCENE.read_text().replace('root = "../.."', f"root = {json.dumps(str(ROOT))}")
    text = text.replace("n_boot = 60", "n_boot = 16").replace("n_runs = 2000", "n_runs = 300")
    text = text.replace(
        "distances = [0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.8, 1.5]",
        "distances = [0.02, 0.1, 0.4, 1.0]",
    )
    scene = d / "identify.toml"
    scene.write_text(text)
    build = d / "build"
    used = {s: _run_step(scene, s, build, d) for s in ("identify", "band")}
    return {"scene": scene, "build": build, "used": used, "dir": d}


def test_committed_scene_names_the_table_cone_truth_and_every_video():
    sc = load_scene(SCENE)
    files = scene_files(sc, SCENE)
    for f in files:
        assert resolve(SCENE, f).is_file(), f
    videos = sorted(f for f in files if f.endswith(".avi"))
    assert videos == sorted(f"sample_data/trials/{t['name']}.avi" for t in TRUTH["trials"])
    assert {
        "sample_data/trials/trials.csv",
        "configs/cone_alpha10.toml",
        "sample_data/trials/truth.json",
    } <= set(scene_files(sc))


def test_steps_load_only_their_prerequisites(built):
    from valvectl.figures.steps import STEPS

    for step, used in built["used"].items():
        code = set(STEPS[("identify", step)].code_files())
        assert used and used - code == set(), step


def test_identify_step_writes_the_command_layout_with_scene_attributes(built):
    from valvectl.io.identify_h5 import read_identify

    p = built["build"] / "identify" / "identify.h5"
    with h5py.File(p, "r") as f:
        a = dict(f.attrs)
        assert a["step"] == "identify" and a["scene_file"] == str(built["scene"])
        assert json.loads(a["scene"])["fit"]["n_boot"] == 16
        truth = json.loads(a["truth"])
        for k in ("estimate", "lo", "hi", "U0", "t_close", "rms"):
            assert "units" in f["identify"][k].attrs, k
    assert truth["omega"] == TRUTH["parameters"]["omega"]
    ident = read_identify(p)
    # against the generator's truth (the accuracy targets, one seed)
    assert ident["omega"] == pytest.approx(3.0, rel=0.03)
    for k in ("zeta", "lam", "abar"):
        assert ident[k] == pytest.approx(TRUTH["parameters"][k], rel=0.10), k
    assert ident["U0_star"] == pytest.approx(TRUTH["U0_star"], rel=0.04)
    assert len(ident["bootstrap"]["omega"]) == 16
    # closure times: the truth's first closed frames
    meas = {Path(p["video"]).stem: p["t_close_s"] for p in ident["per_trial"]}
    for t in TRUTH["trials"]:
        if t["closure_frame_t_s"] is None:
            assert meas[t["name"]] is None
        else:
            assert abs(meas[t["name"]] - t["closure_frame_t_s"]) <= 2 / 10.0 + 1e-9


def test_band_step_is_the_identified_model_with_the_measured_noise(built):
    from valvectl.io.identify_h5 import read_identify

    ident = read_identify(built["build"] / "identify" / "identify.h5")
    with h5py.File(built["build"] / "identify" / "band.h5", "r") as f:
        a = dict(f["sim"].attrs)
        u0 = f["sim/U0"][()]
        tw = f["sim/t_wait"][()]
        assert dict(f.attrs)["step"] == "band"
    d = np.array([0.02, 0.1, 0.4, 1.0])
    np.testing.assert_allclose(u0, ident["U0_star"] * (1 + d), rtol=1e-12)
    assert a["sigma"] == pytest.approx(ident["sigma"], rel=1e-12)
    assert a["tau_c"] == pytest.approx(ident["omega"] * 0.5, rel=1e-12)
    assert a["zeta"] == pytest.approx(ident["zeta"]) and a["abar"] == pytest.approx(ident["abar"])
    assert a["x_div"] == pytest.approx(1 - math.sqrt(0.1))  # S = 0.1 S_ref
    assert tw.shape == (4, 300)
    # waiting times fall with the distance (medians, every run past U0* diverges)
    med = np.median(tw, axis=1)
    assert np.all(np.diff(med) < 0)
    # parameter interval of each trial's closure time: ordered, finite for the trials
    # that close, and its median within two frames of the truth's closure time
    lo, me, hi = (np.asarray(a[f"trial_t_close_param_{k}_s"]) for k in ("lo", "med", "hi"))
    closing = [i for i, t in enumerate(TRUTH["trials"]) if t["t_close_s"] is not None]
    assert closing == [3, 4, 5]
    for i in closing:
        assert lo[i] <= me[i] <= hi[i] < np.inf
        assert abs(me[i] - TRUTH["trials"][i]["t_close_s"]) <= 0.2
    assert np.all(np.isinf(hi[:2]))  # 0.5 and 0.75 U0*: no replicate closes


def test_report_rows_are_read_from_the_built_artifact(built):
    from valvectl.io.identify_h5 import read_identify
    from valvectl.report.reproduction import collect, render
    from valvectl.sim.params import from_cone

    rows = {r.key: r for r in collect(built["build"])}
    ident = read_identify(built["build"] / "identify" / "identify.h5")
    par = TRUTH["parameters"]
    for k, t in (
        ("omega", par["omega"]),
        ("zeta", par["zeta"]),
        ("lam", par["lam"]),
        ("abar", par["abar"]),
        ("U0_star", TRUTH["U0_star"]),
    ):
        r = rows[f"ident_{k}"]
        assert r.ours == ident[k] and r.paper_value == pytest.approx(t)
        cov = ident[f"{k}_lo"] <= t <= ident[f"{k}_hi"]
        assert ("covers the truth" in r.ours_text) == cov
        assert ("does NOT cover" in r.ours_text) == (not cov)
    from valvectl.config import load_cone

    wf = from_cone(load_cone(ROOT / "configs" / "cone_alpha10.toml")).omega_per_s
    r = rows["ident_omega_formula"]
    assert r.paper_value == pytest.approx(wf, rel=1e-9) and r.ours == ident["omega"]
    assert r.status.startswith("differs")  # truth 3.0 /s vs formula 2.664 /s
    assert rows["ident_t_close"].verdict == "within 2 frames"
    b = rows["ident_fig4c_band"]
    assert b.ours is not None and 0 <= b.ours <= 1 and "closing trials" in b.ours_text
    text = render(list(rows.values()))
    assert "## Identification from trial videos" in text
    # without the artifacts: the rows say so
    empty = {r.key: r for r in collect(built["dir"] / "nothing")}
    assert empty["ident_omega"].status == "not built"


@pytest.mark.parametrize("name", ["fig4ab_identified", "figS_identify", "fig4ci_identified"])
def test_identification_figures_render_from_the_artifacts(built, name):
    import matplotlib.image

    from valvectl.figures.registry import plot_figure

    out = plot_figure(name, build=built["build"], out=built["dir"] / "figs", dpi=50)
    img = matplotlib.image.imread(out)
    assert img.ndim == 3 and img.shape[0] > 50 and img.shape[1] > 50
    assert img[..., :3].std() > 0.05  # not a blank canvas


def test_fig4ci_points_are_the_trials_closures_on_the_identified_axes(built):
    from valvectl.figures.identify_figure import band_points
    from valvectl.io.artifacts import Artifacts
    from valvectl.io.identify_h5 import read_identify

    ident = read_identify(built["build"] / "identify" / "identify.h5")
    with Artifacts(built["build"]) as art:
        model, pts = band_points(art)
    w, us = ident["omega"], ident["U0_star"]
    for p, d, t in zip(ident["per_trial"], pts["distance"], pts["omega_t_wait"], strict=True):
        assert d == pytest.approx(p["U0"] / us - 1)
        assert np.isnan(t) if p["t_close_s"] is None else t == pytest.approx(w * p["t_close_s"])
    assert pts["omega_frame"] == pytest.approx(w * 0.1, rel=1e-6)  # 10 frames/s


def test_figure_aliases_are_unique_and_the_new_ones_exist():
    from valvectl.figures.makefile import alias
    from valvectl.figures.registry import FIGURES

    al = [alias(n) for n in FIGURES]
    assert len(set(al)) == len(al)
    assert {"fig4ab", "fig4ci", "figS_identify"} <= set(al)


def test_make_rules_for_the_identify_scene(tmp_path, monkeypatch):
    from valvectl.figures.makefile import rules

    monkeypatch.chdir(ROOT)
    text = rules()
    line = next(s for s in text.splitlines() if s.startswith("build/identify/identify.h5:"))
    for t in TRUTH["trials"]:
        assert f"sample_data/trials/{t['name']}.avi" in line
    assert "valvectl/figures/steps/identify.py" in line
    band = next(s for s in text.splitlines() if s.startswith("build/identify/band.h5:"))
    assert "build/identify/identify.h5" in band
    png = next(s for s in text.splitlines() if s.startswith("figures/fig4ab_identified.png:"))
    assert "valvectl/figures/identify_figure.py" in png
    other = next(s for s in text.splitlines() if s.startswith("figures/fig4b_x_model.png:"))
    assert "identify_figure.py" not in other  # restyling it replots its own figures


def test_truth_reader_errors_name_the_file(tmp_path):
    from valvectl.io.trials_truth import read_trials_truth

    with pytest.raises(DataError, match="not found"):
        read_trials_truth(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(DataError, match="cannot read"):
        read_trials_truth(bad)
    bad.write_text('{"parameters": {}}')
    with pytest.raises(DataError, match="not a synth trials truth"):
        read_trials_truth(bad)
