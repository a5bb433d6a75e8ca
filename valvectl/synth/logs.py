"""Synthetic Arduino pressure/flow logs with exact ground truth.

A *scenario* produces the physical truth on a regular sample grid: time (s),
pressure drop ``p = p1 - p2`` (Pa), flow ``Q`` (mL/s, > 0 impinging) and the branch
label of every sample. :func:`render_log` turns a truth into the bytes an Arduino
would have printed through a rig's calibration (inverse of
:mod:`valvectl.sensors.calibrate`, rounded to integer counts, clipped to the ADC
range) and damages the text the way serial captures are damaged. It returns the
bytes and a per-line truth table (line number of every well-formed data line).

Physics (paper Eq. 1 and SI): on every branch ``Q = sign(p) K sqrt(|p|)``,
``K = sqrt(2) C S / sqrt(rho)``. The pressure controller sets a far-field drive
``P(t)``; the line between reservoir and cone has a linear resistance ``R`` so that
``P = p + R Q``, which gives the paper's discontinuities: at buckling the conductance
``K`` of the cone jumps (up for eversion: C 0.61 -> 0.74 and S x 1.1; down for
coaptation: only a leak), and ``p`` and ``Q`` jump along the load line. The drive
carries Ornstein-Uhlenbeck fluctuations (relative RMS ``sigma``, correlation time
``tau_c``) so that p and Q fluctuate consistently; the pressure transducer adds
white noise. Truth = the analog value that reaches the ADC, so after calibration the
only differences are quantisation (half a count) and the baseline estimate.

Scenarios (``KINDS``): ``rigid`` (rigid cone, both directions, C = 0.61 impinging,
0.74 forward), ``soft_ramp`` (Fig. 3a: forward sweep, then an impinging ramp with
buckling at p* (spike in p, then the drop) and eversion), ``noisy_ramp`` (Fig. 3b:
injected noise, early buckling into coaptation with a leak, secondary folds,
breakdown at p_break into eversion), ``spikes`` (SI spike figure b: steady base
flows, each with Gaussian spikes of growing amplitude until the cone collapses;
the board is reset between base flows) and ``split`` (rigid cone, pressure and flow
in two files at different rates on one clock).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field

import numpy as np

from valvectl.sensors.calibrate import value_to_counts
from valvectl.sensors.rig import Rig
from valvectl.synth import LOG_KINDS

KINDS = LOG_KINDS
RHO = 1000.0
WRAP = 2**32


@dataclass
class Truth:
    t: np.ndarray  # s since the start of the record (real time)
    p: np.ndarray  # Pa
    Q: np.ndarray  # mL/s
    branch: np.ndarray  # str labels
    info: dict = field(default_factory=dict)
    trigger_t: float | None = None  # s, camera start (rising edge)
    resets: list[float] = field(default_factory=list)  # s: board resets (clock restarts)


def _K(C: float, S_mm2: float, rho: float = RHO) -> float:
    """Conductance in (mL/s)/sqrt(Pa): Q = K sqrt(p)."""
    return math.sqrt(2.0) * C * S_mm2 * 1e-6 / math.sqrt(rho) * 1e6


def _ou(rng, n: int, dt: float, tau_c: float, sigma: float) -> np.ndarray:
    """Stationary OU samples (exact AR(1) update), RMS sigma."""
    phi = math.exp(-dt / tau_c)
    e = rng.standard_normal(n) * sigma * math.sqrt(1 - phi * phi)
    x = np.empty(n)
    x[0] = rng.standard_normal() * sigma
    # lfilter-free recursion in blocks (fast enough for 1e6 samples)
    from scipy.signal import lfilter

    x[1:] = lfilter([1.0], [1.0, -phi], e[1:], zi=[phi * x[0]])[0]
    return x


def _solve_p(P: np.ndarray, K: np.ndarray, R: float) -> np.ndarray:
    """p from P = p + R*Q with Q = sign(p) K sqrt|p| (sign follows P)."""
    s = np.sign(P)
    A = np.abs(P)
    r = (-R * K + np.sqrt((R * K) ** 2 + 4 * A)) / 2.0  # sqrt|p|
    return s * r * r


def _finish(rng, t, P, K, branch, *, sigma, tau_c, R, p_noise, q_noise, dt):
    P = P * (1.0 + _ou(rng, t.size, dt, tau_c, sigma))
    p = _solve_p(P, K, R)
    Q = np.sign(p) * K * np.sqrt(np.abs(p))
    p = p + rng.standard_normal(t.size) * p_noise
    Q = Q + rng.standard_normal(t.size) * q_noise
    return p, Q


def scenario(
    kind: str,
    rng: np.random.Generator,
    *,
    rate_hz: float = 50.0,
    duration_scale: float = 1.0,
    r_o_mm: float = 6.65,
    C_imp: float = 0.61,
    C_fwd: float = 0.74,
    exact: bool = False,
    r_b_mm: float = 12.7,
) -> Truth:
    """Physical truth of one scenario (see module docstring)."""
    dt = 1.0 / rate_hz
    S0 = math.pi * r_o_mm**2

    # Eq. 1 by default; the SI's exact form divides K by sqrt(1 - C^2 (r_o/r_b)^4)
    def K_of(C, S):
        k = _K(C, S)
        if exact:
            k /= math.sqrt(1 - C**2 * (math.sqrt(S / math.pi) / r_b_mm) ** 4)
        return k

    R = 3.95  # Pa per mL/s: line resistance between controller and cone
    base = dict(sigma=0.02, tau_c=0.05, R=R, p_noise=0.3, q_noise=0.05, dt=dt)
    if kind in ("rigid", "split"):
        T = 40.0 * duration_scale
        t = np.arange(0.0, T, dt)
        # 2 s at rest, then a triangle up to +Pmax and back, then down to -Pmax and back
        Pmax = 260.0
        u = np.clip((t - 2.0) / (T - 2.0), 0, 1)
        P = np.where(u < 0.5, Pmax * (1 - np.abs(4 * u - 1)), -Pmax * (1 - np.abs(4 * u - 3)))
        P[t < 2.0] = 0.0
        K = np.where(P >= 0, K_of(C_imp, S0), K_of(C_fwd, S0))
        br = np.where(P > 0, "impinging", np.where(P < 0, "forward", "rest"))
        p, Q = _finish(rng, t, P, K, br, **base)
        info = {"C_impinging": C_imp, "C_forward": C_fwd, "S_mm2": S0, "exact_form": exact}
        return Truth(t, p, Q, br.astype(object), info, trigger_t=1.5)
    if kind == "soft_ramp":
        T = 50.0 * duration_scale
        t = np.arange(0.0, T, dt)
        t_f = 2.0 + 0.2 * (T - 2.0)  # forward sweep ends
        P = np.zeros_like(t)
        f = (t >= 2.0) & (t < t_f)
        P[f] = -160.0 * np.sin(np.pi * (t[f] - 2.0) / (t_f - 2.0))
        ramp = t >= t_f + 1.0
        P_end = 480.0
        P[ramp] = P_end * (t[ramp] - t_f - 1.0) / (T - t_f - 1.0)
        p_star_true = 170.0
        # impinging K shrinks gently with load (orifice contracts before buckling)
        K_imp0 = K_of(C_imp, S0)
        # buckling when the noise-free p reaches p*: P* = p* + R K(p*) sqrt(p*)
        shrink = 0.05
        K_star = K_imp0 * (1 - shrink)
        P_star = p_star_true + R * K_star * math.sqrt(p_star_true)
        t_b = t_f + 1.0 + P_star / P_end * (T - t_f - 1.0)
        K = np.full_like(t, K_of(C_fwd, S0))
        imp = (t >= t_f) & (t < t_b)
        K[imp] = K_imp0 * (1 - shrink * np.clip(P[imp] / P_star, 0, 1) ** 2)
        spike = (t >= t_b) & (t < t_b + 0.15)
        K[spike] = 0.25 * K_star  # momentary closure: the spike in p
        ev = t >= t_b + 0.15
        K[ev] = K_of(C_fwd, 1.1 * S0)
        br = np.full(t.size, "rest", dtype=object)
        br[f] = "forward"
        br[imp & (P > 0)] = "impinging"
        br[spike] = "transition"
        br[ev] = "everted"
        p, Q = _finish(rng, t, P, K, br, **base)
        i_b = int(np.flatnonzero(imp)[-1])
        pre = slice(max(i_b - int(0.2 * rate_hz), 0), i_b + 1)
        info = {
            "C_impinging": C_imp,
            "C_forward": C_fwd,
            "C_everted": C_fwd,
            "S_mm2": S0,
            "S_everted_mm2": 1.1 * S0,
            "t_buckle": float(t_b),
            "p_star_nominal": p_star_true,
            "p_star": float(np.median(p[pre])),
            "Q_star": float(np.median(Q[pre])),
            "impinging_shrink": shrink,
        }
        return Truth(t, p, Q, br, info, trigger_t=1.5)
    if kind == "noisy_ramp":
        T = 80.0 * duration_scale
        t = np.arange(0.0, T, dt)
        P_end = 420.0
        P = np.where(t > 2.0, P_end * (t - 2.0) / (T - 2.0), 0.0)
        K_imp = K_of(C_imp, S0)
        t_noise = 2.0 + 0.2 * (T - 2.0)
        noise_win = (t >= t_noise) & (t < t_noise + 2.0)
        t_b = t_noise + 1.2  # early buckling during the noise
        CS = C_imp * S0
        K = np.full_like(t, K_imp)
        coap = [(t_b, 0.10), (2.0 + 0.55 * (T - 2.0), 0.06), (2.0 + 0.72 * (T - 2.0), 0.035)]
        t_break = 2.0 + 0.85 * (T - 2.0)
        br = np.full(t.size, "rest", dtype=object)
        br[(t > 2.0) & (t < t_b)] = "impinging"
        names = ["coaptation", "coaptation_2", "coaptation_3"]
        for j, (ts, frac) in enumerate(coap):
            te = coap[j + 1][0] if j + 1 < len(coap) else t_break
            sel = (t >= ts) & (t < te)
            K[sel] = frac * K_imp
            br[sel] = names[j]
        ev = t >= t_break
        K[ev] = K_of(C_fwd, 1.1 * S0)
        br[ev] = "everted"
        sig = np.full(t.size, 0.02)
        Pn = P * (1 + _ou(rng, t.size, dt, 0.05, 1.0) * sig)
        # the syringe: strong, slow fluctuations for 2 s
        Pn = Pn + noise_win * _ou(rng, t.size, dt, 0.25, 25.0)
        p = _solve_p(Pn, K, R)
        Q = np.sign(p) * K * np.sqrt(np.abs(p))
        p = p + rng.standard_normal(t.size) * 0.3
        Q = Q + rng.standard_normal(t.size) * 0.05
        i_b = int(np.flatnonzero(t < t_b)[-1])
        pre = slice(max(i_b - int(0.2 * rate_hz), 0), i_b + 1)
        i_br = int(np.flatnonzero(t < t_break)[-1])
        pre_br = slice(max(i_br - int(0.2 * rate_hz), 0), i_br + 1)
        info = {
            "C_impinging": C_imp,
            "C_everted": C_fwd,
            "S_mm2": S0,
            "S_everted_mm2": 1.1 * S0,
            "t_noise": [float(t_noise), float(t_noise + 2)],
            "t_buckle": float(t_b),
            "p_star": float(np.median(p[pre])),
            "Q_star": float(np.median(Q[pre])),
            "CS_coaptation_mm2": {names[j]: c[1] * CS for j, c in enumerate(coap)},
            "t_subbranches": [float(c[0]) for c in coap[1:]],
            "t_break": float(t_break),
            "p_break": float(np.median(p[pre_br])),
        }
        return Truth(t, p, Q, br, info, trigger_t=1.5)
    if kind == "spikes":
        runs = []
        Q0s = [6.0, 7.5, 9.0]
        T_run = 36.0 * duration_scale
        gap = 2.5
        ts, ps, qs, brs = [], [], [], []
        t_off = 0.0
        resets = []
        K_imp = K_of(C_imp, S0)
        for r, Q0 in enumerate(Q0s):
            t = np.arange(0.0, T_run, dt)
            # critical relative spike amplitude falls with base flow
            crit = 0.9 - 0.08 * Q0
            amps = np.arange(1, 20) * 0.08
            n_sp = int(np.searchsorted(amps, crit)) + 1  # the last one collapses the cone
            t_sp = 6.0 + np.arange(n_sp) * 6.0 * duration_scale
            keep_sp = t_sp < T_run - 3
            t_sp, amps_r = t_sp[keep_sp], amps[:n_sp][keep_sp]
            # 2 s at rest (the baseline), a 1 s ramp to the base flow
            q = Q0 * np.clip((t - 2.0) / 1.0, 0.0, 1.0)
            for ti, a in zip(t_sp, amps_r, strict=True):
                q += a * Q0 * np.exp(-((t - ti) ** 2) / (2 * 0.5**2))
            br = np.full(t.size, "impinging", dtype=object)
            collapsed = amps_r.size and amps_r[-1] >= crit
            if collapsed:
                tc = t_sp[-1] + 0.5
                leak = t >= tc
                q[leak] = 0.1 * Q0 + (q[leak] - Q0) * 0.1
                br[leak] = "coaptation"
            q = q * (1 + _ou(rng, t.size, dt, 0.05, 0.02))
            p = (q / np.where(br == "coaptation", 0.1 * K_imp, K_imp)) ** 2
            p = p + rng.standard_normal(t.size) * 0.3
            q = q + rng.standard_normal(t.size) * 0.05
            runs.append(
                {
                    "Q0_mL_s": Q0,
                    "t_start": t_off,
                    "t_end": t_off + float(t[-1]),
                    "spike_times": (t_sp + t_off).tolist(),
                    "spike_rel_amplitudes": amps_r.tolist(),
                    "collapsed": bool(collapsed),
                    "critical_rel_amplitude": crit,
                }
            )
            ts.append(t + t_off)
            ps.append(p)
            qs.append(q)
            brs.append(br)
            t_off += float(t[-1]) + gap
            if r + 1 < len(Q0s):
                resets.append(t_off - 1.0)  # reset 1 s before the next run starts
        info = {"runs": runs, "C_impinging": C_imp, "S_mm2": S0, "spike_sigma_s": 0.5}
        return Truth(
            np.concatenate(ts),
            np.concatenate(ps),
            np.concatenate(qs),
            np.concatenate(brs),
            info,
            trigger_t=1.5,
            resets=resets,
        )
    raise ValueError(f"unknown scenario {kind!r} (one of {', '.join(KINDS)})")


# --------------------------------------------------------------------------- rendering
@dataclass
class Damage:
    junk_start: bool = True
    repeated_headers: int = 2
    blank_lines: int = 3
    dropped_bytes: int = 4
    non_numeric: int = 3
    extra_field: int = 2
    missing_field: int = 2
    duplicates: int = 3
    truncated_last: bool = True
    crlf: bool = True
    wrap_at_fraction: float | None = 0.4  # where in the record micros() wraps
    clip_burst: bool = True  # a short pressure burst beyond full scale

    @classmethod
    def none(cls) -> Damage:
        return cls(False, 0, 0, 0, 0, 0, 0, 0, False, False, None, False)


def render_log(
    truth: Truth,
    rig: Rig,
    rng: np.random.Generator,
    *,
    damage: Damage | None = None,
    channels: tuple[str, ...] = ("p", "q"),
    select: np.ndarray | None = None,
    offsets: tuple[float, float] = (3.7, 0.0),
) -> tuple[bytes, dict]:
    """Bytes of a damaged log and its truth table.

    Parameters
    ----------
    truth : Truth
    rig : Rig
        Column names, delimiter, clock unit and wrap, calibration.
    channels : tuple
        Which channels this file carries (``("p",)``, ``("q",)`` or both).
    select : bool array, optional
        Which truth samples this file logs (for lower-rate files).
    offsets : (float, float)
        Transducer zero offsets (Pa, mL/s) hidden in the counts: the rig's
        ``zero = "baseline"`` must remove them.

    Returns
    -------
    data : bytes
    table : dict of lists
        ``line_number, t_s, t_since_trigger_s, segment, p_Pa, Q_mL_s, clipped`` for
        every well-formed data line, plus ``meta`` (wrap/reset line numbers ...).
    """
    dmg = damage or Damage()
    sep = rig.log.sep
    tick = rig.log.seconds_per_tick
    n = truth.t.size
    idx = np.arange(n) if select is None else np.flatnonzero(select)
    t = truth.t[idx]
    # sample clock: time since boot, with a few-tick jitter
    boot0 = 2.0
    seg = np.zeros(idx.size, dtype=int)
    for r in truth.resets:
        seg += t >= r
    seg_start_real = np.array([0.0] + list(truth.resets))
    since_boot = t - seg_start_real[seg] + boot0 * (seg == 0) + 0.35 * (seg > 0)
    ticks = np.round(since_boot / tick).astype(np.int64)
    if rig.log.time_unit == "us":
        # loop jitter of a few microseconds; it is part of the truth (t below)
        jit = rng.integers(0, 4, ticks.size)
        ticks = ticks + jit
        t = t + jit * tick
    meta: dict = {"wrap_line": None, "reset_lines": []}
    if dmg.wrap_at_fraction is not None and rig.log.time_wrap:
        # the board had been on for long: the counter wraps at the chosen fraction
        s0 = seg == 0
        k = int(dmg.wrap_at_fraction * s0.sum())
        shift = rig.log.time_wrap - ticks[k]
        ticks[s0] = ticks[s0] + shift
        ticks = np.where(s0, np.mod(ticks, rig.log.time_wrap), ticks)
    pcol, qcol = rig.channels.pressure.column, rig.channels.flow.column
    tr_col = rig.trigger.column if rig.trigger is not None else None
    p_true = truth.p[idx].copy()
    q_true = truth.Q[idx].copy()
    clip_burst = np.zeros(idx.size, dtype=bool)
    if dmg.clip_burst and "p" in channels:
        i0 = int(0.8 * idx.size)
        w = max(3, int(0.02 * idx.size) // 10)
        clip_burst[i0 : i0 + w] = True
        p_true[i0 : i0 + w] += 2000.0  # a syringe knock beyond the transducer range
    cols = [rig.log.time_column]
    fields = [ticks.astype(np.int64)]
    clip = np.zeros(idx.size, dtype=bool)
    if "p" in channels:
        ch = rig.channels.pressure
        c = np.round(value_to_counts(p_true, ch, "pressure", zero=offsets[0]))
        clip |= (c <= 0) | (c >= ch.full_scale)
        cols.append(pcol)
        fields.append(np.clip(c, 0, ch.full_scale).astype(np.int64))
    if "q" in channels:
        ch = rig.channels.flow
        c = np.round(value_to_counts(q_true, ch, "flow", zero=offsets[1]))
        clip |= (c <= 0) | (c >= ch.full_scale)
        cols.append(qcol)
        fields.append(np.clip(c, 0, ch.full_scale).astype(np.int64))
    if tr_col is not None and truth.trigger_t is not None and "p" in channels:
        cols.append(tr_col)
        fields.append((t >= truth.trigger_t).astype(np.int64))
    header = sep.join(cols)
    stack = np.stack(fields, axis=1)
    body = [sep.join(map(str, row)) for row in stack.tolist()]
    # lines: (text, truth_index or None)
    lines: list[tuple[str, int | None]] = []
    if dmg.junk_start:
        junk = bytes(rng.integers(0, 256, 12).tolist()).replace(b"\n", b"").replace(b"\r", b"")
        lines.append((junk.decode("latin-1"), None))
        part = body[0][len(body[0]) // 2 :]
        if sep in part:
            part = part.split(sep, 1)[1]
        lines.append((part, None))
    lines.append((header, None))
    for i, s in enumerate(body):
        if i > 0 and seg[i] != seg[i - 1]:
            lines.append((header, None))  # setup() prints the header after a reset
            meta["reset_lines"].append(len(lines) + 1)
        lines.append((s, i))
    m = idx.size
    used: set[int] = set()
    base_line = len(lines) - m - len(meta["reset_lines"])

    def pick(k: int) -> list[int]:
        cand = rng.choice(np.arange(int(0.05 * m), int(0.95 * m)), size=k, replace=False)
        out = [int(c) for c in cand if int(c) not in used]
        used.update(out)
        return out

    where = {ti: j for j, (_, ti) in enumerate(lines) if ti is not None}

    def pos_of(i: int) -> int:  # valid until the insertions below
        return where[i]

    # damage in place (lines turned invalid keep their slot)
    for i in pick(dmg.dropped_bytes):
        j = pos_of(i)
        s = lines[j][0]
        k = s.index(sep)
        a = max(0, k - 1)
        b = min(len(s), k + 2)
        lines[j] = (s[:a] + s[b:], None)
    for i in pick(dmg.non_numeric):
        j = pos_of(i)
        parts = lines[j][0].split(sep)
        parts[1] = rng.choice(["ovf", "1a3", "-", "?"])
        lines[j] = (sep.join(parts), None)
    for i in pick(dmg.extra_field):
        j = pos_of(i)
        lines[j] = (lines[j][0] + sep + "17", None)
    for i in pick(dmg.missing_field):
        j = pos_of(i)
        lines[j] = (lines[j][0].rsplit(sep, 1)[0], None)
    # insertions (from the end so that positions stay valid)
    ins: list[tuple[int, str]] = []
    for i in pick(dmg.duplicates):
        ins.append((pos_of(i) + 1, lines[pos_of(i)][0]))
    for i in pick(dmg.repeated_headers):
        ins.append((pos_of(i), header))
    for i in pick(dmg.blank_lines):
        ins.append((pos_of(i), ""))
    for j, s in sorted(ins, reverse=True):
        lines.insert(j, (s, None))
    if dmg.truncated_last:
        s, ti = lines[-1]
        # cut inside the last-but-one field, so the line lacks a field
        parts = s.split(sep)
        if len(parts) > 2:
            cut = sep.join(parts[:-2]) + sep + parts[-2][: max(1, len(parts[-2]) // 2)]
        else:
            cut = parts[0] + sep + parts[1][: len(parts[1]) // 2]
        lines[-1] = (cut, None)
    eol = "\r\n" if dmg.crlf else "\n"
    text_parts = [s for s, _ in lines]
    data = eol.join(text_parts).encode("latin-1")
    if not dmg.truncated_last:
        data += eol.encode()
    # truth table
    tab = {
        "line_number": [],
        "t_s": [],
        "t_since_trigger_s": [],
        "segment": [],
        "p_Pa": [],
        "Q_mL_s": [],
        "clipped": [],
    }
    # time zero of the ingested record: the first sample at trigger level high
    # (logged by the file that carries the trigger: all truth samples)
    if truth.trigger_t is not None:
        t_trig = float(truth.t[np.flatnonzero(truth.t >= truth.trigger_t)[0]])
        if select is None or select[np.flatnonzero(truth.t >= truth.trigger_t)[0]]:
            k0 = int(np.searchsorted(truth.t[idx], t_trig))
            t_trig = float(t[k0])
    else:
        t_trig = float(t[0])
    for j, (_, ti) in enumerate(lines):
        if ti is None:
            continue
        tab["line_number"].append(j + 1)
        tab["t_s"].append(float(t[ti]))
        tab["t_since_trigger_s"].append(float(t[ti] - t_trig))
        tab["segment"].append(int(seg[ti]))
        tab["p_Pa"].append(float(p_true[ti]))
        tab["Q_mL_s"].append(float(q_true[ti]))
        tab["clipped"].append(bool(clip[ti] or clip_burst[ti]))
    meta["n_lines"] = len(lines)
    meta["columns"] = cols
    meta["offsets"] = list(offsets)
    meta["base_line"] = base_line
    tab["meta"] = meta
    return data, tab


def truth_csv(tab: dict) -> str:
    cols = ["line_number", "t_s", "t_since_trigger_s", "segment", "p_Pa", "Q_mL_s", "clipped"]
    out = [",".join(cols)]
    for row in zip(*(tab[c] for c in cols), strict=True):
        out.append(
            f"{row[0]},{row[1]:.6f},{row[2]:.6f},{row[3]},{row[4]:.4f},{row[5]:.4f},{int(row[6])}"
        )
    return "\n".join(out) + "\n"


def truth_json(truth: Truth, extra: dict) -> str:
    d = {"info": truth.info, "trigger_t_s": truth.trigger_t, "resets_t_s": truth.resets}
    d.update(extra)
    return json.dumps(d, indent=1, sort_keys=True, default=float)


def make_kind(
    kind: str,
    rig: Rig,
    seed: int,
    *,
    rate_hz: float = 50.0,
    duration_scale: float = 1.0,
    damage: Damage | None = None,
    exact: bool = False,
) -> list[tuple[str, bytes, dict]]:
    """All files of one scenario: ``[(file stem, log bytes, truth table), ...]``."""
    rng = np.random.default_rng([seed, KINDS.index(kind)])
    if kind == "split":
        # pressure at rate_hz, flow at rate_hz / 2.5, same board clock
        tr = scenario("rigid", rng, rate_hz=rate_hz, duration_scale=duration_scale, exact=exact)
        sel_q = np.zeros(tr.t.size, dtype=bool)
        sel_q[np.arange(0, tr.t.size, 5)] = True
        sel_q[np.arange(2, tr.t.size, 5)] = True  # 2 of 5 samples: 0.4 x rate
        dmg = damage or Damage()
        dq = dataclasses.replace(dmg, clip_burst=False)
        dp, tab_p = render_log(tr, rig, rng, damage=dmg, channels=("p",))
        dqb, tab_q = render_log(tr, rig, rng, damage=dq, channels=("q",), select=sel_q)
        return [("split_pressure", dp, tab_p, tr), ("split_flow", dqb, tab_q, tr)]
    tr = scenario(kind, rng, rate_hz=rate_hz, duration_scale=duration_scale, exact=exact)
    data, tab = render_log(tr, rig, rng, damage=damage)
    return [(kind, data, tab, tr)]
