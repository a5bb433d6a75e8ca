"""REPRODUCTION.md: each number the paper states, the value we get, how, and why they
differ.

Every value is read from the build artifacts (``build/SCENE/STEP.h5``); nothing numeric is
typed in here except the paper's own numbers and the tolerance used to call a value a
match. A missing artifact gives "not built" instead of a number. The text has no
timestamps, so regenerating it with the same artifacts gives the same file.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from valvectl.io.artifacts import Artifacts
from valvectl.report import identify_section as _ident  # issue 14

#: artifacts the report reads (the Make rule for REPRODUCTION.md depends on them)
NEEDS: tuple[tuple[str, str], ...] = (
    ("pq_rigid", "fit"),
    ("pq_soft", "fit"),
    ("pq_noisy", "fit"),
    ("model", "equilibria"),
    ("waits", "fit"),
    ("spike_model", "response"),
    ("spike_model", "scan"),
    ("spikes_measured", "spikes"),
    ("waits", "sim"),
    ("waits_experiment", "closure"),
    ("waits_quenched", "sim"),
    ("waits_quenched", "fit"),
    ("pulsatile", "scan"),
    ("pulsatile", "phase"),  # report/pulse_section.py
    *_ident.NEEDS,  # report/identify_section.py
)


@dataclass
class Row:
    """One stated number: the paper's value, ours, and how we got it."""

    key: str
    quantity: str
    paper: str
    ours: float | None = None
    ours_text: str = "not built"
    command: str = ""
    note: str = ""
    paper_value: float | None = None
    rel_tol: float | None = None
    artifacts: list[str] = field(default_factory=list)
    verdict: str = ""  # set when the comparison is not one number against one number

    @property
    def status(self) -> str:
        if self.verdict:
            return self.verdict
        if self.ours is None or not np.isfinite(self.ours):
            return "not built" if self.ours_text == "not built" else "—"
        if self.paper_value is None or self.rel_tol is None:
            return "see note"
        rel = abs(self.ours - self.paper_value) / abs(self.paper_value)
        return (
            f"matches ({100 * rel:.0f} %)"
            if rel <= self.rel_tol
            else f"differs ({100 * rel:.0f} %)"
        )


def _f(x, nd=3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{nd}g}" if abs(x) < 1e4 else f"{x:.4g}"


def _ci(v, lo, hi, nd=3) -> str:
    return f"{_f(v, nd)} [{_f(lo, nd)}, {_f(hi, nd)}]"


def _branch(res, name):
    return (res or {}).get("branches", {}).get(name)


