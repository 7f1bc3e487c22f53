# jaxenergy: every target bootstraps .venv from nothing.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
# Test processes (pytest-xdist): the suites are compile-bound and XLA compiles on one thread,
# so two workers use both of CI's cores. The default suite goes one file per worker (module
# fixtures built once); the slow suite test by test (one file holds a third of its time), after
# its `heavy` tests (plain AD of the whole robot: 4.3 GB and 9.1 GB, measured alone) have
# run alone in one process (BENCHMARKS.md, "2026-12-18 (evening)").
TEST_WORKERS ?= $(shell $(PYTHON) -c 'import os; print(max(1, min(4, os.cpu_count() or 1)))')
PYTEST = $(PY) -m pytest -q -n $(TEST_WORKERS)

.PHONY: install test test-slow reproduce bench clean

$(VENV)/.runtime: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -e .
	touch $@

$(VENV)/.dev: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -e '.[dev]'
	touch $(VENV)/.runtime $@

install: $(VENV)/.dev

test: $(VENV)/.dev
	$(PYTEST) --dist loadfile

test-slow: $(VENV)/.dev
	$(PY) -m pytest -q -m 'slow and heavy'
	$(PYTEST) --dist worksteal -m 'slow and not heavy'

reproduce: $(VENV)/.runtime
	$(VENV)/bin/jaxenergy reproduce --out results

bench: $(VENV)/.dev
	$(PY) scripts/bench.py --reproduce

clean:
	rm -rf $(VENV) results .pytest_cache .hypothesis
