# activemount developer tasks.  PYTHON may point at a virtual environment's interpreter.
PYTHON ?= python3

.PHONY: install derive check-derive test lint bench reproduce clean

install:
	$(PYTHON) -m pip install -e '.[test]'

derive:            ## regenerate generated/ from derivation/topologies/*.toml
	$(PYTHON) -m derivation

check-derive:      ## exit 1 with a diff if generated/ is stale
	$(PYTHON) -m derivation --check

test:
	$(PYTHON) -m pytest -q

lint:
	$(PYTHON) -m ruff check src derivation tests

clean:
	rm -rf build dist *.egg-info .pytest_cache .ruff_cache
	find . -name __pycache__ -prune -exec rm -rf {} +
