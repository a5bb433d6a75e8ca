"""Pulsatile-flow steps (issue 15; fig6_pulsatile): the critical mean flow U0c(A, Omega)
(``pulse-scan``, through the application layer) and the closure phase of noisy runs near
U0c at a heart rate. A prediction of the model, not a figure of the paper."""

from __future__ import annotations

import math

import numpy as np

from valvectl.figures.scenes import resolve
from valvectl.figures.steps._common import provenance, set_scene_attrs, step_output


def _omega_per_s(scene, ctx) -> float:
    from valvectl.config import load_cone
    from valvectl.sim.params import from_cone

    return from_cone(load_cone(resolve(ctx.scene_path, scene.cone))).omega_per_s


def scan(scene, ctx) -> None:
    """``pulse-scan`` over ``amps x geomspace(omega_min, omega_max, n_omega)``; the cone's
    omega is stored (``/pulse`` attribute ``omega_per_s``) for the bpm axis."""
    import h5py

    from valvectl.app.pulse import PulseScanConfig, pulse_scan, write_result
    from valvectl.io.atomic import atomic_path

    m = scene.model
    omegas = np.geomspace(scene.omega_min, scene.omega_max, scene.n_omega)
    cfg = PulseScanConfig(amp=tuple(float(a) for a in scene.amps),
                          omega=tuple(float(w) for w in omegas), abar=m.abar, zeta=m.zeta,
                          lam=m.lam, t_max=scene.t_max, x_div=m.x_div, tol=scene.tol)
    res = pulse_scan(cfg)
    w = _omega_per_s(scene, ctx)
    with atomic_path(ctx.out) as tmp:
        tmp.unlink()
        write_result(tmp, res, provenance=provenance(scene, ctx, "scan"))
        with h5py.File(tmp, "r+") as f:
            f["pulse"].attrs["omega_per_s"] = w
            f["pulse"].attrs["heart_bpm"] = np.asarray(scene.heart_bpm, float)
            set_scene_attrs(f, scene, ctx, "scan")


def phase(scene, ctx) -> None:
    """Closure phase ``theta = (Omega t_wait) mod 2 pi`` of ``n_runs`` OU-noise runs at
    ``U0 = u0_over_c U0c(amp, Omega)`` for each ``Omega = 2 pi bpm/60/omega`` (rows)."""
    from valvectl.io.h5 import put
    from valvectl.sim import pulse as pl
    from valvectl.sim.ensemble import simulate_ensemble
    from valvectl.sim.noise import Noise

    ph, m = scene.phase, scene.model
    p = m.params()
    w = _omega_per_s(scene, ctx)
    omegas = 2 * math.pi * np.asarray(ph.bpm, float) / 60.0 / w
    u0c, _ = pl.critical_mean_flow(np.full(omegas.size, ph.amp), omegas, p,
                                   t_max=scene.t_max, x_div=m.x_div)
    nz = Noise("ou", scene.noise.sigma, scene.noise.tau_c)
    tw = np.empty((omegas.size, ph.n_runs))
    cp = np.empty_like(tw)
    for k, om in enumerate(omegas):
        drive = pl.Pulse.sine(ph.amp, float(om))
        tw[k] = simulate_ensemble(np.array([ph.u0_over_c * u0c[k]]), ph.n_runs, p, nz,
                                  t_max=scene.t_max, dt=min(ph.dt, pl.max_pulse_dt(om)),
                                  x_div=m.x_div, seed=ph.seed, pulse=drive)[0]
        cp[k] = pl.closure_phase(tw[k], drive)
    with step_output(scene, ctx, "phase", [resolve(ctx.scene_path, scene.cone)]) as f:
        g = f.create_group("sim")
        put(g, "bpm", np.asarray(ph.bpm, float), units="1/min")
        put(g, "pulse_omega", omegas, units="1", description="Omega per row (per tau)")
        put(g, "U0_c", u0c, units="1", description="noise-free critical mean flow per row")
        put(g, "U0", ph.u0_over_c * u0c, units="1")
        put(g, "t_wait", tw, units="1", compress=True,
            description="(n_bpm, n_runs) first tau with x >= x_div; inf = censored")
        put(g, "closure_phase", cp, units="rad", compress=True,
            description="theta = Omega t_wait mod 2 pi at closure; NaN = censored")
        g.attrs.update({"pulse_amp": ph.amp, "u0_over_c": ph.u0_over_c, "omega_per_s": w,
                        "sigma": scene.noise.sigma, "tau_c": scene.noise.tau_c})
