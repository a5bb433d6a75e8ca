"""Plotting functions of the Fréchet figures draw on the given Axes and return it."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.stats import invweibull  # noqa: E402

from valvectl.fit.frechet import fit_waiting_times  # noqa: E402
from valvectl.plotting import frechet as pf  # noqa: E402


def _result():
    rng = np.random.default_rng(0)
    d = np.array([-0.02, 0.02, 0.05, 0.1, 0.2, 0.4])  # one point below threshold
    a, s = 5.6 + 20 * np.abs(d) ** 1.5, 30 / (1 + 5 * np.abs(d))
    tw = np.array(
        [
            invweibull(c=ai, scale=si).rvs(size=400, random_state=rng)
            for ai, si in zip(a, s, strict=True)
        ]
    )
    t_max = 33.0
    tw[tw > t_max] = np.inf
    tw[0, :300] = np.inf  # mostly censored row: its median is not defined
    res = fit_waiting_times(
        0.3 * (1 + d), tw, t_max=t_max, U0_star=0.3, t_laminar=0.9 * s, ci="wald"
    )
    return res, tw, t_max


def test_frechet_panels_draw_and_return_axes():
    res, tw, t_max = _result()
    fig, axes = plt.subplots(2, 2)
    try:
        out = pf.plot_frechet_panels(axes, res, tw, t_max=t_max)
        assert out is axes
        ax_a, ax_b, ax_c, ax_d = axes.ravel()
        assert ax_a.get_xscale() == "log" and len(ax_a.collections) >= 5
        assert len(ax_b.patches) == tw.shape[0] and len(ax_b.lines) == tw.shape[0]
        labels = [t.get_label() for t in ax_c.lines]
        assert any("3/2" in lab for lab in labels)
        assert len(ax_d.lines) >= 1
        fig.canvas.draw()  # renders without warnings (pytest: warnings are errors)
    finally:
        plt.close(fig)


def test_histogram_normalisation_matches_the_density():
    # 20000 uncensored draws: histogram/N/binwidth ~ pdf; 10% of the peak tolerates the
    # Poisson noise of ~1500 counts per bin near the mode
    rng = np.random.default_rng(1)
    t = invweibull(c=5.6, scale=10).rvs(size=(1, 20000), random_state=rng)
    fit = type("F", (), {"a": 5.6, "s": 10.0})()
    fig, ax = plt.subplots()
    try:
        pf.plot_wait_histograms(ax, t, [fit], bins=40)
        dens = ax.patches[0].get_data().values
        edges = ax.patches[0].get_data().edges
        mid = 0.5 * (edges[1:] + edges[:-1])
        from valvectl.fit.frechet import frechet_pdf

        assert np.max(np.abs(dens - frechet_pdf(mid, 5.6, 10.0))) < 0.1 * dens.max()
    finally:
        plt.close(fig)


def test_fig4c_model_with_laminar_and_experiments():
    res, tw, _ = _result()
    fig, ax = plt.subplots()
    try:
        lam = (res.distance, np.where(res.distance > 0.3, math.inf, res.t_laminar))
        exp = [
            {
                "distance": [0.03, 0.1],
                "omega_t_wait": [20.0, 12.0],
                "label": "cone 1",
                "color": "tab:red",
            }
        ]
        assert pf.plot_fig4c_model(ax, res.distance, tw, laminar=lam, experiments=exp) is ax
        labels = [line.get_label() for line in ax.lines]
        assert "no noise" in labels and "cone 1" in labels and "median" in labels
        fig.canvas.draw()
    finally:
        plt.close(fig)