def _rows_pq(b: Artifacts) -> list[Row]:
    rows = []
    rig = b.attrs("pq_rigid", "fit", "pq")
    res = (rig or {}).get("results")
    cmd_rigid = (
        "valvectl ingest sample_data/logs/rigid.log --rig sample_data/logs/rig.toml "
        "--out build/pq_rigid/sensors.h5; valvectl fit-c build/pq_rigid/sensors.h5 "
        "--cone configs/cone_rigid.toml --json  (make build/pq_rigid/fit.h5)"
    )
    synth = (
        "The sample log is synthetic (`valvectl synth logs --seed 0`), generated with "
        "C = 0.61 / 0.74 through the rig's ADC and realistic noise: recovering them "
        "validates ingest and fit-c end to end; it is not an independent measurement."
    )
    for key, name, paper in (("C_impinging", "impinging", 0.61), ("C_forward", "forward", 0.74)):
        r = Row(
            key,
            f"C, rigid cone, {name} flow ({'Q > 0' if name == 'impinging' else 'Q < 0'})",
            f"{paper}",
            paper_value=paper,
            rel_tol=0.03,
            command=cmd_rigid,
            note=synth,
            artifacts=["build/pq_rigid/fit.h5"],
        )
        br = _branch(res, name)
        if br:
            r.ours, r.ours_text = br["C"], _ci(br["C"], br["C_lo"], br["C_hi"], 4)
        rows.append(r)
    soft = b.attrs("pq_soft", "fit", "pq")
    sres = (soft or {}).get("results")
    r = Row(
        "C_soft",
        "C on the soft cone (impinging; everted)",
        "0.61; 0.74 (from the rigid cone, 'good agreement')",
        paper_value=0.61,
        rel_tol=0.05,
        command="make build/pq_soft/fit.h5  (valvectl fit-c build/pq_soft/sensors.h5 "
        "--cone configs/cone_alpha20.toml --json)",
        note="The everted branch's C is computed with the rest area S; the everted "
        "orifice is larger (the SI says so), so its apparent C exceeds 0.74; "
        "compare C S (mm^2) in `fit-c --json`.",
        artifacts=["build/pq_soft/fit.h5"],
    )
    bi, be = _branch(sres, "impinging"), _branch(sres, "everted")
    if bi:
        r.ours = bi["C"]
        r.ours_text = f"{_ci(bi['C'], bi['C_lo'], bi['C_hi'], 4)}; " + (
            f"{_f(be['C'])} (apparent)" if be else "no everted branch"
        )
    rows.append(r)
    # coaptation transition (Fig. 3c)
    nres = (b.attrs("pq_noisy", "fit", "pq") or {}).get("results")
    r = Row(
        "pq_steady_bar",
        "coaptation (buckling) point, steady ramp, (p̄*, Q̄*)",
        "near (1, 1)",
        paper_value=1.0,
        rel_tol=0.3,
        command="make build/pq_soft/fit.h5; fit-c JSON p_star_bar, Q_star_bar",
        note="p̄ = p*/p_s with p_s from the cone file (annulus reading, see p_s row). "
        "The synthetic log's buckling pressure is the generator's choice "
        "(sample_data/logs/soft_ramp.truth.json), so p̄* tests the pipeline only.",
        artifacts=["build/pq_soft/fit.h5"],
    )
    if sres and sres.get("p_star_bar") is not None:
        r.ours = sres["p_star_bar"]
        r.ours_text = (
            f"({_f(sres['p_star_bar'])}, {_f(sres['Q_star_bar'])}); p* = "
            f"{_f(sres['p_star'])} Pa, Q* = {_f(sres['Q_star'])} mL/s"
        )
        dev = max(abs(sres["p_star_bar"] - 1), abs(sres["Q_star_bar"] - 1))
        r.verdict = (
            f"{'matches' if dev <= 0.3 else 'differs'} (max |x̄ − 1| = {dev:.3f}; within 0.3 counts)"
        )
        if abs(sres["p_star"] - sres["p_spike"]) < 0.02 * sres["p_spike"]:
            r.note += (
                " **Suspect:** fit-c's p* is within 2 % of the transition's pressure "
                f"spike (p_spike = {_f(sres['p_spike'])} Pa): it marks the spike, not "
                "the end of the smooth impinging branch (compare p_star in "
                "sample_data/logs/soft_ramp.truth.json). That is the sensors part's "
                "branch detection; reported, not patched here."
            )
    rows.append(r)
    r = Row(
        "pq_noise_ratio",
        "noise-induced early buckling vs steady: p̄*_steady / p̄*_noise",
        "≈ 10 ('an order of magnitude lower')",
        paper_value=10.0,
        rel_tol=0.5,
        command="make build/pq_soft/fit.h5 build/pq_noisy/fit.h5",
        note="Both buckling pressures are the synthetic generator's choices (truth JSON "
        "beside each log): the ratio tests the pipeline only.",
        artifacts=["build/pq_soft/fit.h5", "build/pq_noisy/fit.h5"],
    )
    if sres and nres and nres.get("p_star_bar") and sres.get("p_star_bar"):
        r.ours = sres["p_star_bar"] / nres["p_star_bar"]
        # the paper's claim is an order of magnitude ("almost ten times"): judged on a
        # log scale, within a factor 3 of 10
        r.verdict = (
            f"{'matches' if 10 / 3 <= r.ours <= 30 else 'differs'} (factor "
            f"{_f(r.ours, 2)} vs ≈ 10; within ×3 counts)"
        )
        r.ours_text = (
            f"{_f(r.ours)} (noise: p̄* = {_f(nres['p_star_bar'])}, Q̄* = "
            f"{_f(nres['Q_star_bar'])}; p_break = {_f(nres.get('p_break'))} Pa)"
        )
    rows.append(r)
    return rows


