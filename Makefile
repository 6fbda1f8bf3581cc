# Two commands do everything on a fresh machine (see README):
#   make demo   - set up .venv on first use, then run the reference inspection mission
#   make test   - set up .venv on first use, then run the test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# `make demo` installs what a mission needs (the package alone); `make test` adds the test extras
# (MuJoCo, example-robot-data, pytest, ...) to the same environment. Each stamp is redone when
# pyproject.toml changes.
RUN_STAMP  := $(VENV)/.installed-run
TEST_STAMP := $(VENV)/.installed-test

.PHONY: demo test test-all bench bench-convergence robot-files clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# After an install the compiled kernels are built once (about a minute) and cached on disk, so that
# no mission, test or Dask worker pays for it by surprise (see breve.kernels).
$(RUN_STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -e .
	$(BIN)/python -m breve.kernels
	@touch $(RUN_STAMP)

$(TEST_STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	$(BIN)/python -m breve.kernels
	@touch $(TEST_STAMP) $(RUN_STAMP)

demo: $(RUN_STAMP)
	$(BIN)/breve run specs/inspection.yaml

test: $(TEST_STAMP)
	$(BIN)/python -m pytest -m "not slow"

test-all: $(TEST_STAMP)
	$(BIN)/python -m pytest

# Benchmarks print figures and ratios (and write bench/results/*.json); tests never time anything.
bench: $(TEST_STAMP)
	$(BIN)/python bench/dynamics_cost.py
	$(BIN)/python bench/step_cost.py
	$(BIN)/python bench/mission_breakdown.py
	$(BIN)/python bench/plant_cost.py
	$(BIN)/python bench/coverage_cost.py
	$(BIN)/python bench/campaign_scaling.py

# The convergence study behind the default plant step (about 2 min).
bench-convergence: $(TEST_STAMP)
	$(BIN)/python bench/plant_convergence.py

# Regenerate the shipped reference robot files (a test checks they match).
robot-files: $(RUN_STAMP)
	$(BIN)/python -m breve.model.reference_robot

clean:
	rm -rf $(VENV) .pytest_cache build src/*.egg-info
