"""The registry covers exactly the paper's fifteen figures; the generated Make rules
depend on each step's own code only."""

from __future__ import annotations

import re
from pathlib import Path

from valvectl.figures.makefile import alias, rules, scene_steps
from valvectl.figures.registry import FIGURES

ROOT = Path(__file__).resolve().parents[1]

PAPER = {
    "fig1cf_orifice_time",
    "fig2_buckling_frames",
    "fig3a_pq_steady",
    "fig3b_pq_noise",
    "fig3c_pq_rescaled",
    "fig4a_dS_video",
    "fig4b_x_model",
    "fig4c_waiting_times",
    "fig5_spike_phase",
    "figS_C_rigid",
    "figS_saddle_node",
    "figS_phase_portrait",
    "figS_xt_noise",
    "figS_frechet",
    "figS_spikes",
}


def test_registry_is_exactly_the_fifteen_figures():
    assert set(FIGURES) == PAPER | {"fig6_pulsatile"} | {  # + the model prediction (issue 15)
        "fig4ab_identified",
        "figS_identify",
        "fig4ci_identified",
    }  # + identify (issue 14)
    assert len(FIGURES) == 19


def test_every_needed_artifact_has_a_producing_scene_step():
    have = {
        (name, s.name)
        for _, name, _, specs in scene_steps(str(ROOT / "configs" / "scenes"))
        for s in specs
    }
    for f in FIGURES.values():
        for need in f.needs:
            assert need in have, f"{f.name} needs {need}"


def _rules():
    import os

    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        return rules()
    finally:
        os.chdir(cwd)


def _rule(text, target):
    m = re.search(rf"^{re.escape(target)}: (.*)$", text, re.M)
    assert m, target
    return m.group(1)


def test_make_rules_have_a_target_and_alias_per_figure():
    text = _rules()
    for name in PAPER:
        _rule(text, f"figures/{name}.png")
        assert re.search(rf"^{name}( {alias(name)})?: figures/{name}.png$", text, re.M)
    assert alias("fig4c_waiting_times") == "fig4c"


def test_step_rules_depend_on_the_code_they_use_and_figures_on_plotting_only():
    # prerequisites are source files (computed from the imports), not globs
    text = _rules()
    rules_only = "\n".join(x for x in text.splitlines() if not x.startswith("#"))
    assert "*" not in rules_only and "$(wildcard" not in rules_only
    lam = _rule(text, "build/waits/laminar.h5").split()
    assert "valvectl/sim/kernel.py" in lam and "valvectl/figures/steps/waits.py" in lam
    assert not any(
        p.startswith(
            (
                "valvectl/plotting",
                "valvectl/sensors",
                "valvectl/video",
                "valvectl/cli",
                "valvectl/fit",
            )
        )
        for p in lam
    )
    ing = _rule(text, "build/pq_soft/sensors.h5").split()
    assert "sample_data/logs/soft_ramp.log" in ing
    assert not any(
        p.startswith(("valvectl/sim", "valvectl/video", "valvectl/plotting")) for p in ing
    )
    fit = _rule(text, "build/waits/fit.h5")
    assert "build/waits/sim.h5" in fit
    png = _rule(text, "figures/fig4c_waiting_times.png").split()
    assert "build/waits/sim.h5" in png and "valvectl/plotting/frechet.py" in png
    assert "valvectl/figures/registry.py" in png and "valvectl/io/artifacts.py" in png
    assert not any(p.startswith("valvectl/sim") for p in png)
    assert "valvectl/plotting/pq.py" not in png
    assert "valvectl/plotting/pq.py" in _rule(text, "figures/fig3a_pq_steady.png").split()
    rep = _rule(text, "REPRODUCTION.md").split()
    assert "valvectl/report/reproduction.py" in rep and "valvectl/io/artifacts.py" in rep


def test_rules_file_is_regenerated_when_code_it_was_computed_from_changes():
    import os

    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        text = rules(rules_file="build/figures.mk")
    finally:
        os.chdir(cwd)
    deps = _rule(text, "build/figures.mk").split()
    for f in (
        "valvectl/figures/makefile.py",
        "valvectl/figures/codedeps.py",
        "valvectl/figures/registry.py",
        "valvectl/figures/steps/waits.py",
        "valvectl/sim/kernel.py",
        "valvectl/report/reproduction.py",
    ):
        assert f in deps
    assert "build/figures.mk:" not in rules()
    # a removed source file does not stop make: it has an empty rule (make -MP style)
    assert re.search(r"^valvectl/figures/codedeps.py:$", text, re.M)
