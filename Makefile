# Two commands do all the set-up: `make demo` and `make test` each create .venv if missing.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test check lint types venv clean images ci-deps

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) on PATH (set PYTHON=...)"; exit 1; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/screwrail demo --out out

check: lint types

lint: $(STAMP)
	$(BIN)/ruff check .

types: $(STAMP)
	$(BIN)/mypy

test: $(STAMP) check
	$(BIN)/python -m pytest -q

# the container images (docs/deploy.md); ci-deps: the engine and compose plugin (root)
images:
	docker/images.sh

ci-deps:
	docker/ci-deps.sh

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache
