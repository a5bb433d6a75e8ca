"""The block-streaming log parser against the previous whole-file parser (its test
oracle, tests/_parse_reference.py): the same lines kept with the same values, the same
lines rejected with the same reasons, for any block size; plus what only streaming
has: lines too long to hold, and memory that does not grow with the log."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from _parse_reference import parse_log as reference_parse
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from valvectl.sensors import parse as P

COLS = ["t_us", "p_raw", "q_raw"]
HEADER = b"t_us,p_raw,q_raw"

_line = st.one_of(
    st.builds(
        lambda a, b, c: f"{a},{b},{c}".encode(),
        st.integers(0, 10**7),
        st.integers(0, 4095),
        st.integers(0, 4095),
    ),
    st.sampled_from(
        [
            HEADER,
            b"",
            b"   ",
            b"1,2",
            b"1,2,3,4",
            b"1,,3",
            b"1,x,3",
            b"1,1e999,3",
            b"\xff\x00junk",
            b"boot ok",
            b"7,8,9,",
            b"1,2\r,3",
            b"\xf0" + HEADER,
            b"t_us;p_raw",
            b"1.5e3,-2.25,+7",
        ]
    ),
    st.binary(max_size=12),
)


def _same(a, b):
    assert a.columns == b.columns
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.line_number, b.line_number)
    np.testing.assert_array_equal(a.spans, b.spans)
    assert a.n_lines == b.n_lines
    assert a.rejected.line_number == b.rejected.line_number
    assert a.rejected.reason == b.rejected.reason
    assert a.rejected.text == b.rejected.text


@settings(
    max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    pre=st.lists(_line, max_size=4),
    body=st.lists(_line, max_size=40),
    eol=st.sampled_from([b"\n", b"\r\n"]),
    terminated=st.booleans(),
    block=st.integers(1, 64),
)
def test_same_result_as_the_whole_file_parser_for_any_block_size(pre, body, eol, terminated, block):
    buf = eol.join([*pre, HEADER, *body]) + (eol if terminated else b"")
    try:
        want = reference_parse(buf, sep=",", expected=COLS)
    except P.LogFormatError as exc:
        with pytest.raises(P.LogFormatError) as got:
            P.parse_log(buf, sep=",", expected=COLS, block_bytes=block)
        assert str(got.value) == str(exc)
        return
    _same(P.parse_log(buf, sep=",", expected=COLS, block_bytes=block), want)


def test_synthetic_rig_log_identical_to_the_whole_file_parser():
    from valvectl.sensors.rig import load_rig
    from valvectl.synth.logs import render_log, scenario

    rig = load_rig(Path(__file__).resolve().parents[1] / "configs" / "rig.toml")
    rng = np.random.default_rng(5)
    data, _ = render_log(scenario("rigid", rng, rate_hz=1000.0, duration_scale=2.0), rig, rng)
    want = reference_parse(data, sep=",", expected=rig.columns_needed())
    for block in (997, 65536, None):
        _same(P.parse_log(data, sep=",", expected=rig.columns_needed(), block_bytes=block), want)


def test_a_line_too_long_is_rejected_with_its_number_and_not_held(monkeypatch):
    monkeypatch.setattr(P, "MAX_LINE_BYTES", 1000)
    rows = [b"1,2,3", b"4,5,6"]
    long = b"9" * 5000  # no delimiter: one line of 5000 bytes
    for tail in (b"\n7,8,9\n", b""):
        buf = b"\n".join([HEADER, rows[0], long]) + tail
        if tail == b"":
            buf = b"\n".join([HEADER, rows[0], rows[1], long])
        for block in (64, 700, 4096, None):
            pl = P.parse_log(buf, sep=",", expected=COLS, block_bytes=block)
            got = dict(zip(pl.rejected.line_number, pl.rejected.reason, strict=True))
            ln = 3 if tail else 4
            assert got[ln] == "line too long", (block, got)
            assert all(len(t) <= 4 * P.MAX_TEXT + 3 for t in pl.rejected.text)
            kept = pl.values.tolist()
            assert [1.0, 2.0, 3.0] in kept
            if tail:
                assert [7.0, 8.0, 9.0] in kept and pl.n_lines == 4
            else:
                assert pl.n_lines == 4


def test_memory_does_not_grow_with_the_log(tmp_path):
    """Peak traced memory of parse_stream on a file beyond its result (held twice at the end:
    the per-block pieces and their concatenation) is a working set of a few blocks,
    whatever the log's length (the whole-file parser held ~14-20x the log: 280-400 MB
    for the 20 MB log here)."""
    line = b"123456789,2047,1023\n"

    def working_set(n_lines):
        p = tmp_path / f"l{n_lines}.log"
        p.write_bytes(HEADER + b"\n" + line * n_lines)
        tracemalloc.start()
        with open(p, "rb") as fh:
            pl = P.parse_stream(fh, sep=",", expected=COLS)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert pl.values.shape == (n_lines, 3)
        result = pl.values.nbytes + pl.line_number.nbytes + pl.spans.nbytes
        return peak - 2 * result

    small = working_set(250_000)  # 5 MB log
    big = working_set(1_000_000)  # 20 MB log
    # the bound parse_stream's docstring states: ~12 x (block + longest line)
    bound = 12 * (P.BLOCK_BYTES + P.MAX_LINE_BYTES)
    assert big < bound and small < bound, (small, big, bound)


@pytest.mark.parametrize("block", [1, 7, 1 << 20])
def test_unterminated_last_line_with_a_trailing_separator(block):
    # was a ValueError (field widths of 4 vs 3 fields) in the truncated-last-line check
    buf = HEADER + b"\n0,0,0\n7,8,9,"
    got = P.parse_log(buf, sep=",", expected=COLS, block_bytes=block)
    np.testing.assert_array_equal(got.values, [[0, 0, 0], [7, 8, 9]])
    short = P.parse_log(HEADER + b"\n10,10,10\n7,8,9,", sep=",", expected=COLS, block_bytes=block)
    assert "truncated last line (no line end)" in short.rejected.reason
