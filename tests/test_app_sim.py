"""The model family's application layer (valvectl.app.sim, app.fits, app.runner), its io
products (io.sim_h5, io.fit_h5), the one right-hand side and potential of the model, and
the figure steps that call them."""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from valvectl.app.report import Collecting
from valvectl.errors import ConfigError, DataError
from valvectl.sim import Noise, Params, simulate_ensemble
from valvectl.sim.model import accel, equilibria, potential

ROOT = Path(__file__).resolve().parents[1]
P = Params()


# ------------------------------------------------------------ one RHS, one potential
def test_accel_is_minus_the_potentials_slope_plus_damping():
    """y' = -V'(x) + (U - 2 zeta) y: the right-hand side and the potential agree (central
    differences of V), on arrays and floats alike."""
    x = np.linspace(-0.3, 0.9, 13)
    u, h = 0.27, 1e-6
    dV = (potential(x + h, u, P) - potential(x - h, u, P)) / (2 * h)
    for y in (0.0, 0.4):
        got = accel(x, y, u, 2 * P.zeta, 1 / P.lam, P.abar)
        np.testing.assert_allclose(got, -dV + (u - 2 * P.zeta) * y, rtol=0, atol=1e-8)
        assert accel(float(x[3]), y, u, 2 * P.zeta, 1 / P.lam, P.abar) == got[3]
    # equilibria are zeros of the force; the saddle x+ is the potential's barrier (max)
    xm, xp = equilibria(np.array([u]), P)
    for xe in (xm[0], xp[0]):
        assert abs(accel(xe, 0.0, u, 2 * P.zeta, 1 / P.lam, P.abar)) < 1e-14
    assert potential(xp[0], u, P) > max(
        potential(xp[0] + 1e-3, u, P), potential(xp[0] - 1e-3, u, P)
    )


