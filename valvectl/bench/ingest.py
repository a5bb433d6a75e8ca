"""Benchmark: ``ingest`` of a one-hour 1 kHz log (3.6 million lines) vs a plain pandas read.

Run: ``python -m valvectl.bench.ingest [--out docs/bench-ingest.md] [--hours 1]``.
Generates the log with :mod:`valvectl.synth.logs` (rigid cone, damaged, seed 0) in a
temporary folder, then times, in the same process and run:

1. ``pandas.read_csv`` of the same file (C engine, no checks: the floor any tolerant
   reader is compared with; it does not survive the damage, so it is run with
   ``on_bad_lines="skip"`` and mixed types coerced afterwards);
2. :func:`valvectl.sensors.parse.parse_log` alone (with NumPy's huge pages off, as
   ``ingest`` runs it: :func:`valvectl.app.sensors.small_pages`);
3. the whole ingest as ``valvectl ingest`` runs it (:func:`valvectl.app.sensors.ingest`
   and :func:`valvectl.io.sensors_h5.write_sensors`: parse, clock, calibration, HDF5
   write), in-process, best of 3.

Benchmarks are not tests: this writes numbers, it asserts nothing.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import tempfile
import time
from pathlib import Path


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def run(hours: float = 1.0, repeats: int = 3) -> dict:
    import numpy as np
    import pandas as pd

    from valvectl.app.sensors import default_rig, small_pages
    from valvectl.app.sensors import ingest as ingest_app
    from valvectl.io.sensors_h5 import write_sensors
    from valvectl.sensors.parse import parse_log
    from valvectl.synth.logs import render_log, scenario

    rig, rig_text = default_rig()
    rng = np.random.default_rng(0)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    tr = scenario("rigid", rng, rate_hz=1000.0, duration_scale=hours * 3600.0 / 40.0)
    data, tab = render_log(tr, rig, rng)
    t_gen = time.perf_counter() - t0
    res: dict = {
        "n_lines": data.count(b"\n") + 1,
        "bytes": len(data),
        "n_well_formed": len(tab["line_number"]),
        "generate_s": t_gen,
    }
    with tempfile.TemporaryDirectory() as d:
        rig_path = Path(d) / "rig.toml"
        rig_path.write_text(rig_text)
        log = Path(d) / "hour.log"
        log.write_bytes(data)
        out = Path(d) / "hour.h5"
        times = {"pandas_read_csv": [], "parse_log": [], "ingest_whole": []}
        for _ in range(repeats):
            a = time.perf_counter()
            # told where the header is (line 3, after the junk), as a user would
            df = pd.read_csv(
                log,
                skiprows=2,
                on_bad_lines="skip",
                engine="c",
                encoding="latin-1",
                low_memory=False,
            )
            for c in df.columns:
                pd.to_numeric(df[c], errors="coerce")
            times["pandas_read_csv"].append(time.perf_counter() - a)
            a = time.perf_counter()
            buf = log.read_bytes()
            with small_pages():  # as ingest runs it (no transparent huge pages)
                pl = parse_log(buf, sep=",", expected=rig.columns_needed())
            times["parse_log"].append(time.perf_counter() - a)
            a = time.perf_counter()
            r = ingest_app([log], rig=rig_path)
            write_sensors(out, r.result, r.provenance())
            times["ingest_whole"].append(time.perf_counter() - a)
            if "pandas_clean" not in times:
                times["pandas_clean"] = []
            # the floor: pandas on a clean copy (header + the kept lines only)
            clean = Path(d) / "clean.log"
            lines = buf.split(b"\n")
            keep_idx = (pl.line_number - 1).tolist()
            clean.write_bytes(
                b"t_us,p_raw,q_raw,trig\n" + b"\n".join(lines[i] for i in keep_idx) + b"\n"
            )
            a = time.perf_counter()
            pd.read_csv(clean, engine="c")
            times["pandas_clean"].append(time.perf_counter() - a)
        res["kept_by_parse_log"] = int(pl.values.shape[0])
        res["rows_pandas"] = int(len(df))
    res["seconds_best"] = {k: min(v) for k, v in times.items()}
    res["seconds_all"] = times
    res["machine"] = f"{_cpu()}, {os.cpu_count()} logical cores, {platform.platform()}"
    res["python"] = platform.python_version()
    res["load_before"] = ", ".join(f"{x:.2f}" for x in load0)
    res["load"] = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    res["date_utc"] = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return res


def markdown(r: dict) -> str:
    b = r["seconds_best"]
    return "\n".join(
        [
            "# Benchmark: `valvectl ingest` of a one-hour 1 kHz log",
            "",
            f"- date: {r['date_utc']}",
            f"- machine: {r['machine']}, Python {r['python']}",
            "- command: `.venv/bin/python -m valvectl.bench.ingest --out docs/bench-ingest.md`",
            f"- input: synthetic rigid-cone log (seed 0, all damage kinds), {r['n_lines']:,} "
            f"lines, {r['bytes'] / 1e6:.1f} MB, {r['n_well_formed']:,} well-formed data lines "
            f"(generated in {r['generate_s']:.1f} s)",
            "",
            "| step | best of 3 (s) |",
            "|---|---|",
            f"| plain `pandas.read_csv` (C engine, header row given, bad lines skipped, "
            f"mixed columns coerced; no checks, no calibration) "
            f"| {b['pandas_read_csv']:.2f} |",
            f"| plain `pandas.read_csv` of a clean copy (kept lines only: the floor) "
            f"| {b['pandas_clean']:.2f} |",
            f"| `parse_log` (vectorised checks + pandas C parser) | {b['parse_log']:.2f} |",
            f"| whole `valvectl ingest` in-process (parse, clock, calibration, HDF5) "
            f"| {b['ingest_whole']:.2f} |",
            "",
            f"Ratio to the floor (the clean pandas read), same run: `parse_log` "
            f"**{b['parse_log'] / b['pandas_clean']:.2f}x**, whole ingest "
            f"**{b['ingest_whole'] / b['pandas_clean']:.2f}x** (in-process, warm: no "
            "interpreter or import time; the whole-process ratio is in BENCHMARKS.md, "
            '"Ingest, whole process").',
            "",
            f"`parse_log` kept {r['kept_by_parse_log']:,} rows (before clock checks); "
            f"pandas returned {r['rows_pandas']:,} rows, silently keeping damaged lines as "
            "NaN rows or dropping them without saying which.",
            f"Load averages (1/5/15 min) before the run: {r.get('load_before', '?')}; "
            f"after: {r['load']}.",
            "Targets: under 10 s for the whole ingest (issue 3); whole-process <= 3x the "
            "clean pandas read (issue 17).",
            "",
        ]
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--hours", type=float, default=1.0)
    a = ap.parse_args()
    r = run(a.hours)
    md = markdown(r)
    print(md)
    if a.out is not None:
        from valvectl.io.atomic import write_text_atomic

        write_text_atomic(a.out, md)


if __name__ == "__main__":
    main()
