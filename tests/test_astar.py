"""The A* and BFS planners return valid, optimal paths and keep no state between calls."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import planners.astar as astar_module
from gridbench.api import Budget, Cell, Planner, PlanResult, Problem
from gridbench.errors import GridbenchError
from gridbench.oracle import shortest_path_length
from gridbench.scenarios import generate_scenarios
from planners.astar import BFS, AStar, SearchConfig, make, make_bfs

BUDGET = Budget(time_s=10.0)
FACTORIES = {"astar": make, "bfs": make_bfs}


def assert_valid_path(problem: Problem, path: list[Cell] | None) -> None:
    """``path`` runs from start to goal over free in-bounds cells in 4-connected unit steps."""
    assert path is not None
    assert all(isinstance(cell, tuple) and len(cell) == 2 for cell in path)
    assert all(isinstance(v, int) for cell in path for v in cell)
    assert path[0] == problem.start
    assert path[-1] == problem.goal
    cells = np.array(path, dtype=np.int64)
    height, width = problem.grid.shape
    assert (cells[:, 0] >= 0).all() and (cells[:, 0] < height).all()
    assert (cells[:, 1] >= 0).all() and (cells[:, 1] < width).all()
    assert not problem.grid[cells[:, 0], cells[:, 1]].any()
    assert (np.abs(np.diff(cells, axis=0)).sum(axis=1) == 1).all()


def assert_optimal(problem: Problem, result: PlanResult) -> None:
    """The result is a valid path as long as the BFS optimum, or None when there is no path."""
    optimum = shortest_path_length(problem.grid, problem.start, problem.goal)
    if optimum is None:
        assert result.path is None
    else:
        assert_valid_path(problem, result.path)
        assert len(result.path) - 1 == optimum


def _random_problem(rng: np.random.Generator, max_side: int = 40) -> Problem:
    height, width = (int(x) for x in rng.integers(1, max_side + 1, size=2))
    grid = rng.random((height, width)) < rng.uniform(0.0, 0.45)
    start = (int(rng.integers(height)), int(rng.integers(width)))
    goal = (int(rng.integers(height)), int(rng.integers(width)))
    grid[start] = grid[goal] = False  # a Problem's start and goal are free cells
    return Problem(grid, start, goal)


@pytest.fixture(params=sorted(FACTORIES))
def planner(request: pytest.FixtureRequest) -> Planner:
    return FACTORIES[request.param]()


def test_planners_satisfy_the_protocol() -> None:
    assert isinstance(make(), AStar) and isinstance(make(), Planner)
    assert isinstance(make_bfs(), BFS) and isinstance(make_bfs(), Planner)


def test_descriptions_are_one_line() -> None:
    for documented in (astar_module, make, make_bfs):
        assert documented.__doc__ and documented.__doc__.strip().splitlines()[0]


def test_known_small_map(planner: Planner) -> None:
    grid = np.array(
        [
            [0, 0, 0, 0, 0],
            [1, 1, 1, 1, 0],
            [0, 0, 0, 1, 0],
            [0, 1, 0, 0, 0],
        ],
        dtype=bool,
    )
    problem = Problem(grid, (0, 0), (2, 0))
    result = planner.plan(problem, BUDGET, np.random.default_rng(0))
    assert result.path == [
        (0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (1, 4), (2, 4),
        (3, 4), (3, 3), (3, 2), (2, 2), (2, 1), (2, 0),
    ]  # fmt: skip
    assert result.expansions > 0


def test_random_grids_are_optimal(planner: Planner) -> None:
    rng = np.random.default_rng(7)
    for _ in range(400):
        problem = _random_problem(rng)
        assert_optimal(problem, planner.plan(problem, BUDGET, rng))


def test_unreachable_goal_gives_none(planner: Planner) -> None:
    grid = np.zeros((6, 9), dtype=bool)
    grid[:, 4] = True
    result = planner.plan(Problem(grid, (0, 0), (5, 8)), BUDGET, np.random.default_rng(0))
    assert result.path is None
    # Everything on the start's side of the wall is expanded before giving up.
    assert result.expansions == 6 * 4


@pytest.mark.parametrize("blocked", ["start", "goal"])
def test_blocked_endpoint_gives_none(planner: Planner, blocked: str) -> None:
    grid = np.zeros((5, 5), dtype=bool)
    problem = Problem(grid, (0, 0), (4, 4))
    grid[getattr(problem, blocked)] = True
    assert planner.plan(problem, BUDGET, np.random.default_rng(0)).path is None


def test_start_equals_goal(planner: Planner) -> None:
    grid = np.zeros((3, 4), dtype=bool)
    for cell in [(0, 0), (1, 2), (2, 3)]:
        result = planner.plan(Problem(grid, cell, cell), BUDGET, np.random.default_rng(0))
        assert result.path == [cell]
        assert result.expansions == 0
    one = Problem(np.zeros((1, 1), dtype=bool), (0, 0), (0, 0))
    assert planner.plan(one, BUDGET, np.random.default_rng(0)).path == [(0, 0)]


def test_out_of_bounds_endpoint_raises(planner: Planner) -> None:
    grid = np.zeros((3, 4), dtype=bool)
    for start, goal in [((0, 0), (3, 0)), ((-1, 0), (0, 0)), ((0, 0), (0, 4))]:
        with pytest.raises(ValueError, match="outside"):
            planner.plan(Problem(grid, start, goal), BUDGET, np.random.default_rng(0))


def test_grid_views_and_grid_left_unchanged(planner: Planner) -> None:
    rng = np.random.default_rng(3)
    base = rng.random((60, 50)) < 0.2
    view = base[::2, ::-1]
    before = view.copy()
    problem = Problem(view, (0, 0), (29, 24))
    assert_optimal(problem, planner.plan(problem, BUDGET, rng))
    np.testing.assert_array_equal(view, before)


def test_astar_tie_break_walks_straight_on_open_maps() -> None:
    # Preferring larger g on equal f expands only the cells of one shortest path.
    grid = np.zeros((50, 70), dtype=bool)
    problem = Problem(grid, (3, 5), (47, 60))
    result = make().plan(problem, BUDGET, np.random.default_rng(0))
    assert_optimal(problem, result)
    assert result.expansions == 44 + 55
    assert make_bfs().plan(problem, BUDGET, np.random.default_rng(0)).expansions > 1000


def test_interleaved_problems_are_independent(planner: Planner) -> None:
    rng = np.random.default_rng(11)
    problems = [_random_problem(rng, max_side=64) for _ in range(20)]
    fresh = type(planner)()
    alone = [fresh.plan(p, BUDGET, rng) for p in problems]
    for _ in range(3):
        for problem, expected in zip(problems, alone, strict=True):
            got = planner.plan(problem, BUDGET, rng)
            assert got.path == expected.path
            assert got.expansions == expected.expansions


def test_concurrent_threads_agree(planner: Planner) -> None:
    rng = np.random.default_rng(12)
    problems = [_random_problem(rng, max_side=64) for _ in range(40)]
    expected = [planner.plan(p, BUDGET, rng) for p in problems]
    with ThreadPoolExecutor(max_workers=2) as pool:
        got = list(pool.map(lambda p: planner.plan(p, BUDGET, np.random.default_rng(0)), problems))
    assert [r.path for r in got] == [r.path for r in expected]
    assert [r.expansions for r in got] == [r.expansions for r in expected]


@pytest.mark.parametrize("name", sorted(FACTORIES))
def test_unknown_config_key_is_named(name: str) -> None:
    with pytest.raises(GridbenchError, match="'max_expansion'.*did you mean 'max_expansions'"):
        FACTORIES[name](max_expansion=3)
    with pytest.raises(GridbenchError, match="'colour'"):
        FACTORIES[name](colour="red")


@pytest.mark.parametrize("name", sorted(FACTORIES))
@pytest.mark.parametrize("value", [-1, 2.5, "10", True])
def test_bad_max_expansions_is_rejected(name: str, value: object) -> None:
    with pytest.raises(GridbenchError, match="max_expansions"):
        FACTORIES[name](max_expansions=value)


@pytest.mark.parametrize("name", sorted(FACTORIES))
def test_max_expansions_limits_the_search(name: str) -> None:
    grid = np.zeros((20, 20), dtype=bool)
    problem = Problem(grid, (0, 0), (19, 19))
    rng = np.random.default_rng(0)
    full = FACTORIES[name]().plan(problem, BUDGET, rng)
    assert full.path is not None
    enough = FACTORIES[name](max_expansions=full.expansions).plan(problem, BUDGET, rng)
    assert enough.path == full.path
    short = FACTORIES[name](max_expansions=full.expansions - 1).plan(problem, BUDGET, rng)
    assert short.path is None
    assert short.expansions == full.expansions - 1
    assert FACTORIES[name](max_expansions=None).config == SearchConfig()


# (generator, params, height, width, count): four generators, sides 5..128, square and not.
SLOW_CASES = [
    *(("random", {"density": [0.0, 0.4]}, h, w, n) for h, w, n in [
        (5, 5, 900), (8, 8, 800), (10, 10, 1000), (5, 17, 400), (12, 20, 400), (16, 16, 500),
        (32, 32, 300), (24, 64, 150), (64, 64, 400), (128, 128, 300), (128, 40, 200),
        (100, 128, 200),
    ]),
    *(("empty", {}, h, w, n) for h, w, n in [
        (5, 5, 300), (9, 31, 300), (32, 32, 200), (64, 64, 100), (128, 128, 100), (128, 7, 60),
    ]),
    *(("maze", {"loops": loops}, h, w, n) for loops in (0.0, 0.2) for h, w, n in [
        (5, 5, 300), (9, 9, 300), (15, 31, 250), (32, 32, 200), (64, 64, 250), (128, 128, 120),
    ]),
    *(("rooms", {"room_size": size}, h, w, n) for size in (3, 8) for h, w, n in [
        (5, 5, 250), (12, 12, 300), (20, 40, 250), (32, 32, 200), (64, 64, 250), (128, 128, 120),
    ]),
]  # fmt: skip


@pytest.mark.slow
def test_astar_matches_bfs_optimum_on_ten_thousand_scenarios() -> None:
    assert sum(case[-1] for case in SLOW_CASES) >= 10_000
    assert {case[0] for case in SLOW_CASES} == {"random", "empty", "maze", "rooms"}
    astar, bfs = make(), make_bfs()
    rng = np.random.default_rng(0)
    checked = 0
    for seed, (generator, params, height, width, count) in enumerate(SLOW_CASES):
        for scenario in generate_scenarios(generator, params, height, width, count, seed=seed):
            problem = scenario.problem()
            result = astar.plan(problem, BUDGET, rng)
            assert_valid_path(problem, result.path)
            assert len(result.path) - 1 == scenario.optimal, scenario.origin
            assert len(bfs.plan(problem, BUDGET, rng).path) - 1 == scenario.optimal
            checked += 1
    assert checked >= 10_000
