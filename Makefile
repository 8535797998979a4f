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

# Everything the tests use. torch is pinned to the CPU build this machine keeps on disk and is
# installed before the deep extra, so that no CUDA build is pulled in.
$(VENV)/.dev: pyproject.toml | $(BIN)/python
	$(BIN)/pip install torch==2.13.0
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
# the site goes to site/ (open site/index.html).
docs: $(VENV)/.docs
	$(BIN)/mkdocs build --strict

# The built wheel and sdist pass `twine check`; the wheel, installed into a fresh virtual
# environment (its dependencies from pip), imports and runs `asrn demo --smoke`.
INSTALL_TEST := build/install-test
install-test: $(VENV)/.dev
	rm -rf $(INSTALL_TEST)
	$(BIN)/python -m build --no-isolation --outdir $(INSTALL_TEST)/dist .
	$(BIN)/twine check --strict $(INSTALL_TEST)/dist/*
	$(BIN)/python -m venv $(INSTALL_TEST)/venv
	$(INSTALL_TEST)/venv/bin/pip install --quiet --disable-pip-version-check $(INSTALL_TEST)/dist/*.whl
	cd $(INSTALL_TEST) && venv/bin/python -c "import asrn; print('asrn', asrn.__version__, 'from', asrn.__file__)"
	cd $(INSTALL_TEST) && venv/bin/asrn demo --smoke
