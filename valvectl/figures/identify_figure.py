"""The identification figures (issue 14; docs/identify.md, docs/figures.md).

- ``fig4ab_identified``: Fig. 4a/4b as one comparison — the measured x(t) of each trial
  (from the orifice area S through the observation model) with the identified model's
  curves on top (the paper's fig4a_dS_video and fig4b_x_model stay as they are);
- ``figS_identify``: residuals, the bootstrap distribution of each parameter with the
  truth of the synthetic trials marked, the settled levels against the fitted x-(U0);
- ``fig4ci_identified``: omega t_wait against d = (U0 - U0*)/U0* with the model band
  computed from the *identified* parameters and the measured flow noise (step
  ``identify/band``), and the measured closure times of the trials on it.

Reads the artifacts ``identify/identify`` and ``identify/band`` only (through
:class:`valvectl.io.artifacts.Artifacts`); drawing is :mod:`valvectl.plotting.identify`
and :func:`valvectl.plotting.frechet.plot_fig4c_model`.
"""

from __future__ import annotations

import numpy as np

SCENE = "identify"


def identified(art) -> dict:
    """The identify output as :func:`valvectl.io.identify_h5.read_identify` returns it
    (the ``--json`` summary, ``trials_data``, ``bootstrap``), read from the artifact."""
    out = dict(art.attrs(SCENE, "identify", "identify")["summary"])
    f = art.h5(SCENE, "identify")
    g = f["identify/trials"]
    out["trials_data"] = [
        {"name": str(art.attrs(SCENE, "identify", f"identify/trials/{k}")["name"]),
         **{n: art.get(SCENE, "identify", f"identify/trials/{k}/{n}")
            for n in ("t", "x", "x_model")}}
        for k in sorted(g)]
    out["bootstrap"] = {k: art.get(SCENE, "identify", f"identify/bootstrap/{k}")
                        for k in ("omega", "zeta", "lam", "abar", "U0_star")}
    return out


def truth(art) -> dict | None:
    """The generator's truth copied into the artifact (None for real data)."""
    return (art.attrs(SCENE, "identify") or {}).get("truth")


def _note(fig, art, text: str) -> None:
    if (art.attrs(SCENE, "identify") or {}).get("truth") is not None:
        fig.text(0.5, 0.003, text, ha="center", va="bottom", fontsize="x-small", color="0.4")


def draw_fig4ab(fig, art) -> None:
    from valvectl.plotting.identify import plot_trials

    ident = identified(art)
    ax = fig.subplots()
    sm = plot_trials(ax, ident)
    cb = fig.colorbar(sm, ax=ax, pad=0.02, fraction=0.05)
    cb.set_label(r"$U_0$ (fit: $Q/(\pi r_b^2 \omega L)$)")
    for p, d in zip(ident["per_trial"], ident["trials_data"], strict=True):
        if p["closed"] and p["t_close_s"] is not None:
            i = min(np.searchsorted(d["t"], p["t_close_s"]), d["t"].size - 1)
            ax.plot(p["t_close_s"], d["x_model"][i], "v", color="k", ms=3.5)
    ax.set_title(rf"$\omega$ = {ident['omega']:.3g} /s, $\zeta$ = {ident['zeta']:.3g}, "
                 rf"$\lambda$ = {ident['lam']:.3g}, $\bar\alpha$ = {ident['abar']:.3g}, "
                 rf"$U_0^*$ = {ident['U0_star']:.4f}" "\nmeasured x (dots), identified "
                 r"model (lines), $\blacktriangledown$ measured closure", fontsize="x-small")
    _note(fig, art, "synthetic trials (sample_data/trials, valvectl synth trials)")


_PARAM_LABELS = {"omega": r"$\omega$ (1/s)", "zeta": r"$\zeta$", "lam": r"$\lambda$",
                 "abar": r"$\bar\alpha$", "U0_star": r"$U_0^*$"}


def draw_figS_identify(fig, art) -> None:
    from valvectl.plotting.identify import plot_bootstrap, plot_levels, plot_residuals

    ident = identified(art)
    tr = truth(art)
    top, bottom = fig.subfigures(2, 1, height_ratios=[1.25, 1.0])
    ax_r, ax_l = top.subplots(1, 2, gridspec_kw={"width_ratios": [1.6, 1.0]})
    plot_residuals(ax_r, ident)
    ax_r.set_title("residuals x - x_model per trial (colour: U0; clipped at the closure "
                   "level)", fontsize="x-small")
    plot_levels(ax_l, ident)
    if tr is not None:
        from valvectl.sim.model import Params, equilibria

        u = np.linspace(0.0, 0.999 * tr["U0_star"], 200)
        xm, _ = equilibria(u, Params(abar=tr["abar"], zeta=tr["zeta"], lam=tr["lam"]))
        ax_l.plot(u, xm, ":", color="tab:red", lw=1.0, label="x- (truth)")
        ax_l.axvline(tr["U0_star"], color="tab:red", ls="--", lw=0.8)
    ax_l.legend(fontsize=5.5, frameon=False, loc="upper right")
    ax_l.set_title("settled levels vs fitted x-(U0); U0* (grey: 95 %)", fontsize="x-small")
    names = ("omega", "zeta", "lam", "abar", "U0_star")
    for ax, k in zip(bottom.subplots(1, len(names)), names, strict=True):
        plot_bootstrap(ax, ident, k, None if tr is None else tr.get(k))
        ax.set_title(_PARAM_LABELS[k], fontsize="small")
        ax.tick_params(axis="x", labelsize=6)
    what = ("draws from the intervals' normal law (grey; method kalman)"
            if ident.get("method") == "kalman" else "bootstrap replicates (grey)")
    note = (what + ", estimate and 95 % interval (blue)"
            + (", truth of the synthetic trials (red dashed)" if tr is not None else ""))
    bottom.suptitle(note, fontsize="x-small")


