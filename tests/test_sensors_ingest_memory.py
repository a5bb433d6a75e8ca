"""What issue 17's bounded-memory ingest adds to the streaming parser: the kept rows
written in place into arrays sized from the first block (and grown when that estimate
is short) give the same result as the whole-file parser; the clock stage's in-place
compaction keeps the right rows; NumPy's huge-page setting is restored after ingest."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _parse_reference import parse_log as reference_parse

from valvectl.sensors import parse as P

ROOT = Path(__file__).resolve().parents[1]
COLS = ["t_us", "p_raw", "q_raw"]
HEADER = b"t_us,p_raw,q_raw"


def _same(a, b):
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.line_number, b.line_number)
    np.testing.assert_array_equal(a.spans, b.spans)
    assert a.rejected.line_number == b.rejected.line_number
    assert a.rejected.reason == b.rejected.reason
    assert a.n_lines == b.n_lines


@pytest.mark.parametrize("block", [256, 4096, None])
def test_result_arrays_grow_when_the_first_block_underestimates_the_rows(block):
    # a first block of junk (few kept rows per byte), then dense data lines: the first
    # estimate of the row count is far too small and the arrays must grow, keeping all
    junk = [b"boot message number %d, please wait" % i for i in range(60)]
    body = [b"%d,%d,%d" % (i, i % 4096, (3 * i) % 4096) for i in range(20_000)]
    buf = b"\n".join([*junk, HEADER, *body]) + b"\n"
    got = P.parse_log(buf, sep=",", expected=COLS, block_bytes=block)
    _same(got, reference_parse(buf, sep=",", expected=COLS))
    assert got.values.shape == (20_000, 3)
    assert got.values[-1].tolist() == [19_999.0, 19_999 % 4096, (3 * 19_999) % 4096]


def test_clock_compaction_keeps_the_rows_after_duplicates_and_glitches(tmp_path):
    from valvectl.app.sensors import ingest

    rows = [f"{1000 * i},{100 + i % 50},{200 + i % 30},0" for i in range(400)]
    rows[50] = rows[49]  # duplicate line (rejected)
    rows[120] = "999999999,5,5,0"  # a glitch: out of sequence (rejected)
    rows[300] = f"{1000 * 299},7,7,0"  # duplicate timestamp, other values (rejected)
    log = tmp_path / "a.log"
    log.write_text("t_us,p_raw,q_raw,trig\n" + "\n".join(rows) + "\n")
    res = ingest([log], rig=ROOT / "configs" / "rig.toml").result
    reasons = dict(zip(res.rejected["line_number"], res.rejected["reason"], strict=True))
    # file line = row index + 2 (header on line 1)
    assert reasons == {
        1: "header",
        52: "duplicate line",
        122: "timestamp out of sequence",
        302: "duplicate timestamp",
    }
    kept = np.array([i for i in range(400) if i not in (50, 120, 300)])
    np.testing.assert_array_equal(res.source_line, kept + 2)
    np.testing.assert_allclose(res.t, kept * 1e-3, rtol=0, atol=1e-12)  # own clock, s
    # the kept rows' values, in order: p from the counts 100 + i % 50 (calibrated)
    from valvectl.sensors.calibrate import counts_to_value
    from valvectl.sensors.rig import load_rig

    ch = load_rig(ROOT / "configs" / "rig.toml").channels.pressure
    want = counts_to_value(100 + kept % 50, ch, "pressure")
    np.testing.assert_allclose(res.p - res.p[0], want - want[0], rtol=0, atol=1e-9)


def test_ingest_restores_numpys_huge_page_setting(tmp_path):
    pytest.importorskip("numpy._core.multiarray")
    from numpy._core.multiarray import _set_madvise_hugepage

    from valvectl.app.sensors import ingest
    from valvectl.errors import DataError

    log = ROOT / "sample_data" / "logs" / "rigid.log"
    rig = ROOT / "sample_data" / "logs" / "rig.toml"
    prev = _set_madvise_hugepage(True)
    try:
        ingest([log], rig=rig)
        assert _set_madvise_hugepage(True) is True  # on again after the call
        with pytest.raises(DataError):  # a failure inside ingest
            ingest([tmp_path / "missing.log"], rig=rig)
        assert _set_madvise_hugepage(True) is True
    finally:
        _set_madvise_hugepage(prev)


def test_small_pages_nested_restores_at_the_outermost_exit():
    pytest.importorskip("numpy._core.multiarray")
    from numpy._core.multiarray import _set_madvise_hugepage

    from valvectl.app.sensors import small_pages

    prev = _set_madvise_hugepage(True)
    try:
        with small_pages():
            with small_pages():
                assert _set_madvise_hugepage(False) is False  # off inside
            assert _set_madvise_hugepage(False) is False  # still off: outer one open
        assert _set_madvise_hugepage(True) is True  # restored
    finally:
        _set_madvise_hugepage(prev)