def test_phase_portrait_rk4_is_the_kernels_step_and_4th_order():
    """The phase-portrait integrator (figures.steps.model._rk4) is the simulator's own
    step: on arrays element-wise bit-identical to scalar calls, and 4th order against
    solve_ivp."""
    from scipy.integrate import solve_ivp

    from valvectl.figures.steps.model import _rk4

    u = 0.25
    x0, y0 = np.array([0.0, 0.05, -0.1]), np.array([0.0, 0.1, -0.2])
    xa, ya = _rk4(x0, y0, u, P, 0.05)
    for i in range(3):
        xs, ys = _rk4(float(x0[i]), float(y0[i]), u, P, 0.05)
        assert xs == xa[i] and ys == ya[i]

    def f(t, s):
        return [s[1], accel(s[0], s[1], u, 2 * P.zeta, 1 / P.lam, P.abar)]

    ref = solve_ivp(f, (0, 4.0), [0.05, 0.1], method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
    errs = []
    for h in (0.1, 0.05):
        x, y = 0.05, 0.1
        for _ in range(round(4.0 / h)):
            x, y = _rk4(x, y, u, P, h)
        errs.append(math.hypot(x - ref[0], y - ref[1]))
    assert 12 < errs[0] / errs[1] < 20  # 2^4 = 16


# ------------------------------------------------------------------------ simulate
def test_simulate_returns_the_ensemble_and_writes_it_with_extra_attributes(tmp_path):
    from valvectl.app.sim import simulate
    from valvectl.io.sim_h5 import read_sim

    u0 = np.array([0.28, 0.31])
    c = Collecting()
    out = tmp_path / "s.h5"
    res = simulate(
        u0=u0,
        n_runs=300,
        t_max=60.0,
        seed=5,
        chunk_runs=100,
        out=out,
        sim_attrs={"U0_star": 0.29},
        root_attrs={"step": "sim"},
        reporter=c.reporter,
    )
    ref = simulate_ensemble(u0, 300, P, Noise(), t_max=60.0, seed=5)
    np.testing.assert_array_equal(res.t_wait, ref)
    assert any("6 chunk(s)" in m for m in c.infos)
    back = read_sim(out)
    np.testing.assert_array_equal(back.t_wait, ref)
    np.testing.assert_array_equal(back.U0, u0)
    assert back.attrs["U0_star"] == 0.29 and back.t_max == 60.0 and back.attrs["seed"] == 5
    with h5py.File(out) as f:
        assert f.attrs["step"] == "sim" and json.loads(f.attrs["config"])["n_runs"] == 300
    assert not (tmp_path / "s.h5.partial").exists()
    # the diverged fraction and median summarise t_wait
    assert res.diverged[1] == np.isfinite(ref[1]).mean()


@pytest.mark.parametrize(
    "kw, option",
    [
        ({"u0": np.array([0.3]), "n_runs": 0}, "--n-runs"),
        ({"u0": np.array([0.3]), "chunk_runs": 0}, "--chunk-runs"),
        ({"u0": np.array([0.3]), "workers": 0}, "--workers"),
        ({"u0": np.array([0.3]), "t_max": -1.0}, "--t-max"),
        ({}, "--u0"),
        ({"u0_mm_s": np.array([10.0])}, "--u0-mm-s"),
        ({"u0": np.array([0.3]), "n_runs": 10**15}, "--n-runs"),  # memory
    ],
)
def test_simulate_bad_options_are_config_errors_naming_them(kw, option, tmp_path):
    from valvectl.app.sim import simulate

    with pytest.raises(ConfigError, match=option.replace("-", r"\-")):
        simulate(out=tmp_path / "o.h5", **kw)
    assert not list(tmp_path.iterdir())


def test_interrupted_sweep_reports_the_kept_chunks(tmp_path, monkeypatch, interrupt_after):
    import valvectl.sim.ensemble as ens
    from valvectl.app.sim import simulate

    interrupt_after(ens, "run_chunk", 2)
    c = Collecting()
    with pytest.raises(KeyboardInterrupt):
        simulate(
            u0=np.array([0.3]),
            n_runs=400,
            chunk_runs=100,
            t_max=30.0,
            out=tmp_path / "o.h5",
            reporter=c.reporter,
        )
    assert any("2 of 4 chunks kept" in m for m in c.infos), c.infos
    assert not (tmp_path / "o.h5").exists()


def test_damaged_checkpoint_chunk_warns_through_the_reporter(tmp_path):
    from valvectl.scale.checkpoint import ChunkCheckpoint
    from valvectl.sim.ensemble import Chunk

    c = Collecting()
    ck = ChunkCheckpoint(tmp_path / "o.h5", "simulate", {"a": 1}, warn=c.reporter.warn).open()
    ck.save(Chunk(0, 0, 2), np.zeros(2))
    f = next(ck.dir.glob("chunk-*.npz"))
    f.write_bytes(f.read_bytes()[:10])
    assert ck.load(Chunk(0, 0, 2)) is None
    assert len(c.warnings) == 1 and f.name in c.warnings[0]


# ---------------------------------------------------------- threshold, calibrate
def test_threshold_and_calibrate_results():
    from valvectl.app.sim import calibrate, threshold
    from valvectl.sim.threshold import diverges_from_rest

    r = threshold(tol=1e-7)
    assert diverges_from_rest(r.U0_star + 1e-6, P)
    assert not diverges_from_rest(r.U0_star - 1e-6, P)
    from valvectl.sim.model import discriminant

    assert discriminant(r.U0_saddle_node, P) == pytest.approx(0.0, abs=1e-12)
    cal = calibrate(u0_star=r.U0_star, lam=0.311)
    assert cal.zeta == pytest.approx(0.28, abs=1e-6)  # the run from rest inverts
    assert cal.as_dict()["lambda"] == 0.311
    with pytest.raises(ConfigError, match="--x-div"):
        threshold(x_div=0.2)


# ----------------------------------------------------------------------- spike-scan
def test_spike_scan_matches_the_core_and_roundtrips(tmp_path):
    from valvectl.app.sim import SpikeMap, spike_scan
    from valvectl.io.sim_h5 import read_spike
    from valvectl.sim.spike import critical_amplitude

    u0 = np.array([0.2, 0.25, 0.27])
    out = tmp_path / "s.h5"
    m = SpikeMap(np.array([0.5]), np.array([0.1, 0.2]), np.array([[1.0], [np.inf]]))
    r = spike_scan(
        u0=u0,
        t_max=40.0,
        tol=1e-3,
        chunk_u0=2,
        grid=np.array([0.0, 2.0]),
        out=out,
        spike_attrs={"U0_star": 0.29},
        spike_map=m,
    )
    np.testing.assert_array_equal(r.delta_c, critical_amplitude(u0, P, t_max=40.0, tol=1e-3))
    back = read_spike(out)
    np.testing.assert_array_equal(back.delta_c, r.delta_c)
    np.testing.assert_array_equal(back.t_wait, r.t_wait)
    np.testing.assert_array_equal(back.map_t_wait, m.t_wait)
    assert back.attrs["U0_star"] == 0.29 and back.attrs["tol"] == 1e-3
    # above Delta_c/U0 the run diverges, below it converges (the grid's rows)
    assert np.all(np.isinf(r.t_wait[0])) and np.all(np.isfinite(r.t_wait[1]))


# --------------------------------------------------------------------------- params
def test_cone_params_seide_readings():
    from valvectl.app.sim import cone_params

    a = cone_params(ROOT / "configs" / "cone_alpha20.toml")
    b = cone_params(ROOT / "configs" / "cone_alpha20.toml", seide_form="annulus")
    assert a.params.p_s_Pa == pytest.approx(math.pi * b.params.p_s_Pa)
    assert {r["area"] for r in a.as_dict()["seide_readings"]} == {
        "as_written",
        "annulus",
        "annulus_nu0",
    }
    with pytest.raises(ConfigError, match="--seide-form"):
        cone_params(ROOT / "configs" / "cone_alpha20.toml", seide_form="disc")


# ------------------------------------------------------------------------- fit-wait
def test_u0_star_lookup_order():
    from valvectl.app.runner import lookup_u0_star
    from valvectl.sim.threshold import u0_star

    attrs = {"abar": 0.67, "zeta": 0.28, "lambda": 0.311, "x_div": 1.0}
    assert lookup_u0_star(0.3, {**attrs, "U0_star": 0.2}).source == "--u0-star"
    assert lookup_u0_star(None, {**attrs, "U0_star": 0.2}).value == 0.2
    got = lookup_u0_star(None, attrs)
    assert got.value == u0_star(P, x_div=1.0) and "threshold" in got.source
    with pytest.raises(DataError, match="U0_star"):
        lookup_u0_star(None, {"U0_star": "abc"})
    with pytest.raises(ConfigError, match="--u0-star"):
        lookup_u0_star(None, {"abar": 0.67})


def test_fit_wait_recovers_a_known_frechet_law(tmp_path):
    """Fréchet samples with known a, s per U0 (censored at t_max): the fit finds them,
    and /fit roundtrips through its reader."""
    from valvectl.app.fits import fit_wait
    from valvectl.io.fit_h5 import read_fit_wait
    from valvectl.io.sim_h5 import SimData, write_sim
    from valvectl.provenance import Provenance

    rng = np.random.default_rng(1)
    u0 = np.array([0.30, 0.32, 0.35])
    a_true, s_true, t_max = np.array([6.0, 8.0, 11.0]), np.array([20.0, 15.0, 10.0]), 40.0
    tw = s_true[:, None] * (-np.log(rng.random((3, 4000)))) ** (-1 / a_true[:, None])
    tw[tw > t_max] = np.inf
    sim = tmp_path / "w.h5"
    write_sim(sim, SimData(u0, tw, None, {"t_max": t_max}), Provenance.build({}))
    c = Collecting()
    r = fit_wait(sim, u0_star=0.29, ci="wald", out=tmp_path / "f.h5", reporter=c.reporter)
    assert any("t_laminar" in w for w in c.warnings)  # no t_laminar, no simulator params
    a = r.fit.column("a")
    np.testing.assert_allclose(a, a_true, rtol=0.06)
    np.testing.assert_allclose(r.fit.column("s"), s_true, rtol=0.02)
    js = r.as_json()
    assert js["U0_star"] == 0.29 and js["U0_star_source"] == "--u0-star"
    arrays, attrs = read_fit_wait(tmp_path / "f.h5")
    np.testing.assert_array_equal(arrays["a"], a)
    assert attrs["U0_star"] == 0.29 and attrs["ci_method"] == "wald"
    with pytest.raises(ConfigError, match="--distance-range"):
        fit_wait(sim, u0_star=0.29, distance_range=(1.0, 0.0))


# ------------------------------------------------------------------- figure steps
def test_waits_steps_write_one_file_each_with_the_scene_attributes(tmp_path):
    from valvectl.figures.steps import run_step
    from valvectl.provenance import sha256_file

    scene = tmp_path / "w.toml"
    scene.write_text('kind = "waits"\ndistances = [0.05, 0.2]\nn_runs = 200\nperiods = 8.0\n')
    sim = run_step(scene, "sim", build=tmp_path / "build")
    fit = run_step(scene, "fit", build=tmp_path / "build")
    assert sorted(p.name for p in sim.parent.iterdir()) == ["fit.h5", "sim.h5"]
    for out, step in ((sim, "sim"), (fit, "fit")):
        with h5py.File(out) as f:
            assert f.attrs["step"] == step and f.attrs["scene_sha256"] == sha256_file(scene)
            assert json.loads(f.attrs["scene"])["kind"] == "waits"
    with h5py.File(sim) as f, h5py.File(fit) as g:
        us = f["sim"].attrs["U0_star"]
        np.testing.assert_array_equal(f["sim/U0"][()], us * (1 + np.array([0.05, 0.2])))
        assert g["fit"].attrs["U0_star"] == us
        assert json.loads(g.attrs["config"])["distance_range"] == [0.0, 0.11]


# ------------------------------------------------------------------------------ CLI
def test_every_option_of_the_model_commands_has_help():
    import typer

    from valvectl.cli.app import app

    cmd = typer.main.get_command(app)
    for name in ("simulate", "threshold", "calibrate", "spike-scan", "params", "fit-wait"):
        missing = [p.name for p in cmd.commands[name].params if not getattr(p, "help", None)]
        assert not missing, (name, missing)


@pytest.mark.parametrize(
    "args, option",
    [
        (["simulate", "--u0", "0.3", "--noise", "pink", "--out", "o.h5"], "--noise"),
        (["simulate", "--u0", "0.3", "--method", "rk5", "--out", "o.h5"], "--method"),
        (["simulate", "--u0", "0.3", "--n-runs", "0", "--out", "o.h5"], "--n-runs"),
        (["spike-scan", "--chunk-u0", "0"], "--chunk-u0"),
        (["params", "configs/cone_alpha20.toml", "--seide-area", "disc"], "--seide-area"),
    ],
)
def test_choices_and_ranges_are_checked_by_the_parser(invoke_cli, args, option):
    code, out, err = invoke_cli(*args)
    assert code == 2 and option in err and out == "", err


def test_t_laminar_is_recomputed_from_the_files_parameters_or_explained():
    from valvectl.app.fits import laminar_from_simulator
    from valvectl.sim import laminar_wait

    u0 = np.array([0.3, 0.32])
    attrs = {
        "abar": 0.67,
        "zeta": 0.28,
        "lambda": 0.311,
        "t_max": 60.0,
        "dt": 0.05,
        "x_div": 1.0,
        "method": "rk4",
    }
    tl, src = laminar_from_simulator(u0, attrs)
    np.testing.assert_array_equal(tl, laminar_wait(u0, P, t_max=60.0))
    assert "laminar_wait" in src
    for bad in ({**attrs, "dt": "abc"}, {**attrs, "method": "rk5"}, {"t_max": 60.0}):
        tl, src = laminar_from_simulator(u0, bad)
        assert tl is None and src.startswith("missing")
