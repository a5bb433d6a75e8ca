"""`ingest` on damaged synthetic logs with exact truth, and the contract's errors."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "configs" / "rig.toml"

# Tolerances: quantisation is half a count (0.054 Pa, 0.020 mL/s with configs/rig.toml);
# the baseline zero adds the mean of ~50 noisy samples (0.3 Pa RMS -> ~0.05 Pa). The
# check's own bounds (0.5 Pa, 0.15 mL/s) are what we assert.
P_TOL, Q_TOL = 0.5, 0.15


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory):
    from valvectl.cli.app import main

    d = tmp_path_factory.mktemp("logs")
    for rig in ("rig.toml", "rig_tab.toml", "rig_semicolon.toml"):
        sub = d / rig.replace(".toml", "")
        try:
            main(
                [
                    "-q",
                    "synth",
                    "logs",
                    "--out",
                    str(sub),
                    "--seed",
                    "3",
                    "--rig",
                    str(ROOT / "configs" / rig),
                    "--duration-scale",
                    "0.5",
                ]
                + ([] if rig == "rig.toml" else ["--kind", "rigid"])
            )
        except SystemExit as exc:
            assert exc.code in (0, None)
    return d


def _ingest(invoke_cli, logs, rig, out):
    code, stdout, err = invoke_cli("ingest", *logs, "--rig", rig, "--out", out)
    assert code == 0, err
    assert "Traceback" not in err
    return err


def _compare(h5, truth_csv, *, seg_relative=False):
    tr = pd.read_csv(truth_csv)
    with h5py.File(h5) as f:
        g = f["sensors"]
        for k, u in (("t", "s"), ("p", "Pa"), ("Q", "mL/s")):
            assert g[k].attrs["units"] == u
        m = pd.DataFrame(
            {
                "line_number": g["source_line"][:],
                "t": g["t"][:],
                "p": g["p"][:],
                "Q": g["Q"][:],
                "clip": g["clipped"][:],
                "seg": g["segment"][:],
            }
        )
        t = g["t"][:]
        n_rej = int(f.attrs["n_rejected"])
        rej = g["log/rejected"][:]
    assert np.all(np.diff(t) > 0)
    j = tr.merge(m, on="line_number", how="left", indicator=True)
    lost = j[j["_merge"] != "both"]
    assert lost.empty, f"well-formed lines lost: {lost.line_number.tolist()[:10]}"
    assert len(m) == len(tr), "kept a line the truth calls damaged"
    ok = ~j["clipped"].astype(bool)
    assert np.abs(j.p - j.p_Pa)[ok].max() < P_TOL
    assert np.abs(j.Q - j.Q_mL_s)[ok].max() < Q_TOL
    # clipping flagged exactly where the truth went beyond the ADC range
    np.testing.assert_array_equal(j["clip"].to_numpy(bool), j["clipped"].to_numpy(bool))
    # time: since the trigger, within each clock segment relative to its start
    for s, grp in j.groupby("segment"):
        dt = grp.t - grp.t_since_trigger_s
        if s == 0:
            assert np.abs(dt).max() < 1e-5  # us clock: rounding only
        else:
            assert np.ptp(dt) < 1e-5  # one unknown offset per segment (the reset gap)
    return tr, n_rej, rej


@pytest.mark.parametrize("kind", ["rigid", "soft_ramp", "noisy_ramp", "spikes"])
def test_ingest_recovers_truth(invoke_cli, synth_dir, tmp_path, kind):
    d = synth_dir / "rig"
    out = tmp_path / "s.h5"
    err = _ingest(invoke_cli, [d / f"{kind}.log"], d / "rig.toml", out)
    assert "ingest:" in err and "rejected" in err  # the one-line summary
    tr, n_rej, rej = _compare(out, d / f"{kind}.truth.csv.gz")
    meta = json.loads((d / f"{kind}.truth.json").read_text())
    assert n_rej == meta["n_lines"] - len(tr)  # every other line is in /sensors/rejected
    assert len(rej) == n_rej
    with h5py.File(out) as f:
        assert f["sensors"].attrs["n_wraps"] == 1  # the generator wraps micros() once
        assert np.isclose(f["sensors"].attrs["trigger_times"][0], 0.0)
        segs = f["sensors/log/segments"][:]
        assert len(segs) == 1 + len(meta["resets_t_s"])
        if kind == "spikes":
            assert [s.decode() if isinstance(s, bytes) else s for s in segs["kind"][1:]] == [
                "board reset",
                "board reset",
            ]


@pytest.mark.parametrize("rig", ["rig_tab", "rig_semicolon"])
def test_ingest_other_delimiters(invoke_cli, synth_dir, tmp_path, rig):
    d = synth_dir / rig
    out = tmp_path / "s.h5"
    _ingest(invoke_cli, [d / "rigid.log"], d / "rig.toml", out)
    _compare(out, d / "rigid.truth.csv.gz")


def test_ingest_split_files_aligned_on_one_clock(invoke_cli, synth_dir, tmp_path):
    d = synth_dir / "rig"
    out = tmp_path / "s.h5"
    _ingest(invoke_cli, [d / "split_pressure.log", d / "split_flow.log"], d / "rig.toml", out)
    tp = pd.read_csv(d / "split_pressure.truth.csv.gz")
    tq = pd.read_csv(d / "split_flow.truth.csv.gz")
    with h5py.File(out) as f:
        g = f["sensors"]
        t, p, Q = g["t"][:], g["p"][:], g["Q"][:]
        assert "interpolated" in g.attrs["sync"]
    # pressure: every sample of the denser file inside the flow file's span
    inside = tp[(tp.t_s >= tq.t_s.min()) & (tp.t_s <= tq.t_s.max()) & ~tp.clipped.astype(bool)]
    ti = np.interp(inside.t_since_trigger_s, t, p)
    assert np.abs(ti - inside.p_Pa).max() < P_TOL
    # flow at its own sample times (interpolation is exact up to the clocks' jitter)
    qi = np.interp(tq.t_since_trigger_s, t, Q)
    assert np.abs(qi - tq.Q_mL_s).max() < Q_TOL + 0.1  # + flow change over 3 us jitter


def test_board_reset_time_restarts_and_is_reported(invoke_cli, tmp_path):
    rows = [f"{1_000_000 + 1000 * i},{2000 + i},2048" for i in range(50)]
    rows += ["t_us,p_raw,q_raw"] + [f"{5000 + 1000 * i},{3000 + i},2048" for i in range(50)]
    log = tmp_path / "r.log"
    log.write_text("t_us,p_raw,q_raw\n" + "\n".join(rows) + "\n")
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG.read_text().split("[trigger]")[0])
    out = tmp_path / "o.h5"
    code, _, err = invoke_cli("ingest", log, "--rig", rig, "--out", out)
    assert code == 0
    assert "board reset" in err
    with h5py.File(out) as f:
        t = f["sensors/t"][:]
        seg = f["sensors/segment"][:]
    assert len(t) == 100 and np.all(np.diff(t) > 0)
    assert (seg == 1).sum() == 50
    np.testing.assert_allclose(np.diff(t[50:]), 1e-3, atol=1e-9)


def test_duplicates_keep_first_and_glitch_rejected():
    from valvectl.sensors.clock import repair_clock

    raw = np.array([0, 10, 20, 20, 30, 40, 999_999_999, 50, 60], dtype=float)
    vals = np.array([[1], [2], [3], [3], [4], [5], [6], [7], [8]], dtype=float)
    cr = repair_clock(raw, tick_s=1e-3, wrap=None, values=vals)
    assert dict(cr.reject_rows) == {3: "duplicate line", 6: "timestamp out of sequence"}
    assert cr.keep.sum() == 7


def test_wrap_unwrapped():
    from valvectl.sensors.clock import repair_clock

    w = 2**32
    raw = (np.arange(100) * 1000 + w - 50_000) % w
    cr = repair_clock(raw.astype(float), tick_s=1e-6, wrap=w)
    assert cr.wraps == [50] and cr.segment.max() == 0
    np.testing.assert_allclose(np.diff(cr.t_raw_s), 1e-3, rtol=1e-9)


# ----------------------------------------------------------------- unusable input
def _rig(tmp_path, text=None):
    p = tmp_path / "rig.toml"
    p.write_text(text if text is not None else RIG.read_text())
    return p


def _log(tmp_path, data: bytes, name="a.log"):
    p = tmp_path / name
    p.write_bytes(data)
    return p


GOOD = b"t_us,p_raw,q_raw,trig\n" + b"".join(
    f"{1000 * i},{800 + i},2048,{int(i > 5)}\n".encode() for i in range(100)
)


@pytest.mark.parametrize(
    "case,code,needle",
    [
        ("binary", 1, "binary"),
        ("empty", 1, "empty"),
        ("wrong_columns", 1, "t_us"),
        ("missing_file", 1, "not found"),
        ("folder", 1, "is a folder, expected a log file"),
        ("rig_unknown_key", 2, "channels.flow.colour"),
        ("rig_unknown_unit", 2, "log.time_unit"),
        ("rig_unknown_channel_unit", 2, "channels.pressure.unit"),
    ],
)
def test_unusable_input_clear_error_no_output(invoke_cli, tmp_path, case, code, needle):
    rig = _rig(tmp_path)
    log = _log(tmp_path, GOOD)
    if case == "binary":
        log = _log(
            tmp_path, bytes(np.random.default_rng(0).integers(0, 256, 5000).astype(np.uint8))
        )
    elif case == "empty":
        log = _log(tmp_path, b"")
    elif case == "wrong_columns":
        log = _log(tmp_path, GOOD.replace(b"t_us,p_raw", b"time,pressure"))
    elif case == "missing_file":
        log = tmp_path / "nope.log"
    elif case == "folder":
        log = tmp_path / "logs.d"
        log.mkdir()
    elif case == "rig_unknown_key":
        rig = _rig(
            tmp_path, RIG.read_text().replace("offset_v = 1.65", "offset_v = 1.65\ncolour = 1")
        )
    elif case == "rig_unknown_unit":
        rig = _rig(tmp_path, RIG.read_text().replace('time_unit = "us"', 'time_unit = "minutes"'))
    elif case == "rig_unknown_channel_unit":
        rig = _rig(
            tmp_path, RIG.read_text().replace("baseline_s = 1.0", 'baseline_s = 1.0\nunit = "bar"')
        )
    out = tmp_path / "out.h5"
    rc, stdout, err = invoke_cli("ingest", log, "--rig", rig, "--out", out)
    assert rc == code, err
    assert "Traceback" not in err
    assert needle in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) <= 3 and lines[0].startswith("valvectl: error:")
    assert (str(log) in err) or (str(rig) in err)
    assert not out.exists()
    assert not list(tmp_path.glob(".out.h5*"))  # no temporary left
    assert stdout == ""


def test_existing_output_untouched_on_error(invoke_cli, tmp_path):
    out = tmp_path / "out.h5"
    out.write_bytes(b"old")
    rc, _, _ = invoke_cli("ingest", _log(tmp_path, b""), "--rig", _rig(tmp_path), "--out", out)
    assert rc == 1 and out.read_bytes() == b"old"


def test_random_bytes_never_traceback(tmp_path):
    """Any bytes: either a result or a DataError, never another exception."""
    from valvectl.errors import DataError
    from valvectl.sensors.pipeline import ingest_logs
    from valvectl.sensors.rig import load_rig

    rig = load_rig(RIG)
    rng = np.random.default_rng(1)
    for _ in range(30):
        lines = GOOD.split(b"\n")
        for _k in range(rng.integers(0, 8)):
            i = int(rng.integers(0, len(lines)))
            lines[i] = bytes(rng.integers(0, 256, int(rng.integers(0, 30))).astype(np.uint8))
        try:
            res = ingest_logs([("x.log", b"\n".join(lines))], rig)
        except DataError:
            continue
        assert np.all(np.diff(res.t) > 0)
        assert res.t.size + res.n_rejected >= 1


CONTRACT_RIG = """[log]
time_column = "t_us"        # column holding the sample clock
time_unit = "us"            # us | ms | s
time_wrap = 4294967296      # counter modulus (omit when the clock does not wrap)
delimiter = ","

