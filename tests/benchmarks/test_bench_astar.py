"""Our compiled A* (and BFS) against python-pathfinding's A* on random maps, side by side.

One group per map size (``astar-32x32``, ``astar-128x128``); 20% random obstacles, start and
goal in one component at opposite corners. Every result is checked against the BFS optimum;
``extra_info`` carries expansions and expansions/s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from gridbench.api import Budget, Cell, PlanResult, Problem
from gridbench.oracle import bfs_distances
from planners.astar import make, make_bfs

DENSITY = 0.2
BUDGET = Budget(time_s=60.0)
ROUNDS = {32: (500, 50), 128: (200, 15)}  # size -> (rounds for ours, for pathfinding)


@dataclass(frozen=True)
class Query:
    """A benchmark query and its BFS optimum."""

    size: int
    problem: Problem
    optimum: int


def _far_query(size: int) -> Query:
    """A size x size map with 20% obstacles; start near (0, 0), goal the reachable free cell
    nearest the opposite corner. Seeds are tried in order until that goal is far away."""
    for seed in range(100):
        rng = np.random.default_rng(seed)
        grid = rng.random((size, size)) < DENSITY
        start = (0, 0)
        grid[start] = False
        dist = bfs_distances(grid, start)
        rows, cols = np.nonzero(dist >= 0)
        best = int(np.argmax(rows + cols))
        goal = (int(rows[best]), int(cols[best]))
        if goal[0] + goal[1] >= 2 * (size - 2):
            return Query(size, Problem(grid, start, goal), int(dist[goal]))
    raise AssertionError(f"no far-apart connected pair on {size}x{size} in 100 seeds")


@pytest.fixture(scope="module", params=sorted(ROUNDS), ids=lambda size: f"{size}x{size}")
def query(request: pytest.FixtureRequest) -> Query:
    return _far_query(request.param)


def _check_path(query: Query, path: list[Cell] | None) -> None:
    """``path`` is a valid 4-connected path from start to goal as long as the BFS optimum."""
    problem = query.problem
    assert path is not None
    assert path[0] == problem.start and path[-1] == problem.goal
    cells = np.array(path)
    assert not problem.grid[cells[:, 0], cells[:, 1]].any()
    assert (np.abs(np.diff(cells, axis=0)).sum(axis=1) == 1).all()
    assert len(path) - 1 == query.optimum


def _record(benchmark: Any, query: Query, planner: str, expansions: int) -> None:
    benchmark.extra_info.update(
        planner=planner, expansions=expansions, path_length=query.optimum, map_size=query.size
    )
    if benchmark.stats:
        benchmark.extra_info["expansions_per_s"] = expansions / benchmark.stats.stats.mean


def _bench_ours(benchmark: Any, query: Query, factory: Any, name: str) -> None:
    planner = factory()
    rng = np.random.default_rng(0)

    def setup() -> tuple[tuple[Problem], dict[str, Any]]:
        return (query.problem,), {}

    def plan(problem: Problem) -> PlanResult:
        return planner.plan(problem, BUDGET, rng)

    benchmark.group = f"astar-{query.size}x{query.size}"
    result = benchmark.pedantic(
        plan, setup=setup, rounds=ROUNDS[query.size][0], warmup_rounds=2, iterations=1
    )
    _check_path(query, result.path)
    _record(benchmark, query, name, result.expansions)


def test_gridbench_astar(benchmark: Any, query: Query) -> None:
    _bench_ours(benchmark, query, make, "gridbench astar (numba)")


def test_gridbench_bfs(benchmark: Any, query: Query) -> None:
    _bench_ours(benchmark, query, make_bfs, "gridbench bfs (numba)")


def test_pathfinding_astar(benchmark: Any, query: Query) -> None:
    grid_module = pytest.importorskip("pathfinding.core.grid")
    from pathfinding.core.diagonal_movement import DiagonalMovement
    from pathfinding.finder.a_star import AStarFinder

    problem = query.problem
    # pathfinding's matrix has 1 = walkable, and its nodes are addressed as (x=col, y=row).
    matrix = (~problem.grid).astype(int).tolist()
    finder = AStarFinder(diagonal_movement=DiagonalMovement.never)

    def setup() -> tuple[tuple[Any, Any, Any], dict[str, Any]]:
        # A fresh Grid is a clean one: find_path would otherwise clean a used grid inside the
        # timed call.
        grid = grid_module.Grid(matrix=matrix)
        start = grid.node(problem.start[1], problem.start[0])
        goal = grid.node(problem.goal[1], problem.goal[0])
        return (grid, start, goal), {}

    def plan(grid: Any, start: Any, goal: Any) -> tuple[list[Any], int]:
        return finder.find_path(start, goal, grid)

    benchmark.group = f"astar-{query.size}x{query.size}"
    path, runs = benchmark.pedantic(
        plan, setup=setup, rounds=ROUNDS[query.size][1], warmup_rounds=1, iterations=1
    )
    _check_path(query, [(node.y, node.x) for node in path])
    _record(benchmark, query, "python-pathfinding AStarFinder", runs)
