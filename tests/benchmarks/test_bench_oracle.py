"""The oracle against scipy.sparse.csgraph and a vectorised numpy wavefront on 512x512 (BFS), and
under every movement model on 128x128 (``distances``: BFS for ``4`` and ``moore``, the two-queue
Dijkstra for ``octile``) against scipy's Dijkstra and a numba binary-heap Dijkstra (the
alternative the two queues were measured against).

Every contender must return the oracle's distances (the pure-Python references'). ``extra_info``
carries cells/s: grid cells (``cells_per_s``) and reached cells (``reached_cells_per_s``) per
second of one distance field. A round computes one distance field (the groups say
``per-distance-field``); under ``4`` scipy's Dijkstra is unweighted, as under ``moore``.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import pytest

from gridbench.moves import STEPS, reference_distances
from gridbench.oracle import _padded, _unpadded, bfs_distances, distances, reference_bfs_distances

SIZE = 512
DENSITY = 0.2
GROUP = f"oracle-{SIZE}x{SIZE}-per-distance-field"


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


# --- every movement model on 128x128 ------------------------------------------------------------

MODEL_SIZE = 128


@pytest.fixture(scope="module")
def model_fields() -> dict[str, tuple[np.ndarray, tuple[int, int], np.ndarray]]:
    """A 128x128 map with 20% random obstacles, its centre goal, and each model's reference
    distances (gridbench.moves.reference_distances)."""
    rng = np.random.default_rng(2025)
    grid = rng.random((MODEL_SIZE, MODEL_SIZE)) < DENSITY
    goal = (MODEL_SIZE // 2, MODEL_SIZE // 2)
    grid[goal] = False
    out = {}
    for moves in ("4", "octile", "moore"):
        expected = reference_distances(grid, goal, moves)
        assert np.isfinite(expected).sum() > 0.7 * grid.size
        out[moves] = (grid, goal, expected)
    return out


def _model_group(moves: str) -> str:
    """The group of one movement model's 128x128 distance field: a round computes one field."""
    return f"oracle-{moves}-{MODEL_SIZE}x{MODEL_SIZE}-per-distance-field"


def _record_model(benchmark: Any, dist: np.ndarray, expected: np.ndarray, method: str) -> None:
    np.testing.assert_array_equal(np.isinf(dist), np.isinf(expected))
    np.testing.assert_allclose(dist, expected, rtol=0, atol=1e-9)
    reached = int(np.isfinite(expected).sum())
    benchmark.extra_info.update(method=method, cells=int(expected.size), reached_cells=reached)
    if benchmark.stats:
        mean = benchmark.stats.stats.mean
        benchmark.extra_info["ms_per_query"] = mean * 1e3
        benchmark.extra_info["cells_per_s"] = expected.size / mean
        benchmark.extra_info["reached_cells_per_s"] = reached / mean


@pytest.mark.parametrize("moves", ["4", "octile", "moore"])
def test_oracle_distances(benchmark: Any, model_fields: dict, moves: str) -> None:
    grid, goal, expected = model_fields[moves]
    benchmark.group = _model_group(moves)
    dist = benchmark.pedantic(distances, args=(grid, goal, moves), rounds=200, warmup_rounds=3)
    kind = "two-queue Dijkstra" if moves == "octile" else "flat-queue BFS"
    _record_model(benchmark, dist, expected, f"numba {kind} (gridbench.oracle.distances)")


