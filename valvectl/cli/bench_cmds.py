"""``valvectl bench``: work-precision, throughput, scaling and the other subsystems'
benchmarks; JSON + PNG under ``--out``, optionally the ``BENCHMARKS.md`` page.
Thin shell over :func:`valvectl.app.bench.run`."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer

from valvectl.app.bench import SECTIONS
from valvectl.cli._common import STATE, O, emit_json, info, register, reporter


def bench(
    out: Path = O(..., "--out"),
    quick: bool = O(False, "--quick"),
    markdown: Path = O(None, "--markdown"),
    only: str = O(None, "--only", help="Comma list of sections: " + ",".join(SECTIONS) + " [all]."),
    json_out: bool = O(False, "--json"),
    battery_seeds: str = O(None, "--battery-seeds"),
) -> None:
    """Benchmarks: work-precision of the integrators (error against run time, default
    marked, Pareto check), throughput against numpy / pure Python / solve_ivp and the
    CPU's ceiling, scaling, and the sensor/video benchmarks.

    Example: ``valvectl bench --quick --out build/bench`` (about a minute), or
    ``make bench`` = ``valvectl bench --out build/bench --markdown BENCHMARKS.md``.

    Options:
      --out: Folder for work_precision.json/.png and the other sections' JSON/PNG.
      --quick: Small workloads (under a minute); skips the slow sim start-up, ingest and
        video sections.
      --markdown: Also write this BENCHMARKS.md (plots copied to docs/img/ beside it when
        < 200 kB).
      --json: Print the work-precision verdict and headline numbers as one JSON object on
        stdout.
      --battery-seeds: Seeds of the video condition battery (video_battery section;
        default: three fresh seeds from the clock, printed in the table).
    """
    from valvectl.app.bench import BenchConfig, parse_sections, parse_seeds, run

    sections = parse_sections(only)
    seeds = parse_seeds(battery_seeds)
    command = (
        shlex.join(["valvectl", *sys.argv[1:]])
        if sys.argv[0].endswith("valvectl")
        else shlex.join(
            [
                "valvectl",
                "bench",
                *(["--quick"] if quick else []),
                "--out",
                str(out),
                *(["--markdown", str(markdown)] if markdown else []),
            ]
        )
    )
    cfg = BenchConfig(
        out=out,
        quick=quick,
        sections=sections,
        markdown=markdown,
        command=command,
        battery_seeds=seeds,
    )
    # some foreign benchmarks run valvectl commands in-process (changing --quiet)
    saved = (STATE.quiet, STATE.debug)
    try:
        res = run(cfg, reporter=reporter())
    finally:
        STATE.quiet, STATE.debug = saved
    info(f"bench: done in {res.seconds:.1f} s -> {out}")
    if json_out:
        emit_json(res.summary())


def register_all(app: typer.Typer) -> None:
    register(app, bench)
