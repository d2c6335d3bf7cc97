"""Planners on the ten shared MovingAI maps, every line of their ``-even-10.scen`` files, per map:
octile (the GPPC setting) for A* (jump point search), JPS+, subgoal graphs and pyastar2d; ``4``
and ``moore`` for A* and pyastar2d.

One benchmark per (model, planner, map), grouped per map and model with the map's query count
(``octile-den312d-all-270-queries``, ``4-den312d-...``, ``moore-den312d-...``). A round plans all
the map's queries once, so the benchmark's figure is the total time of the map's queries. Test
ids spell A* ``a-star`` (``gridbench-a-star``, ``py-a-star-2d`` for pyastar2d) so that
``-k astar`` selects only ``test_bench_astar.py``. The planner is built and, where it has
``prepare()``, prepared on the map in the setup, untimed (as the runner does, once per map before
its queries); ``extra_info`` has ``prepare_s`` and ``index_bytes`` (what ``prepare()`` returned).
``extra_info["median_us_per_query"]`` is the figure to set beside Warthog's: a separate, untimed
pass after the benchmark times each ``plan()`` call with ``time.perf_counter_ns`` (three passes;
a query's time is its median over them), and takes the median over the map's queries; also
``queries``, ``total_us`` (that pass's sum) and, under octile, ``warthog_jps_median_us``, the
target (Warthog's JPS on the same queries, issue 36) and whether it was met.

Every path of a gridbench planner costs the optimum within 1e-4: the ``.scen`` line's under
octile, ``gridbench.oracle.distances`` under ``4`` and ``moore``. pyastar2d's diagonal mode is
``moore`` (unit costs, corners cut): its octile answers solve an easier model and are not checked;
under ``4`` and ``moore`` they are. Planners that are not installed are skipped, saying why.

Warthog itself (C++, not part of this repository) prints nanoseconds per query:
``warthog-jps --alg jps --scen FILE``.
"""

from __future__ import annotations

import functools
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from conftest import SHARED_MOVINGAI

from gridbench import registry
from gridbench.api import Budget, Cell, Problem
from gridbench.maps.movingai import read_map, read_scen
from gridbench.metrics import path_cost, validate_path
from gridbench.oracle import distances

pytestmark = pytest.mark.skipif(
    not SHARED_MOVINGAI.is_dir(), reason=f"MovingAI test maps not found at {SHARED_MOVINGAI}"
)

# Warthog's JPS median time per query (us) on each map's .scen lines: the targets of issue 36.
WARTHOG_JPS_US = {
    "Berlin_1_256": 17.2,
    "den312d": 3.1,
    "empty-8-8": 0.2,
    "empty-16-16": 0.1,
    "maze-32-32-2": 5.0,
    "random-32-32-10": 1.9,
    "random-32-32-20": 3.6,
    "random-64-64-20": 15.6,
    "room-32-32-4": 4.0,
    "warehouse-10-20-10-2-1": 3.5,
}
MAPS = sorted(WARTHOG_JPS_US)
OCTILE_PLANNERS = ["astar", "jps-plus", "subgoal-graph", "pyastar2d"]
CELL_PLANNERS = ["astar", "pyastar2d"]
BUDGET = Budget(time_s=60.0)
ROUNDS = 7
TIMING_PASSES = 3
TOLERANCE = 1e-4


@functools.cache
def _grid(name: str) -> np.ndarray:
    return read_map(SHARED_MOVINGAI / f"{name}.map")


@functools.cache
def _problems(name: str, moves: str) -> tuple[Problem, ...]:
    grid = _grid(name)
    entries = read_scen(SHARED_MOVINGAI / f"{name}-even-10.scen")
    return tuple(Problem(grid, e.start, e.goal, moves) for e in entries)


@functools.cache
def _optima(name: str, moves: str) -> tuple[float, ...]:
    """Each query's optimal cost: the .scen line's under octile, the oracle's otherwise."""
    if moves == "octile":
        entries = read_scen(SHARED_MOVINGAI / f"{name}-even-10.scen")
        return tuple(e.optimal for e in entries)
    fields: dict[Cell, np.ndarray] = {}
    optima = []
    for problem in _problems(name, moves):
        if problem.goal not in fields:
            fields[problem.goal] = distances(problem.grid, problem.goal, moves)
        optima.append(float(fields[problem.goal][problem.start]))
    return tuple(optima)


@dataclass
class Subject:
    """A planner under test on one map: ``setup()`` (untimed: prepares the map where the
    planner can), ``plan(problem)`` (the path), its label, and what ``setup`` measured."""

    label: str
    plan: Callable[[Problem], Any]
    prepare: Callable[[], int | None] | None = None
    prepared: dict[str, Any] = field(default_factory=dict)

    def setup(self) -> None:
        if self.prepare is not None:
            start = time.perf_counter()
            self.prepared["index_bytes"] = self.prepare()
            self.prepared["prepare_s"] = time.perf_counter() - start


