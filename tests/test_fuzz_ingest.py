"""Fuzzing ``valvectl ingest`` through the CLI (hypothesis, derandomized, bounded).

The sensors suite fuzzes the parser (``parse_log``) and ``ingest_logs`` in-process; these
tests add the command line on top: random bytes, line-level mutations of a good log and
random rig files must give success or exit 1/2 with a short ``valvectl: error:``
message — never a traceback or an "internal error" — never lose a well-formed line, never
write an output on failure and never modify the inputs.
"""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "configs" / "rig.toml"

HEADER = b"t_us,p_raw,q_raw,trig"
GOOD_LINES = [
    f"{1000 * i},{800 + (7 * i) % 50},{2048 + i % 9},{int(i > 5)}".encode() for i in range(60)
]

FUZZ = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

junk_line = st.binary(max_size=40).map(lambda b: b.replace(b"\n", b"").replace(b"\r", b""))
text_line = st.text(alphabet="abcxyz ,;\t#-_.", max_size=30).map(str.encode)


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _check_outcome(code: int, out: str, err: str, out_path: Path, allowed=(0, 1, 2)):
    assert code in allowed, err
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 0:
        assert out_path.is_file()
    else:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert 1 <= len(lines) <= 3 and lines[0].startswith("valvectl: error:"), err
        assert not out_path.exists()
        assert not list(out_path.parent.glob(f".{out_path.name}*"))  # no temporary
        assert out == ""


@FUZZ
@given(data=st.binary(max_size=800), with_header=st.booleans())
def test_random_bytes_as_log(invoke_cli, data, with_header):
    with tempfile.TemporaryDirectory(prefix="fuzz-") as d:
        log, out = Path(d) / "a.log", Path(d) / "o.h5"
        log.write_bytes((HEADER + b"\n" if with_header else b"") + data)
        before = _sha(log)
        code, so, se = invoke_cli("ingest", log, "--rig", RIG, "--out", out)
        _check_outcome(code, so, se, out, allowed=(0, 1))
        assert _sha(log) == before


# line-level damage of the kinds real serial logs contain (contract: ingest)
_mutation = st.one_of(
    st.tuples(st.just("junk"), junk_line),
    st.tuples(st.just("text"), text_line),
    st.tuples(st.just("header"), st.just(HEADER)),
    st.tuples(st.just("blank"), st.just(b"")),
    st.tuples(st.just("missing"), st.integers(0, len(GOOD_LINES) - 1)),
    st.tuples(st.just("extra"), st.integers(0, len(GOOD_LINES) - 1)),
)


@FUZZ
@given(
    muts=st.lists(st.tuples(st.integers(1, len(GOOD_LINES)), _mutation), max_size=8),
    prefix=junk_line,
    crlf=st.lists(st.integers(0, len(GOOD_LINES)), max_size=10),
    cut_tail=st.integers(0, 6),
)
def test_mutated_good_log_keeps_every_untouched_line(invoke_cli, muts, prefix, crlf, cut_tail):
    # (bytes, original index or None); index 0 is the header
    lines: list[tuple[bytes, int | None]] = [(HEADER, None)]
    lines += [(ln, i) for i, ln in enumerate(GOOD_LINES)]
    for pos, (kind, arg) in sorted(muts, key=lambda m: -m[0]):
        if kind in ("missing", "extra"):
            fields = GOOD_LINES[arg].split(b",")
            new = b",".join(fields[:-1] if kind == "missing" else [*fields, b"17"])
        else:
            new = arg
        lines.insert(pos, (new, None))
    lines[0] = (prefix + b"\n" + HEADER if prefix else HEADER, None)  # junk before header
    damaged_last = None
    if cut_tail:  # the recording stopped mid-line: the last line is cut (no line end)
        last, idx = lines[-1]
        lines[-1] = (last[: max(0, len(last) - cut_tail)], None)
        damaged_last = idx
    eols = [b"\r\n" if i in crlf else b"\n" for i in range(len(lines))]
    buf = b"".join(
        ln + (eol if k < len(lines) - 1 or not cut_tail else b"")
        for k, ((ln, _), eol) in enumerate(zip(lines, eols, strict=True))
    )
    # physical line number of each untouched good line
    n_prefix = 1 if prefix else 0
    want = {
        n_prefix + k + 1
        for k, (_, idx) in enumerate(lines)
        if idx is not None and idx != damaged_last
    }
    with tempfile.TemporaryDirectory(prefix="fuzz-") as d:
        log, out = Path(d) / "a.log", Path(d) / "o.h5"
        log.write_bytes(buf)
        code, so, se = invoke_cli("ingest", log, "--rig", RIG, "--out", out)
        _check_outcome(code, so, se, out, allowed=(0,))
        with h5py.File(out) as f:
            kept = set(f["sensors/source_line"][:].tolist())
            n_rej = int(f.attrs["n_rejected"])
        lost = sorted(want - kept)
        assert not lost, f"well-formed lines lost: {lost}"
        assert len(kept) + n_rej >= len(want)


