"""Spike steps: the model's critical amplitude (Fig. 5) and single-spike responses, and
the measured spikes of a spike-sequence log (Fig. 5 black markers, SI spike figure b)."""

from __future__ import annotations

import numpy as np

from valvectl.figures.scenes import resolve
from valvectl.figures.steps._common import provenance, scene_attrs, step_output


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
    from valvectl.numerics import bisect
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
    def closes(u):
        dc = critical_amplitude(np.array([u]), p, spike_t=sp.t, spike_width=sp.width,
                                t_max=scene.t_max, dt=scene.dt, x_div=m.x_div, tol=1e-5)[0]
        return dc <= r.delta

    lo, hi = bisect(closes, 0.3 * us, us, max_iter=40)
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
def measured(scene, ctx) -> None:
    """Per run (clock segment): base flow, spikes, collapse; in the model's units
    (:func:`valvectl.app.sensors.measured_spikes`)."""
    from valvectl.app.sensors import measured_spikes
    from valvectl.io.sensors_h5 import write_measured_spikes

    src = ctx.require("sensors")
    cone_path = resolve(ctx.scene_path, scene.cone)
    r = measured_spikes(src, cone=cone_path, spike_sigma_s=scene.spike_sigma_s,
                        min_rise=scene.min_rise, collapse_drop=scene.collapse_drop,
                        reporter=ctx.reporter)
    write_measured_spikes(ctx.out, r.runs, r.spikes, r.attrs(_u0_star(scene)),
                          provenance(scene, ctx, "spikes", [src, cone_path]),
                          root_attrs=scene_attrs(scene, ctx, "spikes"))
