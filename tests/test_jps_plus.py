"""The JPS+ planner (planners/jps_plus.py): optimal, valid paths under octile on the shared
MovingAI maps and on generated grids (against the oracle), a jump table that follows the
no-corner-cutting rule, an honest index size, and a clear refusal of other movement models."""

from __future__ import annotations

import tracemalloc
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from conftest import SHARED_MOVINGAI
from octile_oracle import check_against_oracle, free_cells, oracle_sweep, random_cell

import planners.jps_plus as jps_plus
from gridbench import registry
from gridbench.api import Budget, ConfigError, Problem, prepare
from gridbench.maps.movingai import read_map, read_scen
from gridbench.metrics import path_cost, validate_path
from gridbench.moves import SQRT2
from gridbench.oracle import distances
from planners.jps_plus import JPSPlus, make

BUDGET = Budget(time_s=10.0)
RNG = np.random.default_rng(0)
MAPS = sorted(SHARED_MOVINGAI.glob("*.map")) if SHARED_MOVINGAI.is_dir() else []


@pytest.fixture(scope="module")
def planner() -> JPSPlus:
    return make()


def _check_against_oracle(planner: JPSPlus, grid, start, goal, dist: float) -> bool:
    return check_against_oracle(planner, grid, start, goal, dist)[1] is not None


@pytest.mark.skipif(not MAPS, reason=f"no MovingAI maps in {SHARED_MOVINGAI}")
@pytest.mark.parametrize("map_path", MAPS, ids=[p.stem for p in MAPS])
def test_every_scen_line_of_the_shared_maps_is_optimal(planner: JPSPlus, map_path) -> None:
    grid = read_map(map_path)
    entries = read_scen(map_path.with_name(f"{map_path.stem}-even-10.scen"))
    assert entries
    assert planner.prepare(grid, "octile") > 0
    for entry in entries:
        result = planner.plan(Problem(grid, entry.start, entry.goal, "octile"), BUDGET, RNG)
        cells, why = validate_path(grid, entry.start, entry.goal, result.path, moves="octile")
        assert cells is not None, (entry.line, why)
        assert abs(path_cost(cells, "octile") - entry.optimal) <= 1e-4, entry.line
        assert result.expansions >= (entry.start != entry.goal)


def test_matches_the_oracle_on_ten_thousand_generated_scenarios(planner: JPSPlus) -> None:
    # Grids of sides 1..64 and densities 0..0.45, each prepared once and then asked several
    # goals (one oracle table each) and several starts per goal, start == goal among them.
    rng = np.random.default_rng(2024)
    oracle_sweep(_check_against_oracle, planner, rng, [4, 8, 16, 32, 64])


def test_plan_without_prepare_alternating_between_grids() -> None:
    # plan() prepares lazily whenever it is handed another grid object: alternating between
    # grids (and an equal copy, a different object) must never use a stale index or stamp.
    rng = np.random.default_rng(7)
    planner = make()
    grids = [rng.random((h, w)) < 0.3 for h, w in ((20, 30), (30, 20), (64, 64), (5, 1))]
    grids.append(grids[2].copy())
    tables = []
    for grid in grids:
        cells = free_cells(grid)
        goals = [random_cell(cells, rng) for _ in range(4)]
        tables.append((cells, [(goal, distances(grid, goal, "octile")) for goal in goals]))
    queries = 0
    for i in range(600):
        g = int(rng.integers(len(grids))) if i % 3 else i % len(grids)
        cells, goals = tables[g]
        goal, dist = goals[int(rng.integers(len(goals)))]
        start = random_cell(cells, rng)
        _check_against_oracle(planner, grids[g], start, goal, float(dist[start]))
        queries += 1
    assert queries == 600


