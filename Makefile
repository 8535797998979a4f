# Entry points for a fresh machine: `make reproduce`, `make test` and `make docs`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
# Material prints a banner about its successor on every build; the build's own warnings still show.
export NO_MKDOCS_2_WARNING := 1

.PHONY: reproduce test lint docs install-test

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip

# Core install: enough for every bandit figure.
$(VENV)/.core: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -e .
	touch $@

# Where torch comes from. It is installed before the deep extra, so that the extra finds it and
# pulls in no other build. Empty (the default): pip's configured sources, which on the machines
# this project is developed on hold the CPU build. On an ordinary machine, where PyPI's torch is a
# CUDA build of several GB, take the CPU build from PyTorch's index:
#   make test TORCH_INDEX=https://download.pytorch.org/whl/cpu
TORCH_VERSION ?= 2.13.0
TORCH_INDEX ?=
TORCH_PIP_ARGS := $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX))

# Everything the tests use (a 2.8 GB environment with the CPU build of torch).
$(VENV)/.dev: pyproject.toml | $(BIN)/python
	$(BIN)/pip install $(TORCH_PIP_ARGS) torch==$(TORCH_VERSION)
	$(BIN)/pip install -e ".[deep,ray,dev,jax]"
	touch $@

# The site's builder (mkdocs, Material, mkdocstrings, latex2mathml for the maths); it reads the
# sources and imports nothing heavy.
$(VENV)/.docs: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -e ".[docs]"
	touch $@

reproduce: $(VENV)/.core
	$(BIN)/asrn reproduce all --out results --force

lint: $(VENV)/.dev
	$(BIN)/ruff check .

# What CI runs (.ci/run): the linter, the tests, the site with warnings as errors, then the
# package as a user gets it.
test: lint $(VENV)/.docs
	$(BIN)/pytest
	$(BIN)/mkdocs build --strict
	$(MAKE) install-test

# The user guide and the references (the CLI's generated from its parsers), warnings as errors;
# the site goes to site/ (open site/index.html; for its search, serve it: python -m http.server -d site).
docs: $(VENV)/.docs
	$(BIN)/mkdocs build --strict

# The built wheel and sdist pass `twine check` and hold what they must (tests/test_release.py
# lists them); the wheel, installed into a fresh virtual environment (its dependencies from pip),
# imports, runs `asrn demo --smoke` and finds the example sweep specs it ships.
INSTALL_TEST := build/install-test
install-test: $(VENV)/.dev
	rm -rf $(INSTALL_TEST)
	$(BIN)/python -m build --no-isolation --outdir $(INSTALL_TEST)/dist .
	$(BIN)/twine check --strict $(INSTALL_TEST)/dist/*
	ASRN_DIST=$(INSTALL_TEST)/dist $(BIN)/pytest -q tests/test_release.py
	$(BIN)/python -m venv $(INSTALL_TEST)/venv
	$(INSTALL_TEST)/venv/bin/pip install --quiet --disable-pip-version-check $(INSTALL_TEST)/dist/*.whl
	cd $(INSTALL_TEST) && venv/bin/python -c "import asrn; print('asrn', asrn.__version__, 'from', asrn.__file__)"
	cd $(INSTALL_TEST) && venv/bin/asrn demo --smoke
	cd $(INSTALL_TEST) && venv/bin/asrn sweep --example fig5-small > fig5-small.toml
	cd $(INSTALL_TEST) && venv/bin/asrn sweep fig5-small.toml --out sweep --dry-run
