"""``-q`` silences the human tables (README: "tables and progress bars go to stderr
(--quiet silences them)"), and no RuntimeWarning leaks to stderr (issue 16, item 18)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CONE = ROOT / "configs" / "cone_alpha10.toml"
LOGS = ROOT / "sample_data" / "logs"


@pytest.fixture(scope="module")
def sensors(tmp_path_factory):
    from valvectl.app.sensors import ingest
    from valvectl.io.sensors_h5 import write_sensors

    if not (LOGS / "soft_ramp.log").is_file():
        pytest.skip("sample_data/logs is absent")
    out = tmp_path_factory.mktemp("q") / "soft.h5"
    r = ingest([LOGS / "soft_ramp.log"], rig=LOGS / "rig.toml")
    write_sensors(out, r.result, r.provenance())
    return out


@pytest.mark.parametrize(
    "args",
    [
        ["threshold"],
        ["params", str(CONE)],
        ["spike-scan", "--u0", "0.2,0.25"],
        ["fit-c", "{sensors}", "--cone", str(CONE)],
        ["noise", "{sensors}", "--window", "1:30"],
        ["calibrate", "--lambda", "0.311"],
        ["ingest", str(LOGS / "rigid.log"), "--rig", str(LOGS / "rig.toml"), "--out", "{tmp}/i.h5"],
    ],
    ids=["threshold", "params", "spike-scan", "fit-c", "noise", "calibrate", "ingest"],
)
def test_quiet_silences_the_tables(invoke_cli, sensors, tmp_path, args):
    args = [a.format(sensors=sensors, tmp=tmp_path) for a in args]
    code, out, err = invoke_cli(*args)
    assert code == 0 and err.strip(), err  # a table without -q ...
    code, out, err = invoke_cli("-q", *args)
    assert code == 0 and err == "" and out == "", err  # ... nothing with it


def test_fit_wait_with_u0_1e308_is_refused_without_a_runtime_warning(invoke_cli, tmp_path):
    sim = tmp_path / "w.h5"
    assert invoke_cli("-q", "simulate", "--u0", "0.3,0.32", "--n-runs", "50", "--out", sim)[0] == 0
    with h5py.File(sim, "r+") as f:
        f["sim/U0"][...] = np.array([1e308, 1.5e308])
    code, _, err = invoke_cli("fit-wait", sim, "--u0-star", "0.29")  # warnings are errors here
    assert code == 1 and "is beyond" in err and "/sim/U0" in err, err
    assert "RuntimeWarning" not in err and "internal error" not in err