@numba.njit(cache=False, nogil=True)
def heap_octile(blocked: np.ndarray, source: int) -> np.ndarray:
    """octile Dijkstra with a binary heap (lazy deletion) on the padded grid: the alternative
    to the oracle's two FIFO queues."""
    height, width = blocked.shape
    w2 = width + 2
    passable = ~_padded(blocked)
    open_ = passable.copy()
    dist = np.full(passable.size, np.inf)
    s = (source // width + 1) * w2 + source % width + 1
    if not passable[s]:
        return _unpadded(dist, height, width)
    keys = np.empty(8 * passable.size + 1)
    cells = np.empty(8 * passable.size + 1, dtype=np.int64)
    offsets = np.array([-w2, w2, -1, 1, -w2 - 1, -w2 + 1, w2 - 1, w2 + 1])
    side_row = np.array([0, 0, 0, 0, -w2, -w2, w2, w2])
    side_col = np.array([0, 0, 0, 0, -1, 1, -1, 1])
    dist[s] = 0.0
    keys[0] = 0.0
    cells[0] = s
    size = 1
    while size:
        key = keys[0]
        cell = cells[0]
        size -= 1
        if size:  # sift the last entry down from the root
            last_key, last_cell = keys[size], cells[size]
            i = 0
            while True:
                child = 2 * i + 1
                if child >= size:
                    break
                if child + 1 < size and keys[child + 1] < keys[child]:
                    child += 1
                if keys[child] >= last_key:
                    break
                keys[i], cells[i] = keys[child], cells[child]
                i = child
            keys[i], cells[i] = last_key, last_cell
        if not open_[cell]:
            continue
        open_[cell] = False
        for k in range(8):
            nb = cell + offsets[k]
            if k >= 4:
                if not (passable[cell + side_row[k]] and passable[cell + side_col[k]]):
                    continue
                d = key + math.sqrt(2.0)
            else:
                d = key + 1.0
            if open_[nb] and d < dist[nb]:
                dist[nb] = d
                i = size
                size += 1
                while i > 0:  # sift up
                    parent = (i - 1) // 2
                    if keys[parent] <= d:
                        break
                    keys[i], cells[i] = keys[parent], cells[parent]
                    i = parent
                keys[i], cells[i] = d, nb
    return _unpadded(dist, height, width)


def test_numba_heap_dijkstra_octile(benchmark: Any, model_fields: dict) -> None:
    grid, goal, expected = model_fields["octile"]
    source = goal[0] * grid.shape[1] + goal[1]
    heap_octile(grid, source)  # compile outside the timing
    benchmark.group = _model_group("octile")
    dist = benchmark.pedantic(heap_octile, args=(grid, source), rounds=200, warmup_rounds=3)
    _record_model(benchmark, dist, expected, "numba binary-heap Dijkstra")


def _model_graph(sparse: Any, grid: np.ndarray, moves: str) -> Any:
    """The graph of legal steps under ``moves`` between free cells, as a CSR matrix of costs."""
    height, width = grid.shape
    index = np.arange(grid.size).reshape(grid.shape)
    free = ~grid
    tails, heads, costs = [], [], []
    for dr, dc in STEPS[moves]:
        r0, r1 = max(0, -dr), height - max(0, dr)
        c0, c1 = max(0, -dc), width - max(0, dc)
        ok = free[r0:r1, c0:c1] & free[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        if dr and dc and moves == "octile":
            ok &= free[r0 + dr : r1 + dr, c0:c1] & free[r0:r1, c0 + dc : c1 + dc]
        tails.append(index[r0:r1, c0:c1][ok])
        heads.append(index[r0 + dr : r1 + dr, c0 + dc : c1 + dc][ok])
        cost = math.sqrt(2.0) if dr and dc and moves == "octile" else 1.0
        costs.append(np.full(int(ok.sum()), cost))
    rows, cols, data = np.concatenate(tails), np.concatenate(heads), np.concatenate(costs)
    return sparse.csr_matrix((data, (rows, cols)), shape=(grid.size, grid.size))


@pytest.mark.parametrize("moves", ["4", "octile", "moore"])
def test_scipy_csgraph_dijkstra(benchmark: Any, model_fields: dict, moves: str) -> None:
    sparse = pytest.importorskip("scipy.sparse")
    csgraph = pytest.importorskip("scipy.sparse.csgraph")
    grid, goal, expected = model_fields[moves]
    graph = _model_graph(sparse, grid, moves)
    source = goal[0] * grid.shape[1] + goal[1]

    def search() -> np.ndarray:
        dist = csgraph.dijkstra(graph, indices=source, unweighted=moves != "octile")
        return dist.reshape(grid.shape)

    benchmark.group = _model_group(moves)
    dist = benchmark.pedantic(search, rounds=50, warmup_rounds=1)
    _record_model(benchmark, dist, expected, "scipy.sparse.csgraph.dijkstra, graph prebuilt")
