"""fit_frechet's three likelihoods: censored (default), diverged (complete sample of the
diverged runs) and truncated (diverged runs conditioned on t < t_max)."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pytest
from scipy.stats import invweibull

from valvectl.fit.frechet import LIKELIHOODS, fit_frechet, fit_waiting_times

A, S = 5.6, 10.0


def _frechet(n, rng, a=A, s=S):
    return invweibull(c=a, scale=s).rvs(size=n, random_state=rng)


def test_the_three_fits_agree_on_uncensored_data():
    t = _frechet(2000, np.random.default_rng(3))
    fits = {lik: fit_frechet(t, likelihood=lik) for lik in LIKELIHOODS}
    ref = fits["censored"]
    assert ref.ok and ref.likelihood == "censored"
    for lik, f in fits.items():
        assert f.likelihood == lik and f.n == 2000 and f.n_censored == 0
        for k in ("a", "s", "a_lo", "a_hi", "s_lo", "s_hi", "mode", "loglik", "ks"):
            assert getattr(f, k) == pytest.approx(getattr(ref, k), rel=1e-9), (lik, k)
    # an infinite window truncates nothing; a finite one far in the tail (1 - F = 1e-12)
    # changes the truncated fit only negligibly
    tail = S * (-math.log1p(-1e-12)) ** (-1 / A)
    for t_max in (np.inf, tail):
        f = fit_frechet(t, t_max=t_max, likelihood="truncated")
        assert f.a == pytest.approx(ref.a, rel=1e-8) and f.s == pytest.approx(ref.s, rel=1e-8)
    # and against scipy's complete-sample MLE
    c, _, scale = invweibull.fit(t, floc=0)
    assert ref.a == pytest.approx(c, rel=1e-3) and ref.s == pytest.approx(scale, rel=1e-3)


def _truncated_sample(n_total, rng, q):
    """Fréchet sample with the runs beyond the q-quantile not diverged (inf)."""
    t = _frechet(n_total, rng)
    t_max = S * (-math.log(q)) ** (-1 / A)  # F(t_max) = q
    return np.where(t <= t_max, t, np.inf), t_max


def test_truncated_fit_recovers_the_truth_with_its_stated_coverage():
    # 50 samples, 430 runs of which ~30 % beyond t_max (dropped: ~300 diverged runs).
    # True 95 % coverage: hits ~ Binomial(50, 0.95), P(<= 42) = 0.2 %. The intervals must
    # not be trivially wide: mean width within 25 % of 2 * 1.96 * (the spread of the
    # estimates over the 50 samples).
    rng = np.random.default_rng(321)
    hits_a = hits_s = 0
    a_hat, widths = [], []
    for _ in range(50):
        t, t_max = _truncated_sample(430, rng, 0.7)
        f = fit_frechet(t, t_max=t_max, likelihood="truncated")
        assert f.ok, f.reason
        hits_a += f.a_lo <= A <= f.a_hi
        hits_s += f.s_lo <= S <= f.s_hi
        a_hat.append(f.a)
        widths.append(f.a_hi - f.a_lo)
    assert hits_a >= 43 and hits_s >= 43
    assert np.mean(widths) == pytest.approx(2 * 1.96 * np.std(a_hat), rel=0.25)
    # unbiased to its standard error
    assert abs(np.mean(a_hat) - A) < 3 * np.std(a_hat) / math.sqrt(50) + 0.05


def test_diverged_only_is_biased_on_a_truncated_frechet_but_truncated_is_not():
    t, t_max = _truncated_sample(6000, np.random.default_rng(11), 0.6)
    cen = fit_frechet(t, t_max=t_max, likelihood="censored")
    div = fit_frechet(t, t_max=t_max, likelihood="diverged")
    tru = fit_frechet(t, t_max=t_max, likelihood="truncated")
    assert cen.a_lo <= A <= cen.a_hi and tru.a_lo <= A <= tru.a_hi
    assert div.a_lo > A + 2.0  # ~9.5: the complete-sample fit of the early 60 %
    assert cen.n_censored == div.n_censored == tru.n_censored == int(np.isinf(t).sum())
    # goodness of fit: the truncated law describes the diverged runs, the complete one not
    assert tru.ks < 1.63 / math.sqrt(tru.n_observed) and div.ks > 0.05


def test_truncated_with_per_run_windows():
    rng = np.random.default_rng(8)
    n = 5000
    t = _frechet(n, rng)
    window = rng.uniform(9.0, 14.0, size=n)
    keep = t <= window
    f = fit_frechet(np.where(keep, t, np.inf), t_max=window, likelihood="truncated")
    assert f.a_lo <= A <= f.a_hi and f.s_lo <= S <= f.s_hi
    assert math.isnan(f.ks)  # no single window: KS not defined


def test_defective_law_diverged_equals_truncated():
    # quenched-noise situation: a fraction never diverges at all; the diverging ones
    # are Fréchet well inside t_max. The truncated fit is then the diverged-only fit,
    # and both recover the law of the diverging runs; the censored fit does not.
    rng = np.random.default_rng(5)
    t = _frechet(3000, rng)
    t[rng.random(3000) < 0.5] = np.inf
    t_max = 40 * math.pi
    div = fit_frechet(t, t_max=t_max, likelihood="diverged")
    tru = fit_frechet(t, t_max=t_max, likelihood="truncated")
    cen = fit_frechet(t, t_max=t_max, likelihood="censored")
    assert div.a_lo <= A <= div.a_hi
    assert tru.a == pytest.approx(div.a, rel=1e-4)
    assert cen.a < 1.0


def test_bad_likelihood_and_reasons_name_it():
    with pytest.raises(ValueError, match="likelihood"):
        fit_frechet(np.ones(20), likelihood="complete")
    f = fit_frechet(np.full(20, np.inf), t_max=5.0, likelihood="truncated")
    assert not f.ok and f.likelihood == "truncated"


def test_fit_waiting_times_passes_the_likelihood_on():
    rng = np.random.default_rng(2)
    tw = np.vstack([_frechet(800, rng), _frechet(800, rng, a=8.0, s=6.0)])
    tw[0, :300] = np.inf
    res = fit_waiting_times([0.3, 0.31], tw, t_max=100.0, U0_star=0.29, likelihood="diverged")
    assert res.likelihood == "diverged"
    assert all(f.likelihood == "diverged" for f in res.fits)
    assert res.fits[0].n_censored == 300 and res.fits[0].a_lo <= A <= res.fits[0].a_hi


def _write_sim(path, tw, t_max=40 * math.pi):
    with h5py.File(path, "w") as f:
        g = f.create_group("sim")
        g.create_dataset("U0", data=0.3 * (1 + np.array([0.01, 0.05, 0.1, 0.2, 0.4])))
        g["U0"].attrs["units"] = "1"
        g.create_dataset("t_wait", data=tw).attrs["units"] = "tau"
        g.create_dataset("t_laminar", data=np.full(5, 9.0)).attrs["units"] = "tau"
        g.attrs["t_max"] = t_max
        g.attrs["U0_star"] = 0.3


def test_cli_fit_wait_diverged_only_and_truncated(invoke_cli, tmp_path):
    rng = np.random.default_rng(4)
    tw = np.vstack([_frechet(1500, rng) for _ in range(5)])
    tw[:, :700] = np.inf  # half never diverge
    sim = tmp_path / "sim.h5"
    _write_sim(sim, tw)
    res = {}
    for args in (
        [],
        ["--diverged-only"],
        ["--likelihood", "truncated"],
        ["--likelihood", "diverged", "--diverged-only"],
    ):
        out = tmp_path / f"fit{len(res)}.h5"
        code, stdout, err = invoke_cli("--quiet", "fit-wait", sim, "--json", "--out", out, *args)
        assert code == 0, err
        js = json.loads(stdout)
        res[tuple(args)] = js
        with h5py.File(out) as f:
            assert f["fit"].attrs["likelihood"] == js["likelihood"]
            assert np.allclose(f["fit/a"][...], [r["a"] for r in js["per_u0"]])
    assert res[()]["likelihood"] == "censored"
    assert res[("--diverged-only",)]["likelihood"] == "diverged"
    assert res[("--likelihood", "truncated")]["likelihood"] == "truncated"
    a_div = np.array([r["a"] for r in res[("--diverged-only",)]["per_u0"]])
    a_cen = np.array([r["a"] for r in res[()]["per_u0"]])
    assert np.all(np.abs(a_div - A) < 0.6) and np.all(a_cen < 1.5)
    code, _, err = invoke_cli("fit-wait", sim, "--diverged-only", "--likelihood", "truncated")
    assert code == 2 and "--diverged-only" in err
    code, _, err = invoke_cli("fit-wait", sim, "--likelihood", "complete")
    assert code == 2
