# twr-symbolic. `make demo` runs the main job, `make test` the tests; both set up .venv.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PARAMS ?= paper
BUILD := build

.PHONY: setup demo docs-figures c-demo report regenerate-model bench test test-fast lint format notebooks clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

CC ?= cc
CFLAGS_STRICT := -std=c99 -pedantic -Wall -Wextra -Werror -O2
RUNTIME_C := src/twr_symbolic/runtime/c

# The main job: regenerate the model if it is stale, then every scenario for both
# controllers on the three plants; figures and metrics under build/demo.
demo: generated/manifest.json
	$(VENV)/bin/twr-symbolic demo --out $(BUILD)/demo

# Refresh the copies of the demo figures the README shows.
docs-figures: demo
	mkdir -p docs/figures
	cp $(BUILD)/demo/balance.png $(BUILD)/demo/sine.png $(BUILD)/demo/yaw_ramp.png \
	  $(BUILD)/demo/xy.png docs/figures/

# Derive, design and write generated/ (CasADi functions, C, manifest) for PARAMS,
# atomically: on any failure generated/ stays as it was.
regenerate-model: $(STAMP)
	$(VENV)/bin/twr-symbolic regenerate --params $(PARAMS) --out generated

generated/manifest.json: $(STAMP) pyproject.toml $(wildcard src/twr_symbolic/*.py src/twr_symbolic/*/*.py) $(wildcard $(PARAMS))
	$(VENV)/bin/twr-symbolic regenerate --params $(PARAMS) --out generated

# The plain-C closed loop (no Python needed): build, run, write a CSV trajectory.
c-demo:
	mkdir -p $(BUILD)/c-demo
	$(CC) $(CFLAGS_STRICT) -Igenerated/c -I$(RUNTIME_C) generated/c/twr_generated.c \
	  $(RUNTIME_C)/twr_loop.c $(RUNTIME_C)/twr_demo.c -lm -o $(BUILD)/c-demo/twr_demo
	$(BUILD)/c-demo/twr_demo 0.1 3 > $(BUILD)/c-demo/trajectory.csv
	@echo "wrote $(BUILD)/c-demo/trajectory.csv ($$(wc -l < $(BUILD)/c-demo/trajectory.csv) lines)"

# Benchmarks; results in docs/benchmarks.md.
bench: $(STAMP)
	$(PY) bench/run_benchmarks.py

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
