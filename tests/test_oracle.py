"""The compiled oracle agrees with the plain-Python references on every kind of grid: BFS for
``4`` (``bfs_distances``, ``shortest_path_length``) and every movement model (``distances``,
``shortest_cost`` against ``gridbench.moves.reference_distances``)."""

from __future__ import annotations

import numpy as np
import pytest

from gridbench.errors import GridbenchError
from gridbench.moves import reference_distances
from gridbench.oracle import (
    bfs_distances,
    distances,
    reference_bfs_distances,
    shortest_cost,
    shortest_path_length,
)


def _random_cell(rng: np.random.Generator, shape: tuple[int, int]) -> tuple[int, int]:
    return int(rng.integers(shape[0])), int(rng.integers(shape[1]))


def _assert_oracle_matches_reference(grid: np.ndarray, rng: np.random.Generator) -> None:
    """bfs_distances equals the reference, and shortest_path_length reads the same distances."""
    goal = _random_cell(rng, grid.shape)
    expected = reference_bfs_distances(grid, goal)
    got = bfs_distances(grid, goal)
    assert got.shape == grid.shape
    np.testing.assert_array_equal(got, expected)
    for _ in range(5):
        start = _random_cell(rng, grid.shape)
        d = int(expected[start])
        assert shortest_path_length(grid, start, goal) == (d if d >= 0 else None)


def _sizes(rng: np.random.Generator, count: int) -> list[tuple[int, int]]:
    """Fixed corner cases (1x1, single rows and columns, 64x64) plus random non-square shapes."""
    fixed = [(1, 1), (1, 2), (2, 1), (1, 64), (64, 1), (2, 2), (3, 7), (64, 64), (63, 17)]
    drawn = [(int(h), int(w)) for h, w in rng.integers(1, 65, size=(count, 2))]
    return fixed + drawn


@pytest.mark.parametrize("density", [0.0, 0.1, 0.3, 0.45, 0.7])
def test_random_grids_match_reference(density: float) -> None:
    rng = np.random.default_rng(int(density * 100))
    for shape in _sizes(rng, 40):
        grid = rng.random(shape) < density
        _assert_oracle_matches_reference(grid, rng)


def test_blocked_goal_is_unreachable_everywhere() -> None:
    rng = np.random.default_rng(1)
    for shape in _sizes(rng, 10):
        grid = rng.random(shape) < 0.2
        goal = _random_cell(rng, shape)
        grid[goal] = True
        dist = bfs_distances(grid, goal)
        assert (dist == -1).all()
        np.testing.assert_array_equal(dist, reference_bfs_distances(grid, goal))
        assert shortest_path_length(grid, (0, 0), goal) is None


def test_blocked_start_has_no_path() -> None:
    grid = np.zeros((4, 5), dtype=bool)
    grid[2, 3] = True
    assert shortest_path_length(grid, (2, 3), (0, 0)) is None


def test_fully_blocked_grid() -> None:
    for shape in [(1, 1), (3, 4), (32, 9)]:
        grid = np.ones(shape, dtype=bool)
        assert (bfs_distances(grid, (0, 0)) == -1).all()
        assert shortest_path_length(grid, (0, 0), (shape[0] - 1, shape[1] - 1)) is None


def test_empty_grid_distances_are_manhattan() -> None:
    grid = np.zeros((13, 29), dtype=bool)
    rows, cols = np.indices(grid.shape)
    np.testing.assert_array_equal(bfs_distances(grid, (4, 20)), abs(rows - 4) + abs(cols - 20))


def test_start_equals_goal_is_zero() -> None:
    grid = np.zeros((1, 1), dtype=bool)
    assert shortest_path_length(grid, (0, 0), (0, 0)) == 0
    np.testing.assert_array_equal(bfs_distances(grid, (0, 0)), [[0]])


def test_wall_splits_grid_into_unreachable_regions() -> None:
    rng = np.random.default_rng(2)
    for _ in range(20):
        height, width = (int(x) for x in rng.integers(3, 65, size=2))
        grid = rng.random((height, width)) < 0.15
        wall = int(rng.integers(1, width - 1))
        grid[:, wall] = True
        goal = (int(rng.integers(height)), int(rng.integers(wall)))
        grid[goal] = False
        dist = bfs_distances(grid, goal)
        np.testing.assert_array_equal(dist, reference_bfs_distances(grid, goal))
        assert (dist[:, wall:] == -1).all()
        start = (int(rng.integers(height)), int(rng.integers(wall + 1, width)))
        assert shortest_path_length(grid, start, goal) is None


