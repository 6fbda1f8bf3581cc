# Two commands do everything on a fresh machine (see README):
#   make demo   - set up .venv on first use, then run the reference inspection mission
#   make test   - set up .venv on first use, then run the test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# `make demo` installs what a mission needs (the package alone); `make test` adds the test extras
# (MuJoCo, example-robot-data, pytest, ...) to the same environment. Both install the exact versions
# of requirements/lock.txt (pip constraints: the package's ranges stay in pyproject.toml for users
# who install it into their own environment), so a fresh machine next month resolves what the
# baselines were measured on. Each stamp is redone when pyproject.toml or the lock changes.
LOCK       := requirements/lock.txt
RUN_STAMP  := $(VENV)/.installed-run
TEST_STAMP := $(VENV)/.installed-test

.PHONY: demo test test-all bench bench-convergence robot-files lock clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# After an install the compiled kernels are built once (about twenty seconds, two processes) and cached on disk, so that
# no mission, test or Dask worker pays for it by surprise (see breve.kernels).
$(RUN_STAMP): pyproject.toml $(LOCK) | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -c $(LOCK) -e .
	$(BIN)/python -m breve.kernels
	@touch $(RUN_STAMP)

$(TEST_STAMP): pyproject.toml $(LOCK) | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -c $(LOCK) -e '.[test]'
	$(BIN)/python -m breve.kernels
	@touch $(TEST_STAMP) $(RUN_STAMP)

demo: $(RUN_STAMP)
	$(BIN)/breve run specs/inspection.yaml

# The kernels are warmed again first (about 3 s when they are): after an edit of a kernel source
# the tests then fly the new code, compiled at the install's levels (breve.kernels).
test: $(TEST_STAMP)
	$(BIN)/python -m breve.kernels
	$(BIN)/python -m pytest -m "not slow"

test-all: $(TEST_STAMP)
	$(BIN)/python -m breve.kernels
	$(BIN)/python -m pytest

# Benchmarks print figures and ratios (and write bench/results/*.json); tests never time anything.
bench: $(TEST_STAMP)
	$(BIN)/python bench/dynamics_cost.py
	$(BIN)/python bench/step_cost.py
	$(BIN)/python bench/mission_breakdown.py
	$(BIN)/python bench/kernel_boundary.py
	$(BIN)/python bench/link_cost.py
	$(BIN)/python bench/plant_cost.py
	$(BIN)/python bench/coverage_cost.py
	$(BIN)/python bench/campaign_scaling.py
	$(BIN)/python bench/case_setup.py
	$(BIN)/python bench/allocation_solvers.py
	$(BIN)/python bench/startup.py
	$(BIN)/python bench/compile_cost.py

# The convergence study behind the default plant step (about 2 min).
bench-convergence: $(TEST_STAMP)
	$(BIN)/python bench/plant_convergence.py

# Regenerate the shipped reference robot files (a test checks they match).
robot-files: $(RUN_STAMP)
	$(BIN)/python -m breve.model.reference_robot

# Re-resolve the lock from pyproject.toml's ranges (today's newest versions for CPython 3.11 on this
# platform) with uv; then `make test`, and re-pin what moves (tests/baselines/).
lock: | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet uv
	$(BIN)/python -m uv pip compile pyproject.toml --extra test --python-version 3.11 -o $(LOCK)

clean:
	rm -rf $(VENV) .pytest_cache build src/*.egg-info
