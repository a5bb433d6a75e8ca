"""Helpers shared by the steps: the scene's provenance and root attributes.

A step writes its HDF5 either itself (:func:`step_output`) or through the product's
writer in :mod:`valvectl.io`, passing ``root_attrs=scene_attrs(scene, ctx, step)`` so the
scene provenance lands in the same atomic write.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from collections.abc import Sequence

from valvectl.provenance import Provenance, sha256_file, to_json


def scene_config(scene, ctx, step: str) -> dict:
    return {"scene": dataclasses.asdict(scene), "scene_file": str(ctx.scene_path),
            "step": step}


def provenance(scene, ctx, step: str, inputs: Sequence[str | os.PathLike] = ()) -> Provenance:
    """Provenance with the resolved scene as config and the scene file among the inputs."""
    return Provenance.build(scene_config(scene, ctx, step), [ctx.scene_path, *inputs])


def scene_attrs(scene, ctx, step: str) -> dict[str, str]:
    """Root attributes every step output carries: ``scene`` (resolved, JSON),
    ``scene_file``, ``scene_sha256``, ``step`` (give them to a writer as ``root_attrs=``)."""
    return {"scene": to_json(dataclasses.asdict(scene)), "scene_file": str(ctx.scene_path),
            "scene_sha256": sha256_file(ctx.scene_path), "step": step}


def scene_attrs(scene, ctx, step: str) -> dict:
    """The root attributes of :func:`set_scene_attrs` as a mapping, for a writer's
    ``root_attrs`` (written in the same atomic write)."""
    return {"scene": to_json(dataclasses.asdict(scene)), "scene_file": str(ctx.scene_path),
            "scene_sha256": sha256_file(ctx.scene_path), "step": step}


def set_scene_attrs(f, scene, ctx, step: str) -> None:
    """Write :func:`scene_attrs` on the root of the open HDF5 file ``f``."""
    from valvectl.io.h5 import set_attrs

    set_attrs(f, scene_attrs(scene, ctx, step))


@contextlib.contextmanager
def step_output(scene, ctx, step: str, inputs: Sequence[str | os.PathLike] = ()):
    """``h5_output`` at ``ctx.out`` with the step's provenance and scene attributes."""
    from valvectl.io.h5 import h5_output

    with h5_output(ctx.out, provenance(scene, ctx, step, inputs),
                   root_attrs=scene_attrs(scene, ctx, step)) as f:
        yield f


def fmt_list(values) -> str:
    return ",".join(repr(float(v)) for v in values)

