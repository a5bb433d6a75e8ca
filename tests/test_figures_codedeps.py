"""A step's Make prerequisites are the modules it really uses.

Checked against the real import graph: each step (and a figure, and the report) runs in a
fresh interpreter, and every ``valvectl`` module loaded there must be among the files
:mod:`valvectl.figures.codedeps` computed (else a change to it would not rerun the step);
and the computation is not a blanket "the whole package" (a step of the model does not
depend on the video, sensor, fit or CLI code).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from valvectl.figures.codedeps import closure, files, function_modules, module_file
from valvectl.figures.steps import STEPS

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "valvectl"

_LOADED = """
import json, sys
{body}
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] == "valvectl")))
"""


def _loaded(body: str, cwd: Path) -> set[Path]:
    """Source files of the valvectl modules loaded by running ``body`` afresh."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run(
        [sys.executable, "-c", _LOADED.format(body=body)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    mods = json.loads(r.stdout.strip().splitlines()[-1])
    return {module_file(m) for m in mods} - {None}


def _tiny_scenes(d: Path) -> dict[str, Path]:
    model = "[model]\nabar = 0.67\nzeta = 0.28\nlam = 0.311\nx_div = 1.0\n"
    texts = {
        "waits": 'kind = "waits"\ndistances = [0.05, 0.2]\nn_runs = 40\nperiods = 4.0\n'
        "fit_d_max = 0.3\n[laminar]\nn = 3\n" + model,
        "paths": 'kind = "paths"\nu0 = [0.25, 0.3]\nsigmas = [0.0, 0.1]\nperiods = 3.0\n' + model,
        "spike_model": 'kind = "spike_model"\nu0_over_star = [0.8]\ndelta_grid = [0.5]\n'
        "periods = 3.0\n[response]\nu0 = [0.28]\n" + model,
    }
    out = {}
    for k, t in texts.items():
        out[k] = d / f"{k}.toml"
        out[k].write_text(t)
    return out


@pytest.mark.parametrize(
    "kind, step",
    [
        ("model", "equilibria"),
        ("waits", "laminar"),
        ("paths", "paths"),
        ("spike_model", "response"),
    ],
)
def test_every_module_a_step_loads_is_among_its_prerequisites(tmp_path, kind, step):
    scene = (
        ROOT / "configs" / "scenes" / "model.toml"
        if kind == "model"
        else _tiny_scenes(tmp_path)[kind]
    )
    used = _loaded(
        f"from valvectl.figures.steps import run_step\n"
        f"run_step({str(scene)!r}, {step!r}, build={str(tmp_path / 'b')!r})",
        tmp_path,
    )
    assert (tmp_path / "b" / scene.stem / f"{step}.h5").is_file()
    code = set(STEPS[(kind, step)].code_files())
    assert used, "nothing loaded?"
    assert used - code == set(), "loaded but not a prerequisite"


def test_every_module_a_figure_and_the_report_load_are_among_their_prerequisites(tmp_path):
    from valvectl.figures.makefile import figure_code, report_code
    from valvectl.figures.registry import FIGURES

    scene = ROOT / "configs" / "scenes" / "model.toml"
    build = tmp_path / "b"
    subprocess.run(
        [
            sys.executable,
            "-c",
            "from valvectl.figures.steps import run_step; "
            f"run_step({str(scene)!r}, 'equilibria', build={str(build)!r})",
        ],
        check=True,
        cwd=tmp_path,
        timeout=300,
    )
    used = _loaded(
        "from valvectl.figures.registry import plot_figure\n"
        f"plot_figure('figS_saddle_node', build={str(build)!r}, "
        f"out={str(tmp_path / 'f')!r}, dpi=40)",
        tmp_path,
    )
    assert (tmp_path / "f" / "figS_saddle_node.png").is_file()
    assert used - set(figure_code(FIGURES["figS_saddle_node"])) == set()
    used = _loaded(
        "from valvectl.report.reproduction import collect, facts, render\n"
        f"render(collect({str(build)!r}), facts=facts({str(build)!r}))",
        tmp_path,
    )
    assert used - set(report_code()) == set()


def _rel(paths) -> set[str]:
    return {p.relative_to(PKG).as_posix() for p in paths}


def test_prerequisites_are_the_steps_own_code_not_the_package():
    lam = _rel(STEPS[("waits", "laminar")].code_files())
    assert {
        "figures/steps/waits.py",
        "figures/steps/__init__.py",
        "figures/scenes.py",
        "sim/kernel.py",
        "io/h5.py",
    } <= lam
    assert not any(
        p.startswith(("video/", "sensors/", "fit/", "plotting/", "cli/", "bench/", "report/"))
        for p in lam
    )
    eq = _rel(STEPS[("model", "equilibria")].code_files())
    assert "figures/steps/model.py" in eq and "sim/threshold.py" in eq
    assert not any(p.startswith(("video/", "sensors/", "cli/", "plotting/")) for p in eq)


def test_no_step_and_no_figure_depends_on_the_cli():
    from valvectl.figures.makefile import figure_code
    from valvectl.figures.registry import FIGURES

    for spec in STEPS.values():
        assert not any(p.startswith("cli/") for p in _rel(spec.code_files())), spec
    for f in FIGURES.values():
        assert not any(p.startswith("cli/") for p in _rel(figure_code(f))), f.name


def test_function_level_precision_and_attribute_reached_methods():
    # the registry's draw functions: a p-Q figure does not depend on the model plots
    fig3a = _rel(files(function_modules("valvectl.figures.registry", "draw_fig3a")))
    assert "plotting/pq.py" in fig3a and "plotting/model.py" not in fig3a
    # parent packages run on import, so they count
    assert {"__init__.py", "figures/__init__.py"} <= fig3a
    # a whole module: every function of it counts
    assert "sim/threshold.py" in _rel(files(closure(["valvectl.figures.steps.waits"])))
    with pytest.raises(ValueError, match="no function"):
        function_modules("valvectl.figures.steps.waits", "nope")


@pytest.fixture()
def fake_pkg(tmp_path, monkeypatch):
    """A made-up ``valvectl`` package for the rules, with the caches reset around it."""
    from valvectl.figures import codedeps

    root = tmp_path / "valvectl"

    def write(rel, text):
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)

    def clear():
        for f in (
            codedeps._all_modules,
            codedeps._tree,
            codedeps._defs,
            codedeps._facts,
            codedeps._callables,
        ):
            f.cache_clear()

    clear()
    monkeypatch.setattr(codedeps, "_ROOT", root)
    yield write
    clear()


