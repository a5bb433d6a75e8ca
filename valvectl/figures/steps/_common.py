"""Helpers shared by the steps: provenance, running another valvectl command in-process."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

from valvectl.provenance import Provenance, sha256_file, to_json


def scene_config(scene, ctx, step: str) -> dict:
    return {"scene": dataclasses.asdict(scene), "scene_file": str(ctx.scene_path),
            "step": step}


def provenance(scene, ctx, step: str, inputs: Sequence[str | os.PathLike] = ()) -> Provenance:
    """Provenance with the resolved scene as config and the scene file among the inputs."""
    return Provenance.build(scene_config(scene, ctx, step), [ctx.scene_path, *inputs])


def run_cli(args: Sequence[str]) -> None:
    """Run another ``valvectl`` command in this process (errors propagate as raised)."""
    import contextlib
    import io

    from valvectl.cli._common import STATE
    from valvectl.cli.app import app

    argv = (["--quiet"] if STATE.quiet else []) + [str(a) for a in args]
    # --quiet: the command's stdout (tables, --json-free summaries) is not needed here
    quiet = contextlib.redirect_stdout(io.StringIO()) if STATE.quiet else \
        contextlib.nullcontext()
    with quiet:
        app(args=argv, prog_name="valvectl", standalone_mode=False)


@contextlib.contextmanager
def wrapped_output(scene, ctx, step: str) -> Iterator[Path]:
    """Yield a temporary path for another command's ``--out``; on success add the scene's
    provenance (root attributes ``scene``, ``scene_file``, ``scene_sha256``, ``step``)
    and move it atomically onto ``ctx.out``."""
    import h5py

    from valvectl.io.atomic import atomic_path, refuse_overwriting

    with atomic_path(ctx.out) as tmp:
        tmp.unlink()  # the command creates it (itself atomically)
        yield tmp
        with h5py.File(tmp, "r+") as f:
            refuse_overwriting(ctx.out, [i["path"] for i in json.loads(f.attrs["inputs"])])
            set_scene_attrs(f, scene, ctx, step)


def scene_attrs(scene, ctx, step: str) -> dict:
    """The root attributes of :func:`set_scene_attrs` as a mapping, for a writer's
    ``root_attrs`` (written in the same atomic write)."""
    return {"scene": to_json(dataclasses.asdict(scene)), "scene_file": str(ctx.scene_path),
            "scene_sha256": sha256_file(ctx.scene_path), "step": step}


def set_scene_attrs(f, scene, ctx, step: str) -> None:
    """Root attributes every step output carries: ``scene`` (resolved, JSON),
    ``scene_file``, ``scene_sha256``, ``step``."""
    f.attrs["scene"] = to_json(dataclasses.asdict(scene))
    f.attrs["scene_file"] = str(ctx.scene_path)
    f.attrs["scene_sha256"] = sha256_file(ctx.scene_path)
    f.attrs["step"] = step


@contextlib.contextmanager
def step_output(scene, ctx, step: str, inputs: Sequence[str | os.PathLike] = ()):
    """``h5_output`` at ``ctx.out`` with the step's provenance and scene attributes."""
    from valvectl.io.h5 import h5_output

    with h5_output(ctx.out, provenance(scene, ctx, step, inputs)) as f:
        set_scene_attrs(f, scene, ctx, step)
        yield f


def fmt_list(values) -> str:
    return ",".join(repr(float(v)) for v in values)

