"""``valvectl bench``: work-precision, throughput, scaling and the other subsystems'
benchmarks; JSON + PNG under ``--out``, optionally the ``BENCHMARKS.md`` page."""

from __future__ import annotations

import os
import shlex
import sys
import time
from pathlib import Path

import typer

from valvectl.cli._common import STATE, emit_json, info, warn
from valvectl.errors import ConfigError

SECTIONS = ("work_precision", "throughput", "scaling", "sim", "ingest", "video")
MAX_IMG_BYTES = 200_000


def _save_png(fig, path: Path) -> None:
    from valvectl.io.atomic import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=80)


def _write_json(path: Path, obj) -> None:
    from valvectl.io.atomic import write_text_atomic
    from valvectl.provenance import to_json

    write_text_atomic(path, to_json(obj, indent=1) + "\n")


def _other(name: str, fn):
    """Run another subsystem's benchmark: ``(markdown, None)`` or ``(None, reason)``.

    Some of them run ``valvectl`` commands in-process (changing the global ``--quiet``
    state): it is restored afterwards."""
    saved = (STATE.quiet, STATE.debug)
    try:
        return fn(), None
    except ImportError as exc:
        return None, f"module not available: {exc}"
    except Exception as exc:  # noqa: BLE001 - a broken foreign benchmark must not stop ours
        return None, f"{name} failed: {exc.__class__.__name__}: {exc}"
    finally:
        STATE.quiet, STATE.debug = saved


def _sim_extra() -> str:
    from valvectl.bench import sim as simb
    from valvectl.bench.report import sim_extra_md

    return sim_extra_md({"cold_warm": simb.cold_warm(),
                         "end_to_end": {k: simb.end_to_end(n_runs=5000, u0=u)
                                        for k, u in simb.E2E_WORKLOADS.items()}})


def _ingest() -> str:
    from valvectl.bench import ingest as ib

    return ib.markdown(ib.run(hours=1.0))


def _video_decode() -> str:
    from valvectl.bench import video_decode as vd

    load = os.getloadavg()
    return vd.markdown(vd.run(), "valvectl bench (valvectl.bench.video_decode.run())", load)


def _video_analyze() -> str:
    import importlib

    va = importlib.import_module("valvectl.bench.video_analyze")
    if not (hasattr(va, "run") and hasattr(va, "markdown")):
        raise ImportError("valvectl.bench.video_analyze has no run()/markdown()")
    res = va.run()
    try:
        return va.markdown(res)
    except TypeError:
        return va.markdown(res, "valvectl bench (valvectl.bench.video_analyze.run())")


def strong_slopes(runs: list[dict]) -> dict[str, float]:
    """Least-squares slope of log strong_x against log dt per method."""
    import numpy as np

    out = {}
    for m in sorted({r["method"] for r in runs}):
        rs = [r for r in runs if r["method"] == m and r["strong_x"] > 0]
        if len(rs) >= 2:
            out[m] = float(np.polyfit(np.log([r["dt"] for r in rs]),
                                      np.log([r["strong_x"] for r in rs]), 1)[0])
    return out


