"""The analysis pipeline: frame source -> per-frame S(t), dS(t), status (pure, no files).

The orifice and the region of interest are found once, on the reference frame; every
frame is then cropped to the ROI and measured by :class:`~valvectl.video.segment.Segmenter`
(a few vectorised cv2 calls). Decoding runs in a background thread (OpenCV and numpy
release the GIL), so on two cores decoding and measuring overlap.
"""

from __future__ import annotations

import queue
import threading
from collections import Counter, deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from valvectl.errors import DataError
from valvectl.video import roi as roi_mod
from valvectl.video.area import DS_SMOOTH_PX, symmetric_difference, union_box
from valvectl.video.closure import Closure, detect_closure
from valvectl.video.quality import flag_uncertain, with_reference_flags
from valvectl.video.segment import (
    LEARN_THREAD_MIN_PX,
    STATUS_CLOSED,
    STATUS_OK,
    STATUS_UNREADABLE,
    LevelModel,
    Segmenter,
    band_for_sigma,
    build_model,
    cut_by_frame_edge,
    edge_sigma,
)
from valvectl.video.uncertainty import DEFAULT_MAX_AREA_SD, SceneNoise, area_sd, scene_noise

STATUS_NAMES = {0: "ok", 1: "closed", 2: "unreadable"}


@dataclass
class AnalysisSetup:
    """What is fixed once: ROI, polarity, level model, reference coverage."""

    roi: tuple[int, int, int, int]
    polarity: str
    model: LevelModel
    reference_frame: int
    cov_ref: np.ndarray
    s_ref_px2: float
    centre: tuple[float, float]
    r_eq_px: float
    ref_bbox: tuple[int, int, int, int] | None = None
    #: the reference frame's noise and shell structure (the area's uncertainty)
    noise: SceneNoise | None = None


@dataclass
class VideoAnalysis:
    frame: np.ndarray  # (n,) 0-based positions in the file
    t: np.ndarray  # (n,) s
    area_px2: np.ndarray  # (n,) NaN = unreadable
    dS_px2: np.ndarray
    status: np.ndarray  # (n,) int8: 0 ok, 1 closed, 2 unreadable
    n_components: np.ndarray  # (n,) int16: separate openings (leak channels)
    reasons: dict[str, int]
    setup: AnalysisSetup
    fps: float
    closure: Closure = field(default_factory=Closure)
    #: position -> (crop, coverage, mask) of about ``keep_n`` evenly spaced frames
    kept: dict[int, tuple[np.ndarray, np.ndarray | None, np.ndarray | None]] = field(
        default_factory=dict, repr=False
    )
    #: why decoding stopped before the end of the selection (truncated file), or None
    decoding_stopped: str | None = None
    #: (n,) uint16 bit flags per frame: valvectl.video.segment.FLAG_* (1-128) and
    #: valvectl.video.quality.FLAG_AREA_UNCERTAIN (256)
    quality: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint16))
    #: (n,) standard uncertainty of area_px2 (px^2; NaN: closed or unreadable),
    #: valvectl.video.uncertainty
    area_sd_px2: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: frames whose area_sd_px2 / area_px2 exceeds this are flagged (FLAG_AREA_UNCERTAIN)
    max_area_sd: float = float("nan")

    @property
    def dS_over_S(self) -> np.ndarray:
        return self.dS_px2 / self.setup.s_ref_px2


def _prefetch(it: Iterator, depth: int = 8, batch: int = 16, crop: list | None = None) -> Iterator:
    """Run an iterator of ``(position, frame)`` in a background thread.

    Items cross the queue in batches of ``batch``: one thread hand-off per batch, not per
    frame (each hand-off wakes the other thread, and on a loaded machine the woken thread
    may hold the GIL while it waits for a CPU: a per-frame queue cost ~0.2 ms/frame of
    waiting there). ``crop = [None]`` may be set to ``((x, y, w, h), (H, W))`` by the
    consumer at any time: from then on the thread crops each ``H x W`` frame to the box (a
    C-contiguous copy, beside the measurement instead of in it). Yields
    ``(position, frame, cropped)``; frames queued before, or of another size, stay whole.
    """
    q: queue.Queue = queue.Queue(maxsize=depth)
    END = object()
    err: list[BaseException] = []
    stop = threading.Event()
    crop = [None] if crop is None else crop

    def work():
        buf, n = [], 0
        try:
            for item in it:
                if stop.is_set():
                    break
                box, fr = crop[0], item[1]
                if box is not None and fr.shape == box[1]:
                    x, y, w, h = box[0]
                    item = (item[0], np.ascontiguousarray(fr[y : y + h, x : x + w]), True)
                else:
                    item = (item[0], fr, False)
                buf.append(item)
                n += 1
                if len(buf) >= batch or n == 1:  # the first frame alone: the reference
                    q.put(buf)
                    buf = []
        except BaseException as exc:  # noqa: BLE001 - re-raised in the consumer
            err.append(exc)
        finally:
            if buf:
                q.put(buf)
            q.put(END)

    th = threading.Thread(target=work, daemon=True)
    th.start()
    try:
        while True:
            items = q.get()
            if items is END:
                break
            yield from items
    finally:
        stop.set()
        while th.is_alive():
            try:
                q.get_nowait()
            except queue.Empty:
                th.join(0.01)
    if err:
        raise err[0]


