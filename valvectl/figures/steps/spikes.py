"""Spike steps: the model's critical amplitude (Fig. 5) and single-spike responses, and
the measured spikes of a spike-sequence log (Fig. 5 black markers, SI spike figure b)."""

from __future__ import annotations

import math

import numpy as np

from valvectl.figures.scenes import resolve
from valvectl.figures.steps._common import scene_attrs, step_output


def _u0_star(scene) -> float:
    from valvectl.sim.threshold import u0_star

    return u0_star(scene.model.params(), x_div=scene.model.x_div)


def scan(scene, ctx) -> None:
    """``valvectl spike-scan`` (bisected ``Delta_c/U0``) over ``U0 = (U0/U0*) U0*``, plus
    the terminal-state map on the rectangular grid ``Delta/U0* x U0/U0*`` of the paper's
    Fig. 5 (``/spike/map_*``; each cell one noise-free run with that spike)."""
    from valvectl.app.sim import SpikeMap, spike_scan

    m, sp = scene.model, scene.spike
    us = _u0_star(scene)
    ratio = np.asarray(scene.u0_over_star, float)
    u0 = us * ratio
    grid = np.asarray(scene.delta_grid, float)      # Delta / U0*
    tw = spike_map(u0, grid * us, scene)
    ctx.out.parent.mkdir(parents=True, exist_ok=True)  # the checkpoint goes beside it
    spike_scan(u0=u0, abar=m.abar, zeta=m.zeta, lam=m.lam, x_div=m.x_div, spike_t=sp.t,
               spike_width=sp.width, t_max=scene.t_max, dt=scene.dt, out=ctx.out,
               spike_attrs={"U0_star": us}, spike_map=SpikeMap(ratio, grid, tw),
               root_attrs=scene_attrs(scene, ctx, "scan"))


def spike_map(u0: np.ndarray, delta_abs: np.ndarray, scene) -> np.ndarray:
    """Waiting time (tau, inf = converged) after one spike of absolute amplitude
    ``Delta`` on each ``U0``: shape (len(delta_abs), len(u0)).

    Same integrator as ``spike-scan`` (rk4 at the scene's dt, the spike evaluated at the
    stage times), through the simulator's prescribed-noise kernel: one compiled call per
    cell instead of an ensemble set-up per cell.
    """
    import math

    from valvectl.sim.kernel import METHOD_CODE, wait_given_noise
    from valvectl.sim.stepcheck import check_dt

    m, sp = scene.model, scene.spike
    p = m.params()
    check_dt("rk4", scene.dt, p, float(np.max(u0) + np.max(delta_abs)), m.x_div)
    n_steps = int(math.ceil(scene.t_max / scene.dt - 1e-9))
    tt = np.arange(2 * n_steps + 1) * (scene.dt / 2)       # rk4 sub-grid
    g = np.exp(-(tt - sp.t) ** 2 / (2 * sp.width ** 2))
    out = np.empty((len(delta_abs), len(u0)))
    for i, d in enumerate(delta_abs):
        xi = d * g
        for j, u in enumerate(u0):
            out[i, j] = wait_given_noise(float(u), xi, METHOD_CODE["rk4"], p.abar, p.zeta,
                                         p.lam, float(scene.dt), n_steps, float(scene.t_max),
                                         float(m.x_div))
    return out


