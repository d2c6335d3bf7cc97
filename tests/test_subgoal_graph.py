"""The subgoal-graph planner (planners/subgoal_graph.py): subgoals and edges exactly as the
paper defines them, the published optimum and a valid path on every .scen line of the shared
MovingAI maps, agreement with the oracle on generated grids, no state carried between queries or
maps, an honest index size, and a clear refusal of other movement models."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from conftest import SHARED_MOVINGAI

from gridbench import registry
from gridbench.api import Budget, ConfigError, Planner, Problem, prepare
from gridbench.maps.movingai import read_map, read_scen
from gridbench.metrics import path_cost, validate_path
from gridbench.moves import SQRT2, heuristic
from gridbench.oracle import distances
from planners import subgoal_graph
from planners.subgoal_graph import SubgoalGraph, make

BUDGET = Budget(time_s=10.0)
RNG = np.random.default_rng(0)
MAPS = sorted(SHARED_MOVINGAI.glob("*.map")) if SHARED_MOVINGAI.is_dir() else []
DIAGONALS = ((-1, -1), (-1, 1), (1, -1), (1, 1))
# Costs are sums of 1 and sqrt(2): equal costs agree far closer than this, different ones differ
# by far more.
TOLERANCE = 1e-9


@pytest.fixture(scope="module")
def planner() -> SubgoalGraph:
    return make()


def _reference_subgoals(grid: np.ndarray) -> np.ndarray:
    """The paper's subgoals as a bool array: free cells with a blocked diagonal neighbour (on
    the grid) whose two cells adjacent to both are free (on the grid)."""
    height, width = grid.shape
    blocked = np.pad(grid, 1, constant_values=False)  # off the grid: not an obstacle corner
    free = np.pad(~grid, 1, constant_values=False)  # and not a free side cell
    out = np.zeros_like(grid)
    for dr, dc in DIAGONALS:
        rows = slice(1 + dr, 1 + dr + height)
        cols = slice(1 + dc, 1 + dc + width)
        here_r, here_c = slice(1, 1 + height), slice(1, 1 + width)
        out |= ~grid & blocked[rows, cols] & free[rows, here_c] & free[here_r, cols]
    return out


def _cells(mask: np.ndarray) -> list[tuple[int, int]]:
    return [(int(r), int(c)) for r, c in np.argwhere(mask)]


def _nodes(planner: SubgoalGraph) -> list[tuple[int, int]]:
    """The planner's subgoals, in its order."""
    return [(int(r), int(c)) for r, c in planner._nodes[: planner.subgoals]]


def _pick(cells: list[tuple[int, int]], rng: np.random.Generator) -> tuple[int, int]:
    return cells[int(rng.integers(len(cells)))]


def _check(
    planner: SubgoalGraph,
    grid: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    optimum: float,
) -> bool:
    """Plan one query and check it against the oracle's ``optimum`` (inf: no path); whether a
    path exists."""
    result = planner.plan(Problem(grid, start, goal, "octile"), BUDGET, RNG)
    where = (grid.shape, start, goal)
    if np.isinf(optimum):
        assert result.path is None, where
        assert result.failure == "the goal is unreachable from the start", where
        return False
    cells, why = validate_path(grid, start, goal, result.path, moves="octile")
    assert cells is not None, (where, why)
    assert abs(path_cost(cells, "octile") - optimum) <= TOLERANCE, where
    assert result.failure == ""
    return True


def test_planner_satisfies_the_protocol_and_is_registered() -> None:
    made = registry.make("subgoal-graph")
    assert isinstance(made, SubgoalGraph) and isinstance(made, Planner)
    assert "subgoal-graph" in registry.names()
    assert make.__doc__ and len(make.__doc__.strip().splitlines()) == 1
    assert subgoal_graph.__doc__


@pytest.mark.parametrize("moves", ["4", "moore"])
def test_other_movement_models_are_refused(planner: SubgoalGraph, moves: str) -> None:
    grid = np.zeros((3, 3), dtype=bool)
    message = rf"^subgoal-graph plans under octile only, not moves '{moves}'"
    with pytest.raises(ValueError, match=message):
        planner.plan(Problem(grid, (0, 0), (2, 2), moves), BUDGET, RNG)
    with pytest.raises(ValueError, match=message):
        planner.prepare(grid, moves)