def setup_from_frame(
    frame: np.ndarray, *, reference_frame: int, roi=None, polarity: str = "auto", band_px: int = 3
) -> AnalysisSetup:
    """Detect the orifice in the reference frame and fix ROI, polarity and levels."""
    H, W = frame.shape
    user_roi = None if roi is None else roi_mod.clip_roi(roi, W, H)
    det = roi_mod.locate(frame, user_roi, polarity)
    if det is None:
        if user_roi is not None:
            ux, uy, uw, uh = user_roi
            side = cut_by_frame_edge(frame[uy : uy + uh, ux : ux + uw], polarity)
            where = "--roi's"
        else:
            side, where = cut_by_frame_edge(frame, polarity), "frame's"
        if side is not None:
            raise DataError(
                f"the orifice in the reference frame {reference_frame} is cut "
                f"by the {where} {side} edge: its area cannot be measured "
                "(record it whole, or give a --roi that contains it)"
            )
        raise DataError(
            f"no orifice found in the reference frame {reference_frame} "
            "(give --roi X,Y,W,H around it, --polarity, or another --reference)"
        )
    # edge band from the measured edge blur (at least band_px)
    box0 = user_roi or roi_mod.auto_roi(det, W, H, band_px=band_px)
    x, y, w, h = box0
    sigma = edge_sigma(
        frame[y : y + h, x : x + w],
        np.ascontiguousarray(det.mask[y : y + h, x : x + w]),
        det.polarity,
    )
    band = band_for_sigma(sigma, band_px)
    box = user_roi or roi_mod.auto_roi(det, W, H, band_px=band)
    x, y, w, h = box
    crop = frame[y : y + h, x : x + w]
    mask = np.ascontiguousarray(det.mask[y : y + h, x : x + w])
    model = build_model(
        crop,
        mask,
        band_px=band,
        polarity=det.polarity,
        frame_edges=(x == 0, y == 0, x + w == W, y + h == H),
        edge_sigma_px=sigma,
    )
    seg0 = Segmenter(model)
    try:
        res = seg0(crop)
    finally:
        seg0.close()
    if res.status != STATUS_OK or not res.area > 0:
        raise DataError(
            f"the reference frame {reference_frame} has no measurable orifice ({res.reason})"
        )
    return AnalysisSetup(
        roi=box,
        polarity=det.polarity,
        model=model,
        reference_frame=reference_frame,
        cov_ref=res.cov.copy(),
        s_ref_px2=res.area,
        centre=det.centre,
        r_eq_px=det.r_eq,
        ref_bbox=res.bbox,
        noise=scene_noise(crop, model),
    )


