# The two commands of the README's Quickstart. Each sets everything up (a .venv with the package
# and all its extras) and then does its job. Needs only Python >= 3.11 and make.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test bench lint install clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[all,dev]'
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/gridbench run suites/random_8x8.yaml --planners all

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python -m pytest tests/benchmarks --benchmark-only

lint: $(STAMP)
	$(BIN)/ruff check gridbench planners tests

clean:
	rm -rf $(VENV) build *.egg-info results.sqlite results.sqlite-wal results.sqlite-shm
