"""Aligning pressure and flow logged in separate files (one board clock).

When the rig's pressure and flow columns live in different log files (for example
pressure at 1 kHz, flow at 100 Hz, both stamped with the same Arduino ``micros()``),
the two series share a clock but not their sample times. Method:

1. each stream's clock is repaired on its own (:mod:`valvectl.sensors.clock`);
   segment ``k`` of one stream is matched with segment ``k`` of the other (a board
   reset restarts both); a different number of segments is an error;
2. within a segment, the output samples are those of the *denser* stream (more
   samples), restricted to the time span the other stream covers (no extrapolation);
3. the other channel is linearly interpolated onto those times. A clipped sample of
   the interpolated channel flags every output sample that uses it.

Samples of the denser stream outside the overlap are rejected (reason ``outside the
other channel's time span``), so nothing disappears silently. Linear interpolation
of the slower channel delays nothing (no filter) and keeps the time base of the
faster one; its error is second order in the slow sampling step, so the slow
channel must be sampled fast enough for its own content (documented limitation).
"""

from __future__ import annotations

import numpy as np


def align(
    seg_a: np.ndarray,
    t_a: np.ndarray,
    seg_b: np.ndarray,
    t_b: np.ndarray,
    y_b: np.ndarray,
    clip_b: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Interpolate stream b onto the samples of stream a, segment by segment.

    Parameters
    ----------
    seg_a, t_a : ndarray, shape (n_a,)
        Segment number and clock (s, continuous within a segment) of the grid stream.
    seg_b, t_b, y_b, clip_b : ndarray, shape (n_b,)
        The same for the interpolated stream, its values and clipping flags.

    Returns
    -------
    inside : ndarray, shape (n_a,), bool
        Grid samples inside the other stream's span (the ones to keep).
    y : ndarray, shape (n_a,)
        Interpolated values (NaN outside).
    clip : ndarray, shape (n_a,), bool
    """
    n = t_a.size
    inside = np.zeros(n, dtype=bool)
    y = np.full(n, np.nan)
    clip = np.zeros(n, dtype=bool)
    for k in np.unique(seg_a):
        sa = np.flatnonzero(seg_a == k)
        sb = np.flatnonzero(seg_b == k)
        if sb.size < 2:
            continue
        tb = t_b[sb]
        ta = t_a[sa]
        ins = (ta >= tb[0]) & (ta <= tb[-1])
        inside[sa] = ins
        y[sa[ins]] = np.interp(ta[ins], tb, y_b[sb])
        # neighbours used by the interpolation
        j = np.clip(np.searchsorted(tb, ta[ins], side="right"), 1, tb.size - 1)
        cb = clip_b[sb]
        exact = tb[j - 1] == ta[ins]
        clip[sa[ins]] = np.where(exact, cb[j - 1], cb[j - 1] | cb[j])
    return inside, y, clip
