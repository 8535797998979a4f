# Two entry points for a fresh machine: `make reproduce` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: reproduce test lint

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

reproduce: $(VENV)/.core
	$(BIN)/asrn reproduce all --out results --force

lint: $(VENV)/.dev
	$(BIN)/ruff check .

test: lint
	$(BIN)/pytest