def _rows_model(b: Artifacts) -> list[Row]:
    rows = []
    m = b.attrs("model", "equilibria", "model")
    art = ["build/model/equilibria.h5"]
    r = Row(
        "omega",
        "ω of the soft cone (SI: E = 0.267 MPa, e = 0.3 mm, L = 27 mm, n = 3)",
        "≈ 2.66 /s",
        paper_value=2.66,
        rel_tol=0.01,
        command="valvectl params configs/cone_alpha20.toml --json",
        note="The SI does not state r_o; the cone file's r_o = 6.65 mm is the value that "
        "gives 2.66 /s (docs/model.md §6). So this checks the formula, not r_o. "
        "The SI computes ω for the cone of Fig. 4a (α = 10°); its formula does not "
        "involve α, so our α = 10° (configs/cone_alpha10.toml) and tethered α = 20° "
        "(configs/cone_alpha20.toml, Figs. 1, 3, 5) cone files, which share r_o, E, "
        "e and L, both give this value. Fig. 4c's α = 20° cone has ω = 6.45 /s: a "
        "different cone whose geometry the paper does not give "
        "(configs/cone_alpha20_fig4c.toml, docs/figures.md).",
        artifacts=art,
    )
    if m and "omega_per_s" in m:
        r.ours, r.ours_text = m["omega_per_s"], f"{_f(m['omega_per_s'], 4)} /s"
    rows.append(r)
    r = Row(
        "p_s",
        "Seide buckling pressure p_s",
        "≈ 204 Pa",
        paper_value=204.0,
        rel_tol=0.1,
        command="valvectl params configs/cone_alpha20.toml --seide-form annulus --json",
        artifacts=art + ["build/pq_soft/fit.h5"],
    )
    if m and "p_s_annulus_Pa" in m:
        r.ours = m["p_s_annulus_Pa"]
        r.ours_text = (
            f"{_f(m['p_s_annulus_Pa'])} Pa (annulus); {_f(m['p_s_as_written_Pa'])} Pa (as written)"
        )
        var = ((b.attrs("pq_soft", "fit", "pq") or {}).get("results") or {}).get(
            "p_s_variants"
        ) or {}
        nu0 = f" or {_f(var['annulus_nu0'])} Pa with ν = 0" if "annulus_nu0" in var else ""
        r.note = (
            f"The formula as printed, f_s/(r_b² − r_o²), gives {_f(m['p_s_as_written_Pa'])}"
            " Pa (a force per length², missing π); the annulus area π(r_b² − r_o²) "
            f"gives {_f(m['p_s_annulus_Pa'])} Pa (ν = 0.5){nu0}. No reading gives 204 Pa "
            "(docs/model.md §6, docs/sensors.md). Fig. 3c uses the annulus reading."
        )
    rows.append(r)
    r = Row(
        "U0_star",
        "noise-free threshold U0* for (ᾱ, ζ, λ) = (0.67, 0.28, 0.311)",
        "0.29",
        paper_value=0.29,
        rel_tol=0.02,
        command="valvectl threshold --json",
        note="Exact criterion (energy below the saddle's barrier), bisection to 1e-9.",
        artifacts=art,
    )
    if m:
        r.ours, r.ours_text = m["U0_star"], _f(m["U0_star"], 5)
    rows.append(r)
    r = Row(
        "U0_sn",
        "saddle-node U0 (x₊ = x₋)",
        "0.31",
        paper_value=0.31,
        rel_tol=0.02,
        command="valvectl threshold --json",
        note="Closed form √(c²+1) − c, c = √(ᾱ/λ).",
        artifacts=art,
    )
    if m:
        r.ours, r.ours_text = m["U0_saddle_node"], _f(m["U0_saddle_node"], 5)
    rows.append(r)
    r = Row(
        "lambda",
        "λ from R = x₊/x₋ = 0.18 at U0* = 0.29",
        "0.311",
        paper_value=0.311,
        rel_tol=0.02,
        command="valvectl calibrate --ratio 0.18 --u0-star 0.29 --abar 0.67 --json",
        artifacts=art,
    )
    if m:
        r.ours = m["lambda_from_ratio"]
        r.ours_text = f"{_f(m['lambda_from_ratio'], 4)}"
        zr = m.get("zeta_with_lambda_from_ratio")
        r.note = (
            f"R = 0.18 gives λ = {_f(m['lambda_from_ratio'], 4)}, for which no ζ puts "
            "U0* at 0.29"
            + ("" if zr is None or not math.isfinite(zr) else f" (ζ = {_f(zr)})")
            + f". With the SI's λ = 0.311 the ratio at U0 = 0.29 is "
            f"x₋/x₊ = {_f(m['ratio_at_u0_star_cal'])}, not 0.18, and U0* = 0.29 needs "
            f"ζ = {_f(m['zeta_for_u0_star_cal'], 4)}, not 0.28. The SI's (λ, ζ) are "
            "not the output of its own procedure (docs/model.md §7); we use them as "
            "given."
        )
    rows.append(r)
    return rows


