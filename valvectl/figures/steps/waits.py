"""Waiting-time ensemble steps (Fig. 4c, SI Fréchet figure)."""

from __future__ import annotations

import numpy as np

from valvectl.figures.steps._common import scene_attrs, step_output


def _u0_star(scene) -> float:
    from valvectl.sim.threshold import u0_star

    return u0_star(scene.model.params(), x_div=scene.model.x_div)


def sim(scene, ctx) -> None:
    """The ensemble of ``valvectl simulate`` at ``U0 = U0* (1 + d)`` for the scene's
    distances, with ``U0_star`` and ``distance`` as /sim attributes (fit-wait reads the
    same U0*). Finished chunks are kept beside the output until it is written."""
    from valvectl.app.sim import simulate

    m, nz = scene.model, scene.noise
    us = _u0_star(scene)
    d = np.asarray(scene.distances, float)
    ctx.out.parent.mkdir(parents=True, exist_ok=True)  # the checkpoint goes beside it
    simulate(u0=us * (1.0 + d), n_runs=scene.n_runs, abar=m.abar, zeta=m.zeta, lam=m.lam,
             **_noise_kwargs(nz), t_max=scene.t_max, dt=scene.dt, x_div=m.x_div, seed=scene.seed, out=ctx.out,
             sim_attrs={"U0_star": us, "distance": d},
             root_attrs=scene_attrs(scene, ctx, "sim"))


def _noise_kwargs(nz) -> dict:
    """``simulate``'s noise arguments for the scene's [noise] table."""
    kind = ("ou" if nz.sigma > 0 else "none") if nz.kind == "ou" else nz.kind
    kw = {"noise": kind, "sigma": nz.sigma, "tau_c": nz.tau_c}
    if nz.kind == "quenched+ou":
        kw["sigma_ou"] = nz.sigma_ou
    return kw


def fit(scene, ctx) -> None:
    """``valvectl fit-wait`` on the ensemble, power law over ``0 < d <= fit_d_max``,
    with the scene's likelihood (censored; diverged = ``--diverged-only``)."""
    from valvectl.app.fits import fit_wait

    fit_wait(ctx.require("sim"), distance_range=(0.0, float(scene.fit_d_max)),
             likelihood=scene.likelihood, out=ctx.out,
             root_attrs=scene_attrs(scene, ctx, "fit"))


def laminar(scene, ctx) -> None:
    """Noise-free waiting time on a dense grid of distances (the cyan dashed curve)."""
    from valvectl.io.h5 import put, set_attrs
    from valvectl.sim.ensemble import laminar_wait

    lam = scene.laminar
    us = _u0_star(scene)
    d = np.geomspace(lam.d_min, lam.d_max, lam.n)
    tl = laminar_wait(us * (1 + d), scene.model.params(), t_max=scene.t_max, dt=scene.dt,
                      x_div=scene.model.x_div)
    with step_output(scene, ctx, "laminar") as f:
        g = f.create_group("laminar")
        put(g, "distance", d, units="1", description="(U0 - U0*)/U0*")
        put(g, "U0", us * (1 + d), units="1")
        put(g, "t_laminar", tl, units="1", description="tau; inf: no divergence by t_max")
        set_attrs(g, {"U0_star": us, "t_max": scene.t_max, "dt": scene.dt})