def band_points(art) -> tuple[dict, dict]:
    """The identified model's ensemble (distance, t_wait, t_laminar, t_max) and the
    measured points: ``omega_fit t_close`` of each closing trial at
    ``d = U0/U0*_fit - 1`` (U0 = Q/(pi r_b^2 omega_fit L)); ``omega_frame`` is omega
    times the frame interval (the first closed frame is up to one interval late)."""
    a = art.attrs(SCENE, "band", "sim")
    model = {"distance": np.asarray(a["distance"], float),
             "t_wait": art.get(SCENE, "band", "sim/t_wait"),
             "t_laminar": art.get(SCENE, "band", "sim/t_laminar"),
             "t_max": float(a["t_max"]), "sigma": float(a["sigma"]),
             "tau_c": float(a["tau_c"]), "x_div": float(a["x_div"])}
    ident = art.attrs(SCENE, "identify", "identify")["summary"]
    w, us = float(ident["omega"]), float(ident["U0_star"])
    pt = ident["per_trial"]
    u0 = np.array([p["U0"] for p in pt], float)
    tc = np.array([np.nan if p["t_close_s"] is None else p["t_close_s"] for p in pt], float)
    t0 = art.get(SCENE, "identify", "identify/trials/000/t")
    frame = float(np.median(np.diff(t0))) if t0 is not None and t0.size > 1 else 0.0
    pts = {"distance": u0 / us - 1.0, "omega_t_wait": w * tc, "omega": w, "U0_star": us,
           "omega_frame": w * frame}
    if "trial_t_close_param_lo_s" in a:
        pts["param_lo"] = w * np.asarray(a["trial_t_close_param_lo_s"], float)
        pts["param_hi"] = w * np.asarray(a["trial_t_close_param_hi_s"], float)
    return model, pts


def draw_fig4ci_identified(fig, art) -> None:
    from valvectl.plotting.frechet import plot_fig4c_model

    model, pts = band_points(art)
    ax = fig.subplots()
    ex = [{"distance": pts["distance"], "omega_t_wait": pts["omega_t_wait"],
           "color": "tab:red", "label": "measured closure times of the trials"}]
    plot_fig4c_model(ax, model["distance"], model["t_wait"],
                     laminar=(model["distance"], model["t_laminar"]), experiments=ex,
                     max_points_per_u0=150, t_max=model["t_max"])
    # the first closed frame: the crossing lies within one frame interval before it
    ok = np.isfinite(pts["omega_t_wait"]) & (pts["distance"] > 0)
    ax.vlines(pts["distance"][ok], pts["omega_t_wait"][ok] - pts["omega_frame"],
              pts["omega_t_wait"][ok], color="k", lw=1.2, zorder=5)
    if "param_lo" in pts:
        m = ok & np.isfinite(pts["param_hi"])
        x = pts["distance"][m] * 1.12
        ax.vlines(x, pts["param_lo"][m], pts["param_hi"][m], color="tab:purple", lw=2.0,
                  label="model, parameter uncertainty (95 %)")
    ax.set_xlabel(r"$(U_0-U_0^*)/U_0^*$ (identified $U_0^*$ and $\omega$)")
    ax.set_ylabel(r"$\omega\, t_{wait}$")
    ax.set_yscale("log")
    n = model["t_wait"].shape[1]
    h, lab = ax.get_legend_handles_labels()
    lab = [{"runs": rf"identified model, $\sigma$ = {model['sigma']:.3g} (fit), "
                    rf"$\tau_c$ = {model['tau_c']:.3g} ({n} runs)",
            "median": "model median", "no noise": "identified model, no noise",
            "censored at $t_{max}$": "model: censored at $t_{max}$"}.get(s, s) for s in lab]
    lo, hi = ax.get_ylim()
    ax.set_ylim(min(lo, 0.25), hi)   # room for the legend below the data
    ax.legend(h, lab, fontsize=5.5, frameon=False, loc="lower left", handlelength=1.6,
              borderaxespad=0.3, labelspacing=0.35)
    ax.set_title(f"model: identified parameters and noise, x_div = {model['x_div']:.3f}"
                 "\nbar: one frame interval; closure times also enter the fit",
                 fontsize=5.5)