[channels.pressure]         # -> /sensors/p, Pa
column = "p_raw"
adc_bits = 12               # counts run 0 .. 2**adc_bits - 1
vref = 3.3                  # volts at full scale
gain = 10.0                 # amplifier gain, V/V
sensitivity = 0.0015        # transducer output before the amplifier, V per Pa
zero = "baseline"           # subtract the mean over the first baseline_s seconds, or a number (Pa)
baseline_s = 1.0

[channels.flow]             # -> /sensors/Q, mL/s (signed)
column = "q_raw"
adc_bits = 12
vref = 3.3
gain = 1.0
sensitivity = 0.02          # V per (mL/s)
offset_v = 1.65             # volts at zero flow (bidirectional meter), subtracted before scaling
zero = 0.0

[trigger]                   # optional: camera trigger TTL recorded by the Arduino
column = "trig"             # rising edge = camera frame 0
"""


def test_contract_rig_example_and_calibration_formula(invoke_cli, tmp_path):
    """The contract's rig text verbatim; values follow its calibration formula exactly."""
    rig = _rig(tmp_path, CONTRACT_RIG)
    n = 3000
    t_us = 4_294_000_000 + 1000 * np.arange(n)  # wraps after ~1 s
    t_us %= 2**32
    pc = np.where(np.arange(n) < 1000, 100, 100 + np.arange(n) % 900)
    qc = 1500 + np.arange(n) % 1000
    trig = (np.arange(n) >= 1500).astype(int)
    body = "\n".join(f"{a},{b},{c},{d}" for a, b, c, d in zip(t_us, pc, qc, trig, strict=True))
    log = _log(tmp_path, ("t_us,p_raw,q_raw,trig\r\n" + body.replace("\n", "\r\n")).encode())
    out = tmp_path / "o.h5"
    rc, _, err = invoke_cli("ingest", log, "--rig", rig, "--out", out)
    assert rc == 0, err
    with h5py.File(out) as f:
        g = f["sensors"]
        t, p, Q = g["t"][:], g["p"][:], g["Q"][:]
        assert list(g.attrs["trigger_times"]) == [0.0]
        assert g.attrs["n_wraps"] == 1
    p_raw = pc / 4095 * 3.3 / 10.0 / 0.0015
    zero = p_raw[:1000].mean()  # first 1 s: t < t_first + 1 s
    np.testing.assert_allclose(p, p_raw - zero, atol=1e-9)
    np.testing.assert_allclose(Q, (qc / 4095 * 3.3 - 1.65) / 1.0 / 0.02, atol=1e-9)
    np.testing.assert_allclose(t, (np.arange(n) - 1500) * 1e-3, atol=1e-9)


