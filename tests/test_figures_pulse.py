"""fig6_pulsatile (issue 15): its scene parses, its steps write what the figure reads
(with units), the figure draws; the numbers match the core it calls."""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

SCENE = """
kind = "pulse"
amps = [0.1, 0.4]
cone = "{cone}"
omega_min = 0.3
omega_max = 4.0
n_omega = 3
[phase]
amp = 0.2
bpm = [70.0, 15.0]
u0_over_c = 0.98
n_runs = 200
"""


@pytest.fixture
def scene(tmp_path):
    p = tmp_path / "pulsatile.toml"
    p.write_text(SCENE.format(cone=ROOT / "configs" / "cone_alpha10.toml"))
    return p


def test_repository_scene_parses():
    from valvectl.figures.scenes import load_scene

    s = load_scene(ROOT / "configs" / "scenes" / "pulsatile.toml")
    assert s.kind == "pulse" and tuple(s.amps) == (0.1, 0.2, 0.4)


def test_bad_scene_is_a_config_error(tmp_path):
    from valvectl.errors import ConfigError
    from valvectl.figures.scenes import load_scene

    p = tmp_path / "s.toml"
    p.write_text('kind = "pulse"\namps = [1.2]\ncone = "x.toml"\n')
    with pytest.raises(ConfigError):
        load_scene(p)


def test_steps_and_figure(scene, tmp_path):
    from valvectl.figures.registry import plot_figure
    from valvectl.figures.steps import run_step
    from valvectl.sim import pulse
    from valvectl.sim.model import Params

    build = tmp_path / "build"
    build.mkdir()
    scan = run_step(scene, "scan", build=build)
    phase = run_step(scene, "phase", build=build)
    with h5py.File(scan) as f:
        g = f["pulse"]
        for k in ("amp", "omega", "U0_c", "monotone", "U0_c_over_U0_star"):
            assert g[k].attrs["units"] == "1"
        u0c = g["U0_c"][...]
        assert u0c.shape == (2, 3) and f.attrs["step"] == "scan"
        w = np.geomspace(0.3, 4.0, 3)
        ref, _ = pulse.critical_mean_flow(np.repeat([0.1, 0.4], 3), np.tile(w, 2), Params())
        assert np.array_equal(u0c.ravel(), ref)
        assert g.attrs["omega_per_s"] == pytest.approx(2.6638, rel=1e-4)
    with h5py.File(phase) as f:
        g = f["sim"]
        assert g["closure_phase"].attrs["units"] == "rad"
        cp = g["closure_phase"][...]
        assert cp.shape == (2, 200)
        ok = np.isfinite(cp)
        assert ok.mean() > 0.5 and np.all((cp[ok] >= 0) & (cp[ok] < 2 * math.pi))
        assert g["pulse_omega"][0] == pytest.approx(2 * math.pi * 70 / 60 / 2.66376, rel=1e-4)
    png = plot_figure("fig6_pulsatile", build=build, out=tmp_path / "fig")
    assert png.stat().st_size > 10_000
    from valvectl.report.pulse_section import section_lines

    text = "\n".join(section_lines(build))
    assert "not a result of the paper" in text and "| 0.4 |" in text
    assert "Not built" in "\n".join(section_lines(tmp_path / "nothing"))
