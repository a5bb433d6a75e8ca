"""simulate with a pulsatile drive (issue 15): the separate kernel path, the closure
phase, the options (sine, bpm with a cone, a measured waveform file) and their errors."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pytest

from valvectl.sim import pulse
from valvectl.sim.ensemble import laminar_wait, simulate_ensemble
from valvectl.sim.model import Params
from valvectl.sim.noise import Noise

P = Params()
TMAX = 40 * math.pi

CONE = """
[geometry]
r_o_mm = 6.65
r_b_mm = 12.7
alpha_deg = 10.0
length_mm = 27.0
thickness_mm = 0.3
mode_n = 3
[material]
E_Pa = 267000.0
nu = 0.5
"""


def test_zero_amplitude_pulse_is_bit_identical_to_the_steady_path():
    u0 = np.array([0.28, 0.29])
    nz = Noise("ou", 0.1, 1.33)
    a = simulate_ensemble(u0, 300, P, nz, t_max=TMAX, seed=3)
    b = simulate_ensemble(u0, 300, P, nz, t_max=TMAX, seed=3, pulse=pulse.Pulse.sine(0.0, 1.7, 0.4))
    assert np.array_equal(a, b)


def test_noise_free_pulse_matches_the_scan_kernel_and_the_threshold():
    u0 = np.array([0.25, 0.27, 0.28, 0.29])
    pl = pulse.Pulse.sine(0.2, 1.0, 0.3)
    tw = laminar_wait(u0, P, t_max=TMAX, dt=0.02, pulse=pl)
    ref = [
        pulse.pulse_wait(
            u, 0.2, 1.0, 0.3, 2, P.abar, P.zeta, P.lam, 0.02, round(TMAX / 0.02), TMAX, 1.0
        )
        for u in u0
    ]
    assert np.array_equal(tw, ref)
    u0c, _ = pulse.critical_mean_flow([0.2], [1.0], P, phase=0.3)
    assert np.all(np.isfinite(tw) == (u0 > u0c[0]))


def test_closure_phase():
    pl = pulse.Pulse.sine(0.3, 2.0, 1.0)
    tw = np.array([0.0, 1.0, np.inf, 10.0])
    ph = pulse.closure_phase(tw, pl)
    assert np.isnan(ph[2])
    assert ph[[0, 1, 3]] == pytest.approx(np.mod([1.0, 3.0, 21.0], 2 * math.pi))
    assert np.all((ph[[0, 1, 3]] >= 0) & (ph[[0, 1, 3]] < 2 * math.pi))


def test_step_check_refuses_a_step_too_large_for_the_pulse():
    with pytest.raises(ValueError, match=r"Omega = 20.*dt <= 0\.025"):
        simulate_ensemble(
            np.array([0.28]),
            10,
            P,
            Noise("ou", 0.1, 1.33),
            t_max=10.0,
            dt=0.05,
            pulse=pulse.Pulse.sine(0.2, 20.0),
        )
    simulate_ensemble(
        np.array([0.28]),
        10,
        P,
        Noise("ou", 0.1, 1.33),
        t_max=10.0,
        dt=0.025,
        pulse=pulse.Pulse.sine(0.2, 20.0),
    )


def test_waveform_fit_recovers_a_known_wave():
    # a two-harmonic wave, sampled over one period without the repeated end point
    t = np.linspace(0.0, 0.8, 80, endpoint=False)
    th = 2 * math.pi * t / 0.8
    q = 5.0 * (1 + 0.3 * np.sin(th + 0.2) + 0.1 * np.cos(2 * th))
    u0, pl, rms = pulse.from_waveform(t, q, omega_per_s=2.5, q_to_u=0.05, n_harmonics=4)
    assert u0 == pytest.approx(0.25, rel=1e-12)
    assert pl.omega == pytest.approx(2 * math.pi / (0.8 * 2.5), rel=1e-12)
    tau = np.linspace(0, 10, 200)
    assert pl.relative(tau) == pytest.approx(
        0.3 * np.sin(pl.omega * tau + 0.2) + 0.1 * np.cos(2 * pl.omega * tau), abs=1e-12
    )
    assert rms < 1e-12
    # the closed form (last sample repeats the first) gives the same period
    tc = np.append(t, 0.8)
    qc = np.append(q, q[0])
    _, pl2, _ = pulse.from_waveform(tc, qc, omega_per_s=2.5, q_to_u=0.05, n_harmonics=4)
    assert pl2.omega == pytest.approx(pl.omega, rel=1e-12)


def test_cli_pulse_sine_and_bpm(invoke_cli, tmp_path):
    cone = tmp_path / "cone.toml"
    cone.write_text(CONE)
    out = tmp_path / "s.h5"
    code, _, err = invoke_cli(
        "-q",
        "simulate",
        "--u0",
        "0.28",
        "--n-runs",
        "200",
        "--cone",
        cone,
        "--abar",
        "0.67",
        "--pulse-amp",
        "0.2",
        "--pulse-bpm",
        "72",
        "--out",
        out,
    )
    assert code == 0, err
    from valvectl.config import load_cone
    from valvectl.sim.params import from_cone

    w = from_cone(load_cone(cone)).omega_per_s
    with h5py.File(out) as f:
        g = f["sim"]
        assert g.attrs["pulse_omega"] == pytest.approx(2 * math.pi * 72 / 60 / w)
        assert g["closure_phase"].attrs["units"] == "rad"
        ph, tw = g["closure_phase"][...], g["t_wait"][...]
        assert np.array_equal(np.isnan(ph), ~np.isfinite(tw))
        exp = pulse.closure_phase(tw, pulse.Pulse.sine(0.2, g.attrs["pulse_omega"]))
        assert np.allclose(ph, exp, equal_nan=True)


@pytest.mark.parametrize(
    "args,msg",
    [
        (["--pulse-amp", "0.2"], "exactly one of --pulse-omega"),
        (["--pulse-omega", "1"], "need --pulse-amp"),
        (["--pulse-amp", "0.2", "--pulse-bpm", "60"], "--pulse-bpm needs --cone"),
        (["--pulse-amp", "0.2", "--pulse-omega", "1", "--pulse-bpm", "60"], "exactly one"),
        (["--pulse-amp", "0.2", "--pulse-omega", "0"], "--pulse-omega = 0"),
        (["--pulse-amp", "0.2", "--pulse-omega", "30"], "too large for the pulsatile drive"),
        (["--pulse-file", "w.csv"], "--pulse-file needs --cone"),
    ],
)
def test_cli_pulse_option_errors(invoke_cli, tmp_path, args, msg):
    out = tmp_path / "s.h5"
    code, _, err = invoke_cli("simulate", "--u0", "0.28", "--n-runs", "10", *args, "--out", out)
    assert code == 2 and msg in err, err
    assert not out.exists()


def test_cli_pulse_file(invoke_cli, tmp_path):
    cone = tmp_path / "cone.toml"
    cone.write_text(CONE)
    t = np.linspace(0, 1.0, 100, endpoint=False)
    q = 100 * (1 + 0.25 * np.sin(2 * math.pi * t))
    csv = tmp_path / "wave.csv"
    rows = "".join(f"{a:.17g},{b:.17g}\n" for a, b in zip(t, q, strict=True))
    csv.write_text("t_s,Q_mL_s\n" + rows)
    out = tmp_path / "s.h5"
    code, _, err = invoke_cli(
        "-q",
        "simulate",
        "--n-runs",
        "50",
        "--cone",
        csv.parent / "cone.toml",
        "--pulse-file",
        csv,
        "--noise",
        "none",
        "--out",
        out,
    )
    assert code == 0, err
    from valvectl.config import load_cone
    from valvectl.sim.params import from_cone

    cn = load_cone(cone)
    cp = from_cone(cn)
    with h5py.File(out) as f:
        g = f["sim"]
        u0 = g["U0"][0]
        assert u0 == pytest.approx(100e3 / (math.pi * 12.7**2) / cp.velocity_scale_mm_s)
        assert g.attrs["pulse_omega"] == pytest.approx(2 * math.pi / cp.omega_per_s)
        assert np.asarray(g.attrs["pulse_sin"])[0] == pytest.approx(0.25, abs=1e-10)
        assert str(csv) in {i["path"] for i in json.loads(f.attrs["inputs"])}
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,Q_mL_s\n0,1\n0,2\n1,3\n2,1\n")
    code, _, err = invoke_cli(
        "simulate", "--n-runs", "5", "--cone", cone, "--pulse-file", bad, "--out", tmp_path / "b.h5"
    )
    assert code == 1 and "strictly increasing" in err and "bad.csv" in err, err


def test_cli_pulse_from_an_ingest_window(invoke_cli, tmp_path):
    cone = tmp_path / "cone.toml"
    cone.write_text(CONE)
    t = np.arange(0, 10, 0.01)
    q = 80 * (1 + 0.3 * np.sin(2 * math.pi * (t - 2.0) / 0.8))  # period 0.8 s
    src = tmp_path / "ingest.h5"
    with h5py.File(src, "w") as f:
        f["sensors/t"] = t
        f["sensors/Q"] = q
        f["sensors/p"] = np.zeros_like(t)
    out = tmp_path / "s.h5"
    code, _, err = invoke_cli(
        "-q",
        "simulate",
        "--u0",
        "0.25",
        "--n-runs",
        "20",
        "--cone",
        cone,
        "--noise",
        "none",
        "--dt",
        "0.02",
        "--pulse-file",
        src,
        "--pulse-window",
        "2.0:2.8",
        "--out",
        out,
    )
    assert code == 0, err
    from valvectl.config import load_cone
    from valvectl.sim.params import from_cone

    cp = from_cone(load_cone(cone))
    with h5py.File(out) as f:
        g = f["sim"]
        assert g.attrs["pulse_omega"] == pytest.approx(2 * math.pi / (0.8 * cp.omega_per_s))
        assert np.asarray(g.attrs["pulse_sin"])[0] == pytest.approx(0.3, abs=1e-9)
        assert abs(np.asarray(g.attrs["pulse_cos"])[0]) < 1e-9
        assert g["U0"][0] == 0.25  # --u0 given: only the shape and period are used
    for args, msg in (
        (["--pulse-file", src], "needs --pulse-window"),
        (["--pulse-file", src, "--pulse-window", "3:2"], "T0 < T1"),
        (["--pulse-file", src, "--pulse-window", "2"], "expected T0:T1"),
        (["--pulse-file", src, "--pulse-window", "20:21"], "only 0 finite"),
    ):
        code, _, err = invoke_cli(
            "simulate",
            "--u0",
            "0.25",
            "--n-runs",
            "5",
            "--cone",
            cone,
            *args,
            "--out",
            tmp_path / "x.h5",
        )
        assert code in (1, 2) and msg in err, (args, err)
        assert not (tmp_path / "x.h5").exists()
