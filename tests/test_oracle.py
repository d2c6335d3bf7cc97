"""The compiled BFS oracle agrees with the plain-Python reference on every kind of grid."""

from __future__ import annotations

import numpy as np
import pytest

from gridbench.oracle import bfs_distances, reference_bfs_distances, shortest_path_length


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
