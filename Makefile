# Set-up and entry points. `make demo` and `make test` work on a fresh machine
# with Python 3.11: they create .venv, install the project, then run.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out/demo
SCENARIO ?= config/scenarios/stair-climbing-unknown.toml

.PHONY: venv demo test lint unit bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	# compile the planner's numba kernels into their on-disk cache now, not in the first plan
	$(BIN)/stairs daemon planner --config config/planner.toml --warm-up
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/stairs sim run --scenario $(SCENARIO) --headless --out $(OUT)
	@echo "Rerun recording: $(OUT)/run.rrd   summary: $(OUT)/summary.json"

lint: $(STAMP)
	$(BIN)/ruff check protocol runtime robot_sim tests bench
	$(BIN)/mypy protocol runtime robot_sim

unit: $(STAMP)
	$(BIN)/python -m pytest -n 2 -q

test: lint unit

bench: $(STAMP)
	# bench/support/ holds the helpers the benchmarks import (no figures of their own)
	for b in bench/*.py; do $(BIN)/python $$b --quick || exit 1; done

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache
