"""Waiting-time figures: the SI Fréchet figure (four panels) and Fig. 4c's model part.

Every function draws on a given matplotlib ``Axes`` and returns it; none calls
``show()`` or touches files. Times are in the unit of the data (the simulator's
``tau = omega t``, so "omega t_wait" in Fig. 4c); distances are ``(U0 - U0*)/U0*``.

Panels of the SI figure (``fig:frechet``):

a. :func:`plot_wait_scatter` — every run's ``t_wait`` against the distance;
b. :func:`plot_wait_histograms` — histograms per U0 with the fitted Fréchet densities;
c. :func:`plot_shape_vs_distance` — the shape ``a`` with its intervals, the fitted
   ``a* + K d^p`` and the paper's 3/2 law;
d. :func:`plot_mode_shift` — ``mode - t_laminar`` against the distance.

:func:`plot_frechet_panels` draws all four from a
:class:`valvectl.fit.frechet.WaitFitResult`; :func:`plot_fig4c_model` draws Fig. 4c.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from valvectl.fit.frechet import frechet_pdf

__all__ = [
    "plot_fig4c_model",
    "plot_frechet_panels",
    "plot_mode_shift",
    "plot_shape_vs_distance",
    "plot_wait_histograms",
    "plot_wait_scatter",
]

DIST_LABEL = r"$(U_0-U_0^*)/U_0^*$"


def _colors(n, cmap="viridis"):
    import matplotlib as mpl

    cm = mpl.colormaps[cmap]
    return [cm(x) for x in (np.linspace(0.1, 0.9, n) if n > 1 else [0.5])]


def _subsample(row, max_points, rng):
    if max_points is None or row.size <= max_points:
        return row
    return rng.choice(row, size=max_points, replace=False)


def plot_wait_scatter(
    ax,
    distance,
    t_wait,
    *,
    t_max=None,
    max_points_per_u0=400,
    rng=0,
    logx=True,
    color="tab:green",
    show_median=True,
):
    """Panel a: waiting times of every run (subsampled) against the distance.

    Parameters
    ----------
    distance : array (nU,)
        ``(U0 - U0*)/U0*``.
    t_wait : array (nU, n_runs)
        Waiting times (tau), ``inf`` = censored; censored runs are drawn at ``t_max``
        as open triangles when ``t_max`` is given.
    rng : int or numpy Generator
        Seed for the subsampling (plots are reproducible).
    """
    rng = np.random.default_rng(rng)
    d = np.asarray(distance, float)
    tw = np.asarray(t_wait, float)
    med_d, med_t = [], []
    first = True
    for i in range(d.size):
        if logx and d[i] <= 0:
            continue
        row = tw[i]
        obs = _subsample(row[np.isfinite(row)], max_points_per_u0, rng)
        ax.scatter(
            np.full(obs.size, d[i]),
            obs,
            s=4,
            alpha=0.3,
            color=color,
            lw=0,
            label="runs" if first else None,
        )
        if t_max is not None and not np.all(np.isfinite(row)):
            ax.scatter(
                [d[i]],
                [t_max],
                marker="^",
                facecolors="none",
                edgecolors=color,
                label="censored at $t_{max}$" if first else None,
            )
        first = False
        # inf sorts last, so the median is exact while fewer than half are censored
        med = float(np.median(row)) if row.size else np.nan
        if show_median and np.isfinite(med):
            med_d.append(d[i])
            med_t.append(med)
    if med_d:
        ax.plot(med_d, med_t, "k-", lw=1, label="median")
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(DIST_LABEL)
    ax.set_ylabel(r"$\omega t_{wait}$")
    return ax


def plot_wait_histograms(
    ax,
    t_wait,
    fits: Sequence | None = None,
    *,
    labels=None,
    bins=60,
    cmap="viridis",
    t_range=None,
    per_diverged=False,
):
    """Panel b: histograms (steps) per U0 with the fitted Fréchet densities (curves).

    The histograms are normalised by the *total* number of runs, censored included, so
    that they are directly comparable to the density ``f(t; a, s)`` (the censored mass
    lies beyond ``t_max``, outside the plot).

    Parameters
    ----------
    t_wait : array (nU, n_runs)
    fits : sequence of objects with ``a`` and ``s`` (e.g. ``FrechetFit``), optional
    labels : sequence of str, optional (e.g. ``"U0 = 0.31"``)
    t_range : (t_lo, t_hi), optional
        Common histogram range; default per U0: its smallest time to its 99% quantile.
    per_diverged : bool
        Normalise by the number of *diverged* runs instead (for fits of the diverged runs
        only, ``fit-wait --diverged-only`` / ``--likelihood truncated``, whose density
        describes those runs).
    """
    tw = np.asarray(t_wait, float)
    cols = _colors(tw.shape[0], cmap)
    for i in range(tw.shape[0]):
        row = tw[i]
        fin = row[np.isfinite(row)]
        if fin.size == 0:
            continue
        # per-U0 bins (the laws differ in width by an order of magnitude)
        lo, hi = t_range or (float(fin.min()), float(np.quantile(fin, 0.99)))
        if not hi > lo:
            hi = lo + 1.0
        edges = np.linspace(lo, hi, bins + 1)
        tt = np.linspace(max(lo, 1e-9), hi, 400)
        cnt, _ = np.histogram(fin, bins=edges)
        dens = cnt / ((fin.size if per_diverged else row.size) * np.diff(edges))
        lab = None if labels is None else labels[i]
        ax.stairs(dens, edges, color=cols[i], label=lab)
        if fits is not None:
            f = fits[i]
            if np.isfinite(f.a) and np.isfinite(f.s):
                ax.plot(tt, frechet_pdf(tt, f.a, f.s), color=cols[i], lw=1.2, alpha=0.9)
    ax.set_xlabel(r"$\omega t_{wait}$")
    ax.set_ylabel("probability density")
    return ax


def plot_shape_vs_distance(
    ax, distance, a, a_lo=None, a_hi=None, *, powerlaw=None, logx=True, color="k"
):
    """Panel c: Fréchet shape ``a`` against the distance, with the power laws.

    ``powerlaw`` is a :class:`~valvectl.fit.frechet.PowerLawFit`: its free fit
    ``a* + K d^p`` is drawn solid, the fixed-3/2 fit (paper) dashed blue.
    """
    d = np.asarray(distance, float)
    a = np.asarray(a, float)
    keep = np.isfinite(a) & ((d > 0) if logx else np.isfinite(d))
    if a_lo is not None and a_hi is not None:
        lo, hi = np.asarray(a_lo, float), np.asarray(a_hi, float)
        ax.errorbar(
            d[keep],
            a[keep],
            yerr=[a[keep] - lo[keep], hi[keep] - a[keep]],
            fmt="o",
            color=color,
            ms=4,
            capsize=2,
            label="fit (95% CI)",
        )
    else:
        ax.plot(d[keep], a[keep], "o", color=color, ms=4, label="fit")
    if powerlaw is not None and np.isfinite(powerlaw.d_min):
        # the laws only over the distances they were fitted to
        x = np.geomspace(powerlaw.d_min, powerlaw.d_max, 200)
        if np.isfinite(powerlaw.a_star):
            ax.plot(
                x,
                powerlaw.a_star + powerlaw.K * x**powerlaw.p,
                "-",
                color="tab:red",
                lw=1,
                label=rf"$a^*+K d^{{p}}$, $a^*$={powerlaw.a_star:.2f}, "
                rf"$p$={powerlaw.p:.2f}",
            )
        if np.isfinite(powerlaw.a_star_p15):
            ax.plot(
                x,
                powerlaw.a_star_p15 + powerlaw.K_p15 * x**1.5,
                "--",
                color="tab:blue",
                lw=1,
                label=rf"$p=3/2$, $a^*$={powerlaw.a_star_p15:.2f}",
            )
            ax.axhline(powerlaw.a_star_p15, color="tab:blue", lw=0.5, ls=":")
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(DIST_LABEL)
    ax.set_ylabel("Fréchet shape $a$")
    return ax


def plot_mode_shift(
    ax, distance, mode, t_laminar, *, mode_lo=None, mode_hi=None, logx=True, color="k"
):
    """Panel d: ``mode - t_laminar`` (tau) against the distance; a logarithmic shift is a
    straight line on the default log-x axis. U0 without ``t_laminar`` are skipped."""
    d = np.asarray(distance, float)
    shift = np.asarray(mode, float) - np.asarray(t_laminar, float)
    keep = np.isfinite(shift) & ((d > 0) if logx else np.isfinite(d))
    if mode_lo is not None and mode_hi is not None:
        m = np.asarray(mode, float)
        yerr = [(m - np.asarray(mode_lo, float))[keep], (np.asarray(mode_hi, float) - m)[keep]]
        ax.errorbar(d[keep], shift[keep], yerr=yerr, fmt="o", color=color, ms=4, capsize=2)
    else:
        ax.plot(d[keep], shift[keep], "o", color=color, ms=4)
    ax.axhline(0.0, color="0.6", lw=0.5)
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(DIST_LABEL)
    ax.set_ylabel(r"mode $-\ \omega t_{laminar}$")
    return ax


def plot_frechet_panels(axes, result, t_wait, *, t_max=None, rng=0):
    """All four SI panels from a ``WaitFitResult`` on ``axes`` (4 Axes: a, b, c, d)."""
    ax_a, ax_b, ax_c, ax_d = list(np.ravel(axes))
    plot_wait_scatter(ax_a, result.distance, t_wait, t_max=t_max, rng=rng)
    plot_wait_histograms(ax_b, t_wait, result.fits, labels=[f"$U_0$={u:.4g}" for u in result.U0])
    plot_shape_vs_distance(
        ax_c,
        result.distance,
        result.column("a"),
        result.column("a_lo"),
        result.column("a_hi"),
        powerlaw=result.powerlaw,
    )
    plot_mode_shift(
        ax_d,
        result.distance,
        result.column("mode"),
        result.t_laminar,
        mode_lo=result.column("mode_lo"),
        mode_hi=result.column("mode_hi"),
    )
    return axes


def plot_fig4c_model(
    ax,
    distance,
    t_wait,
    *,
    laminar=None,
    experiments=None,
    max_points_per_u0=300,
    rng=0,
    logx=True,
    t_max=None,
):
    """Fig. 4c: ``omega t_wait`` against ``(U0 - U0*)/U0*``.

    Parameters
    ----------
    distance : array (nU,)
    t_wait : array (nU, n_runs)
        Noisy model waiting times (tau = omega t); drawn as green points (subsampled)
        with their median.
    laminar : (distance, t_laminar) arrays, optional
        The noise-free curve (cyan dashed); ``inf`` entries are skipped.
    experiments : sequence of dict, optional
        Measured points: ``{"distance": array, "omega_t_wait": array, "label": str,
        "color": str}`` (e.g. red and salmon for the two cones of the paper); optional
        ``"omega_t_record"``: omega x the recording's duration per trial, where trials
        that never closed (``omega_t_wait`` NaN/inf) are drawn as open triangles (a
        lower bound: right-censored, not missing).
    t_max : float, optional
        The model's t_max: censored model runs are drawn there as open triangles.
    """
    plot_wait_scatter(
        ax,
        distance,
        t_wait,
        max_points_per_u0=max_points_per_u0,
        rng=rng,
        logx=logx,
        color="tab:green",
        t_max=t_max,
    )
    if laminar is not None:
        dl, tl = (np.asarray(v, float) for v in laminar)
        ok = np.isfinite(tl) & ((dl > 0) if logx else np.isfinite(dl))
        order = np.argsort(dl[ok])
        ax.plot(dl[ok][order], tl[ok][order], "--", color="c", lw=1.5, label="no noise")
    for ex in experiments or ():
        de = np.asarray(ex["distance"], float)
        te = np.asarray(ex["omega_t_wait"], float)
        ok = np.isfinite(te) & ((de > 0) if logx else np.isfinite(de))
        ax.plot(
            de[ok],
            te[ok],
            "o",
            color=ex.get("color", "tab:red"),
            ms=5,
            mec="k",
            mew=0.5,
            label=ex.get("label"),
        )
        rec = ex.get("omega_t_record")
        if rec is not None:
            rec = np.broadcast_to(np.asarray(rec, float), te.shape)
            cen = ~np.isfinite(te) & np.isfinite(rec) & ((de > 0) if logx else np.isfinite(de))
            if cen.any():
                ax.plot(
                    de[cen],
                    rec[cen],
                    "^",
                    mfc="none",
                    mec=ex.get("color", "tab:red"),
                    mew=1.2,
                    ms=6,
                    label=ex.get("censored_label", "not closed in the recording"),
                )
    ax.set_ylabel(r"$\omega t_{wait}$")
    return ax
