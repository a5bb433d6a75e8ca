"""REPRODUCTION.md rows for the identification (issue 14; docs/identify.md): the identified
parameters against the truth of the synthetic trials (with their 95 % intervals and
whether they cover it), omega identified against omega from the cone formula, the
closure times against the truth's frames, and the trials' closure times against the
waiting-time band of the identified model (fig4ci_identified).

Reads ``build/identify/identify.h5`` and ``build/identify/band.h5`` only, through
:class:`valvectl.io.artifacts.Artifacts`."""

from __future__ import annotations

import numpy as np

SCENE = "identify"
NEEDS = ((SCENE, "identify"), (SCENE, "band"))
TITLE = "Identification from trial videos (issue 14: fig4ab_identified, figS_identify)"

#: the issue's accuracy targets (relative), used as the rows' tolerance
TOL = {"omega": 0.02, "zeta": 0.10, "lam": 0.10, "abar": 0.10, "U0_star": 0.03}
_NAMES = {"omega": "ω (1/s)", "zeta": "ζ", "lam": "λ", "abar": "ᾱ", "U0_star": "U0*"}
_ART = ["build/identify/identify.h5"]
_CMD = (
    "make build/identify/identify.h5  (valvectl identify sample_data/trials/trials.csv "
    "--cone configs/cone_alpha10.toml)"
)


def rows(b) -> list:
    """The rows (``valvectl.report.reproduction.Row``), values from the artifacts."""
    from valvectl.report.reproduction import Row, _ci, _f

    ident = b.attrs(SCENE, "identify", "identify")
    s = (ident or {}).get("summary") or {}
    tr = (b.attrs(SCENE, "identify") or {}).get("truth")
    out = []
    covered = 0
    for k, tol in TOL.items():
        r = Row(
            f"ident_{k}",
            f"{_NAMES[k]} identified from the trial videos, against the synthetic truth",
            "— (not in the paper; synthetic truth)",
            command=_CMD,
            artifacts=list(_ART),
            rel_tol=tol,
        )
        if s and tr and s.get(k) is not None:
            v, lo, hi, t = s[k], s[f"{k}_lo"], s[f"{k}_hi"], tr[k]
            cov = lo is not None and hi is not None and lo <= t <= hi
            covered += bool(cov)
            r.paper = f"— (synthetic truth {_f(t, 4)})"
            r.ours, r.paper_value = float(v), float(t)
            r.ours_text = f"{_ci(v, lo, hi, 4)} (95 %): " + (
                "covers the truth" if cov else "does NOT cover the truth"
            )
        out.append(r)
    if s and tr:
        out[0].note = (
            f"{covered} of {len(TOL)} intervals cover the truth. "
            + (
                "Kalman (prediction-error) likelihood, intervals from the observed "
                "information (method kalman)"
                if s.get("method") == "kalman"
                else f"Parametric bootstrap ({s.get('n_boot_ok')} of {s.get('n_boot')} "
                f"replicates accepted; {s.get('method')})"
            )
            + f"; observation model {s.get('observation')}; "
            f"flow noise σ = {_f(s.get('sigma'))}"
            + (" (estimated)" if s.get("sigma_estimated") else "")
            + f" (truth {_f(tr['sigma'])}). Tolerance: the issue's targets "
            "(ω 2 %, ζ, λ, ᾱ 10 %, U0* 3 %). One seed (sample_data/trials, "
            "`valvectl synth trials --seed 3 --preset sample`); coverage over "
            "seeds is in docs/identify.md §3 and its tests."
        )
    r = Row(
        "ident_omega_formula",
        "ω identified vs ω from the cone formula (SI: Seide-type, configs/cone_alpha10.toml)",
        "ω from the formula (the paper's route)",
        command=_CMD,
        artifacts=list(_ART),
        rel_tol=0.02,
    )
    if s and s.get("omega_formula") is not None:
        v, lo, hi, wf = s["omega"], s["omega_lo"], s["omega_hi"], s["omega_formula"]
        r.paper = f"{_f(wf, 4)} /s (formula)"
        r.ours, r.paper_value = float(v), float(wf)
        inside = lo is not None and hi is not None and lo <= wf <= hi
        r.ours_text = (
            f"{_ci(v, lo, hi, 4)} /s identified; the formula's value is "
            + ("inside" if inside else "outside")
            + " the interval"
        )
        r.note = (
            "The synthetic trials are drawn with ω = "
            + (f"{_f(tr['omega'])} /s" if tr else "?")
            + " on purpose, away from the formula's value, so the row tests that ω is "
            "identified from the videos and not taken from the formula; on a real "
            "cone the difference measures the formula's error (r_o is not stated in "
            "the paper)."
        )
    out.append(r)
    out.append(_row_closure(b, s, tr))
    out.append(_row_band(b, s))
    return out


