"""p-Q branches and fits against synthetic truth: C, intervals, (p*, Q*), p_break, C S."""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CONE = ROOT / "configs" / "cone_alpha20.toml"
CONE_RIGID = ROOT / "configs" / "cone_rigid.toml"
S0 = math.pi * 6.65**2


@pytest.fixture(scope="module")
def sensors(tmp_path_factory):
    """Synthesise (seed 11) and ingest each scenario once."""
    from valvectl.cli.app import main

    d = tmp_path_factory.mktemp("fits")

    def run(*args):
        try:
            main(["-q", *map(str, args)])
        except SystemExit as exc:
            assert exc.code in (0, None)

    run(
        "synth",
        "logs",
        "--out",
        d,
        "--seed",
        "11",
        "--kind",
        "rigid",
        "--kind",
        "soft_ramp",
        "--kind",
        "noisy_ramp",
    )
    run("synth", "logs", "--out", d / "exact", "--seed", "11", "--kind", "rigid", "--exact-form")
    out = {}
    for k in ("rigid", "soft_ramp", "noisy_ramp"):
        run("ingest", d / f"{k}.log", "--rig", d / "rig.toml", "--out", d / f"{k}.h5")
        out[k] = (d / f"{k}.h5", json.loads((d / f"{k}.truth.json").read_text()))
    run("ingest", d / "exact" / "rigid.log", "--rig", d / "rig.toml", "--out", d / "exact.h5")
    out["exact"] = (d / "exact.h5", None)
    return out


def _fitc(invoke_cli, h5, cone, *extra):
    code, out, err = invoke_cli("fit-c", h5, "--cone", cone, "--json", *extra)
    assert code == 0, err
    return json.loads(out)


def test_rigid_cone_C_within_0p01_and_covered(invoke_cli, sensors):
    h5, truth = sensors["rigid"]
    r = _fitc(invoke_cli, h5, CONE_RIGID)
    assert set(r["branches"]) == {"forward", "impinging"}
    for name, c in (("impinging", 0.61), ("forward", 0.74)):
        b = r["branches"][name]
        assert abs(b["C"] - c) < 0.01
        assert b["C_lo"] <= c <= b["C_hi"]
        assert b["n"] > 500
        # Gorlin EOA of a square-root branch equals C S (see fit/contraction.py);
        # 0.5%: the sensor noise in mean |p| and mean Q^2 only
        assert b["EOA_cm2"] * 100 == pytest.approx(b["CS_mm2"], rel=5e-3)
    assert r["p_star"] is None and r["p_s"] is None  # rigid: no buckling, no Seide scale


def test_interval_coverage_over_seeds():
    """95% intervals cover the truth in most of 20 independent records."""
    from valvectl.fit.contraction import fit_branch
    from valvectl.sensors.branches import segment_branches
    from valvectl.synth.logs import scenario

    hits, n = 0, 0
    for seed in range(20):
        tr = scenario("rigid", np.random.default_rng(seed), rate_hz=50, duration_scale=0.5)
        br = segment_branches(tr.t, tr.p, tr.Q, rigid=True)
        for name, c in (("forward", 0.74), ("impinging", 0.61)):
            m = br.mask(name)
            f = fit_branch(tr.t[m], tr.p[m], tr.Q[m], S_mm2=S0)
            assert abs(f.C - c) < 0.01
            hits += f.C_lo <= c <= f.C_hi
            n += 1
    # binomial(40, 0.95): P(hits < 34) ~ 1%; a broken (too narrow) interval gives ~20%
    assert hits >= 34, f"coverage {hits}/{n}"


def test_exact_form_option(invoke_cli, sensors):
    h5, _ = sensors["exact"]
    r = _fitc(invoke_cli, h5, CONE_RIGID, "--exact-form")
    b = r["branches"]["impinging"]
    assert abs(b["C"] - 0.61) < 0.01 and b["C_lo"] <= 0.61 <= b["C_hi"]
    # the Eq.-1 fit of the same data reads a larger C: 0.61 / sqrt(1 - 0.61^2 a)
    r1 = _fitc(invoke_cli, h5, CONE_RIGID)
    a = (6.65 / 12.7) ** 4
    assert r1["branches"]["impinging"]["C"] == pytest.approx(
        0.61 / math.sqrt(1 - 0.61**2 * a), abs=0.005
    )


