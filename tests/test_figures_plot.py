"""Plot functions on tiny artifacts give real (non-blank) PNGs of the paper size."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from valvectl.figures.registry import FIGURES, plot_figure

ROOT = Path(__file__).resolve().parents[1]
DPI = 60


def _check_png(path: Path, name: str):
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    w, h = FIGURES[name].size_in
    # savefig at a fixed dpi: the pixel size is the figure size times dpi (+-1 rounding)
    assert abs(img.shape[1] - w * DPI) <= 1 and abs(img.shape[0] - h * DPI) <= 1
    grey = img[..., :3].mean(axis=2)
    # a blank or single-colour image has ~0 variance; drawn axes, text and data give
    # clearly more than 1e-3 (measured ~0.02-0.05 for these figures)
    assert grey.var() > 1e-3
    assert (grey < 0.5).mean() > 0.002  # some dark ink (axes, labels, lines)


def test_saddle_node_figure_from_a_real_tiny_model_step(tmp_path):
    from valvectl.figures.steps import run_step

    scene = tmp_path / "model.toml"
    scene.write_text('kind = "model"\n[saddle_node]\nn = 41\n')
    run_step(scene, "equilibria", build=tmp_path / "build")
    out = plot_figure("figS_saddle_node", build=tmp_path / "build", out=tmp_path / "f", dpi=DPI)
    _check_png(out, "figS_saddle_node")


def test_x_model_figure_from_a_hand_made_artifact(tmp_path):
    d = tmp_path / "build" / "x_model"
    d.mkdir(parents=True)
    t = np.linspace(0, 40, 201)
    u0 = np.array([0.25, 0.3])
    x = np.stack([0.05 * (1 - np.exp(-t / 3)), np.where(t < 10, 0.1 * t, np.nan)])[:, None]
    with h5py.File(d / "paths.h5", "w") as f:
        g = f.create_group("paths")
        g["U0"] = u0
        g.attrs.update({"U0_star": 0.2936, "x_div": 1.0, "sigmas": "[0.1]"})
        s = g.create_group("sigma_0")
        s["t"], s["x"], s["t_wait"] = t, x, np.array([[np.inf], [10.0]])
    out = plot_figure("fig4b_x_model", build=tmp_path / "build", out=tmp_path / "f", dpi=DPI)
    _check_png(out, "fig4b_x_model")


def test_missing_artifact_is_a_data_error_and_no_png(tmp_path):
    from valvectl.errors import DataError

    with pytest.raises(DataError, match="missing artifact"):
        plot_figure("fig4c_waiting_times", build=tmp_path, out=tmp_path / "f", dpi=DPI)
    assert not (tmp_path / "f" / "fig4c_waiting_times.png").exists()


def test_detect_spikes_recovers_known_spikes_and_the_collapse():
    from valvectl.sensors.spikes import detect_spikes

    rng = np.random.default_rng(0)
    t = np.arange(0, 40, 0.04)
    q0, sig = 7.5, 0.5
    Q = np.where(t < 2, q0 * t / 2, q0)
    amps, times = [0.08, 0.16, 0.24], [8.0, 16.0, 24.0]
    for a, tc in zip(amps, times, strict=True):
        Q = Q + a * q0 * np.exp(-((t - tc) ** 2) / (2 * sig**2))
    Q = np.where(t > 24.3, 0.8, Q) + rng.normal(0, 0.15, t.size)
    r = detect_spikes(t, Q, spike_sigma_s=sig)
    assert r["collapsed"] and abs(r["t_collapse"] - 24.3) < 0.1
    # the matched filter averages ~40 samples: noise 0.15/7.5 -> ~0.005 in amplitude; the
    # cut last spike (taken at its highest smoothed value before the drop) is within 0.03
    np.testing.assert_allclose(r["amplitude"][:2], amps[:2], atol=0.015)
    assert abs(r["amplitude"][-1] - 0.24) < 0.03
    assert r["last"] == 2 and abs(r["Q0"] - q0) < 0.1


def test_spike_map_equals_the_simulators_spike_ensemble(tmp_path):
    """The Fig. 5 map (prescribed-noise kernel, one call per cell) gives the same waiting
    times as ``simulate_ensemble`` with ``noise="spike"`` (the same rk4 and stage times).
    Only rounding differs: the ensemble forms the amplitude as (Delta/U0) U0, the map uses
    Delta directly (1 ulp, measured ~5e-16 relative), hence rtol 1e-12."""
    from valvectl.figures.scenes import load_scene
    from valvectl.figures.steps.spikes import spike_map
    from valvectl.sim.spike import diverge_map

    p = tmp_path / "s.toml"
    p.write_text('kind = "spike_model"\nu0_over_star = [0.8]\ndelta_grid = [0.5]\nperiods = 6.0\n')
    sc = load_scene(p)
    us = 0.2936
    u0 = np.array([0.6, 0.8, 0.9]) * us
    d = np.array([0.3, 0.5, 0.7]) * us
    a = spike_map(u0, d, sc)
    b = np.array(
        [
            [
                diverge_map(
                    np.array([u]),
                    np.array([dd / u]),
                    sc.model.params(),
                    spike_t=sc.spike.t,
                    spike_width=sc.spike.width,
                    t_max=sc.t_max,
                    dt=sc.dt,
                    x_div=1.0,
                )[0, 0]
                for u in u0
            ]
            for dd in d
        ]
    )
    np.testing.assert_allclose(a, b, rtol=1e-12)
    assert np.isfinite(a).any() and not np.isfinite(a).all()
