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

# PYTEST_ARGS passes options through: `make test PYTEST_ARGS='-m "not slow"'` is the fast subset
PYTEST_ARGS ?=
test: $(VENV)/.installed-dev
	$(VENV)/bin/python -m pytest $(PYTEST_ARGS)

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
