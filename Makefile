# The README's two commands: `make demo` and `make test`.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
DCT    := $(VENV)/bin/dct

.PHONY: demo test setup setup-dev lint bench docs docs-serve clean

# two stamps: `make demo` installs dct alone (what train, eval and report need); test, lint and bench add
# the dev, ray and docs extras to the same venv (the docs-reference tests build pages with mkdocs)
$(VENV)/.installed: pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) on PATH"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# torch first and pinned: an open range would pull a multi-GB CUDA build
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-dev: $(VENV)/.installed
	$(PY) -m pip install --quiet -e '.[dev,ray,docs]'
	touch $@

setup: $(VENV)/.installed

setup-dev: $(VENV)/.installed-dev

demo: setup
	$(VENV)/bin/python -m dct.cli.demo

# PYTEST_ARGS passes options through: `make test PYTEST_ARGS='-m "not slow"'` is the fast subset, and
# `make test PYTEST_ARGS='-n 0'` runs the suite serially in one process (a later -n wins).
# The suite runs in pytest-xdist workers, one per logical CPU (`logical`, not `auto`: without psutil both
# count CPUs, but with it `auto` counts physical cores, one on a 2-vCPU CI runner), at most 4: many tests
# start processes of their own (sweep cells, two at a time; Ray nodes of 2 CPUs), so a worker per core of a
# big machine would only oversubscribe it, and the longest test (the Ray cluster) bounds the time anyway.
# --dist loadgroup keeps each xdist_group("ray") on one worker: two Ray clusters at once starve 2 cores.
TEST_WORKERS ?= -n logical --maxprocesses 4 --dist loadgroup
PYTEST_ARGS ?=
test: $(VENV)/.installed-dev
	$(VENV)/bin/python -m pytest $(TEST_WORKERS) $(PYTEST_ARGS)

lint: $(VENV)/.installed-dev
	$(VENV)/bin/ruff check dct tests benchmarks
	$(VENV)/bin/lint-imports

# the documentation site (mkdocs.yml): --strict, so a broken link, a page missing from the nav or a
# reference that does not render fails the build; the site lands in site/
$(VENV)/.docs-installed: pyproject.toml $(VENV)/.installed
	$(PY) -m pip install --quiet -e '.[dev,ray,docs]'
	touch $@

docs: $(VENV)/.docs-installed
	$(VENV)/bin/mkdocs build --strict

docs-serve: $(VENV)/.docs-installed
	$(VENV)/bin/mkdocs serve

bench: $(VENV)/.installed-dev
	$(VENV)/bin/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) build site *.egg-info
