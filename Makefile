# twr-symbolic. `make demo` runs the main job, `make test` the tests; both set up .venv.
#
# PARAMS names the robot (a preset or a TOML file). Without it, every target keeps the
# robot the generated folder holds; with it, the folder is regenerated for that robot
# if (and only if) its manifest's input hash says it holds another one.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
TWR := $(VENV)/bin/twr-symbolic
STAMP := $(VENV)/.installed
PARAMS ?=
GENERATED ?= generated
BUILD := build
ROBOT := $(if $(PARAMS),--params $(PARAMS))

.PHONY: setup model demo docs-figures c-demo firmware report regenerate-model bench test \
	test-fast lint format notebooks clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@echo "make: setting up $(VENV): installing twr-symbolic with SymPy, CasADi, NumPy, SciPy,"
	@echo "      Jupyter, Matplotlib, pytest and ruff from PyPI (about a minute the first time)"
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

CC ?= cc
CFLAGS_STRICT := -std=c99 -pedantic -Wall -Wextra -Werror -O2
RUNTIME_C := src/twr_symbolic/runtime/c
# The runtime's library: every C source of it but the programs (those that define main).
RUNTIME_LIBRARY = $(shell grep -L '^int main' $(RUNTIME_C)/*.c)

# The generated folder, current for the robot (PARAMS, else the one it holds) and the
# toolkit: regenerated exactly when its content says it is stale. A missing or invalid
# PARAMS stops here, with exit status 2.
model: $(STAMP)
	$(TWR) regenerate --if-stale $(ROBOT) --generated $(GENERATED)

# The main job: every scenario for both controllers on the three plants; figures and
# metrics under build/demo.
demo: model
	$(TWR) demo --generated $(GENERATED) --out $(BUILD)/demo

# Refresh the copies of the demo and analysis figures the README shows.
docs-figures: demo
	mkdir -p docs/figures
	cp $(BUILD)/demo/balance.png $(BUILD)/demo/sine.png $(BUILD)/demo/yaw_ramp.png \
	  $(BUILD)/demo/xy.png docs/figures/
	rm -rf $(BUILD)/analysis
	$(TWR) analyze --generated $(GENERATED) --controller backstepping --estimator kalman \
	  --plot $(BUILD)/analysis > /dev/null
	cp $(BUILD)/analysis/nyquist_backstepping_kalman_*.png \
	  docs/figures/nyquist_backstepping_kalman.png

# Derive, design and write the generated folder (CasADi functions, C, manifest) for
# PARAMS (else the robot it holds), atomically: on any failure it stays as it was.
regenerate-model: $(STAMP)
	$(TWR) regenerate $(ROBOT) --generated $(GENERATED)

# The controller library on the simulated robot, in plain C (no Python needed): build,
# run, write a CSV trajectory.
c-demo: model
	mkdir -p $(BUILD)/c-demo
	$(CC) $(CFLAGS_STRICT) -I$(GENERATED)/c -I$(RUNTIME_C) $(GENERATED)/c/twr_generated.c \
	  $(RUNTIME_LIBRARY) $(RUNTIME_C)/twr_demo.c -lm -o $(BUILD)/c-demo/twr_demo
	$(BUILD)/c-demo/twr_demo 0.1 3 > $(BUILD)/c-demo/trajectory.csv
	@echo "wrote $(BUILD)/c-demo/trajectory.csv ($$(wc -l < $(BUILD)/c-demo/trajectory.csv) lines)"

# Benchmarks; results in docs/benchmarks.md.
# The controller library in single precision for a Cortex-M4F (arm-none-eabi-gcc) and the
# host: static libraries and headers under build/firmware, with each function's size.
firmware: model
	$(PY) -m twr_symbolic.firmware --generated $(GENERATED) --out $(BUILD)/firmware

bench: $(STAMP)
	$(PY) bench/run_benchmarks.py

report: $(STAMP)
	$(TWR) report $(ROBOT) --generated $(GENERATED)

# The suite on every core (pytest-xdist; the tests that share a module's fixture on one
# worker), one BLAS thread each so that the workers do not fight over the cores.
PYTEST := OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -n auto --dist loadgroup --durations=30

test: lint
	$(PYTEST)

test-fast: $(STAMP)
	$(PYTEST) -m "not slow"

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests derivation bench
	$(VENV)/bin/ruff format --check src tests derivation bench

format: $(STAMP)
	$(VENV)/bin/ruff format src tests derivation bench
	$(VENV)/bin/ruff check --fix src tests derivation bench

# Render the derivation notebooks (executed) as .ipynb and HTML under build/notebooks,
# for the robot of the generated folder.
notebooks: model
	mkdir -p $(BUILD)/notebooks
	for nb in derivation/[0-9]*.py; do \
	  name=$$(basename $$nb .py); \
	  $(VENV)/bin/jupytext --to ipynb --output $(BUILD)/notebooks/$$name.ipynb $$nb && \
	  TWR_SYMBOLIC_GENERATED=$(abspath $(GENERATED)) $(VENV)/bin/jupyter nbconvert \
	    --to html --execute --output-dir $(BUILD)/notebooks $(BUILD)/notebooks/$$name.ipynb \
	    || exit 1; \
	done

clean:
	rm -rf $(BUILD) dist .pytest_cache .ruff_cache src/*.egg-info