def test_soft_ramp_buckling_and_eversion(invoke_cli, sensors, tmp_path):
    h5, truth = sensors["soft_ramp"]
    info = truth["info"]
    out = tmp_path / "fit.h5"
    r = _fitc(invoke_cli, h5, CONE, "--out", out)
    assert {"forward", "impinging", "everted"} <= set(r["branches"])
    assert not any(b.startswith("coaptation") for b in r["branches"])
    # (p*, Q*): medians over 0.2 s before the jump, truth the same over its own window;
    # 3%: the windows differ by the detection lag (a few samples on a ramp)
    assert r["p_star"] == pytest.approx(info["p_star"], rel=0.03)
    assert r["Q_star"] == pytest.approx(info["Q_star"], rel=0.03)
    t_b = info["t_buckle"] - truth["trigger_t_s"]
    assert abs(r["t_star"] - t_b) < 0.3
    assert r["p_spike"] > 1.3 * r["p_star"]  # the spike in p before the drop
    ev = r["branches"]["everted"]
    assert ev["CS_mm2"] == pytest.approx(0.74 * info["S_everted_mm2"], rel=0.01)
    assert abs(r["branches"]["forward"]["C"] - 0.74) < 0.01
    assert r["p_s"] == pytest.approx(759.2, abs=0.5)  # default: as the paper writes it
    assert r["p_s_variants"]["annulus"] == pytest.approx(241.7, abs=0.5)
    with h5py.File(out) as f:
        g = f["pq"]
        assert g["p_bar"].attrs["units"] == "1" and g["Q_bar"].attrs["units"] == "1"
        names = json.loads(g.attrs["branch_names"])
        lab = g["branch"][:]
        for name in ("impinging", "everted", "forward"):
            m = lab == names.index(name)
            pb, qb = g["p_bar"][:][m], g["Q_bar"][:][m]
            big = np.abs(pb) > 0.1
            # Fig. 3c collapse: Q_bar = sign sqrt|p_bar| on every branch (flow noise 2%)
            np.testing.assert_allclose(np.abs(qb[big]), np.sqrt(np.abs(pb[big])), rtol=0.1)


def test_noisy_ramp_coaptation_subbranches_breakdown(invoke_cli, sensors):
    h5, truth = sensors["noisy_ramp"]
    info = truth["info"]
    r = _fitc(invoke_cli, h5, CONE)
    for name, cs in info["CS_coaptation_mm2"].items():
        b = r["branches"][name]
        assert b["C_is_apparent"]
        assert b["CS_mm2"] == pytest.approx(cs, rel=0.02)
        assert b["CS_lo_mm2"] <= cs * 1.005 and b["CS_hi_mm2"] >= cs * 0.995
    assert r["p_break"] == pytest.approx(info["p_break"], rel=0.03)
    assert r["p_star"] == pytest.approx(info["p_star"], rel=0.15)  # inside the noise burst
    # early buckling: an order of magnitude below the steady transition
    assert r["p_star_bar"] < 0.1
    kinds = [(j["from"], j["to"]) for j in r["jumps"]]
    assert kinds == [
        ("impinging", "coaptation"),
        ("coaptation", "coaptation_2"),
        ("coaptation_2", "coaptation_3"),
        ("coaptation_3", "everted"),
    ]


def test_seide_readings_and_omega():
    from valvectl.config import load_cone
    from valvectl.fit.seide import seide_from_cone
    from valvectl.sim.params import omega_from_cone

    c = load_cone(CONE)
    assert seide_from_cone(c, "as_written") == pytest.approx(759.2, abs=0.5)
    assert seide_from_cone(c, "written") == seide_from_cone(c, "as_written")
    assert seide_from_cone(c, "annulus") == pytest.approx(241.7, abs=0.5)
    assert seide_from_cone(c, "annulus_nu0") == pytest.approx(209.3, abs=0.5)
    assert omega_from_cone(c) == pytest.approx(2.66, abs=0.01)  # the SI's value


def test_noise_recovers_ou_rms_and_correlation_time():
    from valvectl.sensors.noise import flow_noise
    from valvectl.synth.logs import _ou

    rng = np.random.default_rng(4)
    t = np.arange(0, 300, 0.002)
    Q = 8.0 * (1 + _ou(rng, t.size, 0.002, 0.08, 0.1)) + 0.01 * t
    s = flow_noise(t, Q)
    # 300 s / 0.08 s = 3750 correlation times: RMS to ~2%, tau_c to ~5%
    assert s["sigma_rel"] == pytest.approx(0.8 / np.mean(Q), rel=0.05)
    assert s["tau_c_s"] == pytest.approx(0.08, rel=0.1)
    assert s["tau_1e_s"] == pytest.approx(0.08, rel=0.1)


def test_noise_cli_dimensionless(invoke_cli, sensors):
    h5, _ = sensors["rigid"]
    code, out, err = invoke_cli("noise", h5, "--window", "-1:0.4", "--cone", CONE, "--json")
    assert code == 0, err
    r = json.loads(out)
    u0 = r["Q_mean"] * 1e-6 / (math.pi * 0.0127**2)
    assert r["U0"] == pytest.approx(u0 / (r["omega"] * 0.027), rel=1e-9)
    assert r["tau_c"] == pytest.approx(r["omega"] * r["tau_c_s"], rel=1e-9)


