"""Measured spike sequences (SI spike figure b; black markers of Fig. 5).

The experiment injects, at a steady base flow, syringe spikes of growing amplitude until
the cone collapses; each base flow is one run (in the sample data, one clock segment:
the board is reset between runs). :func:`spike_runs` finds, per run, the base flow, the
spikes (time, amplitude relative to the base flow ``delta / u0``) and whether the last
spike collapsed the cone (the flow then stays below half the base flow: coaptation).
The collapsing spike's amplitude is the minimal disturbance ``delta_m``.

Method: the flow is smoothed with a Gaussian (``smooth_s``, default 0.1 s, well below the
0.5 s spike width); spikes are peaks with a prominence above ``min_rel`` of the base flow,
at least ``min_sep_s`` apart and ``min_width_s`` (0.4 s) wide at half prominence
(a Gaussian spike of sigma 0.5 s is 1.2 s wide; turbulent peaks are much narrower);
the base flow Q0 is the median of the run's flow above half its maximum, more than 2 s
away from every spike and before the last one; each spike's amplitude is
``(peak - Q0) / Q0`` on the smoothed flow.
"""

from __future__ import annotations

import math

import numpy as np


def _smooth(t: np.ndarray, y: np.ndarray, sigma_s: float) -> np.ndarray:
    from scipy.ndimage import gaussian_filter1d

    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    return gaussian_filter1d(y, max(sigma_s / dt, 0.5), mode="nearest")


def spike_runs(t: np.ndarray, Q: np.ndarray, segment: np.ndarray | None = None, *,
               r_b_mm: float = 12.7, smooth_s: float = 0.1, min_rel: float = 0.04,
               min_sep_s: float = 2.0, min_width_s: float = 0.4,
               valid: np.ndarray | None = None) -> list[dict]:
    """One dict per run (segment): base flow, spikes, collapse.

    Returns
    -------
    list of dict with ``t`` (s since the run start), ``Q`` (mL/s), ``u_cm_s``,
    ``Q0`` (mL/s), ``u0_m_s`` (Q0 / (pi r_b^2)), ``spike_times`` (s, record time),
    ``spike_rel_amplitudes`` (delta / u0), ``collapsed``, ``delta_m_rel`` (amplitude of
    the collapsing spike, or None), ``t_last_spike`` (s since the run start).
    """
    from scipy.signal import find_peaks

    seg = np.zeros(t.size, int) if segment is None else np.asarray(segment)
    ok = np.ones(t.size, bool) if valid is None else np.asarray(valid, bool)
    area = math.pi * (r_b_mm * 1e-3) ** 2
    runs = []
    for k in np.unique(seg):
        sel = np.flatnonzero((seg == k) & ok)
        if sel.size < 20:
            continue
        tk, qk = t[sel], Q[sel]
        qs = _smooth(tk, qk, smooth_s)
        on = qs > 0.5 * np.max(qs)
        if not on.any():
            continue
        dt = float(np.median(np.diff(tk)))
        q_on = float(np.median(qs[on]))
        # syringe spikes are ~1 s wide at half height; turbulence peaks are narrow
        pk, prop = find_peaks(qs, prominence=min_rel * q_on,
                              distance=max(1, int(min_sep_s / dt)),
                              width=max(1.0, min_width_s / dt))
        # base flow: the plateau away from every candidate spike (and before a collapse)
        away = on.copy()
        for i in pk:
            away &= np.abs(tk - tk[i]) > 2.0
        if pk.size:
            away &= tk < tk[pk[-1]]
        Q0 = float(np.median(qs[away])) if away.any() else q_on
        spikes_t, amps = [], []
        for i in pk:
            a = (qs[i] - Q0) / Q0 if Q0 > 0 else 0.0
            if a < min_rel:
                continue
            spikes_t.append(float(tk[i]))
            amps.append(float(a))
        collapsed = False
        if spikes_t:
            after = tk > spikes_t[-1] + 1.5
            collapsed = bool(after.any() and np.median(qs[after]) < 0.5 * Q0)
        runs.append({
            "segment": int(k), "t": tk - tk[0], "t0": float(tk[0]), "Q": qk,
            "u_cm_s": qk * 1e-6 / area * 100.0, "Q0": Q0, "u0_m_s": Q0 * 1e-6 / area,
            "spike_times": spikes_t, "spike_rel_amplitudes": amps, "collapsed": collapsed,
            "delta_m_rel": amps[-1] if collapsed and amps else None,
            "t_last_spike": (spikes_t[-1] - tk[0]) if spikes_t else None,
            "label": f"u0 = {Q0 * 1e-6 / area * 100:.2f} cm/s"})
    return runs
