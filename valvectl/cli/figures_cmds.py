"""CLI: ``valvectl figures list|step|steps|plot|report|makefile`` (every reproduced paper
figure; ``make figures``) and ``valvectl plot FILE.h5`` (a quick look at one output). Thin
shell over :mod:`valvectl.figures`, :mod:`valvectl.report` and :mod:`valvectl.app.quicklook`.
"""

from __future__ import annotations

from pathlib import Path

import typer

from valvectl.cli._common import A, O, command, emit_json, info, new_app, reporter

figures_app = new_app(
    "Reproduce the paper's figures: scenes (configs/scenes/*.toml) -> build "
    "steps (one HDF5 each under build/) -> PNGs in figures/, and "
    "REPRODUCTION.md. `make figures` drives it incrementally."
)


@command(figures_app, "list")
def list_figures(json_out: bool = O(False, "--json", help="Print one JSON object.")) -> None:
    """The sixteen figures, the artifacts each needs, and the scene steps.

    Example: valvectl figures list
    """
    from valvectl.figures.registry import FIGURES

    if json_out:
        emit_json(
            {
                f.name: {"needs": [f"{s}/{t}" for s, t in f.needs], "caption": f.caption}
                for f in FIGURES.values()
            }
        )
        return
    for f in FIGURES.values():
        typer.echo(f"{f.name:22s} {', '.join(f'{s}/{t}' for s, t in f.needs) or '-'}")


@command(figures_app, "step")
def step(
    scene: Path = A(..., help="Scene TOML (configs/scenes/NAME.toml)."),
    name: str = A(..., help="Step of the scene (see `figures steps`)."),
    build: Path = O(Path("build"), "--build", help="Build folder."),
    out: Path = O(None, "--out", help="Output HDF5 [BUILD/SCENE/STEP.h5]."),
) -> None:
    """Run one build step of a scene: writes one HDF5 atomically.

    Example: valvectl figures step configs/scenes/waits.toml sim --build build
    """
    import time

    from valvectl.figures.steps import run_step

    t0 = time.perf_counter()
    p = run_step(scene, name, build=build, out=out, reporter=reporter())
    info(f"figures step {scene.stem}/{name}: wrote {p} ({time.perf_counter() - t0:.1f} s)")


@command(figures_app, "steps")
def steps(scene: Path = A(..., help="Scene TOML.")) -> None:
    """The steps a scene has (its kind decides) and what each does."""
    from valvectl.figures.scenes import load_scene
    from valvectl.figures.steps import steps_for

    sc = load_scene(scene)
    for s in steps_for(sc.kind):
        typer.echo(f"{s.name:12s} {s.doc}")


@command(figures_app, "plot")
def plot(
    names: list[str] = A(..., help="Figure names (or 'all')."),
    build: Path = O(Path("build"), "--build"),
    out: Path = O(Path("figures"), "--out", help="Output folder for NAME.png (.pdf, .svg)."),
    dpi: int = O(200, "--dpi", min=10, max=2400),
    formats: str = O("png", "--format", help="Comma list of png, pdf, svg."),
) -> None:
    """Plot figures from the build artifacts (no computation): OUT/NAME.png (and .pdf,
    .svg with --format), atomic.

    Example: valvectl figures plot fig4c_waiting_times --build build --out figures
    --format png,pdf
    """
    from valvectl.figures.registry import FIGURES, plot_figure

    fmts = tuple(f.strip().lower() for f in formats.split(",") if f.strip())
    for n in list(FIGURES) if names == ["all"] else names:
        p = plot_figure(n, build=build, out=out, dpi=dpi, formats=fmts)
        info(f"figures plot: wrote {', '.join(str(p.with_suffix('.' + f)) for f in fmts)}")


@command(figures_app, "report")
def report(
    build: Path = O(Path("build"), "--build"),
    out: Path = O(Path("REPRODUCTION.md"), "--out", help="Markdown file."),
    json_out: bool = O(False, "--json", help="Also print the values as JSON."),
) -> None:
    """REPRODUCTION.md: each number the paper states, the value we get (read from the
    build artifacts), the command that gets it, and where and why they differ.

    Example: valvectl figures report --build build --out REPRODUCTION.md
    """
    from valvectl.report.reproduction import write_report

    rows = write_report(build, out)
    if json_out:
        emit_json({r.key: r.ours for r in rows})
    info(f"figures report: wrote {out} ({len(rows)} numbers)")


@command(figures_app, "makefile")
def makefile(
    build: str = O("build", "--build", help="Build folder the rules write to."),
    figures: str = O("figures", "--figures", help="Folder of the PNGs."),
    scenes: str = O("configs/scenes", "--scenes", help="Folder of the scene files (*.toml)."),
    out: Path = O(None, "--out"),
) -> None:
    """Make rules for every step and figure (included by pipelines/figures.mk).

    Example: valvectl figures makefile --build build --figures figures --out build/figures.mk

    Options:
      --out: Write here (atomically) instead of stdout; the rules then also regenerate
        this file when code changes.
    """
    from valvectl.figures.makefile import rules, scene_steps

    if out is not None:  # never over a file the rules are made from
        from valvectl.figures.scenes import resolve, scene_files
        from valvectl.io.atomic import refuse_overwriting

        refuse_overwriting(
            out,
            [
                x
                for p, _, sc, _ in scene_steps(scenes)
                for x in (p, *(resolve(p, f) for f in scene_files(sc)))
            ],
        )
    text = rules(
        build=build, figures=figures, scenes=scenes, rules_file=None if out is None else str(out)
    )
    if out is None:
        typer.echo(text, nl=False)
    else:
        from valvectl.io.atomic import write_text_atomic

        write_text_atomic(out, text)


def quicklook(
    file: Path = A(..., metavar="FILE.h5", help="Any valvectl output HDF5."),
    out: Path = O(None, "--out", help="PNG to write [FILE.png beside the input]."),
    dpi: int = O(110, "--dpi", min=10, max=2400),
) -> None:
    """A quick look at any output file: the p-Q loop (/pq, /sensors), S(t) and dS(t)
    (/video), the waiting-time histograms (/sim), Delta_c(U0) and the map (/spike), U0_c
    (/pulse); one row of panels per group it holds.

    Example: valvectl plot build/sim.h5 --out sim.png
    """
    from valvectl.app.quicklook import quicklook as run

    info(f"plot: wrote {run(file, out, dpi=dpi)}")


def register_all(app: typer.Typer) -> None:
    app.add_typer(figures_app, name="figures")
    command(app, "plot")(quicklook)
