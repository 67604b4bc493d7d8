# Two commands for users: `make reproduce` (set up, run the workflow on the demo corpus) and
# `make test` (set up, run the test suite). Both create .venv from requirements.lock once.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: setup reproduce test lint benchmark clean

setup: $(VENV)/.installed

$(VENV)/.installed: requirements.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements.lock
	$(BIN)/pip install --quiet --no-deps -e .
	touch $@

reproduce: setup
	$(BIN)/snakemake --cores 2

test: setup
	$(BIN)/python -m pytest -q

lint: setup
	$(BIN)/snakemake --lint

benchmark: setup
	$(BIN)/python benchmarks/bench_dynamics.py

clean:
	rm -rf results .snakemake
