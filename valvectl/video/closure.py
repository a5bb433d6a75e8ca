"""Closure detection: when the orifice area collapses (the cone buckles and closes).

Gives the experimental waiting times of Fig. 4c: ``t_close`` is the first time the
area stays below ``closed_frac`` of the reference area for at least ``hold`` analysed
frames; the buckling onset ``t_onset`` is the last time before that when the deformation
``dS/S_ref`` was still below ``onset_level`` (where it starts to diverge). Times are in
the video's time base (s); subtract the flow start to get a waiting time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Closure:
    t_close: float = float("nan")  # s, first closure (NaN: never closed)
    frame_close: int = -1
    t_onset: float = float("nan")  # s, start of the divergence before t_close
    events_t: list[float] = field(default_factory=list)  # every closure (re-openings)
    events_frame: list[int] = field(default_factory=list)
    closed_frac: float = 0.1
    onset_level: float = 0.25
    hold: int = 3


def detect_closure(
    t: np.ndarray,
    frame: np.ndarray,
    area: np.ndarray,
    dS: np.ndarray,
    s_ref: float,
    *,
    closed_frac: float = 0.1,
    onset_level: float = 0.25,
    hold: int = 3,
) -> Closure:
    """Closure events from S(t) and dS(t) (unreadable frames, NaN, are skipped)."""
    out = Closure(closed_frac=closed_frac, onset_level=onset_level, hold=hold)
    ok = np.isfinite(area)
    if not ok.any() or not s_ref > 0:
        return out
    tt, ff, s, d = t[ok], frame[ok], area[ok] / s_ref, dS[ok] / s_ref
    closed = s < closed_frac
    i, n = 0, s.size
    while i < n:
        if closed[i]:
            j = i
            while j < n and closed[j]:
                j += 1
            if j - i >= hold or j == n:
                out.events_t.append(float(tt[i]))
                out.events_frame.append(int(ff[i]))
            i = j
        else:
            i += 1
    if out.events_t:
        out.t_close, out.frame_close = out.events_t[0], out.events_frame[0]
        k = int(np.searchsorted(tt, out.t_close))
        below = np.flatnonzero(d[:k] < onset_level)
        if below.size:
            out.t_onset = float(tt[below[-1]])
    return out
