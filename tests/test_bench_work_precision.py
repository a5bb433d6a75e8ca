"""The work-precision benchmark: contract shape of work_precision.json, errors that fall
with dt at each method's order, the Pareto and KS helpers. No timing assertions."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from valvectl.bench import work_precision as wpm

# euler starts at 0.025: the step check refuses 0.05 at U0 = 0.2-0.25 as inaccurate
# (stepcheck.accuracy_error); the reference (rk4) is then 0.05/64, 4x below euler's
# smallest step (rk4's strong error with OU noise is ~6x smaller than euler's at equal dt)
SWEEPS = {
    "rk4": (0.4, 0.2, 0.1, 0.05),
    "heun": (0.1, 0.05, 0.025, 0.0125),
    "euler": (0.025, 0.0125, 0.00625, 0.003125),
}
DT_REF = 0.05 / 64


def _slope(dts, errs) -> float:
    return float(np.polyfit(np.log(dts), np.log(errs), 1)[0])


def _strong(sigma: float, n_paths: int, u0: float) -> dict[str, tuple[list, list]]:
    cfg = wpm.WPConfig(
        u0=(u0,), sigma=sigma, n_paths=n_paths, t_max=12.0, sweeps=SWEEPS, dt_ref=DT_REF
    )
    pairs, refused = wpm.accepted_pairs(cfg)
    assert not refused
    res = wpm.measure_errors(cfg, pairs)["pairs"]
    out = {}
    for m in SWEEPS:
        pr = [p for p in pairs if p[0] == m]
        out[m] = ([dt for _, dt in pr], [res[p]["strong_x"] for p in pr])
    return out


@pytest.mark.parametrize(("method", "order"), [("euler", 1), ("heun", 2), ("rk4", 4)])
def test_noise_free_strong_error_falls_at_the_declared_order(method, order):
    # sigma = 0: smooth forcing, the classical orders. Measured slopes 1.02, 2.00, 4.04;
    # 0.25 allows the pre-asymptotic curvature of the largest steps.
    # U0 = 0.25 (below U0* = 0.2936): the run stays in the well, x(10) smooth in dt
    dts, errs = _strong(0.0, 1, 0.25)[method]
    assert _slope(dts, errs) == pytest.approx(order, abs=0.25)


@pytest.mark.parametrize("method", ["euler", "heun", "rk4"])
def test_ou_strong_error_falls_at_order_one(method):
    # OU noise: the path is Hoelder-1/2, every scheme is strong order 1
    # (valvectl.sim.kernel.METHOD_ORDER_OU). Measured slopes 0.99-1.03 with 64 paths;
    # 0.2 covers the Monte Carlo scatter of 64 paths.
    from valvectl.sim.kernel import METHOD_ORDER_OU

    # U0 = 0.2 is well below U0* even at +4 sigma of the noise: paths stay deep in the
    # well (at U0 = 0.25 one path that nearly escapes can dominate the RMS of 64)
    dts, errs = _strong(0.1, 64, 0.2)[method]
    assert np.all(np.diff(errs) < 0), errs  # strictly smaller at every halving
    assert _slope(dts, errs) == pytest.approx(METHOD_ORDER_OU[method], abs=0.2)


def _tiny_cfg(**kw) -> wpm.WPConfig:
    base = dict(
        n_paths=300,
        timing_runs=20,
        timing_repeats=1,
        sweeps={"rk4": (0.4, 0.1, 0.05, 0.0125), "heun": (0.1, 0.025), "euler": (0.025, 0.00625)},
    )
    base.update(kw)
    return wpm.WPConfig(**base)


@pytest.fixture(scope="module")
def tiny_result():
    return wpm.run(_tiny_cfg())


def test_result_has_the_contract_shape(tiny_result):
    obj = json.loads(json.dumps(wpm.contract_json(tiny_result)))  # JSON-serialisable
    assert set(obj) == {"runs", "metric"}
    assert isinstance(obj["metric"], str)
    assert "strong" in obj["metric"] and "weak" in obj["metric"]
    assert "Kolmogorov-Smirnov" in obj["metric"]
    for r in obj["runs"]:
        assert isinstance(r["method"], str)
        for k in ("dt", "error", "seconds"):
            assert isinstance(r[k], float) and math.isfinite(r[k]) and r[k] >= 0, (k, r)
        assert isinstance(r["default"], bool)
        for k in ("mean_rel_err", "strong_x", "strong_t", "ks_floor"):
            assert isinstance(r[k], float)
    assert len({r["method"] for r in obj["runs"]}) >= 3
    defaults = [r for r in obj["runs"] if r["default"]]
    from valvectl.sim.ensemble import DEFAULT_DT, DEFAULT_METHOD

    assert len(defaults) == 1
    assert defaults[0]["method"] == DEFAULT_METHOD and defaults[0]["dt"] == DEFAULT_DT


def test_weak_error_falls_with_dt_for_every_method(tiny_result):
    # the coupled KS distance at the largest dt of each sweep exceeds the one at the
    # smallest (measured: rk4 0.030 -> 0.010, heun 0.017 -> 0.010, euler 0.030 -> 0.013)
    for m in ("rk4", "heun", "euler"):
        rs = sorted((r for r in tiny_result["runs"] if r["method"] == m), key=lambda r: r["dt"])
        assert rs[-1]["error"] > rs[0]["error"], m
        assert rs[-1]["strong_x"] > rs[0]["strong_x"], m


def test_verdict_is_consistent_with_the_flags(tiny_result):
    v = tiny_result["verdict"]
    d = next(r for r in tiny_result["runs"] if r["default"])
    assert v["on_pareto_front"] == d["pareto"]
    assert v["on_pareto_front"] == (not v["dominated_by"])
    assert isinstance(wpm.verdict_text(v), str)


def test_pareto_front_of_a_known_set():
    s = np.array([1.0, 2.0, 3.0, 2.5, 0.5])
    e = np.array([1.0, 0.5, 0.1, 0.6, 2.0])
    assert wpm.pareto_front(s, e).tolist() == [True, True, True, False, True]
    assert not wpm.robust_front(s, e, np.full(5, 0.01))[3]  # 20 % faster and better
    # a win within the noise (5 % faster, error lower by less than 2 s.e.) does not count
    s2, e2 = np.array([1.0, 1.05]), np.array([0.5, 0.52])
    assert wpm.pareto_front(s2, e2).tolist() == [True, False]
    assert wpm.robust_front(s2, e2, np.full(2, 0.1)).tolist() == [True, True]


def test_ks_distance_matches_scipy_and_counts_censored_runs():
    from scipy.stats import ks_2samp

    rng = np.random.default_rng(1)
    a, b = rng.normal(size=300), rng.normal(0.2, size=400)
    assert wpm.ks_distance(a, b) == pytest.approx(ks_2samp(a, b).statistic, abs=1e-12)
    # censored at +inf: 30 % censored against none gives 0.3
    c = np.concatenate([np.ones(70), np.full(30, np.inf)])
    assert wpm.ks_distance(c, np.ones(100)) == pytest.approx(0.3)


def test_bench_cli_writes_json_and_png(invoke_cli, tmp_path, monkeypatch):
    monkeypatch.setattr(
        wpm.WPConfig,
        "quick",
        classmethod(
            lambda cls: _tiny_cfg(
                n_paths=100, sweeps={"rk4": (0.1, 0.05), "heun": (0.05,), "euler": (0.025,)}
            )
        ),
    )
    md = tmp_path / "BENCHMARKS.md"
    code, out, err = invoke_cli(
        "bench",
        "--quick",
        "--only",
        "work_precision",
        "--out",
        tmp_path / "b",
        "--json",
        "--markdown",
        md,
    )
    assert code == 0, err
    summary = json.loads(out)
    assert "work_precision" in summary
    obj = json.loads((tmp_path / "b" / "work_precision.json").read_text())
    assert set(obj) == {"runs", "metric"} and len(obj["runs"]) == 4
    png = (tmp_path / "b" / "work_precision.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    text = md.read_text()
    for needle in (
        "## Work-precision",
        "- date: ",
        "- command: `valvectl",
        "- machine: ",
        "**Verdict.**",
        "](docs/img/bench-work-precision.png)",
        "not measured",
    ):
        assert needle in text, needle
    img = tmp_path / "docs" / "img" / "bench-work-precision.png"
    assert img.read_bytes() == png and len(png) < 200_000


def test_ceiling_follows_the_stated_formula():
    from valvectl.bench.throughput import FLOPS_PER_RK4_STEP, INT_OPS_PER_RK4_STEP, ceiling

    c = ceiling({"model": "x", "cores": 2, "ghz": 2.0, "simd": "avx2", "fma": True})
    # 2 cores x 2 GHz x 4 lanes x 2 ports / ops per step
    assert c["steps_per_s"] == pytest.approx(32e9 / (FLOPS_PER_RK4_STEP + INT_OPS_PER_RK4_STEP))
    assert c["steps_per_s_flops_only"] == pytest.approx(32e9 / FLOPS_PER_RK4_STEP)
    # the CPU's FMA is named and said to be unused (the kernel does not contract)
    assert "FMA present in the CPU but not used" in c["assumptions"]
    # the gathers' load-port bound is looser than the ALU bound here
    assert c["gather_loads_per_step"] == 4


def test_bench_cli_rejects_an_unknown_section(invoke_cli, tmp_path):
    code, _, err = invoke_cli("bench", "--only", "nope", "--out", tmp_path / "b")
    assert code == 2 and "--only" in err
    assert not (tmp_path / "b").exists()


@pytest.mark.parametrize("default_dt", [0.05, 0.04, 0.03])
def test_the_default_dt_is_always_measured(default_dt):
    # the sweep is built around the simulator's default, so a changed DEFAULT_DT stays
    # marked in work_precision.json (and the fine noise grid still nests every dt)
    cfg = wpm.WPConfig(u0=(0.3,), n_paths=8, t_max=12.0).resolved(default_dt)
    assert default_dt in cfg.sweeps["rk4"]
    assert cfg.dt_ref == pytest.approx(default_dt * wpm.REF_FACTOR)
    assert min(min(v) for v in cfg.sweeps.values()) > cfg.dt_ref  # the reference is finer
    pairs, _ = wpm.accepted_pairs(cfg)
    assert ("rk4", default_dt) in pairs
    res = wpm.measure_errors(cfg, pairs)["pairs"]
    assert all(math.isfinite(v["strong_x"]) for v in res.values())
