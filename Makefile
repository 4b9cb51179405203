# strandcap developer commands. `make setup` then `make test` on a fresh machine.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: setup test lint bench clean

setup:
	bash scripts/setup.sh

test:
	$(BIN)/ruff check strandcap tests benchmarks
	$(BIN)/python -m pytest

lint:
	$(BIN)/ruff check strandcap tests benchmarks

bench:
	$(BIN)/python benchmarks/bench_foundation.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
