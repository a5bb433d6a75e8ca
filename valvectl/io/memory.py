"""How much memory a run may use: the available memory (``/proc/meminfo``) and the
fraction of it one result or one read may take."""

from __future__ import annotations

import os

#: a result held in memory (and copied while written), or one dataset read, may take at
#: most this part of the available memory
MEMORY_FRACTION = 0.5
#: assumed when the available memory cannot be read
UNKNOWN_MEMORY = 16 * 2**30


def available_memory() -> int | None:
    """Bytes of memory available now (Linux MemAvailable, else physical), or None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def memory_budget(fraction: float = MEMORY_FRACTION) -> int:
    """``fraction`` of the available memory (of UNKNOWN_MEMORY when unknown), bytes."""
    avail = available_memory()
    return int(fraction * (UNKNOWN_MEMORY if avail is None else avail))
