"""Per-frame quality flags of the orifice measurement: CF attributes and warnings.

Each analysed frame gets a ``uint16`` of bit flags (``VideoAnalysis.quality``, written as
``/video/quality``); 0 = nothing suspicious. Bits 1-128 are set by
:class:`valvectl.video.segment.Segmenter` (``FLAG_*`` there; ``uint8`` before the area
uncertainty: the same values), bit 256 (:data:`FLAG_AREA_UNCERTAIN`) by
:func:`flag_uncertain` from the predicted area uncertainty
(:mod:`valvectl.video.uncertainty`); :func:`warnings` turns them into one message per
reason naming the frames, for the caller's ``Reporter.warn``.
"""

from __future__ import annotations

import numpy as np

from valvectl.video.segment import (
    FLAG_FRAME_EDGE,
    FLAG_GLARE,
    FLAG_LEVEL_EXTRAPOLATED,
    FLAG_LOW_CONTRAST,
    FLAG_OBJECT,
    FLAG_REJECTED,
    FLAG_ROI_EDGE,
    FLAG_SATURATED,
)
from valvectl.video.segment import FLAG_NAMES as SEGMENT_FLAG_NAMES

#: the predicted relative area uncertainty sd(S) / S exceeds ``--max-area-sd``
FLAG_AREA_UNCERTAIN = 256
#: every bit of /video/quality and its CF meaning
FLAG_NAMES = {**SEGMENT_FLAG_NAMES, FLAG_AREA_UNCERTAIN: "area_uncertain"}
#: dtype of /video/quality
QUALITY_DTYPE = np.uint16

WHY = {
    FLAG_FRAME_EDGE: "the orifice touches the frame's edge (cut: its area is too small)",
    FLAG_ROI_EDGE: "the orifice reaches the ROI's edge or the rim of the region it may "
    "grow into (it moved or grew out of it: area cut)",
    FLAG_SATURATED: "saturated pixels at the orifice (the coverage model needs unclipped "
    "grey levels)",
    FLAG_GLARE: "glare at the orifice edge (shell far brighter than around it, or pixels "
    "beyond the orifice level)",
    FLAG_LOW_CONTRAST: "low orifice/shell contrast on part of the edge",
    FLAG_REJECTED: "many separate bright/dark spots rejected near the orifice",
    FLAG_LEVEL_EXTRAPOLATED: "orifice level extrapolated (a slit without core while the "
    "backlight and the shell drift apart)",
    FLAG_OBJECT: "tracers or bubbles on the orifice edge (their pixels take the previous "
    "frame's coverage: the area there is a guess)",
    FLAG_AREA_UNCERTAIN: "predicted area uncertainty /video/area_sd above --max-area-sd "
    "of the area (noise, shell texture or glare hidden under a slit, faint edge: the "
    "error grows like edge length / area)",
}


#: flags of the scene around the edge (not of the frame's own orifice): the reference frame
#: takes them from its neighbour too (:func:`with_reference_flags`)
SCENE_FLAGS = FLAG_SATURATED | FLAG_GLARE | FLAG_LOW_CONTRAST


def with_reference_flags(frame: np.ndarray, quality: np.ndarray, reference_frame: int):
    """``quality`` with the reference frame's :data:`SCENE_FLAGS` or-ed with those of the
    next analysed frame (the previous one if it is the last).

    The reference is measured with the initial shell model (a plane through the shell it
    shows); the next frame is the first one measured with the shell learned from the
    reference itself, which shows a glare spot or clipping beside the edge that the
    initial model smooths over: the scene is the same one frame later (battery
    ``glare_saturating``: the reference was the only unflagged frame, +3 % off)."""
    q = np.array(quality, QUALITY_DTYPE)
    hit = np.flatnonzero(np.asarray(frame) == reference_frame)
    if q.size < 2 or not hit.size:
        return q
    i = int(hit[0])
    j = i + 1 if i + 1 < q.size else i - 1
    q[i] |= q[j] & SCENE_FLAGS
    return q


def cf_attrs() -> dict:
    """CF attributes of ``/video/quality`` (bit flags: ``flag_masks``)."""
    bits = sorted(FLAG_NAMES)
    return {
        "flag_masks": np.asarray(bits, QUALITY_DTYPE),
        "flag_meanings": " ".join(FLAG_NAMES[b] for b in bits),
        "description": "per-frame quality bit flags (0 = none); "
        + "; ".join(f"{b}: {WHY[b]}" for b in bits),
    }


def _ranges(frames: np.ndarray, limit: int = 6) -> str:
    """'3-7, 10, 12-20, ...' of sorted frame numbers."""
    out, start, prev = [], None, None
    for f in frames.tolist():
        if start is None:
            start = prev = f
        elif f == prev + 1:
            prev = f
        else:
            out.append((start, prev))
            start = prev = f
    if start is not None:
        out.append((start, prev))
    txt = [f"{a}" if a == b else f"{a}-{b}" for a, b in out[:limit]]
    if len(out) > limit:
        txt.append(f"... ({len(out) - limit} more ranges)")
    return ", ".join(txt)


def warnings(frame: np.ndarray, quality: np.ndarray, max_area_sd: float | None = None) -> list[str]:
    """One message per flag that is set on any frame: the reason, how many frames, which
    (``max_area_sd``, a fraction: the threshold named in the area_uncertain message)."""
    q = np.asarray(quality).astype(QUALITY_DTYPE)
    msgs = []
    for b in sorted(FLAG_NAMES):
        hit = (q & b) != 0
        if hit.any():
            why = WHY[b]
            if b == FLAG_AREA_UNCERTAIN and max_area_sd is not None and np.isfinite(max_area_sd):
                why = why.replace("--max-area-sd", f"--max-area-sd ({100 * max_area_sd:g} %)")
            msgs.append(
                f"{int(hit.sum())} of {q.size} frames flagged ({FLAG_NAMES[b]}): "
                f"{why}; frames {_ranges(np.asarray(frame)[hit])} "
                "(/video/quality)"
            )
    return msgs


def flag_uncertain(
    quality: np.ndarray, area: np.ndarray, area_sd: np.ndarray, max_rel: float
) -> np.ndarray:
    """``quality`` (as :data:`QUALITY_DTYPE`) with :data:`FLAG_AREA_UNCERTAIN` on the
    frames with ``area_sd > max_rel * area`` (NaN sd: closed or unreadable frames, not
    flagged; a positive sd on a zero area is)."""
    q = np.asarray(quality).astype(QUALITY_DTYPE)
    a = np.asarray(area, float)
    sd = np.asarray(area_sd, float)
    if sd.shape != q.shape or not np.isfinite(max_rel):
        return q
    with np.errstate(invalid="ignore"):
        hit = np.isfinite(sd) & (sd > max_rel * np.abs(np.nan_to_num(a)))
    q[hit] |= FLAG_AREA_UNCERTAIN
    return q
