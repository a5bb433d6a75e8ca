"""The SI Fréchet figure's scene under the quenched reading (configs/scenes/waits_quenched.toml)
and its REPRODUCTION.md rows beside the OU reading's."""

from __future__ import annotations

from pathlib import Path

import h5py
import pytest

from valvectl.errors import ConfigError
from valvectl.figures.scenes import load_scene, scene_from_mapping
from valvectl.figures.steps.waits import _noise_kwargs
from valvectl.report.reproduction import collect

ROOT = Path(__file__).resolve().parents[1]


def test_the_quenched_scene_says_its_reading_and_the_ou_scene_keeps_its_own():
    q = load_scene(ROOT / "configs/scenes/waits_quenched.toml")
    assert q.noise.kind == "quenched" and q.noise.sigma == 0.1 and q.model.x_div == 10.0
    assert q.likelihood == "diverged" and q.fit_d_max == 0.5
    assert _noise_kwargs(q.noise) == {"noise": "quenched", "sigma": 0.1, "tau_c": 1.33}
    ou = load_scene(ROOT / "configs/scenes/waits.toml")
    assert ou.noise.kind == "ou" and ou.likelihood == "censored"
    assert _noise_kwargs(ou.noise)["noise"] == "ou"
    text = (ROOT / "configs/scenes/waits_quenched.toml").read_text()
    assert "inferred, not stated by the paper" in text
    for name in ("waits", "x_model", "xt_noise", "spike_model"):
        assert "Reading of the noise" in (ROOT / f"configs/scenes/{name}.toml").read_text()


def test_quenched_ou_scene_needs_its_second_amplitude():
    base = {"kind": "waits", "distances": [0.01, 0.1]}
    sc = scene_from_mapping(
        {**base, "noise": {"kind": "quenched+ou", "sigma": 0.1, "sigma_ou": 0.02}}
    )
    kw = _noise_kwargs(sc.noise)
    assert kw["sigma_ou"] == 0.02 and kw["tau_c"] == 1.33 and kw["noise"] == "quenched+ou"
    with pytest.raises(ConfigError):
        scene_from_mapping({**base, "noise": {"kind": "quenched+ou", "sigma": 0.1}})
    with pytest.raises(ConfigError):
        scene_from_mapping({**base, "likelihood": "complete"})


def test_report_has_both_readings(tmp_path):
    for scene, a_star in (("waits", 1.8), ("waits_quenched", 5.32)):
        p = tmp_path / scene / "fit.h5"
        p.parent.mkdir(parents=True)
        with h5py.File(p, "w") as f:
            g = f.create_group("fit")
            for k, v in {
                "a_star": a_star,
                "a_star_lo": a_star - 0.1,
                "a_star_hi": a_star + 0.1,
                "p": 1.4,
                "p_lo": 1.2,
                "p_hi": 1.6,
                "chi2_red": 0.5,
                "a_star_p15": a_star,
                "a_star_p15_lo": a_star,
                "a_star_p15_hi": a_star,
            }.items():
                g.attrs[k] = v
    rows = {r.key: r for r in collect(tmp_path)}
    assert rows["a_star"].ours == 1.8 and rows["a_star"].status.startswith("differs")
    assert rows["a_star_quenched"].ours == 5.32
    assert rows["a_star_quenched"].status.startswith("matches")
    assert "inferred, not stated" in rows["a_star_quenched"].note
    assert "OU reading" in rows["a_star"].quantity
