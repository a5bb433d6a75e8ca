"""The CLI's wiring: every command module is imported explicitly (an import error fails
loudly instead of dropping commands); the bench section of the video analysis
(valvectl.app.bench) calls its ``markdown`` with the one signature it has (no TypeError
retry)."""

from __future__ import annotations

import subprocess
import sys


def test_every_command_module_is_registered():
    from pathlib import Path

    import typer

    import valvectl.cli
    from valvectl.cli.app import COMMAND_MODULES, app

    names = {m.__name__.rsplit(".", 1)[1] for m in COMMAND_MODULES}
    on_disk = {p.stem for p in Path(valvectl.cli.__file__).parent.glob("*_cmds.py")}
    # every command module is in the list, except the synth ones (added to `synth`)
    assert names == {n for n in on_disk if not n.startswith("synth")}
    # pulse-scan lives in sim_cmds, identify in fit_cmds, all of synth in synth_cmds
    assert {
        "sim_cmds",
        "fit_cmds",
        "sensor_cmds",
        "video_cmds",
        "analyze_cmds",
        "bench_cmds",
        "figures_cmds",
    } <= names
    cmds = set(typer.main.get_command(app).commands)
    assert {
        "simulate",
        "ingest",
        "analyze-video",
        "bench",
        "figures",
        "synth",
        "identify",
        "pulse-scan",
    } <= cmds


def test_an_import_error_in_a_command_module_is_not_skipped():
    # a command module that cannot be imported (here: blocked) stops the CLI loudly
    code = "import sys; sys.modules['valvectl.cli.video_cmds'] = None\nimport valvectl.cli.app\n"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert "Traceback" in r.stderr and "video_cmds" in r.stderr  # ModuleNotFoundError


def test_bench_video_analyze_section_calls_markdown_once(monkeypatch):
    from valvectl.app import bench as bench_app
    from valvectl.bench import video_analyze as va

    calls = []

    def markdown(rec, command):
        calls.append((rec, command))
        return f"md {rec['frames']}"

    monkeypatch.setattr(va, "run", lambda: {"frames": 7})
    monkeypatch.setattr(va, "markdown", markdown)
    assert bench_app._video_analyze() == "md 7"
    assert len(calls) == 1 and "video_analyze" in calls[0][1]

    def broken(rec, command):
        raise TypeError("a real bug")

    monkeypatch.setattr(va, "markdown", broken)
    text, reason = bench_app._other("video_analyze", bench_app._video_analyze)
    assert text is None and "TypeError: a real bug" in reason  # reported, not retried