def _rows_frechet(b: Artifacts) -> list[Row]:
    a = b.attrs("waits", "fit", "fit")
    cmd = (
        "make build/waits/fit.h5  (valvectl simulate --u0 U0*(1+d) --n-runs 5000 "
        "--sigma 0.1 ... ; valvectl fit-wait build/waits/sim.h5 --distance-range 0:0.11)"
    )
    art = ["build/waits/sim.h5", "build/waits/fit.h5"]
    note = ""
    if a:
        ks = b.get("waits", "fit", "fit/ks")
        n = b.get("waits", "fit", "fit/n")
        d = b.get("waits", "fit", "fit/distance")
        near = (d > 0) & (d <= 0.02) if d is not None else None
        ks_txt = ""
        if ks is not None and near is not None and near.any():
            ks_txt = (
                f"; near the threshold (d ≤ 0.02) the loc-0 Fréchet fits only "
                f"moderately: KS up to {_f(float(np.nanmax(ks[near] * np.sqrt(n[near]))), 2)}"
                "/√n (sampling noise alone: < 1.6/√n), a dead time (docs/frechet.md)"
            )
        cfg = b.attrs("waits", "fit") or {}
        rng = (cfg.get("config") or {}).get("distance_range")
        note = (
            f"OU reading of the noise (time-varying, configs/scenes/waits.toml, also "
            f"Fig. 4c's band). Censored maximum-likelihood Fréchet fits (loc 0) per U0, "
            f"power law on "
            f"d in {rng}: plateau a* = {_f(a['a_star'])}, exponent p = {_f(a['p'])}; "
            f"p = 3/2 is {'inside' if a['p_lo'] <= 1.5 <= a['p_hi'] else 'outside'} the "
            f"95 % interval{ks_txt}. No OU or white-noise intensity tried in "
            "docs/frechet.md reaches 5.6; the quenched reading (next rows) does. The "
            "SI's printed density has exp(+(t/s)^−a), which is not normalisable (typo)."
        )
    return [*_plateau_rows("", "OU reading", a, cmd, note, art), *_rows_frechet_quenched(b)]


def _plateau_rows(label: str, reading: str, a, cmd: str, note: str, art: list[str]):
    """The two rows of a plateau power law ``a - a* ~ d^p``, ``a_star[_label]`` and
    ``p_exp[_label]`` (``a``: the ``/fit`` attributes, empty when the product is missing)."""
    suffix = f"_{label}" if label else ""
    r1 = Row(
        f"a_star{suffix}",
        f"Fréchet shape plateau a* ({reading})",
        "≈ 5.6",
        paper_value=5.6,
        rel_tol=0.15,
        command=cmd,
        note=note,
        artifacts=art,
    )
    which = f" ({label})" if label else ""
    r2 = Row(
        f"p_exp{suffix}",
        f"exponent of (a − a*) ∝ d^p ({reading})",
        "3/2",
        paper_value=1.5,
        rel_tol=0.1,
        command=cmd,
        note=f"See the a*{which} row.",
        artifacts=art,
    )
    if a:
        r1.ours = a["a_star"]
        r1.ours_text = (
            f"{_ci(a['a_star'], a['a_star_lo'], a['a_star_hi'])}; with p = 3/2 "
            f"fixed: {_ci(a['a_star_p15'], a['a_star_p15_lo'], a['a_star_p15_hi'])}"
        )
        r2.ours = a["p"]
        r2.ours_text = f"{_ci(a['p'], a['p_lo'], a['p_hi'])} (χ²/dof = {_f(a['chi2_red'])})"
    return [r1, r2]


