"""The compressed path database planner (planners/path_database.py): optimal, valid paths under
octile on the shared MovingAI maps and on generated grids (against the oracle), runs that are
the fewest the cell order allows given every optimal first move (the wildcard ties), an honest
database size, the max_cells refusal, and a clear refusal of other movement models."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from conftest import SHARED_MOVINGAI
from octile_oracle import check_against_oracle, free_cells, oracle_sweep, random_cell

from gridbench import registry
from gridbench.api import Budget, ConfigError, NotApplicable, Problem, SuiteInfo, prepare
from gridbench.maps.movingai import read_map, read_scen
from gridbench.metrics import path_cost, validate_path
from gridbench.moves import SQRT2, STEPS, illegal_step
from gridbench.oracle import distances
from planners.path_database import PathDatabase, make

BUDGET = Budget(time_s=10.0)
RNG = np.random.default_rng(0)
MAPS = sorted(SHARED_MOVINGAI.glob("*.map")) if SHARED_MOVINGAI.is_dir() else []
# Maps whose database takes about a minute to build (Berlin_1_256: 47 540 free cells) run only
# with GRIDBENCH_BIG_TESTS=1 (the test suite must stay under 10 minutes on 2 cores).
BIG = {"Berlin_1_256"}
BIG_MARKS = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not os.environ.get("GRIDBENCH_BIG_TESTS"),
        reason="a minute to build: set GRIDBENCH_BIG_TESTS=1 to run it",
    ),
]
UNREACHABLE = "the goal is unreachable from the start"


@pytest.fixture(scope="module")
def planner() -> PathDatabase:
    return make()


def _check_against_oracle(planner: PathDatabase, grid, start, goal, dist: float) -> bool:
    """The shared oracle check, and a table walk's expansions are its steps."""
    result, cells = check_against_oracle(planner, grid, start, goal, dist)
    if cells is not None:
        assert result.expansions == len(cells) - 1
    return cells is not None


@pytest.mark.skipif(not MAPS, reason=f"no MovingAI maps in {SHARED_MOVINGAI}")
@pytest.mark.parametrize(
    "map_path",
    [pytest.param(p, marks=BIG_MARKS) if p.stem in BIG else p for p in MAPS],
    ids=[p.stem for p in MAPS],
)
def test_every_scen_line_of_the_shared_maps_is_optimal(planner: PathDatabase, map_path) -> None:
    grid = read_map(map_path)
    entries = read_scen(map_path.with_name(f"{map_path.stem}-even-10.scen"))
    assert entries
    assert planner.prepare(grid, "octile") > 0
    assert planner.cells == int((~grid).sum()) <= 65536
    for entry in entries:
        result = planner.plan(Problem(grid, entry.start, entry.goal, "octile"), BUDGET, RNG)
        cells, why = validate_path(grid, entry.start, entry.goal, result.path, moves="octile")
        assert cells is not None, (entry.line, why)
        assert abs(path_cost(cells, "octile") - entry.optimal) <= 1e-4, entry.line


def test_matches_the_oracle_on_ten_thousand_generated_scenarios(planner: PathDatabase) -> None:
    # Grids of sides 1..32 and densities 0..0.45, each prepared once and then asked several
    # goals (one oracle table each) and several starts per goal, start == goal among them.
    rng = np.random.default_rng(2024)
    oracle_sweep(_check_against_oracle, planner, rng, [4, 8, 16, 32])


def _optimal_first_moves(grid: np.ndarray) -> dict[tuple[int, int], dict[tuple, int]]:
    """For every pair of free cells (s, t), t reachable from s and t != s, the set of optimal
    first moves from s towards t (bit k: STEPS["octile"] order), from the oracle's distances
    to t."""
    cells = [tuple(int(x) for x in cell) for cell in free_cells(grid)]
    out: dict[tuple[int, int], dict[tuple, int]] = {s: {} for s in cells}
    height, width = grid.shape
    for t in cells:
        dist = distances(grid, t, "octile")
        for s in cells:
            if s == t or np.isinf(dist[s]):
                continue
            bits = 0
            for k, (dr, dc) in enumerate(STEPS["octile"]):
                y = (s[0] + dr, s[1] + dc)
                if not (0 <= y[0] < height and 0 <= y[1] < width) or grid[y]:
                    continue
                if illegal_step(grid, s, y, "octile"):
                    continue
                step = SQRT2 if dr and dc else 1.0
                if abs(dist[y] + step - dist[s]) <= 1e-9:
                    bits |= 1 << k
            assert bits, (s, t)
            out[s][t] = bits
    return out


