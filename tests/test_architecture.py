"""The layers of docs/architecture.md, enforced on the source: every import statement of
every module (also those inside functions) is parsed with ``ast``; and the habits
(lint in CI and pre-commit) are wired as that page says."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "valvectl"

CORE = ("sim", "fit", "sensors", "video")


def _module(path: Path, root: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def imports(path: Path, root: Path = ROOT) -> set[str]:
    """Absolute names of the modules ``path`` (below ``root``) imports (``from a import
    b`` gives ``a`` and ``a.b``: b may be a module)."""
    mod = _module(path, root)
    pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = pkg.split(".")
                base = ".".join(
                    parts[: len(parts) - node.level + 1] + ([node.module] if node.module else [])
                )
            else:
                base = node.module or ""
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", None) == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            out.add(str(node.args[0].value))
    return out


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


SOURCES = sorted(PKG.rglob("*.py"))


def _violations(files, forbidden) -> list[str]:
    bad = []
    for f in files:
        for name in sorted(imports(f)):
            hit = [p for p in forbidden if _within(name, p)]
            if hit:
                bad.append(f"{f.relative_to(ROOT)} imports {name}")
    return bad


def test_the_parser_sees_every_kind_of_import(tmp_path):
    d = tmp_path / "valvectl" / "x"
    d.mkdir(parents=True)
    f = d / "m.py"
    f.write_text(
        "import valvectl.cli.app\nfrom valvectl.cli import _common\n"
        "def g():\n    from ..cli._common import warn\n"
        "    import importlib\n    importlib.import_module('valvectl.cli.sim_cmds')\n"
    )
    got = imports(f, tmp_path)
    assert {
        "valvectl.cli.app",
        "valvectl.cli",
        "valvectl.cli._common",
        "valvectl.cli.sim_cmds",
    } <= got


def test_no_module_outside_cli_imports_the_cli():
    files = [f for f in SOURCES if not f.is_relative_to(PKG / "cli")]
    assert _violations(files, ["valvectl.cli"]) == []


@pytest.mark.parametrize("core", CORE)
def test_the_numerical_core_does_not_import_the_layers_above(core):
    files = sorted((PKG / core).rglob("*.py"))
    assert files
    assert _violations(files, ["valvectl.app", "valvectl.cli", "valvectl.figures"]) == []


def test_io_does_not_import_the_application_or_the_cli():
    files = sorted((PKG / "io").rglob("*.py"))
    assert _violations(files, ["valvectl.app", "valvectl.cli"]) == []


def test_the_architecture_page_names_every_folder():
    text = (ROOT / "docs" / "architecture.md").read_text()
    for d in sorted(p for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists()):
        assert f"`{d.name}/`" in text, d.name
    assert "docs/architecture.md" in (PKG / "__init__.py").read_text()


def _recipe(makefile: str, target: str) -> list[str]:
    lines = makefile.splitlines()
    i = next(k for k, x in enumerate(lines) if x.startswith(f"{target}:"))
    out = []
    for x in lines[i + 1 :]:
        if not x.startswith("\t"):
            break
        out.append(x.strip())
    return out


def test_lint_runs_ruff_check_and_format_check_in_make_ci_and_pre_commit():
    lint = _recipe((ROOT / "Makefile").read_text(), "lint")
    assert any("ruff check" in x for x in lint)
    assert any("ruff format --check" in x for x in lint)
    ci = [
        x.strip()
        for x in (ROOT / ".ci" / "run").read_text().splitlines()
        if x.strip().startswith("make ")
    ]
    assert ci[0] == "make lint" and "make test" in ci[1:]
    assert "make test-packaging" in ci  # the installed-wheel test (slow)
    pc = (ROOT / ".pre-commit-config.yaml").read_text()
    assert "ruff check" in pc and "ruff format --check" in pc
    py = (ROOT / "pyproject.toml").read_text()
    assert "[tool.ruff.format]" in py and 'requires = ["setuptools>=77"' in py
