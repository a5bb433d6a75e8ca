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
    return [c.strip() for c in line.decode("ascii", errors="replace").split(sep)]


def parse_log(buf: bytes, *, sep: str, expected: list[str],
              columns: list[str] | None = None) -> ParsedLog:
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
    if terminated_last:  # the empty "line" after the final newline is not a line
        starts, ends = starts[:-1], ends[:-1]
    n_lines = starts.size
    # strip one '\r' before the line end
    has_cr = (ends > starts) & (arr[np.maximum(ends - 1, 0)] == 13)
    cends = ends - has_cr
    lengths = cends - starts

    sepb = ord(sep)
    # character classes: 0 = numeric-ish, 1 = delimiter, 2 = other printable, 3 = bad
    cls = np.full(256, 3, dtype=np.uint8)
    cls[32:127] = 2
    for ch in b"0123456789+-.eE ":
        cls[ch] = 0
    cls[9] = 2  # tab: printable text unless it is the delimiter
    cls[sepb] = 1
    cls[10] = 0  # newline: not inside any line content
    c = cls[arr]
    # carriage returns removed from line content above count as bad elsewhere
    cum_bad = np.concatenate(([0], np.cumsum(c == 3, dtype=np.int64)))
    cum_oth = np.concatenate(([0], np.cumsum(c == 2, dtype=np.int64)))
    cum_sep = np.concatenate(([0], np.cumsum(c == 1, dtype=np.int64)))
    n_bad = cum_bad[cends] - cum_bad[starts]
    n_oth = cum_oth[cends] - cum_oth[starts]
    n_sep = cum_sep[cends] - cum_sep[starts]
    # whitespace-only lines are blank
    cum_sp = np.concatenate(([0], np.cumsum((arr == 32) | (arr == 9), dtype=np.int64)))
    n_sp = cum_sp[cends] - cum_sp[starts]
    blank = (lengths - n_sp) == 0

    rejected_mask = np.zeros(n_lines, dtype=bool)
    reasons: dict[int, str] = {}

    def reject(mask: np.ndarray, reason: str) -> None:
        new = mask & ~rejected_mask
        for i in np.flatnonzero(new):
            reasons[int(i)] = reason
        rejected_mask[new] = True

    reject(n_bad > 0, REASONS[0])
    reject(blank, REASONS[1])

    # ---- header: first text line whose fields contain every expected column
    text_lines = np.flatnonzero((n_oth > 0) & ~rejected_mask)
    header_idx = -1
    cols: list[str] | None = None
    for i in text_lines[:10000]:
        names = _split_header(buf[starts[i]:cends[i]], sep)
        if all(e in names for e in expected) and len(set(names)) == len(names):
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
                f"(delimiter {sep!r}){found}")
        cols = list(columns)
    ncol = len(cols)
    if header_idx >= 0:
        hdr = buf[starts[header_idx]:cends[header_idx]]
        # lines identical to the header (ignoring spaces) are repeated headers
        for i in text_lines:
            if i == header_idx or rejected_mask[i]:
                continue
            if _split_header(buf[starts[i]:cends[i]], sep) == _split_header(hdr, sep):
                reject(np.arange(n_lines) == i, REASONS[3])
        reasons[header_idx] = REASONS[2]
        rejected_mask[header_idx] = True
        before = np.arange(n_lines) < header_idx
        reject(before & ~blank & (n_oth > 0), REASONS[4])
    reject(n_oth > 0, REASONS[7])
    reject(n_sep != ncol - 1, REASONS[5])
    # empty field: delimiter at either end or two delimiters with only spaces between
    if ncol > 1:
        cand = np.flatnonzero(~rejected_mask)
        if cand.size:
            empty = _empty_field(arr, starts[cand], cends[cand], sepb)
            reject(np.isin(np.arange(n_lines), cand[empty]), REASONS[6])

    # ---- the unterminated last line: accepted only when it looks complete
    last = n_lines - 1
    truncated_check = n_lines > 0 and not terminated_last and not rejected_mask[last]

    good = np.flatnonzero(~rejected_mask)
    if good.size:
        values, bad_rows, nonfinite = _numeric_block(buf, arr, starts[good], ends[good], ncol,
                                                     sep)
        reject(np.isin(np.arange(n_lines), good[bad_rows]), REASONS[7])
        reject(np.isin(np.arange(n_lines), good[nonfinite]), REASONS[8])
        keep = ~(bad_rows | nonfinite)
        values = values[keep]
        good = good[keep]
    else:
        values = np.empty((0, ncol))
    if truncated_check and good.size and good[-1] == last:
        if good.size == 1 or not _looks_complete(buf, starts, cends, good, sep):
            reject(np.arange(n_lines) == last, REASONS[9])
            values, good = values[:-1], good[:-1]

    rej = Rejected()
    for i in sorted(reasons):
        rej.add(i + 1, _text(buf, int(starts[i]), int(cends[i])), reasons[i])
    spans = np.stack([starts[good], cends[good]], axis=1).astype(np.int64)
    return ParsedLog(columns=cols, values=values, line_number=good.astype(np.int64) + 1,
                     rejected=rej, n_lines=int(n_lines), spans=spans)


