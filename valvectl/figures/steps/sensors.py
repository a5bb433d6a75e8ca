"""Sensor steps: ``valvectl ingest`` and ``valvectl fit-c`` on a scene's logs."""

from __future__ import annotations

from valvectl.figures.scenes import resolve
from valvectl.figures.steps._common import run_cli, wrapped_output


def ingest(scene, ctx) -> None:
    logs = [resolve(ctx.scene_path, x) for x in scene.logs]
    with wrapped_output(scene, ctx, "sensors") as tmp:
        run_cli(["ingest", *logs, "--rig", resolve(ctx.scene_path, scene.rig), "--out", tmp])


def fit_c(scene, ctx) -> None:
    src = ctx.require("sensors")
    with wrapped_output(scene, ctx, "fit") as tmp:
        args = ["fit-c", src, "--cone", resolve(ctx.scene_path, scene.cone), "--out", tmp,
                "--seide-form", scene.seide_form]
        if scene.exact_form:
            args.append("--exact-form")
        run_cli(args)
