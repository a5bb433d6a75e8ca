"""Identification steps (issue 14; docs/identify.md): ``valvectl identify`` on the scene's
trial table, and the waiting-time ensemble of the identified model (the Fig. 4c band
predicted from the identification)."""

from __future__ import annotations

import json

import numpy as np

from valvectl.figures.steps._common import provenance, scene_attrs


def identify(scene, ctx) -> None:
    """``valvectl identify TABLE --cone CONE`` with the scene's ``[fit]`` options, written
    by the identify writer (the command's layout) with the scene attributes and, when the
    scene names a ``truth`` file, the root attribute ``truth`` (JSON: the generator's
    parameters, U0*, Q* and per-trial closure times; for the figures and the report only,
    the fit never sees it)."""
    from valvectl.app.identify import IdentifyConfig, run_identify
    from valvectl.figures.scenes import resolve
    from valvectl.io.identify_h5 import write_identify
    from valvectl.io.trials_truth import read_trials_truth

    f = scene.fit
    cfg = IdentifyConfig(observation=f.observation, sigma=f.sigma, tau_c_s=f.tau_c_s,
                         n_boot=f.n_boot, seed=f.seed, closed_frac=f.closed_frac)
    table = resolve(ctx.scene_path, scene.table)
    cone = resolve(ctx.scene_path, scene.cone)
    attrs = scene_attrs(scene, ctx, "identify")
    inputs = []
    if scene.truth:
        tp = resolve(ctx.scene_path, scene.truth)
        attrs["truth"] = json.dumps(read_trials_truth(tp), allow_nan=True)
        inputs.append(tp)
    res = run_identify(table, cone, cfg, reporter=ctx.reporter)
    prov = provenance(scene, ctx, "identify", [*res.input_paths, *inputs])
    write_identify(ctx.out, res, prov, fit_data=res.fit_data(), root_attrs=attrs)


def band(scene, ctx) -> None:
    """``valvectl simulate`` with the identified model: ``U0 = U0*_fit (1 + d)``, the
    fitted (abar, zeta, lambda), OU flow noise of the fitted ``sigma`` with
    ``tau_c = omega_fit tau_c_s``, divergence at the closure level in x (``x_cap``: what
    the video analysis calls closed, S < closed_frac S_ref), so the model's waiting
    times are the measured closure times' (``omega t_close``) prediction."""
    from valvectl.app.sim import simulate
    from valvectl.fit.identify import x_cap
    from valvectl.io.identify_h5 import read_identify

    ident = read_identify(ctx.require("identify"))
    b = scene.band
    par = _param_interval(ident, x_cap(ident["observation"], scene.fit.closed_frac), b)
    omega, sigma = float(ident["omega"]), float(ident["sigma"] or 0.0)
    tau_c = omega * float(ident["tau_c_s"])
    us = float(ident["U0_star"])
    x_div = x_cap(ident["observation"], scene.fit.closed_frac)
    d = np.asarray(b.distances, float)
    simulate(u0=us * (1.0 + d), n_runs=b.n_runs, abar=float(ident["abar"]),
             zeta=float(ident["zeta"]), lam=float(ident["lam"]),
             noise="ou" if sigma > 0 else "none", sigma=sigma, tau_c=tau_c,
             t_max=b.t_max, dt=b.dt, x_div=x_div, seed=b.seed, out=ctx.out,
             checkpoint=False,
             sim_attrs={"U0_star": us, "distance": d, "omega_per_s": omega,
                        "tau_c_s": float(ident["tau_c_s"]), "identified": True, **par},
             root_attrs=scene_attrs(scene, ctx, "band"), reporter=ctx.reporter)


def _param_interval(ident: dict, x_div: float, b) -> dict:
    """The parameter uncertainty of each trial's closure time: the noise-free closure
    time (s, from t0) of the trial's flow under every bootstrap replicate
    (``U0_b = q/omega_b``, ``tau_b / omega_b``), its 2.5, 50 and 97.5 % quantiles
    (``inf``: the replicate's model does not close). Attributes for /sim."""
    from valvectl.sim.ensemble import laminar_wait
    from valvectl.sim.model import Params

    q = np.array([p["U0"] for p in ident["per_trial"]], float) * float(ident["omega"])
    bs = ident["bootstrap"]
    rows = []
    for w, z, lam, ab in zip(bs["omega"], bs["zeta"], bs["lam"], bs["abar"], strict=True):
        if not np.all(np.isfinite([w, z, lam, ab])):
            continue
        tau = laminar_wait(q / w, Params(abar=float(ab), zeta=float(z), lam=float(lam)),
                           t_max=b.t_max, dt=b.dt, x_div=x_div)
        rows.append(tau / w)
    if not rows:
        return {}
    t = np.array(rows)
    lo, med, hi = np.quantile(t, [0.025, 0.5, 0.975], axis=0, method="nearest")
    return {"trial_t_close_param_lo_s": lo, "trial_t_close_param_med_s": med,
            "trial_t_close_param_hi_s": hi, "trial_t_close_param_n": int(t.shape[0])}
