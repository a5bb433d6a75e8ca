"""Provenance record attached to every output (contract: root attributes)."""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import shlex
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any


def _version() -> str:
    import valvectl

    return valvectl.__version__


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file (a folder: of its sorted file names and contents)."""
    h = hashlib.sha256()
    p = os.fspath(path)
    if os.path.isdir(p):
        for name in sorted(os.listdir(p)):
            fp = os.path.join(p, name)
            if os.path.isfile(fp):
                h.update(name.encode())
                h.update(sha256_file(fp, chunk).encode())
        return h.hexdigest()
    with open(p, "rb") as fh:
        while True:
            b = fh.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def _jsonable(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and (obj != obj or obj in (float("inf"), float("-inf"))):
        return str(obj)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if hasattr(obj, "__dataclass_fields__"):
        from dataclasses import asdict

        return _jsonable(asdict(obj))
    return obj


def to_json(obj: Any, **kw) -> str:
    return json.dumps(_jsonable(obj), sort_keys=True, **kw)


@dataclass
class Provenance:
    """What produced an output: version, command line, config, inputs."""

    config: Mapping[str, Any] = field(default_factory=dict)
    inputs: list[dict[str, str]] = field(default_factory=list)
    command: str = field(default_factory=lambda: shlex.join(["valvectl", *sys.argv[1:]]))
    created_utc: str = field(
        default_factory=lambda: _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    )
    version: str = field(default_factory=_version)

    @classmethod
    def build(
        cls, config: Mapping[str, Any] | None = None, inputs: Iterable[str | os.PathLike] = ()
    ) -> Provenance:
        return cls(
            config=dict(config or {}),
            inputs=[{"path": os.fspath(p), "sha256": sha256_file(p)} for p in inputs],
        )

    def attrs(self) -> dict[str, str]:
        """Root attributes per the contract."""
        return {
            "valvectl_version": self.version,
            "command": self.command,
            "created_utc": self.created_utc,
            "inputs": to_json(self.inputs),
            "config": to_json(self.config),
        }