def bench(
    out: Path = typer.Option(..., "--out", help="Folder for work_precision.json/.png and "
                             "the other sections' JSON/PNG."),
    quick: bool = typer.Option(False, "--quick", help="Small workloads (under a minute); "
                               "skips the slow sim start-up, ingest and video sections."),
    markdown: Path = typer.Option(None, "--markdown", help="Also write this BENCHMARKS.md "
                                  "(plots copied to docs/img/ beside it when < 200 kB)."),
    only: str = typer.Option(None, "--only", help="Comma list of sections: "
                             + ",".join(SECTIONS) + " [all]."),
    json_out: bool = typer.Option(False, "--json", help="Print the work-precision verdict "
                                  "and headline numbers as one JSON object on stdout."),
) -> None:
    """Benchmarks: work-precision of the integrators (error against run time, default
    marked, Pareto check), throughput against numpy / pure Python / solve_ivp and the
    CPU's ceiling, scaling, and the sensor/video benchmarks.

    Example: ``valvectl bench --quick --out build/bench`` (about a minute), or
    ``make bench`` = ``valvectl bench --out build/bench --markdown BENCHMARKS.md``.
    """
    sections = SECTIONS if only is None else tuple(s.strip() for s in only.split(","))
    if not any(sections):
        raise ConfigError(f"option --only = {only!r}: no section given; expected a comma "
                          f"list of {', '.join(SECTIONS)}")
    bad = [s if s else "''" for s in sections if s not in SECTIONS]
    if bad:
        raise ConfigError(f"option --only: unknown section(s) {', '.join(bad)}; expected "
                          f"some of {', '.join(SECTIONS)}")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: --out must be a folder")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from valvectl.bench import report, scaling, throughput
    from valvectl.bench import work_precision as wpm
    from valvectl.io.atomic import writable_folder
    from valvectl.plotting.bench import plot_scaling, work_precision_figure

    writable_folder(out)
    command = shlex.join(["valvectl", *sys.argv[1:]]) if sys.argv[0].endswith(
        "valvectl") else shlex.join(["valvectl", "bench", *(["--quick"] if quick else []),
                                     "--out", str(out),
                                     *(["--markdown", str(markdown)] if markdown else [])])
    load0 = os.getloadavg()[0]
    date = report.now_utc()
    t_start = time.perf_counter()
    results: dict = {"quick": quick}
    pngs: dict[str, Path] = {}
    if "work_precision" in sections:
        info("bench: work-precision (coupled error runs, then timing) ...")
        cfg = wpm.WPConfig.quick() if quick else wpm.WPConfig()
        wp = wpm.run(cfg, progress=lambda k, s: info(f"  {k}: {s:.1f} s"))
        wp["slopes"] = strong_slopes(wp["runs"])
        _write_json(out / "work_precision.json", wpm.contract_json(wp))
        _write_json(out / "work_precision_details.json", wp)
        fig = work_precision_figure(wp)
        pngs["wp"] = out / "work_precision.png"
        _save_png(fig, pngs["wp"])
        plt.close(fig)
        results["work_precision"] = wp
        info("  " + wpm.verdict_text(wp["verdict"]))
    if "throughput" in sections:
        info("bench: throughput ...")
        tp = throughput.run(quick=quick)
        _write_json(out / "throughput.json", tp)
        results["throughput"] = tp
        for r in tp["rows"]:
            info(f"  {r['name']}: {r['steps_per_s']:.3g} steps/s (x{r['ratio']:.3g})")
    if "scaling" in sections:
        info("bench: scaling ...")
        sc = scaling.run(quick=quick)
        _write_json(out / "scaling.json", sc)
        fig, axs = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
        plot_scaling(axs[0], sc["n_runs"]["n"], sc["n_runs"]["seconds"], xlabel="n_runs")
        plot_scaling(axs[1], sc["n_u0"]["k"], sc["n_u0"]["seconds"], xlabel="number of U0")
        plot_scaling(axs[2], sc["workers"]["workers"], sc["workers"]["seconds"],
                     xlabel="workers (threads)", linear_ref=False)
        axs[2].set_xticks(sc["workers"]["workers"], [str(w) for w in sc["workers"]["workers"]])
        pngs["scaling"] = out / "scaling.png"
        _save_png(fig, pngs["scaling"])
        plt.close(fig)
        results["scaling"] = sc
    skip = "not measured in --quick mode" if quick else None
    for key, name, fn in (("sim_extra", "sim", _sim_extra), ("ingest", "ingest", _ingest),
                          ("video_decode", "video", _video_decode),
                          ("video_analyze", "video", _video_analyze)):
        if name not in sections:
            results[key] = (None, "section not selected (--only)")
        elif skip:
            results[key] = (None, skip)
        else:
            info(f"bench: {key} ...")
            results[key] = _other(key, fn)
            if results[key][0] is None:
                warn(f"{key}: not measured ({results[key][1]})")
    if markdown is not None:
        base = markdown.parent
        links = {}
        img_dir = base / "docs" / "img"
        for k, p in pngs.items():
            if p.stat().st_size <= MAX_IMG_BYTES:
                from valvectl.io.atomic import write_bytes_atomic

                dest = img_dir / f"bench-{p.stem.replace('_', '-')}.png"
                write_bytes_atomic(dest, p.read_bytes())
                links[k] = os.path.relpath(dest, base)
            else:
                links[k] = os.path.relpath(p, base)
                warn(f"{p} is larger than 200 kB: linked from {out}, not copied")
        results["machine"] = report.machine()
        text = report.build(results, command=command, date=date,
                            load=(load0, os.getloadavg()[0]), wp_png=links.get("wp"),
                            scaling_png=links.get("scaling"))
        from valvectl.io.atomic import write_text_atomic

        write_text_atomic(markdown, text)
        info(f"bench: wrote {markdown}")
    info(f"bench: done in {time.perf_counter() - t_start:.1f} s -> {out}")
    if json_out:
        summary: dict = {"seconds": time.perf_counter() - t_start}
        if "work_precision" in results:
            summary["work_precision"] = results["work_precision"]["verdict"]
            summary["strong_slopes"] = results["work_precision"]["slopes"]
        if "throughput" in results:
            summary["throughput"] = {r["name"]: r["steps_per_s"]
                                     for r in results["throughput"]["rows"]}
            summary["ceiling_steps_per_s"] = results["throughput"]["ceiling"]["steps_per_s"]
        emit_json(summary)


def register(app: typer.Typer) -> None:
    app.command("bench")(bench)
