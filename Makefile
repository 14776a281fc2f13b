# Quick start:  make demo   (creates .venv, installs slpv, analyzes the bundled sample log)
#               make test   (creates .venv, installs slpv + dev tools, runs the quality gate and tests)
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: demo test install install-dev lint golden bench clean wheel-check

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

install: $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .

install-dev: $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'

demo: install
	$(BIN)/slpv analyze sample_logs/paper_example.csv --config sample_logs/paper_example.toml --out out/paper_example --force

lint: install-dev
	$(BIN)/ruff check slpv_cli tests bench
	$(BIN)/ruff format --check slpv_cli tests bench
	$(BIN)/mypy

test: lint
	$(BIN)/pytest -q

# Regenerate the golden files on purpose (then read `git diff tests/golden` before committing)
golden: install-dev
	SLPV_REGEN_GOLDEN=1 $(BIN)/pytest -q tests/test_golden.py

# Build the wheel, install it in a fresh venv and analyze the sample from another folder
wheel-check:
	bash .ci/wheel_check

bench: install
	$(BIN)/python bench/bench_analyze.py

clean:
	rm -rf $(VENV) out
