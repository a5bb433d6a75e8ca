"""Benchmark: start-up of every light command, whole-process, and the modules it loads.

Run: ``python -m valvectl.bench.startup [--out docs/bench-startup.md] [--repeats 5]``
(``valvectl bench`` includes it as the ``startup`` section).

For each command (inputs made in a temporary folder: a small ingest for ``fit-c``, a
10-run simulate for ``fit-wait``; ``video-info`` on the repository's sample video):

- whole-process wall time and CPU time (user + sys of the child) of ``valvectl ...``,
  best of ``repeats`` after one warm-up run (numba cache warm, files in the page cache);
  CPU time is the figure to compare on a loaded machine (wall time there includes
  waiting for a core);
- ``python -X importtime``: the summed import time and the three top-level packages
  with the largest self time;
- which of the heavy modules (numba, scipy.linalg, dask, scipy, h5py, pandas, rich,
  pydantic) the command loaded.

Floors in the same run: ``python -c pass``, ``import numpy``, ``import typer``.
Benchmarks are not tests: this writes numbers, it asserts nothing
(tests/test_cli_startup.py asserts the modules).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

#: modules a light command must not load (issue 17): the compiled kernels, dense
#: linear algebra, the distributed executor
FORBIDDEN = ("numba", "scipy.linalg", "dask")
#: modules worth knowing about at start-up (reported, not forbidden)
WATCHED = FORBIDDEN + (
    "scipy",
    "h5py",
    "pandas",
    "cv2",
    "rich",
    "pydantic",
    "importlib.metadata",
    "numpy",
    "matplotlib",
)

#: a snippet run as ``python -c``: runs the CLI with argv, then writes the watched
#: modules that are loaded to the file named by VALVECTL_MODULES_OUT
_PROBE = (
    "import json, os, sys\n"
    "from valvectl.cli.app import main\n"
    "try:\n"
    "    main(sys.argv[1:])\n"
    "except SystemExit:\n"
    "    pass\n"
    "finally:\n"
    "    w = json.loads(os.environ['VALVECTL_WATCHED'])\n"
    "    with open(os.environ['VALVECTL_MODULES_OUT'], 'w') as fh:\n"
    "        json.dump(sorted(m for m in w if m in sys.modules), fh)\n"
)


def _exe() -> tuple[str, str]:
    py = sys.executable
    cli = str(Path(py).with_name("valvectl"))
    return py, cli


def _timed(cmd: list[str], env: dict, repeats: int) -> dict:
    """Best wall and CPU time of ``repeats`` runs after one warm-up; exit code of the
    last."""
    walls, cpus = [], []
    rc = None
    for i in range(repeats + 1):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        p = subprocess.run(
            cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, check=False
        )
        w = time.perf_counter() - t
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        rc = p.returncode
        if i:  # the first run warms caches
            walls.append(w)
            cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    return {
        "wall_s": min(walls),
        "wall_median_s": sorted(walls)[len(walls) // 2],
        "cpu_s": min(cpus),
        "rc": rc,
    }


def parse_importtime(text: str) -> dict:
    """Sum of the top-level cumulative import times and self time per top-level package
    from ``python -X importtime`` stderr."""
    total = 0
    per: Counter = Counter()
    for line in text.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        self_us, cum_us, name = line.split(":", 1)[1].split("|")
        depth = len(name) - len(name.lstrip(" "))
        if depth <= 1:
            total += int(cum_us)
        per[name.strip().split(".")[0]] += int(self_us)
    return {"import_s": total / 1e6, "top": [(k, v / 1e6) for k, v in per.most_common(3)]}


def _modules(py: str, args: list[str], env: dict) -> list[str]:
    with tempfile.NamedTemporaryFile("r", suffix=".json", delete=False) as fh:
        out = fh.name
    try:
        e = dict(env, VALVECTL_MODULES_OUT=out, VALVECTL_WATCHED=json.dumps(WATCHED))
        # -P: no current directory on sys.path (a source tree there would shadow the
        # installed package)
        subprocess.run(
            [py, "-P", "-c", _PROBE, *args],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=e,
            check=False,
        )
        return json.loads(Path(out).read_text() or "[]")
    except (OSError, ValueError):
        return ["?"]
    finally:
        os.unlink(out)


def _importtime(py: str, args: list[str], env: dict) -> dict:
    code = "import sys; from valvectl.cli.app import main; main(sys.argv[1:])"
    p = subprocess.run(
        [py, "-P", "-X", "importtime", "-c", code, *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        check=False,
    )
    return parse_importtime(p.stderr)


def _sample_video() -> Path | None:
    root = Path(__file__).resolve().parents[2] / "sample_data" / "video"
    for name in ("closure_bright.avi", "closure_dark.tif"):
        if (root / name).is_file():
            return root / name
    return None


def commands(d: Path, env: dict) -> list[tuple[str, list[str]]]:
    """The measured commands; makes their inputs in ``d``."""
    py, cli = _exe()
    repo = Path(__file__).resolve().parents[2]
    cone = repo / "configs" / "cone_alpha10.toml"
    rig = repo / "sample_data" / "logs" / "rig.toml"
    log = repo / "sample_data" / "logs" / "soft_ramp.log"
    sensors, sim = d / "sensors.h5", d / "sim.h5"
    cmds: list[tuple[str, list[str]]] = [
        ("--version", ["--version"]),
        ("--help", ["--help"]),
        ("threshold --json", ["threshold", "--json"]),
        ("calibrate --ratio 0.461 --json", ["calibrate", "--ratio", "0.461", "--json"]),
    ]
    if cone.is_file():
        cmds.append(("params CONE --json", ["params", str(cone), "--json"]))
    if rig.is_file() and log.is_file() and cone.is_file():
        subprocess.run(
            [cli, "-q", "ingest", str(log), "--rig", str(rig), "--out", str(sensors)],
            env=env,
            check=True,
            capture_output=True,
        )
        cmds.append(
            (
                "fit-c SENSORS --cone CONE --json",
                ["fit-c", str(sensors), "--cone", str(cone), "--json"],
            )
        )
    subprocess.run(
        [cli, "-q", "simulate", "--u0", "0.29:0.32:4", "--n-runs", "100", "--out", str(sim)],
        env=env,
        check=True,
        capture_output=True,
    )
    cmds.append(("fit-wait SIM --json", ["fit-wait", str(sim), "--json"]))
    vid = _sample_video()
    if vid is not None:
        cmds.append(("video-info VIDEO --json", ["video-info", str(vid), "--json"]))
    if rig.is_file() and log.is_file():
        cmds.append(
            (
                "ingest LOG (1,261 lines)",
                ["-q", "ingest", str(log), "--rig", str(rig), "--out", str(d / "s2.h5")],
            )
        )
    cmds.append(
        (
            "simulate --u0 0.3 --n-runs 10 (bounds the time to the first step)",
            ["-q", "simulate", "--u0", "0.3", "--n-runs", "10", "--out", str(d / "s10.h5")],
        )
    )
    return cmds


def run(repeats: int = 5, *, ingest_lines: float | None = 1e6) -> dict:
    py, cli = _exe()
    env = dict(os.environ, MPLBACKEND="Agg")
    load0 = os.getloadavg()
    rows = []
    floors = [
        ("python -c pass", [py, "-c", "pass"]),
        ("python -c 'import numpy'", [py, "-c", "import numpy"]),
        ("python -c 'import typer'", [py, "-c", "import typer"]),
    ]
    for name, cmd in floors:
        rows.append({"command": name, "floor": True, **_timed(cmd, env, repeats)})
    with tempfile.TemporaryDirectory() as tmp:
        for name, args in commands(Path(tmp), env):
            r = {
                "command": f"valvectl {name}",
                "floor": False,
                **_timed([cli, *args], env, repeats),
            }
            r.update(_importtime(py, args, env))
            r["modules"] = _modules(py, args, env)
            r["forbidden"] = [m for m in FORBIDDEN if m in r["modules"]]
            rows.append(r)
    load1 = os.getloadavg()
    ing = None if not ingest_lines else ingest_whole_process(ingest_lines, repeats=5)
    return {
        "rows": rows,
        "repeats": repeats,
        "load_before": load0,
        "load_after": load1,
        "ingest": ing,
        "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} "
        f"logical cores, {platform.platform()}, Python "
        f"{platform.python_version()}",
    }


#: prepended to a child's ``python -c`` code: at exit, write the process's peak RSS
#: (``VmHWM`` of /proc/self/status, kB) to the file named by VALVECTL_HWM_OUT. (The
#: child's ``ru_maxrss`` would include the forked parent's memory from before ``exec``.)
_HWM = (
    "import atexit, os\n"
    "def _hwm():\n"
    "    try:\n"
    "        kb = [ln.split()[1] for ln in open('/proc/self/status') if ln.startswith('VmHWM')]\n"
    "        open(os.environ['VALVECTL_HWM_OUT'], 'w').write(kb[0] if kb else '')\n"
    "    except OSError:\n"
    "        pass\n"
    "atexit.register(_hwm)\n"
)


def _child(code: str, args: list[str], env: dict) -> dict:
    """``python -P -c code args`` in a child process: wall time, user and system CPU
    (``os.wait4``), peak RSS (MB; None where /proc is missing)."""
    py, _ = _exe()
    with tempfile.NamedTemporaryFile("r", suffix=".hwm", delete=False) as fh:
        hwm = fh.name
    try:
        e = dict(env, VALVECTL_HWM_OUT=hwm)
        t = time.perf_counter()
        p = subprocess.Popen(
            [py, "-P", "-c", _HWM + code, *args],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=e,
        )
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t
        p.returncode = os.waitstatus_to_exitcode(status)
        text = Path(hwm).read_text().strip()
    finally:
        os.unlink(hwm)
    return {
        "wall_s": wall,
        "user_s": ru.ru_utime,
        "sys_s": ru.ru_stime,
        "cpu_s": ru.ru_utime + ru.ru_stime,
        "maxrss_mb": int(text) / 1024 if text else None,
        "rc": p.returncode,
    }


#: ``valvectl ARGS`` as the console script runs it
_CLI = "import sys\nfrom valvectl.cli.app import main\nmain(sys.argv[1:])\n"


def _best(runs: list[dict]) -> dict:
    """Best wall and best CPU over the runs; user/sys/RSS of the best-CPU run."""
    c = min(runs, key=lambda r: r["cpu_s"])
    return {
        "wall_s": min(r["wall_s"] for r in runs),
        "cpu_s": c["cpu_s"],
        "user_s": c["user_s"],
        "sys_s": c["sys_s"],
        "maxrss_mb": c["maxrss_mb"],
        "cpu_all_s": [r["cpu_s"] for r in runs],
        "rc": runs[-1]["rc"],
    }


#: run in a fresh interpreter: the stages of ``valvectl ingest`` (CPU s and page faults
#: of each), as JSON on stdout
_STAGES = """
import json, resource, sys, time
def mark():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return (r.ru_utime + r.ru_stime, r.ru_minflt)
log, rig, out = sys.argv[1:4]
m0 = mark()
import valvectl.cli.app, numpy, pandas, h5py
import valvectl.sensors.pipeline as pp
from valvectl.app.sensors import ingest
from valvectl.io.sensors_h5 import write_sensors
m1 = mark()
parse = [0.0, 0]
orig = pp.parse_stream
def timed(*a, **k):
    s = mark()
    r = orig(*a, **k)
    e = mark()
    parse[0] += e[0] - s[0]
    parse[1] += e[1] - s[1]
    return r