def response(scene, ctx) -> None:
    """x(tau) after one spike of ``Delta = delta U0`` at ``spike.t`` for each U0, and the
    smallest U0 that diverges with that spike (bisection on U0)."""
    from valvectl.io.h5 import put, set_attrs
    from valvectl.sim.ensemble import simulate_paths
    from valvectl.sim.noise import Noise
    from valvectl.sim.spike import critical_amplitude

    m, sp, r = scene.model, scene.spike, scene.response
    p = m.params()
    us = _u0_star(scene)
    nz = Noise("spike", 0.0, spike_amp=r.delta, spike_t=sp.t, spike_width=sp.width)
    xs, us_ = [], []
    for u in r.u0:
        tr = simulate_paths(float(u), 1, p, nz, t_max=scene.t_max, dt=scene.dt,
                            x_div=m.x_div)
        xs.append(tr["x"][0])
        us_.append(tr["u"][0])
    # threshold with the spike: smallest U0 whose Delta_c/U0 <= delta (Delta_c decreases
    # with U0); bisection on U0 in [0.3 U0*, U0*]
    lo, hi = 0.3 * us, us
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        dc = critical_amplitude(np.array([mid]), p, spike_t=sp.t, spike_width=sp.width,
                                t_max=scene.t_max, dt=scene.dt, x_div=m.x_div, tol=1e-5)[0]
        if dc <= r.delta:
            hi = mid
        else:
            lo = mid
    with step_output(scene, ctx, "response") as f:
        g = f.create_group("response")
        put(g, "t", tr["t"], units="1", description="tau")
        put(g, "U0", np.asarray(r.u0, float), units="1")
        put(g, "x", np.stack(xs), units="1", description="(nU, n_t); NaN after divergence")
        put(g, "U", np.stack(us_), units="1", description="U0 + spike")
        set_attrs(g, {"delta": r.delta, "spike_t": sp.t, "spike_width": sp.width,
                      "U0_star": us, "U0_star_spike": 0.5 * (lo + hi),
                      "abar": m.abar, "zeta": m.zeta, "lambda": m.lam})


# ------------------------------------------------------------------ measured spikes
def detect_spikes(t: np.ndarray, Q: np.ndarray, *, spike_sigma_s: float = 0.5,
                  min_rise: float = 0.04, collapse_drop: float = 0.5,
                  min_sep_s: float = 2.0) -> dict:
    """Gaussian spikes injected on a steady base flow, and whether the cone collapsed.

    The amplitude is the least-squares amplitude of a Gaussian of the known width
    (matched filter ``A(t) = sum (Q - Q0) g / sum g^2``), which averages the flow noise
    over the spike instead of taking a noisy maximum.

    Parameters
    ----------
    t, Q : ndarray (n,)
        One run (s, mL/s), time increasing, starting from rest.
    spike_sigma_s : float
        Gaussian width of the injected spikes (s).
    min_rise : float
        A spike: a local maximum of ``A`` above ``min_rise Q0``.
    collapse_drop : float
        Collapsed: Q falls below ``(1 - collapse_drop) Q0`` after having reached Q0.

    Returns
    -------
    dict: ``Q0`` (mL/s, median of the steady samples), ``t_spike`` (s), ``amplitude``
    (``A/Q0``, i.e. Delta/U0; for the spike cut by the collapse: the highest smoothed
    flow before it), ``collapsed``, ``t_collapse`` (s or NaN), ``last`` (index
    of the last spike before the collapse; -1: none).
    """
    t, Q = np.asarray(t, float), np.asarray(Q, float)
    q95 = float(np.quantile(Q, 0.95))
    q0 = float(np.median(Q[Q > 0.5 * q95]))
    up = np.flatnonzero(Q >= 0.9 * q0)
    start = int(up[0]) if up.size else 0
    dt = float(np.median(np.diff(t)))
    half = max(2, int(round(3 * spike_sigma_s / dt)))
    k = np.arange(-half, half + 1) * dt
    g = np.exp(-k * k / (2 * spike_sigma_s ** 2))
    sm = np.convolve(Q, np.ones(5) / 5, mode="same")
    low = np.flatnonzero((sm < (1.0 - collapse_drop) * q0) & (np.arange(t.size) > start))
    collapsed = bool(low.size)
    stop = int(low[0]) if collapsed else t.size
    a = np.full(t.size, -np.inf)
    for i in range(start + half, stop - half):
        a[i] = float(np.dot(Q[i - half:i + half + 1] - q0, g) / np.dot(g, g))
    peaks: list[int] = []
    for i in np.flatnonzero(a > min_rise * q0):
        lo, hi = max(0, i - half), min(t.size, i + half + 1)
        if a[i] < a[lo:hi].max():
            continue
        if peaks and t[i] - t[peaks[-1]] < min_sep_s:
            if a[i] > a[peaks[-1]]:
                peaks[-1] = int(i)
            continue
        peaks.append(int(i))
    amps = [a[i] / q0 for i in peaks]
    if collapsed:
        # the spike that collapses the cone is cut by the collapse: the matched filter
        # would see the drop; take the highest smoothed flow before the collapse instead
        w0 = t[stop] - 4 * spike_sigma_s
        keep = [j for j, i in enumerate(peaks) if t[i] < w0]
        peaks, amps = [peaks[j] for j in keep], [amps[j] for j in keep]
        win = np.flatnonzero((t >= w0) & (np.arange(t.size) < stop))
        if win.size:
            i = int(win[np.argmax(sm[win])])
            if sm[i] - q0 > min_rise * q0:
                peaks.append(i)
                amps.append((sm[i] - q0) / q0)
    amp = np.asarray(amps, float)
    return {"Q0": q0, "t_spike": t[peaks] if peaks else np.zeros(0), "amplitude": amp,
            "collapsed": collapsed, "t_collapse": float(t[stop]) if collapsed else np.nan,
            "last": len(peaks) - 1 if collapsed and peaks else -1}


