"""Waiting-time ensemble steps (Fig. 4c, SI Fréchet figure)."""

from __future__ import annotations

import numpy as np

from valvectl.figures.steps._common import fmt_list, run_cli, step_output, wrapped_output


def _u0_star(scene) -> float:
    from valvectl.sim.threshold import u0_star

    return u0_star(scene.model.params(), x_div=scene.model.x_div)


def sim(scene, ctx) -> None:
    """``valvectl simulate`` at ``U0 = U0* (1 + d)`` for the scene's distances.

    ``--no-checkpoint``: the output goes to a temporary name first (atomic rename with the
    scene's provenance), so a checkpoint folder beside it could never be resumed; the
    ensemble takes seconds."""
    import h5py

    m, nz = scene.model, scene.noise
    us = _u0_star(scene)
    u0 = us * (1.0 + np.asarray(scene.distances, float))
    with wrapped_output(scene, ctx, "sim") as tmp:
        run_cli(["simulate", "--u0", fmt_list(u0), "--n-runs", scene.n_runs,
                 "--abar", m.abar, "--zeta", m.zeta, "--lambda", m.lam,
                 *_noise_args(nz), "--t-max", repr(scene.t_max), "--dt", scene.dt,
                 "--x-div", m.x_div, "--seed", scene.seed, "--no-checkpoint", "--out", tmp])
        with h5py.File(tmp, "r+") as f:
            f["sim"].attrs["U0_star"] = us   # fit-wait reads it: one U0* for both
            f["sim"].attrs["distance"] = np.asarray(scene.distances, float)


def _noise_args(nz) -> list:
    """``simulate``'s noise options for the scene's [noise] table."""
    if nz.kind == "ou":
        out = ["--noise", "ou" if nz.sigma > 0 else "none", "--sigma", nz.sigma]
    else:
        out = ["--noise", nz.kind, "--sigma", nz.sigma]
    if nz.kind == "quenched+ou":
        out += ["--sigma-ou", nz.sigma_ou]
    return out + ["--tau-c", nz.tau_c]


def fit(scene, ctx) -> None:
    """``valvectl fit-wait`` on the ensemble, power law over ``0 < d <= fit_d_max``,
    with the scene's likelihood (censored; diverged = ``--diverged-only``)."""
    src = ctx.require("sim")
    with wrapped_output(scene, ctx, "fit") as tmp:
        run_cli(["fit-wait", src, "--out", tmp, "--distance-range",
                 f"0:{scene.fit_d_max!r}", "--likelihood", scene.likelihood])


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
