# Two commands on a fresh clone:  `make demo` (set up + the main job), `make test` (set up + tests).
VENV ?= .venv
PY := $(VENV)/bin/python
PANTRY := $(VENV)/bin/pantry
export DVC_NO_ANALYTICS := 1
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: setup demo test test-all lint bench clean

# The venv is rebuilt when pyproject.toml changes. torch is pinned to the CPU build. The ray extra
# (the Ray launcher, ~20 s to install) and the gym extra come too, so their tests run in `make test` and CI.
$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev,ray,gym]'
	-$(VENV)/bin/rerun analytics disable >/dev/null 2>&1
	touch $@

setup: $(VENV)/.installed

# The main job: the paper's whole protocol (its measured time: docs/results.md).
demo: setup
	$(PANTRY) reproduce profile=paper

# On every core (pytest-xdist): each test file runs whole on one worker (--dist loadfile), so
# a module's shared fixture (a dataset, a reproduced profile) is built once, not once per worker.
XDIST := -n auto --dist loadfile

test: setup
	$(PY) -m pytest $(XDIST)

test-all: setup
	$(PY) -m pytest $(XDIST) --runslow

lint: setup
	$(VENV)/bin/ruff check pantry tests benchmarks examples scripts
	$(VENV)/bin/ruff format --check pantry tests benchmarks examples scripts

# Every benchmark at a size that runs in under 5 minutes; one table in benchmarks/results.md.
bench: setup
	$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
