"""Model figures: x(tau) coloured by U0 (Fig. 4b, SI x-tau), x+-(U0) (SI saddle-node),
phase portraits (SI phase), the spike phase map (Fig. 5) and the single-spike response
(SI spike figure a).

Every function draws on the given ``Axes`` (arrays in, no file access, no ``show()``)
and returns it (or the mappable for a colour bar where noted). Quantities are the
model's dimensionless ones: ``x = h/r_o``, ``tau = omega t``, ``U = u/(omega L)``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "u0_colors",
    "plot_x_paths",
    "plot_saddle_node",
    "plot_phase_portrait",
    "plot_spike_phase",
    "plot_spike_response",
]

TAU_LABEL = r"$\tau = \omega t$"
X_LABEL = r"$x = h/r_o$"


def u0_colors(u0, *, cmap: str = "turbo", vmin=None, vmax=None):
    """A ``ScalarMappable`` and one colour per U0 (purple low .. red high, as the paper)."""
    import matplotlib as mpl

    u0 = np.asarray(u0, float)
    norm = mpl.colors.Normalize(
        vmin=u0.min() if vmin is None else vmin, vmax=u0.max() if vmax is None else vmax
    )
    sm = mpl.cm.ScalarMappable(norm=norm, cmap=mpl.colormaps[cmap])
    return sm, [sm.to_rgba(u) for u in u0]


def plot_x_paths(
    ax,
    t,
    x,
    u0,
    *,
    t_wait=None,
    x_div: float = 1.0,
    mappable=None,
    lw: float = 1.0,
    alpha: float = 1.0,
    mark_wait: bool = True,
    ylim=(-0.05, 1.05),
):
    """x(tau) of each U0 (rows of ``x``; ``x`` may be (nU, n_t) or (nU, repeats, n_t)),
    coloured by U0; ``t_wait`` (same leading shape, inf = none) marked by a dot at
    ``x_div`` with a dotted drop line.

    Returns the ``ScalarMappable`` for a colour bar.
    """
    x = np.asarray(x, float)
    if x.ndim == 2:
        x = x[:, None, :]
    tw = None if t_wait is None else np.asarray(t_wait, float).reshape(x.shape[:2])
    sm, cols = mappable or u0_colors(u0)
    if mappable is not None:
        cols = [sm.to_rgba(u) for u in np.asarray(u0, float)]
    for i in range(x.shape[0]):
        for r in range(x.shape[1]):
            ax.plot(t, x[i, r], color=cols[i], lw=lw, alpha=alpha)
            if mark_wait and tw is not None and np.isfinite(tw[i, r]):
                ax.plot([tw[i, r]], [x_div], "o", ms=3.5, color=cols[i], mec="k", mew=0.4, zorder=5)
    ax.axhline(x_div, color="0.5", lw=0.6, ls="--")
    ax.set_xlim(float(t[0]), float(t[-1]))
    ax.set_ylim(*ylim)
    ax.set_xlabel(TAU_LABEL)
    ax.set_ylabel(X_LABEL)
    return sm


def plot_saddle_node(ax, u0, x_minus, x_plus, *, u0_sn: float, u0_star: float | None = None):
    """x_- (stable, solid) and x_+ (saddle, dashed) against U0; the saddle-node point
    and, if given, the noise-free threshold U0*."""
    u0 = np.asarray(u0, float)
    ax.plot(u0, x_minus, "-", color="tab:purple", lw=1.6, label=r"$x_-$ (stable node)")
    ax.plot(u0, x_plus, "--", color="tab:green", lw=1.6, label=r"$x_+$ (saddle)")
    ok = np.isfinite(x_minus)
    if ok.any():
        j = np.flatnonzero(ok)[-1]
        xs = 0.5 * (x_minus[j] + x_plus[j])
        ax.plot([u0_sn], [xs], "o", color="k", ms=5, label=f"saddle-node, $U_0$ = {u0_sn:.3f}")
    if u0_star is not None:
        ax.axvline(
            u0_star, color="tab:red", lw=0.8, ls=":", label=f"$U_0^*$ = {u0_star:.4f} (from rest)"
        )
    ax.set_xlabel(r"$U_0 = u_0/(\omega L)$")
    ax.set_ylabel(r"equilibria $x_\pm$")
    ax.set_xlim(u0[0], u0[-1])
    ax.legend(fontsize="small", frameon=False, loc="center left")
    return ax


def plot_phase_portrait(
    ax,
    xs,
    ys,
    basin,
    separatrices,
    *,
    rest_x=None,
    rest_y=None,
    x_minus=None,
    x_plus=None,
    title=None,
    params=None,
    u0=None,
):
    """Basin of ``x_-`` (blue), separatrix (dashed), saddle (green open circle), node
    (magenta cross), the rest initial condition (black dot) and its trajectory (grey);
    with ``params`` and ``u0`` a light stream plot of the flow."""
    import matplotlib as mpl

    b = np.asarray(basin)
    cmap = mpl.colors.ListedColormap(["#ffffff", "#ffe0d6", "#cfe3ff"])  # undecided/div/basin
    ax.pcolormesh(xs, ys, b + 1, cmap=cmap, vmin=-0.5, vmax=2.5, shading="nearest", rasterized=True)
    if params is not None and u0 is not None:
        X, Y = np.meshgrid(xs[::6], ys[::6])
        p = params
        A = (u0 - 2 * p.zeta) * Y + X * X / p.lam - (1 - u0 * u0) * X + u0 * u0 * p.abar
        ax.streamplot(X, Y, Y, A, color="0.75", density=0.7, linewidth=0.5, arrowsize=0.6)
    for k, br in enumerate(separatrices):
        br = np.asarray(br)
        ax.plot(br[:, 0], br[:, 1], "k--", lw=1.2, label="separatrix" if k == 0 else None)
    if rest_x is not None:
        ax.plot(rest_x, rest_y, "-", color="0.35", lw=0.8, label="trajectory from rest")
    if x_plus is not None and np.isfinite(x_plus):
        ax.plot(
            [x_plus], [0], "o", mfc="none", mec="tab:green", ms=8, mew=1.8, label=r"saddle $x_+$"
        )
    if x_minus is not None and np.isfinite(x_minus):
        ax.plot([x_minus], [0], "x", color="m", ms=8, mew=2, label=r"node $x_-$")
    ax.plot([0], [0], "o", color="k", ms=5, label="initial condition")
    ax.set_xlim(xs[0], xs[-1])
    ax.set_ylim(ys[0], ys[-1])
    ax.set_xlabel(X_LABEL)
    ax.set_ylabel(r"$y = dx/d\tau$")
    if title:
        ax.set_title(title, fontsize="medium")
    return ax


def plot_spike_phase(
    ax, u0_ratio, delta_grid, t_wait_grid, *, boundary=None, measured=None, unmeasured=None
):
    """Fig. 5: terminal state after one spike in the (U0/U0*, Delta/U0*) plane.

    Parameters
    ----------
    u0_ratio : (nU,) U0/U0* (map columns).
    delta_grid : (nD,) Delta/U0* (map rows).
    t_wait_grid : (nD, nU) waiting time after the spike, inf = converged.
    boundary : (u0_ratio, delta_c_over_u0) arrays, the bisected critical amplitude
        relative to U0 (drawn as Delta_c/U0* = delta_c U0/U0*).
    measured : dict with ``u0_ratio``, ``delta_over_u0_star`` (and optional ``label``):
        filled black squares (last spike, the cone collapsed).
    unmeasured : same keys: open squares (largest spike, no collapse: a lower bound).
    """
    r = np.asarray(u0_ratio, float)
    d = np.asarray(delta_grid, float)
    tw = np.asarray(t_wait_grid, float)
    R, D = np.meshgrid(r, d)
    div = np.isfinite(tw)
    ax.plot(R[~div], D[~div], "o", ms=3, color="tab:blue", label="converges (model)")
    ax.plot(R[div], D[div], "o", ms=3, color="tab:red", label="diverges (model)")
    if boundary is not None:
        br, bd = (np.asarray(v, float) for v in boundary)
        ok = np.isfinite(bd) & (bd > 0)
        ax.plot(
            br[ok],
            bd[ok] * br[ok],
            "-",
            color="k",
            lw=1.2,
            label=r"boundary $\Delta_c$ (bisection)",
        )
    for dct, kw in ((measured, {"mfc": "k"}), (unmeasured, {"mfc": "none"})):
        if dct is not None and len(dct["u0_ratio"]):
            ax.plot(
                dct["u0_ratio"],
                dct["delta_over_u0_star"],
                "s",
                color="k",
                ms=6,
                label=dct.get("label"),
                **kw,
            )
    ax.set_xlabel(r"$U_0/U_0^*$")
    ax.set_ylabel(r"$\Delta/U_0^*$")
    ax.set_ylim(0, float(d.max()) * 1.04)
    return ax


def plot_spike_response(ax, t, x, u0, *, spike_t: float, x_div: float = 1.0, mappable=None):
    """SI spike figure a: x(t) after one spike for several U0 (colour = U0); the spike
    centre is marked. ``t`` in the unit to show (s or tau)."""
    sm = plot_x_paths(ax, t, x, u0, x_div=x_div, mappable=mappable, t_wait=None, mark_wait=False)
    ax.axvline(spike_t, color="0.3", lw=0.8, ls=":")
    ax.annotate(
        "spike",
        xy=(spike_t, 0.9),
        xytext=(4, 0),
        textcoords="offset points",
        fontsize="small",
        color="0.3",
    )
    return sm
