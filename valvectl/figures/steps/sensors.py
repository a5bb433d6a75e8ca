"""Sensor steps: ``ingest`` and ``fit-c`` of a scene's logs (:mod:`valvectl.app.sensors`),
each written in one atomic write with the scene's root attributes."""

from __future__ import annotations

from valvectl.figures.scenes import resolve
from valvectl.figures.steps._common import scene_attrs


def ingest(scene, ctx) -> None:
    from valvectl.app.sensors import ingest as run
    from valvectl.io.sensors_h5 import write_sensors

    r = run([resolve(ctx.scene_path, x) for x in scene.logs],
            rig=resolve(ctx.scene_path, scene.rig), reporter=ctx.reporter)
    write_sensors(ctx.out, r.result, r.provenance(),
                  root_attrs=scene_attrs(scene, ctx, "sensors"))
    ctx.reporter.info(f"ingest: {r.result.summary()} -> {ctx.out}")


def fit_c(scene, ctx) -> None:
    from valvectl.app.sensors import fit_c as run
    from valvectl.io.sensors_h5 import write_pq

    r = run(ctx.require("sensors"), cone=resolve(ctx.scene_path, scene.cone),
            seide_form=scene.seide_form, exact=scene.exact_form, reporter=ctx.reporter)
    write_pq(ctx.out, r.fit, r.provenance(), p_s_form=r.seide_form, results=r.results,
             root_attrs=scene_attrs(scene, ctx, "fit"))