def test_enclosed_pocket_is_unreachable() -> None:
    grid = np.zeros((9, 9), dtype=bool)
    grid[2:7, 2:7] = True
    grid[3:6, 3:6] = False
    dist = bfs_distances(grid, (0, 0))
    np.testing.assert_array_equal(dist, reference_bfs_distances(grid, (0, 0)))
    assert (dist[3:6, 3:6] == -1).all()
    assert shortest_path_length(grid, (4, 4), (0, 0)) is None
    assert shortest_path_length(grid, (4, 4), (3, 3)) == 2


def test_non_contiguous_and_non_bool_grids() -> None:
    rng = np.random.default_rng(3)
    base = rng.random((40, 30)) < 0.25
    view = base[::2, ::-1]
    np.testing.assert_array_equal(
        bfs_distances(view, (3, 4)), reference_bfs_distances(np.ascontiguousarray(view), (3, 4))
    )
    np.testing.assert_array_equal(
        bfs_distances(base.astype(np.uint8), (5, 5)), reference_bfs_distances(base, (5, 5))
    )


@pytest.mark.parametrize("cell", [(-1, 0), (0, -1), (5, 0), (0, 7), (5, 7), (100, -100)])
def test_out_of_bounds_cell_raises(cell: tuple[int, int]) -> None:
    grid = np.zeros((5, 7), dtype=bool)
    with pytest.raises(ValueError, match="outside"):
        bfs_distances(grid, cell)
    with pytest.raises(ValueError, match="outside"):
        shortest_path_length(grid, cell, (0, 0))
    with pytest.raises(ValueError, match="outside"):
        shortest_path_length(grid, (0, 0), cell)


# --- every movement model: distances and shortest_cost against gridbench.moves' reference -------

MODELS = ("4", "octile", "moore")


def _random_scenario(rng: np.random.Generator) -> tuple[np.ndarray, tuple[int, int]]:
    """A map of 1..24 x 1..24 cells at density 0..0.45, and a goal cell (maybe blocked)."""
    height, width = (int(v) for v in rng.integers(1, 25, size=2))
    grid = rng.random((height, width)) < rng.uniform(0.0, 0.45)
    return grid, _random_cell(rng, grid.shape)


def _assert_model_matches_reference(
    grid: np.ndarray, goal: tuple[int, int], moves: str, starts: list[tuple[int, int]]
) -> None:
    expected = reference_distances(grid, goal, moves)
    got = distances(grid, goal, moves)
    assert got.dtype == np.float64 and got.shape == grid.shape
    np.testing.assert_array_equal(np.isinf(got), np.isinf(expected))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    for start in starts:
        cost = shortest_cost(grid, start, goal, moves)
        if np.isinf(expected[start]):
            assert cost is None
        else:
            assert cost == pytest.approx(float(expected[start]), abs=1e-9)


