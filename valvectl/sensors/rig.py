"""Rig files (TOML): log format, channel calibration and the optional camera trigger.

The contract's shape (``[log]``, ``[channels.pressure]``, ``[channels.flow]``,
``[trigger]``) becomes frozen dataclasses through :func:`valvectl.config.from_mapping`;
an unknown key, a wrong type or an unknown unit is a :class:`ConfigError` (exit 2)
naming the file and the dotted key.

Additions to the contract (all optional, defaults keep the contract's meaning):

- ``[log] columns = [...]``: column names for logs written without a header line;
- ``[channels.*] unit``: the unit the ``sensitivity`` (and a numeric ``zero``) refer
  to: pressure ``Pa`` (default) | ``kPa`` | ``mbar`` | ``mmHg`` | ``psi`` | ``cmH2O``;
  flow ``mL/s`` (default) | ``mL/min`` | ``L/min`` | ``L/s``. Output is always Pa and mL/s.
- ``[trigger] threshold``: level separating low/high (default: midway between the
  lowest and highest value in the log).
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any, Literal

from valvectl.config import from_mapping, load_toml
from valvectl.errors import ConfigError

#: factor from the channel unit to the output unit (Pa, mL/s)
PRESSURE_UNITS = {
    "Pa": 1.0,
    "kPa": 1000.0,
    "mbar": 100.0,
    "mmHg": 133.322387415,
    "psi": 6894.757293168,
    "cmH2O": 98.0665,
}
FLOW_UNITS = {"mL/s": 1.0, "mL/min": 1.0 / 60.0, "L/min": 1000.0 / 60.0, "L/s": 1000.0}
TIME_UNITS = {"us": 1e-6, "ms": 1e-3, "s": 1.0}
DELIMITERS = {",": ",", ";": ";", "\t": "\t", "tab": "\t", " ": " ", "space": " ", "|": "|"}


@dataclasses.dataclass(frozen=True)
class LogFormat:
    time_column: str
    time_unit: Literal["us", "ms", "s"] = "us"
    time_wrap: int | None = None
    delimiter: str = ","
    columns: tuple[str, ...] | None = None

    def _validate(self) -> None:
        if self.delimiter not in DELIMITERS:
            raise ValueError(
                f"delimiter {self.delimiter!r} not supported (use ',' ';' '\\t' (or 'tab') ' ' '|')"
            )
        if self.time_wrap is not None and self.time_wrap <= 0:
            raise ValueError(f"time_wrap must be > 0 (got {self.time_wrap})")
        if self.columns is not None:
            if len(set(self.columns)) != len(self.columns):
                raise ValueError("columns contains a repeated name")
            if self.time_column not in self.columns:
                raise ValueError(f"time_column {self.time_column!r} is not in columns")

    @property
    def sep(self) -> str:
        return DELIMITERS[self.delimiter]

    @property
    def seconds_per_tick(self) -> float:
        return TIME_UNITS[self.time_unit]


@dataclasses.dataclass(frozen=True)
class Channel:
    column: str
    sensitivity: float
    adc_bits: int = 12
    vref: float = 3.3
    gain: float = 1.0
    offset_v: float = 0.0
    zero: float | Literal["baseline"] = 0.0
    baseline_s: float = 1.0
    unit: str = ""

    def _validate(self) -> None:
        if not 1 <= self.adc_bits <= 32:
            raise ValueError(f"adc_bits must be in 1..32 (got {self.adc_bits})")
        for k in ("vref", "gain"):
            if getattr(self, k) <= 0:
                raise ValueError(f"{k} must be > 0 (got {getattr(self, k)})")
        if self.sensitivity == 0:
            raise ValueError("sensitivity must not be 0")
        if self.baseline_s <= 0:
            raise ValueError(f"baseline_s must be > 0 (got {self.baseline_s})")
        nums = {
            k: getattr(self, k) for k in ("vref", "gain", "sensitivity", "offset_v", "baseline_s")
        }
        if not isinstance(self.zero, str):
            nums["zero"] = self.zero
        for k, v in nums.items():
            if not math.isfinite(v):
                raise ValueError(f"{k} must be a finite number (got {v})")
        # the calibrated range must stay far from float overflow (1e100: no physical
        # pressure or flow comes close, and squares in the fits stay finite)
        span = max(abs(self.vref - self.offset_v), abs(self.offset_v))
        if not span / self.gain / abs(self.sensitivity) < 1e100:
            raise ValueError(
                "vref, offset_v, gain and sensitivity give a calibrated range "
                "beyond 1e100: check the units"
            )

    @property
    def full_scale(self) -> int:
        return 2**self.adc_bits - 1


@dataclasses.dataclass(frozen=True)
class Channels:
    pressure: Channel
    flow: Channel


@dataclasses.dataclass(frozen=True)
class Trigger:
    column: str
    threshold: float | None = None


@dataclasses.dataclass(frozen=True)
class Rig:
    """A rig file. ``channels.pressure`` -> /sensors/p (Pa), ``channels.flow`` -> Q (mL/s)."""

    log: LogFormat
    channels: Channels
    trigger: Trigger | None = None
    source: str = ""

    def columns_needed(self) -> list[str]:
        cols = [self.log.time_column, self.channels.pressure.column, self.channels.flow.column]
        if self.trigger is not None:
            cols.append(self.trigger.column)
        return cols

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def rig_from_mapping(data: Any, *, path: str | os.PathLike | None = None) -> Rig:
    """Validate a parsed rig mapping (unknown keys/units -> ConfigError with file + key)."""
    if not isinstance(data, dict):
        raise ConfigError("rig file must be a table", path=path)
    data = dict(data)
    unknown = sorted(set(data) - {"log", "channels", "trigger"})
    if unknown:
        raise ConfigError(
            f"unknown key '{unknown[0]}' (allowed: channels, log, trigger)", path=path
        )
    for req in ("log", "channels"):
        if req not in data:
            raise ConfigError(f"missing required table [{req}]", path=path)
    trig_raw = data.pop("trigger", None)
    lg = data["log"]
    if isinstance(lg, dict) and "time_unit" in lg and lg["time_unit"] not in TIME_UNITS:
        raise ConfigError(
            f"unknown unit {lg['time_unit']!r} for key 'log.time_unit' "
            f"(allowed: {', '.join(TIME_UNITS)})",
            path=path,
        )
    log = from_mapping(LogFormat, data["log"], path=path, section="log")
    channels = from_mapping(Channels, data["channels"], path=path, section="channels")
    for name, table, default in (("pressure", PRESSURE_UNITS, "Pa"), ("flow", FLOW_UNITS, "mL/s")):
        ch = getattr(channels, name)
        if ch.unit == "":
            channels = dataclasses.replace(
                channels, **{name: dataclasses.replace(ch, unit=default)}
            )
        elif ch.unit not in table:
            raise ConfigError(
                f"unknown unit '{ch.unit}' for key 'channels.{name}.unit' "
                f"(allowed: {', '.join(table)})",
                path=path,
            )
    trigger = None
    if trig_raw is not None:
        trigger = from_mapping(Trigger, trig_raw, path=path, section="trigger")
    cols = [log.time_column, channels.pressure.column, channels.flow.column]
    if trigger is not None:
        cols.append(trigger.column)
    if len(set(cols)) != len(cols):
        raise ConfigError(f"columns must be distinct (got {', '.join(cols)})", path=path)
    if log.columns is not None:
        missing = [c for c in cols if c not in log.columns]
        if missing:
            raise ConfigError(f"key 'log.columns' lacks {', '.join(missing)}", path=path)
    return Rig(
        log=log, channels=channels, trigger=trigger, source="" if path is None else os.fspath(path)
    )


def load_rig(path: str | os.PathLike) -> Rig:
    """Load and validate a rig TOML file."""
    return rig_from_mapping(load_toml(path), path=path)
