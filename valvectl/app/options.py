"""Parsers of the option-value syntaxes shared by the commands and the scene files:
lists ``0.3,0.31`` or linspaces ``START:STOP:N``, durations in tau (``40pi``), time
windows ``T0:T1``. Each raises :class:`~valvectl.errors.ConfigError` naming the option."""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING

from valvectl.errors import ConfigError

if TYPE_CHECKING:
    import numpy as np

#: a START:STOP:N list longer than this is a typo, not a sweep (N float64 in memory)
MAX_LIST_ITEMS = 1_000_000


def parse_float_list(text: str, *, option: str) -> np.ndarray:
    """``"0.3,0.31"`` or ``"START:STOP:N"`` (a linspace: N points, endpoints included)."""
    import numpy as np  # here: the CLI imports this module at start-up

    text = text.strip()
    if not text:
        raise ConfigError(
            f"option {option} is empty: expected a comma list (0.3,0.31) or START:STOP:N"
        )
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ValueError
            a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1:
                raise ValueError
            if n > MAX_LIST_ITEMS:
                raise ConfigError(
                    f"option {option} = {text!r}: N = {n} points; expected "
                    f"at most {MAX_LIST_ITEMS:,}"
                )
            vals = np.linspace(a, b, n)
        else:
            items = text.split(",")
            if not all(x.strip() for x in items):
                raise ConfigError(
                    f"option {option} = {text!r}: empty item in the comma "
                    "list (expected e.g. 0.3,0.31)"
                )
            vals = np.array([float(x) for x in items], dtype=float)
    except ValueError:
        raise ConfigError(
            f"option {option} = {text!r}: expected a comma list (0.3,0.31) or START:STOP:N"
        ) from None
    if vals.size == 0 or not np.all(np.isfinite(vals)):
        raise ConfigError(f"option {option} = {text!r}: expected finite numbers")
    return vals


def parse_optional_list(text: str | None, *, option: str) -> np.ndarray | None:
    return None if text is None else parse_float_list(text, option=option)


def parse_tau(text: str, *, option: str = "--t-max") -> float:
    """``"125.6"``, ``"40pi"``, ``"40*pi"``, ``"pi"`` -> float (positive)."""
    t = text.strip().lower().replace(" ", "")
    m = re.fullmatch(r"([0-9.eE+-]*)\*?(pi)?", t)
    try:
        if m and m.group(2):
            v = (float(m.group(1)) if m.group(1) else 1.0) * math.pi
        else:
            v = float(t)
    except ValueError:
        raise ConfigError(f"option {option} = {text!r}: expected a number or e.g. 40pi") from None
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"option {option} = {text!r}: expected a positive number")
    return v


def parse_window(text: str | None, *, option: str = "--pulse-window"):
    """``"T0:T1"`` (seconds) -> (t0, t1); None stays None."""
    if text is None:
        return None
    try:
        t0, t1 = (float(v) for v in text.split(":"))
    except ValueError:
        raise ConfigError(f"option {option} = {text!r}: expected T0:T1 (seconds)") from None
    return t0, t1


def parse_dt(text: str | None) -> float | str | None:
    """``--dt``: a number (tau), or ``auto``; None stays None."""
    if text is None or text.strip().lower() == "auto":
        return None if text is None else "auto"
    try:
        return float(text)
    except ValueError:
        raise ConfigError(f"option --dt = {text!r}: expected a number (tau) or 'auto'") from None
