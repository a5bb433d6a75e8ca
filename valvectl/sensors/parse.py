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

Implementation: the file is read in blocks of :data:`BLOCK_BYTES` (cut at line ends;
``readinto`` into one reused buffer), so the working memory does not grow with the
log's length; the kept rows are written in place into arrays sized from the first
block (:func:`parse_stream` states the bound). In each block the checks are vectorised
over the bytes with NumPy (line splitting, byte classes, delimiter counts); the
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

import functools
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
BLOCK_BYTES = 2 << 20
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
        Numeric rows of the well-formed data lines, in file order (column-major: each
        column is contiguous; a view of the first ``n`` rows of :func:`parse_stream`'s
        arrays, as are ``line_number`` and ``spans``).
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

    Memory: the result, held (8 bytes per value, 8 per line number and 16 per kept
    line's byte span: 56 bytes per kept line of 4 columns), written in place into
    arrays that grow geometrically from an estimate made on the first block (no
    per-block pieces, no concatenation at the end; the estimate's spare capacity is
    address space, not resident memory), plus a working set of about
    14 x :data:`BLOCK_BYTES` + 4 x :data:`MAX_LINE_BYTES` (~32 MB), whatever the log's
    length. The file is read with ``readinto`` into one reused buffer.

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
    size = fh.seek(0, io.SEEK_END) - start
    fh.seek(start)
    reader = _BlockReader(fh, bb)
    # per-block scratch, allocated once (a block is at most the reader's buffer)
    flags = np.empty(len(reader.buf), dtype=bool)
    header_idx, cols, first_text = _find_header(reader, sep, sepb, expected, flags)
    if cols is None:
        if columns is None:
            found = f"; first text line: {first_text!r}" if first_text is not None else ""
            raise LogFormatError(
                f"no header line naming the columns {', '.join(expected)} "
                f"(delimiter {sep!r}){found}"
            )
        cols = list(columns)
    fh.seek(start)
    st = _State(
        cols=cols,
        header_idx=header_idx,
        sep=sep,
        sepb=sepb,
        expected=list(expected),
        rows=_Rows(len(cols), size),
        flags=flags,
        work=np.empty(len(reader.buf), dtype=np.uint8),
    )
    for kind, offset, data, final in reader.blocks():
        if kind == "long":
            st.rejected.add(st.n_lines + 1, _text(data, 0, len(data)), REASONS[10])
            st.n_lines += 1
            continue
        _parse_block(st, bytes(data), offset, final)
    values, line_number, spans = st.rows.arrays()
    return ParsedLog(
        columns=cols,
        values=values,
        line_number=line_number,
        rejected=st.rejected,
        n_lines=st.n_lines,
        spans=spans,
    )


class _BlockReader:
    """Blocks of whole lines of a stream, read with ``readinto`` into one reused buffer
    of :data:`MAX_LINE_BYTES` + ``block_bytes`` bytes (the unterminated tail of a block
    is moved to the front and the next read appended to it: no concatenation)."""

    def __init__(self, fh: BinaryIO, block_bytes: int):
        self.fh = fh
        self.bb = int(block_bytes)
        self.max_line = int(MAX_LINE_BYTES)
        self.buf = bytearray(self.max_line + self.bb + 1)

    def blocks(self) -> Iterator[tuple[str, int, memoryview | bytes, bool]]:
        """``("lines", offset, data, final)`` (the last line of data is unterminated
        only when ``final``; ``data`` is a view of the buffer, valid until the next
        block), or ``("long", offset, head, False)`` for one line longer than
        :data:`MAX_LINE_BYTES` (its first bytes), skipped to its end. Offsets are from
        the stream position at the call."""
        fh, bb, buf = self.fh, self.bb, self.buf
        mv = memoryview(buf)
        base = fh.tell()
        offset = 0  # stream offset of buf[0]
        nc = 0  # bytes carried at buf[:nc]: the start of an unterminated line
        while True:
            n = fh.readinto(mv[nc : nc + bb])
            if not n:
                if nc:
                    yield "lines", offset, mv[:nc], True
                return
            end = nc + n
            k = buf.rfind(b"\n", nc, end)  # the carried bytes hold no line end
            if k >= 0:
                yield "lines", offset, mv[: k + 1], False
                nc = end - (k + 1)
                buf[:nc] = bytes(mv[k + 1 : end])  # the carry (< one line)
                offset += k + 1
            else:
                nc = end
            if nc > self.max_line:
                head = bytes(mv[: min(nc, 4 * MAX_TEXT)])
                pos = offset
                while True:  # skip to the end of the long line
                    n = fh.readinto(mv[:bb])
                    if not n:
                        yield "long", pos, head, False
                        return
                    j = buf.find(b"\n", 0, n)
                    if j >= 0:
                        offset = fh.tell() - base - n + j + 1
                        nc = n - (j + 1)
                        buf[:nc] = bytes(mv[j + 1 : n])
                        yield "long", pos, head, False
                        break


class _Rows:
    """The kept rows, written in place: values (columns contiguous), 1-based line
    numbers and byte spans, in arrays allocated once from an estimate (the kept rows
    per byte of the first block with kept rows, times the stream's size, + 5 %) and
    grown geometrically only when the estimate was short."""

    def __init__(self, ncol: int, size: int):
        self.ncol, self.size, self.n = ncol, max(int(size), 1), 0
        self._alloc(0)

    def _alloc(self, cap: int) -> None:
        values = np.empty((cap, self.ncol), dtype=np.float64, order="F")
        line = np.empty(cap, dtype=np.int64)
        spans = np.empty((cap, 2), dtype=np.int64)
        if self.n:
            values[: self.n] = self.values[: self.n]
            line[: self.n] = self.line[: self.n]
            spans[: self.n] = self.spans[: self.n]
        self.values, self.line, self.spans, self.cap = values, line, spans, cap

    def append(self, cols, keep, line, start, end, consumed: int) -> None:
        """Rows ``keep`` (a mask, or None: all) of the column arrays ``cols``."""
        k = line.size
        if not k:
            return
        m = self.n + k
        if m > self.cap:
            est = int(m / max(consumed, 1) * self.size * 1.05) + 64
            self._alloc(max(m, est, self.cap + self.cap // 2))
        for j, c in enumerate(cols):  # cast to float64 in the copy
            self.values[self.n : m, j] = c if keep is None else c[keep]
        self.line[self.n : m] = line
        self.spans[self.n : m, 0] = start
        self.spans[self.n : m, 1] = end
        self.n = m

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = self.n
        return self.values[:n], self.line[:n], self.spans[:n]


@functools.cache
def _codes(sepb: int) -> bytes:
    """``bytes.translate`` table: 0 numeric-ish or space, 1 line end, 2 the delimiter,
    3 ``\\r``, 4 other printable ASCII (and tab), 5 any other byte (bad)."""
    t = bytearray([5] * 256)
    for b in range(32, 127):
        t[b] = 4
    t[9] = 4
    for ch in b"0123456789+-.eE ":
        t[ch] = 0
    t[13] = 3
    t[sepb] = 2
    t[10] = 1
    return bytes(t)


@dataclass
class _Lines:
    """The lines of a block and their byte classes."""

    arr: np.ndarray  # the block's bytes (uint8)
    starts: np.ndarray
    ends: np.ndarray  # without the ``\\n``
    cends: np.ndarray  # without one ``\\r`` before the ``\\n`` either
    lengths: np.ndarray  # cends - starts
    n_sep: np.ndarray  # delimiters per line
    oth: np.ndarray  # other text (class 4) and no bad byte
    bad: np.ndarray  # a byte that is not printable ASCII, or a ``\\r`` inside the line


def _classify(buf: bytes, sepb: int, flags: np.ndarray | None = None) -> _Lines:
    """Split a block into lines and classify them: one ``translate`` to byte classes,
    the line ends from ``flatnonzero``, delimiter counts from one int32 ``reduceat``
    over the line starts (a block is < 2**31 bytes), and the flags from the positions
    of the few bytes that are text or bad (``searchsorted`` into the starts); a ``\\r``
    inside a line is looked for only when the block has more of them than line ends
    with one. ``flags``: a reused boolean buffer of at least ``len(buf)`` for the
    byte masks (no per-block allocation). No per-byte integer arrays."""
    arr = np.frombuffer(buf, dtype=np.uint8)
    nb = arr.size
    codes = np.frombuffer(buf.translate(_codes(sepb)), dtype=np.uint8)
    f = flags[:nb] if flags is not None and flags.size >= nb else np.empty(nb, dtype=bool)
    nl = np.flatnonzero(np.equal(codes, 1, out=f))
    n = nl.size if (nb > 0 and arr[-1] == 10) else nl.size + 1
    starts = np.empty(n, np.int64)
    starts[0] = 0
    starts[1:] = nl[: n - 1] + 1
    ends = np.empty(n, np.int64)
    ends[: nl.size] = nl
    if n > nl.size:
        ends[-1] = nb
    has_cr = (ends > starts) & (arr[np.maximum(ends - 1, 0)] == 13)
    cends = ends - has_cr
    # delimiters per line: a sum from each line's start to the next (the bytes between
    # a line's end and the next start are line ends)
    n_sep = np.zeros(n, dtype=np.int64)
    if nb:
        n_sep[:] = np.add.reduceat(np.equal(codes, 2, out=f).view(np.int8), starts, dtype=np.int32)
    bad = np.zeros(n, dtype=bool)
    text = np.zeros(n, dtype=bool)
    odd = np.flatnonzero(np.greater_equal(codes, 4, out=f))
    if odd.size:
        line_of = np.searchsorted(starts, odd, side="right") - 1
        c = codes[odd]
        bad[line_of[c == 5]] = True
        text[line_of[c == 4]] = True
    if buf.count(b"\r") > int(np.count_nonzero(has_cr)):  # a CR inside some line
        cr = np.flatnonzero(np.equal(codes, 3, out=f))
        line_of = np.searchsorted(starts, cr, side="right") - 1
        inside = cr < cends[line_of]  # not the CR of a CR LF line end
        bad[line_of[inside]] = True
    return _Lines(arr, starts, ends, cends, cends - starts, n_sep, text & ~bad, bad)


def _blank(buf: bytes, ln: _Lines) -> np.ndarray:
    """Empty, or only spaces (spaces are class 0, so check the few candidates)."""
    blank = ln.lengths == 0
    cand = np.flatnonzero((ln.n_sep == 0) & ~ln.oth & ~ln.bad & (ln.lengths > 0))
    for i in cand.tolist():
        if not buf[ln.starts[i] : ln.cends[i]].strip():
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
    rows: _Rows
    flags: np.ndarray  # scratch: a byte mask of one block
    work: np.ndarray  # scratch: the block with its rejected lines blanked (pandas' input)
    n_lines: int = 0  # lines before the current block
    n_good: int = 0  # kept lines before the current block
    consumed: int = 0  # bytes before the current block's end
    rejected: Rejected = field(default_factory=Rejected)
    tail: list = field(default_factory=list)  # text of the last 200 kept lines


def _find_header(
    reader: _BlockReader, sep: str, sepb: int, expected: list[str], flags: np.ndarray
) -> tuple[int, list[str] | None, str | None]:
    """(0-based line index, names) of the header — the first of the first
    :data:`MAX_HEADER_CANDIDATES` text lines whose fields name every expected column —
    and the first text line (for the message when there is none: ``(-1, None, ...)``).
    Reads only up to the header."""
    n_before = 0
    n_cand = 0
    first_text = None
    for kind, _offset, view, _final in reader.blocks():
        if kind == "long":
            n_before += 1
            continue
        data = bytes(view)
        ln = _classify(data, sepb, flags)
        # a text line is never blank (blank: spaces only)
        long = ln.lengths > MAX_LINE_BYTES
        if first_text is None:
            tl = np.flatnonzero(ln.oth & ~long)
            if tl.size:
                first_text = _text(data, int(ln.starts[tl[0]]), int(ln.cends[tl[0]]))
        cand = np.flatnonzero((ln.oth | ln.bad) & ~long)
        cand = cand[: MAX_HEADER_CANDIDATES - n_cand]
        n_cand += cand.size
        for i in cand.tolist():
            names = _header_names(data[ln.starts[i] : ln.cends[i]], sep, expected)
            if names is not None:
                return n_before + int(i), names, first_text
        n_before += ln.starts.size
        if n_cand >= MAX_HEADER_CANDIDATES:
            break
    return -1, None, first_text


def _parse_block(st: _State, buf: bytes, offset: int, final: bool) -> None:
    """Check and parse the lines of one block; the kept rows go into ``st.rows``."""
    sep, sepb = st.sep, st.sepb
    ln = _classify(buf, sepb, st.flags)
    arr, starts, cends, lengths = ln.arr, ln.starts, ln.cends, ln.lengths
    n_sep, oth, bad = ln.n_sep, ln.oth, ln.bad
    n_lines = starts.size
    l0 = st.n_lines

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
    reject(bad, REASONS[0])
    blank = _blank(buf, ln)
    reject(blank, REASONS[1])

    # ---- the header (found by _find_header), its repetitions, text before it
    text_lines = np.flatnonzero(oth & ~rejected_mask)
    ncol = len(st.cols)
    if st.header_idx >= 0:
        h = st.header_idx - l0
        if 0 <= h < n_lines:
            reasons.pop(h, None)
            reasons[h] = REASONS[2]
            rejected_mask[h] = True
        key = st.cols[0].encode("latin-1")
        all_text = np.flatnonzero((oth | bad) & ~blank & ~long)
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
    reject(oth, REASONS[7])
    # a delimiter right before the line end (Serial.print(x); Serial.print(",") style
    # firmware) is not a field
    trailing = (lengths > 0) & (arr[np.maximum(cends - 1, 0)] == sepb)
    reject((n_sep - trailing) != ncol - 1, REASONS[5])

    # ---- the unterminated last line of the file: accepted only when it looks complete
    last = n_lines - 1
    truncated_check = final and n_lines > 0 and not rejected_mask[last]

    cand = np.flatnonzero(~rejected_mask)  # lines for the number parser
    good, cols, keep = cand, [], None  # keep: which of cand are kept (None: all)
    if cand.size:
        cols, empty, bad_rows, nonfinite = _numeric_block(
            buf, arr, starts, cends, rejected_mask, cand, ncol, sep, trailing, st.work
        )
        reject_idx(cand[empty], REASONS[6])
        reject_idx(cand[bad_rows & ~empty], REASONS[7])
        reject_idx(cand[nonfinite & ~empty & ~bad_rows], REASONS[8])
        drop = empty | bad_rows | nonfinite
        if drop.any():
            keep = ~drop
            good = cand[keep]
    if truncated_check and good.size and good[-1] == last:
        prev = st.tail + [buf[starts[i] : cends[i]] for i in good[-201:-1].tolist()]
        if st.n_good + good.size == 1 or not _looks_complete(
            buf[starts[last] : cends[last]], prev[-200:], sep
        ):
            reject_idx(np.array([last]), REASONS[9])
            keep = np.ones(cand.size, dtype=bool) if keep is None else keep
            keep[-1] = False  # cand[-1] == good[-1] == last
            good = good[:-1]

    for i in sorted(reasons):
        st.rejected.add(l0 + i + 1, _text(buf, int(starts[i]), int(cends[i])), reasons[i])
    st.consumed += len(buf)
    st.rows.append(
        cols, keep, good + (l0 + 1), starts[good] + offset, cends[good] + offset, st.consumed
    )
    st.n_lines += int(n_lines)
    st.n_good += int(good.size)
    if good.size:
        st.tail = (st.tail + [buf[starts[i] : cends[i]] for i in good[-200:].tolist()])[-200:]


class _ViewReader:
    """A read-only binary file over a buffer: pandas' C parser reads it in chunks
    (``read(n)``), so the block is not copied whole into a ``BytesIO``."""

    def __init__(self, view: memoryview):
        self.view, self.pos = view, 0

    def read(self, n: int = -1) -> bytes:
        a = self.pos
        b = len(self.view) if n is None or n < 0 else min(len(self.view), a + n)
        self.pos = b
        return self.view[a:b].tobytes()

    def __iter__(self):  # pandas' file-like test; never iterated
        return iter(())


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
    work: np.ndarray | None = None,
):
    """Parse the candidate lines in one pandas call.

    The rejected lines are blanked out in a copy of the buffer (``work``, a reused
    uint8 buffer of at least ``len(buf)``, read by pandas through :class:`_ViewReader`:
    no per-block allocation; first byte ``#``,
    the rest spaces) and pandas is told that ``#`` starts a comment, so it returns
    exactly one row per candidate line, in order. An empty field parses as NaN
    (``empty``); text pandas cannot read as a number makes the column ``object``
    and those rows are ``bad``; ``inf`` from overflow is ``nonfinite``. Returns the
    columns as pandas parsed them (integer columns uncast: the copy into the result
    casts them), and the three masks over the candidates.
    """
    import pandas as pd

    nb = arr.size
    b2 = work[:nb] if work is not None and work.size >= nb else np.empty(nb, dtype=np.uint8)
    b2[:] = arr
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
            _ViewReader(memoryview(b2)),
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
    nan = np.zeros(n, dtype=bool)
    finite = np.ones(n, dtype=bool)
    cols = []
    for j in range(ncol):
        col = df[j]
        kind = col.dtype.kind
        if kind in "iu":  # integers: never empty, always finite; cast when stored
            v = col.to_numpy()
        else:
            if kind == "f":
                v = col.to_numpy(dtype=np.float64)
            else:
                txt = col.astype(str).str.strip()
                v = pd.to_numeric(txt, errors="coerce").to_numpy(dtype=np.float64)
                bad |= np.isnan(v) & (txt != "").to_numpy() & col.notna().to_numpy()
            nan |= np.isnan(v)
            finite &= np.isfinite(v)
        cols.append(v)
    empty = nan & ~bad
    nonfinite = ~empty & ~bad & ~finite
    return cols, empty, bad, nonfinite


def _looks_complete(last: bytes, prev: list[bytes], sep: str) -> bool:
    """Field widths of the last good line >= the shortest in the previous 200 lines."""

    def widths(line):
        return [len(f.strip()) for f in line.split(sep.encode())]

    w_last, w_all = widths(last), [widths(x) for x in prev]
    k = min(len(w_last), *map(len, w_all))  # a trailing separator adds an empty field
    w_prev = np.array([w[:k] for w in w_all])
    return bool(np.all(np.asarray(w_last[:k]) >= w_prev.min(axis=0)))