def _rows_frechet_quenched(b: Artifacts) -> list[Row]:
    """The SI Fréchet figure's reading: one flow offset per run, diverged-only fit."""
    sc = "waits_quenched"
    a = b.attrs(sc, "fit", "fit")
    cmd = (
        "make build/waits_quenched/fit.h5  (valvectl simulate --noise quenched --sigma 0.1 "
        "--x-div 10 --u0 U0*(1+d) --n-runs 5000 ... ; valvectl fit-wait "
        "build/waits_quenched/sim.h5 --diverged-only --distance-range 0:0.5)"
    )
    art = [f"build/{sc}/sim.h5", f"build/{sc}/fit.h5"]
    note = ""
    if a:
        d = b.get(sc, "fit", "fit/distance")
        av = b.get(sc, "fit", "fit/a")
        ks = b.get(sc, "fit", "fit/ks")
        ncen = b.get(sc, "fit", "fit/n_censored")
        n = b.get(sc, "fit", "fit/n")
        near_txt = ""
        if d is not None and av is not None:
            near = (d > 0) & (d <= 0.02)
            if near.any():
                near_txt = (
                    f"; a = {_f(float(np.nanmin(av[near])))}–"
                    f"{_f(float(np.nanmax(av[near])))} at every d ≤ 0.02"
                )
                if ks is not None and ncen is not None and n is not None:
                    near_txt += (
                        f", KS ≤ {_f(float(np.nanmax(ks[near])), 2)}, "
                        f"{_f(100 * float(np.nanmax(ncen[near] / n[near])), 2)} % of "
                        "the runs never diverge there"
                    )
        note = (
            "Quenched reading of the SI's “persistent noise” — inferred, not stated by "
            "the paper (docs/frechet.md, “Readings of the noise”): one offset "
            "Ξ ~ N(0, (0.1 U0)²) per run, held for the whole run, x_div = 10 "
            "(configs/scenes/waits_quenched.toml; the SI Fréchet figure uses it); "
            "Fréchet fits of the diverged runs only (fit-wait --diverged-only; here equal "
            "to the truncated-likelihood fit; a censored fit of the same runs gives "
            f"a ≈ 0.5){near_txt}. p = 3/2 is "
            f"{'inside' if a['p_lo'] <= 1.5 <= a['p_hi'] else 'outside'} the 95 % "
            "interval. Only the SI Fréchet numbers change with the reading; Fig. 4c's "
            "band and the spike figures keep the OU reading / no noise."
        )
    return _plateau_rows("quenched", "quenched reading", a, cmd, note, art)


def _rows_spikes(b: Artifacts) -> list[Row]:
    rows = []
    r = b.attrs("spike_model", "response", "response")
    row = Row(
        "spike_threshold",
        "threshold with one spike Δ = 0.3 U0 vs without",
        "0.28 vs 0.32 (α = 20° cone)",
        paper_value=0.28 / 0.32,
        rel_tol=0.05,
        command="make build/spike_model/response.h5  (valvectl spike-scan ...: smallest "
        "U0 with Δ_c/U0 ≤ 0.3)",
        artifacts=["build/spike_model/response.h5"],
    )
    if r:
        row.ours = r["U0_star_spike"] / r["U0_star"]
        row.ours_text = (
            f"{_f(r['U0_star_spike'], 4)} vs {_f(r['U0_star'], 4)} (ratio "
            f"{_f(row.ours)}; paper ratio {_f(0.28 / 0.32)})"
        )
        row.note = (
            f"Compared as the ratio. The SI's noise-free 0.32 is not the threshold of "
            f"(ᾱ, ζ, λ) = ({_f(r['abar'])}, {_f(r['zeta'])}, {_f(r['lambda'])}) "
            f"({_f(r['U0_star'], 4)}), and the α = 20° cone's parameters are not "
            f"given (its ᾱ = α L/r_o would be 1.42). Spike at τ = {_f(r['spike_t'])} "
            f"(6 s × ω), width {_f(r['spike_width'])} (0.5 s × ω)."
        )
    rows.append(row)
    sc = b.attrs("spike_model", "scan", "spike")
    meas = b.get("spikes_measured", "spikes", "measured/runs")
    row = Row(
        "spike_measured",
        "measured critical spikes vs the model boundary (Fig. 5)",
        "'scatter tightly around the simulated phase boundary'",
        command="make build/spikes_measured/spikes.h5 build/spike_model/scan.h5",
        artifacts=["build/spikes_measured/spikes.h5", "build/spike_model/scan.h5"],
    )
    if sc and meas is not None:
        u0 = b.get("spike_model", "scan", "spike/U0")
        dc = b.get("spike_model", "scan", "spike/delta_c")
        parts = []
        ratios = []
        for rr in meas:
            if not rr["collapsed"]:
                continue
            model = float(np.interp(rr["U0"], u0, dc))
            ratios.append(rr["delta_last"] / model)
            parts.append(
                f"U0/U0* = {_f(rr['U0'] / sc['U0_star'])}: Δ/U0 = "
                f"{_f(rr['delta_last'])} vs model {_f(model)}"
            )
        if ratios:
            row.ours = float(np.median(ratios))
            row.ours_text = f"measured/model = {_f(row.ours)} (median); " + "; ".join(parts)
        row.note = (
            "Measured Δ = last spike before the collapse, from the matched-filter "
            "amplitude of the spike on the base flow (the collapsing spike: highest "
            "smoothed flow before the drop). The sample spike log is synthetic and its "
            "critical amplitudes (sample_data/logs/spikes.truth.json) were not "
            "generated from the oscillator, so agreement is not expected; the base "
            "flows map to U0 via U0 = Q0/(π r_b²)/(ω L) with the α = 20° cone file."
        )
    rows.append(row)
    return rows