def test_subgoals_and_edges_follow_the_papers_definitions() -> None:
    # Subgoals by their definition; edges exactly the direct-h-reachable pairs of subgoals (the
    # oracle's distance equals the octile distance, and no other subgoal w lies on a shortest
    # path: d(u, w) + d(w, v) > d(u, v)), each with its octile distance as cost.
    rng = np.random.default_rng(5)
    planner = SubgoalGraph()
    totals = {"grids": 0, "subgoals": 0, "edges": 0, "h-reachable, not direct": 0}
    while totals["grids"] < 150:
        height, width = (int(x) for x in rng.integers(1, 17, size=2))
        grid = rng.random((height, width)) < rng.uniform(0.0, 0.45)
        planner.prepare(grid, "octile")
        subgoals = _cells(_reference_subgoals(grid))
        assert _nodes(planner) == subgoals
        count = len(subgoals)
        totals["grids"] += 1
        if not count:
            assert planner.subgoals == planner.edges == 0
            continue
        rows, cols = np.array(subgoals).T
        table = np.array([distances(grid, s, "octile")[rows, cols] for s in subgoals])
        table[np.isinf(table)] = 1e6  # unreachable: far, and no inf - inf below
        octile = np.array([[heuristic(a, b, "octile") for b in subgoals] for a in subgoals])
        reachable = np.abs(table - octile) <= TOLERANCE
        np.fill_diagonal(reachable, False)
        # on_path[u, w, v]: subgoal w (not u, not v) lies on a shortest path from u to v.
        via = table[:, :, None] + table[None, :, :]  # [u, w, v] = d(u, w) + d(w, v)
        on_path = np.abs(via - table[:, None, :]) <= TOLERANCE
        idx = np.arange(count)
        on_path[idx, idx, :] = False
        on_path[:, idx, idx] = False
        direct = reachable & ~on_path.any(axis=1)
        edges = np.zeros((count, count), dtype=bool)
        offsets, targets = planner._offsets, planner._edges
        for u in range(count):
            for e in range(offsets[u], offsets[u + 1]):
                v, axis, diag = (int(x) for x in targets[e])
                assert not edges[u, v], (grid.shape, subgoals[u], subgoals[v])
                edges[u, v] = True
                assert axis + diag * SQRT2 == pytest.approx(octile[u, v], abs=TOLERANCE)
        assert np.array_equal(edges, direct), (grid.tolist(), np.argwhere(edges != direct))
        assert planner.subgoals == count and planner.edges == int(direct.sum())
        totals["subgoals"] += count
        totals["edges"] += int(direct.sum())
        totals["h-reachable, not direct"] += int((reachable & ~direct).sum())
    assert totals["subgoals"] > 2000 and totals["edges"] > 5000, totals
    assert totals["h-reachable, not direct"] > 1000, totals


@pytest.mark.skipif(not MAPS, reason=f"no MovingAI maps in {SHARED_MOVINGAI}")
@pytest.mark.parametrize("map_path", MAPS, ids=[p.stem for p in MAPS])
def test_every_scen_line_of_the_shared_maps_is_optimal(
    planner: SubgoalGraph, map_path: object
) -> None:
    grid = read_map(map_path)
    entries = read_scen(map_path.with_name(f"{map_path.stem}-even-10.scen"))
    assert entries
    assert planner.prepare(grid, "octile") > 0
    assert planner.subgoals == int(_reference_subgoals(grid).sum())
    for entry in entries:
        result = planner.plan(Problem(grid, entry.start, entry.goal, "octile"), BUDGET, RNG)
        cells, why = validate_path(grid, entry.start, entry.goal, result.path, moves="octile")
        assert cells is not None, (entry.line, why)
        assert abs(path_cost(cells, "octile") - entry.optimal) <= 1e-4, entry.line


def test_matches_the_oracle_on_ten_thousand_generated_scenarios(planner: SubgoalGraph) -> None:
    # Grids of sides 1..64, densities 0..0.45, each prepared once and asked several goals (one
    # oracle table each) and several starts per goal: start == goal, subgoals as start or goal,
    # unreachable goals and grids without any subgoal among them.
    rng = np.random.default_rng(2013)
    counts = dict.fromkeys(
        ("queries", "found", "unreachable", "same", "subgoal end", "no subgoals", "grids"), 0
    )
    while counts["queries"] < 10_000:
        side = int(rng.choice([4, 8, 16, 32, 64]))
        height, width = (int(x) for x in rng.integers(1, side + 1, size=2))
        density = 0.0 if rng.random() < 0.08 else rng.uniform(0.0, 0.45)
        grid = rng.random((height, width)) < density
        free = _cells(~grid)
        if not free:
            continue
        subgoals = _cells(_reference_subgoals(grid))
        counts["grids"] += 1
        assert planner.prepare(grid, "octile") > 0
        assert planner.subgoals == len(subgoals)
        for _ in range(3):
            goal = _pick(subgoals, rng) if subgoals and rng.random() < 0.25 else _pick(free, rng)
            dist = distances(grid, goal, "octile")
            for k in range(4):
                if k == 0 and rng.random() < 0.3:
                    start = goal
                elif subgoals and rng.random() < 0.25:
                    start = _pick(subgoals, rng)
                else:
                    start = _pick(free, rng)
                found = _check(planner, grid, start, goal, float(dist[start]))
                counts["queries"] += 1
                counts["found"] += found
                counts["unreachable"] += not found
                counts["same"] += start == goal
                counts["subgoal end"] += start in subgoals or goal in subgoals
                counts["no subgoals"] += not subgoals
    assert counts["found"] >= 7000, counts
    assert counts["unreachable"] >= 500, counts
    assert counts["same"] >= 500, counts
    assert counts["subgoal end"] >= 3000, counts
    assert counts["no subgoals"] >= 500, counts


