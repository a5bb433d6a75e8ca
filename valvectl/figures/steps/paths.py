"""Sample trajectories x(tau) (Fig. 4b, SI x-tau figure)."""

from __future__ import annotations

import numpy as np

from valvectl.figures.steps._common import step_output


def paths(scene, ctx) -> None:
    """For each noise level and U0: ``repeats`` trajectories from rest, with their
    waiting times (the same noise as runs 0..repeats-1 of the ensemble over ``u0``)."""
    from valvectl.io.h5 import put, set_attrs
    from valvectl.sim.ensemble import simulate_ensemble, simulate_paths
    from valvectl.sim.noise import Noise
    from valvectl.sim.threshold import u0_star

    m = scene.model
    p = m.params()
    u0 = np.asarray(scene.u0, float)
    us = u0_star(p, x_div=m.x_div)
    with step_output(scene, ctx, "paths") as f:
        top = f.create_group("paths")
        put(top, "U0", u0, units="1")
        set_attrs(top, {"U0_star": us, "abar": m.abar, "zeta": m.zeta, "lambda": m.lam,
                        "x_div": m.x_div, "t_max": scene.t_max, "dt": scene.dt,
                        "sigmas": list(map(float, scene.sigmas)), "tau_c": scene.tau_c})
        for k, sig in enumerate(scene.sigmas):
            nz = Noise("ou", float(sig), scene.tau_c) if sig > 0 else Noise.none()
            xs = []
            for iu, u in enumerate(u0):
                tr = simulate_paths(float(u), scene.repeats, p, nz, t_max=scene.t_max,
                                    dt=scene.dt, x_div=m.x_div, seed=scene.seed, iu=iu)
                xs.append(tr["x"])
            tw = simulate_ensemble(u0, scene.repeats, p, nz, t_max=scene.t_max, dt=scene.dt,
                                   x_div=m.x_div, seed=scene.seed)
            g = top.create_group(f"sigma_{k}")
            put(g, "t", tr["t"], units="1", description="tau")
            put(g, "x", np.stack(xs), units="1", compress=True,
                description="(nU, repeats, n_t); NaN after divergence")
            put(g, "t_wait", tw, units="1", description="(nU, repeats); inf: none")
            g.attrs["sigma"] = float(sig)