def test_runs_are_the_fewest_the_order_allows_and_every_move_is_optimal() -> None:
    # From the oracle: the set of optimal first moves of every (source, target) pair. Each run
    # the planner stored must hold a move optimal for all its reachable targets, and the number
    # of runs per source must be the greedy minimum over the planner's own cell order, where a
    # run lasts while some move is optimal for all its targets (the source and unreachable
    # cells fitting any move). Breaking ties (keeping one optimal first move per target instead
    # of all of them) makes runs shorter and fails here.
    rng = np.random.default_rng(5)
    planner = make()
    checked = 0
    for _ in range(40):
        height, width = (int(x) for x in rng.integers(1, 11, size=2))
        grid = rng.random((height, width)) < rng.uniform(0.0, 0.4)
        if grid.all():
            continue
        planner.prepare(grid, "octile")
        index, _comp, offsets, runs, _path = planner._arrays
        stride = width + 2
        cell_index = index.reshape(height + 2, stride)[1:-1, 1:-1]
        order = [None] * planner.cells
        for r, c in free_cells(grid):
            order[cell_index[r, c]] = (int(r), int(c))
        first = _optimal_first_moves(grid)
        for s, sets in first.items():
            i = int(cell_index[s])
            mine = runs[offsets[i] : offsets[i + 1]]
            starts = (mine >> 3).astype(np.int64)
            assert starts[0] == 0 and (np.diff(starts) > 0).all()
            fewest = 1
            current = 0xFF
            for j, t in enumerate(order):
                wanted = sets.get(t, 0xFF)
                run = int(np.searchsorted(starts, j, side="right")) - 1
                assert (wanted >> int(mine[run] & 7)) & 1, (grid.astype(int), s, t)
                if current & wanted:
                    current &= wanted
                else:
                    fewest += 1
                    current = wanted
            assert len(mine) == fewest, (grid.astype(int), s)
            checked += 1
    assert checked >= 1000


def test_an_open_room_compresses_to_few_runs(planner: PathDatabase) -> None:
    # In an empty 16x16 room every target has up to three optimal first moves; with them as
    # wildcards the DFS order leaves about 25 runs per cell (a first-move table would hold 256
    # entries per cell).
    grid = np.zeros((16, 16), dtype=bool)
    size = planner.prepare(grid, "octile")
    assert planner.cells == 256
    assert planner.runs / planner.cells < 30
    assert size < 256 * 256


def test_plan_without_prepare_alternating_between_grids() -> None:
    # plan() prepares lazily whenever it is handed another grid object: alternating between
    # grids (and an equal copy, a different object) must never use a stale database.
    rng = np.random.default_rng(7)
    planner = make()
    grids = [rng.random((h, w)) < 0.3 for h, w in ((20, 30), (30, 20), (32, 32), (5, 1))]
    grids.append(grids[2].copy())
    tables = []
    for grid in grids:
        cells = free_cells(grid)
        goals = [random_cell(cells, rng) for _ in range(4)]
        tables.append((cells, [(goal, distances(grid, goal, "octile")) for goal in goals]))
    found = 0
    for i in range(600):
        g = int(rng.integers(len(grids))) if i % 3 else i % len(grids)
        cells, goals = tables[g]
        goal, dist = goals[int(rng.integers(len(goals)))]
        start = random_cell(cells, rng)
        found += _check_against_oracle(planner, grids[g], start, goal, float(dist[start]))
    assert found >= 300


def test_prepare_then_plan_on_another_grid_prepares_it(planner: PathDatabase) -> None:
    a = np.zeros((10, 10), dtype=bool)
    b = np.zeros((10, 10), dtype=bool)
    b[:, 5] = True  # a wall: no path from the left half to the right
    planner.prepare(a, "octile")
    result = planner.plan(Problem(b, (0, 0), (9, 9), "octile"), BUDGET, RNG)
    assert result.path is None and result.failure == UNREACHABLE
    path = planner.plan(Problem(a, (0, 0), (9, 9), "octile"), BUDGET, RNG).path
    assert path is not None and path_cost(path, "octile") == pytest.approx(9 * SQRT2)


def test_prepare_returns_the_bytes_it_keeps() -> None:
    planner = make()
    grid = np.random.default_rng(5).random((40, 30)) < 0.2
    size = prepare(planner, grid, "octile")
    assert isinstance(size, int) and size > 0
    assert size == sum(a.nbytes for a in planner._arrays)
    assert size >= 4 * planner.runs  # at least the runs, one uint32 each
    assert planner.runs >= planner.cells
    assert planner.prepare(grid, "4") == 0  # nothing is built where it does not plan


