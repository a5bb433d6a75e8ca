"""Smoke tests: the p-Q plotting functions draw from fit-c-shaped inputs (Agg)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from valvectl.plotting import pq  # noqa: E402


def _data():
    p = np.concatenate(
        [np.linspace(-100, -2, 50), np.linspace(2, 150, 50), np.linspace(100, 200, 50)]
    )
    names = ["forward", "impinging", "everted", "transition"]
    branch = np.repeat([0, 1, 2], 50)
    cs = {"forward": 102.8, "impinging": 84.7, "everted": 113.1}
    Q = np.array(
        [
            np.sign(x) * np.sqrt(2) * cs[names[b]] * np.sqrt(abs(x) / 1000)
            for x, b in zip(p, branch, strict=True)
        ]
    )
    fits = {n: {"CS_mm2": v, "C": v / 138.9} for n, v in cs.items()}
    return p, Q, branch, names, fits


def test_all_panels_draw():
    p, Q, branch, names, fits = _data()
    fig, axs = plt.subplots(2, 3)
    pq.plot_pq_branches(
        axs[0, 0],
        p,
        Q,
        branch,
        names,
        fits=fits,
        p_star=150,
        Q_star=47,
        jumps=[{"p_before": 150, "Q_before": 47, "p_after": 120, "Q_after": 55}],
    )
    ax = pq.plot_pq_timeseries(axs[0, 1], np.arange(p.size) * 0.1, p, Q)
    assert ax.right_ax is not None
    pb = p / 241.7
    qb = Q / (np.sqrt(2) * 84.7 * np.sqrt(241.7 / 1000))
    pq.plot_rescaled(axs[0, 2], pb, qb, branch, names, points=[(0.6, 0.77, "o")])
    pq.plot_c_rigid(axs[1, 0], axs[1, 1], p[:100], Q[:100], branch[:100], names, fits)
    pq.plot_spike_sequences(
        axs[1, 2],
        [{"t": np.arange(10.0), "Q": np.full(10, 8.0), "label": "8 mL/s", "t_last_spike": 5.0}],
    )
    n_lines = sum(len(a.lines) for a in axs.ravel())
    assert n_lines > 12
    plt.close(fig)
