"""Noise-free model steps: thresholds, equilibria, calibration, phase portraits."""

from __future__ import annotations

import numpy as np

from valvectl.figures.scenes import resolve
from valvectl.figures.steps._common import step_output


def _cone_numbers(scene, ctx) -> dict:
    """omega, abar, omega L and p_s (both Seide readings) of the scene's cone."""
    if not getattr(scene, "cone", ""):
        return {}
    from valvectl.config import load_cone
    from valvectl.sim.params import from_cone

    cone = load_cone(resolve(ctx.scene_path, scene.cone))
    out = {}
    for area in ("as_written", "annulus"):
        cp = from_cone(cone, seide_form=area)
        out[f"p_s_{area}_Pa"] = cp.p_s_Pa
    out.update(omega_per_s=cp.omega_per_s, abar_cone=cp.abar,
               velocity_scale_mm_s=cp.velocity_scale_mm_s,
               alpha_deg=cone.geometry.alpha_deg, r_o_mm=cone.geometry.r_o_mm)
    return out


def equilibria(scene, ctx) -> None:
    from valvectl.io.h5 import put, set_attrs
    from valvectl.sim.model import equilibria as eq
    from valvectl.sim.threshold import (
        lambda_from_ratio,
        u0_saddle_node,
        u0_star,
        zeta_from_u0_star,
    )

    m = scene.model
    p = m.params()
    us = u0_star(p, x_div=m.x_div)
    sn = u0_saddle_node(p)
    u = np.linspace(0.0, scene.saddle_node.u0_max, scene.saddle_node.n)
    xm, xp = eq(u, p)
    cal = scene.calibration
    xm_c, xp_c = eq(np.array([cal.u0_star]), p)
    lam_cal = lambda_from_ratio(cal.ratio, cal.u0_star, m.abar)
    res = {"U0_star": us, "U0_saddle_node": sn,
           "ratio_at_u0_star_cal": float(xm_c[0] / xp_c[0]),
           "lambda_from_ratio": lam_cal, "ratio": cal.ratio, "u0_star_cal": cal.u0_star}
    try:
        res["zeta_for_u0_star_cal"] = zeta_from_u0_star(cal.u0_star, m.abar, m.lam)
    except ValueError as exc:
        res["zeta_for_u0_star_cal"] = float("nan")
        res["zeta_for_u0_star_cal_error"] = str(exc)
    try:
        res["zeta_with_lambda_from_ratio"] = zeta_from_u0_star(cal.u0_star, m.abar, lam_cal)
    except ValueError as exc:
        res["zeta_with_lambda_from_ratio"] = float("nan")
        res["zeta_with_lambda_from_ratio_error"] = str(exc)
    res.update(_cone_numbers(scene, ctx))
    inputs = [resolve(ctx.scene_path, scene.cone)] if scene.cone else []
    with step_output(scene, ctx, "equilibria", inputs) as f:
        g = f.create_group("model")
        put(g, "U0", u, units="1")
        put(g, "x_minus", xm, units="1", description="stable node/focus; NaN: none")
        put(g, "x_plus", xp, units="1", description="saddle; NaN: none")
        set_attrs(g, {"abar": m.abar, "zeta": m.zeta, "lambda": m.lam, "x_div": m.x_div,
                      **res})


# ---------------------------------------------------------------- phase portraits
def _rk4(x, y, u, p, h):
    """One classical rk4 step at constant ``U = u``: the simulator's own step
    (:func:`valvectl.sim.kernel.step`, compiled, here on NumPy arrays or floats)."""
    from valvectl.sim.kernel import METHOD_CODE, step

    return step(METHOD_CODE["rk4"], x, y, u, u, u, h, 2.0 * p.zeta, 1.0 / p.lam, p.abar)


