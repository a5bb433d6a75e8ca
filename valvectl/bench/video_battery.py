"""The randomised video condition battery (:mod:`valvectl.synth.video_battery`) as a
benchmark section: every condition on a few seeds, the worst seed per number, against the
issue-13 limits, with the machine, the command, the date and the load.

Not a test (nothing is asserted): it reports, per condition, the worst seed's area RMS and
max (frames with S > 2 % S0), dS RMS (of max dS), closure frame error, fraction of frames
flagged, refusals, the error on the unflagged frames, whether a warning was printed, and
the verdict (``yes``: within the limits; ``flagged`` / ``refused``: not, but honest on
every seed: the frames beyond the limits flagged and warned, or the recording refused;
``no``: wrong numbers on unflagged frames).

Default seeds: three fresh ones (from the clock: never the ones the segmentation was tuned
on; they are printed, so a run can be repeated with ``--seeds``).

Run: ``valvectl bench --only video_battery --out build/bench`` (inside the whole
``BENCHMARKS.md``), or ``python -m valvectl.bench.video_battery --seeds 701,702,703
--markdown BENCHMARKS.md`` (replaces only this section of an existing page).
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from collections.abc import Callable, Sequence

TITLE = "Video condition battery (valvectl/bench/video_battery.py)"


def fresh_seeds(k: int = 3) -> list[int]:
    """``k`` seeds from the clock (>= 10,000: above every seed used while tuning)."""
    base = 10_000 + int(time.time()) % 900_000
    return [base + 17 * i for i in range(k)]


def run(
    seeds: Sequence[int] | None = None,
    conditions: Sequence[str] | None = None,
    *,
    n_frames: int | None = None,
    progress: Callable[[dict, float], None] | None = None,
) -> dict:
    """Run the battery: every condition (default: all of them) x ``seeds`` (default:
    :func:`fresh_seeds`). ``progress(row, seconds)`` after each run."""
    from valvectl.bench.report import machine, now_utc
    from valvectl.synth.video_battery import CONDITIONS, GROUPS, run_condition, worst_table

    fresh = not seeds
    seeds = list(seeds) if seeds else fresh_seeds()
    # names or the groups of synth.video_battery (first / second / all)
    names = [n for c in conditions for n in GROUPS.get(c, (c,))] if conditions else None
    names = names or list(CONDITIONS)
    bad = [n for n in names if n not in CONDITIONS]
    if bad:
        raise ValueError(f"unknown condition(s) {', '.join(bad)}")
    load0 = os.getloadavg()[0]
    date = now_utc()
    t0 = time.perf_counter()
    rows, seconds = [], {}
    for name in names:
        for s in seeds:
            t = time.perf_counter()
            r = run_condition(name, s, n_frames=n_frames)
            dt = time.perf_counter() - t
            seconds[name] = seconds.get(name, 0.0) + dt
            rows.append(r)
            if progress is not None:
                progress(r, dt)
    return {
        "seeds": seeds,
        "fresh": fresh,
        "conditions": names,
        "rows": rows,
        "worst": worst_table(rows),
        "seconds": seconds,
        "total_s": time.perf_counter() - t0,
        "load": (load0, os.getloadavg()[0]),
        "date": date,
        "machine": machine(),
    }


def markdown(rec: dict, command: str) -> str:
    """The section's Markdown (its own ``#`` heading; demoted when embedded)."""
    import numpy as np

    from valvectl.synth.video_battery import (
        AREA_MAX,
        AREA_RMS,
        CONDITIONS,
        DS_RMS,
        format_table,
        met,
    )

    m = rec["machine"]
    worst = rec["worst"]
    n_met = sum(met(n, w) for n, w in worst.items())
    silent = [n for n, w in worst.items() if w["met"] == "no"]
    honest = [n for n, w in worst.items() if w["met"] in ("flagged", "refused")]
    notes = "\n".join(
        f"| {n} | {_source(CONDITIONS[n])} | {CONDITIONS[n].note or '-'} | "
        f"{rec['seconds'].get(n, np.nan):.1f} |"
        for n in rec["conditions"]
    )
    return f"""# Video condition battery (issue 13)

Every condition of `valvectl/synth/video_battery.py` (a closing orifice under one
difficulty drawn from the seed; docs/video-analysis.md "Robustness battery"), analysed by
the current code and scored against the rendered raster; the worst of the
{len(rec["seeds"])} seeds per number. A condition whose source is a file goes through a
real file and the real reader (`valvectl.app.video.analyze_video`), the others through an
in-memory source (`ArraySource`; `mjpg`: an in-memory JPEG round trip).

- date: {rec["date"]}
- command: `{command}`
- seeds: {", ".join(str(s) for s in rec["seeds"])} ({
        "fresh: drawn from the clock" if rec.get("fresh") else "given"
    })
- machine: {m.get("Model name", "?")}, {m.get("CPU(s)", m.get("cores"))} CPUs,
  Python {m.get("python")}, {m.get("versions")}
- load average (1 min) before / after: {rec["load"][0]:.2f} / {rec["load"][1]:.2f}
  (a shared 2-core machine); total {rec["total_s"]:.0f} s

Limits (issue 13, worst seed, frames with S > 2 % S0): area RMS <= {AREA_RMS:.1%}, area
max <= {AREA_MAX:.0%}, dS RMS <= {DS_RMS:.0%} of max dS, closure within 1 frame. Verdict
"yes": within them; "flagged": not, but on every seed the unflagged frames are within the
area limits and a quality warning was printed (`valvectl.video.quality.warnings`);
"refused": every seed refused with a message; "no": wrong numbers on unflagged frames.
Conditions that *must* be flagged (saturating glare, strong texture, clipping flicker,
outside / touching the frame edge) meet the issue when flagged or refused.
"area_uncertain (max)": the largest fraction of frames (over the seeds) whose predicted
area uncertainty `/video/area_sd` exceeds the default `--max-area-sd` 1 % (quality bit
256, part of "flagged"); "z RMS (slit)": the worst seed's RMS of area error /
`area_sd` over the frames with S > 2 % S0 (in brackets: 2-10 % S0, the slits); ~1 where
the uncertainty model is right (docs/video-analysis.md "Area uncertainty").

**{n_met} of {len(worst)} conditions meet the issue's "done when"**; honest but
outside the limits: {", ".join(honest) or "none"}; silently wrong: {", ".join(silent) or "none"}.

{format_table(worst)}

| condition | source | what is drawn per seed | seconds (all seeds) |
|---|---|---|---:|
{notes}
"""


