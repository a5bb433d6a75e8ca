# valvectl — every target works from a fresh clone: the venv is built on demand.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
VALVECTL := $(VENV)/bin/valvectl
STAMP := $(VENV)/.installed
# numba's on-disk cache of compiled kernels (second runs start in < 1 s)
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba_cache
export MPLBACKEND := Agg

.PHONY: install test test-all test-packaging test-lowest constraints lint bench figures clean help sample-data

help:
	@echo "make figures   set up and rebuild every paper figure from sample_data/ (incremental)"
	@echo "make test      set up and run the fast test suite"
	@echo "make test-all  include the slow tests"
	@echo "make test-packaging  build the wheel, install it in a fresh venv, run the commands"
	@echo "make lint      ruff check and ruff format --check (as CI and pre-commit)"
	@echo "make bench     benchmarks -> BENCHMARKS.md"
	@echo "make install   create .venv with valvectl installed (editable, test and dev extras)"
	@echo "make test-lowest  the fast tests in a venv with the lowest allowed typer (separate, not in .ci/run)"
	@echo "make constraints  rewrite constraints.txt from .venv (the versions behind REPRODUCTION.md)"

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[test,dev]'
	@touch $@

test: $(STAMP)
	$(PY) -m pytest -q || [ $$? -eq 5 ]  # 5 = no tests collected

test-all: $(STAMP)
	$(PY) -m pytest -q -m "slow or not slow"

# the installed wheel (no checkout) runs the commands: slow (builds a wheel, compiles numba)
test-packaging: $(STAMP)
	$(PY) -m pytest -q -m slow tests/test_packaging.py

# the lowest typer pyproject.toml allows, with a click of its time (typer < 0.22 with click
# 8.5 works but warns on import, an error under pytest's -W error), the rest as in
# constraints.txt; the CLI tests. Not part of .ci/run (a second venv: ~3 min + 1 min tests)
LOWEST := typer==0.16.0 click==8.2.1
test-lowest:
	rm -rf .venv-lowest && $(PYTHON) -m venv .venv-lowest
	.venv-lowest/bin/pip install --quiet --upgrade pip
	grep -v -E '^(typer|click)==' constraints.txt > .venv-lowest/constraints.txt
	.venv-lowest/bin/pip install --quiet -c .venv-lowest/constraints.txt -e '.[test]' $(LOWEST)
	.venv-lowest/bin/python -m pytest -q tests/test_cli_*.py tests/test_*_cli.py

# the exact versions of the environment the numbers in REPRODUCTION.md and BENCHMARKS.md
# were made with (`pip install -c constraints.txt -e '.[test]'` reproduces it)
constraints: $(STAMP)
	$(VENV)/bin/pip freeze --exclude-editable | grep -v -E '^(-e |valvectl)' > constraints.txt

# the same two checks as .pre-commit-config.yaml
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: $(STAMP)
	$(VALVECTL) bench --out build/bench --markdown BENCHMARKS.md

# sample_data/ is small and regenerated from seeds (byte-identical; see SHA256SUMS there)
sample-data: $(STAMP)
	$(VALVECTL) synth logs --out sample_data/logs --seed 0 --rate 25
	$(VALVECTL) synth video --out sample_data/video --seed 1
	$(VALVECTL) synth waits --out sample_data/waits --seed 2
	$(VALVECTL) synth trials --out sample_data/trials --seed 3 --preset sample

clean:
	rm -rf build figures

include pipelines/figures.mk
