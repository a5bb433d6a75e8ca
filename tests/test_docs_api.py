"""docs/api.md runs: its ```python blocks, in order and in one namespace, in a temporary
folder holding the repository's sample_data/ and configs/ (what a notebook in a clone
sees)."""

from __future__ import annotations

import contextlib
import io
import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "api.md"


def _blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", DOC.read_text(), flags=re.S | re.M)


def test_the_page_has_an_example_per_stage():
    code = "\n".join(_blocks())
    for call in (
        "valvectl.ingest(",
        "valvectl.fit_c(",
        "valvectl.analyze_video(",
        "valvectl.simulate(",
        "valvectl.fit_wait(",
        "valvectl.load(",
        "valvectl.open_source(",
        ".plot",
    ):
        assert call in code, call


def test_docs_api_examples_run(tmp_path, monkeypatch):
    pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    for d in ("sample_data", "configs"):
        (tmp_path / d).symlink_to(ROOT / d)
    (tmp_path / "out").mkdir()
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "__docs_api__"}
    printed = io.StringIO()
    for i, block in enumerate(_blocks()):
        with contextlib.redirect_stdout(printed):
            exec(compile(block, f"{DOC}:block{i + 1}", "exec"), ns)  # noqa: S102
    assert (tmp_path / "out" / "quicklook.png").stat().st_size > 5000
    assert os.path.exists("out/sim.h5") and os.path.exists("out/rigid.h5")
    text = printed.getvalue()
    assert "mL/s" in text and "mm^2" in text
