"""Security hygiene of the package source (static checks; docs/scale.md "Security").

User files are parsed as data (TOML via tomllib, JSON, CSV, HDF5 via h5py, .npz with
``allow_pickle=False``); nothing unpickles, evaluates or executes their content.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "valvectl"

FORBIDDEN = {
    "pickle / cloudpickle / dill / marshal / shelve": re.compile(
        r"^\s*(import|from)\s+(c?pickle|cloudpickle|dill|marshal|shelve)\b"
    ),
    "eval(": re.compile(r"(?<![\w.])eval\s*\("),
    "exec(": re.compile(r"(?<![\w.])exec\s*\("),
    "yaml": re.compile(r"\byaml\.(load|unsafe_load|full_load)\s*\("),
    "allow_pickle=True": re.compile(r"allow_pickle\s*=\s*True"),
    "shell=True": re.compile(r"shell\s*=\s*True"),
    "os.system / os.popen": re.compile(r"\bos\.(system|popen)\s*\("),
    "pandas read_pickle": re.compile(r"\bread_pickle\s*\("),
    "torch.load": re.compile(r"\btorch\.load\s*\("),
}


def _sources():
    return sorted(PKG.rglob("*.py"))


@pytest.mark.parametrize("what", sorted(FORBIDDEN))
def test_no_unsafe_deserialisation_or_evaluation(what):
    pat = FORBIDDEN[what]
    hits = []
    for p in _sources():
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
            code = line.split("#", 1)[0]
            if pat.search(code):
                hits.append(f"{p.relative_to(PKG.parent)}:{i}: {line.strip()}")
    assert not hits, "\n".join(hits)


def test_every_np_load_refuses_pickles():
    for p in _sources():
        text = p.read_text(encoding="utf-8")
        for m in re.finditer(r"\bnp\.load\s*\(([^)]*)\)", text):
            assert "allow_pickle=False" in m.group(1), f"{p}: np.load({m.group(1)})"


def test_configs_are_parsed_with_tomllib_only():
    # dynamic imports exist only with names from code (registries), never from files
    for p in _sources():
        for line in p.read_text(encoding="utf-8").splitlines():
            # the step table's own module names (valvectl.figures.steps.<module>)
            if "import_module(" in line and "import_module(spec.module_name)" not in line:
                assert re.search(r"import_module\(f?\"valvectl\.", line), f"{p}: {line}"
