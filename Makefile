# jaxenergy: every target bootstraps .venv from nothing.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip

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
	$(PY) -m pytest -q

test-slow: $(VENV)/.dev
	$(PY) -m pytest -q -m slow

reproduce: $(VENV)/.runtime
	$(VENV)/bin/jaxenergy reproduce --out results

bench: $(VENV)/.dev
	$(PY) scripts/bench.py --reproduce

clean:
	rm -rf $(VENV) results .pytest_cache .hypothesis
