"""The BFS oracle against scipy.sparse.csgraph and a vectorised numpy wavefront on 512x512.

Every contender must return the oracle's distances. ``extra_info`` carries cells/s: grid cells
(``cells_per_s``) and reached cells (``reached_cells_per_s``) per second of one distance field.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from gridbench.oracle import bfs_distances, reference_bfs_distances

SIZE = 512
DENSITY = 0.2
GROUP = f"oracle-{SIZE}x{SIZE}"


@pytest.fixture(scope="module")
def field() -> tuple[np.ndarray, tuple[int, int], np.ndarray]:
    """A 512x512 map with 20% random obstacles, a free goal at its centre, and the distances."""
    rng = np.random.default_rng(2024)
    grid = rng.random((SIZE, SIZE)) < DENSITY
    goal = (SIZE // 2, SIZE // 2)
    grid[goal] = False
    expected = reference_bfs_distances(grid, goal)
    # At 20% obstacles nearly all free cells form one component; a stuck goal would time nothing.
    assert (expected >= 0).sum() > 0.7 * grid.size
    return grid, goal, expected


def _record(benchmark: Any, dist: np.ndarray, expected: np.ndarray, method: str) -> None:
    """Check ``dist`` against the oracle and store cells/s in ``extra_info``."""
    np.testing.assert_array_equal(dist, expected)
    reached = int((expected >= 0).sum())
    benchmark.extra_info.update(method=method, cells=int(expected.size), reached_cells=reached)
    if benchmark.stats:
        mean = benchmark.stats.stats.mean
        benchmark.extra_info["cells_per_s"] = expected.size / mean
        benchmark.extra_info["reached_cells_per_s"] = reached / mean


def test_oracle_numba(
    benchmark: Any, field: tuple[np.ndarray, tuple[int, int], np.ndarray]
) -> None:
    grid, goal, expected = field
    benchmark.group = GROUP
    dist = benchmark.pedantic(bfs_distances, args=(grid, goal), rounds=100, warmup_rounds=2)
    _record(benchmark, dist, expected, "numba flat-queue BFS (gridbench.oracle)")


def _free_cell_graph(sparse: Any, grid: np.ndarray) -> Any:
    """The 4-connected graph of free cells as a symmetric CSR matrix over flat cell indices."""
    index = np.arange(grid.size).reshape(grid.shape)
    free = ~grid
    right = free[:, :-1] & free[:, 1:]
    down = free[:-1, :] & free[1:, :]
    tails = np.concatenate((index[:, :-1][right], index[:-1, :][down]))
    heads = np.concatenate((index[:, 1:][right], index[1:, :][down]))
    rows = np.concatenate((tails, heads))
    cols = np.concatenate((heads, tails))
    ones = np.ones(rows.size, dtype=np.int8)
    return sparse.csr_matrix((ones, (rows, cols)), shape=(grid.size, grid.size))


def _scipy_distances(
    csgraph: Any, graph: Any, grid: np.ndarray, goal: tuple[int, int]
) -> np.ndarray:
    """Unweighted single-source shortest paths from ``goal``, shaped and coded like the oracle."""
    source = goal[0] * grid.shape[1] + goal[1]
    dist = csgraph.shortest_path(graph, method="D", unweighted=True, indices=source)
    return np.where(np.isinf(dist), -1, dist).astype(np.int32).reshape(grid.shape)


def test_scipy_csgraph(
    benchmark: Any, field: tuple[np.ndarray, tuple[int, int], np.ndarray]
) -> None:
    sparse = pytest.importorskip("scipy.sparse")
    csgraph = pytest.importorskip("scipy.sparse.csgraph")
    grid, goal, expected = field
    graph = _free_cell_graph(sparse, grid)
    benchmark.group = GROUP
    dist = benchmark.pedantic(
        _scipy_distances, args=(csgraph, graph, grid, goal), rounds=20, warmup_rounds=1
    )
    _record(benchmark, dist, expected, "scipy.sparse.csgraph.shortest_path, graph prebuilt")


def test_scipy_csgraph_with_graph_build(
    benchmark: Any, field: tuple[np.ndarray, tuple[int, int], np.ndarray]
) -> None:
    sparse = pytest.importorskip("scipy.sparse")
    csgraph = pytest.importorskip("scipy.sparse.csgraph")
    grid, goal, expected = field

    def build_and_search() -> np.ndarray:
        return _scipy_distances(csgraph, _free_cell_graph(sparse, grid), grid, goal)

    benchmark.group = GROUP
    dist = benchmark.pedantic(build_and_search, rounds=10, warmup_rounds=1)
    _record(benchmark, dist, expected, "scipy.sparse.csgraph.shortest_path, graph built each time")


def wavefront_distances(grid: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """BFS as whole-array numpy operations: grow the frontier by one step per iteration."""
    dist = np.full(grid.shape, -1, dtype=np.int32)
    if grid[goal]:
        return dist
    unvisited = ~grid
    frontier = np.zeros(grid.shape, dtype=np.bool_)
    frontier[goal] = True
    unvisited[goal] = False
    dist[goal] = 0
    step = 0
    while True:
        grown = np.zeros_like(frontier)
        grown[1:, :] |= frontier[:-1, :]
        grown[:-1, :] |= frontier[1:, :]
        grown[:, 1:] |= frontier[:, :-1]
        grown[:, :-1] |= frontier[:, 1:]
        grown &= unvisited
        if not grown.any():
            return dist
        step += 1
        dist[grown] = step
        unvisited &= ~grown
        frontier = grown


def test_numpy_wavefront(
    benchmark: Any, field: tuple[np.ndarray, tuple[int, int], np.ndarray]
) -> None:
    grid, goal, expected = field
    benchmark.group = GROUP
    dist = benchmark.pedantic(wavefront_distances, args=(grid, goal), rounds=5, warmup_rounds=0)
    _record(benchmark, dist, expected, "vectorised numpy wavefront")
