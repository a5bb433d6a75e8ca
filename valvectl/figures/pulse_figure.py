"""fig6_pulsatile (issue 15): the valve under a pulsatile flow — a prediction of the
model, not a figure of the paper (docs/pulsatile.md).

(a) ``U0c/U0*`` against ``Omega`` for each amplitude, with the quasi-static
(``U0_sn/(1 + A)``) and fast (averaged equation) limits, a second axis in beats per
minute for the scene's cone and the resting human heart rate shaded; (b) the closure
phase of noisy runs near ``U0c`` at a heart rate, with the flow over the cycle.
Reads the artifacts ``pulsatile/scan`` and ``pulsatile/phase`` only.
"""

from __future__ import annotations

import math

import numpy as np

SCENE = "pulsatile"
NEEDS = ((SCENE, "scan"), (SCENE, "phase"))
SIZE_IN = (7.0, 2.8)


def draw_fig6(fig, art) -> None:
    a = art.attrs(SCENE, "scan", "pulse")
    amp = art.get(SCENE, "scan", "pulse/amp")
    omega = art.get(SCENE, "scan", "pulse/omega")
    ratio = art.get(SCENE, "scan", "pulse/U0_c_over_U0_star")
    mono = art.get(SCENE, "scan", "pulse/monotone").astype(bool)
    us = float(a["U0_star"])
    usn = float(a["U0_saddle_node"])  # written by the scan step (no model code here)
    w_s = float(a["omega_per_s"])
    hb = np.asarray(a.get("heart_bpm", (60.0, 80.0)), float)

    ax, bx = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.35, 1.0]})
    colors = ["tab:blue", "tab:orange", "tab:red", "tab:green", "tab:purple"]
    for i, A in enumerate(amp):
        c = colors[i % len(colors)]
        ax.plot(omega, ratio[i], "-", color=c, lw=1.4, label=f"A = {A:g}")
        if (~mono[i]).any():
            ax.plot(omega[~mono[i]], ratio[i][~mono[i]], "x", color=c, ms=4)
        ax.axhline(usn / (1 + A) / us, color=c, ls=":", lw=0.8)
        ax.plot([omega[-1]], [ratio[i][-1]], ">", color=c, ms=4)
    bpm_to_om = 2 * math.pi / 60.0 / w_s
    ax.axvspan(hb[0] * bpm_to_om, hb[1] * bpm_to_om, color="0.85", zorder=0)
    ax.set_xscale("log")
    ax.set_xlabel(r"pulse frequency $\Omega$ (per $\tau$)")
    ax.set_ylabel(r"$U_{0c}/U_0^*$")
    ax.text(0.02, 0.22, "model prediction, noise-free\ndotted: $U_{0,sn}/(1+A)$ "
            r"($\Omega \to 0$)", transform=ax.transAxes, fontsize="x-small", va="bottom")
    ax.legend(fontsize="x-small", frameon=False, loc="lower right")
    top = ax.secondary_xaxis("top", functions=(lambda om: om / bpm_to_om,
                                               lambda b: b * bpm_to_om))
    top.set_xlabel(rf"beats per minute ($\omega$ = {w_s:.3g} /s; shaded: resting heart)",
                   fontsize="small")
    ax.text(-0.1, 1.02, "a", transform=ax.transAxes, ha="right", va="bottom",
            fontweight="bold")

    g = art.attrs(SCENE, "phase", "sim")
    bpm = art.get(SCENE, "phase", "sim/bpm")
    om = art.get(SCENE, "phase", "sim/pulse_omega")
    ph = art.get(SCENE, "phase", "sim/closure_phase")
    bins = np.linspace(0, 2 * math.pi, 25)
    for k in range(bpm.size):
        ok = np.isfinite(ph[k])
        if ok.any():
            bx.hist(ph[k][ok], bins=bins, density=True, histtype="step", lw=1.3,
                    label=rf"{bpm[k]:g} bpm ($\Omega$ = {om[k]:.2g}), "
                          f"{100 * ok.mean():.0f} % closed")
    th = np.linspace(0, 2 * math.pi, 200)
    lo, hi = bx.get_ylim()
    A = g["pulse_amp"]
    bx.plot(th, 0.25 * hi * (1 + A * np.sin(th)), color="0.5", lw=0.8, ls="--",
            label=r"flow $\propto 1 + A\sin\theta$")
    bx.set_ylim(0, hi * 1.45)
    bx.set_xlim(0, 2 * math.pi)
    bx.set_xticks([0, math.pi / 2, math.pi, 3 * math.pi / 2, 2 * math.pi],
                  ["0", r"$\pi/2$", r"$\pi$", r"$3\pi/2$", r"$2\pi$"])
    bx.set_xlabel(r"phase of the cycle at closure $\theta$")
    bx.set_ylabel("density")
    bx.set_title(rf"A = {A:g}, $U_0$ = {g['u0_over_c']:g} $U_{{0c}}$, "
                 rf"$\sigma$ = {g['sigma']:g} OU noise", fontsize="small")
    bx.legend(fontsize="xx-small", frameon=False, loc="upper left")
    bx.text(-0.1, 1.02, "b", transform=bx.transAxes, ha="right", va="bottom",
            fontweight="bold")
