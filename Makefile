# Entry points for a fresh machine: `make reproduce`, `make test` and `make docs`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: reproduce test lint docs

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
	$(BIN)/pip install -e ".[deep,ray,dev]"
	touch $@

# The API reference's builder (mkdocs with mkdocstrings); it reads the sources, imports nothing heavy.
$(VENV)/.docs: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -e ".[docs]"
	touch $@

reproduce: $(VENV)/.core
	$(BIN)/asrn reproduce all --out results --force

lint: $(VENV)/.dev
	$(BIN)/ruff check .

# What CI runs (.ci/run): the linter, the tests, then the API reference with warnings as errors.
test: lint $(VENV)/.docs
	$(BIN)/pytest
	$(BIN)/mkdocs build --strict

# The API reference from the docstrings, warnings as errors; the site goes to site/.
docs: $(VENV)/.docs
	$(BIN)/mkdocs build --strict