def _gridbench(name: str, grid: np.ndarray, moves: str) -> Subject:
    """A registered planner; skipped, saying why, if it is not there."""
    try:
        planner = registry.make(name)
    except Exception as exc:  # an unavailable plugin: say why, benchmark the others
        pytest.skip(f"{name} is not available: {type(exc).__name__}: {exc}")
    rng = np.random.default_rng(0)

    def plan(problem: Problem) -> Any:
        return planner.plan(problem, BUDGET, rng).path

    prepare = getattr(planner, "prepare", None)
    return Subject(
        f"gridbench {name}", plan, None if prepare is None else lambda: prepare(grid, moves)
    )


def _pyastar2d(grid: np.ndarray, moves: str) -> Subject:
    pyastar2d = pytest.importorskip("pyastar2d")
    # A float32 cost per cell entered (>= 1), inf = blocked; built once per map, as a user of
    # it would keep it.
    weights = np.where(grid, np.inf, 1.0).astype(np.float32)
    diagonal = moves != "4"

    def plan(problem: Problem) -> Any:
        return pyastar2d.astar_path(weights, problem.start, problem.goal, allow_diagonal=diagonal)

    return Subject(f"pyastar2d (allow_diagonal={diagonal})", plan)


def _per_query_us(plan: Callable, problems: tuple[Problem, ...]) -> list[float]:
    """Each query's time (us): the median of ``TIMING_PASSES`` timed calls, passes in turn."""
    times: list[list[int]] = [[] for _ in problems]
    clock = time.perf_counter_ns
    for _ in range(TIMING_PASSES):
        for i, problem in enumerate(problems):
            before = clock()
            plan(problem)
            times[i].append(clock() - before)
    return [statistics.median(t) / 1000 for t in times]


def _check(name: str, moves: str, solved: str, paths: list[Any]) -> None:
    """Every path is valid under ``solved`` and costs the optimum within TOLERANCE."""
    optima = _optima(name, solved)
    for problem, path, optimum in zip(_problems(name, moves), paths, optima, strict=True):
        cells, reason = validate_path(problem.grid, problem.start, problem.goal, path, moves=solved)
        assert cells is not None, (name, problem.start, problem.goal, reason)
        assert abs(path_cost(cells, solved) - optimum) <= TOLERANCE, (name, problem, optimum)


def _bench(benchmark: Any, planner: str, name: str, moves: str) -> None:
    grid = _grid(name)
    problems = _problems(name, moves)
    if planner == "pyastar2d":
        subject = _pyastar2d(grid, moves)
        # Its diagonal mode is moore: its octile answers are not checked (see the docstring).
        solved = {"4": "4", "moore": "moore"}.get(moves)
    else:
        subject = _gridbench(planner, grid, moves)
        solved = moves
    plan = subject.plan

    def plan_all() -> list[Any]:
        return [plan(problem) for problem in problems]

    benchmark.group = f"{moves}-{name}-all-{len(problems)}-queries"
    paths = benchmark.pedantic(
        plan_all, setup=subject.setup, rounds=ROUNDS, warmup_rounds=1, iterations=1
    )
    if solved is not None:
        _check(name, moves, solved, paths)
    subject.setup()  # prepared again, then the per-query pass (untimed by the benchmark)
    per_query = _per_query_us(plan, problems)
    median = statistics.median(per_query)
    benchmark.extra_info.update(
        planner=subject.label,
        map=name,
        moves=moves,
        solved_moves=solved or "moore",
        queries=len(problems),
        median_us_per_query=round(median, 3),
        total_us=round(sum(per_query), 1),
        **subject.prepared,
    )
    if moves == "octile":
        target = WARTHOG_JPS_US[name]
        benchmark.extra_info.update(warthog_jps_median_us=target, meets_target=median <= target)


#: Test ids of the planners: no "astar" in them (``-k astar`` means ``test_bench_astar.py``).
PLANNER_IDS = {"astar": "gridbench-a-star", "pyastar2d": "py-a-star-2d"}


def _planner_id(planner: str) -> str:
    return PLANNER_IDS.get(planner, planner)


@pytest.mark.parametrize("name", MAPS)
@pytest.mark.parametrize("planner", OCTILE_PLANNERS, ids=_planner_id)
def test_octile_maps(benchmark: Any, planner: str, name: str) -> None:
    _bench(benchmark, planner, name, "octile")


@pytest.mark.parametrize("name", MAPS)
@pytest.mark.parametrize("planner", CELL_PLANNERS, ids=_planner_id)
@pytest.mark.parametrize("moves", ["4", "moore"])
def test_cell_maps(benchmark: Any, planner: str, name: str, moves: str) -> None:
    _bench(benchmark, planner, name, moves)
