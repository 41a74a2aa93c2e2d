# activemount developer tasks.  Everything runs in a local virtual environment, .venv/,
# created on first use from pyproject.toml (override with VENV=/path/to/venv).
VENV ?= .venv
PY := $(VENV)/bin/python
AM := $(VENV)/bin/activemount
STAMP := $(VENV)/.installed

.PHONY: run check install derive check-derive test lint bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

## The main job: Table 1 parameters, the paper's 6-DOF and 5-coordinate models at 400 Hz, 10 N.
run: $(STAMP)
	$(AM) info --topology paper
	$(AM) response --topology paper
	$(AM) response --topology paper-5dof

## Everything CI runs: lint, generated/ up to date, the test suite.
check: $(STAMP) lint check-derive test

derive: $(STAMP)       ## regenerate generated/ from derivation/topologies/*.toml
	$(PY) -m derivation

check-derive: $(STAMP) ## exit 1 with a diff if generated/ is stale
	$(PY) -m derivation --check

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check src derivation tests bench

clean:
	rm -rf build dist *.egg-info .pytest_cache .ruff_cache
	find . -name __pycache__ -prune -exec rm -rf {} +

bench: $(STAMP)        ## speed vs numpy / scipy baselines (one run, ratios)
	$(PY) bench/bench_frequency.py