def test_prepare_then_plan_on_another_grid_prepares_it(planner: JPSPlus) -> None:
    a = np.zeros((10, 10), dtype=bool)
    b = np.zeros((10, 10), dtype=bool)
    b[:, 5] = True  # a wall: no path from the left half to the right
    planner.prepare(a, "octile")
    assert planner.plan(Problem(b, (0, 0), (9, 9), "octile"), BUDGET, RNG).path is None
    path = planner.plan(Problem(a, (0, 0), (9, 9), "octile"), BUDGET, RNG).path
    assert path is not None and path_cost(path, "octile") == pytest.approx(9 * SQRT2)


def test_search_ids_wrap_around() -> None:
    # Stamps are uint32 search ids: when the id would pass 2**32 - 1 the stamps are cleared and
    # counting starts again, so a cell stamped by an old search is never taken as current.
    rng = np.random.default_rng(11)
    planner = make()
    grid = rng.random((24, 24)) < 0.25
    cells = free_cells(grid)
    planner.prepare(grid, "octile")
    planner._sid = jps_plus._MAX_STAMP - 3
    for _ in range(8):
        goal = random_cell(cells, rng)
        start = random_cell(cells, rng)
        _check_against_oracle(
            planner, grid, start, goal, float(distances(grid, goal, "octile")[start])
        )
    assert 1 <= planner._sid <= 5


def test_concurrent_calls_share_the_scratch_safely(planner: JPSPlus) -> None:
    rng = np.random.default_rng(13)
    grid = rng.random((64, 64)) < 0.25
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


def _reference_jumps(grid: np.ndarray) -> np.ndarray:
    """Jump distances (H, W, 8) by walking each run cell by cell, from their definition."""
    height, width = grid.shape

    def free(r: int, c: int) -> bool:
        return 0 <= r < height and 0 <= c < width and not grid[r, c]

    def axis_jump(r: int, c: int, dr: int, dc: int) -> int:
        k = 0
        while free(r + (k + 1) * dr, c + (k + 1) * dc):
            k += 1
            yr, yc = r + k * dr, c + k * dc  # entered from (yr - dr, yc - dc)
            for sr, sc in ((dc, dr), (-dc, -dr)):  # the two sides
                if free(yr + sr, yc + sc) and not free(yr - dr + sr, yc - dc + sc):
                    return k
        return -k

    def diagonal_jump(r: int, c: int, dr: int, dc: int) -> int:
        k = 0
        while True:
            xr, xc = r + k * dr, c + k * dc
            if not (free(xr + dr, xc + dc) and free(xr + dr, xc) and free(xr, xc + dc)):
                return -k
            k += 1
            if axis_jump(xr + dr, xc + dc, dr, 0) > 0 or axis_jump(xr + dr, xc + dc, 0, dc) > 0:
                return k

    out = np.zeros((height, width, 8), dtype=np.int64)
    steps = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))
    for r in range(height):
        for c in range(width):
            if grid[r, c]:
                continue
            for d, (dr, dc) in enumerate(steps):
                jump = axis_jump if d < 4 else diagonal_jump
                out[r, c, d] = jump(r, c, dr, dc)
    return out


def _jump_table(grid: np.ndarray) -> np.ndarray:
    """The planner's jump table for ``grid``, as (H, W, 8)."""
    height, width = grid.shape
    free = np.zeros((height + 2, width + 2), dtype=np.uint8)
    free[1:-1, 1:-1] = ~grid
    jumps = np.empty((height + 2) * (width + 2) * 8, dtype=np.int16)
    jps_plus._fill_jumps(free.ravel(), width + 2, jumps)
    return jumps.reshape(height + 2, width + 2, 8)[1:-1, 1:-1].astype(np.int64)


