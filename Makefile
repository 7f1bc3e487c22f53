# jaxenergy: every target bootstraps .venv from nothing, with the versions of constraints.txt.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
# What is installed: the checkout, editable (developers), or a built wheel (CI: PACKAGE=dist/...whl).
PACKAGE ?= -e .
CONSTRAINTS ?= constraints.txt
# --no-compile: pip byte-compiles one module after another; BYTECODE then compiles what was
# installed (site-packages and the checkout's package) on every core. Without bytecode, a process
# whose environment sets PYTHONDONTWRITEBYTECODE (common in containers) compiles every module
# it imports from source, every time: 2.5-3 s per process (docs/performance.md, "A fresh clone's
# set-up, collection and end"). The installed packages' own test folders are left out (nothing
# imports them; 15.1 -> 10.7 s); a file that does not compile is left as pip leaves it (no error).
INSTALL = $(PIP) install -q --no-compile -c $(CONSTRAINTS)
BYTECODE = $(PY) -m compileall -qq -j 0 -x '/site-packages/.+/tests/' $$($(PY) -c 'import sysconfig; print(*sorted({sysconfig.get_path(k) for k in ("purelib", "platlib")}))') jaxenergy || true
# Test processes (pytest-xdist): the suites are compile-bound and XLA compiles on one thread,
# so two workers use both of CI's cores. The default suite goes file by file, or group by group
# where files share programs (`--dist loadgroup`: tests/conftest.py; module fixtures built once,
# the longest groups of the previous run first); the slow suite test by test (one file holds a
# third of its time; BENCHMARKS.md, "Test suites"). The tests keep
# their compilations in $(VENV)/cache (tests/conftest.py; versioned): a second run is warm.
TEST_WORKERS ?= $(shell $(PYTHON) -c 'import os; print(max(1, min(4, os.cpu_count() or 1)))')
PYTEST_ARGS ?=
# INSTALLED=1 tests the package installed in $(VENV) (CI): pytest runs from a scratch folder,
# where the checkout's jaxenergy/ is not importable, and tests/conftest.py fails the run unless
# jaxenergy came from site-packages. Otherwise the tests run from the checkout.
INSTALLED ?=
ifeq ($(INSTALLED),1)
RUN_PYTEST = mkdir -p $(VENV)/testrun && cd $(VENV)/testrun && JAXENERGY_TEST_INSTALLED=1 $(abspath $(PY)) -m pytest \
	-c $(CURDIR)/pyproject.toml --rootdir=$(CURDIR) -p no:cacheprovider
TEST_DIR = $(CURDIR)/tests
else
RUN_PYTEST = $(PY) -m pytest
TEST_DIR = tests
endif
PYTEST = $(RUN_PYTEST) -q -n $(TEST_WORKERS) $(PYTEST_ARGS)

.PHONY: install test test-slow reproduce bench constraints clean

$(VENV)/.runtime: pyproject.toml $(CONSTRAINTS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(INSTALL) $(PACKAGE)
	$(BYTECODE)
	touch $@

$(VENV)/.dev: pyproject.toml $(CONSTRAINTS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(INSTALL) $(PACKAGE)'[dev]'
	$(BYTECODE)
	touch $(VENV)/.runtime $@

install: $(VENV)/.dev

test: $(VENV)/.dev
	$(PYTEST) --dist loadgroup $(TEST_DIR)

test-slow: $(VENV)/.dev
	$(PYTEST) --dist worksteal -m slow $(TEST_DIR)

reproduce: $(VENV)/.runtime
	$(VENV)/bin/jaxenergy reproduce --out results

bench: $(VENV)/.dev
	$(PY) scripts/bench.py --reproduce

# The newest versions within constraints.in's bounds, resolved in a fresh environment, written
# to constraints.txt (README, "Dependencies": the cadence). Run the suites before committing it.
constraints:
	rm -rf .venv-constraints
	$(PYTHON) -m venv .venv-constraints
	.venv-constraints/bin/python -m pip install -q --upgrade pip
	.venv-constraints/bin/python -m pip install -q -c constraints.in '.[dev]'
	{ printf '%s\n' "# The versions CI passes with (pip freeze of the dev environment; \`make constraints\` regenerates" \
	    "# it within the bounds of constraints.in). Used by every install of the Makefile and by .ci/run."; \
	  .venv-constraints/bin/python -m pip freeze --exclude-editable | grep -v '^jaxenergy'; } > constraints.txt.tmp
	mv constraints.txt.tmp constraints.txt
	rm -rf .venv-constraints

clean:
	rm -rf $(VENV) .venv/cache results .pytest_cache .hypothesis dist build