def _source(c) -> str:
    if c.fmt != "memory":
        return f"file ({c.fmt})"
    return "memory (JPEG round trip)" if c.codec == "mjpg" else "memory"


def splice(page: str, body: str, title: str = TITLE) -> str:
    """``page`` (a BENCHMARKS.md text) with its ``## title`` section replaced by ``body``
    (demoted two levels, as :func:`valvectl.bench.report.section_other` embeds it), or
    appended when absent."""
    from valvectl.bench.report import section_other

    new = "\n".join(section_other(title, body, None))
    head = f"## {title}\n"
    i = page.find(head)
    if i < 0:
        return page.rstrip() + "\n\n" + new.rstrip() + "\n"
    j = page.find("\n## ", i + len(head))
    rest = "" if j < 0 else page[j + 1 :]
    return page[:i] + new.rstrip() + "\n" + ("\n" + rest if rest else "")


def main(argv: list[str] | None = None) -> None:
    import json
    from pathlib import Path

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default=None, help="comma list (default: 3 fresh seeds)")
    ap.add_argument(
        "--conditions",
        default=None,
        help="comma list of conditions or groups (first / second / all; default: all)",
    )
    ap.add_argument("--n-frames", type=int, default=None)
    ap.add_argument("--markdown", type=Path, default=None, help="BENCHMARKS.md to update")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")] if a.seeds else None
    conds = a.conditions.split(",") if a.conditions else None

    def progress(r: dict, dt: float) -> None:
        print(json.dumps({**r, "seconds": round(dt, 2)}), file=sys.stderr, flush=True)

    rec = run(seeds, conds, n_frames=a.n_frames, progress=progress)
    cmd = shlex.join(["python", "-m", "valvectl.bench.video_battery", *(argv or sys.argv[1:])])
    md = markdown(rec, cmd)
    from valvectl.io.atomic import write_text_atomic

    if a.markdown:
        old = a.markdown.read_text() if a.markdown.exists() else "# valvectl benchmarks\n"
        write_text_atomic(a.markdown, splice(old, md))
    if a.json:
        from valvectl.provenance import to_json

        write_text_atomic(a.json, to_json(rec, indent=1) + "\n")
    print(md)


if __name__ == "__main__":
    main()