def model_band(d_model, t_wait, d, q=(0.05, 0.95)):
    """The model's ``q`` quantiles of ``t_wait`` (censored runs count as +inf) at the
    ensemble's distances, interpolated linearly in (log d, log t) to the distances ``d``
    (clamped at the ends). Returns ``(lo, hi)`` arrays like ``d``."""
    dm = np.asarray(d_model, float)
    tw = np.where(np.isfinite(t_wait), t_wait, np.inf)
    qs = np.quantile(tw, q, axis=1)  # (2, nU)
    order = np.argsort(dm)
    ld = np.log(dm[order])
    x = np.log(np.clip(np.asarray(d, float), dm.min(), dm.max()))
    out = []
    for row in qs[:, order]:
        out.append(np.exp(np.interp(x, ld, np.log(row))))
    return out[0], out[1]


def _rows_experiment(b: Artifacts) -> list[Row]:
    art = ["build/waits_experiment/closure.h5", "build/waits/sim.h5"]
    cmd = (
        "make build/waits_experiment/closure.h5  (analyze-video closure time of each "
        "trial video in configs/scenes/waits_experiment.toml)"
    )
    r1 = Row(
        "fig4c_collapse",
        "measured ω t_wait of two cones vs the model (Fig. 4c)",
        "'collapse well' with ω, 'agreeing quantitatively with the simulation' "
        "(α = 10°, ω = 2.66 /s; α = 20°, ω = 6.45 /s)",
        command=cmd,
        artifacts=art,
    )
    r2 = Row(
        "fig4c_closure_error",
        "measured vs drawn closure time (synthetic videos)",
        "— (pipeline check)",
        command=cmd,
        artifacts=art[:1],
    )
    a = b.attrs("waits_experiment", "closure", "experiment")
    tw_model = b.get("waits", "sim", "sim/t_wait")
    sim_a = b.attrs("waits", "sim", "sim") or {}
    if not a or tw_model is None or "distance" not in sim_a:
        return [r1, r2]
    g = lambda k: b.get("waits_experiment", "closure", f"experiment/{k}")  # noqa: E731
    d, tw, ci = g("distance"), g("omega_t_wait"), g("cone_index")
    ok = np.isfinite(tw)
    lo, hi = model_band(sim_a["distance"], tw_model, d)
    med_lo, med_hi = model_band(sim_a["distance"], tw_model, d, q=(0.5, 0.5))
    inside = ok & (tw >= lo) & (tw <= hi)
    k, n = int(inside.sum()), int(ok.sum())
    per = []
    for j, c in enumerate(a["cones"]):
        m = ok & (ci == j)
        if m.any():
            lr = float(np.median(np.log(tw[m] / med_lo[m])))
            per.append(
                f"{c['label']} (ω = {_f(c['omega_per_s'])} /s): {int(m.sum())} points, "
                f"median measured/model-median {_f(math.exp(lr))}"
            )
    r1.ours = k / n if n else None
    r1.ours_text = (
        f"{k}/{n} closed trials inside the model's 5–95 % band at their d "
        f"({_f(100 * k / n if n else float('nan'), 2)} %; "
        f"{int((~ok).sum())} of {ok.size} trials did not close within the "
        "recording); " + "; ".join(per)
    )
    r1.verdict = "consistent (synthetic, by construction)" if n and k / n >= 0.75 else "differs"
    r1.note = (
        "The measured points are the synthetic sample_data/waits experiment "
        "(valvectl synth waits): each trial's waiting time is one run of the same "
        "oscillator as the model points (the waits scene's ᾱ, ζ, λ, 10 % OU noise) "
        "for both cones, so the collapse with ω and the agreement are built in "
        "(about 90 % of points are expected inside a 5–95 % band); what it checks is "
        "the pipeline: closure detection in the videos, the frame rate read from the "
        "file, U0 = Q/(π r_b²)/(ω L) from each cone file and d = (U0 − U0*)/U0* with "
        "the model's noise-free U0*. The model band is the ensemble's 5 % and 95 % "
        f"quantiles interpolated in (log d, log t) between its {len(sim_a['distance'])} "
        "distances. Cone files: "
        + "; ".join(
            f"{c['file']}: α = {_f(c['alpha_deg'])}°, r_o = {_f(c['r_o_mm'])} mm, "
            f"ω = {_f(c['omega_per_s'])} /s, ᾱ = α L/r_o = {_f(c.get('abar'))}"
            for c in a["cones"]
        )
        + ". The paper gives no geometry for its ω = 6.45 /s cone: r_o is solved from "
        "the SI's ω formula with the other cones' material, thickness and length. "
        "With real cones the collapse would also need equal ᾱ, which these two cone "
        "files do not have: the synthetic trials use the model's ᾱ for both."
    )
    err = b.get("waits_experiment", "closure", "truth/t_close_error")
    if err is not None:
        errf = b.get("waits_experiment", "closure", "truth/t_close_error_frames")
        ts = b.get("waits_experiment", "closure", "truth/t_wait_s")
        dt = b.get("waits_experiment", "closure", "truth/distance")
        e = np.isfinite(err)
        if e.any():
            rel = np.abs(err[e]) / ts[e]
            r2.ours = float(np.max(np.abs(errf[e])))
            r2.ours_text = (
                f"{int(e.sum())} closed trials: measured − drawn = "
                f"{_f(float(np.min(errf[e])), 2)} … {_f(float(np.max(errf[e])), 2)} "
                f"frames (max {_f(float(np.max(rel)) * 100, 2)} % of t_wait); "
                f"d from Q vs generator's d: max |Δd| = "
                f"{_f(float(np.max(np.abs(d - dt))), 2)}"
            )
            r2.verdict = (
                "within one frame" if np.all((errf[e] >= -1e-9) & (errf[e] < 1)) else "differs"
            )
            r2.note = (
                "The generator draws the coaptation slit from the first frame at or "
                "after the drawn t_wait, so the detector (S < 0.1 S_ref for 3 frames) "
                "can only be late, by less than one frame interval; the frame rate "
                "puts ≥ 30 frames before each closure."
            )
    return [r1, r2]


