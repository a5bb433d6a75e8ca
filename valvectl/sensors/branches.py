"""Segmentation of a p-Q record into the paper's branches (Fig. 3a, b).

Branches
--------
``forward``       Q < 0 (flow along the narrowing; III quadrant).
``impinging``     Q > 0 before the first jump (before buckling).
``everted``       after a jump that *raises* the conductance (C 0.61 -> 0.74, S larger).
``coaptation``    after a jump that *lowers* it (a leak through the crumpled cone);
``coaptation_2``, ``coaptation_3``, ...: secondary folds (further jumps while still far
                  below the impinging conductance).
``transition``    samples inside a jump (the spike in p and the drop); not fitted.

Detection uses the samples above ``p_floor``/``q_floor`` *and* above the level
where the window median of g has noise below ``jump_log / 4`` given each sensor's
sample-to-sample noise (robust, from the median absolute difference);
samples between the two floors take the branch of their nearest detection sample. A
jump counts only when the branch pieces on both sides last at least ``min_piece_s``
(0.5 s); otherwise the weakest such jump is dropped, repeatedly.

Method
------
On every branch Q = K sqrt(|p|) (Eq. 1), so the log-conductance
``g = log(Q / sqrt(p))`` is constant on a branch and jumps between branches, while
the ramp moves p and Q along it. For Q > q_floor and p > p_floor (unclipped) samples
in time order, ``D_i = median(g[i+1 .. i+w]) - median(g[i-w+1 .. i])`` is the step in
g across sample i (w samples = ``window_s``). Peaks of |D| above ``jump_log`` are jumps;
jumps closer than ``merge_s`` are one transition (a spike in p followed by the drop is
two steps in g). The new branch is named from the step of the median g across the
transition: up -> everted (from coaptation: only when g comes within ``log(0.8)`` of the
impinging level, the breakdown at ``p_break``), down -> coaptation / sub-branch.

The buckling point ``(p*, Q*)``: medians of p and Q over the last ``pre_s`` seconds of
the impinging branch before the first jump (the end of the smooth trajectory, the
paper's open circle); the peak p inside the transition is reported as ``p_spike``.
``p_break`` is defined the same way at the coaptation -> everted jump.
A rigid cone (``rigid=True``) has only forward and impinging branches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Branches:
    label: np.ndarray  # (n,) int code, -1 = not on a branch
    names: list[str]  # code -> name
    jumps: list[dict] = field(default_factory=list)
    p_star: float | None = None
    Q_star: float | None = None
    t_star: float | None = None
    p_spike: float | None = None
    p_break: float | None = None
    Q_break: float | None = None
    t_break: float | None = None

    def mask(self, name: str) -> np.ndarray:
        if name not in self.names:
            return np.zeros(self.label.size, dtype=bool)
        return self.label == self.names.index(name)

    def name_of(self) -> np.ndarray:
        out = np.array([""] * self.label.size, dtype=object)
        for k, n in enumerate(self.names):
            out[self.label == k] = n
        return out


def _rolling_median_steps(g: np.ndarray, w: int) -> np.ndarray:
    """D_i = median(g[i+1:i+1+w]) - median(g[i+1-w:i+1]); 0 near the ends."""
    from numpy.lib.stride_tricks import sliding_window_view

    n = g.size
    D = np.zeros(n)
    if n < 2 * w + 1:
        return D
    med = np.median(sliding_window_view(g, w), axis=1)  # med[j] = median(g[j:j+w])
    i = np.arange(w - 1, n - w)
    D[i] = med[i + 1] - med[i - w + 1]
    return D


def segment_branches(
    t: np.ndarray,
    p: np.ndarray,
    Q: np.ndarray,
    *,
    valid: np.ndarray | None = None,
    rigid: bool = False,
    p_floor: float = 2.0,
    q_floor: float = 0.3,
    window_s: float = 0.1,
    min_window: int = 5,
    jump_log: float = 0.25,
    merge_s: float = 0.5,
    pre_s: float = 0.2,
    min_piece_s: float = 0.5,
) -> Branches:
    """Label every sample with its branch (see the module docstring).

    Parameters
    ----------
    t, p, Q : ndarray, shape (n,)
        Time (s), pressure drop (Pa), flow (mL/s, > 0 impinging).
    valid : bool ndarray, optional
        Usable samples (e.g. ``~clipped``); others get label -1.
    p_floor, q_floor : float
        |p| (Pa) and |Q| (mL/s) below which a sample is "at rest" (label -1).
    """
    n = t.size
    valid = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    valid = valid & np.isfinite(p) & np.isfinite(Q)
    names = ["forward", "impinging"]
    label = np.full(n, -1, dtype=np.int64)
    fwd = valid & (Q < -q_floor) & (p < -p_floor)
    label[fwd] = 0
    # for jump detection, also stay above 5x the sample-to-sample noise of each sensor
    # (g = log(Q / sqrt p) is too noisy near zero flow); these samples are still fitted
    v = np.flatnonzero(valid)
    if v.size > 10:
        sq = 1.4826 * float(np.median(np.abs(np.diff(Q[v])))) / math.sqrt(2.0)
        sp = 1.4826 * float(np.median(np.abs(np.diff(p[v])))) / math.sqrt(2.0)
    else:
        sq = sp = 0.0
    pos_all = np.flatnonzero(valid & (Q > q_floor) & (p > p_floor))
    if pos_all.size > 1:
        dt0 = float(np.median(np.diff(t[pos_all])))
        w0 = max(min_window, int(round(window_s / dt0)))
    else:
        w0 = min_window
    # the window median of g has noise ~1.25 sigma_g sqrt(2 / w); keep it below
    # jump_log / 4 (sigma_g = sigma_Q / Q + sigma_p / (2 p))
    k = 1.25 * math.sqrt(2.0 / w0) / (jump_log / 4.0)
    pos = np.flatnonzero(valid & (Q > max(q_floor, k * sq)) & (p > max(p_floor, 0.5 * k * sp)))
    br = Branches(label=label, names=names)
    if pos_all.size == 0:
        return br
    if rigid or pos.size < 4 * min_window:
        label[pos_all] = 1
        return br
    dt = float(np.median(np.diff(t[pos]))) if pos.size > 1 else 1.0
    w = max(min_window, int(round(window_s / dt)))
    g = np.log(Q[pos] / np.sqrt(p[pos]))
    D = _rolling_median_steps(g, w)
    from valvectl.numerics import find_peaks  # scipy.signal's selection, without SciPy

    pk = find_peaks(np.abs(D), height=jump_log, distance=w)
    # merge jumps closer than merge_s into transitions [first, last]
    groups: list[list[int]] = []
    for k in pk:
        if groups and t[pos[k]] - t[pos[groups[-1][-1]]] <= merge_s:
            groups[-1].append(int(k))
        else:
            groups.append([int(k)])

    # branch pieces between transitions (indices into pos); a jump must separate two
    # pieces lasting at least min_piece_s, else it is noise (drop the weakest first)
    def layout(groups):
        cuts = [(max(gr[0] - w + 1, 0), min(gr[-1] + w, pos.size - 1)) for gr in groups]
        pieces = []
        start = 0
        for a, b in cuts:
            pieces.append((start, a))  # [start, a)
            start = b + 1
        pieces.append((start, pos.size))
        return cuts, pieces

    def dur(a, b):
        return t[pos[b - 1]] - t[pos[a]] if b > a else 0.0

    while True:
        cuts, pieces = layout(groups)
        bad = [
            k
            for k in range(len(groups))
            if dur(*pieces[k]) < min_piece_s or dur(*pieces[k + 1]) < min_piece_s
        ]
        if not bad:
            break
        weakest = min(bad, key=lambda k: float(np.max(np.abs(D[groups[k]]))))
        groups.pop(weakest)
    levels = [float(np.median(g[a:b])) if b > a else np.nan for a, b in pieces]
    cur = "impinging"
    lab_piece = ["impinging"]
    imp_level = levels[0]
    n_coap = 0
    n_ev = 0
    for j in range(1, len(pieces)):
        prev_level = levels[j - 1] if np.isfinite(levels[j - 1]) else imp_level
        step = levels[j] - prev_level if np.isfinite(levels[j]) else 0.0
        if cur == "impinging":
            new = "everted" if step > 0 else "coaptation"
        elif cur.startswith("coaptation"):
            new = "everted" if levels[j] > imp_level + np.log(0.8) else "coaptation"
        else:
            new = "everted"
        if new == "coaptation":
            n_coap += 1
            name = "coaptation" if n_coap == 1 else f"coaptation_{n_coap}"
        else:
            n_ev += 1
            name = "everted" if n_ev == 1 else f"everted_{n_ev}"
        gi = groups[j - 1]
        a, b = cuts[j - 1]
        prev_piece = pieces[j - 1]
        # the last pre_s seconds up to the first step (the detection margin before
        # it still belongs to the old branch)
        # ... but not the samples that already left the old branch's level (the spike
        # in p: g drops before the main step is detected, at a low sample rate)
        idx = np.arange(prev_piece[0], gi[0] + 1)
        lev = levels[j - 1] if np.isfinite(levels[j - 1]) else imp_level
        idx = idx[np.abs(g[idx] - lev) < jump_log / 2]
        pre = pos[idx]
        pre = pre[t[pre] >= t[pre[-1]] - pre_s] if pre.size else pre
        trans = pos[a : b + 1]
        jump = {
            "t": float(t[pos[gi[0]]]),
            "t_end": float(t[pos[gi[-1]]]),
            "from": lab_piece[-1],
            "to": name,
            "p_before": float(np.median(p[pre])) if pre.size else float("nan"),
            "Q_before": float(np.median(Q[pre])) if pre.size else float("nan"),
            "p_spike": float(np.max(p[trans])),
            "conductance_ratio": float(np.exp(step)),
        }
        idx = np.arange(gi[-1] + 1, pieces[j][1])
        if np.isfinite(levels[j]):
            idx = idx[np.abs(g[idx] - levels[j]) < jump_log / 2]
        post = pos[idx]
        post = post[t[post] <= t[post[0]] + pre_s] if post.size else post
        jump["p_after"] = float(np.median(p[post])) if post.size else float("nan")
        jump["Q_after"] = float(np.median(Q[post])) if post.size else float("nan")
        br.jumps.append(jump)
        if lab_piece[-1] == "impinging" and br.p_star is None:
            br.p_star, br.Q_star, br.t_star = jump["p_before"], jump["Q_before"], jump["t"]
            br.p_spike = jump["p_spike"]
        if (
            lab_piece[-1].startswith("coaptation")
            and name.startswith("everted")
            and br.p_break is None
        ):
            br.p_break, br.Q_break, br.t_break = jump["p_before"], jump["Q_before"], jump["t"]
        lab_piece.append(name)
        cur = name
    for name in lab_piece:
        if name not in names:
            names.append(name)
    if groups:
        names.append("transition")
    for (a, b), name in zip(pieces, lab_piece, strict=True):
        label[pos[a:b]] = names.index(name)
    for a, b in cuts:
        label[pos[a : b + 1]] = names.index("transition")
    # samples below the noise floors (but above p_floor, q_floor) join the branch of
    # the nearest detection sample in time, unless that is a transition
    extra = np.setdiff1d(pos_all, pos, assume_unique=True)
    if extra.size:
        k = np.clip(np.searchsorted(t[pos], t[extra]), 0, pos.size - 1)
        km = np.clip(k - 1, 0, pos.size - 1)
        near = np.where(np.abs(t[pos[km]] - t[extra]) < np.abs(t[pos[k]] - t[extra]), km, k)
        label[extra] = label[pos[near]]
    # samples in a transition's time span that were below the floors stay -1
    return br
