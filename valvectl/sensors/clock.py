"""Sample-clock repair: ``micros()`` wrap, board resets, duplicates, glitches.

Input: the raw clock column (counter ticks, in file order, several files already
concatenated in the order given). Output: which rows to keep, a segment number per
kept row and the unwrapped clock in seconds (continuous *within* a segment).

Rules (docs/sensors.md):

- **Step continuity**: a forward step ``0 < step <= max_step`` continues the record.
  ``max_step = max(1 s, 1000 median steps)``; a longer forward step is kept and
  reported as a gap.
- **Wrap**: with ``time_wrap`` set, a backward step whose modular step
  ``(t_i - t_{i-1}) mod time_wrap`` is a continuing step is a counter wrap (``+time_wrap``
  from there on). ``micros()`` wraps every 2**32 us = 71.6 min.
- **Board reset / clock jump back**: any other backward step starts a new segment
  (the board restarted; ``micros()`` counts from its boot). Segments are placed
  one after another on the output time axis: a new segment starts after the previous
  one's last sample by its first raw clock value (the time since boot, a lower bound
  on the true gap, at least one median step). Boundaries are recorded.
- **Duplicate timestamps**: a row whose clock equals the previous kept row's is
  rejected (``duplicate line`` when all values agree, otherwise ``duplicate
  timestamp``); the first one is kept. Time must be strictly increasing and we do not
  invent sample times.
- **Glitch**: a single row whose clock does not continue from its predecessor nor
  lead to its successor, while predecessor and successor continue each other
  (a corrupted timestamp), is rejected as ``timestamp out of sequence``. The first
  row of the stream is a glitch when it is followed by a step > max_step and the
  rest continues (a line cut when the port opened).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ClockResult:
    keep: np.ndarray  # (n,) bool over input rows
    segment: np.ndarray  # (n_kept,) int
    t_raw_s: np.ndarray  # (n_kept,) unwrapped clock, s (continuous within a segment)
    reject_rows: list[tuple[int, str]] = field(default_factory=list)  # (row, reason)
    boundaries: list[dict] = field(default_factory=list)  # one per segment
    wraps: list[int] = field(default_factory=list)  # kept-row index after a wrap
    gaps: list[tuple[int, float]] = field(default_factory=list)  # (kept index, seconds)
    median_step_s: float = 0.0


def _fwd(a: np.ndarray, b: np.ndarray, wrap: float | None) -> np.ndarray:
    """Forward step b - a, modulo the wrap (inputs lie in [0, wrap))."""
    d = b - a
    if wrap is not None:
        neg = d < 0
        if neg.any():
            d[neg] += wrap
    return d


def repair_clock(
    raw: np.ndarray,
    *,
    tick_s: float,
    wrap: int | None,
    values: np.ndarray | None = None,
    file_index: np.ndarray | None = None,
) -> ClockResult:
    """Repair the sample clock.

    Parameters
    ----------
    raw : ndarray, shape (n,)
        Clock column in ticks, file order.
    tick_s : float
        Seconds per tick (1e-6 for ``us``).
    wrap : int or None
        Counter modulus in ticks.
    values : ndarray, shape (n, k), optional
        The other columns, to tell duplicate lines from duplicate timestamps.
    file_index : ndarray, shape (n,), optional
        Which input file each row came from (a backward step at a file boundary is
        reported as a new file rather than a board reset).
    """
    raw = np.asarray(raw, dtype=np.float64)
    n = raw.size
    keep = np.ones(n, dtype=bool)
    rejects: list[tuple[int, str]] = []
    if n == 0:
        return ClockResult(keep, np.zeros(0, int), np.zeros(0), rejects)
    wr = float(wrap) if wrap is not None else None
    # Memory: a few arrays of n values at a time (temporaries freed as soon as used,
    # differences adjusted in place), not one per step of the rules.
    # --- duplicates (equal to the previous row's clock), repeatedly for runs
    dup = np.zeros(n, dtype=bool)
    np.equal(raw[1:], raw[:-1], out=dup[1:])
    if dup.any():
        # the kept original of each duplicate: the first row of its run
        first = 0
        for i in np.flatnonzero(dup).tolist():
            if not dup[i - 1]:
                first = i - 1
            same = values is not None and np.array_equal(values[i], values[first])
            rejects.append((int(i), "duplicate line" if same else "duplicate timestamp"))
        keep &= ~dup
        idx = np.flatnonzero(keep)
        t = raw[idx]
    else:
        idx = np.arange(n)
        t = raw
    del dup
    steps = _fwd(t[:-1], t[1:], wr)
    pos = steps[steps > 0]
    med = float(np.median(pos, overwrite_input=True)) if pos.size else 1.0
    del pos
    max_step = max(1.0 / tick_s, 1000.0 * med)

    def cont(a, b):
        s = _fwd(a, b, wr)
        return (s > 0) & (s <= max_step)

    # --- isolated glitches
    if t.size >= 3:
        ok1 = (steps > 0) & (steps <= max_step)
        # only samples whose step in or out is not a continuing one can be glitches
        sus = np.flatnonzero(~(ok1[:-1] & ok1[1:]))  # sample sus+1
        del ok1
        g = sus[cont(t[sus], t[sus + 2])] + 1
        if (
            t.size >= 3
            and not cont(t[0:1], t[1:2])[0]
            and cont(t[1:2], t[2:3])[0]
            and _fwd(t[0:1], t[1:2], wr)[0] > 0
        ):
            g = np.concatenate(([0], g))
        for k in g:
            rejects.append((int(idx[k]), "timestamp out of sequence"))
        if g.size:
            keep[idx[g]] = False
            idx = np.flatnonzero(keep)
            t = raw[idx]
    del steps
    m = t.size
    seg = np.zeros(m, dtype=np.int64)
    boundaries = [
        {
            "segment": 0,
            "first_row": int(idx[0]) if m else 0,
            "kind": "start",
            "raw_first": float(t[0]) if m else 0.0,
        }
    ]
    wraps: list[int] = []
    gaps: list[tuple[int, float]] = []
    unwrapped = t
    if m > 1:
        d = t[1:] - t[:-1]
        back = d < 0
        is_wrap = np.zeros(m - 1, dtype=bool)
        if wr is not None:
            is_wrap = back & ((d + wr) > 0) & ((d + wr) <= max_step)
        new_seg = back & ~is_wrap
        for k in np.flatnonzero(new_seg):
            kind = "board reset" if t[k + 1] * tick_s < 60.0 else "clock jump back"
            if file_index is not None and file_index[idx[k + 1]] != file_index[idx[k]]:
                kind = "new file"
            boundaries.append(
                {
                    "segment": len(boundaries),
                    "first_row": int(idx[k + 1]),
                    "kind": kind,
                    "raw_first": float(t[k + 1]),
                }
            )
        np.cumsum(new_seg, out=seg[1:])
        big = (~back) & (d > max_step)
        gaps = [(int(k + 1), float(d[k] * tick_s)) for k in np.flatnonzero(big)]
        del d, back, big
        if is_wrap.any():
            # wraps counted within a segment
            wcum = np.concatenate(([0], np.cumsum(is_wrap)))
            seg_start_w = np.zeros(seg.max() + 1, dtype=np.int64)
            starts = np.concatenate(([0], np.flatnonzero(new_seg) + 1))
            seg_start_w[:] = wcum[starts]
            wraps_n = wcum - seg_start_w[seg]
            del wcum
            wraps = [int(k + 1) for k in np.flatnonzero(is_wrap)]
            unwrapped = t + wraps_n * wr
            del wraps_n
    rejects.sort()
    return ClockResult(
        keep=keep,
        segment=seg,
        t_raw_s=unwrapped * tick_s,
        reject_rows=rejects,
        boundaries=boundaries,
        wraps=wraps,
        gaps=gaps,
        median_step_s=med * tick_s,
    )


def place_segments(
    segment: np.ndarray, t_raw_s: np.ndarray, median_step_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """One time axis from per-segment clocks; returns (t, offset per segment).

    Segment 0 starts at 0; segment k starts ``max(raw_first_k, median_step)`` after
    the last sample of segment k-1 (the new clock's value is the time since boot).
    """
    nseg = int(segment.max()) + 1 if segment.size else 0
    offsets = np.zeros(nseg)
    if nseg == 1:  # one segment (the common case): no masks
        offsets[0] = -t_raw_s[0]
        return t_raw_s + offsets[0], offsets
    t = np.empty_like(t_raw_s)
    end = 0.0
    for k in range(nseg):
        sel = segment == k
        tk = t_raw_s[sel]
        if k == 0:
            offsets[k] = -tk[0]
        else:
            offsets[k] = end + max(tk[0], median_step_s) - tk[0]
        t[sel] = tk + offsets[k]
        end = t[sel][-1]
    return t, offsets
