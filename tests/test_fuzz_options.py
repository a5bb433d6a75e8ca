"""Fuzzing every command's options (issue 16, "done when"): hostile and
ordinary values -- NaN, +-inf, 0, negatives, subnormals, 1e308, huge integers, text --
one to three options at a time, in-process.

Every example must end in exit 0 with finite results, or in a refusal: exit 1 or 2 with
one ``valvectl: error:`` line, and an exit-2 refusal names an option (``--...``) or the
file. Never an internal error, a traceback, or a RuntimeWarning on stderr (pytest turns
warnings into errors as well). The work of every example is bounded (few runs, short
t_max; the step-count and memory checks refuse the rest), so the pass takes about two
minutes on 2 loaded cores.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
CONE = ROOT / "configs" / "cone_alpha10.toml"
LOGS = ROOT / "sample_data" / "logs"

FUZZ = settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

HOSTILE_FLOATS = [
    "nan",
    "-nan",
    "inf",
    "-inf",
    "0",
    "-0",
    "-1",
    "5e-324",
    "1e-320",
    "1e-300",
    "1e308",
    "1.7e308",
    "1e16",
    "2",
    "0.5",
    "0.3",
    "1",
    "x",
    "",
]
HOSTILE_INTS = [
    "-1",
    "0",
    "1",
    "3",
    "2",
    "9223372036854775807",
    "9223372036854775808",
    "1e3",
    "nan",
    "x",
]


def _floats(*ordinary: str):
    return st.sampled_from(HOSTILE_FLOATS + list(ordinary))


def _ints(*ordinary: str):
    return st.sampled_from(HOSTILE_INTS + list(ordinary))


MODEL = {
    "--abar": _floats("0.67", "1e3"),
    "--zeta": _floats("0.28"),
    "--lambda": _floats("0.311"),
    "--x-div": _floats("1.0", "0.5", "10"),
}

#: command -> (fixed arguments, {option: strategy of values}); fixed arguments keep each
#: run small (a fuzzed option may replace one of them: the last one given wins)
COMMANDS = {
    "threshold": ([], {**MODEL, "--tol": _floats("1e-9", "1e-6")}),
    "calibrate": (
        [],
        {
            "--ratio": _floats("0.18", "5.5"),
            "--u0-star": _floats("0.29"),
            "--abar": _floats("0.67"),
            "--lambda": _floats("0.311"),
        },
    ),
    "simulate": (
        ["--u0", "0.3", "--n-runs", "4", "--t-max", "20", "--out", "{tmp}/s.h5"],
        {
            **MODEL,
            "--u0": _floats("0.3,0.31", "0:0.3:3"),
            "--n-runs": _ints("4"),
            "--chunk-runs": _ints("2"),
            "--sigma": _floats("0.1"),
            "--tau-c": _floats("1.33"),
            "--spike-amp": _floats("0.3"),
            "--spike-t": _floats("5"),
            "--spike-width": _floats("1.33"),
            "--t-max": _floats("20"),
            "--dt": _floats("0.05", "0.01"),
            "--seed": _ints("7"),
            "--noise": st.sampled_from(["ou", "spike", "none", "quenched", "bogus"]),
            "--method": st.sampled_from(["rk4", "heun", "euler", "x"]),
            "--workers": _ints("1"),
        },
    ),
    "spike-scan": (
        ["--u0", "0.2,0.25", "--t-max", "30", "--tol", "1e-2", "--json"],
        {
            **MODEL,
            "--u0": _floats("0.2"),
            "--spike-t": _floats("5", "16"),
            "--spike-width": _floats("1.33"),
            "--t-max": _floats("30"),
            "--dt": _floats("0.02"),
            "--d-max": _floats("5"),
            "--tol": _floats("1e-2"),
            "--chunk-u0": _ints("1"),
        },
    ),
    "fit-wait": (
        ["{sim}", "--json"],
        {
            "--u0-star": _floats("0.29"),
            "--level": _floats("0.95", "0.5"),
            "--min-observed": _ints("5"),
            "--distance-range": st.sampled_from(
                ["0:1", "1:0", "nan:1", "0:inf", "-inf:inf", "x", "0.01:0.1"]
            ),
        },
    ),
    "fit-c": (
        ["{sensors}", "--cone", str(CONE), "--json"],
        {
            "--area-mm2": _floats("100"),
            "--window-s": _floats("0.1"),
            "--jump-log": _floats("0.25"),
            "--p-floor": _floats("2"),
            "--q-floor": _floats("0.3"),
            "--n-blocks": _ints("20"),
        },
    ),
    "noise": (
        ["{sensors}", "--window", "1:30", "--json"],
        {
            "--window": st.sampled_from(
                [
                    "1:30",
                    "30:1",
                    "nan:1",
                    "0:inf",
                    "-inf:inf",
                    "1e308:1.7e308",
                    "x",
                    "1:1",
                    "0:1e-300",
                    "5:40",
                ]
            )
        },
    ),
    "synth logs": (
        ["--kind", "rigid", "--out", "{tmp}/logs"],
        {
            "--rate": _floats("50", "5"),
            "--duration-scale": _floats("0.2", "1"),
            "--seed": _ints("3"),
        },
    ),
    "pulse-scan": (
        ["--amp", "0.1", "--omega", "1", "--t-max", "20", "--tol", "1e-2", "--json"],
        {
            **MODEL,
            "--amp": _floats("0.1,0.2", "0:0.3:2"),
            "--omega": _floats("0.5,2", "0.25:4:2"),
            "--t-max": _floats("20"),
            "--tol": _floats("1e-2", "1e-3"),
            "--phase": _floats("1.5"),
        },
    ),
    "analyze-video": (
        ["{video}", "--out", "{tmp}/v.h5", "--json"],
        {
            "--mm-per-px": _floats("0.05"),
            "--fps": _floats("1000", "30"),
            "--band-px": _ints("3", "8"),
            "--closed-frac": _floats("0.1"),
            "--reference": _ints("0", "5"),
            "--frames": st.sampled_from(["0:10", "5:", ":8:2", "10:0", "x", "0:0", "-3:", "::0"]),
            "--roi": st.sampled_from(["auto", "0,0,10,10", "-1,0,5,5", "x", "0,0,0,0"]),
            "--polarity": st.sampled_from(["auto", "bright", "dark", "sideways"]),
        },
    ),
    "extract": (
        ["{video}", "--out", "{tmp}/f.h5"],
        {"--frames": st.sampled_from(["0:10", "5:", ":8:2", "10:0", "x", "0:0", "-3:", "::0"])},
    ),
    "params": (
        [str(CONE), "--json"],
        {"--seide-form": st.sampled_from(["as_written", "annulus", "annulus_nu0", "bogus"])},
    ),
}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A small simulate output and an ingest output to feed fit-wait / fit-c / noise."""
    import contextlib
    import io

    from valvectl.cli._common import STATE
    from valvectl.cli.app import main

    if not (LOGS / "soft_ramp.log").is_file():
        pytest.skip("sample_data/logs is absent")
    d = tmp_path_factory.mktemp("fuzz")
    for argv in (
        [
            "-q",
            "simulate",
            "--u0",
            "0.3,0.31,0.32,0.33,0.35",
            "--n-runs",
            "60",
            "--out",
            str(d / "sim.h5"),
        ],
        [
            "-q",
            "ingest",
            str(LOGS / "soft_ramp.log"),
            "--rig",
            str(LOGS / "rig.toml"),
            "--out",
            str(d / "sensors.h5"),
        ],
    ):
        with contextlib.redirect_stderr(io.StringIO()), pytest.raises(SystemExit) as exc:
            main(argv)
        STATE.quiet = False
        assert exc.value.code in (0, None), argv
    with contextlib.redirect_stderr(io.StringIO()), pytest.raises(SystemExit) as exc:
        main(
            [
                "-q",
                "synth",
                "video",
                "--kind",
                "oscillation",
                "--n-frames",
                "24",
                "--out",
                str(d / "video"),
            ]
        )
    STATE.quiet = False
    assert exc.value.code in (0, None)
    video = sorted((d / "video").glob("*.avi"))[0]
    return {"sim": d / "sim.h5", "sensors": d / "sensors.h5", "video": video}