def test_maps_over_max_cells_are_refused() -> None:
    grid = np.zeros((5, 5), dtype=bool)
    grid[0, :3] = True  # 22 free cells
    planner = make(max_cells=21)
    with pytest.raises(ValueError, match=r"^path-database: 22 free cells > max_cells=21"):
        planner.prepare(grid, "octile")
    with pytest.raises(ValueError, match=r"^path-database: 22 free cells > max_cells=21"):
        planner.plan(Problem(grid, (4, 4), (1, 0), "octile"), BUDGET, RNG)
    assert make(max_cells=22).prepare(grid, "octile") > 0
    for bad in (0, -5, 2**40):
        with pytest.raises(ConfigError, match="max_cells"):
            make(max_cells=bad)
    with pytest.raises(ConfigError, match="max_cell"):
        make(max_cell=3)


@pytest.mark.parametrize("moves", ["4", "moore"])
def test_not_applicable_off_octile(moves: str) -> None:
    suite = SuiteInfo(name="s", distribution={}, budget=Budget(), moves=moves)
    with pytest.raises(NotApplicable, match=rf"^path-database plans under octile only.*'{moves}'"):
        make(suite)
    octile = SuiteInfo(name="s", distribution={}, budget=Budget(), moves="octile")
    assert isinstance(make(octile), PathDatabase)


@pytest.mark.parametrize("moves", ["4", "moore"])
def test_other_movement_models_are_refused(planner: PathDatabase, moves: str) -> None:
    grid = np.zeros((4, 4), dtype=bool)
    problem = Problem(grid, (0, 0), (3, 3), moves)
    with pytest.raises(
        ValueError, match=rf"^path-database plans under octile only, not moves '{moves}'"
    ):
        planner.plan(problem, BUDGET, RNG)
    planner.prepare(grid, moves)
    with pytest.raises(ValueError, match="^path-database plans under octile only"):
        planner.plan(problem, BUDGET, RNG)
    # Still plans under octile afterwards.
    assert planner.plan(Problem(grid, (0, 0), (3, 3), "octile"), BUDGET, RNG).path is not None


def test_start_equal_goal_and_single_cell(planner: PathDatabase) -> None:
    grid = np.zeros((1, 1), dtype=bool)
    result = planner.plan(Problem(grid, (0, 0), (0, 0), "octile"), BUDGET, RNG)
    assert result.path == [(0, 0)] and result.expansions == 0
    grid = np.ones((3, 3), dtype=bool)
    grid[1, 1] = False  # one free cell among blocked ones
    assert planner.prepare(grid, "octile") > 0 and planner.runs == 1
    result = planner.plan(Problem(grid, (1, 1), (1, 1), "octile"), BUDGET, RNG)
    assert result.path == [(1, 1)]


def test_no_corner_cutting_and_isolated_corners(planner: PathDatabase) -> None:
    # Two free cells touching only at a corner are not connected under octile.
    grid = np.array([[0, 1], [1, 0]], dtype=bool)
    result = planner.plan(Problem(grid, (0, 0), (1, 1), "octile"), BUDGET, RNG)
    assert result.path is None and result.failure == UNREACHABLE
    grid = np.zeros((2, 5), dtype=bool)
    grid[0, 1] = True
    path = planner.plan(Problem(grid, (1, 0), (0, 4), "octile"), BUDGET, RNG).path
    assert path_cost(path, "octile") == pytest.approx(3 + SQRT2)


def test_concurrent_calls_share_the_database_safely(planner: PathDatabase) -> None:
    rng = np.random.default_rng(13)
    grid = rng.random((32, 32)) < 0.25
    cells = free_cells(grid)
    goal = random_cell(cells, rng)
    dist = distances(grid, goal, "octile")
    starts = [random_cell(cells, rng) for _ in range(200)]
    planner.prepare(grid, "octile")
    with ThreadPoolExecutor(4) as pool:
        found = list(
            pool.map(
                lambda s: _check_against_oracle(planner, grid, s, goal, float(dist[s])), starts
            )
        )
    assert len(found) == 200


def test_registered_with_a_one_line_docstring() -> None:
    assert isinstance(registry.make("path-database"), PathDatabase)
    assert make.__doc__ and "\n" not in make.__doc__.strip()