def test_jump_table_follows_the_no_corner_cutting_rule() -> None:
    # Row 1, moving east from (1, 0): (0, 1) is blocked and (0, 2) free. Without corner cutting
    # the jump point is (1, 2), the first cell whose upper neighbour is free while its
    # predecessor's is blocked: (0, 2) is reached optimally only through it. The corner-cutting
    # rule would stop at (1, 1) instead, where the diagonal to (0, 2) is illegal.
    grid = np.zeros((2, 5), dtype=bool)
    grid[0, 1] = True
    table = _jump_table(grid)
    assert table[1, 0, 3] == 2  # east
    assert table[1, 4, 2] == 4  # west: (1, 0), its upper cell free, its predecessor's blocked
    assert table[0, 2, 3] == -2  # east along row 0, into the border
    assert table[0, 0, 3] == 0  # east into a blocked cell
    assert table[1, 0, 5] == 0  # north-east past the blocked (0, 1): illegal
    assert (table == _reference_jumps(grid)).all()
    path = make().plan(Problem(grid, (1, 0), (0, 4), "octile"), BUDGET, RNG).path
    assert path_cost(path, "octile") == pytest.approx(3 + SQRT2)


def test_jump_table_matches_its_definition_on_random_grids() -> None:
    rng = np.random.default_rng(3)
    for _ in range(60):
        height, width = (int(x) for x in rng.integers(1, 13, size=2))
        grid = rng.random((height, width)) < rng.uniform(0.0, 0.5)
        assert (_jump_table(grid) == _reference_jumps(grid)).all(), grid.astype(int)


def test_prepare_returns_the_bytes_it_keeps() -> None:
    # The size returned is what the planner's arrays hold, and it is what preparing adds to the
    # traced memory (numpy reports its buffers to tracemalloc); preparing another map releases
    # the first map's arrays. The grids belong to the caller (the planner only refers to the
    # last one), so they are made before measuring.
    planner = make()
    grid = np.random.default_rng(5).random((300, 200)) < 0.2
    other = np.zeros((300, 200), dtype=bool)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        size = prepare(planner, grid, "octile")
        kept = tracemalloc.get_traced_memory()[0] - before
        again = planner.prepare(other, "octile")
        kept_again = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert isinstance(size, int) and size > 0
    assert size == again == sum(a.nbytes for a in planner._arrays)
    assert size >= 302 * 202 * 8 * 2  # at least the jump table, 8 int16 per padded cell
    assert abs(kept - size) <= 0.01 * size, (kept, size)
    assert abs(kept_again - size) <= 0.01 * size, (kept_again, size)
    assert planner.prepare(grid, "4") == 0  # nothing is built where it does not plan


@pytest.mark.parametrize("moves", ["4", "moore"])
def test_other_movement_models_are_refused(planner: JPSPlus, moves: str) -> None:
    grid = np.zeros((4, 4), dtype=bool)
    problem = Problem(grid, (0, 0), (3, 3), moves)
    with pytest.raises(
        ValueError, match=rf"^jps-plus plans under octile only, not moves '{moves}'"
    ):
        planner.plan(problem, BUDGET, RNG)
    planner.prepare(grid, moves)
    with pytest.raises(ValueError, match="^jps-plus plans under octile only"):
        planner.plan(problem, BUDGET, RNG)
    # Still plans under octile afterwards.
    assert planner.plan(Problem(grid, (0, 0), (3, 3), "octile"), BUDGET, RNG).path is not None


def test_start_equal_goal_and_single_cell(planner: JPSPlus) -> None:
    grid = np.zeros((1, 1), dtype=bool)
    result = planner.plan(Problem(grid, (0, 0), (0, 0), "octile"), BUDGET, RNG)
    assert result.path == [(0, 0)] and result.expansions == 0


def test_max_expansions_gives_up() -> None:
    grid = np.zeros((40, 40), dtype=bool)
    grid[5:35, 20] = True
    problem = Problem(grid, (20, 0), (20, 39), "octile")
    assert make().plan(problem, BUDGET, RNG).expansions > 1
    result = make(max_expansions=1).plan(problem, BUDGET, RNG)
    assert result.path is None and result.expansions == 1
    assert result.failure == "gave up after max_expansions=1"
    with pytest.raises(ConfigError, match="max_expansion"):
        make(max_expansion=3)


def test_registered_with_a_one_line_docstring() -> None:
    assert isinstance(registry.make("jps-plus"), JPSPlus)
    assert make.__doc__ and "\n" not in make.__doc__.strip()