def _empty_field(arr: np.ndarray, s: np.ndarray, e: np.ndarray, sepb: int) -> np.ndarray:
    """True for lines (given by content bounds) that have an empty field."""
    # remove spaces from consideration: look at non-space bytes only
    nonsp = (arr != 32) & (arr != 9) | (arr == sepb)
    idx = np.flatnonzero(nonsp)
    # for each line, the non-space bytes are idx[lo:hi]
    lo = np.searchsorted(idx, s)
    hi = np.searchsorted(idx, e)
    is_sep = arr[idx] == sepb
    out = np.zeros(s.size, dtype=bool)
    ne = hi > lo
    out |= ~ne
    first = np.where(ne, lo, 0)
    lastb = np.where(ne, hi - 1, 0)
    out |= ne & (is_sep[first] | is_sep[lastb])
    # consecutive separators among non-space bytes within a line
    pair = is_sep[:-1] & is_sep[1:]  # pair k: idx[k], idx[k+1]
    if pair.any():
        cum = np.concatenate(([0], np.cumsum(pair, dtype=np.int64)))
        # pairs k with lo <= k and k+1 < hi  -> k in [lo, hi-1)
        cnt = cum[np.maximum(hi - 1, lo)] - cum[lo]
        out |= cnt > 0
    return out


def _numeric_block(buf: bytes, arr: np.ndarray, s: np.ndarray, e: np.ndarray, ncol: int,
                   sep: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parse candidate lines [s, e) (e excludes the newline) in one pandas call."""
    import pandas as pd

    lens = e - s + 1  # include the newline (or a virtual one for the last line)
    mask = np.zeros(arr.size + 1, dtype=np.int8)
    # byte mask via difference array: +1 at s, -1 at e+1
    np.add.at(mask, s, 1)
    np.add.at(mask, np.minimum(e + 1, arr.size), -1)
    keep = np.cumsum(mask[:-1]) > 0
    block = arr[keep].tobytes()
    if not block.endswith(b"\n"):
        block += b"\n"
    # lines total (a consistency check that every candidate becomes one row)
    assert int(lens.sum()) == len(block), "internal: candidate block size mismatch"
    df = pd.read_csv(io.BytesIO(block), sep=sep, header=None, names=list(range(ncol)),
                     engine="c", dtype=None, quoting=3, skip_blank_lines=False,
                     na_filter=True, keep_default_na=False, na_values=[""],
                     skipinitialspace=True, float_precision="round_trip",
                     encoding="ascii", comment=None, low_memory=False)
    if len(df) != s.size:  # pragma: no cover - guarded by the checks above
        raise RuntimeError(f"internal: parsed {len(df)} rows from {s.size} lines")
    n = s.size
    bad = np.zeros(n, dtype=bool)
    out = np.empty((n, ncol), dtype=np.float64)
    for j in range(ncol):
        col = df[j]
        if col.dtype.kind in "if":
            v = col.to_numpy(dtype=np.float64)
        else:
            v = pd.to_numeric(col.astype(str).str.strip(), errors="coerce").to_numpy(
                dtype=np.float64)
            bad |= np.isnan(v)
        out[:, j] = v
    nonfinite = ~bad & ~np.all(np.isfinite(out), axis=1)
    return out, bad, nonfinite


def _looks_complete(buf: bytes, starts, cends, good, sep: str) -> bool:
    """Field widths of the last good line >= the shortest in the previous 200 lines."""
    last = good[-1]
    prev = good[-201:-1]
    def widths(i):
        return [len(f.strip()) for f in buf[starts[i]:cends[i]].split(sep.encode())]
    w_last = widths(last)
    w_prev = np.array([widths(i) for i in prev])
    return bool(np.all(np.asarray(w_last) >= w_prev.min(axis=0)))
