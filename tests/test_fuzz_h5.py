"""Corrupt, truncated and foreign HDF5 files given to ``fit-c``, ``fit-wait`` and
``figures``: a short ``valvectl: error:`` message (exit 1), never a traceback or an
"internal error", and no output written.

Not covered on purpose: random byte flips inside HDF5 *metadata*. libhdf5 (C) can
segfault on some of them (found while writing this: a damaged vlen-string attribute
heap), which no Python code can catch; docs/scale.md says so.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
CONE = ROOT / "configs" / "cone_rigid.toml"
RIG = ROOT / "configs" / "rig.toml"
FUZZ = settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A real simulate output and a real ingest output (small)."""
    from valvectl.cli.app import main

    d = tmp_path_factory.mktemp("good")
    log = d / "a.log"
    n = 400
    log.write_text(
        "t_us,p_raw,q_raw,trig\n"
        + "".join(f"{1000 * i},{800 + (i * 3) % 400},{2048 + (i * 5) % 600},0\n" for i in range(n))
    )
    for argv in (
        [
            "-q",
            "simulate",
            "--u0",
            "0.3,0.31",
            "--n-runs",
            "40",
            "--t-max",
            "30",
            "--out",
            str(d / "sim.h5"),
        ],
        ["-q", "ingest", str(log), "--rig", str(RIG), "--out", str(d / "sens.h5")],
    ):
        try:
            main(argv)
        except SystemExit as exc:
            assert exc.code in (0, None)
    return {"sim": (d / "sim.h5").read_bytes(), "sens": (d / "sens.h5").read_bytes()}


def _cmd(kind: str, path: Path, out: Path) -> list:
    if kind == "sim":
        return ["fit-wait", path, "--json", "--out", out]
    return ["fit-c", path, "--cone", CONE, "--json", "--out", out]


def _assert_clear_error(code, so, se, out: Path):
    assert code == 1, se
    assert "Traceback" not in se and "internal error" not in se, se
    lines = [ln for ln in se.splitlines() if ln.strip()]
    assert 1 <= len(lines) <= 3 and lines[0].startswith("valvectl: error:"), se
    assert so == "" and not out.exists()


@FUZZ
@given(kind=st.sampled_from(["sim", "sens"]), frac=st.floats(0.0, 0.999))
def test_truncated_outputs(invoke_cli, good, kind, frac):
    """A file cut anywhere (a copy that died mid-transfer)."""
    with tempfile.TemporaryDirectory(prefix="fuzz-") as d:
        p, out = Path(d) / "in.h5", Path(d) / "out.h5"
        p.write_bytes(good[kind][: int(frac * len(good[kind]))])
        _assert_clear_error(*invoke_cli(*_cmd(kind, p, out)), out)


@FUZZ
@given(
    kind=st.sampled_from(["sim", "sens"]),
    data=st.binary(max_size=4096),
    hdf5_signature=st.booleans(),
)
def test_random_bytes_as_h5(invoke_cli, kind, data, hdf5_signature):
    with tempfile.TemporaryDirectory(prefix="fuzz-") as d:
        p, out = Path(d) / "in.h5", Path(d) / "out.h5"
        p.write_bytes((b"\x89HDF\r\n\x1a\n" if hdf5_signature else b"") + data)
        _assert_clear_error(*invoke_cli(*_cmd(kind, p, out)), out)


