# Everything runs inside .venv, created on first use from the system python3.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-unit test-slow bench install compile clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

# byte-compiled once here: the CLI and every test subprocess then skip compiling dobtune's modules
# (PYTHONDONTWRITEBYTECODE, set on some machines, stops Python from caching them itself)
compile: $(STAMP)
	$(BIN)/python -m compileall -q src

demo: $(STAMP) compile
	$(BIN)/python -m dobtune.cli.demo

test: $(STAMP) compile
	MPLBACKEND=Agg $(BIN)/python -m pytest -q

# the fast core: the tests of model and sim (the plant, roads, observer, laws, integration,
# sensitivities, metrics)
UNIT_TESTS := tests/model tests/sim
test-unit: $(STAMP) compile
	MPLBACKEND=Agg $(BIN)/python -m pytest -q $(UNIT_TESTS)

test-slow: $(STAMP) compile
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -m slow

bench: $(STAMP)
	$(BIN)/python bench/bench_simulate.py
	$(BIN)/python bench/bench_tune.py
	$(BIN)/python bench/bench_scenarios.py
	$(BIN)/python bench/bench_sweep.py
	$(BIN)/python bench/bench_assess.py
	$(BIN)/python bench/bench_implementation.py
	$(BIN)/python bench/bench_bound.py
	$(BIN)/python bench/bench_causal.py
	$(BIN)/python bench/bench_response.py
	$(BIN)/python bench/bench_report.py

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache
