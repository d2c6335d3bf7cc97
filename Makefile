# The two commands of the README's Quickstart. Each sets everything up (a .venv with the package
# and all its extras) and then does its job. Needs only Python >= 3.11 and make.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test bench lint install clean leaderboard paper-table3 train-paper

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

# The reference leaderboard in leaderboard/: every available planner on every shipped suite, run
# from scratch into a fresh database (build/leaderboard.sqlite, kept for auditing), then rendered.
# Serial by default so that planning times are not disturbed; `make leaderboard WORKERS=4` for more.
WORKERS ?= 1
LEADERBOARD_DB := build/leaderboard.sqlite

leaderboard: $(STAMP)
	mkdir -p build
	rm -f $(LEADERBOARD_DB) $(LEADERBOARD_DB)-wal $(LEADERBOARD_DB)-shm
	for suite in suites/*.yaml; do \
		$(BIN)/gridbench run $$suite --planners all --workers $(WORKERS) --no-progress \
			--db $(LEADERBOARD_DB) || exit 1; \
	done
	$(BIN)/gridbench leaderboard --db $(LEADERBOARD_DB) --out leaderboard

# The paper's Table 3 beside ours (leaderboard/paper-table3.md and its plots), from the shipped
# checkpoints and the seed study. `make train-paper` remakes both from scratch: about 100 min on
# two CPU cores (two trainings at a time, one thread each).
paper-table3: $(STAMP)
	$(BIN)/python -m planners.dqn.report table

TRAIN_SET := --set threads=1 --set eval_every=100000 --no-progress
train-paper: $(STAMP)
	$(BIN)/gridbench train dqn,p-dqn,n-dqn,pn-dqn --suite suites/random_5x5.yaml \
		--steps 300000 $(TRAIN_SET) --set eval_every=50000
	$(BIN)/gridbench train dqn,p-dqn,n-dqn,pn-dqn --suite suites/random_8x8.yaml \
		--seeds 0,1,2 --steps 400000 $(TRAIN_SET)
	$(BIN)/python -m planners.dqn.report ship checkpoints/*-grid-cb769bfe2ee7.pt \
		checkpoints/*-grid-f26119edf982.pt
	$(BIN)/python -m planners.dqn.report seeds checkpoints/*-grid-f26119edf982*.pt
	$(BIN)/python -m planners.dqn.report table

lint: $(STAMP)
	$(BIN)/ruff check gridbench planners tests

clean:
	rm -rf $(VENV) build *.egg-info results.sqlite results.sqlite-wal results.sqlite-shm
