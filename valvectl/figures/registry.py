"""The nineteen figures (fifteen reproduced, fig6_pulsatile a prediction, three of the
identification, issue 14): which build artifacts each reads, how it is composed.

A figure's ``draw(fig, art)`` only reads HDF5 artifacts (``art``) and calls the plotting
functions of :mod:`valvectl.plotting` (which take an ``Axes``); no figure computes
anything expensive. ``needs`` are ``(scene, step)`` pairs: the artifact
``BUILD/scene/step.h5`` written by ``valvectl figures step configs/scenes/scene.toml step``.

Sizes are the paper's: one column 3.4 in, two columns 7.0 in wide.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from valvectl.errors import ConfigError, DataError
from valvectl.figures import pulse_figure as _p6  # issue 15

ONE_COL = 3.4
TWO_COL = 7.0


@dataclass(frozen=True)
class Figure:
    name: str
    caption: str
    needs: tuple[tuple[str, str], ...]
    size_in: tuple[float, float]
    draw: Callable   # draw(fig, art: valvectl.io.artifacts.Artifacts); its code is the
    #                 figure's Make prerequisite (valvectl.figures.makefile.figure_code)


def _label(ax, text):
    ax.text(-0.1, 1.02, text, transform=ax.transAxes, ha="right", va="bottom",
            fontweight="bold")


def _colorbar(fig, mappable, ax, label):
    cb = fig.colorbar(mappable, ax=ax, pad=0.02, fraction=0.05)
    cb.set_label(label)
    return cb


# ------------------------------------------------------------------ video figures
def _video_runs(art, scene):
    f = art.h5(scene, "analysis")
    out = []
    for name in f["runs"]:
        g = f["runs"][name]
        a = art.attrs(scene, "analysis", f"runs/{name}")
        out.append({"name": name, "t": g["t"][()], "area": g["area"][()],
                    "dS_over_S": g["dS_over_S"][()], "status": g["status"][()], **a})
    return sorted(out, key=lambda r: r["flow_mL_s"])


def draw_fig1cf(fig, art):
    from valvectl.plotting.video import fig1cf

    axes = fig.subplots(1, 2)
    for ax, scene, lab, title in ((axes[0], "video_soft", "c", "soft cone (sample videos)"),
                                  (axes[1], "video_tethered", "f",
                                   "tethered cone (rendered)")):
        fig1cf(ax, [(r["flow_mL_s"], r["t"], r["area"], r["S_ref"])
                    for r in _video_runs(art, scene)], title=title)
        _label(ax, lab)
    fig.text(0.5, 0.005, "synthetic videos (valvectl synth video, seeded); no pig-heart "
             "recording", ha="center", va="bottom", fontsize="x-small", color="0.4")


def draw_fig2(fig, art):
    from valvectl.plotting.video import fig2, fig2_legend

    f = art.h5("video_frames", "analysis")
    stills = []
    for name in f["runs"]:
        g = f["runs"][name]
        mm = g.attrs.get("mm_per_px")
        for k in sorted(x for x in g if x.startswith("still_")):
            s = g[k]
            lab = s.attrs["label"]
            stills.append((lab.decode() if isinstance(lab, bytes) else str(lab),
                           s["crop"][()], s["cov"][()], s["cov_ref"][()],
                           float(s.attrs["t_s"]), mm))
    stills.sort(key=lambda s: s[0])
    axes = fig.subplots(1, len(stills))
    for ax, (lab, crop, cov, cov_ref, t_s, mm) in zip(np.atleast_1d(axes), stills,
                                                      strict=True):
        fig2(ax, crop, cov, cov_ref, title=f"{lab}\nt = {1e3 * t_s:.0f} ms", mm_per_px=mm)
    np.atleast_1d(axes)[0].set_ylabel("y (mm)")
    fig2_legend(fig)


def draw_fig4a(fig, art):
    from valvectl.plotting.video import fig4a

    fig4a(fig.subplots(), [(r["flow_mL_s"], r["t"], r["dS_over_S"])
                           for r in _video_runs(art, "video_soft")])


# ------------------------------------------------------------------ p-Q figures
def _pq(art, scene):
    a = art.attrs(scene, "fit", "pq")
    names = a["branch_names"]
    fits = {r: {"CS_mm2": cs, "C": c} for r, cs, c in zip(
        *(art.table(scene, "fit", "pq/tables/fits", old="pq/fits")[k]
          for k in ("branch", "CS_mm2", "C")), strict=True)}
    jt = art.table(scene, "fit", "pq/tables/jumps", old="pq/jumps")
    jumps = [dict(zip(jt, vals, strict=True)) for vals in zip(*jt.values(), strict=True)]
    f = art.h5(scene, "fit")
    d = {k: f[f"pq/{k}"][()] for k in ("t", "p", "Q", "branch", "p_bar", "Q_bar")
         if f"pq/{k}" in f}
    return d, names, fits, jumps, a


def _pq_figure(fig, art, scene, marker):
    from valvectl.plotting.pq import plot_pq_branches, plot_pq_timeseries

    d, names, fits, jumps, a = _pq(art, scene)
    top, ax = fig.subplots(2, 1, height_ratios=(1, 2.6))
    plot_pq_timeseries(top, d["t"], d["p"], d["Q"])
    plot_pq_branches(ax, d["p"], d["Q"], d["branch"], names, fits=fits,
                     p_star=a.get("p_star_Pa"), Q_star=a.get("Q_star_mL_s"),
                     star_marker=marker, jumps=jumps, ms=2.5)
    res = a.get("results") or {}
    if res.get("p_break") is not None:
        ax.axvline(res["p_break"], color="#00acc1", lw=0.8, ls=":")
        ax.annotate(r"$p_{break}$", (res["p_break"], 0.5 * ax.get_ylim()[1]),
                    fontsize="small", ha="right", color="#00838f")
    from matplotlib.lines import Line2D

    h, lab = ax.get_legend_handles_labels()
    h.append(Line2D([], [], ls="--", color="k", lw=1))
    lab.append("Eq. 1, fitted C S")
    ax.legend(h, lab, fontsize="x-small", frameon=False, loc="upper left", markerscale=0.8)


def draw_fig3a(fig, art):
    _pq_figure(fig, art, "pq_soft", "o")


def draw_fig3b(fig, art):
    _pq_figure(fig, art, "pq_noisy", "*")


def draw_fig3c(fig, art):
    from valvectl.plotting.pq import plot_rescaled

    ax = fig.subplots()
    lo, hi = 0.0, 1.0
    for scene, mk in (("pq_soft", "o"), ("pq_noisy", "*")):
        d, names, _, _, a = _pq(art, scene)
        ok = (d["branch"] >= 0) & np.isfinite(d["p_bar"])
        lo, hi = min(lo, float(d["p_bar"][ok].min())), max(hi, float(d["p_bar"][ok].max()))
        res = a.get("results") or {}
        pts = []
        if res.get("p_star_bar") is not None:
            pts = [(res["p_star_bar"], res["Q_star_bar"], mk)]
        plot_rescaled(ax, d["p_bar"], d["Q_bar"], d["branch"], names, points=pts)
    from matplotlib.lines import Line2D

    from valvectl.plotting.pq import BRANCH_COLORS, SUB_COLOR

    h = [Line2D([], [], color="k", lw=1, label=r"$\bar Q=\sqrt{\bar p}$")]
    h += [Line2D([], [], ls="", marker=".", color=c, label=n) for n, c in
          BRANCH_COLORS.items() if n != "transition"]
    h += [Line2D([], [], ls="", marker=".", color=SUB_COLOR, label="coaptation 2, 3"),
          Line2D([], [], ls="", marker="o", mfc="none", mec="k", label="buckling, steady"),
          Line2D([], [], ls="", marker="*", mfc="none", mec="#d32f2f", ms=9,
                 label="buckling, noise")]
    ax.legend(handles=h, fontsize="x-small", frameon=False, loc="upper left")
    ax.set_xlim(lo - 0.1, hi + 0.1)
    ax.set_ylim(-np.sqrt(max(-lo, 0.0)) - 0.2, np.sqrt(hi) + 0.2)
    ax.axhline(0, color="0.8", lw=0.5)
    ax.axvline(0, color="0.8", lw=0.5)


def draw_figS_C_rigid(fig, art):
    from valvectl.plotting.pq import plot_c_rigid

    d, names, fits, _, _ = _pq(art, "pq_rigid")
    ax1, ax2 = fig.subplots(1, 2)
    plot_c_rigid(ax1, ax2, d["p"], d["Q"], d["branch"], names, fits)
    _label(ax1, "a(i)")
    _label(ax2, "a(ii)")
    # plot_c_rigid draws forward then impinging: name the flow directions in panel ii
    h, labels = ax2.get_legend_handles_labels()
    names = [n for n in ("forward (Q < 0)", "impinging (Q > 0)")][:len(labels)]
    ax2.legend(h, [f"{n}: {lab}" for n, lab in zip(names, labels, strict=True)],
               fontsize="x-small", frameon=False)


# ------------------------------------------------------------------ model figures
def draw_fig4b(fig, art):
    from valvectl.plotting.model import plot_x_paths

    ax = fig.subplots()
    g = "paths/sigma_0"
    u0 = art.get("x_model", "paths", "paths/U0")
    a = art.attrs("x_model", "paths", "paths")
    t = art.get("x_model", "paths", f"{g}/t")
    x = art.get("x_model", "paths", f"{g}/x")
    tw = art.get("x_model", "paths", f"{g}/t_wait")
    sm = plot_x_paths(ax, t, x, u0, t_wait=tw, x_div=a["x_div"])
    _colorbar(fig, sm, ax, r"$U_0$")
    fin = np.flatnonzero(np.isfinite(tw[:, 0]))
    if fin.size:
        i = fin[np.argmax(tw[fin, 0])]
        ax.annotate(r"$t_{wait}$", xy=(tw[i, 0], a["x_div"]), xytext=(tw[i, 0] + 8, 0.8),
                    arrowprops={"arrowstyle": "->", "lw": 0.7}, fontsize="small")
    ax.set_title(rf"$U_0^*$ = {a['U0_star']:.4f}, noise $\sqrt{{\langle\Xi^2\rangle}}/U_0$"
                 f" = {a['sigmas'][0]:g}", fontsize="small")


def _experiment_points(art) -> tuple[list[dict], dict]:
    """Measured waiting times per cone (waits_experiment/closure) for plot_fig4c_model."""
    a = art.attrs("waits_experiment", "closure", "experiment")
    g = lambda k: art.get("waits_experiment", "closure", f"experiment/{k}")  # noqa: E731
    ci, d, tw = g("cone_index"), g("distance"), g("omega_t_wait")
    # lower bound of a trial that never closed: the detector needs 3 closed frames, so a
    # closure starting after frame n - 3 (t = (n - 3)/fps) would not have been seen
    rec = g("omega") * (g("n_frames") - 3) / g("fps")
    syn = "synthetic experiment" if a.get("synthetic") else "experiment"
    out = []
    for j, c in enumerate(a["cones"]):
        m = ci == j
        lab = c["label"].replace("alpha = ", r"$\alpha$ = ").replace(" deg", r"$^\circ$")
        out.append({"distance": d[m], "omega_t_wait": tw[m], "color": c["color"],
                    "omega_t_record": rec[m], "censored_label": "not closed (lower bound)",
                    "label": f"{syn}, {lab} ($\\omega$ = {c['omega_per_s']:.2f} /s)"})
    return out, {"n": int(tw.size), "n_open": int(np.sum(~np.isfinite(tw))),
                 "synthetic": bool(a.get("synthetic"))}


def draw_fig4c(fig, art):
    from valvectl.plotting.frechet import plot_fig4c_model

    ax = fig.subplots()
    d = art.get("waits", "fit", "fit/distance")
    tw = art.get("waits", "sim", "sim/t_wait")
    lam = (art.get("waits", "laminar", "laminar/distance"),
           art.get("waits", "laminar", "laminar/t_laminar"))
    ex, info = _experiment_points(art)
    t_max = float(art.attrs("waits", "sim", "sim")["t_max"])
    plot_fig4c_model(ax, d, tw, laminar=lam, experiments=ex, max_points_per_u0=200,
                     t_max=t_max)
    ax.set_xlabel(r"$(U_0-U_0^*)/U_0^*$")
    ax.set_yscale("log")
    h, lab = ax.get_legend_handles_labels()
    lab = [{"runs": r"model, $\sqrt{\langle\Xi^2\rangle}/U_0$ = 0.1 (5000 runs)",
            "median": "model median", "censored at $t_{max}$": "model: censored at $t_{max}$"
            }.get(s, s) for s in lab]
    lo, hi = ax.get_ylim()
    ax.set_ylim(min(lo, 0.4), hi)   # room for the legend below the data
    ax.legend(h, lab, fontsize=5.5, frameon=False, loc="lower left", handlelength=1.6,
              borderaxespad=0.3, labelspacing=0.35)
    if info["synthetic"]:
        note = (f"red/salmon: synthetic experiment, {info['n']} closure videos "
                "(sample_data/waits)")
        if info["n_open"]:
            k = info["n_open"]
            note += (f"\n{k} trial{'s' if k > 1 else ''} not closed within the recording "
                     "(open triangle: a lower bound)")
        ax.set_title(note, fontsize=5.5)


def draw_fig5(fig, art):
    from valvectl.plotting.model import plot_spike_phase

    ax = fig.subplots()
    a = art.attrs("spike_model", "scan", "spike")
    us = a["U0_star"]
    def g(k):   # the map in /spike/map (before issue 12: in /spike)
        where = f"spike/map/{k}" if k.startswith("map_") else f"spike/{k}"
        return art.get("spike_model", "scan", where, old=f"spike/{k}")
    runs = art.table("spikes_measured", "spikes", "measured/runs")
    sp = art.table("spikes_measured", "spikes", "measured/spikes")
    us_m = art.attrs("spikes_measured", "spikes", "measured")["U0_star"]
    col = runs["collapsed"].astype(bool)
    ratio = runs["U0"] / us_m
    meas = {"u0_ratio": ratio[col], "delta_over_u0_star": runs["delta_last"][col] * ratio[col],
            "label": "measured: last spike (collapse)"}
    big = [sp["delta"][sp["segment"] == s].max() if (sp["segment"] == s).any() else np.nan
           for s in runs["segment"][~col]]
    unm = {"u0_ratio": ratio[~col], "delta_over_u0_star": np.asarray(big) * ratio[~col],
           "label": "measured: largest spike, no collapse"}
    plot_spike_phase(ax, g("map_u0_over_star"), g("map_delta_over_u0_star"), g("map_t_wait"),
                     boundary=(g("U0") / us, g("delta_c")), measured=meas, unmeasured=unm)
    fig.legend(*ax.get_legend_handles_labels(), fontsize="x-small", frameon=False,
               loc="outside lower center", ncol=2)
    ax.set_title(rf"one Gaussian spike (width {a['spike_width']:g}, at $\tau$ = "
                 f"{a['spike_t']:g}); $U_0^*$ = {us:.4f}", fontsize="x-small")


def draw_figS_saddle_node(fig, art):
    from valvectl.plotting.model import plot_saddle_node

    ax = fig.subplots()
    a = art.attrs("model", "equilibria", "model")
    plot_saddle_node(ax, art.get("model", "equilibria", "model/U0"),
                     art.get("model", "equilibria", "model/x_minus"),
                     art.get("model", "equilibria", "model/x_plus"),
                     u0_sn=a["U0_saddle_node"], u0_star=a["U0_star"])
    ax.set_title(rf"$(\bar\alpha, \zeta, \lambda)$ = ({a['abar']:g}, {a['zeta']:g}, "
                 f"{a['lambda']:g})", fontsize="small")


def draw_figS_phase(fig, art):
    from valvectl.plotting.model import plot_phase_portrait
    from valvectl.sim.model import Params

    axes = fig.subplots(1, 2, sharey=True)
    top = art.attrs("model", "phase", "phase")
    xs = art.get("model", "phase", "phase/x")
    ys = art.get("model", "phase", "phase/y")
    p = Params(abar=top["abar"], zeta=top["zeta"], lam=top["lambda"])
    for ax, name, lab in ((axes[0], "below", "a"), (axes[1], "at_star", "b")):
        g = art.h5("model", "phase")[f"phase/{name}"]
        a = art.attrs("model", "phase", f"phase/{name}")
        seps = [g[k][()] for k in sorted(g) if k.startswith("separatrix_")]
        u0 = a["U0"]
        title = (rf"$U_0$ = {u0:.3f} < $U_0^*$" if name == "below"
                 else rf"$U_0 = U_0^*$ = {u0:.4f}")
        plot_phase_portrait(ax, xs, ys, g["basin"][()], seps, rest_x=g["rest_x"][()],
                            rest_y=g["rest_y"][()], x_minus=a["x_minus"], x_plus=a["x_plus"],
                            title=title, params=p, u0=u0)
        _label(ax, lab)
    axes[1].set_ylabel("")
    from matplotlib.patches import Patch

    h, lab_ = axes[0].get_legend_handles_labels()
    h += [Patch(color="#cfe3ff", label=r"basin of $x_-$"),
          Patch(color="#ffe0d6", label="diverges")]
    fig.legend(handles=h, loc="outside lower center", ncol=4, fontsize="x-small",
               frameon=False)


def draw_figS_xt(fig, art):
    from valvectl.plotting.model import plot_x_paths, u0_colors

    a = art.attrs("xt_noise", "paths", "paths")
    u0 = art.get("xt_noise", "paths", "paths/U0")
    sm = u0_colors(u0)
    axes = fig.subplots(1, len(a["sigmas"]), sharey=True)
    for k, (ax, sig) in enumerate(zip(np.atleast_1d(axes), a["sigmas"], strict=True)):
        g = f"paths/sigma_{k}"
        plot_x_paths(ax, art.get("xt_noise", "paths", f"{g}/t"),
                     art.get("xt_noise", "paths", f"{g}/x"), u0, x_div=a["x_div"],
                     mappable=sm, lw=0.6, alpha=0.7, mark_wait=False)
        ax.set_title(rf"$\sqrt{{\langle\Xi^2\rangle}}/U_0$ = {sig:g}", fontsize="small")
        _label(ax, "abc"[k])
        if k:
            ax.set_ylabel("")
    _colorbar(fig, sm[0], list(np.atleast_1d(axes)), r"$U_0$")


#: the scene of the SI Fréchet figure: the quenched reading of the SI's noise (one offset
#: per run, diverged-only fit; docs/frechet.md "Readings of the noise"). Fig. 4c keeps
#: the OU reading ("waits").
_FRECHET_SCENE = "waits_quenched"


def draw_figS_frechet(fig, art, scene=_FRECHET_SCENE):
    from types import SimpleNamespace

    from valvectl.fit.frechet import fit_plateau_powerlaw
    from valvectl.plotting.frechet import (
        plot_mode_shift,
        plot_shape_vs_distance,
        plot_wait_histograms,
        plot_wait_scatter,
    )

    axes = fig.subplots(2, 2).ravel()
    g = lambda k: art.get(scene, "fit", f"fit/{k}")  # noqa: E731
    d, a, a_lo, a_hi = g("distance"), g("a"), g("a_lo"), g("a_hi")
    tw = art.get(scene, "sim", "sim/t_wait")
    fa = art.attrs(scene, "fit", "fit")
    sim_a = art.attrs(scene, "sim", "sim")
    plot_wait_scatter(axes[0], d, tw, t_max=sim_a["t_max"])
    axes[0].set_yscale("log")
    axes[0].legend(fontsize="x-small", frameon=False, loc="upper right")
    reading = ("one offset per run" if str(sim_a.get("noise", "ou")).startswith("quenched")
               else "OU")
    axes[0].set_title(f"{tw.shape[1]} runs per $U_0$, {reading}, "
                      r"$\sqrt{\langle\Xi^2\rangle}/U_0$ = "
                      f"{sim_a['sigma']:g}, $x_{{div}}$ = {sim_a.get('x_div', 1.0):g}; fit: "
                      f"{fa.get('likelihood', 'censored')}", fontsize="x-small")
    fits = [SimpleNamespace(a=ai, s=si) for ai, si in zip(a, g("s"), strict=True)]
    sel = np.flatnonzero(np.isin(np.round(d, 6), (0.001, 0.01, 0.05, 0.2)))
    if sel.size < 2:
        sel = np.arange(min(4, d.size))
    per_div = fa.get("likelihood", "censored") != "censored"  # fits of the diverged runs
    plot_wait_histograms(axes[1], tw[sel], [fits[i] for i in sel],
                         labels=[f"d = {d[i]:g}" for i in sel], per_diverged=per_div)
    axes[1].legend(fontsize=5, frameon=False, ncol=2)
    fin = [r[np.isfinite(r)] for r in tw[sel]]
    q99 = max((float(np.quantile(r, 0.99)) for r in fin if r.size), default=np.inf)
    axes[1].set_xlim(0, min(sim_a["t_max"] / 2, 1.5 * q99))
    if per_div:
        axes[1].set_ylabel("probability density (diverged runs)")
    # the fitted law is redrawn from the per-U0 fits (milliseconds; same inputs and range
    # as fit-wait, which stores a*, p but not the distances it used)
    z = 1.959963984540054
    sig = (a_hi - a_lo) / (2 * z)
    cfg = json.loads(art.h5(scene, "fit").attrs["config"])
    rng = cfg.get("distance_range")
    pl = fit_plateau_powerlaw(d, a, sig, d_range=tuple(rng) if rng else None)
    if not math.isclose(pl.a_star, fa["a_star"], rel_tol=1e-6, abs_tol=1e-9):
        raise DataError(f"power law redrawn ({pl.a_star}) differs from fit-wait's "
                        f"({fa['a_star']})", path=art.path(scene, "fit"))
    plot_shape_vs_distance(axes[2], d, a, a_lo, a_hi, powerlaw=pl)
    axes[2].legend(fontsize=5, frameon=False, loc="upper left")
    plot_mode_shift(axes[3], d, g("mode"), g("t_laminar"), mode_lo=g("mode_lo"),
                    mode_hi=g("mode_hi"))
    for ax, lab in zip(axes, "abcd", strict=True):
        _label(ax, lab)


def draw_figS_spikes(fig, art):
    from valvectl.plotting.model import plot_spike_response
    from valvectl.plotting.pq import plot_spike_sequences

    ax1, ax2 = fig.subplots(1, 2)
    a = art.attrs("spike_model", "response", "response")
    u0 = art.get("spike_model", "response", "response/U0")
    sm = plot_spike_response(ax1, art.get("spike_model", "response", "response/t"),
                             art.get("spike_model", "response", "response/x"), u0,
                             spike_t=a["spike_t"])
    _colorbar(fig, sm, ax1, r"$U_0$")
    ax1.set_title(rf"spike $\Delta$ = {a['delta']:g} $U_0$ at $\tau$ = {a['spike_t']:g}: "
                  rf"diverges for $U_0 \geq$ {a['U0_star_spike']:.3f} (no spike: "
                  f"{a['U0_star']:.3f})", fontsize="x-small")
    ax1.set_xlim(0, min(60.0, ax1.get_xlim()[1]))
    _label(ax1, "a")
    t = art.get("spikes_measured", "sensors", "sensors/t")
    Q = art.get("spikes_measured", "sensors", "sensors/Q")
    seg = art.get("spikes_measured", "sensors", "sensors/segment")
    runs = art.table("spikes_measured", "spikes", "measured/runs")
    ma = art.attrs("spikes_measured", "spikes", "measured")
    seqs = []
    for k, s in enumerate(runs["segment"]):
        m = seg == s
        t0 = t[m][0]
        tl = runs["t_last_s"][k]
        seqs.append({"t": t[m] - t0, "Q": Q[m],
                     "label": f"$Q_0$ = {runs['Q0_mL_s'][k]:.1f} mL/s"
                              + ("" if runs["collapsed"][k] else " (no collapse)"),
                     "t_last_spike": None if not np.isfinite(tl) else tl - t0})
    plot_spike_sequences(ax2, seqs, r_b_mm=ma["r_b_mm"])
    ax2.legend(fontsize="x-small", frameon=False, loc="lower right",
               bbox_to_anchor=(1.0, 0.12))
    ax2.set_xlabel("t since run start (s)")
    ax2.set_title(r"measured $u = Q/(\pi r_b^2)$; $\blacktriangledown$: spike that "
                  "collapses the cone", fontsize="x-small")
    _label(ax2, "b")


# issue 14: drawn in figures/identify_figure.py, imported here lazily so that its code is
# a prerequisite of these three figures only
def draw_fig4ab_id(fig, art):
    from valvectl.figures.identify_figure import draw_fig4ab

    draw_fig4ab(fig, art)


def draw_figS_id(fig, art):
    from valvectl.figures.identify_figure import draw_figS_identify

    draw_figS_identify(fig, art)


def draw_fig4ci_id(fig, art):
    from valvectl.figures.identify_figure import draw_fig4ci_identified

    draw_fig4ci_identified(fig, art)


FIGURES: dict[str, Figure] = {f.name: f for f in [
    Figure("fig1cf_orifice_time", "Orifice size vs time at several flow rates: soft cone "
           "and tethered cone.", (("video_soft", "analysis"), ("video_tethered", "analysis")),
           (TWO_COL, 2.7), draw_fig1cf),
    Figure("fig2_buckling_frames", "Oscillation, buckling, coaptation, eversion with the "
           "measured contour.", (("video_frames", "analysis"),), (TWO_COL, 2.4), draw_fig2),
    Figure("fig3a_pq_steady", "p-Q under a near-steady ramp: forward, impinging, buckling "
           "point, everted branch.", (("pq_soft", "fit"),), (ONE_COL, 3.0), draw_fig3a),
    Figure("fig3b_pq_noise", "p-Q with injected noise: early buckling, coaptation "
           "sub-branches, p_break.", (("pq_noisy", "fit"),), (ONE_COL, 3.0), draw_fig3b),
    Figure("fig3c_pq_rescaled", "Rescaled p_bar-Q_bar, collapse on Q_bar = sqrt(p_bar).",
           (("pq_soft", "fit"), ("pq_noisy", "fit")), (ONE_COL, 3.0), draw_fig3c),
    Figure("fig4a_dS_video", "Measured dS/S vs t, coloured by flow rate.",
           (("video_soft", "analysis"),), (ONE_COL, 2.6), draw_fig4a),
    Figure("fig4b_x_model", "x(tau) from the model, coloured by U0, t_wait marked.",
           (("x_model", "paths"),), (ONE_COL, 2.6), draw_fig4b),
    Figure("fig4c_waiting_times", "omega t_wait vs (U0-U0*)/U0*: model with noise, "
           "noise-free curve, measured points of two cones (synthetic sample_data/waits).",
           (("waits", "sim"), ("waits", "fit"), ("waits", "laminar"),
            ("waits_experiment", "closure")),
           (ONE_COL, 2.8), draw_fig4c),
    Figure("fig5_spike_phase", "Converging/diverging map in U0-Delta, bisected boundary, "
           "measured spikes.", (("spike_model", "scan"), ("spikes_measured", "spikes")),
           (ONE_COL, 3.5), draw_fig5),
    Figure("figS_C_rigid", "Rigid-cone p-Q, linear and log, fitted C.",
           (("pq_rigid", "fit"),), (TWO_COL, 2.8), draw_figS_C_rigid),
    Figure("figS_saddle_node", "Equilibria x+- vs U0.", (("model", "equilibria"),),
           (ONE_COL, 2.6), draw_figS_saddle_node),
    Figure("figS_phase_portrait", "Phase portraits below and at U0*.",
           (("model", "phase"),), (TWO_COL, 3.2), draw_figS_phase),
    Figure("figS_xt_noise", "x-tau at noise 0, 0.05, 0.5, ten repeats each.",
           (("xt_noise", "paths"),), (TWO_COL, 2.5), draw_figS_xt),
    Figure("figS_frechet", "t_wait scatter, histograms with Frechet curves, a vs distance, "
           "mode shift (quenched reading of the noise, diverged-only fit).",
           ((_FRECHET_SCENE, "sim"), (_FRECHET_SCENE, "fit")), (TWO_COL, 5.0),
           draw_figS_frechet),
    Figure("figS_spikes", "Single-spike response; measured spike sequences.",
           (("spike_model", "response"), ("spikes_measured", "sensors"),
            ("spikes_measured", "spikes")), (TWO_COL, 2.8), draw_figS_spikes),
    Figure("fig6_pulsatile", "Model prediction (issue 15): U0c/U0* vs pulse frequency, "
           "bpm axis; closure phase with noise.", _p6.NEEDS, _p6.SIZE_IN, _p6.draw_fig6),
    Figure("fig4ab_identified", "Measured x(t) of each trial with the identified model on "
           "top (issue 14).", (("identify", "identify"),), (ONE_COL, 2.8), draw_fig4ab_id),
    Figure("figS_identify", "Identification: residuals, bootstrap of each parameter with "
           "the truth, settled levels vs the fitted x-(U0).", (("identify", "identify"),),
           (TWO_COL, 4.2), draw_figS_id),
    Figure("fig4ci_identified", "omega t_wait vs d: band of the identified model and "
           "measured noise, the trials' closure times.",
           (("identify", "identify"), ("identify", "band")), (ONE_COL, 2.8), draw_fig4ci_id),
]}


#: the file formats ``figures plot --format`` writes (matplotlib backends of Agg)
FORMATS = ("png", "pdf", "svg")


def plot_figure(name: str, *, build: str | os.PathLike = "build",
                out: str | os.PathLike = "figures", dpi: int = 200,
                formats: tuple[str, ...] = ("png",)) -> Path:
    """Draw figure ``name`` from the artifacts in ``build``; write ``out/NAME.<fmt>`` for
    each of ``formats`` (:data:`FORMATS`; each atomically) and return the first path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from valvectl.io.artifacts import Artifacts
    from valvectl.io.atomic import atomic_path

    if name not in FIGURES:
        raise ConfigError(f"unknown figure {name!r} (valvectl figures list)")
    bad = [f for f in formats if f not in FORMATS] or ([] if formats else ["(none)"])
    if bad:
        raise ConfigError(f"option --format: {', '.join(bad)}: expected a comma list of "
                          f"{', '.join(FORMATS)}")
    spec = FIGURES[name]
    art = Artifacts(build)
    paths = [Path(out) / f"{name}.{f}" for f in formats]
    style = {"font.size": 8, "axes.labelsize": 8, "axes.titlesize": 8, "legend.fontsize": 7,
             "xtick.labelsize": 7, "ytick.labelsize": 7, "figure.dpi": dpi,
             "savefig.dpi": dpi, "axes.spines.top": False, "axes.spines.right": False}
    try:
        with plt.rc_context(style):
            fig = plt.figure(figsize=spec.size_in, layout="constrained")
            try:
                try:
                    spec.draw(fig, art)
                except (ValueError, IndexError, TypeError, KeyError, ZeroDivisionError) as exc:
                    # arrays of the wrong shape or kind (a damaged or hand-made artifact)
                    files = ", ".join(str(art.path(sc, st)) for sc, st in spec.needs)
                    msg = str(exc).splitlines()[0][:200] if str(exc) else ""
                    raise DataError(f"figure {name}: cannot draw it from its artifacts "
                                    f"({files}): {exc.__class__.__name__}: {msg}; rebuild "
                                    "them (make)") from None
                for path, fmt in zip(paths, formats, strict=True):
                    with atomic_path(path) as tmp:
                        fig.savefig(tmp, format=fmt, dpi=dpi)
            finally:
                plt.close(fig)
    finally:
        art.close()
    return paths[0]
