"""Process-wide settings the application layer makes for a long run (never the
numerical core: a library user's process is theirs to tune)."""

from __future__ import annotations


def keep_freed_memory() -> bool:
    """glibc: keep freed large blocks in the process for reuse (returns whether it applied).

    Each of the ~100 cv2/numpy calls per frame returns a fresh ROI-sized temporary
    (0.6 MB as float32 at 391x391). With glibc's defaults such blocks are mmap'ed and
    returned to the kernel when freed, so every one is page-faulted and zeroed by the
    kernel again: ~900 page faults per frame on the 391x391 ROI (the segmenter alone, no
    learning thread: 1.2 M faults and 1.5 s of system time over 1,200 frames, against
    0.07 M and 0.2 s with this setting), ~100 per frame at 176x175 (a whole 3,000-frame
    run: 317 k -> 16 k faults). Raising the mmap threshold to 32 MB (glibc's maximum on
    64-bit) and the trim threshold to 256 MB keeps the blocks on the heap; the results
    are the same bits (valvectl.app.video and valvectl.app.identify call it before
    analysing). A process-wide setting for the rest of the process (it also stops
    glibc's dynamic threshold; up to 256 MB of freed heap then stays with the process
    instead of going back to the system); a no-op outside glibc (``mallopt`` missing, or
    returning 0)."""
    import sys

    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3
    ok = mallopt(m_mmap_threshold, 32 << 20)
    return bool(ok and mallopt(m_trim_threshold, 256 << 20))