def _row_closure(b, s, tr):
    from valvectl.report.reproduction import Row, _f

    r = Row(
        "ident_t_close",
        "closure times from the trial videos vs the truth's first closed frame",
        "— (pipeline check; target within 2 frames)",
        command=_CMD,
        artifacts=list(_ART),
    )
    if not (s and tr):
        return r
    meas = {p["video"].rsplit("/", 1)[-1].rsplit(".", 1)[0]: p["t_close_s"] for p in s["per_trial"]}
    errs, n_miss = [], 0
    for t in tr["trials"]:
        m, want = meas.get(t["name"]), t["t_close_frame_s"]
        if np.isfinite(want) != (m is not None):
            n_miss += 1
        elif m is not None:
            errs.append((m - want) * tr["fps"])
    if errs:
        e = np.abs(errs)
        r.ours = float(e.max())
        r.ours_text = (
            f"{len(errs)} closing trials: |measured − truth| ≤ {_f(r.ours, 2)} "
            f"frames; {n_miss} trial(s) closed in one and not the other"
        )
        r.verdict = "within 2 frames" if r.ours <= 2 and not n_miss else "differs"
    return r


def _row_band(b, s):
    from valvectl.report.reproduction import Row, _f, model_band

    r = Row(
        "ident_fig4c_band",
        "closure times of the trials against the identified model's "
        "prediction: 5–95 % flow-noise band, 95 % parameter interval (fig4ci_identified)",
        "— (a prediction test)",
        command="make build/identify/band.h5  (valvectl simulate with the identified "
        "ᾱ, ζ, λ, U0*, σ and τ_c = ω τ_c,s)",
        artifacts=[*_ART, "build/identify/band.h5"],
    )
    a = b.attrs(SCENE, "band", "sim")
    tw = b.get(SCENE, "band", "sim/t_wait")
    t0 = b.get(SCENE, "identify", "identify/trials/000/t")
    if not (s and a and tw is not None and "distance" in a):
        return r
    w, us = float(s["omega"]), float(s["U0_star"])
    idx = [i for i, p in enumerate(s["per_trial"]) if p["t_close_s"] is not None and p["U0"] > us]
    if not idx:
        return r
    frame = w * float(np.median(np.diff(t0))) if t0 is not None and t0.size > 1 else 0.0
    d = np.array([s["per_trial"][i]["U0"] / us - 1.0 for i in idx])
    twm = np.array([w * s["per_trial"][i]["t_close_s"] for i in idx])
    with np.errstate(invalid="ignore"):  # quantiles between two censored (inf) runs
        lo, hi = model_band(a["distance"], tw, d)
        med, _ = model_band(a["distance"], tw, d, q=(0.5, 0.5))
    # the first closed frame is up to one frame interval after the crossing
    in_noise = (twm >= lo) & (twm - frame <= hi)
    if "trial_t_close_param_lo_s" in a:
        plo = w * np.asarray(a["trial_t_close_param_lo_s"], float)[idx]
        phi = w * np.asarray(a["trial_t_close_param_hi_s"], float)[idx]
    else:
        plo = phi = np.full(d.size, np.nan)
    in_par = (twm >= plo) & (twm - frame <= phi)
    both = (twm >= np.fmin(lo, plo)) & (twm - frame <= np.fmax(hi, phi))
    r.ours = float(both.mean())
    r.ours_text = (
        f"{int(both.sum())}/{d.size} closing trials consistent (inside the flow-noise "
        f"band: {int(in_noise.sum())}; inside the parameter interval: "
        f"{int(in_par.sum())}; either within one frame interval, {_f(frame, 2)} in "
        "ωt); measured/model median "
        + ", ".join(f"{_f(x, 3)}" for x in twm / med)
        + " at d = "
        + ", ".join(f"{_f(x, 2)}" for x in d)
    )
    r.verdict = "consistent" if both.all() else f"differs ({int((~both).sum())} trial(s))"
    r.note = (
        f"Band: {tw.shape[1]} runs per distance of the identified model with OU flow "
        f"noise σ = {_f(a.get('sigma'))} and τ_c = {_f(a.get('tau_c'))} (τ), divergence "
        f"at x = {_f(a.get('x_div'))} (the closure level S = 0.1 S_ref), interpolated "
        "in (log d, log t); parameter interval: the noise-free closure time of the "
        "trial's flow under each bootstrap replicate (method kalman: each draw from the "
        "intervals' normal law) (2.5–97.5 %). Not an independent "
        "test: the closure times are part of the fit's data. The SI's parameters and "
        "10 % noise (fig4c) are not used."
    )
    return r
