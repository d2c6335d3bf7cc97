"""Our compiled A* (and BFS) against python-pathfinding's A* and pyastar2d's C++ A* on random
maps, side by side.

Times are per query. 4-connected: one group per map size (``astar-32x32-corner-query``,
``astar-128x128-corner-query``) with gridbench's A* and BFS, python-pathfinding and pyastar2d
(``allow_diagonal=False``). 8-connected: one group per model on 128x128
(``astar-moore-128x128-corner-query``, ``astar-octile-128x128-corner-query``) with gridbench's
A* and BFS (Dijkstra under octile) and pyastar2d with ``allow_diagonal=True``. pyastar2d's diagonal
mode is ``moore`` (unit costs, corners cut): in the octile group it answers the same queries
under the easier model, so compare time per query there, not paths.

All maps have 20% random obstacles; start and goal lie in one component (under the group's
model) at opposite corners. Every path is checked: gridbench's against the optimum under the
group's model, pyastar2d's against the ``moore`` optimum in the 8-connected groups.
``extra_info`` carries expansions and expansions/s where a planner reports them, and
``cells_below_optimum``: the free cells whose f = g + h (the heuristic of the model the planner
solved, ``solved_moves``) lies below that model's optimum. Every A* with a consistent heuristic
expands all of them, whatever its tie-breaking, so it is the least work the query asks of an
A* under that model. In the octile groups pyastar2d solves ``moore``, a far smaller count: 909
cells on the corner query against 4477 under ``octile``, and 1495 against 29657 over the
twenty-query set.

The corner-to-corner query is one query, and the hardest kind for jump point search (the
longest path, the widest band of nodes with f below the optimum). The groups
``astar-moore-128x128-one-of-20-queries`` and ``astar-octile-128x128-one-of-20-queries`` time
gridbench's A* and pyastar2d on the same twenty queries instead: twenty maps, each with a start
and goal drawn at random, at least 100 apart (Manhattan) and connected under the model; round i
plans query i mod 20, so each round times one query and the mean is the mean time per query over
the set.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from gridbench.api import Budget, Cell, PlanResult, Problem
from gridbench.moves import heuristic, illegal_step, path_cost, reference_distances
from gridbench.oracle import bfs_distances, distances
from planners.astar import make, make_bfs

DENSITY = 0.2
BUDGET = Budget(time_s=60.0)
# size -> (rounds for ours and pyastar2d, for python-pathfinding)
ROUNDS = {32: (500, 50), 128: (200, 15)}
DIAGONAL_SIZE = 128
DIAGONAL_ROUNDS = 200
# The query sets: how many queries, how far apart their ends at least, rounds over the set.
QUERY_SET_SIZE = 20
QUERY_SET_APART = 100
QUERY_SET_ROUNDS = 10 * QUERY_SET_SIZE


@dataclass(frozen=True)
class Query:
    """A benchmark query and its optimal cost under its model."""

    size: int
    problem: Problem
    optimum: float

    @property
    def group(self) -> str:
        model = "" if self.problem.moves == "4" else f"{self.problem.moves}-"
        return f"astar-{model}{self.size}x{self.size}-corner-query"


def _distances(grid: np.ndarray, start: Cell, moves: str) -> np.ndarray:
    """Optimal costs from ``start`` (inf where unreachable)."""
    if moves == "4":
        dist = bfs_distances(grid, start).astype(float)
        dist[dist < 0] = np.inf
        return dist
    return reference_distances(grid, start, moves)


def _far_query(size: int, moves: str = "4") -> Query:
    """A size x size map with 20% obstacles; start near (0, 0), goal the cell reachable under
    ``moves`` nearest the opposite corner. Seeds are tried in order until that goal is far."""
    for seed in range(100):
        rng = np.random.default_rng(seed)
        grid = rng.random((size, size)) < DENSITY
        start = (0, 0)
        grid[start] = False
        dist = _distances(grid, start, moves)
        rows, cols = np.nonzero(np.isfinite(dist))
        best = int(np.argmax(rows + cols))
        goal = (int(rows[best]), int(cols[best]))
        if goal[0] + goal[1] >= 2 * (size - 2):
            return Query(size, Problem(grid, start, goal, moves), float(dist[goal]))
    raise AssertionError(f"no far-apart connected pair on {size}x{size} in 100 seeds")


@pytest.fixture(scope="module", params=sorted(ROUNDS), ids=lambda size: f"{size}x{size}")
def query(request: pytest.FixtureRequest) -> Query:
    return _far_query(request.param)


@pytest.fixture(scope="module", params=["moore", "octile"])
def diagonal_query(request: pytest.FixtureRequest) -> Query:
    return _far_query(DIAGONAL_SIZE, request.param)


def _check_path(query: Query, path: Any, moves: str | None = None) -> None:
    """``path`` is a valid path from start to goal under ``moves`` (the query's by default) and
    costs the optimum under it."""
    problem = query.problem
    moves = moves or problem.moves
    cells = [(int(r), int(c)) for r, c in path]
    assert cells[0] == problem.start and cells[-1] == problem.goal
    array = np.array(cells)
    assert not problem.grid[array[:, 0], array[:, 1]].any()
    for a, b in zip(cells, cells[1:], strict=False):
        assert illegal_step(problem.grid, a, b, moves) == ""
    optimum = (
        query.optimum
        if moves == problem.moves
        else _distances(problem.grid, problem.start, moves)[problem.goal]
    )
    assert abs(path_cost(cells, moves) - optimum) <= 1e-9


def _below_optimum(problem: Problem, moves: str) -> int:
    """The free cells whose g + h under ``moves`` (h: ``gridbench.moves.heuristic`` to the
    goal) is below the optimal cost under ``moves``."""
    g = distances(problem.grid, problem.start, moves)
    rows, cols = np.indices(problem.grid.shape)
    to_goal = np.frompyfunc(lambda r, c: heuristic((r, c), problem.goal, moves), 2, 1)
    f = g + to_goal(rows, cols).astype(float)
    return int(np.count_nonzero(f < g[problem.goal] - 1e-9))


def _record(
    benchmark: Any, query: Query, planner: str, expansions: int | None, solved: str | None = None
) -> None:
    """Record the query and what the planner did; ``solved``: the model it solved, if not the
    query's."""
    solved = solved or query.problem.moves
    benchmark.extra_info.update(
        planner=planner,
        moves=query.problem.moves,
        solved_moves=solved,
        optimum=query.optimum,
        map_size=query.size,
        cells_below_optimum=_below_optimum(query.problem, solved),
    )
    if expansions is not None:
        benchmark.extra_info["expansions"] = expansions
        if benchmark.stats:
            benchmark.extra_info["expansions_per_s"] = expansions / benchmark.stats.stats.mean


def _bench_ours(benchmark: Any, query: Query, factory: Any, name: str, rounds: int) -> None:
    planner = factory()
    rng = np.random.default_rng(0)

    def setup() -> tuple[tuple[Problem], dict[str, Any]]:
        return (query.problem,), {}

    def plan(problem: Problem) -> PlanResult:
        return planner.plan(problem, BUDGET, rng)

    benchmark.group = query.group
    result = benchmark.pedantic(plan, setup=setup, rounds=rounds, warmup_rounds=2, iterations=1)
    assert result.path is not None
    _check_path(query, result.path)
    _record(benchmark, query, name, result.expansions)
    if factory is make_bfs or query.problem.moves != "octile":
        # A search cell by cell (A* under octile counts jump points) expands at least those.
        assert result.expansions >= benchmark.extra_info["cells_below_optimum"]


def _bench_pyastar2d(benchmark: Any, query: Query, rounds: int) -> None:
    pyastar2d = pytest.importorskip("pyastar2d")
    problem = query.problem
    diagonal = problem.moves != "4"
    # pyastar2d's grid is a float32 cost per cell entered (>= 1), inf = blocked; built once,
    # as a user of it would keep it.
    weights = np.where(problem.grid, np.inf, 1.0).astype(np.float32)

    def setup() -> tuple[tuple[np.ndarray, Cell, Cell], dict[str, Any]]:
        return (weights, problem.start, problem.goal), {}

    def plan(weights: np.ndarray, start: Cell, goal: Cell) -> Any:
        return pyastar2d.astar_path(weights, start, goal, allow_diagonal=diagonal)

    benchmark.group = query.group
    path = benchmark.pedantic(plan, setup=setup, rounds=rounds, warmup_rounds=2, iterations=1)
    assert path is not None
    # Its diagonal mode is moore, whatever the group's model.
    solved = "moore" if diagonal else "4"
    _check_path(query, path, solved)
    _record(benchmark, query, f"pyastar2d (allow_diagonal={diagonal})", None, solved)


def test_gridbench_astar(benchmark: Any, query: Query) -> None:
    _bench_ours(benchmark, query, make, "gridbench astar (numba)", ROUNDS[query.size][0])


def test_gridbench_bfs(benchmark: Any, query: Query) -> None:
    _bench_ours(benchmark, query, make_bfs, "gridbench bfs (numba)", ROUNDS[query.size][0])


def test_pyastar2d_astar(benchmark: Any, query: Query) -> None:
    _bench_pyastar2d(benchmark, query, ROUNDS[query.size][0])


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

    benchmark.group = query.group
    path, runs = benchmark.pedantic(
        plan, setup=setup, rounds=ROUNDS[query.size][1], warmup_rounds=1, iterations=1
    )
    _check_path(query, [(node.y, node.x) for node in path])
    _record(benchmark, query, "python-pathfinding AStarFinder", runs)


def test_gridbench_astar_diagonal(benchmark: Any, diagonal_query: Query) -> None:
    _bench_ours(benchmark, diagonal_query, make, "gridbench astar (numba)", DIAGONAL_ROUNDS)


def test_gridbench_bfs_diagonal(benchmark: Any, diagonal_query: Query) -> None:
    _bench_ours(benchmark, diagonal_query, make_bfs, "gridbench bfs (numba)", DIAGONAL_ROUNDS)


def test_pyastar2d_diagonal(benchmark: Any, diagonal_query: Query) -> None:
    _bench_pyastar2d(benchmark, diagonal_query, DIAGONAL_ROUNDS)


@dataclass(frozen=True)
class QuerySet:
    """Benchmark queries under one model and their optimal costs (by ``gridbench.oracle``)."""

    moves: str
    problems: tuple[Problem, ...]
    optima: tuple[float, ...]

    @property
    def group(self) -> str:
        size = f"{DIAGONAL_SIZE}x{DIAGONAL_SIZE}"
        return f"astar-{self.moves}-{size}-one-of-{len(self.problems)}-queries"


def _query_set(moves: str) -> QuerySet:
    """``QUERY_SET_SIZE`` maps with 20% obstacles (seeds 1000, 1001, ...), each with a start and
    goal drawn at random among the free cells until they are ``QUERY_SET_APART`` apart and
    connected under ``moves``."""
    problems, optima = [], []
    size = DIAGONAL_SIZE
    for seed in range(1000, 1000 + QUERY_SET_SIZE):
        rng = np.random.default_rng(seed)
        grid = rng.random((size, size)) < DENSITY
        rows, cols = np.nonzero(~grid)
        while True:
            i, j = (int(x) for x in rng.integers(len(rows), size=2))
            start, goal = (int(rows[i]), int(cols[i])), (int(rows[j]), int(cols[j]))
            if abs(start[0] - goal[0]) + abs(start[1] - goal[1]) < QUERY_SET_APART:
                continue
            optimum = float(distances(grid, goal, moves)[start])
            if np.isfinite(optimum):
                break
        problems.append(Problem(grid, start, goal, moves))
        optima.append(optimum)
    return QuerySet(moves, tuple(problems), tuple(optima))


@pytest.fixture(scope="module", params=["moore", "octile"])
def query_set(request: pytest.FixtureRequest) -> QuerySet:
    return _query_set(request.param)


def _bench_query_set(
    benchmark: Any, queries: QuerySet, plan: Any, arguments: list[tuple[Any, ...]], name: str
) -> list[Any]:
    """Time ``plan(*arguments[i])``, query i in round i (mod the set's size); the answers, one
    per query (untimed)."""
    turn = iter(range(QUERY_SET_ROUNDS + 2))

    def setup() -> tuple[tuple[Any, ...], dict[str, Any]]:
        return arguments[next(turn) % len(arguments)], {}

    benchmark.group = queries.group
    benchmark.pedantic(plan, setup=setup, rounds=QUERY_SET_ROUNDS, warmup_rounds=2, iterations=1)
    benchmark.extra_info.update(
        planner=name, moves=queries.moves, map_size=DIAGONAL_SIZE, queries=len(arguments)
    )
    return [plan(*args) for args in arguments]


def _set_below_optimum(benchmark: Any, queries: QuerySet, solved: str) -> None:
    """``cells_below_optimum`` summed over the set, under the model the planner solved."""
    benchmark.extra_info["solved_moves"] = solved
    benchmark.extra_info["cells_below_optimum"] = sum(
        _below_optimum(problem, solved) for problem in queries.problems
    )


def test_gridbench_astar_query_set(benchmark: Any, query_set: QuerySet) -> None:
    planner = make()
    rng = np.random.default_rng(0)

    def plan(problem: Problem) -> PlanResult:
        return planner.plan(problem, BUDGET, rng)

    arguments = [(problem,) for problem in query_set.problems]
    results = _bench_query_set(benchmark, query_set, plan, arguments, "gridbench astar (numba)")
    for problem, optimum, result in zip(query_set.problems, query_set.optima, results, strict=True):
        _check_path(Query(DIAGONAL_SIZE, problem, optimum), result.path)
    benchmark.extra_info["expansions"] = sum(result.expansions for result in results)
    _set_below_optimum(benchmark, query_set, query_set.moves)


def test_pyastar2d_query_set(benchmark: Any, query_set: QuerySet) -> None:
    pyastar2d = pytest.importorskip("pyastar2d")

    def plan(weights: np.ndarray, start: Cell, goal: Cell) -> Any:
        return pyastar2d.astar_path(weights, start, goal, allow_diagonal=True)

    # Weights built once per map, as in _bench_pyastar2d.
    arguments = [
        (np.where(problem.grid, np.inf, 1.0).astype(np.float32), problem.start, problem.goal)
        for problem in query_set.problems
    ]
    name = "pyastar2d (allow_diagonal=True)"
    results = _bench_query_set(benchmark, query_set, plan, arguments, name)
    for problem, optimum, path in zip(query_set.problems, query_set.optima, results, strict=True):
        assert path is not None
        # Its diagonal mode is moore, whatever the set's model.
        _check_path(Query(DIAGONAL_SIZE, problem, optimum), path, "moore")
    _set_below_optimum(benchmark, query_set, "moore")