def analyze(
    source,
    *,
    start: int | None = None,
    stop: int | None = None,
    step: int = 1,
    roi=None,
    polarity: str = "auto",
    reference: int | None = None,
    band_px: int = 3,
    closed_frac: float = 0.1,
    on_frame: Callable[[int], None] | None = None,
    keep_n: int = 0,
    prefetch: bool = True,
    fps: float | None = None,
    max_area_sd: float = DEFAULT_MAX_AREA_SD,
) -> VideoAnalysis:
    """Measure every analysed frame of ``source`` (a :class:`FrameSource`).

    Parameters
    ----------
    start, stop, step : frames ``start:stop:step`` (0-based positions).
    roi : None (auto) or ``(x, y, w, h)`` px.
    polarity : ``"auto"``, ``"bright"`` (orifice brighter than the shell) or ``"dark"``.
    reference : position of the reference frame (default: the first analysed frame).
    fps : frames per second to use instead of the file's timestamps / rate.
    keep_n : keep (crop, coverage, mask) of about ``keep_n`` evenly spaced frames in
        ``result.kept`` (a decimating reservoir: the frame count need not be known).
    max_area_sd : frames whose predicted relative area uncertainty (``area_sd_px2 /
        area_px2``, :mod:`valvectl.video.uncertainty`) exceeds this are flagged
        (``FLAG_AREA_UNCERTAIN``); ``inf``: never.
    """
    start = 0 if start is None else start
    ref_pos = start if reference is None else reference
    ref_frame = None
    it = source.iter_frames(start, stop, step)
    crop: list = [None]
    it = _prefetch(it, crop=crop) if prefetch else ((p, f, False) for p, f in it)
    first = next(it, None)
    if first is None:
        raise DataError("no frames in the requested range", path=source.path)
    if first[0] == ref_pos:
        ref_frame = first[1]
    else:
        try:
            ref_frame = source.read(ref_pos)
        except (IndexError, ValueError) as exc:
            raise DataError(f"--reference {ref_pos}: {exc}") from None
    setup = setup_from_frame(
        ref_frame, reference_frame=ref_pos, roi=roi, polarity=polarity, band_px=band_px
    )
    seg = Segmenter(setup.model)
    crop[0] = (setup.roi, ref_frame.shape)  # the reader thread crops from now on
    import cv2

    n_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # small crops: OpenCV's worker threads cost more than they give
    try:
        res = _run(source, it, first, seg, setup, keep_n, on_frame, step, fps, closed_frac)
    finally:
        seg.close()
        cv2.setNumThreads(n_threads)
    res.max_area_sd = float(max_area_sd)
    res.quality = flag_uncertain(res.quality, res.area_px2, res.area_sd_px2, max_area_sd)
    return res


class _DSPool:
    """dS (:func:`symmetric_difference`) of frames in one worker thread, in order."""

    def __init__(self):
        self._ex = ThreadPoolExecutor(1, thread_name_prefix="valvectl-ds")
        self._pending: deque = deque()  # (index in the dS list, future)

    def submit(self, i: int, cov: np.ndarray, cov_ref: np.ndarray, box) -> None:
        self._pending.append((i, self._ex.submit(symmetric_difference, cov, cov_ref, bbox=box)))

    def join(self, dss: list, keep: int, failed: Callable) -> None:
        """Write the results into ``dss`` until at most ``keep`` are running;
        ``failed(i, exc)`` for one that raised."""
        while len(self._pending) > keep:
            i, fut = self._pending.popleft()
            try:
                dss[i] = fut.result()
            except Exception as exc:  # noqa: BLE001 - the frame is counted unreadable
                failed(i, exc)

    def close(self) -> None:
        self._ex.shutdown(wait=True)