def test_the_rules_on_a_made_up_package(fake_pkg):
    w = fake_pkg
    w("__init__.py", "")
    w("core/__init__.py", "")
    w("core/a.py", "def fa():\n    from valvectl.core import heavy\n")
    w("core/heavy.py", "")
    w("core/b.py", "def fb():\n    pass\n")
    w("core/typed.py", "")
    w("core/meth.py", "")
    w("core/other.py", "")
    w("plug/__init__.py", "")
    w("plug/p1.py", "")
    w("plug/p2.py", "")
    w(
        "lib.py",
        (
            "from typing import TYPE_CHECKING\n"
            "if TYPE_CHECKING:\n    from valvectl.core import typed\n"
            "class K:\n"
            "    def __init__(self):\n        from valvectl.core import b\n"
            "    def used(self):\n        from . import plug\n"
            "    def unused(self):\n        from valvectl.core import other\n"
            "class Never:\n"
            "    def used(self):\n        from valvectl.core import meth\n"
            "def make():\n    return K()\n"
            "def load(name):\n    import importlib\n"
            "    return importlib.import_module(f'valvectl.plug.{name}')\n"
        ),
    )
    w(
        "step.py",
        (
            "from valvectl.lib import make\n"
            "TABLE = {'x': 'unrelated'}\n"
            "def step():\n    _helper().used()\n"
            "def _helper():\n    return make()\n"
            "def other_step():\n    from valvectl.core.a import fa\n    fa()\n"
            "def plugin():\n    from valvectl.lib import load\n    load('p1')\n"
        ),
    )
    got = function_modules("valvectl.step", "step")
    # the step, its helper, what they import and name; K (made) with its __init__ and the
    # method called by attribute; parent packages
    assert {
        "valvectl",
        "valvectl.step",
        "valvectl.lib",
        "valvectl.core",
        "valvectl.core.b",
        "valvectl.plug",
    } <= got
    # another step's import, a method never called, a class never made, TYPE_CHECKING
    assert not got & {
        "valvectl.core.a",
        "valvectl.core.heavy",
        "valvectl.core.other",
        "valvectl.core.meth",
        "valvectl.core.typed",
    }
    other = function_modules("valvectl.step", "other_step")
    assert {"valvectl.core.a", "valvectl.core.heavy"} <= other  # transitively
    # importlib.import_module(f"valvectl.plug.{name}"): everything under the prefix
    assert {"valvectl.plug.p1", "valvectl.plug.p2"} <= function_modules("valvectl.step", "plugin")
