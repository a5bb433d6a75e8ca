"""Video figures: Fig. 1c,f (orifice size vs time at several flow rates), Fig. 2 (frames
with the measured outline and the red / blue dS regions), Fig. 4a (dS/S vs time coloured
by flow rate).

Every function takes an ``Axes`` (and arrays, e.g. what ``analyze-video --out`` writes in
``/video``), draws, and returns the ``Axes``; no file access, no ``show()``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

RED, BLUE = "#d32f2f", "#1f4fb4"


def _norm_cmap(values, cmap):
    import matplotlib as mpl

    v = np.asarray(values, float)
    lo, hi = (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)
    norm = mpl.colors.Normalize(lo, hi if hi > lo else lo + 1)
    return norm, mpl.colormaps[cmap]


def _colorbar(ax, norm, cmap, label):
    import matplotlib as mpl

    sm = mpl.cm.ScalarMappable(norm=norm, cmap=cmap)
    ax.figure.colorbar(sm, ax=ax, label=label)


def fig1cf(ax, runs: Sequence[tuple[float, np.ndarray, np.ndarray]], *, relative: bool = True,
           area_units: str = "mm$^2$", cmap: str = "plasma", colorbar: bool = True):
    """Orifice size S(t) for several flow rates.

    ``runs``: ``(Q_mL_s, t_s, area)`` per recording (area in ``area_units``; NaN frames
    are gaps). ``relative``: plot S / S(t=first frame).
    """
    norm, cm = _norm_cmap([r[0] for r in runs], cmap)
    for q, t, s in sorted(runs, key=lambda r: r[0]):
        s = np.asarray(s, float)
        y = s / s[np.isfinite(s)][0] if relative and np.isfinite(s).any() else s
        ax.plot(np.asarray(t) - t[0], y, color=cm(norm(q)), lw=1.2)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("S / S$_0$" if relative else f"S ({area_units})")
    if colorbar and runs:
        _colorbar(ax, norm, cm, "Q (mL/s)")
    return ax


def fig2(ax, crop: np.ndarray, cov: np.ndarray | None, cov_ref: np.ndarray, *,
         title: str | None = None, alpha: float = 0.55):
    """One frame with the red (gained) / blue (lost) regions against the reference and
    the measured outline (coverage 0.5, yellow; reference dashed white)."""
    ax.imshow(crop, cmap="gray", interpolation="nearest")
    h, w = crop.shape
    if cov is not None:
        d = np.asarray(cov, float) - cov_ref
        rgba = np.zeros((h, w, 4))
        red = np.clip(d, 0, 1)
        blue = np.clip(-d, 0, 1)
        rgba[..., 0] = np.where(red > 0, 0.83, 0.12)
        rgba[..., 1] = np.where(red > 0, 0.18, 0.31)
        rgba[..., 2] = np.where(red > 0, 0.18, 0.71)
        rgba[..., 3] = alpha * np.maximum(red, blue)
        ax.imshow(rgba, interpolation="nearest")
        if np.nanmax(cov) > 0.5:
            ax.contour(cov, levels=[0.5], colors=["#ffe600"], linewidths=1.0)
    ax.contour(cov_ref, levels=[0.5], colors=["white"], linewidths=0.8, linestyles="--")
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=8)
    return ax


def fig4a(ax, runs: Sequence[tuple[float, np.ndarray, np.ndarray]], *, cmap: str = "viridis",
          colorbar: bool = True):
    """Orifice deformation dS/S vs time, one curve per flow rate (colour bar).

    ``runs``: ``(Q_mL_s, t_s, dS_over_S)`` per recording.
    """
    norm, cm = _norm_cmap([r[0] for r in runs], cmap)
    for q, t, y in sorted(runs, key=lambda r: r[0]):
        ax.plot(np.asarray(t) - t[0], y, color=cm(norm(q)), lw=1.0)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$\delta S / S$")
    if colorbar and runs:
        _colorbar(ax, norm, cm, "Q (mL/s)")
    return ax
