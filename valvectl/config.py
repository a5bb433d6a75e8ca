"""Typed, validated configuration from TOML.

TOML files are parsed as data (``tomllib``) into frozen dataclasses. Unknown
keys, wrong types and missing required keys are rejected with the file and the
dotted key in the message (:class:`valvectl.errors.ConfigError`, exit 2).

Units live in field names (``r_o_mm``, ``E_Pa``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from valvectl.errors import ConfigError

T = TypeVar("T")


def load_toml(path: str | os.PathLike) -> dict[str, Any]:
    p = Path(path)
    if not p.exists():
        raise ConfigError("config file not found", path=p)
    if p.is_dir():
        raise ConfigError("is a folder, expected a TOML file", path=p)
    try:
        text = p.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError("not a text (UTF-8) TOML file", path=p) from None
    # a UTF-8 byte-order mark (Windows editors write one) is not TOML but harmless
    text = text.removeprefix("\ufeff")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"invalid TOML: {exc}", path=p) from None
    except RecursionError:  # tables/arrays nested thousands deep: no config of ours
        raise ConfigError("invalid TOML: nested too deep", path=p) from None


def _type_ok(value: Any, tp: Any) -> tuple[bool, Any]:
    """Check/coerce ``value`` against annotation ``tp``; returns (ok, value)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(tp):
            ok, v = _type_ok(value, arg)
            if ok:
                return True, v
        return False, value
    if origin is typing.Literal:
        return value in typing.get_args(tp), value
    if tp is type(None):
        return value is None, value
    if tp is float:
        if isinstance(value, bool):
            return False, value
        if isinstance(value, int | float):
            return math.isfinite(float(value)), float(value)
        return False, value
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool), value
    if tp is bool:
        return isinstance(value, bool), value
    if tp is str:
        return isinstance(value, str), value
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            return False, value
        (arg, *_) = typing.get_args(tp) or (Any,)
        out = []
        for x in value:
            ok, v = _type_ok(x, arg)
            if not ok:
                return False, value
            out.append(v)
        return True, tuple(out) if origin is tuple else out
    if tp is Any:
        return True, value
    return isinstance(value, tp), value


def _describe(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in typing.get_args(tp))
    if origin is typing.Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if tp is type(None):
        return "omitted"
    if origin in (tuple, list):  # TOML's word for [a, b, ...]
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        return "an array" + (f" of {_describe(args[0])}" if args and args[0] is not Any else "")
    return getattr(tp, "__name__", str(tp))


def from_mapping(
    cls: type[T], data: Any, *, path: str | os.PathLike | None = None, section: str = ""
) -> T:
    """Build dataclass ``cls`` from ``data``; nested dataclass fields recurse.

    Each dataclass may define ``_validate(self) -> None`` raising ``ValueError``
    with a message for cross-field checks; that message is reported with the key.
    """
    where = section or "(top level)"
    if not isinstance(data, dict):
        raise ConfigError(f"[{where}] must be a table", path=path, where=None)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        key = f"{section}.{unknown[0]}" if section else unknown[0]
        raise ConfigError(f"unknown key '{key}' (allowed: {', '.join(sorted(fields))})", path=path)
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        key = f"{section}.{name}" if section else name
        tp = hints[name]
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"missing required key '{key}'", path=path)
            continue
        value = data[name]
        if dataclasses.is_dataclass(tp):
            kwargs[name] = from_mapping(tp, value, path=path, section=key)
            continue
        ok, coerced = _type_ok(value, tp)
        if not ok:
            raise ConfigError(f"key '{key}' = {value!r}: expected {_describe(tp)}", path=path)
        kwargs[name] = coerced
    obj = cls(**kwargs)
    validate = getattr(obj, "_validate", None)
    if validate is not None:
        try:
            validate()
        except ValueError as exc:
            raise ConfigError(f"[{where}] {exc}", path=path) from None
    return obj


def load(cls: type[T], path: str | os.PathLike) -> T:
    """Load TOML file ``path`` into dataclass ``cls``."""
    return from_mapping(cls, load_toml(path), path=path)


# --------------------------------------------------------------------------- cone
#: physically meaningful ranges (a value outside is a typo or a unit error, and would
#: under/overflow the derived omega, p_s, ... in float64): 1 nm .. 1 km, 1 mPa .. 10 TPa
#: (diamond is ~1 TPa), 1 mg/m^3 .. 1000 t/m^3
_LENGTH_MM = (1e-6, 1e6)
_MODULUS_PA = (1e-3, 1e13)
_DENSITY = (1e-6, 1e6)


def _in_range(key: str, value: float, lo: float, hi: float) -> None:
    if not lo <= value <= hi:
        raise ValueError(f"{key} must be in [{lo:g}, {hi:g}] (got {value:g})")


@dataclasses.dataclass(frozen=True)
class Geometry:
    r_o_mm: float
    r_b_mm: float
    alpha_deg: float
    length_mm: float
    thickness_mm: float
    mode_n: int = 3
    rigid: bool = False

    def _validate(self) -> None:
        for k in ("r_o_mm", "r_b_mm", "length_mm", "thickness_mm"):
            _in_range(k, getattr(self, k), *_LENGTH_MM)
        if not self.r_o_mm < self.r_b_mm:
            raise ValueError(f"r_o_mm ({self.r_o_mm}) must be smaller than r_b_mm ({self.r_b_mm})")
        if not 0 < self.alpha_deg < 90:
            raise ValueError(f"alpha_deg must be in (0, 90) (got {self.alpha_deg})")
        if not 1 <= self.mode_n <= 1000:
            raise ValueError(f"mode_n must be in [1, 1000] (got {self.mode_n})")


@dataclasses.dataclass(frozen=True)
class Material:
    E_Pa: float
    nu: float = 0.5

    def _validate(self) -> None:
        _in_range("E_Pa", self.E_Pa, *_MODULUS_PA)
        if not -1 < self.nu <= 0.5:
            raise ValueError(f"nu must be in (-1, 0.5] (got {self.nu})")


@dataclasses.dataclass(frozen=True)
class Fluid:
    rho_kg_m3: float = 1000.0

    def _validate(self) -> None:
        _in_range("rho_kg_m3", self.rho_kg_m3, *_DENSITY)


@dataclasses.dataclass(frozen=True)
class Cone:
    """A cone file (contract: ``[geometry]``, ``[material]``, ``[fluid]``)."""

    geometry: Geometry
    material: Material
    fluid: Fluid = dataclasses.field(default_factory=Fluid)


def load_cone(path: str | os.PathLike) -> Cone:
    return load(Cone, path)