_SECTIONS: list[tuple[str, Callable[[Artifacts], list[Row]]]] = [
    ("Pressure-flow relation (Fig. 3, SI Fig. C)", _rows_pq),
    ("Model and dimensional bridge (SI)", _rows_model),
    ("Waiting-time statistics (SI Fréchet figure)", _rows_frechet),
    ("Measured waiting times (Fig. 4c)", _rows_experiment),
    ("Spikes (Fig. 5, SI spike figure)", _rows_spikes),
    (_ident.TITLE, lambda b: _ident.rows(b)),
]


def write_report(build: str | os.PathLike, out: str | os.PathLike) -> list[Row]:
    """``figures report``: collect the numbers from ``build``, write ``out`` (Markdown,
    atomic), return the rows; ``ConfigError`` naming ``--build`` when it is no folder."""
    from valvectl.errors import ConfigError
    from valvectl.io.atomic import refuse_overwriting, write_text_atomic

    if not Path(build).is_dir():
        raise ConfigError(
            "option --build: no such build folder (run `make figures` or "
            "`valvectl figures step ...` first, or point --build at it)",
            path=build,
        )
    refuse_overwriting(out, sorted(Path(build).rglob("*.h5")))  # the artifacts it reads
    rows = collect(build)
    write_text_atomic(out, render(rows, facts=facts(build), build=build))
    return rows


def collect(build: str | os.PathLike) -> list[Row]:
    """All rows, values read from the artifacts under ``build``."""
    out: list[Row] = []
    with Artifacts(build, missing_ok=True) as b:
        for _, fn in _SECTIONS:
            out.extend(fn(b))
    return out


def facts(build: str | os.PathLike) -> dict:
    """Numbers quoted in the text sections (read from the model artifact)."""
    with Artifacts(build, missing_ok=True) as b:
        m = b.attrs("model", "equilibria", "model") or {}
    out = {}
    if m:
        out["lambda_R"] = m.get("lambda_from_ratio")
        out["zeta_029"] = m.get("zeta_for_u0_star_cal")
        if "abar_cone" in m and "alpha_deg" in m:
            out["abar_10deg"] = m["abar_cone"] * 10.0 / m["alpha_deg"]
        if "velocity_scale_mm_s" in m:
            out["omega_L"] = m["velocity_scale_mm_s"]
            out["U0_2cm_s"] = 20.0 / m["velocity_scale_mm_s"]
        if "r_o_mm" in m:
            out["r_o_mm"] = m["r_o_mm"]
    return out


def _md(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def render(
    rows: list[Row], *, facts: dict | None = None, build: str | os.PathLike | None = None
) -> str:
    """The Markdown text of REPRODUCTION.md (``facts``: see :func:`facts`; ``build``: for
    the pulsatile section, :mod:`valvectl.report.pulse_section`)."""
    by_key = {r.key: r for r in rows}
    fx = {k: _f(v) for k, v in (facts or {}).items()}
    fx = {
        k: fx.get(k, "?")
        for k in ("lambda_R", "zeta_029", "abar_10deg", "omega_L", "U0_2cm_s", "r_o_mm")
    }
    lines = [
        "# Reproduction report",
        "",
        "Generated by `make figures` (`valvectl figures report --build build --out "
        "REPRODUCTION.md`) from the build artifacts; every value below is read from "
        "`build/SCENE/STEP.h5`, produced from the committed `sample_data/` and "
        "`configs/scenes/*.toml`. The sample data are **synthetic** (seeded generators with "
        "known ground truth), so experimental numbers test the pipeline, not the paper's "
        'experiments. "matches" means within the stated relative tolerance of the paper\'s '
        "value; a mismatch is reported, not tuned away.",
        "",
        "Figures: `figures/*.png` (nineteen: the paper's fifteen, fig6_pulsatile, a "
        "prediction beyond the paper, and the identification's fig4ab_identified, "
        "figS_identify, fig4ci_identified; see `docs/figures.md`).",
        "",
    ]
    for title, fn in _SECTIONS:
        with Artifacts("/nonexistent", missing_ok=True) as none:
            keys = [r.key for r in fn(none)]
        sec = [by_key[k] for k in keys if k in by_key]
        lines += [
            f"## {title}",
            "",
            "| quantity | paper | ours | status | how |",
            "|---|---|---|---|---|",
        ]
        for r in sec:
            tol = (
                ""
                if r.rel_tol is None or r.verdict or r.ours is None
                else f" (tol {100 * r.rel_tol:.0f} %)"
            )
            src = f" — from {', '.join(f'`{a}`' for a in r.artifacts)}" if r.artifacts else ""
            lines.append(
                f"| {_md(r.quantity)} | {_md(r.paper)} | {_md(r.ours_text)} | "
                f"{_md(r.status)}{tol} | `{_md(r.command)}`{src} |"
            )
        lines += [""]
        for r in sec:
            if r.note:
                lines.append(f"- **{_md(r.quantity)}**: {_md(r.note)}")
        lines += [""]
    if build is not None:
        from valvectl.report.pulse_section import section_lines

        lines += section_lines(build)
    lines += [
        "## Not reproduced",
        "",
        "- Fig. 4c experimental points of two real cones: `sample_data/` has no measured "
        "waiting times; the figure's red/salmon points are a seeded synthetic experiment "
        "(`sample_data/waits`, drawn from the model itself) measured with the real video "
        "pipeline, see the Fig. 4c rows above.",
        "- Fig. 1c (pig mitral valve): no recording; Fig. 1c/f shows the sample soft-cone "
        "videos and a rendered tethered cone.",
        "",
        "## The paper's own inconsistencies (found while reproducing)",
        "",
        "- SI Eq. S7 writes dy/dτ = (U − 2ζ) + …, without the factor y of the damping term "
        "in main-text Eq. 3; we integrate Eq. 3 (docs/model.md §1).",
        "- SI: R ≡ x₊/x₋ ≥ 1 by definition, yet R = 0.18 is quoted; either reading gives "
        f"λ = {fx['lambda_R']}, not 0.311, and with λ = 0.311 U0* = 0.29 needs "
        f"ζ = {fx['zeta_029']}, not 0.28 (rows above).",
        f"- ᾱ = αL/r_o = 0.67 matches no stated geometry (10°, 27 mm, {fx['r_o_mm']} mm give "
        f"{fx['abar_10deg']}); u0* = 2 cm/s gives U0 = {fx['U0_2cm_s']} with ωL = "
        f"{fx['omega_L']} mm/s, not 0.29 (docs/model.md §6).",
        "- p_s = f_s/(r_b² − r_o²) as printed lacks π; no reading gives 204 Pa (row above).",
        "- SI Fréchet density printed with exp(+(t/s)^−a) (not a density); the SI text "
        "refers to panel c for the mode shift, which is panel d (docs/frechet.md).",
        "- The SI's spike threshold 0.32 (no noise) is not U0* of the stated parameters.",
        "",
    ]
    return "\n".join(lines)
