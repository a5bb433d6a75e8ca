"""Log parser: every well-formed line kept, every other line recorded with a reason."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from valvectl.sensors.parse import LogFormatError, parse_log

COLS = ["t_us", "p_raw", "q_raw"]


def _clean(n=50, sep=","):
    rows = [(1000 * i + 7, 2000 + i, 1000 + 3 * i) for i in range(n)]
    lines = [sep.join(COLS)] + [sep.join(map(str, r)) for r in rows]
    return lines, np.array(rows, dtype=float)


def test_clean_log_all_rows_exact():
    lines, rows = _clean()
    pl = parse_log(("\n".join(lines) + "\n").encode(), sep=",", expected=COLS)
    assert pl.columns == COLS
    np.testing.assert_array_equal(pl.values, rows)  # integers: exact
    np.testing.assert_array_equal(pl.line_number, np.arange(2, len(lines) + 1))
    assert [r for r in pl.rejected.reason] == ["header"]


@pytest.mark.parametrize("eol", ["\n", "\r\n"])
@pytest.mark.parametrize("sep", [",", ";", "\t"])
def test_delimiters_and_line_ends(sep, eol):
    lines, rows = _clean(sep=sep)
    pl = parse_log((eol.join(lines) + eol).encode(), sep=sep, expected=COLS)
    np.testing.assert_array_equal(pl.values, rows)


def test_each_kind_of_damage_has_its_reason():
    lines, rows = _clean(20)
    bad = {
        3: ("\x00\xff\xfe junk", "binary or non-ASCII bytes"),
        5: ("", "blank line"),
        6: ("   ", "blank line"),
        7: (",".join(COLS), "repeated header"),
        8: ("7007,2007", "wrong number of fields"),
        9: ("8007,2008,1024,5", "wrong number of fields"),
        10: ("9007,,1027", "empty field"),
        11: ("10007,ovf,1030", "non-numeric field"),
        12: ("11007,1.2.3,1033", "non-numeric field"),
        13: ("12007,nan,1036", "non-numeric field"),
        14: ("13007,1e999,1039", "non-finite value"),
        15: ("14007,20\r14,1042", "binary or non-ASCII bytes"),
    }
    out = list(lines)
    for ln, (txt, _) in sorted(bad.items()):
        out.insert(ln - 1, txt)
    pl = parse_log(("\r\n".join(out) + "\r\n").encode("latin-1"), sep=",", expected=COLS)
    got = dict(zip(pl.rejected.line_number, pl.rejected.reason, strict=True))
    for ln, (_, reason) in bad.items():
        assert got[ln] == reason, (ln, got.get(ln))
    np.testing.assert_array_equal(pl.values, rows)  # nothing good lost


def test_text_before_header_and_partial_first_line():
    lines, rows = _clean(10)
    data = b"\xf0\x9f garbage\r\n52,1999\r\nhello world\r\n" + "\r\n".join(lines).encode()
    pl = parse_log(data + b"\r\n", sep=",", expected=COLS)
    assert pl.rejected.reason[:3] == [
        "binary or non-ASCII bytes",
        "wrong number of fields",
        "text before the header",
    ]
    np.testing.assert_array_equal(pl.values, rows)


def test_unterminated_last_line_kept_if_complete_rejected_if_cut():
    lines, rows = _clean(30)
    pl = parse_log("\n".join(lines).encode(), sep=",", expected=COLS)  # no final newline
    np.testing.assert_array_equal(pl.values, rows)
    cut = "\n".join(lines[:-1] + [lines[-1][:-2]])  # last value cut to fewer digits
    pl = parse_log(cut.encode(), sep=",", expected=COLS)
    np.testing.assert_array_equal(pl.values, rows[:-1])
    assert pl.rejected.reason[-1] == "truncated last line (no line end)"


def test_missing_header_is_a_format_error_naming_columns():
    with pytest.raises(LogFormatError, match="t_us"):
        parse_log(b"time,pressure,flow\n1,2,3\n", sep=",", expected=COLS)


def test_headerless_log_with_rig_columns():
    lines, rows = _clean(10)
    pl = parse_log(("\n".join(lines[1:]) + "\n").encode(), sep=",", expected=COLS, columns=COLS)
    np.testing.assert_array_equal(pl.values, rows)


# ------------------------------------------------------------------ fuzz (small, fast)
junk_line = st.binary(min_size=0, max_size=40).map(
    lambda b: b.replace(b"\n", b"").replace(b"\r", b"")
)


@settings(
    max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(data=st.data())
def test_fuzz_mutations_never_raise_and_never_lose_a_good_line(data):
    lines, rows = _clean(40)
    enc = [ln.encode() for ln in lines]
    keep = [True] * len(enc)
    # replace some data lines with junk, insert junk lines
    n_rep = data.draw(st.integers(0, 6))
    for _ in range(n_rep):
        i = data.draw(st.integers(1, len(enc) - 1))
        enc[i] = data.draw(junk_line)
        keep[i] = False
    n_ins = data.draw(st.integers(0, 6))
    for _ in range(n_ins):
        i = data.draw(st.integers(0, len(enc)))
        enc.insert(i, data.draw(junk_line))
        keep.insert(i, False)
    eol = data.draw(st.sampled_from([b"\n", b"\r\n"]))
    buf = eol.join(enc) + eol
    try:
        pl = parse_log(buf, sep=",", expected=COLS)
    except LogFormatError:
        # only when the header itself was destroyed
        assert not any(e == lines[0].encode() for e in enc)
        return
    kept = {int(n): tuple(v) for n, v in zip(pl.line_number, pl.values, strict=True)}
    header_line = enc.index(lines[0].encode()) + 1
    for j, (e, k) in enumerate(zip(enc, keep, strict=True)):
        if k and j + 1 > header_line:
            assert j + 1 in kept, f"well-formed line {j + 1} lost: {e!r}"
            assert kept[j + 1] == tuple(float(x) for x in e.decode().split(","))
    # every line is accounted for: kept or rejected, never both
    rej = set(pl.rejected.line_number)
    assert rej.isdisjoint(kept)
    assert len(rej) + len(kept) == pl.n_lines


def test_junk_glued_to_header_trailing_delimiters_and_averaged_counts():
    data = (
        b"\xff\xfe\x00t_us,p_raw,q_raw,\r\n100,2,3,\r\n200,3,4,\r\n"
        b"\xf0t_us,p_raw,q_raw,\r\n300,4.5,5,\r\n400,5,\r\n"
    )
    pl = parse_log(data, sep=",", expected=COLS)
    assert pl.columns == COLS
    np.testing.assert_array_equal(pl.values, [[100, 2, 3], [200, 3, 4], [300, 4.5, 5]])
    assert pl.rejected.reason == ["header", "repeated header", "wrong number of fields"]
