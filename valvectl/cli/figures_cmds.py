"""CLI: ``valvectl figures ...`` — every reproduced paper figure as PNG (``make figures``).

    valvectl figures list                                   # figures, their artifacts
    valvectl figures step configs/scenes/waits.toml sim     # -> build/waits/sim.h5
    valvectl figures plot fig4c_waiting_times --build build --out figures
    valvectl figures report --build build --out REPRODUCTION.md
    valvectl figures makefile --build build --figures figures   # rules for make

Thin shell over :mod:`valvectl.figures` and :mod:`valvectl.report`.
"""

from __future__ import annotations

from pathlib import Path

import typer

from valvectl.cli._common import emit_json, info, reporter
from valvectl.errors import ConfigError

figures_app = typer.Typer(
    help="Reproduce the paper's figures: scenes (configs/scenes/*.toml) -> build steps "
         "(one HDF5 each under build/) -> PNGs in figures/, and REPRODUCTION.md. "
         "`make figures` drives it incrementally.",
    no_args_is_help=True,
)


@figures_app.command("list")
def list_figures(
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """The sixteen figures, the artifacts each needs, and the scene steps.

    Example: valvectl figures list
    """
    from valvectl.figures.registry import FIGURES

    if json_out:
        emit_json({f.name: {"needs": [f"{s}/{t}" for s, t in f.needs],
                            "caption": f.caption} for f in FIGURES.values()})
        return
    for f in FIGURES.values():
        typer.echo(f"{f.name:22s} {', '.join(f'{s}/{t}' for s, t in f.needs) or '-'}")


@figures_app.command("step")
def step(
    scene: Path = typer.Argument(..., help="Scene TOML (configs/scenes/NAME.toml)."),
    name: str = typer.Argument(..., help="Step of the scene (see `figures steps`)."),
    build: Path = typer.Option(Path("build"), "--build", help="Build folder."),
    out: Path = typer.Option(None, "--out", help="Output HDF5 [BUILD/SCENE/STEP.h5]."),
) -> None:
    """Run one build step of a scene: writes one HDF5 atomically.

    Example: valvectl figures step configs/scenes/waits.toml sim --build build
    """
    import time

    from valvectl.figures.steps import run_step

    t0 = time.perf_counter()
    p = run_step(scene, name, build=build, out=out, reporter=reporter())
    info(f"figures step {scene.stem}/{name}: wrote {p} ({time.perf_counter() - t0:.1f} s)")


@figures_app.command("steps")
def steps(
    scene: Path = typer.Argument(..., help="Scene TOML."),
) -> None:
    """The steps a scene has (its kind decides) and what each does."""
    from valvectl.figures.scenes import load_scene
    from valvectl.figures.steps import steps_for

    sc = load_scene(scene)
    for s in steps_for(sc.kind):
        typer.echo(f"{s.name:12s} {s.doc}")


@figures_app.command("plot")
def plot(
    names: list[str] = typer.Argument(..., help="Figure names (or 'all')."),
    build: Path = typer.Option(Path("build"), "--build", help="Build folder (artifacts)."),
    out: Path = typer.Option(Path("figures"), "--out", help="Output folder for NAME.png."),
    dpi: int = typer.Option(200, "--dpi", min=10, max=2400,
                            help="Resolution of the PNG (dots per inch)."),
) -> None:
    """Plot figures from the build artifacts (no computation): OUT/NAME.png, atomic.

    Example: valvectl figures plot fig4c_waiting_times --build build --out figures
    """
    from valvectl.figures.registry import FIGURES, plot_figure

    todo = list(FIGURES) if names == ["all"] else names
    for n in todo:
        p = plot_figure(n, build=build, out=out, dpi=dpi)
        info(f"figures plot: wrote {p}")


@figures_app.command("report")
def report(
    build: Path = typer.Option(Path("build"), "--build", help="Build folder (artifacts)."),
    out: Path = typer.Option(Path("REPRODUCTION.md"), "--out", help="Markdown file."),
    json_out: bool = typer.Option(False, "--json", help="Also print the values as JSON."),
) -> None:
    """REPRODUCTION.md: each number the paper states, the value we get (read from the
    build artifacts), the command that gets it, and where and why they differ.

    Example: valvectl figures report --build build --out REPRODUCTION.md
    """
    from valvectl.io.atomic import write_text_atomic
    from valvectl.report.reproduction import collect, facts, render

    if not build.is_dir():
        raise ConfigError("option --build: no such build folder (run `make figures` or "
                          "`valvectl figures step ...` first, or point --build at it)",
                          path=build)
    from valvectl.io.atomic import refuse_overwriting

    refuse_overwriting(out, sorted(build.rglob("*.h5")))  # the artifacts it reads
    rows = collect(build)
    write_text_atomic(out, render(rows, facts=facts(build), build=build))
    if json_out:
        emit_json({r.key: r.ours for r in rows})
    info(f"figures report: wrote {out} ({len(rows)} numbers)")


@figures_app.command("makefile")
def makefile(
    build: str = typer.Option("build", "--build", help="Build folder the rules write to."),
    figures: str = typer.Option("figures", "--figures", help="Folder of the PNGs."),
    scenes: str = typer.Option("configs/scenes", "--scenes",
                               help="Folder of the scene files (*.toml)."),
    out: Path = typer.Option(None, "--out", help="Write here (atomically) instead of stdout; "
                             "the rules then also regenerate this file when code changes."),
) -> None:
    """Make rules for every step and figure (included by pipelines/figures.mk).

    Example: valvectl figures makefile --build build --figures figures --out build/figures.mk
    """
    from valvectl.figures.makefile import rules, scene_steps

    if out is not None:  # never over a file the rules are made from
        from valvectl.figures.scenes import resolve, scene_files
        from valvectl.io.atomic import refuse_overwriting

        refuse_overwriting(out, [x for p, _, sc, _ in scene_steps(scenes)
                                 for x in (p, *(resolve(p, f) for f in scene_files(sc)))])
    text = rules(build=build, figures=figures, scenes=scenes,
                 rules_file=None if out is None else str(out))
    if out is None:
        typer.echo(text, nl=False)
    else:
        from valvectl.io.atomic import write_text_atomic

        write_text_atomic(out, text)


def register(app: typer.Typer) -> None:
    app.add_typer(figures_app, name="figures")
