# activemount developer tasks.  Everything runs in a local virtual environment, .venv/,
# created on first use from pyproject.toml (override with VENV=/path/to/venv).
VENV ?= .venv
PY := $(VENV)/bin/python
AM := $(VENV)/bin/activemount
STAMP := $(VENV)/.installed

.PHONY: run docs docs-site check install derive check-derive test lint bench clean notebooks

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@# byte code of the editable sources, read even where PYTHONDONTWRITEBYTECODE is set
	@# (each command would compile them again: 0.46 -> 0.40 s for a warm `response`)
	$(PY) -m compileall -q src generated derivation > /dev/null
	touch $(STAMP)

install: $(STAMP)

## The main job: the paper's Section 3.1 on Table 1 (Cases 1-4, 400 Hz, 10 N), tables and
## figures written to out/reproduction/.
run: $(STAMP)
	$(AM) info --topology paper
	$(AM) reproduce --out out/reproduction

## Regenerate docs/reproduction.md, docs/tables/ and docs/figures/ (committed).
docs: $(STAMP)
	$(AM) reproduce --out docs

## The documentation site (mkdocs-material, mkdocstrings): built into site/, every warning an
## error (a broken link, a missing page, a docstring mkdocstrings cannot read).
docs-site: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict

## Everything CI runs: lint, generated/ up to date, the test suite, the documentation site.
check: $(STAMP) lint check-derive test docs-site

derive: $(STAMP)       ## regenerate generated/ from derivation/topologies/*.toml
	$(PY) -m derivation

check-derive: $(STAMP) ## exit 1 with a diff if generated/ is stale
	$(PY) -m derivation --check

test: $(STAMP)           ## the suite, one worker per core (pytest-xdist)
	$(PY) -m pytest -q -n auto

lint: $(STAMP)
	$(PY) -m ruff check src derivation tests bench tools

notebooks: $(STAMP)    ## execute every notebooks/*.ipynb top to bottom (exit 1 on a failure)
	$(PY) tools/run_notebooks.py

clean:
	rm -rf build dist site *.egg-info .pytest_cache .ruff_cache
	find . -name __pycache__ -prune -exec rm -rf {} +

bench: $(STAMP)        ## speed vs numpy / scipy / python-control baselines (one run, ratios)
	$(PY) -m pip install --quiet control padasip
	$(PY) bench/bench_frequency.py
	$(PY) bench/bench_timesim.py
	$(PY) bench/bench_adaptive.py
	$(PY) bench/bench_sweep.py
	$(PY) bench/bench_modal.py
	$(PY) bench/bench_elements.py
	$(PY) bench/bench_orders.py
	$(PY) bench/bench_fit.py
	$(PY) bench/bench_startup.py
	$(PY) bench/bench_topology_file.py
