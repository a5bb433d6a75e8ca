"""Issue 18's acceptance: the SI's Fréchet numbers under the quenched reading.

``simulate --noise quenched --sigma 0.1 --x-div 10`` at U0 = U0* (1 + d), d = 0.001 ...
0.8, 5000 runs, then ``fit-wait --diverged-only``: a in [5.0, 6.2] at every d <= 0.02
and the power-law plateau a* in [5.0, 6.2] (the SI: a* ~ 5.6, p = 3/2). The numbers are
in docs/frechet.md ("Readings of the noise").
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from valvectl.fit.frechet import fit_waiting_times
from valvectl.sim import Noise, Params, simulate_ensemble
from valvectl.sim.ensemble import laminar_wait
from valvectl.sim.threshold import u0_star

D = np.array([0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.8])
TMAX = 40 * math.pi
P = Params()


def _fit(seed, likelihood="diverged", d_range=(0.0, 0.5)):
    us = u0_star(P, x_div=10.0)
    u0 = us * (1 + D)
    tw = simulate_ensemble(
        u0, 5000, P, Noise("quenched", 0.1), t_max=TMAX, dt=0.05, x_div=10.0, seed=seed
    )
    tl = laminar_wait(u0, P, t_max=TMAX, dt=0.05, x_div=10.0)
    return fit_waiting_times(
        u0, tw, t_max=TMAX, U0_star=us, t_laminar=tl, likelihood=likelihood, d_range=d_range
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_quenched_reading_gives_the_sis_plateau(seed):
    res = _fit(seed)
    a = res.column("a")
    near = D <= 0.02
    assert np.all((a[near] >= 5.0) & (a[near] <= 6.2)), a
    pl = res.powerlaw
    assert not pl.reason and 5.0 <= pl.a_star <= 6.2, pl
    # the SI's p = 3/2 is inside the interval (p is not singled out: ~1.3-1.5)
    assert pl.p_lo <= 1.5 <= pl.p_hi
    # a rises away from the threshold (8-11 at d = 0.4-0.8), the law fits well
    assert a[-1] > a[-2] > 7.5 > 6.2 > a[D == 0.1][0]
    assert np.all(res.column("ks")[D <= 0.1] < 0.04)
    # the power law over all d also gives a plateau in the band
    assert 5.0 <= _fit(seed, d_range=None).powerlaw.a_star <= 6.2
    # the mode stays ~ s (the SI: "mode ~ s in our case") and lies below t_laminar by an
    # amount growing as d -> 0 (t_laminar ~ -ln d, the mode ~ constant)
    mode_over_s = res.column("mode") / res.column("s")
    assert np.all((mode_over_s > 0.95) & (mode_over_s < 1.0))
    shift = res.mode_shift
    assert np.all(np.diff(shift) > 0) and res.mode_log.c1 > 0.5


def test_censored_fit_of_the_same_runs_cannot_be_the_sis():
    # about half the runs near U0* never diverge (their flow is below U0*): the
    # censored fit sees a defective law and gives a ~ 0.5; the truncated fit, whose law
    # puts no mass beyond t_max, is the diverged-only fit
    cen = _fit(0, likelihood="censored")
    assert np.all(cen.column("a")[D <= 0.02] < 1.0)
    assert np.all(cen.column("n_censored")[D <= 0.002] > 2000)
    tru = _fit(0, likelihood="truncated")
    div = _fit(0)
    np.testing.assert_allclose(tru.column("a"), div.column("a"), rtol=1e-4)


def test_quenched_acceptance_through_the_commands(invoke_cli, tmp_path):
    # the same through `simulate` and `fit-wait` (the command lines)
    us = u0_star(P, x_div=10.0)
    u0 = ",".join(f"{us * (1 + d):.10f}" for d in D)
    sim = tmp_path / "q.h5"
    code, _, err = invoke_cli(
        "--quiet",
        "simulate",
        "--noise",
        "quenched",
        "--sigma",
        "0.1",
        "--x-div",
        "10",
        "--u0",
        u0,
        "--n-runs",
        "5000",
        "--out",
        sim,
    )
    assert code == 0, err
    code, out, err = invoke_cli(
        "--quiet",
        "fit-wait",
        sim,
        "--diverged-only",
        "--u0-star",
        f"{us:.12g}",
        "--distance-range",
        "0:0.5",
        "--json",
    )
    assert code == 0, err
    js = json.loads(out)
    assert js["likelihood"] == "diverged"
    a = np.array([r["a"] for r in js["per_u0"]])
    assert np.all((a[D <= 0.02] >= 5.0) & (a[D <= 0.02] <= 6.2))
    assert 5.0 <= js["a_star"] <= 6.2
