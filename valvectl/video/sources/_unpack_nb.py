"""Numba twins of the packed-pixel unpackers in :mod:`.cine` (imported only when a
packed file is decoded; ~10-20x the numpy versions, compiled once and cached).

Same bit order as the numpy versions: big-endian bit streams, most significant first.
"""

from __future__ import annotations

import numba
import numpy as np

import valvectl._numba_cache  # noqa: F401  (keyed cache folder; before any cache=True)


@numba.njit(cache=True, nogil=True)
def unpack_10bit(buf):  # pragma: no cover - compiled
    n = buf.size // 5
    out = np.empty(4 * n, np.uint16)
    for k in range(n):
        b0 = np.uint16(buf[5 * k])
        b1 = np.uint16(buf[5 * k + 1])
        b2 = np.uint16(buf[5 * k + 2])
        b3 = np.uint16(buf[5 * k + 3])
        b4 = np.uint16(buf[5 * k + 4])
        out[4 * k] = (b0 << 2) | (b1 >> 6)
        out[4 * k + 1] = ((b1 & 0x3F) << 4) | (b2 >> 4)
        out[4 * k + 2] = ((b2 & 0x0F) << 6) | (b3 >> 2)
        out[4 * k + 3] = ((b3 & 0x03) << 8) | b4
    return out


@numba.njit(cache=True, nogil=True)
def unpack_12bit(buf):  # pragma: no cover - compiled
    n = buf.size // 3
    out = np.empty(2 * n, np.uint16)
    for k in range(n):
        b0 = np.uint16(buf[3 * k])
        b1 = np.uint16(buf[3 * k + 1])
        b2 = np.uint16(buf[3 * k + 2])
        out[2 * k] = (b0 << 4) | (b1 >> 4)
        out[2 * k + 1] = ((b1 & 0x0F) << 8) | b2
    return out
