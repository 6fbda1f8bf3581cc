# Two commands do everything on a fresh machine (see README):
#   make demo   - set up .venv on first use, then run the reference inspection mission
#   make test   - set up .venv on first use, then run the test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-all bench bench-convergence robot-files clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/breve run specs/inspection.yaml

test: $(STAMP)
	$(BIN)/python -m pytest -m "not slow"

test-all: $(STAMP)
	$(BIN)/python -m pytest

# Benchmarks print figures and ratios (and write bench/results/*.json); tests never time anything.
bench: $(STAMP)
	$(BIN)/python bench/dynamics_cost.py
	$(BIN)/python bench/step_cost.py
	$(BIN)/python bench/plant_cost.py
	$(BIN)/python bench/coverage_cost.py
	$(BIN)/python bench/campaign_scaling.py

# The convergence study behind the default plant step (about 2 min).
bench-convergence: $(STAMP)
	$(BIN)/python bench/plant_convergence.py

# Regenerate the shipped reference robot files (a test checks they match).
robot-files: $(STAMP)
	$(BIN)/python -m breve.model.reference_robot

clean:
	rm -rf $(VENV) .pytest_cache build src/*.egg-info