def _finite(obj) -> bool:
    if isinstance(obj, float):
        return math.isfinite(obj)
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_finite(v) for v in obj)
    return True


def _check(code: int, out: str, err: str, argv: list[str]) -> None:
    where = f"valvectl {' '.join(argv)}"
    assert "internal error" not in err, (where, err)
    assert "Traceback" not in err and "Warning" not in err, (where, err)
    assert code in (0, 1, 2), (where, code, err)
    if code == 0:
        if "--json" in argv:
            # NaN/inf results are printed as null (JSON has neither): not "finite" but
            # said; the raw text must not hold NaN or Infinity literals
            assert "NaN" not in out and "Infinity" not in out, (where, out)
            assert _finite(json.loads(out)), (where, out)
        return
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines, where
    if code == 2:
        assert "--" in err or "option" in err.lower() or "Usage" in err, (where, err)
    else:
        assert any(ln.startswith("valvectl: error:") for ln in lines), (where, err)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_fuzz_command_options(invoke_cli, files, tmp_path, command):
    fixed, options = COMMANDS[command]
    names = sorted(options)

    @FUZZ
    @given(data=st.data())
    def run(data):
        chosen = data.draw(
            st.lists(st.sampled_from(names), min_size=1, max_size=3, unique=True), label="options"
        )
        argv = [*command.split(), *(a.format(tmp=tmp_path, **files) for a in fixed)]
        for opt in chosen:
            argv += [opt, data.draw(options[opt], label=opt)]
        code, out, err = invoke_cli(*argv)
        _check(code, out, err, argv)

    run()
