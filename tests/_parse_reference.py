"""Test oracle: the previous, whole-file (in-memory) implementation of
``valvectl.sensors.parse.parse_log`` (valvectl 0.1.0 as of e041cfd), kept verbatim so the
block-streaming parser can be checked line for line against it
(tests/test_sensors_parse_stream.py). Not used by the package.

Fast, tolerant parser for Arduino serial logs (delimited text).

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

Implementation: the checks are vectorised over the bytes with NumPy (line splitting,
character classes and delimiter counts via cumulative sums); the accepted lines are
handed in one block to pandas' C parser, and rows it cannot read as numbers are
rejected afterwards. No Python loop runs per kept line, so a 3.6-million-line log
parses in a few seconds (docs/bench-ingest.md).

The last line of a file that has no line end is accepted only when it looks
complete: right field count and each field at least as long as the shortest value
of that column in the preceding lines (a serial capture cut mid-value usually
fails this; documented in docs/sensors.md).
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field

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
)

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
    buf: bytes, *, sep: str, expected: list[str], columns: list[str] | None = None
) -> ParsedLog:
    """Parse one log.

    Parameters
    ----------
    buf : bytes
        The whole file.
    sep : str
        One-character delimiter.
    expected : list of str
        Column names that must be present (the rig's time, channel, trigger columns).
    columns : list of str, optional
        Column names of a header-less log (the rig's ``log.columns``). When given, a
        header line is not required (one may still appear and is then rejected).

    Raises
    ------
    LogFormatError
        No header naming the expected columns (and no ``columns``), or no data line.
    """
    arr = np.frombuffer(buf, dtype=np.uint8)
    nb = arr.size
    nl_pos = np.flatnonzero(arr == 10)
    terminated_last = nb > 0 and arr[-1] == 10
    starts = np.concatenate(([0], nl_pos + 1))
    ends = np.concatenate((nl_pos, [nb]))  # exclusive, without '\n'
    del nl_pos
    if terminated_last:  # the empty "line" after the final newline is not a line
        starts, ends = starts[:-1], ends[:-1]
    n_lines = starts.size
    # strip one '\r' before the line end
    has_cr = (ends > starts) & (arr[np.maximum(ends - 1, 0)] == 13)
    cends = ends - has_cr
    lengths = cends - starts
    n_sep, n_oth, n_bad = _class_counts(buf, starts, cends, ord(sep))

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

    reject(n_bad > 0, REASONS[0])
    # blank: empty, or only spaces (spaces are class 0, so check the few candidates)
    blank = lengths == 0
    cand = np.flatnonzero((n_sep == 0) & (n_oth == 0) & (n_bad == 0) & (lengths > 0))
    for i in cand.tolist():
        if not buf[starts[i] : cends[i]].strip():
            blank[i] = True
    reject(blank, REASONS[1])

    # ---- header: first text line whose fields contain every expected column
    text_lines = np.flatnonzero((n_oth > 0) & ~rejected_mask)
    header_idx = -1
    cols: list[str] | None = None
    # header candidates: text lines, and lines with junk bytes (the port often
    # delivers garbage right before the header, on the same line)
    cand_h = np.flatnonzero(((n_oth > 0) | (n_bad > 0)) & ~blank)[:10000]
    for i in cand_h.tolist():
        names = _header_names(buf[starts[i] : cends[i]], sep, expected)
        if names is not None:
            header_idx, cols = int(i), names
            break
    if cols is None:
        if columns is None:
            found = ""
            if text_lines.size:
                first = _text(buf, int(starts[text_lines[0]]), int(cends[text_lines[0]]))
                found = f"; first text line: {first!r}"
            raise LogFormatError(
                f"no header line naming the columns {', '.join(expected)} "
                f"(delimiter {sep!r}){found}"
            )
        cols = list(columns)
    ncol = len(cols)
    if header_idx >= 0:
        hdr_names = cols
        reasons.pop(header_idx, None)
        reasons[header_idx] = REASONS[2]
        rejected_mask[header_idx] = True
        key = hdr_names[0].encode("latin-1")
        all_text = np.flatnonzero(((n_oth > 0) | (n_bad > 0)) & ~blank)
        rep = [
            i
            for i in all_text.tolist()
            if i != header_idx
            and key in buf[starts[i] : cends[i]]
            and _header_names(buf[starts[i] : cends[i]], sep, expected) == hdr_names
        ]
        for i in rep:  # a repeated header with junk before it is still a header
            reasons.pop(i, None)
            rejected_mask[i] = False
        reject_idx(np.asarray(rep, dtype=np.int64), REASONS[3])
        before = text_lines[text_lines < header_idx]
        reject_idx(before, REASONS[4])
    reject(n_oth > 0, REASONS[7])
    # a delimiter right before the line end (Serial.print(x); Serial.print(",") style
    # firmware) is not a field
    trailing = (lengths > 0) & (arr[np.maximum(cends - 1, 0)] == ord(sep))
    reject((n_sep - trailing) != ncol - 1, REASONS[5])

    # ---- the unterminated last line: accepted only when it looks complete
    last = n_lines - 1
    truncated_check = n_lines > 0 and not terminated_last and not rejected_mask[last]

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
        if good.size == 1 or not _looks_complete(buf, starts, cends, good, sep):
            reject_idx(np.array([last]), REASONS[9])
            values, good = values[:-1], good[:-1]

    rej = Rejected()
    for i in sorted(reasons):
        rej.add(i + 1, _text(buf, int(starts[i]), int(cends[i])), reasons[i])
    spans = np.stack([starts[good], cends[good]], axis=1).astype(np.int64)
    return ParsedLog(
        columns=cols,
        values=values,
        line_number=good.astype(np.int64) + 1,
        rejected=rej,
        n_lines=int(n_lines),
        spans=spans,
    )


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
    buf: bytes, starts: np.ndarray, cends: np.ndarray, sepb: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per line: number of delimiters, whether it has other text, whether bad bytes.

    Character classes by ``bytes.translate`` (C speed), then one ``reduceat`` per
    quantity over the line starts: the delimiter count (sum) and the highest class
    (max: 3 = a byte that is not printable ASCII, 2 = text such as a header).
    """
    arr = np.frombuffer(buf, dtype=np.uint8)
    t_cls, t_sep = _tables(sepb)
    cls = np.frombuffer(buf.translate(t_cls), dtype=np.uint8)
    sepm = np.frombuffer(buf.translate(t_sep), dtype=np.uint8)
    n = starts.size
    n_sep = np.zeros(n, dtype=np.int64)
    mx = np.zeros(n, dtype=np.uint8)
    nz = cends > starts
    if nz.any():
        idx = starts[nz]
        # the last line's reduction runs to the end of the buffer: only line-end bytes
        n_sep[nz] = np.add.reduceat(sepm, idx, dtype=np.int64)
        mx[nz] = np.maximum.reduceat(cls, idx)
    n_bad = (mx == 3).astype(np.int64)
    n_oth = (mx == 2).astype(np.int64)
    cr = np.flatnonzero(arr == 13)
    if cr.size:
        line_of = np.searchsorted(starts, cr, side="right") - 1
        inside = (line_of >= 0) & (cr < cends[np.maximum(line_of, 0)])
        n_bad[line_of[inside]] = 1
        n_oth[line_of[inside]] = 0
    return n_sep, n_oth, n_bad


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
        low_memory=False,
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


def _looks_complete(buf: bytes, starts, cends, good, sep: str) -> bool:
    """Field widths of the last good line >= the shortest in the previous 200 lines."""
    last = good[-1]
    prev = good[-201:-1]

    def widths(i):
        return [len(f.strip()) for f in buf[starts[i] : cends[i]].split(sep.encode())]

    w_last, w_all = widths(last), [widths(i) for i in prev]
    k = min(len(w_last), *map(len, w_all))  # a trailing separator adds an empty field
    w_prev = np.array([w[:k] for w in w_all])
    return bool(np.all(np.asarray(w_last[:k]) >= w_prev.min(axis=0)))