def test_fit_errors(invoke_cli, sensors, tmp_path):
    h5, _ = sensors["rigid"]
    code, _, err = invoke_cli("fit-c", h5, "--cone", CONE, "--seide-form", "bogus")
    assert code == 2 and "--seide-form" in err and "Traceback" not in err
    bad = tmp_path / "x.h5"
    with h5py.File(bad, "w") as f:
        f["foo"] = 1
    code, _, err = invoke_cli("fit-c", bad, "--cone", CONE)
    assert code == 1 and "/sensors/t" in err
    code, _, err = invoke_cli("noise", h5, "--window", "5")
    assert code == 2 and "--window" in err
    code, _, err = invoke_cli("noise", h5, "--window", "1000:1001")
    assert code == 1 and "samples" in err


def test_measured_spikes_recover_sequences(tmp_path):
    """SI spike figure b / Fig. 5 markers (the figure step's code path): base flows,
    spike amplitudes, spacing and the collapse of each run of a synthetic spike log."""
    from valvectl.app.sensors import measured_spikes
    from valvectl.cli.app import main

    for args in (
        ["synth", "logs", "--out", str(tmp_path), "--seed", "2", "--kind", "spikes"],
        [
            "ingest",
            str(tmp_path / "spikes.log"),
            "--rig",
            str(tmp_path / "rig.toml"),
            "--out",
            str(tmp_path / "s.h5"),
        ],
    ):
        try:
            main(["-q", *args])
        except SystemExit as exc:
            assert exc.code in (0, None)
    truth = json.loads((tmp_path / "spikes.truth.json").read_text())["info"]["runs"]
    m = measured_spikes(tmp_path / "s.h5", cone=CONE)
    assert m.runs["segment"] == [0, 1, 2] and len(truth) == 3  # one run per board reset
    errors = []
    for i, tr in enumerate(truth):
        # the median of the run's flow includes the ramp and spike flanks: +1..2% (8 seeds)
        assert m.runs["Q0_mL_s"][i] == pytest.approx(tr["Q0_mL_s"], rel=0.03)
        sel = [j for j, s in enumerate(m.spikes["segment"]) if s == i]
        amp = np.array([m.spikes["delta"][j] for j in sel])
        ts = np.array([m.spikes["t_s"][j] for j in sel])
        assert amp.size == len(tr["spike_rel_amplitudes"]) == m.runs["n_spikes"][i]
        assert bool(m.runs["collapsed"][i]) == tr["collapsed"]
        if tr["collapsed"]:
            assert m.runs["delta_last"][i] == amp[-1]
        # spacing 6 s in the truth; noise moves the matched filter's peak by < 0.3 s
        np.testing.assert_allclose(np.diff(ts), np.diff(tr["spike_times"]), atol=0.5)
        errors += list(amp - np.array(tr["spike_rel_amplitudes"]))
    # amplitudes on 2% OU flow noise, read against the overestimated Q0: over 8 seeds
    # -0.045..+0.021 (mean -0.019); a wrong width or base flow is off by > 0.1
    assert np.max(np.abs(errors)) < 0.06
    assert -0.04 < np.mean(errors) < 0.0
    u0 = m.runs["Q0_mL_s"][0] * 1e-6 / (math.pi * 0.0127**2) / (m.omega_per_s * 0.027)
    assert m.runs["U0"][0] == pytest.approx(u0, rel=1e-12)


def test_sample_data_checksums_and_buckling_point(invoke_cli, tmp_path):
    """The committed sample logs (25 Hz) match their checksums and their truth."""
    import hashlib

    d = ROOT / "sample_data" / "logs"
    for line in (d / "SHA256SUMS").read_text().splitlines():
        digest, name = line.split()
        assert hashlib.sha256((d / name).read_bytes()).hexdigest() == digest, name
    out = tmp_path / "soft.h5"
    code, _, err = invoke_cli("ingest", d / "soft_ramp.log", "--rig", d / "rig.toml", "--out", out)
    assert code == 0, err
    info = json.loads((d / "soft_ramp.truth.json").read_text())["info"]
    r = _fitc(invoke_cli, out, CONE)
    # 25 Hz: the 0.2 s windows hold 5 samples; 3% covers a one-sample shift on the ramp
    assert r["p_star"] == pytest.approx(info["p_star"], rel=0.03)
    assert r["Q_star"] == pytest.approx(info["Q_star"], rel=0.03)
