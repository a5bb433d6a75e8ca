"""Bad input to the sensor commands and TOML files: refused with exit 2 and a message
naming the option or file, before anything is created; a UTF-8 BOM is accepted."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "sample_data" / "logs" / "rig.toml"
LOG = ROOT / "sample_data" / "logs" / "rigid.log"
CONE = ROOT / "configs" / "cone_alpha20.toml"
SMALL = ["--kind", "rigid", "--rate", "5", "--duration-scale", "0.1"]


def _no_internal_error(err: str) -> None:
    assert "internal error" not in err and "Traceback" not in err, err


# ------------------------------------------------------------------------ 4. synth logs
@pytest.mark.parametrize(
    "args, option",
    [
        (["--seed", "-1"], "--seed"),
        (["--seed", str(2**63)], "--seed"),
        (["--duration-scale", "0.001"], "--duration-scale"),
        (["--duration-scale", "inf"], "--duration-scale"),
        (["--rate", "0.5"], "--rate"),  # 0.5 Hz x 0.1: too few samples for the damage
        (["--rate", "1e9"], "--rate"),  # 8.8e8 samples
    ],
)
def test_synth_logs_bad_options_create_nothing(invoke_cli, tmp_path, args, option):
    out = tmp_path / "sl"
    code, _, err = invoke_cli("synth", "logs", "--out", out, *SMALL, *args)
    _no_internal_error(err)
    assert code == 2 and option in err, err
    assert not out.exists()  # no rig.toml left behind (nor the folder)


def test_synth_logs_out_is_an_existing_file(invoke_cli, tmp_path):
    out = tmp_path / "afile"
    out.write_text("precious")
    code, _, err = invoke_cli("synth", "logs", "--out", out, *SMALL)
    _no_internal_error(err)
    assert code == 2 and "--out" in err and str(out) in err, err
    assert out.read_text() == "precious"


def test_synth_logs_small_valid_run_still_works(invoke_cli, tmp_path):
    out = tmp_path / "sl"
    code, _, err = invoke_cli("synth", "logs", "--out", out, *SMALL, "--seed", "3")
    assert code == 0, err
    assert {p.name for p in out.iterdir()} == {
        "rig.toml",
        "rigid.log",
        "rigid.truth.csv.gz",
        "rigid.truth.json",
        "SHA256SUMS",
    }


def test_synth_logs_failure_midway_removes_what_it_created(invoke_cli, tmp_path, monkeypatch):
    import valvectl.synth.logs as sl

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(sl, "make_kind", boom)
    out = tmp_path / "new" / "sl"
    code, _, err = invoke_cli("synth", "logs", "--out", out, *SMALL)
    assert code != 0
    assert not (tmp_path / "new").exists()  # rig.toml, sl/ and new/ removed again


# ---------------------------------------------------------------- 6. repeated ingest input
@pytest.mark.parametrize("second", ["same", "dotted", "symlink"])
def test_ingest_refuses_the_same_log_twice(invoke_cli, tmp_path, monkeypatch, second):
    monkeypatch.chdir(tmp_path)
    shutil.copy(LOG, tmp_path / "r.log")
    other = {"same": "r.log", "dotted": "./sub/../r.log", "symlink": "l.log"}[second]
    (tmp_path / "sub").mkdir()
    (tmp_path / "l.log").symlink_to(tmp_path / "r.log")
    before = (tmp_path / "r.log").read_bytes()
    code, _, err = invoke_cli("ingest", "r.log", other, "--rig", RIG, "--out", "o.h5")
    _no_internal_error(err)
    assert code == 2 and "twice" in err and "r.log" in err, err
    assert not (tmp_path / "o.h5").exists()
    assert (tmp_path / "r.log").read_bytes() == before


# ------------------------------------------------------------------------------ 7. TOML
def test_toml_with_a_utf8_bom_is_read(invoke_cli, tmp_path):
    bom = tmp_path / "cone.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + CONE.read_bytes())
    code, stdout, err = invoke_cli("params", bom, "--json")
    assert code == 0, err
    code, ref, err = invoke_cli("params", CONE, "--json")
    assert json.loads(stdout) == json.loads(ref)


def test_rig_with_a_bom_is_read_by_ingest(invoke_cli, tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_bytes(b"\xef\xbb\xbf" + RIG.read_bytes())
    code, _, err = invoke_cli("ingest", LOG, "--rig", rig, "--out", tmp_path / "o.h5")
    assert code == 0, err


def test_wrong_type_says_array_in_tomls_word(invoke_cli, tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(f'kind = "pq"\ntitle = "x"\nlogs = "r.log"\nrig = "{RIG}"\ncone = "{CONE}"\n')
    code, _, err = invoke_cli("figures", "steps", scene)
    assert code == 2 and "'logs'" in err and "expected an array" in err, err
    assert "tuple" not in err


def test_describe_names_arrays():
    from valvectl.config import _describe

    assert _describe(tuple[float, ...]) == "an array of float"
    assert _describe(list[str]) == "an array of str"
    assert _describe(tuple[float, ...] | None) == "an array of float or omitted"