def test_plan_without_prepare_alternating_between_grids() -> None:
    # plan() prepares lazily whenever it is handed another grid object: alternating between
    # grids (an equal copy among them, another object) must never use a stale graph, scratch
    # value or goal link.
    rng = np.random.default_rng(7)
    planner = make()
    grids = [rng.random((h, w)) < d for h, w, d in ((20, 30, 0.3), (30, 20, 0.2), (64, 64, 0.3))]
    grids += [np.zeros((9, 9), dtype=bool), grids[2].copy(), rng.random((5, 1)) < 0.2]
    tables = []
    for grid in grids:
        free = _cells(~grid)
        goals = [_pick(free, rng) for _ in range(4)]
        tables.append((free, [(goal, distances(grid, goal, "octile")) for goal in goals]))
    for i in range(900):
        g = int(rng.integers(len(grids))) if i % 3 else i % len(grids)
        free, goals = tables[g]
        goal, dist = goals[int(rng.integers(len(goals)))]
        start = _pick(free, rng)
        _check(planner, grids[g], start, goal, float(dist[start]))
        # The same grid again, without preparing: queries after queries on one graph.
        start = _pick(free, rng)
        _check(planner, grids[g], start, goal, float(dist[start]))


def test_the_same_query_twice_gives_the_same_answer(planner: SubgoalGraph) -> None:
    rng = np.random.default_rng(3)
    grid = rng.random((40, 40)) < 0.3
    free = _cells(~grid)
    planner.prepare(grid, "octile")
    pairs = [(_pick(free, rng), _pick(free, rng)) for _ in range(100)]
    first = [planner.plan(Problem(grid, s, g, "octile"), BUDGET, RNG) for s, g in pairs]
    again = [planner.plan(Problem(grid, s, g, "octile"), BUDGET, RNG) for s, g in pairs]
    assert [(r.path, r.expansions) for r in first] == [(r.path, r.expansions) for r in again]


def test_search_stamps_wrap_around() -> None:
    # Stamps are uint32 query numbers: when the number would pass 2**32 - 1 the stamps are
    # cleared and counting starts again, so a node stamped by an old query is never current.
    rng = np.random.default_rng(11)
    planner = make()
    grid = rng.random((24, 24)) < 0.25
    free = _cells(~grid)
    planner.prepare(grid, "octile")
    planner._stamp = np.iinfo(np.uint32).max - 3
    for _ in range(8):
        goal, start = _pick(free, rng), _pick(free, rng)
        _check(planner, grid, start, goal, float(distances(grid, goal, "octile")[start]))
    assert 1 <= planner._stamp <= 5


def _kept_bytes(planner: SubgoalGraph, grid: np.ndarray) -> int:
    """The bytes of every array the planner holds, but the caller's grid itself."""
    return sum(
        value.nbytes
        for name, value in vars(planner).items()
        if isinstance(value, np.ndarray) and name != "_grid" and not np.shares_memory(value, grid)
    )


def test_prepare_returns_the_bytes_it_keeps(planner: SubgoalGraph) -> None:
    rng = np.random.default_rng(17)
    grid = rng.random((50, 70)) < 0.25
    size = prepare(planner, grid, "octile")
    assert isinstance(size, int) and size > 0
    assert size == _kept_bytes(planner, grid)
    # The clearances (8 per cell, 2 bytes) and the subgoal numbers (4 bytes a cell) at least.
    assert size >= grid.size * (16 + 4)
    # A view with strides: the planner keeps its own contiguous copy, and counts it.
    view = grid[::2, ::3]
    size = planner.prepare(view, "octile")
    assert size == _kept_bytes(planner, view)
    assert planner._blocked.nbytes == view.size and not np.shares_memory(planner._blocked, view)
    # Without subgoals there is still a map's worth of clearances.
    assert planner.prepare(np.zeros((1, 1), dtype=bool), "octile") > 0


