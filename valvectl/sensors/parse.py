"""Fast, tolerant parser for Arduino serial logs (delimited text).

:func:`parse_log` turns the raw bytes of one log into the numeric rows of every
*well-formed* data line and a record of every other line (line number, text,
reason). A data line is well-formed when

1. it contains only printable ASCII (tab allowed), with an optional ``\\r`` before
   the ``\\n`` (``\\r\\n`` line ends);
2. it has exactly one field per column of the header (delimiter count);
3. every field is a finite decimal number (``+-.eE`` and digits, surrounding spaces
   allowed): no empty field, no ``nan``/``inf``, no stray text.

Everything else is rejected with one of the reasons in :data:`REASONS`. The header
is the first line whose fields are exactly the expected column names (or the
rig's ``columns``, for header-less logs); later copies are ``repeated header``.

Implementation: the file is read in blocks of :data:`BLOCK_BYTES` (cut at line ends),
so memory does not grow with the log's length (:func:`parse_stream` states the
bound). In each block the checks are vectorised over the bytes with NumPy (line
splitting, character classes, delimiter counts from the delimiters' positions); the
accepted lines of the block go in one call to pandas' C parser, and rows it cannot
read as numbers are rejected afterwards. No Python loop runs per kept line
(docs/bench-ingest.md). A line longer than :data:`MAX_LINE_BYTES` is rejected as
``line too long`` without being held in memory.

The last line of a file that has no line end is accepted only when it looks
complete: right field count and each field at least as long as the shortest value
of that column in the preceding lines (a serial capture cut mid-value usually
fails this; documented in docs/sensors.md).
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import BinaryIO

import numpy as np

REASONS = (
    "binary or non-ASCII bytes",
    "blank line",
    "header",
    "repeated header",
    "text before the header",
    "wrong number of fields",
    "empty field",
    "non-numeric field",
    "non-finite value",
    "truncated last line (no line end)",
    "line too long",
)

#: bytes read per block (cut at the last line end in it)
BLOCK_BYTES = 4 << 20
#: a line longer than this is rejected (``line too long``) without being kept in
#: memory; a serial log's lines are < 200 bytes
MAX_LINE_BYTES = 1 << 20
#: the header is looked for among the first this many text lines
MAX_HEADER_CANDIDATES = 10000

MAX_TEXT = 200  # characters of a rejected line kept in /sensors/rejected


@dataclass
class Rejected:
    """Lines not used, in file order: 1-based line numbers, text and reason."""

    line_number: list[int] = field(default_factory=list)
    text: list[str] = field(default_factory=list)
    reason: list[str] = field(default_factory=list)

    def add(self, line_number: int, text: str, reason: str) -> None:
        self.line_number.append(int(line_number))
        self.text.append(text)
        self.reason.append(reason)

    def __len__(self) -> int:
        return len(self.line_number)


@dataclass
class ParsedLog:
    """Result of :func:`parse_log`.

    Attributes
    ----------
    columns : list of str
        Column names (header order).
    values : ndarray, shape (n, n_columns), float64
        Numeric rows of the well-formed data lines, in file order.
    line_number : ndarray, shape (n,), int64
        1-based line number of each row.
    rejected : Rejected
    n_lines : int
        Number of lines in the file (a final line without line end counts).
    spans : ndarray, shape (n, 2)
        Byte offsets ``[start, end)`` of each kept line's text in the file.
    """

    columns: list[str]
    values: np.ndarray
    line_number: np.ndarray
    rejected: Rejected
    n_lines: int
    spans: np.ndarray | None = None  # (n, 2) byte offsets [start, end) of each kept line

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.columns.index(name)]


class LogFormatError(ValueError):
    """The log cannot be used at all (no header, no data...). Message is user-facing."""


def _text(buf: bytes, a: int, b: int) -> str:
    s = buf[a:b].decode("utf-8", errors="backslashreplace")
    if len(s) > MAX_TEXT:
        s = s[:MAX_TEXT] + "..."
    return s


def _split_header(line: bytes, sep: str) -> list[str]:
    names = [c.strip() for c in line.decode("latin-1").split(sep)]
    while names and names[-1] == "":  # trailing delimiter
        names.pop()
    return names


def _header_names(line: bytes, sep: str, expected: list[str]) -> list[str] | None:
    """Column names if ``line`` is a header naming every expected column, else None.

    Junk before the header on the same line (bytes outside printable ASCII, or text
    glued to the first name) is skipped: the header starts at the first expected name.
    """

    def ok(names):
        return names and all(e in names for e in expected) and len(set(names)) == len(names)

    names = _split_header(line, sep)
    if ok(names):
        return names
    text = line.decode("latin-1")
    bad = [k for k, ch in enumerate(text) if not (" " <= ch <= "~" or ch == "\t")]
    cands = []
    if bad:
        cands.append(text[bad[-1] + 1 :])
    for e in expected:
        k = text.find(e)
        if k > 0:
            cands.append(text[k:])
    for c in cands:
        nm = _split_header(c.encode("latin-1"), sep)
        if ok(nm):
            return nm
    return None


def parse_log(
    buf: bytes,
    *,
    sep: str,
    expected: list[str],
    columns: list[str] | None = None,
    block_bytes: int | None = None,
) -> ParsedLog:
    """Parse one log held in memory (:func:`parse_stream` on it)."""
    return parse_stream(
        io.BytesIO(buf), sep=sep, expected=expected, columns=columns, block_bytes=block_bytes
    )


def parse_stream(
    fh: BinaryIO,
    *,
    sep: str,
    expected: list[str],
    columns: list[str] | None = None,
    block_bytes: int | None = None,
) -> ParsedLog:
    """Parse one log from a seekable binary stream, block by block.

    Memory: the result (8 bytes per value, 8 per line number and 16 per kept line's
    byte span: 56 bytes per kept line of 4 columns, ~2.4x a typical 23-byte line) plus
    a working set of about 12 x (:data:`BLOCK_BYTES` + :data:`MAX_LINE_BYTES`) ~ 60 MB,
    whatever the log's length.

    Parameters
    ----------
    fh : binary file object (seekable)
        The log; read twice: once up to its header, then line by line in blocks.
    sep : str
        One-character delimiter.
    expected : list of str
        Column names that must be present (the rig's time, channel, trigger columns).
    columns : list of str, optional
        Column names of a header-less log (the rig's ``log.columns``). When given, a
        header line is not required (one may still appear and is then rejected).
    block_bytes : int, optional
        Bytes per block (default :data:`BLOCK_BYTES`; the result does not depend on it).

    Raises
    ------
    LogFormatError
        No header naming the expected columns (and no ``columns``).
    """
    bb = int(block_bytes or BLOCK_BYTES)
    sepb = ord(sep)
    start = fh.tell()
    header_idx, cols, first_text = _find_header(fh, sep, sepb, expected, bb)
    if cols is None:
        if columns is None:
            found = f"; first text line: {first_text!r}" if first_text is not None else ""
            raise LogFormatError(
                f"no header line naming the columns {', '.join(expected)} "
                f"(delimiter {sep!r}){found}"
            )
        cols = list(columns)
    fh.seek(start)
    st = _State(cols=cols, header_idx=header_idx, sep=sep, sepb=sepb, expected=list(expected))
    for kind, offset, data, final in _blocks(fh, bb):
        if kind == "long":
            st.rejected.add(st.n_lines + 1, _text(data, 0, len(data)), REASONS[10])
            st.n_lines += 1
            continue
        _parse_block(st, data, offset, final)
    ncol = len(cols)
    values = np.concatenate(st.values) if st.values else np.empty((0, ncol))
    good = np.concatenate(st.lines) if st.lines else np.empty(0, np.int64)
    spans = np.concatenate(st.spans) if st.spans else np.empty((0, 2), np.int64)
    return ParsedLog(
        columns=cols,
        values=values,
        line_number=good + 1,
        rejected=st.rejected,
        n_lines=st.n_lines,
        spans=spans,
    )


def _blocks(fh: BinaryIO, block_bytes: int) -> Iterator[tuple[str, int, bytes, bool]]:
    """Blocks of whole lines: ``("lines", offset, data, final)`` (the last line of data
    is unterminated only when ``final``), or ``("long", offset, head, False)`` for one
    line longer than :data:`MAX_LINE_BYTES` (its first bytes), skipped to its end.
    Offsets are from the stream position at the call."""
    base = fh.tell()
    offset = 0  # stream offset of carry[0]
    carry = b""
    while True:
        chunk = fh.read(block_bytes)
        if not chunk:
            if carry:
                yield "lines", offset, carry, True
            return
        data = carry + chunk if carry else chunk
        k = data.rfind(b"\n")
        if k >= 0:
            yield "lines", offset, data[: k + 1], False
            offset += k + 1
            carry = data[k + 1 :]
        else:
            carry = data
        if len(carry) > MAX_LINE_BYTES:
            head = carry[: 4 * MAX_TEXT]
            pos = offset
            while True:  # skip to the end of the long line
                chunk = fh.read(block_bytes)
                if not chunk:
                    yield "long", pos, head, False
                    return
                j = chunk.find(b"\n")
                if j >= 0:
                    offset = fh.tell() - base - len(chunk) + j + 1
                    carry = chunk[j + 1 :]
                    yield "long", pos, head, False
                    break


def _lines(arr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """starts and ends (without the ``\\n``) of the lines of a block."""
    nb = arr.size
    nl_pos = np.flatnonzero(arr == 10)
    starts = np.empty(nl_pos.size + 1, np.int64)
    starts[0] = 0
    starts[1:] = nl_pos + 1
    ends = np.empty(nl_pos.size + 1, np.int64)
    ends[:-1] = nl_pos
    ends[-1] = nb
    if nb > 0 and arr[-1] == 10:  # the empty "line" after the final newline
        starts, ends = starts[:-1], ends[:-1]
    return starts, ends


def _strip_cr(arr: np.ndarray, starts: np.ndarray, ends: np.ndarray):
    """Line ends without one ``\\r`` before the ``\\n``, and the lengths."""
    has_cr = (ends > starts) & (arr[np.maximum(ends - 1, 0)] == 13)
    cends = ends - has_cr
    return cends, cends - starts


def _blank(buf: bytes, starts, cends, lengths, n_sep, n_oth, n_bad) -> np.ndarray:
    """Empty, or only spaces (spaces are class 0, so check the few candidates)."""
    blank = lengths == 0
    cand = np.flatnonzero((n_sep == 0) & (n_oth == 0) & (n_bad == 0) & (lengths > 0))
    for i in cand.tolist():
        if not buf[starts[i] : cends[i]].strip():
            blank[i] = True
    return blank


@dataclass
class _State:
    """What :func:`parse_stream` carries from one block to the next."""

    cols: list[str]
    header_idx: int  # 0-based line index of the header in the file, -1: none
    sep: str
    sepb: int
    expected: list[str]
    n_lines: int = 0  # lines before the current block
    n_good: int = 0  # kept lines before the current block
    rejected: Rejected = field(default_factory=Rejected)
    values: list = field(default_factory=list)
    lines: list = field(default_factory=list)
    spans: list = field(default_factory=list)
    tail: list = field(default_factory=list)  # text of the last 200 kept lines


def _find_header(
    fh: BinaryIO, sep: str, sepb: int, expected: list[str], block_bytes: int
) -> tuple[int, list[str] | None, str | None]:
    """(0-based line index, names) of the header — the first of the first
    :data:`MAX_HEADER_CANDIDATES` text lines whose fields name every expected column —
    and the first text line (for the message when there is none: ``(-1, None, ...)``).
    Reads only up to the header."""
    n_before = 0
    n_cand = 0
    first_text = None
    for kind, _offset, data, _final in _blocks(fh, block_bytes):
        if kind == "long":
            n_before += 1
            continue
        arr = np.frombuffer(data, dtype=np.uint8)
        starts, ends = _lines(arr)
        cends, lengths = _strip_cr(arr, starts, ends)
        # a text line is never blank (blank: spaces only), so no delimiter counts here
        n_oth, n_bad = _text_classes(data, arr, starts, cends, sepb)
        long = lengths > MAX_LINE_BYTES
        if first_text is None:
            tl = np.flatnonzero((n_oth > 0) & ~long)
            if tl.size:
                first_text = _text(data, int(starts[tl[0]]), int(cends[tl[0]]))
        cand = np.flatnonzero(((n_oth > 0) | (n_bad > 0)) & ~long)
        cand = cand[: MAX_HEADER_CANDIDATES - n_cand]
        n_cand += cand.size
        for i in cand.tolist():
            names = _header_names(data[starts[i] : cends[i]], sep, expected)
            if names is not None:
                return n_before + int(i), names, first_text
        n_before += starts.size
        if n_cand >= MAX_HEADER_CANDIDATES:
            break
    return -1, None, first_text


def _parse_block(st: _State, buf: bytes, offset: int, final: bool) -> None:
    """Check and parse the lines of one block; the results are appended to ``st``."""
    sep, sepb = st.sep, st.sepb
    arr = np.frombuffer(buf, dtype=np.uint8)
    starts, ends = _lines(arr)
    n_lines = starts.size
    l0 = st.n_lines
    cends, lengths = _strip_cr(arr, starts, ends)
    n_sep, n_oth, n_bad = _class_counts(buf, arr, starts, cends, sepb)

    rejected_mask = np.zeros(n_lines, dtype=bool)
    reasons: dict[int, str] = {}

    def reject_idx(idx: np.ndarray, reason: str) -> None:
        idx = np.asarray(idx, dtype=np.int64)
        idx = idx[~rejected_mask[idx]]
        for i in idx.tolist():
            reasons[i] = reason
        rejected_mask[idx] = True

    def reject(mask: np.ndarray, reason: str) -> None:
        reject_idx(np.flatnonzero(mask & ~rejected_mask), reason)

    long = lengths > MAX_LINE_BYTES
    reject(long, REASONS[10])
    reject(n_bad > 0, REASONS[0])
    blank = _blank(buf, starts, cends, lengths, n_sep, n_oth, n_bad)
    reject(blank, REASONS[1])

    # ---- the header (found by _find_header), its repetitions, text before it
    text_lines = np.flatnonzero((n_oth > 0) & ~rejected_mask)
    ncol = len(st.cols)
    if st.header_idx >= 0:
        h = st.header_idx - l0
        if 0 <= h < n_lines:
            reasons.pop(h, None)
            reasons[h] = REASONS[2]
            rejected_mask[h] = True
        key = st.cols[0].encode("latin-1")
        all_text = np.flatnonzero(((n_oth > 0) | (n_bad > 0)) & ~blank & ~long)
        rep = [
            i
            for i in all_text.tolist()
            if i != h
            and key in buf[starts[i] : cends[i]]
            and _header_names(buf[starts[i] : cends[i]], sep, st.expected) == st.cols
        ]
        for i in rep:  # a repeated header with junk before it is still a header
            reasons.pop(i, None)
            rejected_mask[i] = False
        reject_idx(np.asarray(rep, dtype=np.int64), REASONS[3])
        reject_idx(text_lines[text_lines < h], REASONS[4])
    reject(n_oth > 0, REASONS[7])
    # a delimiter right before the line end (Serial.print(x); Serial.print(",") style
    # firmware) is not a field
    trailing = (lengths > 0) & (arr[np.maximum(cends - 1, 0)] == sepb)
    reject((n_sep - trailing) != ncol - 1, REASONS[5])

    # ---- the unterminated last line of the file: accepted only when it looks complete
    last = n_lines - 1
    truncated_check = final and n_lines > 0 and not rejected_mask[last]

    good = np.flatnonzero(~rejected_mask)
    if good.size:
        values, empty, bad_rows, nonfinite = _numeric_block(
            buf, arr, starts, cends, rejected_mask, good, ncol, sep, trailing
        )
        reject_idx(good[empty], REASONS[6])
        reject_idx(good[bad_rows & ~empty], REASONS[7])
        reject_idx(good[nonfinite & ~empty & ~bad_rows], REASONS[8])
        keep = ~(empty | bad_rows | nonfinite)
        values = values[keep]
        good = good[keep]
    else:
        values = np.empty((0, ncol))
    if truncated_check and good.size and good[-1] == last:
        prev = st.tail + [buf[starts[i] : cends[i]] for i in good[-201:-1].tolist()]
        if st.n_good + good.size == 1 or not _looks_complete(
            buf[starts[last] : cends[last]], prev[-200:], sep
        ):
            reject_idx(np.array([last]), REASONS[9])
            values, good = values[:-1], good[:-1]

    for i in sorted(reasons):
        st.rejected.add(l0 + i + 1, _text(buf, int(starts[i]), int(cends[i])), reasons[i])
    st.values.append(values)
    st.lines.append(good.astype(np.int64) + l0)
    st.spans.append(np.stack([starts[good], cends[good]], axis=1).astype(np.int64) + offset)
    st.n_lines += int(n_lines)
    st.n_good += int(good.size)
    if good.size:
        st.tail = (st.tail + [buf[starts[i] : cends[i]] for i in good[-200:].tolist()])[-200:]


def _tables(sepb: int) -> tuple[bytes, bytes]:
    """bytes.translate tables: character class (0 numeric-ish/space/line end, 2 other
    printable incl. tab, 3 bad), and delimiter indicator (1 for the delimiter)."""
    cls = bytearray([3] * 256)
    for b in range(32, 127):
        cls[b] = 2
    cls[9] = 2
    for ch in b"0123456789+-.eE ":
        cls[ch] = 0
    cls[10] = 0  # line ends: a line's reduction runs up to the next line's start
    cls[13] = 0  # '\r': checked separately (bad unless it ends the line)
    cls[sepb] = 0
    sep = bytearray(256)
    sep[sepb] = 1
    return bytes(cls), bytes(sep)


def _class_counts(
    buf: bytes, arr: np.ndarray, starts: np.ndarray, cends: np.ndarray, sepb: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per line: number of delimiters, whether it has other text, whether bad bytes.

    Character classes by ``bytes.translate`` (C speed). The delimiter count by an int32
    ``reduceat`` over the line starts (a block is < 2**31 bytes); the highest class
    (3 = a byte that is not printable ASCII, 2 = text such as a header) from the
    positions of the few bytes that are not numeric (``flatnonzero``, then
    ``searchsorted`` into the line starts). No per-byte int64 arrays.
    """
    n = starts.size
    # delimiters per line: a sum from each line's start to the next (the bytes between
    # a line's end and the next start are line ends); int32 is exact below 2**31
    n_sep = np.zeros(n, dtype=np.int64)
    if n:
        n_sep[:] = np.add.reduceat((arr == sepb).view(np.int8), starts, dtype=np.int32)
    n_oth, n_bad = _text_classes(buf, arr, starts, cends, sepb)
    return n_sep, n_oth, n_bad


def _text_classes(
    buf: bytes, arr: np.ndarray, starts: np.ndarray, cends: np.ndarray, sepb: int
) -> tuple[np.ndarray, np.ndarray]:
    """Per line: other text (class 2, and no class 3), bad bytes (class 3 or a ``\r``
    inside the line)."""
    t_cls, _ = _tables(sepb)
    cls = np.frombuffer(buf.translate(t_cls), dtype=np.uint8)
    n = starts.size
    odd = np.flatnonzero(cls >= 2)
    n_bad = np.zeros(n, dtype=np.int64)
    n_oth = np.zeros(n, dtype=np.int64)
    if odd.size:
        line_of = np.searchsorted(starts, odd, side="right") - 1
        is_bad = cls[odd] == 3
        n_bad[line_of[is_bad]] = 1
        n_oth[line_of[~is_bad]] = 1
        n_oth[n_bad > 0] = 0
    cr = np.flatnonzero(arr == 13)
    if cr.size:
        line_of = np.searchsorted(starts, cr, side="right") - 1
        inside = (line_of >= 0) & (cr < cends[np.maximum(line_of, 0)])
        n_bad[line_of[inside]] = 1
        n_oth[line_of[inside]] = 0
    return n_oth, n_bad


def _numeric_block(
    buf: bytes,
    arr: np.ndarray,
    starts: np.ndarray,
    cends: np.ndarray,
    rejected_mask: np.ndarray,
    good: np.ndarray,
    ncol: int,
    sep: str,
    trailing: np.ndarray,
):
    """Parse the candidate lines in one pandas call.

    The rejected lines are blanked out in a copy of the buffer (first byte ``#``,
    the rest spaces) and pandas is told that ``#`` starts a comment, so it returns
    exactly one row per candidate line, in order. An empty field parses as NaN
    (``empty``); text pandas cannot read as a number makes the column ``object``
    and those rows are ``bad``; ``inf`` from overflow is ``nonfinite``.
    """
    import pandas as pd

    b2 = arr.copy()
    rej = np.flatnonzero(rejected_mask)
    if rej.size:
        s, e = starts[rej], cends[rej]
        ln = e - s
        has = ln > 0
        s, e, ln = s[has], e[has], ln[has]
        if s.size:
            tot = int(ln.sum())
            base = np.repeat(s - np.concatenate(([0], np.cumsum(ln)[:-1])), ln)
            pos = base + np.arange(tot)
            b2[pos] = 32
            b2[s] = 35  # '#'
    tr = good[trailing[good]]
    if tr.size:
        b2[cends[tr] - 1] = 32
    with warnings.catch_warnings():
        # low_memory (the default: parsed in chunks, ~40 % faster here) warns when a
        # column is numbers in one chunk and text in another; handled below
        warnings.simplefilter("ignore", pd.errors.DtypeWarning)
        df = pd.read_csv(
            io.BytesIO(b2.tobytes()),
            sep=sep,
            header=None,
            names=list(range(ncol)),
            engine="c",
            quoting=3,
            comment="#",
            skip_blank_lines=True,
            na_filter=True,
            keep_default_na=False,
            na_values=[""],
            skipinitialspace=True,
            encoding="ascii",
        )
    del b2
    n = good.size
    if len(df) != n:  # pragma: no cover - the checks above guarantee one row per line
        raise RuntimeError(f"internal: parsed {len(df)} rows from {n} candidate lines")
    bad = np.zeros(n, dtype=bool)
    out = np.empty((n, ncol), dtype=np.float64)
    for j in range(ncol):
        col = df[j]
        if col.dtype.kind in "if":
            v = col.to_numpy(dtype=np.float64)
        else:
            txt = col.astype(str).str.strip()
            v = pd.to_numeric(txt, errors="coerce").to_numpy(dtype=np.float64)
            bad |= np.isnan(v) & (txt != "").to_numpy() & col.notna().to_numpy()
        out[:, j] = v
    empty = np.isnan(out).any(axis=1) & ~bad
    nonfinite = ~empty & ~bad & ~np.all(np.isfinite(out), axis=1)
    return out, empty, bad, nonfinite


def _looks_complete(last: bytes, prev: list[bytes], sep: str) -> bool:
    """Field widths of the last good line >= the shortest in the previous 200 lines."""

    def widths(line):
        return [len(f.strip()) for f in line.split(sep.encode())]

    w_last, w_all = widths(last), [widths(x) for x in prev]
    k = min(len(w_last), *map(len, w_all))  # a trailing separator adds an empty field
    w_prev = np.array([w[:k] for w in w_all])
    return bool(np.all(np.asarray(w_last[:k]) >= w_prev.min(axis=0)))
