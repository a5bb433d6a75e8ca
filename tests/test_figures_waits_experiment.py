"""The synthetic waiting-time experiment (Fig. 4c): generator, closure step, figure input.

Ground truth: the generator's drawn waiting times and distances (sample_data/waits/
trials.csv, or a fresh draw in the test), compared with what the real pipeline measures.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "configs" / "scenes" / "waits_experiment.toml"
WAITS = ROOT / "sample_data" / "waits"


def _cones(distances=None):
    from valvectl.config import load_cone
    from valvectl.sim.params import from_cone
    from valvectl.synth.waits import DEFAULT_DISTANCES, WaitsCone

    out = []
    for name, f in (
        ("a10", "configs/cone_alpha10.toml"),
        ("a20", "configs/cone_alpha20_fig4c.toml"),
    ):
        c = load_cone(ROOT / f)
        cp = from_cone(c)
        out.append(
            WaitsCone(
                name,
                cp.omega_per_s,
                cp.velocity_scale_mm_s,
                c.geometry.r_b_mm,
                c.geometry.alpha_deg,
                (distances or DEFAULT_DISTANCES)[name],
            )
        )
    return out


def _u0_star(des):
    from valvectl.sim.model import Params
    from valvectl.sim.threshold import u0_star

    return u0_star(Params(abar=des.abar, zeta=des.zeta, lam=des.lam), x_div=des.x_div)


@pytest.fixture(scope="module")
def step_out(tmp_path_factory):
    """The closure step run on the committed sample_data/waits (about 2 s)."""
    if not (WAITS / "trials.csv").is_file():
        pytest.skip("sample_data/waits is absent")
    from valvectl.figures.steps import run_step

    build = tmp_path_factory.mktemp("build")
    return run_step(SCENE, "closure", build=build)


def test_cones_have_the_papers_omegas():
    # the paper's Fig. 4c: omega = 2.66 and 6.45 /s; the cone files round r_o to 0.01 mm,
    # which moves omega by < 0.3 % (2 dr_o / r_o)
    om = {c.name: c.omega_per_s for c in _cones()}
    assert om["a10"] == pytest.approx(2.66, rel=3e-3)
    assert om["a20"] == pytest.approx(6.45, rel=3e-3)


def test_generator_uses_the_waits_scenes_model():
    # the synthetic trials must be drawn from the same oscillator as the model points
    from valvectl.figures.scenes import load_scene
    from valvectl.synth.waits import WaitsDesign

    w = load_scene(ROOT / "configs" / "scenes" / "waits.toml")
    d = WaitsDesign()
    assert (d.abar, d.zeta, d.lam, d.x_div) == (
        w.model.abar,
        w.model.zeta,
        w.model.lam,
        w.model.x_div,
    )
    assert (d.sigma, d.tau_c, d.dt, d.periods) == (w.noise.sigma, w.noise.tau_c, w.dt, w.periods)


def test_generator_is_deterministic_and_seeded():
    from valvectl.synth.waits import WaitsDesign, draw, render_trial

    des = dataclasses.replace(WaitsDesign(), trials_per_flow=1)
    cones = _cones({"a10": (0.2,), "a20": (0.8,)})
    us = _u0_star(des)
    a, b, c = draw(des, cones, us, 5), draw(des, cones, us, 5), draw(des, cones, us, 6)
    assert [t.to_dict() for t in a.trials] == [t.to_dict() for t in b.trials]
    assert [t.t_wait_tau for t in a.trials] != [t.t_wait_tau for t in c.trials]
    om = {k.name: k.omega_per_s for k in cones}
    for t in a.trials:
        ra = render_trial(t, a.paths[t.name], des, om[t.cone])
        rb = render_trial(t, b.paths[t.name], des, om[t.cone])
        np.testing.assert_array_equal(ra.frames, rb.frames)
        np.testing.assert_array_equal(ra.area_px2, rb.area_px2)


def test_fresh_draw_measured_within_one_frame(tmp_path):
    """A fresh seed (not the committed files): render, write AVI, detect the closure with
    the real pipeline and compare with the drawn time. Tolerance: the slit is drawn from
    the first frame at or after t_wait, so the measured closure (first frame with
    S < 0.1 S_ref) is late by 0 <= err < 1 frame interval; anything else is a bug (a
    missed or early detection, a wrong frame rate or time base)."""
    from valvectl.io.images import write_avi_mjpg
    from valvectl.synth.waits import WaitsDesign, draw, render_trial
    from valvectl.video.analyze import analyze
    from valvectl.video.sources import open_source

    des = dataclasses.replace(WaitsDesign(), trials_per_flow=2)
    cones = _cones({"a10": (0.05, 1.0), "a20": (0.1,)})
    dr = draw(des, cones, _u0_star(des), 11)
    om = {k.name: k.omega_per_s for k in cones}
    n_closed = 0
    for t in dr.trials:
        r = render_trial(t, dr.paths[t.name], des, om[t.cone])
        s = r.area_px2 / r.area_px2[0]
        if t.closure_frame >= 0:
            assert s[: t.closure_frame].min() > 0.2 and s[t.closure_frame :].max() < 0.07
        p = tmp_path / f"{t.name}.avi"
        write_avi_mjpg(p, r.frames, t.fps)
        with open_source(p) as src:
            res = analyze(src)
        if not math.isfinite(t.t_wait_s):
            assert math.isnan(res.closure.t_close)
            continue
        n_closed += 1
        err_frames = (res.closure.t_close - t.t_wait_s) * t.fps
        assert 0 <= err_frames < 1, (t.name, err_frames)
        assert res.closure.frame_close == t.closure_frame
        assert t.closure_frame >= des.min_frames  # >= 30 frames: resolved to <= 3.3 %
    assert n_closed >= 4


def test_step_matches_the_generators_truth(step_out):
    from valvectl.io.tables import read_csv_columns

    truth = read_csv_columns(WAITS / "trials.csv")
    with h5py.File(step_out) as f:
        g = f["experiment"]
        names = [n.decode() if isinstance(n, bytes) else n for n in g["trials"]["name"]]
        idx = [list(truth["name"]).index(n) for n in names]
        tw = truth["t_wait_s"][idx]
        fps = truth["fps"][idx]
        t_close = g["t_close"][()]
        closed = np.isfinite(tw)
        assert closed.sum() >= 12
        # within one frame, and never early (see test_fresh_draw_measured_within_one_frame)
        err = (t_close[closed] - tw[closed]) * fps[closed]
        assert np.all((err >= 0) & (err < 1)), err
        assert np.all(np.isnan(t_close[~closed]))  # never closed: NaN, not 0
        # d and U0 from the flow through the cone file = the generator's (same formula,
        # same rounded Q: equal to rounding, 1e-12)
        np.testing.assert_allclose(g["distance"][()], truth["distance"][idx], rtol=0, atol=1e-12)
        np.testing.assert_allclose(g["U0"][()], truth["U0"][idx], rtol=1e-12)
        np.testing.assert_allclose(
            g["omega_t_wait"][closed], g["omega"][closed] * t_close[closed], rtol=1e-12
        )
        np.testing.assert_allclose(f["truth/t_close_error_frames"][closed], err, atol=1e-9)


def test_step_datasets_and_units(step_out):
    want = {
        "distance": "1",
        "omega_t_wait": "1",
        "t_close": "s",
        "U0": "1",
        "flow_mL_s": "mL/s",
        "omega": "1/s",
        "fps": "1/s",
        "cone_index": "1",
        "frame_close": "1",
        "n_frames": "1",
    }
    with h5py.File(step_out) as f:
        g = f["experiment"]
        for k, u in want.items():
            assert g[k].attrs["units"] == u, k
            assert g[k].shape == (16,)
        for k in ("t_wait_s", "t_close_error", "distance"):
            assert "units" in f["truth"][k].attrs
        import json

        assert json.loads(f.attrs["config"])["step"] == "closure"  # provenance
        assert g.attrs["U0_star"] == pytest.approx(0.2936, abs=1e-4)
        assert g.attrs["synthetic"]
        # two cones, both in the figure
        assert sorted(set(g["cone_index"][()].tolist())) == [0, 1]


def test_closure_step_depends_on_its_own_code_only():
    from valvectl.figures.steps import STEPS

    pkg = ROOT / "valvectl"
    spec = STEPS[("waits_experiment", "closure")]
    code = {p.relative_to(pkg).as_posix() for p in spec.code_files()}
    assert "video/closure.py" in code and "sim/threshold.py" in code
    assert "figures/steps/waits_experiment.py" in code
    assert not any(c.startswith(("synth/", "bench/", "plotting/", "cli/")) for c in code)