def _foreign(path: Path, case: str) -> str:
    """Valid HDF5 files that are not what the command needs; returns the command kind."""
    with h5py.File(path, "w") as f:
        if case == "other_tool":
            f["data"] = np.arange(5.0)
            return "sim"
        if case == "sensors_given_to_fit_wait":
            g = f.create_group("sensors")
            for k in "tpQ":
                g[k] = np.arange(5.0)
            return "sim"
        if case == "sim_given_to_fit_c":
            g = f.create_group("sim")
            g["U0"], g["t_wait"] = [0.3], np.ones((1, 3))
            return "sens"
        if case == "t_wait_strings":
            g = f.create_group("sim")
            g["U0"], g["t_wait"] = [0.3, 0.31], np.array([[b"a"], [b"b"]])
            return "sim"
        if case == "t_wait_wrong_shape":
            g = f.create_group("sim")
            g["U0"], g["t_wait"] = [0.3, 0.31], np.ones(7)
            return "sim"
        if case == "sim_is_a_group_of_groups":
            g = f.create_group("sim")
            g.create_group("U0")
            g.create_group("t_wait")
            return "sim"
        if case == "sensors_lengths_differ":
            g = f.create_group("sensors")
            g["t"], g["p"], g["Q"] = np.arange(5.0), np.arange(3.0), np.arange(5.0)
            return "sens"
        if case == "sensors_Q_text":
            g = f.create_group("sensors")
            g["t"], g["p"], g["Q"] = np.arange(5.0), np.arange(5.0), "x"
            return "sens"
        if case == "sensors_bad_attribute":
            g = f.create_group("sensors")
            g["t"], g["p"], g["Q"] = np.arange(50.0), np.arange(50.0), np.arange(50.0)
            g.attrs["zero_p_se_Pa"] = "not a number"
            return "sens"
        if case == "sensors_is_a_dataset":
            f["sensors"] = np.arange(3.0)
            return "sens"
    raise AssertionError(case)


@pytest.mark.parametrize(
    "case",
    [
        "other_tool",
        "sensors_given_to_fit_wait",
        "sim_given_to_fit_c",
        "t_wait_strings",
        "t_wait_wrong_shape",
        "sim_is_a_group_of_groups",
        "sensors_lengths_differ",
        "sensors_Q_text",
        "sensors_bad_attribute",
        "sensors_is_a_dataset",
    ],
)
def test_foreign_hdf5(invoke_cli, tmp_path, case):
    p, out = tmp_path / "in.h5", tmp_path / "out.h5"
    kind = _foreign(p, case)
    before = p.read_bytes()
    _assert_clear_error(*invoke_cli(*_cmd(kind, p, out)), out)
    assert p.read_bytes() == before  # inputs never modified


@pytest.mark.parametrize("what", ["folder", "empty", "text"])
def test_not_a_file(invoke_cli, tmp_path, what):
    p, out = tmp_path / "in.h5", tmp_path / "out.h5"
    if what == "folder":
        p.mkdir()
    else:
        p.write_bytes(b"" if what == "empty" else b"U0,t_wait\n0.3,1\n")
    for kind in ("sim", "sens"):
        _assert_clear_error(*invoke_cli(*_cmd(kind, p, out)), out)


# ----------------------------------------------------------------------- figures
def _build_with(tmp_path: Path, content: bytes) -> Path:
    build = tmp_path / "build"
    for art in ("waits/sim", "waits/fit", "waits/laminar"):
        (build / art).parent.mkdir(parents=True, exist_ok=True)
        (build / f"{art}.h5").write_bytes(content)
    return build


@pytest.mark.parametrize("content", [b"", b"\x89HDF\r\n\x1a\n\x00\x00junk", b"hello"])
def test_figures_plot_corrupt_artifact(invoke_cli, tmp_path, content):
    build = _build_with(tmp_path, content)
    code, so, se = invoke_cli(
        "figures", "plot", "fig4c_waiting_times", "--build", build, "--out", tmp_path / "figs"
    )
    assert code == 1 and "Traceback" not in se and "internal error" not in se, se
    assert "waits" in se
    assert not list((tmp_path / "figs").glob("*.png"))


def test_figures_plot_foreign_artifact(invoke_cli, tmp_path):
    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        f["data"] = np.arange(3.0)
    build = _build_with(tmp_path, p.read_bytes())
    code, so, se = invoke_cli(
        "figures", "plot", "fig4c_waiting_times", "--build", build, "--out", tmp_path / "figs"
    )
    assert code == 1 and "internal error" not in se, se


def test_figures_report_corrupt_artifact(invoke_cli, tmp_path):
    build = _build_with(tmp_path, b"junk")
    code, so, se = invoke_cli("figures", "report", "--build", build, "--out", tmp_path / "R.md")
    assert code == 1 and "internal error" not in se, se