def basin(u0: float, p, xs: np.ndarray, ys: np.ndarray, *, x_div: float, t_max: float,
          h: float = 0.05) -> np.ndarray:
    """Fate of each initial condition on the grid ``xs x ys`` at constant ``U = u0``.

    Returns an int8 array (len(ys), len(xs)): 1 = attracted to ``x_-`` (trapped in its
    well: energy below the saddle's barrier, left of it), 0 = diverges (``x >= x_div`` or
    trapped right of the saddle), -1 = undecided by ``t_max``. Energy criterion as in
    :mod:`valvectl.sim.threshold` (valid for ``U < 2 zeta``).
    """
    from valvectl.sim.model import equilibria as eq
    from valvectl.sim.model import potential

    xm, xp = eq(np.array([u0]), p)
    X, Y = np.meshgrid(xs, ys)
    fate = np.full(X.shape, -1, np.int8)
    if not np.isfinite(xp[0]):
        fate[:] = 0
        return fate
    xsad = float(xp[0])

    def V(x):
        return potential(x, u0, p)

    barrier = V(xsad)
    idx = np.flatnonzero(np.ones(X.size, bool))
    x, y = X.ravel().copy(), Y.ravel().copy()
    out = fate.ravel()
    n = int(np.ceil(t_max / h))
    for k in range(n + 1):
        if k % 10 == 0 or k == n:
            e = 0.5 * y * y + V(x)
            below = e < barrier
            div = (x >= x_div) | (below & (x > xsad))
            conv = below & (x < xsad) & ~div
            done = div | conv
            out[idx[div]] = 0
            out[idx[conv]] = 1
            keep = ~done
            idx, x, y = idx[keep], x[keep], y[keep]
            if idx.size == 0 or k == n:
                break
        x, y = _rk4(x, y, u0, p, h)
    return out.reshape(fate.shape)


def separatrix(u0: float, p, *, t_back: float = 60.0, h: float = 0.01,
               box: float = 3.0) -> list[np.ndarray]:
    """The saddle's stable manifold (both branches), by backward integration from
    ``x_+ -/+ eps v_s``; each branch an (m, 2) array of (x, y)."""
    from valvectl.sim.model import equilibria as eq
    from valvectl.sim.model import jacobian

    _, xp = eq(np.array([u0]), p)
    if not np.isfinite(xp[0]):
        return []
    xs = float(xp[0])
    j = jacobian(xs, u0, p)
    w, v = np.linalg.eig(j)
    vs = np.real(v[:, int(np.argmin(np.real(w)))])
    out = []
    for sgn in (-1.0, 1.0):
        x, y = xs + sgn * 1e-6 * vs[0], sgn * 1e-6 * vs[1]
        pts = [(x, y)]
        for _ in range(int(t_back / h)):
            x, y = _rk4(np.float64(x), np.float64(y), u0, p, -h)
            pts.append((float(x), float(y)))
            if abs(x) > box or abs(y) > box:
                break
        out.append(np.asarray(pts))
    return out


def phase(scene, ctx) -> None:
    from valvectl.io.h5 import put, set_attrs
    from valvectl.sim.ensemble import simulate_paths
    from valvectl.sim.model import classify
    from valvectl.sim.model import equilibria as eq
    from valvectl.sim.noise import Noise
    from valvectl.sim.threshold import u0_star

    m, ph = scene.model, scene.phase
    p = m.params()
    us = u0_star(p, x_div=m.x_div)
    xs = np.linspace(*ph.x_range, ph.grid)
    ys = np.linspace(*ph.y_range, ph.grid)
    with step_output(scene, ctx, "phase") as f:
        top = f.create_group("phase")
        put(top, "x", xs, units="1")
        put(top, "y", ys, units="1", description="dx/dtau")
        set_attrs(top, {"U0_star": us, "abar": m.abar, "zeta": m.zeta, "lambda": m.lam})
        for name, u0 in (("below", ph.u0_below), ("at_star", us)):
            g = top.create_group(name)
            put(g, "basin", basin(u0, p, xs, ys, x_div=m.x_div, t_max=ph.t_max), units="1",
                description="1: attracted to x-, 0: diverges, -1: undecided")
            for k, br in enumerate(separatrix(u0, p)):
                put(g, f"separatrix_{k}", br, units="1", description="(x, y) stable manifold")
            tr = simulate_paths(u0, 1, p, Noise.none(), t_max=scene.phase.t_max / 2,
                                dt=0.01, x_div=m.x_div)
            put(g, "rest_x", tr["x"][0], units="1")
            put(g, "rest_y", tr["y"][0], units="1")
            xm, xp = eq(np.array([u0]), p)
            set_attrs(g, {"U0": u0, "x_minus": float(xm[0]), "x_plus": float(xp[0]),
                          "x_minus_kind": classify(float(xm[0]), u0, p),
                          "x_plus_kind": classify(float(xp[0]), u0, p)})
