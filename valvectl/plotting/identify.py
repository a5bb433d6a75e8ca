"""Identification figures: measured x(t) of every trial with the identified model on top
(the comparison that replaces Fig. 4a/4b), residuals, the settled levels against the
fitted x-(U0), and the bootstrap distribution of each parameter.

Every function draws on the given ``Axes`` from the arrays of
:func:`valvectl.io.identify_h5.read_identify` (or the same keys built in memory) and
returns it; no file access, no ``show()``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "plot_trials",
    "plot_residuals",
    "plot_levels",
    "plot_bootstrap",
    "identification_figure",
]


def _colors(u0):
    from valvectl.plotting.model import u0_colors

    return u0_colors(np.asarray(u0, float))


def plot_trials(ax, ident: dict):
    """Measured x (dots) and the identified model (lines) against the time from t0 (s),
    coloured by U0; closing trials end at the closure level."""
    u0 = [p["U0"] for p in ident["per_trial"]]
    sm, cols = _colors(u0)
    for d, c in zip(ident["trials_data"], cols, strict=True):
        ax.plot(d["t"], d["x"], ".", ms=2.5, color=c, alpha=0.6)
        ax.plot(d["t"], d["x_model"], "-", lw=1.2, color=c)
    ax.set_xlabel("t - t0 (s)")
    ax.set_ylabel("x = h/r_o")
    ax.set_title("measured x (dots), identified model (lines)", fontsize=9)
    return sm


def plot_residuals(ax, ident: dict):
    u0 = [p["U0"] for p in ident["per_trial"]]
    _, cols = _colors(u0)
    for d, c in zip(ident["trials_data"], cols, strict=True):
        xo = np.minimum(d["x"], d["x_model"].max() if d["x_model"].size else 1.0)
        ax.plot(d["t"], xo - d["x_model"], "-", lw=0.8, color=c)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("t - t0 (s)")
    ax.set_ylabel("x - x_model")
    ax.set_title("residuals (clipped at the closure level)", fontsize=9)
    return ax


def plot_levels(ax, ident: dict):
    """Settled levels of the open trials against U0, the fitted x-(U0) and x+(U0), and
    U0* with its interval."""
    from valvectl.sim.model import Params, equilibria

    p = Params(abar=ident["abar"], zeta=ident["zeta"], lam=ident["lam"])
    u = np.linspace(
        0.0, max(max(t["U0"] for t in ident["per_trial"]), ident["U0_star"]) * 1.05, 300
    )
    xm, xp = equilibria(u, p)
    ax.plot(u, xm, "-", color="C0", label="x- (fit)")
    ax.plot(u, xp, "--", color="C0", label="x+ (fit)")
    op = [t for t in ident["per_trial"] if not t["closed"] and t["x_final"] is not None]
    cl = [t for t in ident["per_trial"] if t["closed"]]
    ax.plot(
        [t["U0"] for t in op], [t["x_final"] for t in op], "o", color="C3", label="measured level"
    )
    if cl:
        ax.plot([t["U0"] for t in cl], [0.0] * len(cl), "x", color="k", label="closed")
    lo, hi = ident.get("U0_star_lo"), ident.get("U0_star_hi")
    if lo is not None and hi is not None:
        ax.axvspan(lo, hi, color="0.85", zorder=0)
    ax.axvline(ident["U0_star"], color="0.4", lw=0.8)
    ax.set_xlabel("U0")
    ax.set_ylabel("x")
    ax.legend(fontsize=7, frameon=False)
    ax.set_title("settled levels and U0* (band: 95 %)", fontsize=9)
    return ax


def plot_bootstrap(ax, ident: dict, name: str, truth: float | None = None):
    """Histogram of the bootstrap replicates of ``name`` with the estimate and its
    interval (and the truth, for synthetic data)."""
    b = np.asarray(ident["bootstrap"].get(name, []), float)
    key = "U0_star" if name == "U0_star" else name
    if b.size:
        ax.hist(b, bins=15, color="0.7")
    ax.axvline(ident[key], color="C0")
    lo, hi = ident.get(f"{key}_lo"), ident.get(f"{key}_hi")
    if lo is not None and hi is not None:
        ax.axvspan(lo, hi, color="C0", alpha=0.15)
    if truth is not None:
        ax.axvline(truth, color="C3", ls="--")
    ax.set_title(name, fontsize=9)
    ax.set_yticks([])
    return ax


def identification_figure(fig, ident: dict, truth: dict | None = None):
    """The whole identification figure on ``fig``: trials, residuals, levels (top),
    bootstrap of omega, zeta, lambda, abar, U0* (bottom)."""
    gs = fig.add_gridspec(2, 5, height_ratios=[1.3, 1])
    ax = fig.add_subplot(gs[0, :2])
    sm = plot_trials(ax, ident)
    fig.colorbar(sm, ax=ax, label="U0")
    plot_residuals(fig.add_subplot(gs[0, 2:4]), ident)
    plot_levels(fig.add_subplot(gs[0, 4]), ident)
    for j, k in enumerate(("omega", "zeta", "lam", "abar", "U0_star")):
        tv = None if truth is None else truth.get(k)
        plot_bootstrap(fig.add_subplot(gs[1, j]), ident, k, tv)
    return fig