def _run(source, it, first, seg, setup, keep_n, on_frame, step, fps, closed_frac):
    x, y, w, h = setup.roi
    cov_ref = setup.cov_ref
    ref_box = setup.ref_bbox
    # the dS blur's half-width (its kernel is 2 ceil(2 sigma) + 1 wide): beyond it the
    # blurred difference is exactly 0
    pad = int(np.ceil(2.0 * DS_SMOOTH_PX))
    frames, areas, dss, stats, ncs, quals, why, sds = [], [], [], [], [], [], [], []
    shape = cov_ref.shape
    reasons: Counter = Counter()
    kept: dict = {}
    stride, count = 1, 0

    def frames_iter():
        yield first
        try:
            yield from it
        except (DataError, OSError, ValueError, RuntimeError) as exc:
            # the reader failed mid-stream (truncated / corrupt file): keep what was
            # measured, say why the rest is missing
            reasons[
                f"decoding stopped after frame {frames[-1] if frames else '-'}: "
                f"{exc.__class__.__name__}: {exc}"
            ] += 0
            stopped.append(str(exc))

    stopped: list[str] = []
    d_closed = None
    # on large ROIs the open frames' dS runs in a worker thread (cv2 releases the GIL)
    # beside the next frame's measurement; r.cov is the segmenter's buffer, valid until
    # its next-but-one call, so frame j's dS is joined before frame j + 2 is measured
    ds_pool = _DSPool() if w * h >= LEARN_THREAD_MIN_PX else None

    def failed(i: int, exc: BaseException) -> None:  # frame i's dS failed: unreadable
        reasons[why[i]] -= 1
        if not reasons[why[i]]:
            del reasons[why[i]]
        why[i] = f"unreadable: {exc.__class__.__name__}"
        reasons[why[i]] += 1
        areas[i], dss[i], stats[i], ncs[i], quals[i] = np.nan, np.nan, STATUS_UNREADABLE, 0, 0
        sds[i] = np.nan

    # the previous frame's dS job may stay running only when that frame submitted one:
    # a frame that raised after the segmenter switched buffers submitted none, and the
    # next frame switches back to the buffer an older job may still be reading
    submitted = False
    try:
        for pos, fr, cropped in frames_iter():
            if ds_pool is not None:
                ds_pool.join(dss, 1 if submitted else 0, failed)
            submitted, job = False, None
            try:
                if fr.ndim != 2:
                    raise ValueError("frame is not 2-D grey")
                if not cropped:
                    fr = fr[y : y + h, x : x + w]
                r = seg(fr)
                if pos == setup.reference_frame:  # measured once: S_ref, dS = 0 exactly
                    r = replace(r, area=setup.s_ref_px2, cov=cov_ref, status=STATUS_OK, reason="ok")
                if r.cov is None:
                    d = np.nan
                elif r.status == STATUS_CLOSED:  # cov = 0: dS = sum |K * c_ref|, once
                    if d_closed is None:
                        box = union_box(r.bbox, ref_box, cov_ref.shape, pad)
                        d_closed = symmetric_difference(r.cov, cov_ref, bbox=box)
                    d = d_closed
                else:
                    box = union_box(r.bbox, ref_box, cov_ref.shape, pad)
                    if not box[2]:
                        d = 0.0
                    elif ds_pool is not None:
                        d = np.nan  # filled in by ds_pool.join
                        job = box  # submitted once the rest of the frame succeeded
                    else:
                        d = symmetric_difference(r.cov, cov_ref, bbox=box)
                a, st, reason, nc = r.area, r.status, r.reason, r.n_components
                q = r.flags
                sd = area_sd(r.edge, setup.noise, shape, r.mask) if st == STATUS_OK else np.nan
                if job is not None:  # last: an unreadable frame keeps its NaN dS
                    ds_pool.submit(len(dss), r.cov, cov_ref, job)
                    submitted = True
            except Exception as exc:  # noqa: BLE001 - a bad frame is counted, never a crash
                a, d, st, nc, reason = (
                    np.nan,
                    np.nan,
                    STATUS_UNREADABLE,
                    0,
                    f"unreadable: {exc.__class__.__name__}",
                )
                r, q, sd = None, 0, np.nan
            frames.append(pos)
            sds.append(sd)
            areas.append(a)
            dss.append(d)
            stats.append(st)
            ncs.append(nc)
            quals.append(q)
            why.append(reason)
            reasons[reason] += 1
            if keep_n and count % stride == 0 and r is not None:
                # copies: r.cov and r.mask are the segmenter's reused buffers
                kept[pos] = (
                    np.array(fr),
                    None if r.cov is None else r.cov.copy(),
                    None if r.mask is None else r.mask.copy(),
                )
                if len(kept) > 2 * keep_n:
                    stride *= 2
                    kept = {p: v for j, (p, v) in enumerate(sorted(kept.items())) if j % 2 == 0}
            count += 1
            if on_frame is not None:
                on_frame(1)
        if ds_pool is not None:
            ds_pool.join(dss, 0, failed)
    finally:
        if ds_pool is not None:
            ds_pool.close()
    frame = np.asarray(frames, np.int64)
    fps_user = fps
    t_all = None
    if fps_user is None and _cheap_timestamps(source):
        t_all = np.asarray(source.timestamps(), float)
    fps = (
        float(source.fps_nominal)
        if np.isfinite(source.fps_nominal) and source.fps_nominal > 0
        else float("nan")
    )
    if fps_user is not None:
        fps = float(fps_user)
    from valvectl.video.sources.base import FrameSource

    own_times = type(source).timestamps is not FrameSource.timestamps
    if t_all is not None and t_all.size > frame.max() and (own_times or np.isfinite(fps)):
        t = t_all[frame]
        dt = np.diff(t_all)
        if dt.size and np.median(dt) > 0:
            fps = float(1.0 / np.median(dt))
    else:
        t = (frame + source.first_frame_number) / (fps if np.isfinite(fps) else 1.0)
    area = np.asarray(areas, float)
    dS = np.asarray(dss, float)
    return VideoAnalysis(
        frame=frame,
        t=t,
        area_px2=area,
        dS_px2=dS,
        status=np.asarray(stats, np.int8),
        n_components=np.asarray(ncs, np.int16),
        reasons=dict(reasons),
        setup=setup,
        fps=fps,
        quality=with_reference_flags(frame, np.asarray(quals, np.uint16), setup.reference_frame),
        area_sd_px2=np.asarray(sds, float),
        closure=detect_closure(t, frame, area, dS, setup.s_ref_px2, closed_frac=closed_frac),
        kept=kept,
        decoding_stopped=stopped[0] if stopped else None,
    )


def _cheap_timestamps(source) -> bool:
    """Timestamps without a second decoding pass (known frame count)."""
    return source.n_frames_if_known is not None or source.format in (
        "cine",
        "tiff",
        "folder",
        "array",
    )
