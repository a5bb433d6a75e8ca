"""Benchmark figures: work-precision (error against run time) and scaling.

Every function draws on a given matplotlib ``Axes`` and returns it; none calls
``show()`` or touches files. Inputs are the records of
:mod:`valvectl.bench.work_precision` / :mod:`valvectl.bench.scaling`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["plot_work_precision", "plot_error_vs_dt", "plot_scaling", "work_precision_figure"]

_STYLE = {"rk4": ("C0", "o"), "heun": ("C1", "s"), "euler": ("C2", "^")}


def _by_method(runs: Sequence[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for r in runs:
        out.setdefault(r["method"], []).append(r)
    for v in out.values():
        v.sort(key=lambda r: r["dt"])
    return out


def plot_work_precision(
    ax,
    runs: Sequence[dict],
    *,
    key: str = "error",
    floor: float | None = None,
    floor_label: str = "Monte Carlo floor",
    min_error: float | None = None,
    ylabel: str | None = None,
):
    """Error ``key`` against ``seconds`` (log-log), one line per method, dt labelled,
    the default run marked with a star, the Monte Carlo floor as a dashed line.

    Errors of exactly 0 (below the resolution of the sample) are drawn at ``min_error``.
    """
    for m, rs in _by_method(runs).items():
        c, mk = _STYLE.get(m, (None, "o"))
        t = np.array([r["seconds"] for r in rs])
        e = np.array([r[key] for r in rs], dtype=float)
        if min_error is not None:
            e = np.maximum(e, min_error)
        ax.plot(t, e, marker=mk, color=c, label=m)
        for r, ti, ei in zip(rs, t, e, strict=True):
            ax.annotate(
                f"{r['dt']:g}",
                (ti, ei),
                textcoords="offset points",
                xytext=(3, 3),
                fontsize=6,
                color=c,
            )
            if r.get("default"):
                ax.plot(
                    [ti],
                    [ei],
                    marker="*",
                    ms=16,
                    mfc="none",
                    mec="k",
                    ls="none",
                    label=f"default ({m}, dt={r['dt']:g})",
                )
    if floor is not None:
        ax.axhline(floor, color="0.4", ls="--", lw=1, label=floor_label)
    return _finish_loglog(ax, "run time (s)", ylabel or key)


def plot_error_vs_dt(
    ax,
    runs: Sequence[dict],
    *,
    key: str = "strong_x",
    orders: Sequence[float] = (1.0,),
    ylabel: str | None = None,
):
    """Error ``key`` against ``dt`` (log-log) with reference slopes ``orders``."""
    lo, hi = np.inf, 0.0
    for m, rs in _by_method(runs).items():
        c, mk = _STYLE.get(m, (None, "o"))
        dt = np.array([r["dt"] for r in rs])
        e = np.array([r[key] for r in rs], dtype=float)
        ax.plot(dt, e, marker=mk, color=c, label=m)
        lo, hi = min(lo, dt.min()), max(hi, dt.max())
        if e.size:
            ref_e = e[-1]
    if np.isfinite(lo) and hi > 0:
        g = np.array([lo, hi])
        for p in orders:
            ax.plot(g, ref_e * (g / hi) ** p, color="0.5", ls=":", lw=1, label=f"slope {p:g}")
    return _finish_loglog(ax, "dt (tau)", ylabel or key)


def work_precision_figure(result: dict):
    """The four-panel work-precision figure (returns the Figure; the caller saves it)."""
    import matplotlib.pyplot as plt

    runs = result["runs"]
    fl = result["floors"]
    n = result["config"]["n_paths"]
    fig, axs = plt.subplots(2, 2, figsize=(11, 8.5), constrained_layout=True)
    plot_work_precision(
        axs[0, 0],
        runs,
        key="error",
        floor=fl["ks_floor"],
        floor_label="MC floor, two 5000-run ensembles (95 %)",
        min_error=0.5 / n,
        ylabel="weak: KS distance of t_wait",
    )
    axs[0, 0].set_title("weak error (contract 'error') vs run time")
    plot_work_precision(
        axs[0, 1],
        runs,
        key="mean_rel_err",
        floor=fl["mean_floor"],
        floor_label="MC floor of the mean, 5000 runs (95 %)",
        min_error=1e-5,
        ylabel="weak: rel. error of mean t_wait",
    )
    axs[0, 1].set_title("weak: mean waiting time")
    plot_work_precision(axs[1, 0], runs, key="strong_x", ylabel="strong: RMS |x - x_ref|")
    axs[1, 0].set_title(f"strong: x at tau = {result['config']['t_strong']:g}")
    plot_error_vs_dt(
        axs[1, 1], runs, key="strong_x", orders=(1.0, 2.0), ylabel="strong: RMS |x - x_ref|"
    )
    axs[1, 1].set_title("strong error vs dt (OU noise: order 1 for all)")
    fig.suptitle(
        f"Work-precision, OU noise sigma={result['config']['sigma']:g}, "
        f"U0 in {result['config']['u0']}, {n} coupled paths, "
        f"reference rk4 dt={result['config']['dt_ref']:g}",
        fontsize=10,
    )
    return fig


def plot_scaling(
    ax,
    x: Sequence[float],
    seconds: Sequence[float],
    *,
    xlabel: str,
    label: str | None = None,
    linear_ref: bool = True,
):
    """Run time against a workload parameter (log-log) with the linear reference."""
    x = np.asarray(x, dtype=float)
    s = np.asarray(seconds, dtype=float)
    ax.plot(x, s, marker="o", label=label or "measured")
    if linear_ref and x.size:
        ax.plot(x, s[-1] * x / x[-1], ls=":", color="0.5", label="linear")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("run time (s)")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=7)
    return ax


def _finish_loglog(ax, xlabel: str, ylabel: str):
    """Log-log axes with labels, a light grid and a small legend."""
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=7)
    return ax