def test_known_map_goes_round_the_obstacle_corners(planner: SubgoalGraph) -> None:
    grid = np.array(
        [
            [0, 0, 0, 0, 0],
            [0, 1, 1, 1, 0],
            [0, 0, 0, 1, 0],
            [1, 1, 0, 1, 0],
            [0, 0, 0, 0, 0],
        ],
        dtype=bool,
    )
    planner.prepare(grid, "octile")
    # The convex corners: the four diagonal cells around the 3x1 and 1x3 parts of the obstacle.
    assert _nodes(planner) == _cells(_reference_subgoals(grid))
    result = planner.plan(Problem(grid, (2, 1), (2, 4), "octile"), BUDGET, RNG)
    cells, why = validate_path(grid, (2, 1), (2, 4), result.path, moves="octile")
    assert cells is not None, why
    assert path_cost(cells, "octile") == pytest.approx(
        float(distances(grid, (2, 4), "octile")[2, 1])
    )
    assert result.expansions >= 1


def test_start_equals_goal_and_unreachable_goals(planner: SubgoalGraph) -> None:
    grid = np.zeros((6, 6), dtype=bool)
    grid[:, 3] = True  # a wall: no path from the left half to the right
    result = planner.plan(Problem(grid, (2, 1), (2, 1), "octile"), BUDGET, RNG)
    assert result.path == [(2, 1)] and result.expansions == 0
    result = planner.plan(Problem(grid, (0, 0), (5, 5), "octile"), BUDGET, RNG)
    assert result.path is None and result.failure == "the goal is unreachable from the start"
    one = np.zeros((1, 1), dtype=bool)
    assert planner.plan(Problem(one, (0, 0), (0, 0), "octile"), BUDGET, RNG).path == [(0, 0)]


def test_max_expansions_limits_the_search() -> None:
    rng = np.random.default_rng(19)
    grid = rng.random((64, 64)) < 0.3
    free = _cells(~grid)
    limited = make(max_expansions=3)
    full = make()
    gave_up = 0
    for _ in range(200):
        start, goal = _pick(free, rng), _pick(free, rng)
        problem = Problem(grid, start, goal, "octile")
        a, b = limited.plan(problem, BUDGET, RNG), full.plan(problem, BUDGET, RNG)
        assert a.expansions <= 3
        if b.path is not None and b.expansions <= 3:
            assert a.path == b.path
        elif b.path is not None:
            assert a.path is None and a.failure == "gave up after max_expansions=3"
            gave_up += 1
    assert gave_up > 50
    zero = make(max_expansions=0)
    assert zero.plan(Problem(grid, free[0], free[0], "octile"), BUDGET, RNG).path == [free[0]]


@pytest.mark.parametrize(
    ("config", "message"),
    [({"max_expansion": 3}, "did you mean"), ({"max_expansions": -1}, "non-negative")],
)
def test_bad_config_is_rejected(config: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        registry.make("subgoal-graph", **config)


def test_threads_sharing_a_planner_agree_with_the_oracle(planner: SubgoalGraph) -> None:
    rng = np.random.default_rng(13)
    grid = rng.random((64, 64)) < 0.25
    free = _cells(~grid)
    goal = _pick(free, rng)
    dist = distances(grid, goal, "octile")
    starts = [_pick(free, rng) for _ in range(300)]
    planner.prepare(grid, "octile")
    with ThreadPoolExecutor(4) as pool:
        found = list(pool.map(lambda s: _check(planner, grid, s, goal, float(dist[s])), starts))
    assert len(found) == 300


def test_grid_is_left_unchanged(planner: SubgoalGraph) -> None:
    rng = np.random.default_rng(23)
    grid = rng.random((30, 30)) < 0.3
    before = grid.copy()
    free = _cells(~grid)
    planner.prepare(grid, "octile")
    for _ in range(20):
        planner.plan(Problem(grid, _pick(free, rng), _pick(free, rng), "octile"), BUDGET, RNG)
    assert np.array_equal(grid, before)


def test_sides_beyond_uint16_clearances() -> None:
    # A side of 70 000 cells: clearances no longer fit uint16 and are kept as int32.
    rng = np.random.default_rng(29)
    grid = rng.random((3, 70_000)) < 0.05
    grid[:, :3] = False
    grid[:, -3:] = False
    grid[1, 3:-3] = False  # a corridor from end to end
    planner = SubgoalGraph()
    planner.prepare(grid, "octile")
    assert planner._clear.dtype == np.int32
    free = _cells(~grid)
    for goal in ((0, 0), (2, 69_999)):
        dist = distances(grid, goal, "octile")
        for start in [(1, 0), (1, 69_999), *(_pick(free, rng) for _ in range(5))]:
            assert _check(planner, grid, start, goal, float(dist[start]))
