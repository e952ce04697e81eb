# Every target sets up its own virtual environment in .venv.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv test lint demo bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

test: $(STAMP)
	./.ci/setup-system
	$(MAKE) lint
	$(BIN)/python -m pytest -q -n 2

demo: $(STAMP)
	$(BIN)/python -m wbc.cli demo --out results

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[bench]'
	$(BIN)/python benchmarks/bench_tick.py
	$(BIN)/python benchmarks/bench_breakdown.py

clean:
	rm -rf $(VENV) results .pytest_cache .mypy_cache .ruff_cache
