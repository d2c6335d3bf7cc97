"""BFS ground truth on 4-connected grids: the optimum every planner is measured against.

Compiled with numba (measured against scipy.sparse.csgraph and a vectorised numpy wavefront in
``tests/benchmarks/test_bench_oracle.py``; numba's flat-queue BFS is the fastest of the three and
needs no graph construction). ``reference_bfs_distances`` is the small pure-Python version the
tests check the compiled one against.
"""

from __future__ import annotations

from collections import deque

import numba
import numpy as np

from gridbench.api import MOVES, Cell


@numba.njit(cache=True, nogil=True)
def _bfs(blocked: np.ndarray, source: int, target: int) -> np.ndarray:
    """Distances from ``source`` over the flat ``blocked`` grid; stops early at ``target`` >= 0."""
    height, width = blocked.shape
    n = height * width
    flat = blocked.ravel()
    dist = np.full(n, -1, dtype=np.int32)
    if flat[source]:
        return dist.reshape(height, width)
    queue = np.empty(n, dtype=np.int32)
    dist[source] = 0
    queue[0] = source
    head = 0
    tail = 1
    while head < tail:
        cell = queue[head]
        head += 1
        if cell == target:
            break
        d = dist[cell] + 1
        r = cell // width
        c = cell - r * width
        if r > 0:
            nb = cell - width
            if dist[nb] < 0 and not flat[nb]:
                dist[nb] = d
                queue[tail] = nb
                tail += 1
        if r < height - 1:
            nb = cell + width
            if dist[nb] < 0 and not flat[nb]:
                dist[nb] = d
                queue[tail] = nb
                tail += 1
        if c > 0:
            nb = cell - 1
            if dist[nb] < 0 and not flat[nb]:
                dist[nb] = d
                queue[tail] = nb
                tail += 1
        if c < width - 1:
            nb = cell + 1
            if dist[nb] < 0 and not flat[nb]:
                dist[nb] = d
                queue[tail] = nb
                tail += 1
    return dist.reshape(height, width)


def _check(grid: np.ndarray, cell: Cell, name: str) -> tuple[np.ndarray, int]:
    grid = np.ascontiguousarray(grid, dtype=np.bool_)
    if grid.ndim != 2:
        raise ValueError(f"grid must be 2-D, got shape {grid.shape}")
    r, c = int(cell[0]), int(cell[1])
    if not (0 <= r < grid.shape[0] and 0 <= c < grid.shape[1]):
        raise ValueError(f"{name} {cell} is outside the {grid.shape[0]}x{grid.shape[1]} grid")
    return grid, r * grid.shape[1] + c


def bfs_distances(grid: np.ndarray, goal: Cell) -> np.ndarray:
    """4-connected step distance from every cell to ``goal``; -1 where unreachable or blocked."""
    grid, source = _check(grid, goal, "goal")
    return _bfs(grid, source, -1)


def shortest_path_length(grid: np.ndarray, start: Cell, goal: Cell) -> int | None:
    """Number of moves on a shortest 4-connected path, or None when there is none."""
    grid, source = _check(grid, start, "start")
    _, target = _check(grid, goal, "goal")
    if grid.ravel()[target]:
        return None
    d = int(_bfs(grid, source, target).ravel()[target])
    return d if d >= 0 else None


def reference_bfs_distances(grid: np.ndarray, goal: Cell) -> np.ndarray:
    """Plain-Python BFS, the reference the compiled version is tested against."""
    height, width = grid.shape
    dist = np.full((height, width), -1, dtype=np.int32)
    if grid[goal]:
        return dist
    dist[goal] = 0
    queue = deque([tuple(goal)])
    while queue:
        r, c = queue.popleft()
        for dr, dc in MOVES:
            nr, nc = r + dr, c + dc
            if 0 <= nr < height and 0 <= nc < width and not grid[nr, nc] and dist[nr, nc] < 0:
                dist[nr, nc] = dist[r, c] + 1
                queue.append((nr, nc))
    return dist
