"""p-Q figures: Fig. 3a/b (branches, fits, buckling point), Fig. 3c (rescaled), SI Fig. C
(rigid cone, linear and log), SI spike figure b (measured spike sequences).

Every function takes an ``Axes`` (and arrays), draws, and returns the ``Axes``; no file
access, no ``show()``. Inputs are what ``fit-c --out`` writes (``/pq``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

#: branch colours after the paper (Fig. 3): forward magenta, impinging blue,
#: everted cyan, coaptation red, secondary coaptation orange
BRANCH_COLORS = {
    "forward": "#c2185b",
    "impinging": "#1f4fb4",
    "everted": "#00acc1",
    "coaptation": "#d32f2f",
    "transition": "#9e9e9e",
}
SUB_COLOR = "#fb8c00"


def branch_color(name: str) -> str:
    if name.startswith("coaptation_"):
        return SUB_COLOR
    if name.startswith("everted"):
        return BRANCH_COLORS["everted"]
    return BRANCH_COLORS.get(name, "#555555")


def _eq1(p: np.ndarray, CS_mm2: float, rho: float) -> np.ndarray:
    """Eq. 1 in mL/s for p in Pa: sign(p) sqrt(2) C S sqrt(|p| / rho)."""
    return np.sign(p) * math.sqrt(2.0) * CS_mm2 * np.sqrt(np.abs(p) / rho)


def plot_pq_branches(
    ax,
    p: np.ndarray,
    Q: np.ndarray,
    branch: np.ndarray,
    names: Sequence[str],
    *,
    fits: Mapping[str, Mapping] | None = None,
    rho_kg_m3: float = 1000.0,
    p_star: float | None = None,
    Q_star: float | None = None,
    star_marker: str = "o",
    jumps: Sequence[Mapping] = (),
    every: int = 1,
    ms: float = 3.0,
):
    """Fig. 3a / 3b: Q (mL/s) against p (Pa) per branch, with Eq. 1 per branch.

    Parameters
    ----------
    p, Q : ndarray (n,)
        Pa, mL/s.
    branch : ndarray (n,) int
        Index into ``names`` (-1: not on a branch, not drawn).
    fits : mapping name -> {"CS_mm2": ..., "C": ...}, optional
        ``fit-c`` results; each branch gets its Eq.-1 curve (dashed).
    p_star, Q_star : float, optional
        The buckling point: open circle (steady, Fig. 3a) or ``star_marker="*"``
        (noise-induced early buckling, Fig. 3b).
    jumps : sequence of mappings with p_before, Q_before, p_after, Q_after
        Drawn as dashed arrows (the discontinuous transitions).
    """
    for k, name in enumerate(names):
        if name == "transition":
            continue
        m = np.flatnonzero(branch == k)[::every]
        if m.size == 0:
            continue
        ax.plot(p[m], Q[m], ".", ms=ms, color=branch_color(name), label=name, alpha=0.6)
        if fits and name in fits:
            pp = np.linspace(np.min(p[m]), np.max(p[m]), 200)
            ax.plot(
                pp,
                _eq1(pp, fits[name]["CS_mm2"], rho_kg_m3),
                "--",
                color="k" if not name.startswith("coaptation") else SUB_COLOR,
                lw=1,
            )
    for j in jumps:
        ax.annotate(
            "",
            xy=(j["p_after"], j["Q_after"]),
            xytext=(j["p_before"], j["Q_before"]),
            arrowprops={"arrowstyle": "->", "ls": "--", "color": "#1f4fb4"},
        )
    if p_star is not None and Q_star is not None:
        ax.plot(
            [p_star],
            [Q_star],
            star_marker,
            mfc="none",
            mec="k" if star_marker == "o" else "#d32f2f",
            ms=10,
            mew=1.5,
            label="(p*, Q*)",
        )
    ax.axhline(0, color="0.7", lw=0.5)
    ax.axvline(0, color="0.7", lw=0.5)
    ax.set_xlabel("p (Pa)")
    ax.set_ylabel("Q (mL/s)")
    ax.legend(fontsize="small", frameon=False)
    return ax


def plot_pq_timeseries(ax, t: np.ndarray, p: np.ndarray, Q: np.ndarray, *, every: int = 1):
    """Fig. 3a/b insets: p (green, left axis) and Q (magenta, right axis) against t (s).

    Returns the left axes; the right one is ``ax.right_ax``.
    """
    ax.plot(t[::every], p[::every], ".", ms=1.5, color="#2e7d32")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("p (Pa)", color="#2e7d32")
    ax2 = ax.twinx()
    ax2.plot(t[::every], Q[::every], ".", ms=1.5, color="#c2185b")
    ax2.set_ylabel("Q (mL/s)", color="#c2185b")
    ax.right_ax = ax2
    return ax


def plot_rescaled(
    ax,
    p_bar: np.ndarray,
    Q_bar: np.ndarray,
    branch: np.ndarray,
    names: Sequence[str],
    *,
    points: Sequence[tuple[float, float, str]] = (),
    every: int = 1,
):
    """Fig. 3c: p_bar = p/p_s against Q_bar = Q sqrt(rho/p_s)/(sqrt(2) C S), with
    Q_bar = sqrt(p_bar); ``points`` = [(p_bar, Q_bar, marker), ...] for (p*, Q*) marks.
    Several records: call once per record on the same axes."""
    for k, name in enumerate(names):
        if name == "transition":
            continue
        m = np.flatnonzero((branch == k) & np.isfinite(Q_bar))[::every]
        if m.size:
            ax.plot(p_bar[m], Q_bar[m], ".", ms=2.5, color=branch_color(name), alpha=0.6)
    finite = np.isfinite(p_bar) & (branch >= 0)
    lim = float(np.nanmax(np.abs(p_bar[finite]))) if finite.any() else 1.5
    pp = np.linspace(-lim, lim, 400)
    ax.plot(pp, np.sign(pp) * np.sqrt(np.abs(pp)), "k-", lw=1, label=r"$\bar Q=\sqrt{\bar p}$")
    for pb, qb, mk in points:
        ax.plot([pb], [qb], mk, mfc="none", mec="k" if mk == "o" else "#d32f2f", ms=10, mew=1.5)
    ax.set_xlabel(r"$\bar p = p/p_s$")
    ax.set_ylabel(r"$\bar Q$")
    return ax


def plot_c_rigid(
    ax_lin,
    ax_log,
    p: np.ndarray,
    Q: np.ndarray,
    branch: np.ndarray,
    names: Sequence[str],
    fits: Mapping[str, Mapping],
    *,
    rho_kg_m3: float = 1000.0,
    every: int = 1,
):
    """SI Fig. C a(i) linear and a(ii) log-log |Q| vs |p| for a rigid cone with the fitted
    Eq. 1 lines (C = 0.74 forward in blue, C = 0.61 impinging in red, as in the SI)."""
    colors = {"forward": "#1f4fb4", "impinging": "#d32f2f"}
    for name in ("forward", "impinging"):
        if name not in names:
            continue
        m = np.flatnonzero(branch == names.index(name))[::every]
        if m.size == 0:
            continue
        c = colors[name]
        ax_lin.plot(p[m], Q[m], ".", ms=2, color=c, alpha=0.4)
        ax_log.loglog(np.abs(p[m]), np.abs(Q[m]), ".", ms=2, color=c, alpha=0.4)
        if name in fits:
            f = fits[name]
            pp = np.linspace(np.min(p[m]), np.max(p[m]), 200)
            lab = f"C = {f['C']:.2f}"
            ax_lin.plot(pp, _eq1(pp, f["CS_mm2"], rho_kg_m3), "-", color=c, label=lab)
            pa = np.geomspace(max(np.min(np.abs(p[m])), 1e-2), np.max(np.abs(p[m])), 100)
            ax_log.loglog(pa, _eq1(pa, f["CS_mm2"], rho_kg_m3), "-", color=c, label=lab)
    for a in (ax_lin, ax_log):
        a.set_xlabel("p (Pa)" if a is ax_lin else "|p| (Pa)")
        a.set_ylabel("Q (mL/s)" if a is ax_lin else "|Q| (mL/s)")
        a.legend(fontsize="small", frameon=False)
    return ax_lin, ax_log


def plot_spike_sequences(
    ax, runs: Sequence[Mapping], *, r_b_mm: float = 12.7, offset_cm_s: float = 0.0
):
    """SI spike figure b: measured velocity u = Q / (pi r_b^2) (cm/s) against time for
    each base flow; ``runs`` = [{"t": s, "Q": mL/s, "label": str}, ...] (times relative
    to each run's start). The last spike of a run that collapsed the cone is marked."""
    area_cm2 = math.pi * (r_b_mm / 10.0) ** 2
    cmap = __import__("matplotlib").colormaps["viridis"]
    for i, r in enumerate(runs):
        u = np.asarray(r["Q"]) / area_cm2 + i * offset_cm_s
        col = cmap(i / max(len(runs) - 1, 1))
        ax.plot(np.asarray(r["t"]), u, "-", lw=0.8, color=col, label=r.get("label"))
        if r.get("t_last_spike") is not None:
            k = int(np.argmin(np.abs(np.asarray(r["t"]) - r["t_last_spike"])))
            ax.plot([r["t"][k]], [u[k]], "v", color=col, ms=6)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("u (cm/s)")
    ax.legend(fontsize="small", frameon=False)
    return ax
