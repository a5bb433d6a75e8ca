"""Video figures: Fig. 1c,f (orifice size vs time at several flow rates), Fig. 2 (frames
with the measured outline and the red / blue dS regions), Fig. 4a (dS/S vs time coloured
by flow rate).

Every function takes an ``Axes`` (and arrays, e.g. what ``analyze-video --out`` writes in
``/video`` or the figure step writes in ``/runs/NAME``), draws, and returns the ``Axes``;
no file access, no ``show()``. :mod:`valvectl.figures.registry` composes the paper's
figures from these.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: colour of the flow rate (Q, mL/s) in Fig. 1c,f and 4a
FLOW_CMAP = "turbo"


def flow_mappable(flows: Sequence[float], cmap: str = FLOW_CMAP):
    """A ``ScalarMappable`` from the flow rates' range (for the curves and a colour bar)."""
    import matplotlib as mpl

    lo, hi = (min(flows), max(flows)) if len(flows) else (0.0, 1.0)
    return mpl.cm.ScalarMappable(
        norm=mpl.colors.Normalize(vmin=lo, vmax=hi), cmap=mpl.colormaps[cmap]
    )


def _colorbar(ax, sm, label: str = "Q (mL/s)"):
    cb = ax.figure.colorbar(sm, ax=ax, pad=0.02, fraction=0.05)
    cb.set_label(label)
    return cb


def fig1cf(
    ax,
    runs: Sequence[tuple],
    *,
    relative: bool = True,
    area_units: str = "mm$^2$",
    cmap: str = FLOW_CMAP,
    colorbar: bool = True,
    title: str | None = None,
):
    """Orifice size S(t) for several flow rates, t in ms.

    ``runs``: ``(Q_mL_s, t_s, area)`` or ``(Q_mL_s, t_s, area, S_ref)`` per recording (area
    in ``area_units``; NaN frames are gaps). ``relative``: plot S / S_ref (without S_ref:
    S / its first finite value).
    """
    sm = flow_mappable([r[0] for r in runs], cmap)
    for q, t, s, *ref in sorted(runs, key=lambda r: r[0]):
        s = np.asarray(s, float)
        if relative:
            s_ref = ref[0] if ref else (s[np.isfinite(s)][0] if np.isfinite(s).any() else 1.0)
            s = s / s_ref
        ax.plot(1e3 * np.asarray(t), s, "-", lw=1.1, color=sm.to_rgba(q))
    ax.set_xlabel("t (ms)")
    ax.set_ylabel(r"orifice area $S/S_{ref}$" if relative else f"S ({area_units})")
    if relative:
        ax.set_ylim(-0.03, None)
    if title:
        ax.set_title(title, fontsize="medium")
    if colorbar and runs:
        _colorbar(ax, sm)
    return ax


def fig2(
    ax,
    crop: np.ndarray,
    cov: np.ndarray | None,
    cov_ref: np.ndarray,
    *,
    title: str | None = None,
    mm_per_px: float | None = None,
    scale: int = 2,
):
    """One frame (grey crop) with the red (gained) / blue (lost) regions against the
    reference coverage ``cov_ref``, the measured outline (coverage 0.5, yellow) and the
    reference outline (white dots): :func:`valvectl.video.overlay.annotate`, drawn at
    ``scale`` x, axes in mm with ``mm_per_px`` (else px)."""
    from valvectl.video.overlay import annotate

    img = annotate(crop, cov, cov_ref, scale=scale)
    h, w = img.shape[:2]
    k = mm_per_px or 1
    ax.imshow(img, extent=(0, w / scale * k, h / scale * k, 0))
    if title:
        ax.set_title(title, fontsize="small")
    ax.set_xlabel("x (mm)" if mm_per_px else "x (px)")
    ax.tick_params(labelsize="x-small")
    return ax


def fig2_legend(fig):
    """The figure-level legend of Fig. 2 (what red, blue and the contour mean)."""
    from matplotlib.patches import Patch

    return fig.legend(
        handles=[
            Patch(color="red", label="opened vs reference frame"),
            Patch(color="blue", label="closed vs reference frame"),
            Patch(color="gold", label="measured contour"),
        ],
        loc="outside lower center",
        ncol=3,
        fontsize="x-small",
        frameon=False,
    )


def fig4a(
    ax,
    runs: Sequence[tuple[float, np.ndarray, np.ndarray]],
    *,
    cmap: str = FLOW_CMAP,
    colorbar: bool = True,
):
    """Orifice deformation dS/S vs time (ms), one curve per flow rate (colour bar).

    ``runs``: ``(Q_mL_s, t_s, dS_over_S)`` per recording.
    """
    sm = flow_mappable([r[0] for r in runs], cmap)
    for q, t, y in sorted(runs, key=lambda r: r[0]):
        ax.plot(1e3 * np.asarray(t), y, "-", lw=1.0, color=sm.to_rgba(q))
    ax.set_xlabel("t (ms)")
    ax.set_ylabel(r"$\delta S/S$")
    if runs:
        ax.set_ylim(0, min(1.05, 1.1 * max(np.nanmax(r[2]) for r in runs)))
    if colorbar and runs:
        _colorbar(ax, sm)
    return ax
