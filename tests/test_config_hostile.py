"""Hostile config files (issue 16, item 9): refused with the file and key, exit 2, never
an internal error (RecursionError, ZeroDivisionError from denormal values)."""

from __future__ import annotations

from pathlib import Path

import pytest

from valvectl.config import load_cone
from valvectl.errors import ConfigError

CONE = Path(__file__).resolve().parents[1] / "configs" / "cone_alpha20.toml"


def test_toml_nested_100000_deep_is_a_config_error(tmp_path):
    p = tmp_path / "deep.toml"
    p.write_text("a = " + "[" * 100_000 + "]" * 100_000)
    with pytest.raises(ConfigError, match="nested too deep") as exc:
        load_cone(p)
    assert exc.value.exit_code == 2


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("E_Pa", "5e-324"),
        ("E_Pa", "1e300"),
        ("thickness_mm", "1e-320"),
        ("r_o_mm", "1e-12"),
        ("length_mm", "1e200"),
        ("rho_kg_m3", "1e-300"),
        ("mode_n", "10000000"),
    ],
)
def test_cone_values_out_of_physical_range_name_the_key(tmp_path, key, value):
    text = CONE.read_text()
    lines = [
        f"{key} = {value}" if ln.split("=")[0].strip() == key else ln for ln in text.splitlines()
    ]
    if not any(ln.startswith(f"{key} =") for ln in lines):  # e.g. [fluid] absent
        lines += ["[fluid]", f"{key} = {value}"]
    p = tmp_path / "cone.toml"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError, match=key):
        load_cone(p)


def test_cli_params_on_a_denormal_modulus_is_exit_2(tmp_path, invoke_cli):
    p = tmp_path / "cone.toml"
    p.write_text(CONE.read_text().replace("E_Pa = 267000.0", "E_Pa = 5e-324"))
    assert "5e-324" in p.read_text()
    code, _out, err = invoke_cli("params", str(p), "--json")
    assert code == 2
    assert "E_Pa" in err and "internal error" not in err