def test_fuzz_ingest_keeps_every_truth_line(tmp_path_factory):
    """Random junk inserted into a damaged synthetic log: no exception but DataError,
    and every well-formed line of the truth is still kept (hypothesis, small)."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from valvectl.sensors.pipeline import ingest_logs
    from valvectl.sensors.rig import load_rig
    from valvectl.synth.logs import make_kind

    rig = load_rig(RIG)
    ((_, data, tab, _),) = make_kind("rigid", rig, 5, rate_hz=20.0, duration_scale=0.5)
    lines = data.split(b"\r\n")
    truth_lines = set(tab["line_number"])
    junk = st.binary(max_size=30).map(lambda b: b.replace(b"\n", b"").replace(b"\r", b""))

    @settings(
        max_examples=25,
        deadline=None,
        derandomize=True,
        suppress_health_check=[HealthCheck.too_slow],
    )
    @given(ins=st.lists(st.tuples(st.integers(3, len(lines)), junk), max_size=6))
    def check(ins):
        out = [(ln, i + 1) for i, ln in enumerate(lines)]
        for pos, j in sorted(ins, reverse=True):
            out.insert(pos, (j, None))
        buf = b"\r\n".join(x for x, _ in out)
        res = ingest_logs([("f.log", buf)], rig)
        new_of_old = {old: k + 1 for k, (_, old) in enumerate(out) if old is not None}
        kept = set(res.source_line.tolist())
        missing = [o for o in truth_lines if new_of_old[o] not in kept]
        assert not missing
        assert np.all(np.diff(res.t) > 0)

    check()
