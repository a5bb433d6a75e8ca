"""CLI conventions (issue 12, item 3; issue 11's thin CLI): help on every option of every
command and printed as written (no rich markup), Enum choices, ``-q`` after the command,
shell completion, ``simulate --json`` against the written /sim, the first-compile note,
``valvectl plot FILE.h5`` and ``figures plot --format``."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _commands():
    """(path, click command) of every leaf command, walking the click tree."""
    import typer

    from valvectl.cli.app import app

    todo, out = [((), typer.main.get_command(app))], []
    while todo:
        path, cmd = todo.pop()
        sub = getattr(cmd, "commands", None)
        if sub:
            todo += [((*path, n), c) for n, c in sub.items()]
        else:
            out.append((path, cmd))
    return sorted(out, key=lambda pc: pc[0])


def _squash(text: str) -> str:
    return re.sub(r"\s+", "", text)


def test_every_option_and_argument_of_every_command_has_help():
    cmds = _commands()
    assert len(cmds) >= 25  # simulate ... figures makefile, synth trials, plot
    missing = [
        (" ".join(p), prm.name)
        for p, c in cmds
        for prm in c.params
        if not (getattr(prm, "help", None) or "").strip() and not prm.hidden
    ]
    assert missing == []


def test_help_prints_the_source_help_strings_literally(invoke_cli):
    # every option's help text (as in the source) appears in `COMMAND --help`, up to
    # line wrapping: no rich markup eats [dask] or turns A:B:N into an emoji
    for path, cmd in _commands():
        code, out, err = invoke_cli(*path, "--help")
        assert code == 0, (path, err)
        page = _squash(out)
        for prm in cmd.params:
            if getattr(prm, "help", None) and not prm.hidden:
                assert _squash(prm.help) in page, (path, prm.name)
        assert "\U0001f171" not in out  # the "A🅱N" garbling of A:B:N
    _, out, _ = invoke_cli("spike-scan", "--help")
    assert "START:STOP:N" in out and "valvectl[dask]" in _squash(out)
    _, out, _ = invoke_cli("analyze-video", "--help")
    assert "A:B[:STEP]" in out and "Python slice" in out and "linspace" in out


def test_fixed_sets_are_choices(invoke_cli):
    # Typer shows an Enum option's choices in its help (the usage line of the option)
    for cmd, choices in (
        (("simulate",), "none|ou|white|spike|quenched|quenched+ou"),
        (("simulate",), "euler|heun|rk4"),
        (("analyze-video",), "auto|bright|dark"),
        (("fit-wait",), "profile|wald"),
        (("fit-wait",), "censored|diverged|truncated"),
        (("identify",), "sqrt|linear"),
        (("synth", "video"), "auto|avi|tiff|both"),
        (("synth", "trials"), "sample|bench"),
    ):
        code, out, _ = invoke_cli(*cmd, "--help")
        assert code == 0 and choices in out, (cmd, choices)


def test_bad_choice_is_a_usage_error(invoke_cli):
    code, _, err = invoke_cli("simulate", "--out", "x.h5", "--u0", "0.3", "--noise", "pink")
    assert code == 2 and "pink" in err


def test_quiet_after_the_command(invoke_cli):
    code, out, err = invoke_cli("threshold")
    assert code == 0 and "U0_star" in err
    for args in (("threshold", "-q"), ("threshold", "--quiet"), ("-q", "threshold")):
        code, out, err = invoke_cli(*args)
        assert (code, out, err) == (0, "", ""), args
    code, out, err = invoke_cli("threshold", "-q", "--json")  # -q never silences --json
    assert code == 0 and json.loads(out)["U0_star"] == pytest.approx(0.2936, abs=1e-3)


def test_quiet_ingest_prints_no_summary(invoke_cli, tmp_path):
    log, rig = ROOT / "sample_data/logs/rigid.log", ROOT / "sample_data/logs/rig.toml"
    code, _, err = invoke_cli("ingest", log, "--rig", rig, "--out", tmp_path / "a.h5")
    assert code == 0 and "ingest:" in err
    code, out, err = invoke_cli("-q", "ingest", log, "--rig", rig, "--out", tmp_path / "b.h5")
    assert (code, out, err) == (0, "", "")
    code, _, err = invoke_cli("ingest", log, "--rig", rig, "--out", tmp_path / "c.h5", "-q")
    assert (code, err) == (0, "")


def test_shell_completion_script_and_completions():
    import os

    run = [sys.executable, "-c", "from valvectl.cli.app import main; main()"]
    r = subprocess.run(
        [*run, "--show-completion", "bash"], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert "complete -o default -F _valvectl_completion valvectl" in r.stdout
    assert "_VALVECTL_COMPLETE=complete_bash" in r.stdout
    # what the installed script asks for: the completions of a partial command line
    for words, cword, want in (
        ("valvectl sim", "1", "simulate"),
        ("valvectl simulate --noi", "2", "--noise"),
        ("valvectl simulate --noise q", "3", "quenched+ou"),
    ):
        env = {
            **os.environ,
            "_VALVECTL_COMPLETE": "complete_bash",
            "COMP_WORDS": words,
            "COMP_CWORD": cword,
        }
        r = subprocess.run(run, capture_output=True, text=True, timeout=120, env=env)
        assert want in r.stdout.split(), (words, r.stdout, r.stderr)


def _inverted_cdf(x: np.ndarray, q: float) -> float:
    """The smallest sample value with an empirical CDF >= q (independent of numpy)."""
    s = sorted(x.tolist())
    return s[max(0, int(np.ceil(q * len(s))) - 1)]


def test_simulate_json_per_u0_matches_the_written_ensemble(invoke_cli, tmp_path):
    out = tmp_path / "sim.h5"
    code, stdout, err = invoke_cli(
        "simulate",
        "--u0",
        "0.15,0.30,0.33",
        "--n-runs",
        "300",
        "--seed",
        "4",
        "--out",
        out,
        "--json",
    )
    assert code == 0, err
    js = json.loads(stdout)
    with h5py.File(out) as f:
        u0, tw, tl = f["sim/U0"][...], f["sim/t_wait"][...], f["sim/t_laminar"][...]
    assert js["n_runs"] == 300 and len(js["per_U0"]) == 3
    for i, row in enumerate(js["per_U0"]):
        assert row["U0"] == pytest.approx(u0[i])
        frac = np.isfinite(tw[i]).mean()
        assert row["diverged"] == pytest.approx(frac)
        for key, q in (
            ("t_wait_q05", 0.05),
            ("t_wait_q25", 0.25),
            ("t_wait_q75", 0.75),
            ("t_wait_q95", 0.95),
        ):
            want = _inverted_cdf(tw[i], q)
            assert row[key] == (pytest.approx(want) if np.isfinite(want) else None), key
        med = row["t_wait_median"]
        assert med == (pytest.approx(np.median(tw[i])) if frac > 0.5 else None)
        assert row["t_laminar"] == (pytest.approx(tl[i]) if np.isfinite(tl[i]) else None)
    # below the threshold nothing diverges (all None), well above it everything does
    assert js["per_U0"][0]["diverged"] == 0 and js["per_U0"][0]["t_wait_q05"] is None
    last = js["per_U0"][2]
    assert last["diverged"] == 1
    assert last["t_wait_q05"] <= last["t_wait_q25"] <= last["t_wait_median"]
    assert last["t_wait_median"] <= last["t_wait_q75"] <= last["t_wait_q95"]


def test_first_compile_note(invoke_cli, tmp_path, monkeypatch):
    # the njit kernels' note (the ahead-of-time kernel's: tests/test_sim_aot.py)
    from valvectl import _numba_cache
    from valvectl.sim import aot

    aot.reset()
    monkeypatch.setenv(aot.BACKEND_ENV, "numba")

    code, _, err = invoke_cli(
        "simulate", "--u0", "0.3", "--n-runs", "10", "--out", tmp_path / "a.h5"
    )
    assert code == 0 and "compiling kernels" not in err
    assert not _numba_cache.is_cold("kernel")  # the run above left compiled kernels
    monkeypatch.setattr(_numba_cache, "is_cold", lambda module="kernel": True)
    code, _, err = invoke_cli(
        "simulate", "--u0", "0.3", "--n-runs", "10", "--out", tmp_path / "b.h5"
    )
    assert code == 0 and "compiling kernels (once, ~10-20 s" in err
    code, _, err = invoke_cli(
        "-q", "simulate", "--u0", "0.3", "--n-runs", "10", "--out", tmp_path / "c.h5"
    )
    assert code == 0 and err == ""
    aot.reset()


def _ink(png: Path) -> float:
    import matplotlib.image as mpimg

    grey = mpimg.imread(png)[..., :3].mean(axis=2)
    return float((grey < 0.5).mean())


def test_plot_quick_look_of_each_product(invoke_cli, tmp_path):
    sim, spk = tmp_path / "sim.h5", tmp_path / "spike.h5"
    assert invoke_cli("simulate", "--u0", "0.3,0.32", "--n-runs", "200", "--out", sim)[0] == 0
    assert (
        invoke_cli(
            "spike-scan", "--u0", "0.2,0.25", "--tol", "1e-2", "--grid", "0.5,1", "--out", spk
        )[0]
        == 0
    )
    sens = tmp_path / "sens.h5"
    assert (
        invoke_cli(
            "ingest",
            ROOT / "sample_data/logs/rigid.log",
            "--rig",
            ROOT / "sample_data/logs/rig.toml",
            "--out",
            sens,
        )[0]
        == 0
    )
    for src in (sim, spk, sens):
        png = tmp_path / f"{src.stem}.png"
        code, _, err = invoke_cli("plot", src, "--out", png)
        assert code == 0, err
        assert png.is_file() and _ink(png) > 0.002
    code, _, err = invoke_cli("plot", sim)  # default: FILE.png beside it
    assert code == 0 and sim.with_suffix(".png").is_file()


def test_plot_refuses_a_file_without_products(invoke_cli, tmp_path):
    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        f["other"] = np.arange(3)
    code, _, err = invoke_cli("plot", p, "--out", tmp_path / "x.png")
    assert code == 1 and "no plottable group" in err and str(p) in err
    assert not (tmp_path / "x.png").exists()
    code, _, err = invoke_cli("plot", tmp_path / "missing.h5")
    assert code != 0 and "Traceback" not in err


def test_figures_plot_formats(invoke_cli, tmp_path):
    from valvectl.figures.steps import run_step

    scene = tmp_path / "model.toml"
    scene.write_text('kind = "model"\n[saddle_node]\nn = 41\n')
    run_step(scene, "equilibria", build=tmp_path / "build")
    code, _, err = invoke_cli(
        "figures",
        "plot",
        "figS_saddle_node",
        "--build",
        tmp_path / "build",
        "--out",
        tmp_path / "f",
        "--dpi",
        "50",
        "--format",
        "png,pdf,svg",
    )
    assert code == 0, err
    name = tmp_path / "f" / "figS_saddle_node"
    assert name.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert name.with_suffix(".pdf").read_bytes()[:5] == b"%PDF-"
    assert b"<svg" in name.with_suffix(".svg").read_bytes()[:2000]
    code, _, err = invoke_cli(
        "figures",
        "plot",
        "figS_saddle_node",
        "--build",
        tmp_path / "build",
        "--out",
        tmp_path / "g",
        "--format",
        "png,tif",
    )
    assert code == 2 and "--format" in err and "tif" in err
    assert not (tmp_path / "g").exists() or not any((tmp_path / "g").iterdir())