# ------------------------------------------------------------------ random rig files
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # JSON string escapes are valid TOML basic-string escapes
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def _toml(doc: dict) -> str:
    out = []
    for section, body in doc.items():
        if not isinstance(body, dict):
            out.insert(0, f"{json.dumps(section)} = {_toml_value(body)}")
            continue
        out.append(f"[{section}]")
        out += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in body.items()]
    return "\n".join(out) + "\n"


def _base_rig() -> dict:
    import tomllib

    raw = tomllib.loads(RIG.read_text())
    doc = {
        "log": raw["log"],
        "channels.pressure": raw["channels"]["pressure"],
        "channels.flow": raw["channels"]["flow"],
    }
    if "trigger" in raw:
        doc["trigger"] = raw["trigger"]
    return doc


_value = st.one_of(
    st.integers(-(2**40), 2**40),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(st.characters(blacklist_categories=("Cs",)), max_size=8),
    st.booleans(),
    st.lists(st.integers(-3, 3), max_size=3),
    st.just({}),
    st.sampled_from(
        ["us", "ms", "s", "baseline", ",", ";", "tab", "t_us", "p_raw", "q_raw", "trig", "kPa"]
    ),
)
_rig_mutation = st.one_of(
    st.tuples(st.just("set"), st.integers(0, 30), _value),
    st.tuples(st.just("delete"), st.integers(0, 30), st.none()),
    st.tuples(
        st.just("add"),
        st.integers(0, 30),
        st.text(st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=6),
    ),
    st.tuples(st.just("drop_section"), st.integers(0, 3), st.none()),
)


@FUZZ
@given(muts=st.lists(_rig_mutation, min_size=1, max_size=4))
def test_random_rig_files(invoke_cli, muts):
    doc = _base_rig()
    for op, i, arg in muts:
        sections = list(doc)
        if op == "drop_section":
            doc.pop(sections[i % len(sections)])
            if not doc:
                break
            continue
        sec = doc[sections[i % len(sections)]]
        keys = list(sec)
        if op == "add":
            sec[arg] = 1
        elif keys and op == "set":
            sec[keys[i % len(keys)]] = arg
        elif keys and op == "delete":
            sec.pop(keys[i % len(keys)])
    with tempfile.TemporaryDirectory(prefix="fuzz-") as d:
        rig, log, out = Path(d) / "rig.toml", Path(d) / "a.log", Path(d) / "o.h5"
        rig.write_text(_toml(doc))
        log.write_bytes(b"\n".join([HEADER, *GOOD_LINES]) + b"\n")
        before = (_sha(rig), _sha(log))
        code, so, se = invoke_cli("ingest", log, "--rig", rig, "--out", out)
        _check_outcome(code, so, se, out)
        assert (_sha(rig), _sha(log)) == before


@FUZZ
@given(
    data=st.one_of(
        st.binary(max_size=300),
        st.text(alphabet="[]=\"'.,#\n abclogchanels0123", max_size=200).map(str.encode),
    )
)
def test_random_bytes_as_rig(invoke_cli, data):
    with tempfile.TemporaryDirectory(prefix="fuzz-") as d:
        rig, log, out = Path(d) / "rig.toml", Path(d) / "a.log", Path(d) / "o.h5"
        rig.write_bytes(data)
        log.write_bytes(b"\n".join([HEADER, *GOOD_LINES]) + b"\n")
        code, so, se = invoke_cli("ingest", log, "--rig", rig, "--out", out)
        _check_outcome(code, so, se, out, allowed=(2,))
        assert str(rig) in se


_NUMERIC = [("log", "time_wrap")] + [
    (f"channels.{c}", k)
    for c in ("pressure", "flow")
    for k in ("adc_bits", "vref", "gain", "sensitivity", "offset_v", "zero", "baseline_s")
]


@pytest.mark.parametrize("section,key", _NUMERIC)
def test_degenerate_rig_numbers(invoke_cli, tmp_path, section, key):
    """Every number of the rig at 0, negative, NaN, inf and huge: a clean outcome."""
    log = tmp_path / "a.log"
    log.write_bytes(b"\n".join([HEADER, *GOOD_LINES]) + b"\n")
    for value in (0, -1, float("nan"), float("inf"), 1e308, 2**70):
        doc = _base_rig()
        doc[section][key] = value
        rig, out = tmp_path / "rig.toml", tmp_path / "o.h5"
        rig.write_text(_toml(doc))
        code, so, se = invoke_cli("ingest", log, "--rig", rig, "--out", out)
        _check_outcome(code, so, se, out)
        if code == 0:
            with h5py.File(out) as f:  # a success must not produce garbage silently
                g = f["sensors"]
                assert g["t"].size == 0 or np.all(np.diff(g["t"][:]) > 0)
            out.unlink()
