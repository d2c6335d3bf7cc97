# The two commands of the README's Quickstart. Each sets everything up (a .venv with the package
# and all its extras) and then does its job. Needs only Python >= 3.11 and make.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test bench lint typecheck install clean leaderboard paper-table3

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[all,dev]'
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/gridbench run suites/random_8x8.yaml --planners all

# The tests on every core (pytest-xdist), then those marked `alone` (Ray, timed) by themselves.
# Those marked `slow` (trainings, builds, Ray clusters, subprocess-heavy cases: about 10 minutes
# more) run with SLOW=1, as CI runs them (.ci/run).
TEST_WORKERS ?= auto
SLOW ?=
SKIP_SLOW := $(if $(SLOW),, and not slow)
test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist worksteal -m 'not alone$(SKIP_SLOW)'
	$(BIN)/python -m pytest -m 'alone$(SKIP_SLOW)'

# Timing comparisons, one line per finished benchmark as it goes, then a table per group (median,
# interquartile range, rounds; short names). `make bench K=astar` runs what `-k astar` selects.
BENCH_OPTIONS := -p tests.benchmarks.bench_progress --benchmark-only \
	--benchmark-columns=median,iqr,rounds --benchmark-name=short
bench: $(STAMP)
	$(BIN)/python -m pytest tests/benchmarks $(BENCH_OPTIONS) $(if $(K),-k '$(K)')

# The reference leaderboard in leaderboard/: every available planner on every shipped suite, run
# from scratch into a fresh database (build/leaderboard.sqlite, kept for auditing), then rendered.
# Serial by default so that planning times are not disturbed; `make leaderboard WORKERS=4` for more.
WORKERS ?= 1
LEADERBOARD_DB := build/leaderboard.sqlite
# The Neural A* maze dataset (not in this repository); its suite is left out where it is missing.
PLANNING_DATA ?= ../shared/data/planning-datasets

leaderboard: $(STAMP)
	mkdir -p build
	rm -f $(LEADERBOARD_DB) $(LEADERBOARD_DB)-wal $(LEADERBOARD_DB)-shm
	for suite in suites/*.yaml; do \
		$(BIN)/gridbench run $$suite --planners all --workers $(WORKERS) --no-progress \
			--db $(LEADERBOARD_DB) || exit 1; \
	done
	if [ -f $(PLANNING_DATA)/mazes_032_moore_c8.trainval.npz ]; then \
		$(BIN)/gridbench run suites/planning/mazes_032_moore.yaml --planners all \
			--workers $(WORKERS) --no-progress --maps-dir $(PLANNING_DATA) \
			--db $(LEADERBOARD_DB) || exit 1; \
	fi
	$(BIN)/gridbench leaderboard --db $(LEADERBOARD_DB) --out leaderboard

# The Lv et al. 2019 reproduction's Table 3 (research/lv2019/paper-table3.md and its plots); the
# study's experiments are in research/lv2019/Makefile.
paper-table3: $(STAMP)
	$(MAKE) -C research/lv2019 table

lint: $(STAMP)
	$(BIN)/ruff check gridbench planners tests research

# The type checker over gridbench/ (its settings: [tool.mypy] in pyproject.toml).
typecheck: $(STAMP)
	$(BIN)/mypy

clean:
	rm -rf $(VENV) build *.egg-info results.sqlite results.sqlite-wal results.sqlite-shm
