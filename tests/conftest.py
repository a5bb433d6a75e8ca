"""Shared fixtures. Tests that use ../shared skip when it is absent (a user's clone)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VALVECTL_SHARED", ROOT.parent / "shared"))

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def shared_dir() -> Path:
    if not SHARED.is_dir():
        pytest.skip("../shared is absent (only the developers' checkout has it)")
    return SHARED


@pytest.fixture
def invoke_cli(tmp_path):
    """Run the CLI in-process; returns (exit_code, stdout, stderr)."""
    from valvectl.cli._common import STATE

    def _run(*args: str):
        import contextlib
        import io

        from valvectl.cli.app import main

        out, err = io.StringIO(), io.StringIO()
        code = 0
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main(list(map(str, args)))
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        STATE.quiet = False
        STATE.debug = False
        return code, out.getvalue(), err.getvalue()

    return _run


@pytest.fixture
def interrupt_after(monkeypatch):
    """``interrupt_after(module, name, n)``: make ``module.name`` (a chunk runner
    ``f(job, chunk)``) finish ``n`` chunks, then raise KeyboardInterrupt (a Ctrl-C
    mid-sweep); returns the real function, to restore with monkeypatch.setattr."""

    def _patch(module, name: str, n: int = 1):
        real = getattr(module, name)
        calls = []

        def limited(job, chunk):
            if len(calls) == n:
                raise KeyboardInterrupt
            calls.append(chunk)
            return real(job, chunk)

        monkeypatch.setattr(module, name, limited)
        return real

    return _patch
