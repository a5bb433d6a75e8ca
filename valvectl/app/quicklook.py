"""``valvectl plot FILE.h5``: a quick look at any valvectl output, one panel per product
it holds, drawn by the functions of :mod:`valvectl.plotting` (each takes an Axes):

- ``/pq`` (fit-c): the p-Q loop per branch with Eq. 1; ``/sensors`` (ingest) without
  ``/pq``: the p-Q loop and p(t), Q(t);
- ``/video`` (analyze-video): S(t) and dS(t) against t in s;
- ``/sim`` (simulate): the waiting-time histograms per U0;
- ``/spike`` (spike-scan): Delta_c(U0)/U0, and the (U0, Delta) map when it has one;
- ``/pulse`` (pulse-scan): U0_c against Omega per amplitude.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from valvectl.errors import DataError

#: panel drawers by group, in the order the panels are laid out
_ORDER = ("pq", "sensors", "video", "sim", "spike", "pulse")


def _pq(path, axes):
    from valvectl.io.sensors_h5 import read_pq
    from valvectl.plotting.pq import plot_pq_branches, plot_pq_timeseries

    r = read_pq(path)
    res = r.results or {}
    plot_pq_branches(
        axes[0],
        r.p,
        r.Q,
        r.branch,
        r.branch_names,
        fits=res.get("branches"),
        p_star=res.get("p_star"),
        Q_star=res.get("Q_star"),
    )
    axes[0].set_title("/pq: p-Q loop per branch")
    plot_pq_timeseries(axes[1], r.t, r.p, r.Q)
    axes[1].set_title("/pq: p(t), Q(t)")


def _sensors(path, axes):
    from valvectl.io.sensors_h5 import read_sensors
    from valvectl.plotting.pq import plot_pq_timeseries

    r = read_sensors(path)
    axes[0].plot(r.p, r.Q, ".", ms=1.5, color="0.3")
    axes[0].set(xlabel="p (Pa)", ylabel="Q (mL/s)", title="/sensors: p-Q loop")
    plot_pq_timeseries(axes[1], r.t, r.p, r.Q)
    axes[1].set_title("/sensors: p(t), Q(t)")


def _video(path, axes):
    from valvectl.io.video_h5 import read_video

    v = read_video(path)
    units = v.attrs.get("area_units", "px^2")
    axes[0].plot(v.t, v.area, "-", lw=1, label="S")
    axes[0].set(xlabel="t (s)", ylabel=f"S ({units})", title="/video: orifice area S(t)")
    axes[1].plot(v.t, v.dS, "-", lw=1, color="C3")
    axes[1].set(xlabel="t (s)", ylabel=f"dS ({units})", title="/video: dS(t) vs reference")
    for t in np.atleast_1d(v.closure_t):
        for ax in axes[:2]:
            ax.axvline(t, color="k", ls=":", lw=0.8)


def _sim(path, axes):
    from valvectl.io.sim_h5 import read_sim
    from valvectl.plotting.frechet import plot_wait_histograms

    s = read_sim(path)
    plot_wait_histograms(axes[0], s.t_wait, labels=[f"U0={u:.4g}" for u in s.U0])
    axes[0].set_title(f"/sim: waiting times ({s.t_wait.shape[1]} runs per U0)")
    axes[0].legend(fontsize="small")
    axes[1].plot(s.U0, np.isfinite(s.t_wait).mean(axis=1), "o-", ms=3)
    axes[1].set(
        xlabel="U0",
        ylabel="fraction closed by t_max",
        ylim=(-0.03, 1.03),
        title="/sim: fraction of runs diverged",
    )


def _spike(path, axes):
    from valvectl.io.sim_h5 import read_spike

    s = read_spike(path)
    axes[0].plot(s.U0, s.delta_c, "o-", ms=3)
    axes[0].set(xlabel="U0", ylabel="Delta_c / U0", title="/spike: critical spike amplitude")
    if s.delta_grid is not None and s.t_wait is not None:
        from valvectl.plotting.model import plot_spike_phase

        u0_star = float(s.attrs.get("U0_star", np.nan))
        ratio = s.U0 / u0_star if np.isfinite(u0_star) else s.U0
        plot_spike_phase(axes[1], ratio, s.delta_grid, s.t_wait)
        axes[1].set_title("/spike: (U0, Delta) map")


def _pulse(path, axes):
    from valvectl.io.pulse_h5 import read_pulse_scan

    p = read_pulse_scan(path)
    for i, a in enumerate(p.amp):
        axes[0].plot(p.omega, p.u0_c[i], "o-", ms=3, label=f"A = {a:g}")
    axes[0].set(xlabel="Omega (tau units)", ylabel="U0_c", title="/pulse: critical mean flow")
    axes[0].legend(fontsize="small")


_PANELS: dict[str, tuple[int, Callable]] = {
    "pq": (2, _pq),
    "sensors": (2, _sensors),
    "video": (2, _video),
    "sim": (2, _sim),
    "spike": (2, _spike),
    "pulse": (1, _pulse),
}


def groups_of(path: str | os.PathLike) -> list[str]:
    """The product groups of an output file that :func:`quicklook` can draw."""
    from valvectl.io.h5 import open_h5

    with open_h5(path) as f:
        have = [g for g in _ORDER if g in f]
    if "pq" in have and "sensors" in have:
        have.remove("sensors")
    return have


def quicklook(
    path: str | os.PathLike, out: str | os.PathLike | None = None, *, dpi: int = 110
) -> Path:
    """Draw every product of ``path`` (a row of panels each) into ``out`` (PNG, atomic;
    default ``FILE.png`` beside the input); ``DataError`` when it holds none."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from valvectl.io.identify_h5 import write_figure

    path = Path(path)
    have = groups_of(path)
    if not have:
        raise DataError(f"no plottable group (expected one of /{', /'.join(_ORDER)})", path=path)
    out = path.with_suffix(".png") if out is None else Path(out)
    fig, axes = plt.subplots(
        len(have), 2, figsize=(10, 3.6 * len(have)), squeeze=False, layout="constrained"
    )
    try:
        for row, g in zip(axes, have, strict=True):
            n, draw = _PANELS[g]
            draw(path, row)
            for ax in row[n:]:
                ax.set_axis_off()
        fig.suptitle(path.name)
        write_figure(out, fig, dpi=dpi)
    finally:
        plt.close(fig)
    return out
