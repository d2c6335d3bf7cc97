"""A* and breadth-first search on 4-connected grids, compiled with numba (optimal baselines).

Both searches keep every piece of state in arrays allocated inside one call, so ``plan()`` is
re-entrant and thread-safe (the compiled kernels release the GIL). A* uses the Manhattan
heuristic, which is consistent on a 4-connected unit-cost grid: a node is never improved after it
is closed, so each node is expanded at most once and the first time the goal is popped its path is
optimal. Ties on f go to the larger g (the node closer to the goal), which on open maps walks
straight to the goal instead of expanding the whole f-plateau.

``expansions`` counts nodes taken off the open list (A*) or queue (BFS) whose neighbours were
generated; the goal itself is not expanded, so ``start == goal`` costs zero expansions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from gridbench.api import Budget, PlanResult, Problem, parse_config

# The moves of gridbench.api.MOVES as two tuples, which numba freezes into constants.
_DROW = (-1, 1, 0, 0)
_DCOL = (0, 0, -1, 1)

# A node limit no grid that fits in memory can reach; stands for "no limit" inside the kernels.
_NO_LIMIT = np.iinfo(np.int64).max


@dataclass(frozen=True)
class SearchConfig:
    """Settings of the A* and BFS planners (the registry's ``**config``)."""

    max_expansions: int | None = None
    """Give up (path None) after expanding this many nodes; None means search until done."""

    def __post_init__(self) -> None:
        if self.max_expansions is not None and self.max_expansions < 0:
            raise ValueError(
                f"config key 'max_expansions' must be a non-negative integer or null, "
                f"got {self.max_expansions!r}"
            )


@numba.njit(cache=True, nogil=True)
def _heap_push(keys: np.ndarray, cells: np.ndarray, size: int, key: int, cell: int) -> int:
    """Push ``cell`` with priority ``key`` onto the min-heap of ``size`` items; new size."""
    i = size
    while i > 0:
        up = (i - 1) >> 1
        if keys[up] <= key:
            break
        keys[i] = keys[up]
        cells[i] = cells[up]
        i = up
    keys[i] = key
    cells[i] = cell
    return size + 1


@numba.njit(cache=True, nogil=True)
def _heap_pop(keys: np.ndarray, cells: np.ndarray, size: int) -> tuple[int, int]:
    """Remove the smallest item of the min-heap of ``size`` items; (its cell, new size)."""
    top = cells[0]
    size -= 1
    key = keys[size]
    cell = cells[size]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and keys[child + 1] < keys[child]:
            child += 1
        if keys[child] >= key:
            break
        keys[i] = keys[child]
        cells[i] = cells[child]
        i = child
    keys[i] = key
    cells[i] = cell
    return top, size


@numba.njit(cache=True, nogil=True)
def _trace(parent: np.ndarray, width: int, goal: int, length: int) -> np.ndarray:
    """The ``length`` cells ending at ``goal``, following ``parent``, as a (length, 2) array."""
    path = np.empty((length, 2), dtype=np.int64)
    cell = goal
    for i in range(length - 1, -1, -1):
        r = cell // width
        path[i, 0] = r
        path[i, 1] = cell - r * width
        cell = parent[cell]
    return path


@numba.njit(cache=True, nogil=True)
def _astar(
    blocked: np.ndarray, start: int, goal: int, max_expansions: int
) -> tuple[np.ndarray, int]:
    """A* from flat index ``start`` to ``goal``; (path as (k, 2) rows/cols or empty, expansions)."""
    height, width = blocked.shape
    n = height * width
    flat = blocked.ravel()
    g = np.full(n, -1, dtype=np.int32)
    parent = np.empty(n, dtype=np.int32)
    closed = np.zeros(n, dtype=np.bool_)
    # Lazy deletion: a node is pushed again when its g improves. Every push comes from expanding
    # one of its at most four neighbours, and each node is expanded once, so 4n + 1 slots suffice.
    keys = np.empty(4 * n + 1, dtype=np.int64)
    cells = np.empty(4 * n + 1, dtype=np.int32)
    # key = f * scale - g with scale > any g: orders by f, then by larger g.
    scale = n + 1
    goal_r = goal // width
    goal_c = goal - goal_r * width
    expansions = 0
    if flat[start] or flat[goal]:
        return np.empty((0, 2), dtype=np.int64), expansions
    start_r = start // width
    h0 = abs(start_r - goal_r) + abs(start - start_r * width - goal_c)
    g[start] = 0
    parent[start] = start
    size = _heap_push(keys, cells, 0, h0 * scale, start)
    while size > 0:
        cell, size = _heap_pop(keys, cells, size)
        if closed[cell]:
            continue
        if cell == goal:
            return _trace(parent, width, goal, g[goal] + 1), expansions
        if expansions >= max_expansions:
            break
        closed[cell] = True
        expansions += 1
        g_next = g[cell] + 1
        r = cell // width
        c = cell - r * width
        for k in range(4):
            nr = r + _DROW[k]
            nc = c + _DCOL[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width:
                continue
            nb = nr * width + nc
            if flat[nb] or closed[nb]:
                continue
            if g[nb] < 0 or g_next < g[nb]:
                g[nb] = g_next
                parent[nb] = cell
                f = g_next + abs(nr - goal_r) + abs(nc - goal_c)
                size = _heap_push(keys, cells, size, f * scale - g_next, nb)
    return np.empty((0, 2), dtype=np.int64), expansions


@numba.njit(cache=True, nogil=True)
def _bfs_path(
    blocked: np.ndarray, start: int, goal: int, max_expansions: int
) -> tuple[np.ndarray, int]:
    """Breadth-first search from ``start`` to ``goal``; same return value as ``_astar``."""
    height, width = blocked.shape
    n = height * width
    flat = blocked.ravel()
    dist = np.full(n, -1, dtype=np.int32)
    parent = np.empty(n, dtype=np.int32)
    queue = np.empty(n, dtype=np.int32)
    expansions = 0
    if flat[start] or flat[goal]:
        return np.empty((0, 2), dtype=np.int64), expansions
    dist[start] = 0
    parent[start] = start
    queue[0] = start
    head = 0
    tail = 1
    while head < tail:
        cell = queue[head]
        head += 1
        if cell == goal:
            return _trace(parent, width, goal, dist[goal] + 1), expansions
        if expansions >= max_expansions:
            break
        expansions += 1
        d = dist[cell] + 1
        r = cell // width
        c = cell - r * width
        for k in range(4):
            nr = r + _DROW[k]
            nc = c + _DCOL[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width:
                continue
            nb = nr * width + nc
            if dist[nb] < 0 and not flat[nb]:
                dist[nb] = d
                parent[nb] = cell
                queue[tail] = nb
                tail += 1
    return np.empty((0, 2), dtype=np.int64), expansions


def _flat_query(problem: Problem) -> tuple[np.ndarray, int, int]:
    """The problem's grid as a C-contiguous bool array and its start and goal as flat indices."""
    grid = np.ascontiguousarray(problem.grid, dtype=np.bool_)
    height, width = grid.shape
    for name, (r, c) in (("start", problem.start), ("goal", problem.goal)):
        if not (0 <= r < height and 0 <= c < width):
            raise ValueError(f"{name} {(r, c)} is outside the {height}x{width} grid")
    start = problem.start[0] * width + problem.start[1]
    goal = problem.goal[0] * width + problem.goal[1]
    return grid, start, goal


def _result(path: np.ndarray, expansions: int, limit: int | None) -> PlanResult:
    if len(path):
        return PlanResult(path=[(r, c) for r, c in path.tolist()], expansions=int(expansions))
    if limit is not None and expansions >= limit:
        failure = f"gave up after max_expansions={limit}"
    else:
        failure = "the goal is unreachable from the start"
    return PlanResult(path=None, expansions=int(expansions), failure=failure)


class AStar:
    """Optimal A* with the Manhattan heuristic; ties on f broken toward larger g."""

    def __init__(self, config: SearchConfig | None = None) -> None:
        self.config = config or SearchConfig()

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        """A shortest path from ``problem.start`` to ``problem.goal``, or None if there is none.

        A* is deterministic, so ``rng`` is unused; the runner enforces ``budget.time_s``.
        """
        grid, start, goal = _flat_query(problem)
        limit = self.config.max_expansions
        path, expansions = _astar(grid, start, goal, _NO_LIMIT if limit is None else limit)
        return _result(path, expansions, limit)


class BFS:
    """Breadth-first search: a shortest path, expanding cells in order of distance from start."""

    def __init__(self, config: SearchConfig | None = None) -> None:
        self.config = config or SearchConfig()

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        """A shortest path from ``problem.start`` to ``problem.goal``, or None if there is none.

        BFS is deterministic, so ``rng`` is unused; the runner enforces ``budget.time_s``.
        """
        grid, start, goal = _flat_query(problem)
        limit = self.config.max_expansions
        path, expansions = _bfs_path(grid, start, goal, _NO_LIMIT if limit is None else limit)
        return _result(path, expansions, limit)


def _warmed_up(planner: AStar | BFS) -> AStar | BFS:
    """Load the compiled kernels now, so that the first timed ``plan()`` does not pay for it."""
    tiny = Problem(np.zeros((2, 2), dtype=bool), (0, 0), (1, 1))
    planner.plan(tiny, Budget(), np.random.default_rng(0))
    return planner


def make(**config: object) -> AStar:
    """A* (Manhattan heuristic, optimal, compiled); config: max_expansions."""
    return _warmed_up(AStar(parse_config(SearchConfig, config, "astar")))


def make_bfs(**config: object) -> BFS:
    """Breadth-first search (optimal, compiled); config: max_expansions."""
    return _warmed_up(BFS(parse_config(SearchConfig, config, "bfs")))
