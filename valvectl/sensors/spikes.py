"""Measured spike sequences (SI spike figure b; black markers of Fig. 5).

The experiment injects, at a steady base flow, syringe spikes of growing amplitude until
the cone collapses; each base flow is one run (in the sample data, one clock segment:
the board is reset between runs). :func:`detect_spikes` finds, in one run, the base flow
``Q0``, the spikes (time, amplitude relative to the base flow ``Delta / U0``) and whether
the cone collapsed (the flow falls below ``(1 - collapse_drop) Q0``); the last spike
before the collapse gives the minimal disturbance. :func:`valvectl.app.sensors.
measured_spikes` runs it on every run of an ``ingest`` output.

Method: ``Q0`` is the median of the flow above half its 95th percentile; the run starts
where the flow first reaches 0.9 ``Q0``. Each spike's amplitude is the least-squares
amplitude of a Gaussian of the known width (a matched filter), which averages the flow
noise over the spike instead of taking a noisy maximum; spikes are its local maxima
above ``min_rise Q0``, at least ``min_sep_s`` apart. The spike that collapses the cone
is cut by the collapse: its amplitude is the highest 5-sample mean flow in the
``4 sigma`` before the collapse.
"""

from __future__ import annotations

import numpy as np


def detect_spikes(
    t: np.ndarray,
    Q: np.ndarray,
    *,
    spike_sigma_s: float = 0.5,
    min_rise: float = 0.04,
    collapse_drop: float = 0.5,
    min_sep_s: float = 2.0,
) -> dict:
    """Gaussian spikes injected on a steady base flow, and whether the cone collapsed.

    The amplitude is the least-squares amplitude of a Gaussian of the known width
    (matched filter ``A(t) = sum (Q - Q0) g / sum g^2``), which averages the flow noise
    over the spike instead of taking a noisy maximum.

    Parameters
    ----------
    t, Q : ndarray (n,)
        One run (s, mL/s), time increasing, starting from rest.
    spike_sigma_s : float
        Gaussian width of the injected spikes (s).
    min_rise : float
        A spike: a local maximum of ``A`` above ``min_rise Q0``.
    collapse_drop : float
        Collapsed: Q falls below ``(1 - collapse_drop) Q0`` after having reached Q0.

    Returns
    -------
    dict: ``Q0`` (mL/s, median of the steady samples), ``t_spike`` (s), ``amplitude``
    (``A/Q0``, i.e. Delta/U0; for the spike cut by the collapse: the highest smoothed
    flow before it), ``collapsed``, ``t_collapse`` (s or NaN), ``last`` (index
    of the last spike before the collapse; -1: none).
    """
    t, Q = np.asarray(t, float), np.asarray(Q, float)
    q95 = float(np.quantile(Q, 0.95))
    q0 = float(np.median(Q[Q > 0.5 * q95]))
    up = np.flatnonzero(Q >= 0.9 * q0)
    start = int(up[0]) if up.size else 0
    dt = float(np.median(np.diff(t)))
    half = max(2, int(round(3 * spike_sigma_s / dt)))
    k = np.arange(-half, half + 1) * dt
    g = np.exp(-k * k / (2 * spike_sigma_s**2))
    sm = np.convolve(Q, np.ones(5) / 5, mode="same")
    low = np.flatnonzero((sm < (1.0 - collapse_drop) * q0) & (np.arange(t.size) > start))
    collapsed = bool(low.size)
    stop = int(low[0]) if collapsed else t.size
    a = np.full(t.size, -np.inf)
    for i in range(start + half, stop - half):
        a[i] = float(np.dot(Q[i - half : i + half + 1] - q0, g) / np.dot(g, g))
    peaks: list[int] = []
    for i in np.flatnonzero(a > min_rise * q0):
        lo, hi = max(0, i - half), min(t.size, i + half + 1)
        if a[i] < a[lo:hi].max():
            continue
        if peaks and t[i] - t[peaks[-1]] < min_sep_s:
            if a[i] > a[peaks[-1]]:
                peaks[-1] = int(i)
            continue
        peaks.append(int(i))
    amps = [a[i] / q0 for i in peaks]
    if collapsed:
        # the spike that collapses the cone is cut by the collapse: the matched filter
        # would see the drop; take the highest smoothed flow before the collapse instead
        w0 = t[stop] - 4 * spike_sigma_s
        keep = [j for j, i in enumerate(peaks) if t[i] < w0]
        peaks, amps = [peaks[j] for j in keep], [amps[j] for j in keep]
        win = np.flatnonzero((t >= w0) & (np.arange(t.size) < stop))
        if win.size:
            i = int(win[np.argmax(sm[win])])
            if sm[i] - q0 > min_rise * q0:
                peaks.append(i)
                amps.append((sm[i] - q0) / q0)
    amp = np.asarray(amps, float)
    return {
        "Q0": q0,
        "t_spike": t[peaks] if peaks else np.zeros(0),
        "amplitude": amp,
        "collapsed": collapsed,
        "t_collapse": float(t[stop]) if collapsed else np.nan,
        "last": len(peaks) - 1 if collapsed and peaks else -1,
    }
