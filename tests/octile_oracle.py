"""What the octile-only planners' tests share (jps-plus, path-database): one query checked
against the oracle's optimum, and the sweep of generated scenarios that does it 10 000 times."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from gridbench.api import Budget, PlanResult, Problem
from gridbench.metrics import path_cost, validate_path
from gridbench.oracle import distances

UNREACHABLE = "the goal is unreachable from the start"
BUDGET = Budget(time_s=10.0)


def free_cells(grid: np.ndarray) -> np.ndarray:
    return np.argwhere(~grid)


def random_cell(cells: np.ndarray, rng: np.random.Generator) -> tuple[int, int]:
    r, c = cells[rng.integers(len(cells))]
    return int(r), int(c)


def check_against_oracle(
    planner: Any, grid: np.ndarray, start: tuple[int, int], goal: tuple[int, int], dist: float
) -> tuple[PlanResult, list | None]:
    """Plan one query and check it against the oracle's optimum ``dist`` (inf: no path): the
    result and its cells (None where there is no path)."""
    result = planner.plan(Problem(grid, start, goal, "octile"), BUDGET, np.random.default_rng(0))
    where = (grid.shape, start, goal)
    if np.isinf(dist):
        assert result.path is None, where
        assert result.failure == UNREACHABLE, where
        return result, None
    cells, why = validate_path(grid, start, goal, result.path, moves="octile")
    assert cells is not None, (where, why)
    assert abs(path_cost(cells, "octile") - dist) <= 1e-9, where
    return result, cells


def oracle_sweep(
    check: Callable[[Any, np.ndarray, tuple, tuple, float], bool],
    planner: Any,
    rng: np.random.Generator,
    sides: list[int],
    queries: int = 10_000,
) -> dict[str, int]:
    """``check`` on ``queries`` generated scenarios: random grids (sides up to each of
    ``sides``, density 0..0.45), each prepared once for 3 goals x 4 starts (start == goal now
    and then); ``check`` returns whether a path exists. Asserts enough of each kind."""
    counts = {"queries": 0, "found": 0, "unreachable": 0, "same": 0, "grids": 0}
    while counts["queries"] < queries:
        side = int(rng.choice(sides))
        height, width = (int(x) for x in rng.integers(1, side + 1, size=2))
        grid = rng.random((height, width)) < rng.uniform(0.0, 0.45)
        cells = free_cells(grid)
        if not len(cells):
            continue
        counts["grids"] += 1
        assert planner.prepare(grid, "octile") > 0
        for _ in range(3):
            goal = random_cell(cells, rng)
            dist = distances(grid, goal, "octile")
            for k in range(4):
                start = goal if k == 0 and rng.random() < 0.3 else random_cell(cells, rng)
                counts["same"] += start == goal
                found = check(planner, grid, start, goal, float(dist[start]))
                counts["found"] += found
                counts["unreachable"] += not found
                counts["queries"] += 1
    assert counts["found"] >= 7000, counts
    assert counts["unreachable"] >= 500, counts
    assert counts["same"] >= 500, counts
    return counts
