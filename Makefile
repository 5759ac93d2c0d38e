# Everything starts from a fresh clone: the first target that needs it creates .venv.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
EXTRAS := $(VENV)/.extras

.PHONY: demo test lint typecheck pytest docs bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,docs]'
	touch $(STAMP)

# The optional extras (Dask, scikit-fem) for the test suite only; make demo stays light.
$(EXTRAS): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,docs,dask,fem]'
	touch $(EXTRAS)

demo: $(STAMP)
	$(BIN)/lcegait demo --out out/demo

lint: $(STAMP)
	$(BIN)/ruff check plant controllers experiments tests docs/conf.py

typecheck: $(STAMP)
	$(BIN)/mypy

pytest: $(EXTRAS)
	MPLBACKEND=Agg LCEGAIT_REQUIRE_EXTRAS=1 $(BIN)/python -m pytest -q

test: lint typecheck pytest

docs: $(STAMP)
	MPLBACKEND=Agg $(BIN)/sphinx-build -W --keep-going -q -b html docs docs/_build/html

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,docs,dask,bench]'
	$(BIN)/python -m experiments.bench
	$(BIN)/python -m experiments.bench_simulate
	$(BIN)/python -m experiments.bench_control
	$(BIN)/python -m experiments.bench_design_sweep
	$(BIN)/python -m experiments.bench_sweep
	$(BIN)/python -m experiments.bench_certify

clean:
	rm -rf $(VENV) docs/_build .pytest_cache .mypy_cache .ruff_cache