def _check_generated(moves: str, count: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(count):
        grid, goal = _random_scenario(rng)
        _assert_model_matches_reference(grid, goal, moves, [_random_cell(rng, grid.shape)])


@pytest.mark.parametrize("moves", MODELS)
def test_every_model_matches_the_reference_on_generated_scenarios(moves: str) -> None:
    _check_generated(moves, 400, seed=19)


@pytest.mark.slow
@pytest.mark.parametrize("moves", MODELS)
def test_every_model_matches_the_reference_on_10000_scenarios(moves: str) -> None:
    """Every cell's cost of 10 000 generated scenarios per model (sizes 1..24, densities
    0..0.45), and shortest_cost from a random start, equal the pure-Python Dijkstra's."""
    _check_generated(moves, 10_000, seed=2019)


def test_distances_under_4_are_bfs_distances() -> None:
    rng = np.random.default_rng(5)
    for shape in _sizes(rng, 20):
        grid = rng.random(shape) < 0.3
        goal = _random_cell(rng, shape)
        steps = bfs_distances(grid, goal)
        np.testing.assert_array_equal(distances(grid, goal), np.where(steps < 0, np.inf, steps))


def test_empty_grid_costs_are_the_heuristics() -> None:
    """Without obstacles the optimum is the model's heuristic: octile distance, Chebyshev."""
    grid = np.zeros((13, 29), dtype=bool)
    rows, cols = np.indices(grid.shape)
    dr, dc = abs(rows - 4), abs(cols - 20)
    octile = np.maximum(dr, dc) + (np.sqrt(2) - 1) * np.minimum(dr, dc)
    np.testing.assert_allclose(distances(grid, (4, 20), "octile"), octile, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(distances(grid, (4, 20), "moore"), np.maximum(dr, dc))


def test_the_corner_rule() -> None:
    """One blocked side cell forbids the diagonal under octile, not under moore."""
    grid = np.array([[False, True], [False, False]])
    assert shortest_cost(grid, (0, 0), (1, 1), "moore") == 1.0
    assert shortest_cost(grid, (0, 0), (1, 1), "octile") == 2.0
    assert shortest_cost(grid, (0, 0), (1, 1), "4") == 2.0
    # Both side cells blocked: the diagonal is the only way, open to moore alone.
    squeeze = np.array([[False, True], [True, False]])
    assert shortest_cost(squeeze, (0, 0), (1, 1), "moore") == 1.0
    assert shortest_cost(squeeze, (0, 0), (1, 1), "octile") is None
    assert np.isinf(distances(squeeze, (1, 1), "octile")[0, 0])
    assert shortest_cost(squeeze, (0, 0), (1, 1), "4") is None


def test_octile_costs_mix_axis_and_diagonal_steps() -> None:
    grid = np.zeros((3, 5), dtype=bool)
    assert shortest_cost(grid, (0, 0), (2, 4), "octile") == pytest.approx(2 + 2 * np.sqrt(2))
    assert shortest_cost(grid, (0, 0), (2, 4), "moore") == 4.0


@pytest.mark.parametrize("moves", MODELS)
def test_blocked_and_degenerate_cases_under_every_model(moves: str) -> None:
    grid = np.zeros((4, 5), dtype=bool)
    grid[2, 3] = True
    assert np.isinf(distances(grid, (2, 3), moves)).all()
    assert shortest_cost(grid, (2, 3), (0, 0), moves) is None
    assert shortest_cost(grid, (0, 0), (2, 3), moves) is None
    assert np.isinf(distances(grid, (0, 0), moves)[2, 3])
    assert shortest_cost(grid, (1, 1), (1, 1), moves) == 0.0
    one = np.zeros((1, 1), dtype=bool)
    np.testing.assert_array_equal(distances(one, (0, 0), moves), [[0.0]])
    assert np.isinf(distances(np.ones((3, 3), dtype=bool), (1, 1), moves)).all()
    row = np.zeros((1, 7), dtype=bool)
    np.testing.assert_array_equal(distances(row, (0, 2), moves)[0], [2, 1, 0, 1, 2, 3, 4])


@pytest.mark.parametrize("moves", MODELS)
def test_non_contiguous_grids_and_bad_cells_under_every_model(moves: str) -> None:
    rng = np.random.default_rng(3)
    base = rng.random((40, 30)) < 0.25
    view = base[::2, ::-1]
    np.testing.assert_allclose(
        distances(view, (3, 4), moves),
        reference_distances(np.ascontiguousarray(view), (3, 4), moves),
        rtol=0,
        atol=1e-9,
    )
    grid = np.zeros((5, 7), dtype=bool)
    with pytest.raises(ValueError, match="outside"):
        distances(grid, (5, 0), moves)
    with pytest.raises(ValueError, match="outside"):
        shortest_cost(grid, (0, 0), (0, 7), moves)


def test_an_unknown_model_is_refused() -> None:
    grid = np.zeros((2, 2), dtype=bool)
    with pytest.raises(GridbenchError, match="not a movement model"):
        distances(grid, (0, 0), "hex")
    with pytest.raises(GridbenchError, match="not a movement model"):
        shortest_cost(grid, (0, 0), (1, 1), "8")
    assert shortest_cost(grid, (0, 0), (1, 1), 4) == 2.0  # 4 may be given as an int


@pytest.mark.parametrize("moves", ["octile", "moore"])
def test_large_maps_with_long_frontiers(moves: str) -> None:
    """The compiled searches size their queues from the map: a 200x300 map with rooms and a
    serpentine corridor (long, thin fronts) against the reference."""
    grid = np.zeros((200, 300), dtype=bool)
    for r in range(4, 200, 8):
        grid[r, (r // 8) % 2 : 300 - 1 + (r // 8) % 2] = True  # walls, gap alternating sides
    rng = np.random.default_rng(7)
    grid |= rng.random(grid.shape) < 0.1
    goal = (0, 0)
    grid[goal] = False
    np.testing.assert_allclose(
        distances(grid, goal, moves), reference_distances(grid, goal, moves), rtol=0, atol=1e-9
    )