def measured(scene, ctx) -> None:
    """Per run (clock segment): base flow, spikes, collapse; in the model's units
    (``U0 = Q0/(pi r_b^2)/(omega L)``, the cone's omega and L)."""
    from valvectl.config import load_cone
    from valvectl.io.h5 import open_h5, put_table, set_attrs
    from valvectl.sim.params import from_cone

    src = ctx.require("sensors")
    with open_h5(src, require=["sensors/t", "sensors/Q", "sensors/segment"]) as f:
        t = f["sensors/t"][()]
        Q = f["sensors/Q"][()]
        seg = f["sensors/segment"][()]
        clipped = f["sensors/clipped"][()] if "sensors/clipped" in f else np.zeros(t.size, bool)
    cone_path = resolve(ctx.scene_path, scene.cone)
    cone = load_cone(cone_path)
    cp = from_cone(cone)
    area_mm2 = math.pi * cone.geometry.r_b_mm ** 2
    us = _u0_star(scene)
    runs = {"segment": [], "Q0_mL_s": [], "U0": [], "n_spikes": [], "collapsed": [],
            "delta_last": [], "t_last_s": [], "t_collapse_s": [], "t_start_s": [],
            "t_end_s": []}
    spikes = {"segment": [], "t_s": [], "delta": []}
    for s in np.unique(seg):
        m = (seg == s) & ~clipped.astype(bool)
        if m.sum() < 20:
            continue
        r = detect_spikes(t[m], Q[m], spike_sigma_s=scene.spike_sigma_s,
                          min_rise=scene.min_rise, collapse_drop=scene.collapse_drop)
        u0 = r["Q0"] * 1e3 / area_mm2 / cp.velocity_scale_mm_s
        runs["segment"].append(int(s))
        runs["Q0_mL_s"].append(r["Q0"])
        runs["U0"].append(u0)
        runs["n_spikes"].append(len(r["amplitude"]))
        runs["collapsed"].append(int(r["collapsed"]))
        k = r["last"]
        runs["delta_last"].append(float(r["amplitude"][k]) if k >= 0 else math.nan)
        runs["t_last_s"].append(float(r["t_spike"][k]) if k >= 0 else math.nan)
        runs["t_collapse_s"].append(r["t_collapse"])
        runs["t_start_s"].append(float(t[m][0]))
        runs["t_end_s"].append(float(t[m][-1]))
        for ts, a in zip(r["t_spike"], r["amplitude"], strict=True):
            spikes["segment"].append(int(s))
            spikes["t_s"].append(float(ts))
            spikes["delta"].append(float(a))
    with step_output(scene, ctx, "spikes", [src, cone_path]) as f:
        g = f.create_group("measured")
        put_table(g, "runs", {k: np.asarray(v) for k, v in runs.items()},
                  units={"segment": "1", "Q0_mL_s": "mL/s", "U0": "1", "n_spikes": "1",
                         "collapsed": "1", "delta_last": "1", "t_last_s": "s",
                         "t_collapse_s": "s", "t_start_s": "s", "t_end_s": "s"})
        put_table(g, "spikes", {k: np.asarray(v) for k, v in spikes.items()},
                  units={"segment": "1", "t_s": "s", "delta": "1"})
        set_attrs(g, {"U0_star": us, "omega_per_s": cp.omega_per_s,
                      "velocity_scale_mm_s": cp.velocity_scale_mm_s,
                      "r_b_mm": cone.geometry.r_b_mm,
                      "definition": "delta = peak Q / Q0 - 1 (= Delta/U0); U0 = Q0/(pi r_b^2)"
                                    "/(omega L); delta_last: last spike before collapse"})