pp.parse_stream = timed
r = ingest([log], rig=rig)
m2 = mark()
write_sensors(out, r.result, r.provenance())
m3 = mark()
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({
    "imports": [m1[0] - m0[0], m1[1] - m0[1]],
    "parse": parse,
    "clock_calibration": [m2[0] - m1[0] - parse[0], m2[1] - m1[1] - parse[1]],
    "provenance_hdf5": [m3[0] - m2[0], m3[1] - m2[1]],
    "maxrss_mb": rss,
}))
"""


def ingest_whole_process(n_lines: float = 1e6, repeats: int = 5) -> dict:
    """Whole-process ``valvectl ingest`` of a ~``n_lines`` messy log (the rigid-cone
    scenario of valvectl/bench/ingest.py, damaged, seed 0) against a whole-process bare
    ``pandas.read_csv`` of its clean lines (header + the lines ingest keeps), in the same
    run (both ``python -P -c``, the ingest's code as the console script's): one warm-up
    each, then ``repeats`` rounds alternating the two (best of each);
    CPU user and sys, peak RSS; the ingest's stages in a fresh interpreter (best CPU
    of 3); the peak RSS of ingests of a quarter and 3x the log (the memory's slope)."""
    import numpy as np

    from valvectl.app.sensors import default_rig
    from valvectl.sensors.parse import BLOCK_BYTES, parse_log
    from valvectl.synth.logs import render_log, scenario

    py, _ = _exe()
    env = dict(os.environ, MPLBACKEND="Agg")
    rig, rig_text = default_rig()

    def make(n):
        rng = np.random.default_rng(0)
        # the scenario makes 1000 lines/s over 40 s x duration_scale
        tr = scenario("rigid", rng, rate_hz=1000.0, duration_scale=n / 40_000.0)
        return render_log(tr, rig, rng)[0]

    data = make(n_lines)
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as d:
        rig_path, log, clean = Path(d) / "rig.toml", Path(d) / "big.log", Path(d) / "clean.csv"
        rig_path.write_text(rig_text)
        log.write_bytes(data)
        pl = parse_log(data, sep=",", expected=rig.columns_needed())
        lines = data.split(b"\n")
        keep = (pl.line_number - 1).tolist()
        clean.write_bytes(b"t_us,p_raw,q_raw,trig\n" + b"\n".join(lines[i] for i in keep) + b"\n")
        del lines, pl
        out = str(Path(d) / "big.h5")
        ing_args = ["-q", "ingest", str(log), "--rig", str(rig_path), "--out", out]
        pd_code = f"import pandas as pd\npd.read_csv({str(clean)!r}, engine='c')\n"
        ing_runs, pd_runs = [], []
        for i in range(repeats + 1):  # alternating; the first round warms caches
            a, b = _child(_CLI, ing_args, env), _child(pd_code, [], env)
            if i:
                ing_runs.append(a)
                pd_runs.append(b)
        stages = []
        for _ in range(3):
            p = subprocess.run(
                [py, "-P", "-c", _STAGES, str(log), str(rig_path), out],
                capture_output=True,
                text=True,
                env=env,
                check=True,
            )
            stages.append(json.loads(p.stdout.strip().splitlines()[-1]))
        stage = min(stages, key=lambda x: sum(v[0] for k, v in x.items() if k != "maxrss_mb"))
        rss = {}
        for factor in (0.25, 3.0):
            log2 = Path(d) / f"x{factor}.log"
            d2 = make(n_lines * factor)
            log2.write_bytes(d2)
            n2 = d2.count(b"\n") + 1
            del d2
            a2 = ["-q", "ingest", str(log2), "--rig", str(rig_path), "--out", out]
            rss[n2] = min(_child(_CLI, a2, env)["maxrss_mb"] for _ in range(2))
            log2.unlink()
    ing, pdr = _best(ing_runs), _best(pd_runs)
    n_total = data.count(b"\n") + 1
    rss[n_total] = ing["maxrss_mb"]
    ns = sorted(rss)
    slope = (rss[ns[-1]] - rss[ns[0]]) * 1024 * 1024 / (ns[-1] - ns[0])  # bytes per line
    return {
        "n_lines": n_total,
        "bytes": len(data),
        "n_kept": len(keep),
        "ingest": ing,
        "pandas": pdr,
        "ratio_wall": ing["wall_s"] / pdr["wall_s"],
        "ratio_cpu": ing["cpu_s"] / pdr["cpu_s"],
        "stages": stage,
        "rss_by_lines": {str(k): rss[k] for k in ns},
        "rss_bytes_per_line": slope,
        "rss_intercept_mb": rss[ns[0]] - slope * ns[0] / 1024 / 1024,
        "block_mb": BLOCK_BYTES / 2**20,
        "load_before": load0,
        "load_after": os.getloadavg(),
        "repeats": repeats,
    }


def ingest_markdown(r: dict) -> str:
    lb, la = r["load_before"], r["load_after"]
    i, p, st = r["ingest"], r["pandas"], r["stages"]
    rss = ", ".join(f"{int(k):,} lines: {v:.0f} MB" for k, v in r["rss_by_lines"].items())
    rows = [
        ("imports (CLI, numpy, pandas, h5py, valvectl)", "imports"),
        ("parse (checks + pandas C parser, in blocks)", "parse"),
        ("clock repair, calibration, trigger", "clock_calibration"),
        ("provenance (hash of the log) + HDF5 write", "provenance_hdf5"),
    ]
    return "\n".join(
        [
            "Whole-process `valvectl -q ingest` (its console script's code run as "
            "`python -P -c`) of a messy log of "
            f"{r['n_lines']:,} lines ({r['bytes'] / 1e6:.1f} MB; {r['n_kept']:,} kept) against "
            "a whole-process bare `pandas.read_csv` of its clean lines (a fresh `python -c`), "
            f"in the same run, alternating, best of {r['repeats']} after a warm-up; load "
            f"averages before {lb[0]:.2f}/{lb[1]:.2f}/{lb[2]:.2f}, after "
            f"{la[0]:.2f}/{la[1]:.2f}/{la[2]:.2f}.",
            "",
            "| | wall (s) | CPU (s) | user (s) | sys (s) | peak RSS (MB) |",
            "|---|---:|---:|---:|---:|---:|",
            f"| `valvectl ingest` | {i['wall_s']:.3f} | {i['cpu_s']:.3f} | {i['user_s']:.3f} "
            f"| {i['sys_s']:.3f} | {i['maxrss_mb']:.0f} |",
            f"| bare pandas read of the clean lines | {p['wall_s']:.3f} | {p['cpu_s']:.3f} "
            f"| {p['user_s']:.3f} | {p['sys_s']:.3f} | {p['maxrss_mb']:.0f} |",
            f"| **ratio** | **{r['ratio_wall']:.2f}x** | **{r['ratio_cpu']:.2f}x** | | | |",
            "",
            "CPU of every round (s): ingest "
            + ", ".join(f"{x:.2f}" for x in i["cpu_all_s"])
            + "; pandas "
            + ", ".join(f"{x:.2f}" for x in p["cpu_all_s"])
            + ".",
            "",
            "Where the ingest's time goes (a fresh interpreter running the same stages, best "
            "of 3):",
            "",
            "| stage | CPU (s) | minor page faults |",
            "|---|---:|---:|",
            *[f"| {name} | {st[k][0]:.3f} | {st[k][1]:,} |" for name, k in rows],
            "",
            f"Memory: peak RSS {rss}: about {r['rss_intercept_mb']:.0f} MB (interpreter, "
            f"libraries, {r.get('block_mb', 2):g} MB parse blocks) + "
            f"{r['rss_bytes_per_line']:.0f} bytes per kept "
            "line (the kept rows are held: the clock repair needs the whole time column; "
            "docs/sensors.md).",
            "",
        ]
    )


def markdown(r: dict) -> str:
    lb, la = r["load_before"], r["load_after"]
    lines = [
        "# Start-up of each command (whole process, warm)",
        "",
        f"{r['date']}; {r['machine']}; load averages (1/5/15 min) before "
        f"{lb[0]:.2f}/{lb[1]:.2f}/{lb[2]:.2f}, after {la[0]:.2f}/{la[1]:.2f}/{la[2]:.2f}. "
        f"Best of {r['repeats']} runs after a warm-up. CPU = user + sys of the process: "
        "on a loaded machine compare CPU (wall includes waiting for a core). Import = "
        "the sum of `python -X importtime` (one run, includes the import time that "
        "commands spend in imports done inside the command). Light commands must not "
        "load " + ", ".join(FORBIDDEN) + " (tests/test_cli_startup.py).",
        "",
        "| command | wall (s) | CPU (s) | import (s) | largest imports (self) | "
        "heavy modules loaded |",
        "|---|---:|---:|---:|---|---|",
    ]
    for x in r["rows"]:
        if x["floor"]:
            lines.append(
                f"| floor: `{x['command']}` | {x['wall_s']:.3f} | {x['cpu_s']:.3f} | | | |"
            )
            continue
        top = ", ".join(f"{k} {v:.3f}" for k, v in x["top"])
        mods = ", ".join(
            f"**{m}**" if m in x["forbidden"] else m
            for m in x["modules"]
            if m not in ("numpy", "importlib.metadata")
        )
        rc = "" if x["rc"] == 0 else f" (exit {x['rc']})"
        lines.append(
            f"| `{x['command']}`{rc} | {x['wall_s']:.3f} | {x['cpu_s']:.3f} | "
            f"{x['import_s']:.3f} | {top} | {mods or '-'} |"
        )
    lines.append("")
    if r.get("ingest"):
        lines += ["## Ingest, whole process", "", ingest_markdown(r["ingest"])]
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, help="write the Markdown here (default: stdout)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, help="also write the raw numbers here")
    a = ap.parse_args(argv)
    res = run(a.repeats)
    md = markdown(res)
    if a.json:
        from valvectl.io.atomic import write_text_atomic

        write_text_atomic(a.json, json.dumps(res, indent=1))
    if a.out:
        from valvectl.io.atomic import write_text_atomic

        write_text_atomic(a.out, md)
    else:
        sys.stdout.write(md)


if __name__ == "__main__":  # pragma: no cover
    main()
