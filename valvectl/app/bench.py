"""``valvectl bench`` as a function: run the selected benchmark sections, write their JSON
and PNG files under ``out``, optionally the ``BENCHMARKS.md`` page, return the results.

The measurements themselves live in :mod:`valvectl.bench`; this module orders them,
writes their files (through :mod:`valvectl.io.atomic`) and reports progress through a
:class:`~valvectl.app.report.Reporter`.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from valvectl.app.report import SILENT, Reporter
from valvectl.errors import ConfigError

SECTIONS = (
    "work_precision",
    "throughput",
    "scaling",
    "sim",
    "ingest",
    "video",
    "startup",
    "pulse",
    "identify",
    "video_battery",
)
#: plots larger than this are linked from ``out``, not copied beside BENCHMARKS.md
MAX_IMG_BYTES = 200_000


def parse_sections(only: str | None) -> tuple[str, ...]:
    """The ``--only`` comma list (None: every section)."""
    if only is None:
        return SECTIONS
    sections = tuple(s.strip() for s in only.split(","))
    if not any(sections):
        raise ConfigError(
            f"option --only = {only!r}: no section given; expected a comma "
            f"list of {', '.join(SECTIONS)}"
        )
    bad = [s if s else "''" for s in sections if s not in SECTIONS]
    if bad:
        raise ConfigError(
            f"option --only: unknown section(s) {', '.join(bad)}; expected "
            f"some of {', '.join(SECTIONS)}"
        )
    return sections


def parse_seeds(text: str | None) -> tuple[int, ...] | None:
    """``--battery-seeds``: a comma list of non-negative integers (None: fresh seeds)."""
    if text is None:
        return None
    try:
        seeds = tuple(int(s) for s in text.split(","))
    except ValueError:
        seeds = ()
    if not seeds or min(seeds) < 0:
        raise ConfigError(
            f"option --battery-seeds = {text!r}: expected a comma list of non-negative "
            "integers, e.g. 701,702,703"
        )
    return seeds


@dataclass(frozen=True)
class BenchConfig:
    out: Path  # folder for the JSON and PNG files
    quick: bool = False  # small workloads; skips sim start-up, ingest, video
    sections: tuple[str, ...] = SECTIONS
    markdown: Path | None = None  # also write this BENCHMARKS.md
    command: str = "valvectl bench"  # as printed in BENCHMARKS.md
    battery_seeds: tuple[int, ...] | None = None  # video_battery (None: 3 fresh seeds)


@dataclass
class BenchResult:
    results: dict
    seconds: float
    markdown: Path | None = None
    pngs: dict[str, Path] = field(default_factory=dict)

    def summary(self) -> dict:
        """The headline numbers (``bench --json``)."""
        out: dict = {"seconds": self.seconds}
        r = self.results
        if "work_precision" in r:
            out["work_precision"] = r["work_precision"]["verdict"]
            out["strong_slopes"] = r["work_precision"]["slopes"]
        if "throughput" in r:
            out["throughput"] = {row["name"]: row["steps_per_s"] for row in r["throughput"]["rows"]}
            out["ceiling_steps_per_s"] = r["throughput"]["ceiling"]["steps_per_s"]
        return out


def strong_slopes(runs: list[dict]) -> dict[str, float]:
    """Least-squares slope of log strong_x against log dt per method."""
    import numpy as np

    out = {}
    for m in sorted({r["method"] for r in runs}):
        rs = [r for r in runs if r["method"] == m and r["strong_x"] > 0]
        if len(rs) >= 2:
            out[m] = float(
                np.polyfit(np.log([r["dt"] for r in rs]), np.log([r["strong_x"] for r in rs]), 1)[0]
            )
    return out


def _save_png(fig, path: Path) -> None:
    from valvectl.io.atomic import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=80)


def _write_json(path: Path, obj) -> None:
    from valvectl.io.atomic import write_text_atomic
    from valvectl.provenance import to_json

    write_text_atomic(path, to_json(obj, indent=1) + "\n")


def _other(name: str, fn):
    """Run another subsystem's benchmark: ``(markdown, None)`` or ``(None, reason)``: a
    broken one is reported (the reason names the exception), not fatal to ours."""
    try:
        return fn(), None
    except Exception as exc:  # noqa: BLE001 - a broken foreign benchmark must not stop ours
        return None, f"{name} failed: {exc.__class__.__name__}: {exc}"


def _sim_extra() -> str:
    from valvectl.bench import sim as simb
    from valvectl.bench.report import sim_extra_md

    return sim_extra_md(
        {
            "cold_warm": simb.cold_warm(),
            "end_to_end": {
                k: simb.end_to_end(n_runs=5000, u0=u) for k, u in simb.E2E_WORKLOADS.items()
            },
            "straightforward": simb.straightforward_e2e(),
        }
    )


def _pulse() -> str:  # issue 15: the 20 x 20 pulse-scan map
    from valvectl.bench.pulse import pulse_map, pulse_md

    return pulse_md(pulse_map())


def _identify() -> str:  # issue 14: identify on 7 trials x 500 frames
    from valvectl.bench import identify as ib

    return ib.markdown(ib.run())


def _startup() -> str:  # issue 17: start-up per command, whole-process ingest
    from valvectl.bench import startup as sb

    return sb.markdown(sb.run())


def _ingest() -> str:
    from valvectl.bench import ingest as ib

    return ib.markdown(ib.run(hours=1.0))


def _video_decode() -> str:
    from valvectl.bench import video_decode as vd

    load = os.getloadavg()
    return vd.markdown(vd.run(), "valvectl bench (valvectl.bench.video_decode.run())", load)


def _video_analyze() -> str:
    from valvectl.bench import video_analyze as va

    return va.markdown(va.run(), "valvectl bench (valvectl.bench.video_analyze.run())")


def _video_battery(seeds, info, out: Path) -> str:  # issue 13: the condition battery
    """The battery's Markdown section; every run's scores in ``out/video_battery.json``."""
    from valvectl.bench import video_battery as vb

    def progress(r: dict, dt: float) -> None:
        what = "refused" if r["refused"] else f"area RMS {r['area_rms']:.2%}"
        info(f"  {r['condition']} seed {r['seed']}: {what} ({dt:.1f} s)")

    rec = vb.run(seeds, progress=progress)
    _write_json(out / "video_battery.json", rec)
    return vb.markdown(rec, "valvectl bench (valvectl.bench.video_battery.run())")


def run(cfg: BenchConfig, *, reporter: Reporter = SILENT) -> BenchResult:
    """Run the sections of ``cfg``; files under ``cfg.out`` (and ``cfg.markdown``)."""
    if cfg.out.exists() and not cfg.out.is_dir():
        raise ConfigError(f"{cfg.out}: --out must be a folder")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from valvectl.bench import report, scaling, throughput
    from valvectl.bench import work_precision as wpm
    from valvectl.io.atomic import writable_folder
    from valvectl.plotting.bench import plot_scaling, work_precision_figure

    writable_folder(cfg.out)

    out, sections, info = cfg.out, cfg.sections, reporter.info
    out.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()[0]
    date = report.now_utc()
    t_start = time.perf_counter()
    results: dict = {"quick": cfg.quick}
    pngs: dict[str, Path] = {}
    if "work_precision" in sections:
        info("bench: work-precision (coupled error runs, then timing) ...")
        wcfg = wpm.WPConfig.quick() if cfg.quick else wpm.WPConfig()
        wp = wpm.run(wcfg, progress=lambda k, s: info(f"  {k}: {s:.1f} s"))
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
        tp = throughput.run(quick=cfg.quick)
        _write_json(out / "throughput.json", tp)
        results["throughput"] = tp
        for r in tp["rows"]:
            info(f"  {r['name']}: {r['steps_per_s']:.3g} steps/s (x{r['ratio']:.3g})")
    if "scaling" in sections:
        info("bench: scaling ...")
        sc = scaling.run(quick=cfg.quick)
        _write_json(out / "scaling.json", sc)
        fig, axs = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
        plot_scaling(axs[0], sc["n_runs"]["n"], sc["n_runs"]["seconds"], xlabel="n_runs")
        plot_scaling(axs[1], sc["n_u0"]["k"], sc["n_u0"]["seconds"], xlabel="number of U0")
        plot_scaling(
            axs[2],
            sc["workers"]["workers"],
            sc["workers"]["seconds"],
            xlabel="workers (threads)",
            linear_ref=False,
        )
        axs[2].set_xticks(sc["workers"]["workers"], [str(w) for w in sc["workers"]["workers"]])
        pngs["scaling"] = out / "scaling.png"
        _save_png(fig, pngs["scaling"])
        plt.close(fig)
        results["scaling"] = sc
    skip = "not measured in --quick mode" if cfg.quick else None
    for key, name, fn in (
        ("startup", "startup", _startup),
        ("sim_extra", "sim", _sim_extra),
        ("ingest", "ingest", _ingest),
        ("video_decode", "video", _video_decode),
        ("video_analyze", "video", _video_analyze),
        ("pulse", "pulse", _pulse),
        ("identify", "identify", _identify),
        (
            "video_battery",
            "video_battery",
            lambda: _video_battery(cfg.battery_seeds, info, out),
        ),
    ):
        if name not in sections:
            results[key] = (None, "section not selected (--only)")
        elif skip:
            results[key] = (None, skip)
        else:
            info(f"bench: {key} ...")
            results[key] = _other(key, fn)
            if results[key][0] is None:
                reporter.warn(f"{key}: not measured ({results[key][1]})")
    if cfg.markdown is not None:
        from valvectl.io.atomic import write_bytes_atomic, write_text_atomic

        base = cfg.markdown.parent
        links = {}
        img_dir = base / "docs" / "img"
        for k, p in pngs.items():
            if p.stat().st_size <= MAX_IMG_BYTES:
                dest = img_dir / f"bench-{p.stem.replace('_', '-')}.png"
                write_bytes_atomic(dest, p.read_bytes())
                links[k] = os.path.relpath(dest, base)
            else:
                links[k] = os.path.relpath(p, base)
                reporter.warn(f"{p} is larger than 200 kB: linked from {out}, not copied")
        results["machine"] = report.machine()
        text = report.build(
            results,
            command=cfg.command,
            date=date,
            load=(load0, os.getloadavg()[0]),
            wp_png=links.get("wp"),
            scaling_png=links.get("scaling"),
        )
        write_text_atomic(cfg.markdown, text)
        info(f"bench: wrote {cfg.markdown}")
    return BenchResult(results, time.perf_counter() - t_start, cfg.markdown, pngs)
