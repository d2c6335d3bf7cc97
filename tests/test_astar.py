"""The A* and BFS planners return valid, optimal paths under every movement model, and the
state they keep for the map prepared last answers as a fresh one would."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import planners.astar as astar_module
from gridbench.api import Budget, Cell, Planner, PlanResult, Problem
from gridbench.errors import GridbenchError
from gridbench.moves import MODELS, SQRT2, STEPS, illegal_step, path_cost, reference_distances
from gridbench.oracle import distances
from gridbench.scenarios import generate_scenarios
from planners.astar import BFS, AStar, SearchConfig, make, make_bfs

BUDGET = Budget(time_s=10.0)
FACTORIES = {"astar": make, "bfs": make_bfs}


def assert_valid_path(problem: Problem, path: list[Cell] | None) -> None:
    """``path`` runs from start to goal over free in-bounds cells, each step legal under
    ``problem.moves`` (``gridbench.moves.illegal_step``)."""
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
    for a, b in zip(path, path[1:], strict=False):
        assert illegal_step(problem.grid, a, b, problem.moves) == "", (a, b, problem.moves)


def assert_optimal(problem: Problem, result: PlanResult, optimum: float | None = None) -> None:
    """The result is a valid path whose cost is the optimum (by default that of the pure-Python
    reference, ``gridbench.moves.reference_distances``), or None when there is no path."""
    if optimum is None:
        optimum = float(
            reference_distances(problem.grid, problem.goal, problem.moves)[problem.start]
        )
    if np.isinf(optimum):
        assert result.path is None
    else:
        assert_valid_path(problem, result.path)
        assert abs(path_cost(result.path, problem.moves) - optimum) <= 1e-9


def _random_problem(
    rng: np.random.Generator, max_side: int = 40, moves: str | None = None
) -> Problem:
    """A random map (sides 1..max_side, density 0..0.45) and free start and goal; ``moves``
    drawn at random unless given."""
    height, width = (int(x) for x in rng.integers(1, max_side + 1, size=2))
    grid = rng.random((height, width)) < rng.uniform(0.0, 0.45)
    start = (int(rng.integers(height)), int(rng.integers(width)))
    goal = (int(rng.integers(height)), int(rng.integers(width)))
    grid[start] = grid[goal] = False  # a Problem's start and goal are free cells
    if moves is None:
        moves = MODELS[int(rng.integers(len(MODELS)))]
    return Problem(grid, start, goal, moves)


@pytest.fixture(params=sorted(FACTORIES))
def planner(request: pytest.FixtureRequest) -> Planner:
    return FACTORIES[request.param]()


@pytest.fixture(params=MODELS)
def moves(request: pytest.FixtureRequest) -> str:
    return request.param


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


def test_known_small_map_8_connected(planner: Planner) -> None:
    # Every diagonal towards the goal passes a blocked cell: moore takes them, octile goes
    # round by axis steps.
    grid = np.array(
        [
            [0, 0, 0, 0],
            [1, 0, 1, 0],
            [0, 0, 0, 0],
        ],
        dtype=bool,
    )
    rng = np.random.default_rng(0)
    moore = planner.plan(Problem(grid, (0, 0), (2, 3), "moore"), BUDGET, rng)
    assert_valid_path(Problem(grid, (0, 0), (2, 3), "moore"), moore.path)
    assert len(moore.path) - 1 == 3  # (0,0) (1,1) (2,2) (2,3), cutting two corners
    octile = planner.plan(Problem(grid, (0, 0), (2, 3), "octile"), BUDGET, rng)
    assert octile.path is not None
    assert_valid_path(Problem(grid, (0, 0), (2, 3), "octile"), octile.path)
    assert path_cost(octile.path, "octile") == 5.0


def test_corner_rule_of_each_model(planner: Planner, moves: str) -> None:
    # Two free cells touching only at a corner: only moore may step between them.
    grid = np.array([[0, 1], [1, 0]], dtype=bool)
    result = planner.plan(Problem(grid, (0, 0), (1, 1), moves), BUDGET, np.random.default_rng(0))
    assert result.path == ([(0, 0), (1, 1)] if moves == "moore" else None)
    # One side cell free: octile (and 4) go round by it, moore still cuts the corner. (A new
    # array: the planner keeps the state of the grid object it prepared last.)
    grid = grid.copy()
    grid[1, 0] = False
    result = planner.plan(Problem(grid, (0, 0), (1, 1), moves), BUDGET, np.random.default_rng(0))
    assert result.path == ([(0, 0), (1, 1)] if moves == "moore" else [(0, 0), (1, 0), (1, 1)])


def test_random_grids_are_optimal(planner: Planner, moves: str) -> None:
    rng = np.random.default_rng(7)
    for _ in range(300):
        problem = _random_problem(rng, moves=moves)
        assert_optimal(problem, planner.plan(problem, BUDGET, rng))


def test_unreachable_goal_gives_none(planner: Planner, moves: str) -> None:
    grid = np.zeros((6, 9), dtype=bool)
    grid[:, 4] = True
    problem = Problem(grid, (0, 0), (5, 8), moves)
    result = planner.plan(problem, BUDGET, np.random.default_rng(0))
    assert result.path is None
    assert result.failure == "the goal is unreachable from the start"
    # Everything on the start's side of the wall is expanded before giving up; A* under octile
    # is jump point search, which expands jump points only: the start, whose eight runs end at
    # the wall or the border without meeting a forced neighbour.
    if isinstance(planner, AStar) and moves == "octile":
        assert result.expansions == 1
    else:
        assert result.expansions == 6 * 4


@pytest.mark.parametrize("blocked", ["start", "goal"])
def test_blocked_endpoint_gives_none(planner: Planner, moves: str, blocked: str) -> None:
    grid = np.zeros((5, 5), dtype=bool)
    problem = Problem(grid, (0, 0), (4, 4), moves)
    grid[getattr(problem, blocked)] = True
    assert planner.plan(problem, BUDGET, np.random.default_rng(0)).path is None


def test_start_equals_goal(planner: Planner, moves: str) -> None:
    grid = np.zeros((3, 4), dtype=bool)
    for cell in [(0, 0), (1, 2), (2, 3)]:
        result = planner.plan(Problem(grid, cell, cell, moves), BUDGET, np.random.default_rng(0))
        assert result.path == [cell]
        assert result.expansions == 0
    one = Problem(np.zeros((1, 1), dtype=bool), (0, 0), (0, 0), moves)
    assert planner.plan(one, BUDGET, np.random.default_rng(0)).path == [(0, 0)]


def test_out_of_bounds_endpoint_raises(planner: Planner, moves: str) -> None:
    grid = np.zeros((3, 4), dtype=bool)
    for start, goal in [((0, 0), (3, 0)), ((-1, 0), (0, 0)), ((0, 0), (0, 4))]:
        with pytest.raises(ValueError, match="outside"):
            planner.plan(Problem(grid, start, goal, moves), BUDGET, np.random.default_rng(0))
        # A Problem that skipped its own checks: the kernels check the ends too.
        problem = Problem(grid, (0, 0), (0, 0), moves)
        object.__setattr__(problem, "start", start)
        object.__setattr__(problem, "goal", goal)
        with pytest.raises(ValueError, match="outside the 3x4 grid"):
            planner.plan(problem, BUDGET, np.random.default_rng(0))


def test_grid_views_and_grid_left_unchanged(planner: Planner, moves: str) -> None:
    rng = np.random.default_rng(3)
    base = rng.random((60, 50)) < 0.2
    view = base[::2, ::-1]
    before = view.copy()
    view_problem = Problem(view, (0, 0), (29, 24), moves)
    result = planner.plan(view_problem, BUDGET, rng)
    assert_optimal(view_problem, result)
    copied = planner.plan(Problem(view.copy(), (0, 0), (29, 24), moves), BUDGET, rng)
    assert copied.path == result.path
    np.testing.assert_array_equal(view, before)


@pytest.mark.parametrize(("moves", "expansions"), [("4", 44 + 55), ("octile", 1), ("moore", 55)])
def test_astar_tie_break_walks_straight_on_open_maps(moves: str, expansions: int) -> None:
    # Preferring larger g on equal f expands only the cells of one shortest path. Under octile
    # A* is jump point search, which expands jump points only: just the start, whose diagonal
    # run reaches (47, 49), from where the straight run along row 47 finds the goal (the cells
    # of a diagonal run never enter the open list).
    grid = np.zeros((50, 70), dtype=bool)
    problem = Problem(grid, (3, 5), (47, 60), moves)
    result = make().plan(problem, BUDGET, np.random.default_rng(0))
    assert_optimal(problem, result)
    assert result.expansions == expansions
    assert make_bfs().plan(problem, BUDGET, np.random.default_rng(0)).expansions > 1000


def test_octile_costs_are_exact() -> None:
    # 40 diagonals and 7 axis steps, as the model defines them; and the float sum agrees.
    grid = np.zeros((41, 48), dtype=bool)
    problem = Problem(grid, (0, 0), (40, 47), "octile")
    for factory in FACTORIES.values():
        result = factory().plan(problem, BUDGET, np.random.default_rng(0))
        steps = np.abs(np.diff(np.array(result.path), axis=0)).sum(axis=1)
        assert (steps == 2).sum() == 40 and (steps == 1).sum() == 7
        assert path_cost(result.path, "octile") == pytest.approx(7 + 40 * SQRT2, abs=1e-12)


def test_octile_open_list_that_outgrows_its_room_is_regrown() -> None:
    # The octile search starts with n + 1024 open-list slots and, if that was short, regrows its
    # state to the 8n + 1 that always suffice and searches again; the answer is the same.
    grid = np.zeros((20, 20), dtype=bool)
    for informed in (True, False):
        mem = astar_module._state_octile(grid, informed, 4)
        assert astar_module._octile_search(mem, 0, 0, 19, 19, 10**9)[0] == astar_module._SHORT
        mem = astar_module._state_octile(grid, informed, 8 * grid.size + 1)
        length, expansions = astar_module._octile_search(mem, 0, 0, 19, 19, 10**9)
        assert length == 20 and expansions > 0

    class TightBFS(BFS):
        _MODELS = {
            **BFS._MODELS,
            "octile": (
                astar_module._octile_search,
                lambda grid, capacity, reuse: (
                    astar_module._state_octile(grid, False, capacity or 4, reuse),
                    8 * grid.size + 1,
                ),
            ),
        }

    _assert_regrown_state_agrees(TightBFS(), make_bfs(), 8 * 40 * 40 + 1)


def test_jump_point_open_list_that_outgrows_its_room_is_regrown() -> None:
    # Jump point search starts with n // 8 + 1024 open-list entries and regrows its state to four
    # times as many while that is short; the answer is the same, and the room is kept.
    grid = np.random.default_rng(2).random((40, 40)) < 0.2
    grid[0, 0] = grid[39, 39] = False
    mem = astar_module._state_jps(grid, 2)
    assert astar_module._octile_jps(mem, 0, 0, 39, 39, 10**9)[0] == astar_module._SHORT

    class TightAStar(AStar):
        _MODELS = {
            **AStar._MODELS,
            "octile": (
                astar_module._octile_jps,
                lambda grid, capacity, reuse: (
                    astar_module._state_jps(grid, capacity or 2, reuse),
                    4 * (capacity or 2),
                ),
            ),
        }

    _assert_regrown_state_agrees(TightAStar(), make(), None)


def _assert_regrown_state_agrees(tight: Planner, planner: Planner, capacity: int | None) -> None:
    """``tight`` (whose octile state starts too small) answers 40x40 octile queries as
    ``planner`` does; its state grew (to ``capacity`` if given) and kept that size."""
    rng = np.random.default_rng(2)
    grid = rng.random((40, 40)) < 0.2
    grid[0, 0] = grid[39, 39] = False
    cells = np.argwhere(~grid)
    problems = [Problem(grid, (0, 0), (39, 39), "octile")] + [
        Problem(grid, tuple(cells[i]), tuple(cells[j]), "octile")
        for i, j in rng.integers(len(cells), size=(30, 2))
    ]
    sizes = []
    for problem in problems:
        got, expected = tight.plan(problem, BUDGET, rng), planner.plan(problem, BUDGET, rng)
        assert (got.path, got.expansions) == (expected.path, expected.expansions)
        sizes.append(int(tight._local.prepared.mem[astar_module._CAPACITY]))
    assert sizes[0] > 4 and sizes == sorted(sizes)
    if capacity is not None:
        assert set(sizes) == {capacity}


def test_bit_lines_hold_the_free_cells_in_each_direction() -> None:
    # Sides above 64 so that lines span several words; rows and columns of each direction hold
    # the padded grid's free cells, those read westward and northward mirrored.
    blocked = np.random.default_rng(4).random((70, 131)) < 0.3
    free, bits, stride, rows, lines = astar_module._bit_lines(blocked)
    padded = np.zeros((rows, stride), dtype=bool)
    padded[1:71, 1:132] = ~blocked
    np.testing.assert_array_equal(free.reshape(rows, stride).astype(bool), padded)

    def line(d: int, index: int, length: int) -> np.ndarray:
        start, words = lines[d]
        data = bits[start + index * words : start + (index + 1) * words].view(np.uint8)
        return np.unpackbits(data, bitorder="little")[:length].astype(bool)

    for r in range(rows):
        np.testing.assert_array_equal(line(3, r, stride), padded[r])  # east
        np.testing.assert_array_equal(line(2, r, stride), padded[r, ::-1])  # west
    for c in range(stride):
        np.testing.assert_array_equal(line(1, c, rows), padded[:, c])  # south
        np.testing.assert_array_equal(line(0, c, rows), padded[::-1, c])  # north
    # A scan may read the word before a line's first: it is zero, the end of the line before.
    for d, count in enumerate((stride, stride, rows, rows)):
        start, words = lines[d]
        assert not bits[start - 1 + words * np.arange(count)].any()


def test_octile_jump_points_on_large_maps_match_the_oracle() -> None:
    # The reference scenarios have sides up to 40, inside one 64-cell word; here runs cross
    # words in every direction, and start and goal lie anywhere, word boundaries included.
    rng = np.random.default_rng(9)
    astar = make()
    checked = unreachable = 0
    while checked < 400:
        height, width = (int(x) for x in rng.integers(60, 200, size=2))
        grid = rng.random((height, width)) < rng.uniform(0.0, 0.45)
        goal = (int(rng.integers(height)), int(rng.integers(width)))
        grid[goal] = False
        dist = distances(grid, goal, "octile")
        rows, cols = np.nonzero(~grid)
        for i in rng.integers(len(rows), size=4):
            problem = Problem(grid, (int(rows[i]), int(cols[i])), goal, "octile")
            optimum = float(dist[problem.start])
            assert_optimal(problem, astar.plan(problem, BUDGET, rng), optimum)
            unreachable += np.isinf(optimum)
            checked += 1
    assert unreachable > 10


def test_interleaved_problems_are_independent(planner: Planner) -> None:
    rng = np.random.default_rng(11)
    problems = [_random_problem(rng, max_side=64) for _ in range(30)]
    fresh = type(planner)()
    alone = [fresh.plan(p, BUDGET, rng) for p in problems]
    for _ in range(3):
        for problem, expected in zip(problems, alone, strict=True):
            got = planner.plan(problem, BUDGET, rng)
            assert got.path == expected.path
            assert got.expansions == expected.expansions


def test_concurrent_threads_agree(planner: Planner) -> None:
    rng = np.random.default_rng(12)
    problems = [_random_problem(rng, max_side=64) for _ in range(60)]
    expected = [planner.plan(p, BUDGET, rng) for p in problems]
    with ThreadPoolExecutor(max_workers=2) as pool:
        got = list(pool.map(lambda p: planner.plan(p, BUDGET, np.random.default_rng(0)), problems))
    assert [r.path for r in got] == [r.path for r in expected]
    assert [r.expansions for r in got] == [r.expansions for r in expected]


def test_prepare_keeps_one_map_and_plan_prepares_lazily(planner: Planner, moves: str) -> None:
    rng = np.random.default_rng(13)
    grid = rng.random((30, 50)) < 0.2
    grid[0, 0] = grid[29, 49] = False
    size = planner.prepare(grid, moves)
    assert isinstance(size, int) and size >= grid.size * 4
    prepared = planner._local.prepared
    problem = Problem(grid, (0, 0), (29, 49), moves)
    result = planner.plan(problem, BUDGET, rng)
    assert_optimal(problem, result)
    assert planner._local.prepared is prepared  # the very grid object: nothing re-prepared
    # An equal grid in another array, or another model, is prepared again, lazily.
    again = planner.plan(Problem(grid.copy(), (0, 0), (29, 49), moves), BUDGET, rng)
    assert planner._local.prepared is not prepared
    assert (again.path, again.expansions) == (result.path, result.expansions)
    other = next(m for m in MODELS if m != moves)
    assert_optimal(
        Problem(grid, (0, 0), (29, 49), other),
        planner.plan(Problem(grid, (0, 0), (29, 49), other), BUDGET, rng),
    )
    assert planner._local.prepared.moves == other
    with pytest.raises(ValueError, match="moves must be one of"):
        planner.prepare(grid, "hex")


@pytest.mark.parametrize("name", sorted(FACTORIES))
@pytest.mark.parametrize("limit", [None, 3, 40])
def test_reused_state_answers_as_a_fresh_one(name: str, moves: str, limit: int | None) -> None:
    # Many queries on one prepared grid (searches stopped by max_expansions leave their state
    # half-used), interleaved with other grids, one of the same shape (whose preparation reuses
    # the state), each equal to a fresh planner's answer.
    rng = np.random.default_rng(14)
    shapes = [(70, 90, 0.25), (9, 5, 0.1), (64, 64, 0.35), (70, 90, 0.4)]
    grids = [rng.random((h, w)) < d for h, w, d in shapes]
    planner = FACTORIES[name](max_expansions=limit)
    reused = 0
    for _ in range(150):
        grid = grids[0] if rng.random() < 0.6 else grids[int(rng.integers(1, 4))]
        before = planner._local.prepared
        if rng.random() < 0.3:
            planner.prepare(grid, moves)
        cells = np.argwhere(~grid)
        start, goal = (tuple(int(x) for x in cells[i]) for i in rng.integers(len(cells), size=2))
        problem = Problem(grid, start, goal, moves)
        got = planner.plan(problem, BUDGET, rng)
        after = planner._local.prepared
        reused += after is not before and before.grid is not None and after.mem is before.mem
        fresh = FACTORIES[name](max_expansions=limit).plan(problem, BUDGET, rng)
        assert (got.path, got.expansions, got.failure) == (
            fresh.path,
            fresh.expansions,
            fresh.failure,
        )
    assert reused > 5


def test_search_ids_wrap_around_after_clearing_the_stamps(planner: Planner, moves: str) -> None:
    # The stamps are uint32: when the next search's marks would overflow, they are cleared once
    # and ids start again from 1, so the marks of the searches before cannot be read as its own.
    rng = np.random.default_rng(15)
    grid = rng.random((40, 40)) < 0.2
    cells = [tuple(int(x) for x in cell) for cell in np.argwhere(~grid)]
    problems = [Problem(grid, cells[i], cells[-1 - i], moves) for i in range(0, 60, 3)]
    expected = [type(planner)().plan(p, BUDGET, rng) for p in problems]
    for problem, answer in zip(problems, expected, strict=True):
        mem = planner._local.prepared.mem if planner._local.prepared.grid is grid else None
        if mem is not None:
            mem[astar_module._SID] = astar_module._MAX_STAMP  # every next id overflows
        got = planner.plan(problem, BUDGET, rng)
        assert (got.path, got.expansions) == (answer.path, answer.expansions)
        if mem is not None and got.expansions:
            assert planner._local.prepared.mem[astar_module._SID] == 1


def test_threads_prepare_their_own_state(planner: Planner) -> None:
    grid = np.zeros((20, 30), dtype=bool)
    grid[5:15, 10] = True
    problem = Problem(grid, (10, 0), (10, 29), "octile")
    planner.prepare(grid, "octile")
    mine = planner._local.prepared
    with ThreadPoolExecutor(max_workers=1) as pool:
        theirs = pool.submit(planner.plan, problem, BUDGET, np.random.default_rng(0)).result()
    assert planner._local.prepared is mine
    assert theirs.path == planner.plan(problem, BUDGET, np.random.default_rng(0)).path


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
def test_max_expansions_limits_the_search(name: str, moves: str) -> None:
    grid = np.random.default_rng(5).random((20, 20)) < 0.2
    grid[0, 0] = grid[19, 19] = False
    problem = Problem(grid, (0, 0), (19, 19), moves)
    rng = np.random.default_rng(0)
    full = FACTORIES[name]().plan(problem, BUDGET, rng)
    assert full.path is not None and full.expansions > 1
    enough = FACTORIES[name](max_expansions=full.expansions).plan(problem, BUDGET, rng)
    assert enough.path == full.path
    short = FACTORIES[name](max_expansions=full.expansions - 1).plan(problem, BUDGET, rng)
    assert short.path is None
    assert short.expansions == full.expansions - 1
    assert short.failure == f"gave up after max_expansions={full.expansions - 1}"
    none = FACTORIES[name](max_expansions=0).plan(problem, BUDGET, rng)
    assert none.path is None and none.expansions == 0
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


def _reference_scenarios(moves: str, count: int, seed: int) -> list[tuple[Problem, float]]:
    """``count`` scenarios under ``moves`` with their optimal costs by the pure-Python
    reference: random maps (sides 1..40, density 0..0.45), one goal and five starts per map
    (any free cells: some are cut off from the goal)."""
    rng = np.random.default_rng(seed)
    scenarios: list[tuple[Problem, float]] = []
    while len(scenarios) < count:
        height, width = (int(x) for x in rng.integers(1, 41, size=2))
        grid = rng.random((height, width)) < rng.uniform(0.0, 0.45)
        goal = (int(rng.integers(height)), int(rng.integers(width)))
        grid[goal] = False
        dist = reference_distances(grid, goal, moves)
        rows, cols = np.nonzero(~grid)
        for i in rng.integers(len(rows), size=5):
            start = (int(rows[i]), int(cols[i]))
            scenarios.append((Problem(grid, start, goal, moves), float(dist[start])))
    return scenarios[:count]


@pytest.mark.parametrize("model", MODELS)
def test_astar_and_bfs_match_the_reference_on_ten_thousand_scenarios(model: str) -> None:
    scenarios = _reference_scenarios(model, 10_000, seed=MODELS.index(model))
    assert sum(np.isinf(optimum) for _, optimum in scenarios) > 100  # unreachable pairs too
    assert max(optimum for _, optimum in scenarios if np.isfinite(optimum)) > 40
    astar, bfs = make(), make_bfs()
    rng = np.random.default_rng(0)
    for problem, optimum in scenarios:
        assert_optimal(problem, astar.plan(problem, BUDGET, rng), optimum)
        assert_optimal(problem, bfs.plan(problem, BUDGET, rng), optimum)


@pytest.mark.parametrize("model", ["octile", "moore"])
@pytest.mark.parametrize(
    ("generator", "params"),
    [("maze", {"loops": 0.0}), ("maze", {"loops": 0.2}), ("rooms", {"room_size": 6})],
)
def test_long_searches_match_the_reference(model: str, generator: str, params: dict) -> None:
    # Mazes and rooms make long, winding searches, whose f climbs far above the start's.
    astar, bfs = make(), make_bfs()
    rng = np.random.default_rng(0)
    for scenario in generate_scenarios(generator, params, 48, 48, 20, seed=3, moves=model):
        problem = Problem(scenario.grid, scenario.start, scenario.goal, model)
        optimum = float(reference_distances(problem.grid, problem.goal, model)[problem.start])
        assert_optimal(problem, astar.plan(problem, BUDGET, rng), optimum)
        assert_optimal(problem, bfs.plan(problem, BUDGET, rng), optimum)


def _python_bfs(problem: Problem, limit: int | None) -> tuple[list[Cell] | None, int]:
    """Breadth-first search in pure Python, generating neighbours in the order of
    ``gridbench.moves.STEPS`` and counting expansions as the kernels do (cells taken off the
    queue whose neighbours were generated); (path or None, expansions)."""
    grid, start, goal = problem.grid, problem.start, problem.goal
    if grid[start] or grid[goal]:
        return None, 0
    height, width = grid.shape
    parent = {start: start}
    queue = [start]
    expansions = 0
    for cell in queue:
        if cell == goal:
            path = [cell]
            while parent[cell] != cell:
                cell = parent[cell]
                path.append(cell)
            return path[::-1], expansions
        if limit is not None and expansions >= limit:
            break
        expansions += 1
        for dr, dc in STEPS[problem.moves]:
            nb = (cell[0] + dr, cell[1] + dc)
            if 0 <= nb[0] < height and 0 <= nb[1] < width and nb not in parent and not grid[nb]:
                parent[nb] = cell
                queue.append(nb)
    return None, expansions


@pytest.mark.parametrize("model", ["4", "moore"])
def test_bfs_kernels_from_the_template_give_the_exact_search(model: str) -> None:
    # _bfs_path and _bfs_moore are generated from one template (_bfs_kernel) by the step table:
    # on thousands of random queries each gives exactly the path and expansions of a plain
    # breadth-first search over that table, with and without a node limit.
    assert (astar_module.BFS._MODELS["4"][0], astar_module.BFS._MODELS["moore"][0]) == (
        astar_module._bfs_path,
        astar_module._bfs_moore,
    )
    rng = np.random.default_rng(38)
    planners = {limit: make_bfs(max_expansions=limit) for limit in (None, 5, 40)}
    found = limited = 0
    for _ in range(3000):
        problem = _random_problem(rng, moves=model)
        limit = (None, None, 5, 40)[int(rng.integers(4))]
        result = planners[limit].plan(problem, BUDGET, rng)
        path, expansions = _python_bfs(problem, limit)
        assert (result.path, result.expansions) == (path, expansions), (problem, limit)
        found += path is not None and len(path) > 15
        limited += limit is not None and path is None and expansions == limit
    assert found > 200 and limited > 100  # long paths, and searches cut off by the limit
