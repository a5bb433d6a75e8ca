"""The whole ``ingest`` computation on bytes: parse -> clock -> calibrate -> sync -> t0.

:func:`ingest_logs` takes ``[(name, bytes), ...]`` and a :class:`Rig` and returns an
:class:`IngestResult`; it never touches files (:func:`valvectl.app.sensors.ingest` reads
them with :mod:`valvectl.io.logs`; :func:`valvectl.io.sensors_h5.write_sensors` writes
the HDF5).
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from typing import BinaryIO

import numpy as np

from valvectl.errors import DataError
from valvectl.sensors.calibrate import calibrate
from valvectl.sensors.clock import place_segments, repair_clock
from valvectl.sensors.parse import LogFormatError, parse_stream
from valvectl.sensors.rig import Rig
from valvectl.sensors.sync import align


@dataclass
class IngestResult:
    t: np.ndarray  # s, strictly increasing
    p: np.ndarray  # Pa
    Q: np.ndarray  # mL/s
    clipped_p: np.ndarray
    clipped_Q: np.ndarray
    segment: np.ndarray  # segment number per sample
    source_file: np.ndarray  # index into files, per sample (the grid stream's file)
    source_line: np.ndarray  # line number per sample (grid stream)
    rejected: dict[str, list] = field(default_factory=dict)  # file, line_number, text, reason
    files: list[str] = field(default_factory=list)
    segments: list[dict] = field(default_factory=list)
    trigger_times: np.ndarray | None = None
    zero_p: float = 0.0
    zero_Q: float = 0.0
    zero_p_se: float = 0.0
    zero_Q_se: float = 0.0
    n_lines: int = 0
    wraps: int = 0
    gaps: list = field(default_factory=list)
    sync: str = "single stream"

    @property
    def clipped(self) -> np.ndarray:
        return self.clipped_p | self.clipped_Q

    @property
    def n_rejected(self) -> int:
        return len(self.rejected["line_number"])

    def summary(self) -> str:
        reasons: dict[str, int] = {}
        for r in self.rejected["reason"]:
            reasons[r] = reasons.get(r, 0) + 1
        top = ", ".join(f"{v} {k}" for k, v in sorted(reasons.items(), key=lambda x: -x[1]))
        nseg = len(self.segments)
        segtxt = (
            "1 segment"
            if nseg == 1
            else (f"{nseg} segments ({', '.join(b['kind'] for b in self.segments[1:])})")
        )
        trig = "" if self.trigger_times is None else f", {len(self.trigger_times)} trigger edge(s)"
        dur = self.t[-1] - self.t[0] if self.t.size else 0.0
        return (
            f"{self.t.size} samples kept over {dur:.3f} s from {self.n_lines} lines in "
            f"{len(self.files)} file(s); {self.n_rejected} rejected"
            f"{' (' + top + ')' if top else ''}; {segtxt}, {self.wraps} clock wrap(s); "
            f"{int(self.clipped.sum())} clipped{trig}"
        )


@dataclass
class _Stream:
    files: list[int]
    cols: list[str]
    values: np.ndarray
    file_idx: np.ndarray
    line: np.ndarray
    spans: np.ndarray

    def take(self, sel: np.ndarray) -> _Stream:
        """The rows ``sel`` (a mask or indices), copied."""
        return _Stream(
            self.files,
            self.cols,
            self.values[sel],
            self.file_idx[sel],
            self.line[sel],
            self.spans[sel],
        )

    def compact(self, keep: np.ndarray) -> _Stream:
        """The rows where the mask ``keep`` is true, moved to the front of this
        stream's own arrays (column by column: one column-sized temporary at a time
        instead of a second copy of the stream). The stream itself must not be used
        afterwards: only where it is discarded (the clock stage)."""
        m = int(np.count_nonzero(keep))
        if m == keep.size:
            return self
        v = self.values
        for j in range(v.shape[1]):
            col = v[:, j]
            col[:m] = col[keep]
        for a in (self.file_idx, self.line):
            a[:m] = a[keep]
        for j in range(2):
            col = self.spans[:, j]
            col[:m] = col[keep]
        return _Stream(
            self.files, self.cols, v[:m], self.file_idx[:m], self.line[:m], self.spans[:m]
        )


def _stream(src: bytes | BinaryIO) -> BinaryIO:
    return io.BytesIO(src) if isinstance(src, bytes | bytearray | memoryview) else src


def _parse_all(files: list[tuple[str, bytes | BinaryIO]], rig: Rig, rej: dict[str, list]):
    sep = rig.log.sep
    tcol = rig.log.time_column
    pc, qc = rig.channels.pressure.column, rig.channels.flow.column
    trig = rig.trigger.column if rig.trigger is not None else None
    parsed = []
    total = 0
    for name, src in files:
        fh = _stream(src)
        fh.seek(0)
        head = fh.read(65536)
        fh.seek(0)
        if len(head) == 0:
            raise DataError("empty file, expected a text log", path=name)
        nontext = sum(1 for b in head if (b < 32 and b not in (9, 10, 13)) or b > 126)
        if nontext > 0.3 * len(head) or (b"\x00" in head and b"\n" not in head):
            raise DataError("binary data, expected a text log (CSV lines)", path=name)
        if rig.log.columns is not None:
            expected = list(rig.log.columns)
        else:
            # a file needs the time column and at least one channel
            expected = [tcol]
        try:
            pl = parse_stream(
                fh,
                sep=sep,
                expected=expected,
                columns=list(rig.log.columns) if rig.log.columns else None,
            )
        except LogFormatError as exc:
            want = ", ".join(rig.columns_needed())
            raise DataError(f"{exc} (rig {rig.source or '?'} expects {want})", path=name) from None
        has = {c for c in (pc, qc, trig) if c is not None and c in pl.columns}
        if pc not in has and qc not in has:
            raise DataError(
                f"header {','.join(pl.columns)} has neither the pressure column {pc!r} nor "
                f"the flow column {qc!r} named in the rig",
                path=name,
            )
        total += pl.n_lines
        for ln, tx, rs in zip(
            pl.rejected.line_number, pl.rejected.text, pl.rejected.reason, strict=True
        ):
            rej["file"].append(name)
            rej["line_number"].append(ln)
            rej["text"].append(tx)
            rej["reason"].append(rs)
        parsed.append(pl)
    return parsed, total


def _check_range(st: _Stream, names: list[str], rig: Rig, files, rej) -> _Stream:
    """Reject rows whose ADC counts are outside 0..full scale or not integers."""
    bad = np.zeros(st.values.shape[0], dtype=bool)
    why: dict[int, str] = {}
    for name, ch in (("pressure", rig.channels.pressure), ("flow", rig.channels.flow)):
        if ch.column in names:
            v = st.values[:, names.index(ch.column)]
            b = (v < 0) | (v > ch.full_scale)  # firmware may average: non-integers ok
            for i in np.flatnonzero(b & ~bad).tolist():
                why[i] = f"{name} count outside 0..{ch.full_scale}"
            bad |= b
    tv = st.values[:, names.index(rig.log.time_column)]
    b = tv < 0
    if rig.log.time_wrap is not None:
        b |= tv >= rig.log.time_wrap
    for i in np.flatnonzero(b & ~bad).tolist():
        why[i] = "time outside the clock range"
    bad |= b
    if not bad.any():
        return st
    for i in np.flatnonzero(bad):
        _rej_row(rej, files, st, i, why[i])
    return st.compact(~bad)


def _rej_row(rej, files, st: _Stream, i: int, reason: str) -> None:
    from valvectl.sensors.parse import MAX_TEXT

    name, src = files[int(st.file_idx[i])]
    a, b = (int(v) for v in st.spans[i])
    fh = _stream(src)
    fh.seek(a)
    txt = fh.read(min(b - a, 4 * MAX_TEXT)).decode("utf-8", errors="backslashreplace")
    txt = txt[:MAX_TEXT]
    rej["file"].append(name)
    rej["line_number"].append(int(st.line[i]))
    rej["text"].append(txt)
    rej["reason"].append(reason)


def ingest_logs(
    files: list[tuple[str, bytes | BinaryIO]], rig: Rig, *, progress=None
) -> IngestResult:
    """Parse, repair, calibrate and align one recording given as one or more logs.

    ``progress(n)``, if given, is called after each of the stages (parse, clock and
    calibration, trigger) with the number of stages done since the last call.
    """
    tick = progress or (lambda n=1: None)
    rej: dict[str, list] = {"file": [], "line_number": [], "text": [], "reason": []}
    parsed, total = _parse_all(files, rig, rej)
    tick(1)
    tcol = rig.log.time_column
    pc, qc = rig.channels.pressure.column, rig.channels.flow.column
    trig = rig.trigger.column if rig.trigger is not None else None
    # group files into streams by the channels they carry
    kinds = []
    for pl in parsed:
        k = ("p" if pc in pl.columns else "") + ("q" if qc in pl.columns else "")
        kinds.append(k)
    groups: dict[str, list[int]] = {}
    for fi, k in enumerate(kinds):
        groups.setdefault(k, []).append(fi)
    if "pq" in groups and ("p" in groups or "q" in groups):
        raise DataError(
            "some logs carry both pressure and flow, others only one; "
            "give either combined logs or separate pressure and flow logs",
            path=files[groups.get("p", groups.get("q"))[0]][0],
        )
    if "pq" not in groups and not ("p" in groups and "q" in groups):
        missing = "flow" if "p" in groups else "pressure"
        col = qc if missing == "flow" else pc
        raise DataError(
            f"no log has the {missing} column {col!r} named in the rig", path=files[0][0]
        )
    names_all = [tcol, pc, qc] + ([trig] if trig else [])

    def stream(idx: list[int]) -> _Stream:
        cols = [c for c in names_all if all(c in parsed[i].columns for i in idx)]
        if trig and trig not in cols and any(trig in parsed[i].columns for i in idx):
            cols.append(trig)
        vals, fidx, lines, spans = [], [], [], []
        for i in idx:
            pl = parsed[i]
            order = [pl.columns.index(c) if c in pl.columns else -1 for c in cols]
            if order == list(range(pl.values.shape[1])):
                v = pl.values  # the log's columns are the stream's: no copy (the common case)
            elif min(order) >= 0:
                v = pl.values[:, order]
            else:
                v = np.full((pl.values.shape[0], len(cols)), np.nan)
                for j, o in enumerate(order):
                    if o >= 0:
                        v[:, j] = pl.values[:, o]
            vals.append(v)
            fidx.append(np.full(pl.values.shape[0], i, dtype=np.int32))
            lines.append(pl.line_number)
            spans.append(pl.spans)

        def joined(parts):  # one log: its arrays as they are (no concatenation copy)
            return parts[0] if len(parts) == 1 else np.concatenate(parts)

        out = _Stream(idx, cols, joined(vals), joined(fidx), joined(lines), joined(spans))
        for i in idx:  # the stream holds (or copied) them: the stream's stages free them
            parsed[i].values = parsed[i].line_number = parsed[i].spans = None
        return out

    def clock(st: _Stream):
        st = _check_range(st, st.cols, rig, files, rej)
        if st.values.shape[0] == 0:
            raise DataError("no well-formed data line", path=files[st.files[0]][0])
        others = st.values[:, 1:]
        cr = repair_clock(
            st.values[:, 0],
            tick_s=rig.log.seconds_per_tick,
            wrap=rig.log.time_wrap,
            values=others,
            file_index=st.file_idx,
        )
        for row, reason in cr.reject_rows:
            _rej_row(rej, files, st, row, reason)
        for b in cr.boundaries:  # first_row: a row of st before the compaction
            b["file"] = files[int(st.file_idx[b["first_row"]])][0]
            b["line_number"] = int(st.line[b["first_row"]])
        st2 = st.compact(cr.keep)
        # a sample clock advances by roughly equal steps; random numbers do not
        if cr.segment.size > 20:
            same = cr.segment[1:] == cr.segment[:-1]
            d = np.diff(cr.t_raw_s)
            if not same.all():
                d = d[same]
            if d.size > 20:
                med = float(np.median(d))
                irregular = float(np.mean((d <= 0) | (d > 10 * med) | (d < 0.1 * med)))
                n_seg = int(cr.segment.max()) + 1
                # a wrap every 2**32 us and a few resets: backward steps are rare
                n_back = len(cr.wraps) + n_seg - 1
                if irregular > 0.25 or n_back > max(5, cr.segment.size // 100):
                    raise DataError(
                        f"column {rig.log.time_column!r} does not look like a sample clock "
                        f"({irregular:.0%} of steps irregular, {n_back} backward steps in "
                        f"{cr.segment.size} samples)",
                        path=files[st.files[0]][0],
                    )
        return st2, cr

    if "pq" in groups:
        st, cr = clock(stream(groups["pq"]))
        t, _ = place_segments(cr.segment, cr.t_raw_s, cr.median_step_s)
        cp = st.values[:, st.cols.index(pc)]
        cq = st.values[:, st.cols.index(qc)]
        p, clip_p, zp, zp_se = calibrate(cp, t, rig.channels.pressure, "pressure")
        Q, clip_q, zq, zq_se = calibrate(cq, t, rig.channels.flow, "flow")
        seg = cr.segment
        trig_t = None
        if trig and trig in st.cols:
            trig_t = (t, st.values[:, st.cols.index(trig)].copy())
        # from here on only the rows' sources are needed: the counts and byte spans
        # are freed (memory: the output arrays plus file and line per row)
        del cp, cq
        st = _Stream(st.files, st.cols, np.empty((0, 0)), st.file_idx, st.line, np.empty((0, 2)))
        cr.keep = cr.t_raw_s = None
        grid, segs, wraps, gaps, sync = st, cr.boundaries, len(cr.wraps), cr.gaps, "single stream"
    else:
        sp, crp = clock(stream(groups["p"]))
        sq, crq = clock(stream(groups["q"]))
        nsp, nsq = int(crp.segment.max()) + 1, int(crq.segment.max()) + 1
        if nsp != nsq:
            raise DataError(
                f"pressure logs have {nsp} clock segment(s), flow logs {nsq}: "
                "cannot align them on one clock",
                path=files[sq.files[0]][0],
            )
        # calibrate each stream on its own time axis (baseline window)
        tp_axis, _ = place_segments(crp.segment, crp.t_raw_s, crp.median_step_s)
        tq_axis, _ = place_segments(crq.segment, crq.t_raw_s, crq.median_step_s)
        p_all, clip_p_all, zp, zp_se = calibrate(
            sp.values[:, sp.cols.index(pc)], tp_axis, rig.channels.pressure, "pressure"
        )
        q_all, clip_q_all, zq, zq_se = calibrate(
            sq.values[:, sq.cols.index(qc)], tq_axis, rig.channels.flow, "flow"
        )
        if sp.values.shape[0] >= sq.values.shape[0]:
            inside, Q, clip_q = align(
                crp.segment, crp.t_raw_s, crq.segment, crq.t_raw_s, q_all, clip_q_all
            )
            grid, cr, p, clip_p = sp, crp, p_all, clip_p_all
            sync = "flow interpolated onto pressure samples"
        else:
            inside, p, clip_p = align(
                crq.segment, crq.t_raw_s, crp.segment, crp.t_raw_s, p_all, clip_p_all
            )
            grid, cr, Q, clip_q = sq, crq, q_all, clip_q_all
            sync = "pressure interpolated onto flow samples"
        for i in np.flatnonzero(~inside):
            _rej_row(rej, files, grid, i, "outside the other channel's time span")
        sel = inside
        if not sel.any():
            raise DataError(
                "pressure and flow logs do not overlap in time", path=files[grid.files[0]][0]
            )
        seg = cr.segment[sel]
        traw = cr.t_raw_s[sel]
        t, offsets = place_segments(seg, traw, cr.median_step_s)
        p, Q, clip_p, clip_q = p[sel], Q[sel], clip_p[sel], clip_q[sel]
        grid = grid.take(sel)
        trig_t = None
        if trig:
            for s_, c_ in ((sp, crp), (sq, crq)):
                if trig in s_.cols:
                    # trigger times on the grid's time axis via the segment offsets
                    tt = c_.t_raw_s + offsets[np.minimum(c_.segment, offsets.size - 1)]
                    trig_t = (tt, s_.values[:, s_.cols.index(trig)])
                    break
        segs = cr.boundaries
        wraps = len(crp.wraps) + len(crq.wraps)
        gaps = cr.gaps

    tick(1)
    trigger_times = None
    if rig.trigger is not None:
        if trig_t is None:
            raise DataError(
                f"no log has the trigger column {trig!r} named in the rig", path=files[0][0]
            )
        tt, level = trig_t
        thr = rig.trigger.threshold
        if thr is None:
            lo, hi = np.nanmin(level), np.nanmax(level)
            thr = 0.5 * (lo + hi) if hi > lo else np.inf
        high = level > thr
        edges = np.flatnonzero(~high[:-1] & high[1:]) + 1
        trigger_times = tt[edges]
    t0 = trigger_times[0] if trigger_times is not None and trigger_times.size else t[0]
    t -= t0  # t is this function's own array (place_segments)
    if trigger_times is not None:
        trigger_times = trigger_times - t0
    # sort rejected by file then line number
    order = sorted(
        range(len(rej["line_number"])), key=lambda i: (rej["file"][i], rej["line_number"][i])
    )
    rej = {k: [v[i] for i in order] for k, v in rej.items()}
    seg_info = []
    for b in segs:
        k = b["segment"]
        # seg is non-decreasing (segments follow one another): segment k is seg[lo:hi]
        lo, hi = (int(np.searchsorted(seg, k, side=x)) for x in ("left", "right"))
        if hi == lo:
            continue
        seg_info.append(
            {
                "segment": k,
                "kind": b["kind"],
                "file": b["file"],
                "first_line": b["line_number"],
                "first_index": lo,
                "n": hi - lo,
                "t_start": float(t[lo]),
                "t_end": float(t[hi - 1]),
                "raw_first": b["raw_first"],
            }
        )
    tick(1)
    if not np.all(t[1:] > t[:-1]):  # pragma: no cover - guaranteed by clock repair
        raise DataError("internal: time is not strictly increasing after repair")
    return IngestResult(
        t=t,
        p=p,
        Q=Q,
        clipped_p=clip_p,
        clipped_Q=clip_q,
        segment=seg,
        source_file=grid.file_idx,
        source_line=grid.line,
        rejected=rej,
        files=[f for f, _ in files],
        segments=seg_info,
        trigger_times=trigger_times,
        zero_p=zp,
        zero_Q=zq,
        zero_p_se=zp_se,
        zero_Q_se=zq_se,
        n_lines=sum(pl.n_lines for pl in parsed),
        wraps=wraps,
        gaps=gaps,
        sync=sync,
    )
