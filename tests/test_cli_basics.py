"""The CLI shell: help, version, error conventions (exit codes, no traceback)."""

import h5py
import numpy as np

from valvectl.config import load_cone
from valvectl.errors import ConfigError
from valvectl.io.h5 import h5_output, open_h5, put
from valvectl.provenance import Provenance


def test_help_lists_commands(invoke_cli):
    code, out, err = invoke_cli("--help")
    assert code == 0
    assert "synth" in out


def test_version(invoke_cli):
    code, out, _ = invoke_cli("--version")
    assert code == 0 and out.startswith("valvectl ")


def test_unknown_option_is_usage_error(invoke_cli):
    code, _, err = invoke_cli("--no-such-flag")
    assert code == 2
    assert "Traceback" not in err


def test_cone_unknown_key_names_file_and_key(tmp_path):
    p = tmp_path / "cone.toml"
    p.write_text(
        "[geometry]\nr_o_mm=6.65\nr_b_mm=12.7\nalpha_deg=20\nlength_mm=27\n"
        "thickness_mm=0.3\ncolour='red'\n[material]\nE_Pa=267000.0\n"
    )
    try:
        load_cone(p)
    except ConfigError as exc:
        msg = exc.format()
        assert str(p) in msg and "geometry.colour" in msg
        assert exc.exit_code == 2
    else:  # pragma: no cover
        raise AssertionError("unknown key accepted")


def test_cone_wrong_type_rejected(tmp_path):
    p = tmp_path / "cone.toml"
    p.write_text(
        "[geometry]\nr_o_mm='big'\nr_b_mm=12.7\nalpha_deg=20\nlength_mm=27\n"
        "thickness_mm=0.3\n[material]\nE_Pa=267000.0\n"
    )
    try:
        load_cone(p)
    except ConfigError as exc:
        assert "geometry.r_o_mm" in exc.format()
    else:  # pragma: no cover
        raise AssertionError("string radius accepted")


def test_h5_output_is_atomic_and_has_provenance(tmp_path):
    out = tmp_path / "o.h5"
    out.write_bytes(b"old")
    prov = Provenance.build({"a": 1}, [])
    try:
        with h5_output(out, prov) as f:
            put(f, "x/y", np.arange(3), units="1")
            raise RuntimeError("boom")
    except RuntimeError:
        pass
    assert out.read_bytes() == b"old"  # untouched on failure
    assert list(tmp_path.iterdir()) == [out]  # no temp file left
    with h5_output(out, prov) as f:
        put(f, "x/y", np.arange(3), units="1")
    with h5py.File(out) as f:
        assert f["x/y"].attrs["units"] == "1"
        for k in ("valvectl_version", "command", "created_utc", "inputs", "config"):
            assert k in f.attrs


def test_open_h5_foreign_file_clear_error(tmp_path):
    p = tmp_path / "not.h5"
    p.write_text("hello")
    try:
        open_h5(p)
    except Exception as exc:
        assert "not a readable HDF5" in str(exc)
    else:  # pragma: no cover
        raise AssertionError


def test_atomic_output_has_umask_permissions(tmp_path):
    import os

    from valvectl.io.atomic import write_text_atomic

    old = os.umask(0o022)
    try:
        write_text_atomic(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644


def test_messages_with_brackets_print_literally(invoke_cli, tmp_path):
    # info/warn go through rich; a path like "a[b]" must not be read as markup
    import shutil
    from pathlib import Path

    d = tmp_path / "run[b]"
    d.mkdir()
    v = d / "v[2].avi"
    shutil.copy(Path(__file__).resolve().parents[1] / "sample_data/video/leaks.avi", v)
    code, _, err = invoke_cli("analyze-video", v, "--frames", "0:3", "--out", d / "o[i].h5")
    assert code == 0, err
    assert f"wrote {d / 'o[i].h5'}" in err
