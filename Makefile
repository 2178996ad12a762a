# twr-symbolic. `make demo` runs the main job, `make test` the tests; both set up .venv.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PARAMS ?= paper
BUILD := build

.PHONY: setup demo report regenerate-model bench test test-fast lint format notebooks clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The main job: what a user runs after changing a parameter file.
demo: regenerate-model report

# Derive, design and write generated/ (CasADi functions, C, manifest) for PARAMS,
# atomically: on any failure generated/ stays as it was.
regenerate-model: $(STAMP)
	$(VENV)/bin/twr-symbolic regenerate --params $(PARAMS) --out generated

# Benchmarks; results under docs/benchmarks/.
bench: $(STAMP)
	$(PY) bench/bench_codegen.py

report: $(STAMP)
	$(VENV)/bin/twr-symbolic report --params $(PARAMS)

test: lint
	$(PY) -m pytest

test-fast: $(STAMP)
	$(PY) -m pytest -m "not slow"

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests derivation bench
	$(VENV)/bin/ruff format --check src tests derivation bench

format: $(STAMP)
	$(VENV)/bin/ruff format src tests derivation bench
	$(VENV)/bin/ruff check --fix src tests derivation bench

# Render the derivation notebooks (executed) as .ipynb and HTML under build/notebooks.
notebooks: $(STAMP)
	mkdir -p $(BUILD)/notebooks
	for nb in derivation/[0-9]*.py; do \
	  name=$$(basename $$nb .py); \
	  $(VENV)/bin/jupytext --to ipynb --output $(BUILD)/notebooks/$$name.ipynb $$nb && \
	  $(VENV)/bin/jupyter nbconvert --to html --execute \
	    --output-dir $(BUILD)/notebooks $(BUILD)/notebooks/$$name.ipynb || exit 1; \
	done

clean:
	rm -rf $(BUILD) dist .pytest_cache .ruff_cache src/*.egg-info
