# Two commands do all the set-up: `make demo` and `make test` each create .venv if missing.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast check lint types imports venv sync-data clean images ci-deps

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) on PATH (set PYTHON=...)"; exit 1; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --progress-bar on -e ".[dev]"
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/screwrail demo --out out

check: lint types imports

lint: $(STAMP)
	$(BIN)/ruff check .

types: $(STAMP)
	$(BIN)/mypy

# the import layers (docs/architecture.md, "Layers"): no upward import, no cycle
imports: $(STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider tests/test_layers.py

# everything: pure tests, process/real-time/router tests (slow), Docker tests (containers)
test: $(STAMP) check
	$(BIN)/python -m pytest -q

# the pure tests only (markers: pyproject.toml; assigned in tests/conftest.py)
test-fast: $(STAMP) check
	$(BIN)/python -m pytest -q -m "not slow and not containers"

# the package's copy of the topology (package data) from the root docker-compose.yml
sync-data:
	cp docker-compose.yml docker-compose.realtime.yml screwrail/data/

# the container images (docs/deploy.md); ci-deps: the engine and compose plugin (root)
images:
	docker/images.sh

ci-deps:
	docker/ci-deps.sh

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache
