"""REPRODUCTION.md section for fig6_pulsatile (issue 15): a prediction of the model, not a
result of the paper. Kept in its own module so the report can include it with one call
(:func:`section_lines`); reads only ``build/pulsatile/{scan,phase}.h5``."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

#: artifacts this section reads (add to the report's NEEDS)
SCENE = "pulsatile"
NEEDS = ((SCENE, "scan"), (SCENE, "phase"))


def _read(build: Path):
    """The two artifacts' numbers, through the report's one artifact reader (absent:
    None; damaged: a DataError naming the file, as for every other section)."""
    from valvectl.io.artifacts import Artifacts

    with Artifacts(build, missing_ok=True) as art:
        if not all(art.exists(*need) for need in NEEDS):
            return None
        s = art.attrs(SCENE, "scan", "pulse")
        g = art.attrs(SCENE, "phase", "sim")
        out = {
            "amp": art.get(SCENE, "scan", "pulse/amp"),
            "omega": art.get(SCENE, "scan", "pulse/omega"),
            "ratio": art.get(SCENE, "scan", "pulse/U0_c_over_U0_star"),
            "mono": art.get(SCENE, "scan", "pulse/monotone"),
            "bpm": art.get(SCENE, "phase", "sim/bpm"),
            "om_b": art.get(SCENE, "phase", "sim/pulse_omega"),
            "phase": art.get(SCENE, "phase", "sim/closure_phase"),
        }
        if s is None or g is None or any(v is None for v in out.values()):
            return None
        for k, src in (("U0_star", s), ("U0_sn", s), ("omega_per_s", s), ("pulse_amp", g)):
            key = {"U0_sn": "U0_saddle_node"}.get(k, k)
            if key not in src:
                return None
            out[k] = float(src[key])
    return out


def section_lines(build: str | os.PathLike) -> list[str]:
    """Markdown lines of the section (a 'not built' line when the artifacts are absent)."""
    lines = [
        "## Beyond the paper: pulsatile flow (fig6_pulsatile)",
        "",
        "**A prediction of the model, not a result of the paper** (issue 15; derivations "
        "and numbers in docs/pulsatile.md). The paper only names periodic forcing as "
        "future work; nothing here is compared with a measurement.",
        "",
    ]
    d = _read(Path(build))
    if d is None:
        return lines + ["Not built: `make fig6` (build/pulsatile/scan.h5, phase.h5).", ""]
    w_s = d["omega_per_s"]
    heart = [60.0, 80.0]
    lines += [
        "| A | U0c/U0* at the smallest Omega | quasi-static limit U0_sn/((1+A) U0*) | "
        "at 60-80 bpm (alpha = 10° cone) | at the largest Omega |",
        "|---|---|---|---|---|",
    ]
    for i, a in enumerate(d["amp"]):
        om_h = [2 * math.pi * b / 60.0 / w_s for b in heart]
        at_h = np.interp(om_h, d["omega"], d["ratio"][i])
        qs = d["U0_sn"] / (1 + a) / d["U0_star"]
        lines.append(
            f"| {a:g} | {d['ratio'][i][0]:.3f} (Omega = {d['omega'][0]:.3g}) | "
            f"{qs:.3f} | {at_h[0]:.3f}-{at_h[1]:.3f} | {d['ratio'][i][-1]:.3f} "
            f"(Omega = {d['omega'][-1]:.3g}) |"
        )
    lines += [""]
    for k, b in enumerate(d["bpm"]):
        ph = d["phase"][k]
        ok = np.isfinite(ph)
        if ok.any():
            z = np.mean(np.exp(1j * ph[ok]))
            lines.append(
                f"- closure phase at {b:g} bpm (Omega = {d['om_b'][k]:.3g}), "
                f"A = {d['pulse_amp']:g}, 10 % OU noise: {100 * ok.mean():.0f} % "
                f"closed, mean resultant length {abs(z):.3f}, mean phase "
                f"{np.angle(z) % (2 * math.pi):.2f} rad"
            )
    nm = int(np.sum(~d["mono"].astype(bool)))
    lines += [
        f"- non-monotone closing sets on the scan: {nm}",
        "",
        "Test of the prediction: a pulsatile pump on the same rig (docs/pulsatile.md section 6).",
        "",
    ]
    return lines
