"""A* and uninformed optimal search on grids under every movement model, compiled with numba.

The movement model is ``Problem.moves`` (``gridbench.moves``): ``"4"``, ``"octile"`` or
``"moore"``. ``astar`` is A* with the model's heuristic (Manhattan, octile distance, Chebyshev),
each admissible and consistent: a node is never improved after it is closed, so each node is
expanded at most once and the first time the goal is popped its path is optimal. Ties on f go to
the larger g (the node closer to the goal), which on open maps walks straight to the goal instead
of expanding the whole f-plateau. ``bfs`` is the uninformed optimal search: breadth-first search
where every step costs 1 (``"4"``, ``"moore"``), Dijkstra's algorithm for ``"octile"``.

Octile costs are kept exact: a cost is a pair of step counts (``axis``, ``diag``) standing for
``axis + diag * sqrt(2)``, and is compared through the float ``axis + diag * SQRT2``. Equal pairs
give equal floats; since sqrt(2) is irrational, two different pairs of costs below F differ by at
least 1 / (2F), far more than the rounding error of a few ulp(F) for every F below 10^7 (ten
million steps, beyond any path on a benchmark map). So every comparison (open list, improvement,
tie on f) is the exact comparison of the real costs.

Both searches keep every piece of state in arrays allocated inside one call, so ``plan()`` is
re-entrant and thread-safe (the compiled kernels release the GIL). ``expansions`` counts nodes
taken off the open list (A*, Dijkstra) or queue (BFS) whose neighbours were generated; the goal
itself is not expanded, so ``start == goal`` costs zero expansions.

A* under ``octile`` is jump point search (Harabor & Grastien 2011, without corner cutting), with
the two improvements of Harabor & Grastien 2014 that need no preprocessing: straight runs scan
the grid as 64-cell words of bits, and the cells of a diagonal run never enter the open list
(the jump points its straight runs find are successors of the node it started from). Only jump
points enter its open list, so its ``expansions`` count the jump points taken off it (the start
included, the goal not), and its path is expanded back into unit steps. It finds an optimal path
like plain A*, expanding far fewer nodes; its open list is a radix heap on exact f, where ties
on f go to the entry pushed last. Dijkstra (``bfs`` under ``octile``) stays a cell-by-cell
search. Every per-map structure (the bit lines) is built inside the call, and timed with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numba.cpython.unsafe.numbers import leading_zeros, trailing_zeros

from gridbench import moves as movement
from gridbench.api import Budget, PlanResult, Problem, parse_config

# The moves of gridbench.api.MOVES as two tuples, which numba freezes into constants.
_DROW = (-1, 1, 0, 0)
_DCOL = (0, 0, -1, 1)
# The steps of the 8-connected models (gridbench.moves.STEPS): the four above, then diagonals.
_DROW8 = tuple(dr for dr, _ in movement.STEPS["octile"])
_DCOL8 = tuple(dc for _, dc in movement.STEPS["octile"])
_SQRT2 = movement.SQRT2

# A node limit no grid that fits in memory can reach; stands for "no limit" inside the kernels.
_NO_LIMIT = np.iinfo(np.int64).max
# The kernels index their arrays through _u(i): numba wraps a negative signed index around (a
# compare and a select per access) but uses an unsigned one as it is. Every such index is
# non-negative; the casts took 10-18% off the searches' times on 128x128 maps.
_u = np.uint64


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
        if keys[_u(up)] <= key:
            break
        keys[_u(i)] = keys[_u(up)]
        cells[_u(i)] = cells[_u(up)]
        i = up
    keys[_u(i)] = key
    cells[_u(i)] = cell
    return size + 1


@numba.njit(cache=True, nogil=True)
def _heap_pop(keys: np.ndarray, cells: np.ndarray, size: int) -> tuple[int, int]:
    """Remove the smallest item of the min-heap of ``size`` items; (its cell, new size)."""
    top = cells[0]
    size -= 1
    key = keys[_u(size)]
    cell = cells[_u(size)]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and keys[_u(child + 1)] < keys[_u(child)]:
            child += 1
        if keys[_u(child)] >= key:
            break
        keys[_u(i)] = keys[_u(child)]
        cells[_u(i)] = cells[_u(child)]
        i = child
    keys[_u(i)] = key
    cells[_u(i)] = cell
    return top, size


@numba.njit(cache=True, nogil=True)
def _trace(parent: np.ndarray, width: int, goal: int, length: int) -> np.ndarray:
    """The ``length`` cells ending at ``goal``, following ``parent``, as a (length, 2) array."""
    path = np.empty((length, 2), dtype=np.int64)
    cell = goal
    for i in range(length - 1, -1, -1):
        r = cell // width
        path[_u(i), 0] = r
        path[_u(i), 1] = cell - r * width
        cell = parent[_u(cell)]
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
    if flat[_u(start)] or flat[_u(goal)]:
        return np.empty((0, 2), dtype=np.int64), expansions
    start_r = start // width
    h0 = abs(start_r - goal_r) + abs(start - start_r * width - goal_c)
    g[_u(start)] = 0
    parent[_u(start)] = start
    size = _heap_push(keys, cells, 0, h0 * scale, start)
    while size > 0:
        cell, size = _heap_pop(keys, cells, size)
        if closed[_u(cell)]:
            continue
        if cell == goal:
            return _trace(parent, width, goal, g[_u(goal)] + 1), expansions
        if expansions >= max_expansions:
            break
        closed[_u(cell)] = True
        expansions += 1
        g_next = g[_u(cell)] + 1
        r = cell // width
        c = cell - r * width
        for k in range(4):
            nr = r + _DROW[k]
            nc = c + _DCOL[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width:
                continue
            nb = nr * width + nc
            if flat[_u(nb)] or closed[_u(nb)]:
                continue
            if g[_u(nb)] < 0 or g_next < g[_u(nb)]:
                g[_u(nb)] = g_next
                parent[_u(nb)] = cell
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
    if flat[_u(start)] or flat[_u(goal)]:
        return np.empty((0, 2), dtype=np.int64), expansions
    dist[_u(start)] = 0
    parent[_u(start)] = start
    queue[0] = start
    head = 0
    tail = 1
    while head < tail:
        cell = queue[_u(head)]
        head += 1
        if cell == goal:
            return _trace(parent, width, goal, dist[_u(goal)] + 1), expansions
        if expansions >= max_expansions:
            break
        expansions += 1
        d = dist[_u(cell)] + 1
        r = cell // width
        c = cell - r * width
        for k in range(4):
            nr = r + _DROW[k]
            nc = c + _DCOL[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width:
                continue
            nb = nr * width + nc
            if dist[_u(nb)] < 0 and not flat[_u(nb)]:
                dist[_u(nb)] = d
                parent[_u(nb)] = cell
                queue[_u(tail)] = nb
                tail += 1
    return np.empty((0, 2), dtype=np.int64), expansions


@numba.njit(cache=True, nogil=True)
def _heap2_push(
    keys: np.ndarray,
    ties: np.ndarray,
    cells: np.ndarray,
    size: int,
    key: float,
    tie: float,
    cell: int,
) -> int:
    """``_heap_push`` for a min-heap ordered by (``key``, ``tie``)."""
    i = size
    while i > 0:
        up = (i - 1) >> 1
        if keys[_u(up)] < key or (keys[_u(up)] == key and ties[_u(up)] <= tie):
            break
        keys[_u(i)] = keys[_u(up)]
        ties[_u(i)] = ties[_u(up)]
        cells[_u(i)] = cells[_u(up)]
        i = up
    keys[_u(i)] = key
    ties[_u(i)] = tie
    cells[_u(i)] = cell
    return size + 1


@numba.njit(cache=True, nogil=True)
def _heap2_pop(keys: np.ndarray, ties: np.ndarray, cells: np.ndarray, size: int) -> tuple[int, int]:
    """``_heap_pop`` for a min-heap ordered by (key, tie)."""
    top = cells[0]
    size -= 1
    key = keys[_u(size)]
    tie = ties[_u(size)]
    cell = cells[_u(size)]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        right = child + 1
        if right < size and (
            keys[_u(right)] < keys[_u(child)]
            or (keys[_u(right)] == keys[_u(child)] and ties[_u(right)] < ties[_u(child)])
        ):
            child = right
        if keys[_u(child)] > key or (keys[_u(child)] == key and ties[_u(child)] >= tie):
            break
        keys[_u(i)] = keys[_u(child)]
        ties[_u(i)] = ties[_u(child)]
        cells[_u(i)] = cells[_u(child)]
        i = child
    keys[_u(i)] = key
    ties[_u(i)] = tie
    cells[_u(i)] = cell
    return top, size


@numba.njit(cache=True, nogil=True)
def _astar_moore(
    blocked: np.ndarray, start: int, goal: int, max_expansions: int
) -> tuple[np.ndarray, int]:
    """A* under ``moore`` (eight unit steps, corners may be cut) with the Chebyshev heuristic;
    same return value as ``_astar``.

    The open list is a bucket queue, exact and O(1) per operation. A step costs 1 and changes
    the Chebyshev distance by at most 1, so f rises by 0, 1 or 2 along it: every entry's f lies
    in [F, F + 2], F being the f of the node under expansion, and three f-levels (f mod 3)
    suffice. Each level holds one LIFO stack per h, popped smallest h first: ties on f go to the
    larger g = f - h.
    """
    height, width = blocked.shape
    n = height * width
    flat = blocked.ravel()
    g = np.full(n, -1, dtype=np.int32)
    parent = np.empty(n, dtype=np.int32)
    closed = np.zeros(n, dtype=np.bool_)
    side = max(height, width)  # every h is below it
    head = np.full((3, side), -1, dtype=np.int32)  # top entry of each (level, h) stack
    level_size = np.zeros(3, dtype=np.int64)
    level_min_h = np.full(3, side, dtype=np.int64)  # no stack of the level below it is non-empty
    # The entries: a cell and the entry below it on its stack; popped entries are reused. As in
    # _astar, at most eight pushes per expansion plus the start: 8n + 1 entries suffice.
    entry_cell = np.empty(8 * n + 1, dtype=np.int32)
    entry_next = np.empty(8 * n + 1, dtype=np.int32)
    free = -1
    used = 1
    goal_r = goal // width
    goal_c = goal - goal_r * width
    expansions = 0
    if flat[_u(start)] or flat[_u(goal)]:
        return np.empty((0, 2), dtype=np.int64), expansions
    start_r = start // width
    f_now = max(abs(start_r - goal_r), abs(start - start_r * width - goal_c))
    g[_u(start)] = 0
    parent[_u(start)] = start
    entry_cell[0] = start
    entry_next[0] = -1
    head[_u(f_now % 3), _u(f_now)] = 0
    level_size[_u(f_now % 3)] = 1
    level_min_h[_u(f_now % 3)] = f_now
    total = 1
    while total > 0:
        level = f_now % 3
        while level_size[_u(level)] == 0:
            f_now += 1
            level = f_now % 3
        h = level_min_h[_u(level)]
        while head[_u(level), _u(h)] < 0:
            h += 1
        entry = head[_u(level), _u(h)]
        head[_u(level), _u(h)] = entry_next[_u(entry)]
        level_size[_u(level)] -= 1
        level_min_h[_u(level)] = h if level_size[_u(level)] else side
        total -= 1
        cell = entry_cell[_u(entry)]
        entry_next[_u(entry)] = free
        free = entry
        if closed[_u(cell)]:
            continue
        if cell == goal:
            return _trace(parent, width, goal, g[_u(goal)] + 1), expansions
        if expansions >= max_expansions:
            break
        closed[_u(cell)] = True
        expansions += 1
        g_next = g[_u(cell)] + 1
        r = cell // width
        c = cell - r * width
        for k in range(8):
            nr = r + _DROW8[k]
            nc = c + _DCOL8[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width:
                continue
            nb = nr * width + nc
            if flat[_u(nb)] or closed[_u(nb)]:
                continue
            if g[_u(nb)] < 0 or g_next < g[_u(nb)]:
                g[_u(nb)] = g_next
                parent[_u(nb)] = cell
                h = max(abs(nr - goal_r), abs(nc - goal_c))
                level = (g_next + h) % 3
                if free >= 0:
                    entry = free
                    free = entry_next[_u(entry)]
                else:
                    entry = used
                    used += 1
                entry_cell[_u(entry)] = nb
                entry_next[_u(entry)] = head[_u(level), _u(h)]
                head[_u(level), _u(h)] = entry
                level_size[_u(level)] += 1
                if h < level_min_h[_u(level)]:
                    level_min_h[_u(level)] = h
                total += 1
    return np.empty((0, 2), dtype=np.int64), expansions


@numba.njit(cache=True, nogil=True)
def _bfs_moore(
    blocked: np.ndarray, start: int, goal: int, max_expansions: int
) -> tuple[np.ndarray, int]:
    """Breadth-first search under ``moore``; same return value as ``_astar``."""
    height, width = blocked.shape
    n = height * width
    flat = blocked.ravel()
    dist = np.full(n, -1, dtype=np.int32)
    parent = np.empty(n, dtype=np.int32)
    queue = np.empty(n, dtype=np.int32)
    expansions = 0
    if flat[_u(start)] or flat[_u(goal)]:
        return np.empty((0, 2), dtype=np.int64), expansions
    dist[_u(start)] = 0
    parent[_u(start)] = start
    queue[0] = start
    head = 0
    tail = 1
    while head < tail:
        cell = queue[_u(head)]
        head += 1
        if cell == goal:
            return _trace(parent, width, goal, dist[_u(goal)] + 1), expansions
        if expansions >= max_expansions:
            break
        expansions += 1
        d = dist[_u(cell)] + 1
        r = cell // width
        c = cell - r * width
        for k in range(8):
            nr = r + _DROW8[k]
            nc = c + _DCOL8[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width:
                continue
            nb = nr * width + nc
            if dist[_u(nb)] < 0 and not flat[_u(nb)]:
                dist[_u(nb)] = d
                parent[_u(nb)] = cell
                queue[_u(tail)] = nb
                tail += 1
    return np.empty((0, 2), dtype=np.int64), expansions


# Buckets per unit of cost in the octile open list (a power of two: f * it is exact).
_OCTILE_BUCKETS = 16.0


@numba.njit(cache=True, nogil=True)
def _octile_search(
    blocked: np.ndarray, start: int, goal: int, max_expansions: int, informed: bool, capacity: int
) -> tuple[np.ndarray, int]:
    """Under ``octile`` (diagonals cost sqrt(2), no corner cutting): A* with the octile
    heuristic when ``informed``, else Dijkstra's algorithm (h = 0); same return value as
    ``_astar``.

    g is the exact pair (axis, diag) of step counts, cost ``axis + diag * sqrt(2)``, and so is f:
    g plus the octile distance ``(dmax - dmin) + dmin * sqrt(2)`` (see the module docstring).

    The open list is a ring of buckets of width 1 / _OCTILE_BUCKETS, by f. A step raises f by
    at least 0 (the heuristic is consistent; exactly 0 or at least 2 - sqrt(2)) and by at most
    2 * sqrt(2), so every entry lies in [F, F + 2 sqrt(2)], F being the f of the node under
    expansion, and the ring covers that window. Entries of later buckets wait unsorted; those
    of the lowest bucket form a binary heap ordered by (f, h), so the search pops in exact
    (f, larger g) order at the cost of a heap of a few entries.

    The heap and the waiting entries get ``capacity`` slots each; a search that needs more
    returns expansions = -1 (8n + 1 always suffice, as in _astar_moore).
    """
    height, width = blocked.shape
    n = height * width
    flat = blocked.ravel()
    axis = np.full(n, -1, dtype=np.int32)
    diag = np.empty(n, dtype=np.int32)
    parent = np.empty(n, dtype=np.int32)
    closed = np.zeros(n, dtype=np.bool_)
    # The heap of the lowest bucket: f, h, cell.
    heap_f = np.empty(capacity, dtype=np.float64)
    heap_h = np.empty(capacity, dtype=np.float64)
    heap_cell = np.empty(capacity, dtype=np.int32)
    ring = int(2.0 * _SQRT2 * _OCTILE_BUCKETS) + 3
    bucket_head = np.full(ring, -1, dtype=np.int32)
    # The waiting entries, linked per bucket; moved entries are reused.
    wait_f = np.empty(capacity, dtype=np.float64)
    wait_h = np.empty(capacity, dtype=np.float64)
    wait_cell = np.empty(capacity, dtype=np.int32)
    wait_next = np.empty(capacity, dtype=np.int32)
    free = -1
    used = 0
    waiting = 0
    goal_r = goal // width
    goal_c = goal - goal_r * width
    expansions = 0
    if flat[_u(start)] or flat[_u(goal)]:
        return np.empty((0, 2), dtype=np.int64), expansions
    axis[_u(start)] = 0
    diag[_u(start)] = 0
    parent[_u(start)] = start
    h0 = 0.0
    if informed:
        start_r = start // width
        dr = abs(start_r - goal_r)
        dc = abs(start - start_r * width - goal_c)
        lo = min(dr, dc)
        h0 = (max(dr, dc) - lo) + lo * _SQRT2
    bucket = np.int64(h0 * _OCTILE_BUCKETS)
    size = _heap2_push(heap_f, heap_h, heap_cell, 0, h0, h0, start)
    while True:
        while size == 0 and waiting > 0:
            bucket += 1
            slot = bucket % ring
            entry = bucket_head[_u(slot)]
            bucket_head[_u(slot)] = -1
            while entry >= 0:
                if size == capacity:
                    return np.empty((0, 2), dtype=np.int64), -1
                size = _heap2_push(
                    heap_f,
                    heap_h,
                    heap_cell,
                    size,
                    wait_f[_u(entry)],
                    wait_h[_u(entry)],
                    wait_cell[_u(entry)],
                )
                waiting -= 1
                after = wait_next[_u(entry)]
                wait_next[_u(entry)] = free
                free = entry
                entry = after
        if size == 0:
            break
        cell, size = _heap2_pop(heap_f, heap_h, heap_cell, size)
        if closed[_u(cell)]:
            continue
        if cell == goal:
            return _trace(parent, width, goal, axis[_u(goal)] + diag[_u(goal)] + 1), expansions
        if expansions >= max_expansions:
            break
        closed[_u(cell)] = True
        expansions += 1
        a = axis[_u(cell)]
        d = diag[_u(cell)]
        r = cell // width
        c = cell - r * width
        for k in range(8):
            nr = r + _DROW8[k]
            nc = c + _DCOL8[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width:
                continue
            nb = nr * width + nc
            if flat[_u(nb)] or closed[_u(nb)]:
                continue
            na = a + 1
            nd = d
            if k >= 4:
                if flat[_u(nr * width + c)] or flat[_u(r * width + nc)]:
                    continue  # no corner cutting
                na = a
                nd = d + 1
            g_next = na + nd * _SQRT2
            if axis[_u(nb)] < 0 or g_next < axis[_u(nb)] + diag[_u(nb)] * _SQRT2:
                axis[_u(nb)] = na
                diag[_u(nb)] = nd
                parent[_u(nb)] = cell
                h = 0.0
                f = g_next
                if informed:
                    dr = abs(nr - goal_r)
                    dc = abs(nc - goal_c)
                    lo = min(dr, dc)
                    h = (max(dr, dc) - lo) + lo * _SQRT2
                    # f summed as one pair, so that equal f are equal floats.
                    f = (na + max(dr, dc) - lo) + (nd + lo) * _SQRT2
                to = np.int64(f * _OCTILE_BUCKETS)
                if to == bucket:
                    if size == capacity:
                        return np.empty((0, 2), dtype=np.int64), -1
                    size = _heap2_push(heap_f, heap_h, heap_cell, size, f, h, nb)
                    continue
                if free >= 0:
                    entry = free
                    free = wait_next[_u(entry)]
                else:
                    if used == capacity:
                        return np.empty((0, 2), dtype=np.int64), -1
                    entry = used
                    used += 1
                wait_f[_u(entry)] = f
                wait_h[_u(entry)] = h
                wait_cell[_u(entry)] = nb
                slot = to % ring
                wait_next[_u(entry)] = bucket_head[_u(slot)]
                bucket_head[_u(slot)] = entry
                waiting += 1
    return np.empty((0, 2), dtype=np.int64), expansions


# Jump point search under octile (AStar under "octile"). The grid is kept twice, padded with
# blocked cells: a byte per cell for the diagonal steps, and bit lines for the straight runs,
# which a scan crosses 64 cells at a time (the block-based JPS of Harabor & Grastien 2014).
#
# Padded grid: height + 2 rows and width + 2 columns, each rounded up to a multiple of 8, so that
# 8 cells of a row are one int64 and 8 rows of a column one byte of it; grid cell (r, c) is the
# padded cell (r + 1, c + 1), index (r + 1) * stride + c + 1, and every cell outside the grid is
# blocked. Bit lines: for each axis direction d, each padded row (W, E) or column (N, S) is a
# line of 64-cell words in which positions grow in direction d: a line read westward (northward)
# holds column (row) x at position len - 1 - x. A line is its data words and at least one zero
# word; the lines of one direction follow one another, after a zero word, so the lines beside a
# line are one line length away and the word before a line's first is zero (a scan reads it).

# Multiplying eight bytes of 0 or 1 by these gathers them into the top byte, in order (the first
# byte in the lowest bit) or reversed.
_GATHER8 = 0x0102040810204080
_GATHER8_REVERSED = 0x8040201008040201 - (1 << 64)
# Mirrored lines (N, W) run against the grid's indices; the directions are those of _DROW/_DCOL.
_NORTH, _SOUTH, _WEST, _EAST = range(4)
# Fields of a node (int64 per padded cell): axis steps << 34 | diagonal steps << 4 | closed bit |
# 1 + the direction it was reached in (0 = not reached, 5 = the start).
_CLOSED = 8
_START = 5
_STEPS_MASK = (1 << 30) - 1
# The radix heap's buckets: 0 (entries equal to the last popped key) and 1..64 (the bit at which
# an entry's key first differs from it, plus one).
_RADIX_BUCKETS = 65


@numba.njit(cache=True, nogil=True)
def _bit_lines(blocked: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int, np.ndarray]:
    """The padded grid of ``blocked``: (free cells as a uint8 array with 1 = free, its bit lines,
    its row stride, its number of rows, and per direction (start of its lines, words per line))."""
    height, width = blocked.shape
    stride = (width + 2 + 7) & ~7
    rows = (height + 2 + 7) & ~7
    free = np.zeros(rows * stride, dtype=np.uint8)
    cells = blocked.ravel().view(np.uint8)
    for r in range(height):
        dst = (r + 1) * stride + 1
        src = r * width
        for c in range(width):
            free[_u(dst + c)] = cells[_u(src + c)] ^ 1
    eights = free.view(np.int64)  # eight cells of a row each
    groups = stride >> 3
    row_words = (stride >> 6) + 2  # the data words, then at least one zero word
    col_words = (rows >> 6) + 2
    lines = np.empty((4, 2), dtype=np.int64)
    lines[_NORTH, 0] = 1
    lines[_SOUTH, 0] = lines[_NORTH, 0] + stride * col_words
    lines[_WEST, 0] = lines[_SOUTH, 0] + stride * col_words
    lines[_EAST, 0] = lines[_WEST, 0] + rows * row_words
    lines[_NORTH, 1] = col_words
    lines[_SOUTH, 1] = col_words
    lines[_WEST, 1] = row_words
    lines[_EAST, 1] = row_words
    bits = np.zeros(lines[_EAST, 0] + rows * row_words, dtype=np.int64)
    octets = bits.view(np.uint8)  # bits as bytes: byte j of a line holds its positions 8j..8j+7
    west = lines[_WEST, 0] * 8
    east = lines[_EAST, 0] * 8
    for r in range(rows):
        row = r * row_words * 8
        for j in range(groups):
            x = eights[_u(r * groups + j)]
            octets[_u(east + row + j)] = ((x * _GATHER8) >> 56) & 0xFF
            octets[_u(west + row + groups - 1 - j)] = ((x * _GATHER8_REVERSED) >> 56) & 0xFF
    north = lines[_NORTH, 0] * 8
    south = lines[_SOUTH, 0] * 8
    bands = rows >> 3
    for i in range(bands):
        for j in range(groups):
            # Byte u of `down` (`up`) holds column 8j + u of rows 8i..8i + 7 in order (reversed).
            down = np.int64(0)
            up = np.int64(0)
            for t in range(8):
                x = eights[_u((8 * i + t) * groups + j)]
                down |= x << t
                up |= x << (7 - t)
            for u in range(8):
                column = (8 * j + u) * col_words * 8
                octets[_u(south + column + i)] = (down >> (8 * u)) & 0xFF
                octets[_u(north + column + bands - 1 - i)] = (up >> (8 * u)) & 0xFF
    return free, bits, stride, rows, lines


@numba.njit(cache=True, nogil=True, inline="always")
def _run(bits: np.ndarray, stops: np.ndarray, line: int, p: int, target: int) -> int:
    """Steps from position ``p`` of the bit line starting at ``bits[line]`` to the first jump
    point after it, or 0 if the run reaches a blocked cell first.

    ``stops`` holds, word for word beside ``bits``, the stops of every line (``_stop_words``):
    its blocked cells and its jump points. The target (a position, or -1) is a stop too. Each
    word yields the stops of 64 cells at once; the first stop past ``p`` ends the run."""
    k = p >> 6
    ahead = ~((2 << (p & 63)) - 1)  # positions past p in word k
    while True:
        st = stops[_u(line + k)] & ahead
        if (target >> 6) == k:
            st |= (1 << (target & 63)) & ahead
        if st != 0:
            t = trailing_zeros(st)
            return ((k << 6) + t - p) * ((bits[_u(line + k)] >> t) & 1)
        k += 1
        ahead = -1


@numba.njit(cache=True, nogil=True, inline="always")
def _scan(bits: np.ndarray, stops: np.ndarray, scans: np.ndarray, d: int, r: int, c: int) -> int:
    """Steps from padded cell (r, c) in axis direction ``d`` to the next jump point, or 0 (see
    ``_run``). ``scans[d]``: start of the lines, words per line, 1 for rows (0 for columns), the
    sign and offset turning a grid index into a position, and the goal's line and position."""
    along_rows = scans[_u(d), 2]
    line = c + (r - c) * along_rows
    position = scans[_u(d), 4] + (r + (c - r) * along_rows) * scans[_u(d), 3]
    target = scans[_u(d), 6] if line == scans[_u(d), 5] else -1
    return _run(bits, stops, scans[_u(d), 0] + line * scans[_u(d), 1], position, target)


@numba.njit(cache=True, nogil=True, inline="always")
def _radix_insert(
    keys: np.ndarray,
    nexts: np.ndarray,
    heads: np.ndarray,
    least: np.ndarray,
    entry: int,
    last: int,
    occupied: int,
) -> int:
    """Link ``entry`` into the radix-heap bucket of its key relative to ``last``, the key popped
    last, and keep ``least`` (the smallest key of each bucket since it was last emptied); the
    bit set of non-empty buckets 1..64, updated."""
    key = keys[_u(entry)]
    differ = key ^ last
    bucket = 64 - leading_zeros(differ) if differ != 0 else 0
    least[_u(bucket)] = min(least[_u(bucket)], key)
    nexts[_u(entry)] = heads[_u(bucket)]
    heads[_u(bucket)] = entry
    if bucket:
        occupied |= 1 << (bucket - 1)
    return occupied


@numba.njit(cache=True, nogil=True, inline="always")
def _successor(
    successors: np.ndarray,
    n: int,
    step: np.ndarray,
    drow: np.ndarray,
    dcol: np.ndarray,
    cell: int,
    r: int,
    c: int,
    run: int,
    diag: int,
    d: int,
) -> int:
    """Record as successor ``n`` the cell ``run`` steps in axis direction ``d`` from padded
    ``cell`` at (``r``, ``c``), itself ``diag`` diagonal steps from the node expanded; n + 1."""
    successors[_u(n), 0] = cell + run * step[_u(d)]
    successors[_u(n), 1] = r + run * drow[_u(d)]
    successors[_u(n), 2] = c + run * dcol[_u(d)]
    successors[_u(n), 3] = run
    successors[_u(n), 4] = diag
    successors[_u(n), 5] = d
    return n + 1


@numba.njit(cache=True, nogil=True)
def _stop_words(bits: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """The stops of every bit line, word for word beside ``bits``: its blocked cells and its
    jump points. Moving along a line without corner cutting, a cell is a jump point when a cell
    beside it, in the line before or after, is free while the one beside its predecessor is
    blocked: that cell (and the diagonal beyond it) is then reached optimally only through it.

    The outermost line of each direction is the padding's and is never scanned: its stops may
    be read from the lines of the next direction (or, at either end of ``bits``, be its blocked
    cells only), and are never used."""
    total = len(bits)
    stops = np.empty(total, dtype=np.int64)
    for block in range(2):  # the column lines (N, S), then the row lines (W, E)
        lo = lines[_u(2 * block), 0]
        hi = lines[_u(2 * block + 2), 0] if block == 0 else total
        words = lines[_u(2 * block), 1]
        inner_lo = max(lo, words + 1)
        inner_hi = max(inner_lo, min(hi, total - words))
        for i in range(lo, inner_lo):
            stops[_u(i)] = ~bits[_u(i)]
        for i in range(inner_lo, inner_hi):
            side_a = bits[_u(i - words)]
            side_b = bits[_u(i + words)]
            behind_a = (side_a << 1) | ((bits[_u(i - words - 1)] >> 63) & 1)
            behind_b = (side_b << 1) | ((bits[_u(i + words - 1)] >> 63) & 1)
            stops[_u(i)] = ~bits[_u(i)] | (side_a & ~behind_a) | (side_b & ~behind_b)
        for i in range(inner_hi, hi):
            stops[_u(i)] = ~bits[_u(i)]
    stops[0] = -1
    return stops


@numba.njit(cache=True, nogil=True)
def _octile_jps(
    blocked: np.ndarray, start: int, goal: int, max_expansions: int, capacity: int
) -> tuple[np.ndarray, int]:
    """A* with jump point search under ``octile`` (Harabor & Grastien 2011, in its variant
    without corner cutting: runs go along axes and diagonals, and forced neighbours are those of
    the no-corner-cutting rule); same return value as ``_astar``, the path expanded back into unit
    steps.

    Successors: all eight directions from the start; from a node reached along an axis, that
    axis, plus, for each side whose cell is free while the side cell behind is blocked, that side
    and the diagonal towards it. A straight run ends at its first jump point (``_run``). A
    diagonal run takes steps while both side cells are free and, from every cell of it, runs
    straight along its two axes, each jump point found becoming a successor of the node itself
    (reached by the diagonal steps, then the straight ones): the cells of the diagonal never enter
    the open list (intermediate jump points pruned, Harabor & Grastien 2014). So every node but
    the start and the goal is reached along an axis, and the path from a node's parent to it is
    its diagonal steps first.

    Only jump points enter the open list, and ``expansions`` counts those taken off it whose
    successors were generated (the goal is not expanded). g is the exact pair (axis, diag) of
    ``_octile_search``, f is summed from pairs, and nodes are taken off in exact f order.

    The open list is a radix heap (Ahuja, Mehlhorn, Orlin & Tarjan 1990) on the IEEE-754 bits of
    f: those of a non-negative double order as the double does, and A* with a consistent
    heuristic takes f off in non-decreasing order, as a radix heap needs. Each bucket keeps its
    smallest key, so refilling bucket 0 moves a bucket's entries without a pass to find it. Ties
    on f go to the entry pushed last. It holds ``capacity`` entries; a search that needs more
    returns expansions = -1.

    Bit lines and their stops (``_bit_lines``, ``_stop_words``) are built inside the call and
    timed with it.
    """
    height, width = blocked.shape
    free, bits, stride, rows, lines = _bit_lines(blocked)
    stops = _stop_words(bits, lines)
    sr = start // width + 1
    sc = start - (sr - 1) * width + 1
    gr = goal // width + 1
    gc = goal - (gr - 1) * width + 1
    pstart = sr * stride + sc
    pgoal = gr * stride + gc
    expansions = 0
    if not free[_u(pstart)] or not free[_u(pgoal)]:
        return np.empty((0, 2), dtype=np.int64), expansions
    node = np.zeros(rows * stride, dtype=np.int64)
    parent = np.empty(rows * stride, dtype=np.int32)
    # Open-list entries: f (read as int64 through `keys`), cell, its padded row << 32 | column,
    # next entry of its bucket.
    entry_f = np.empty(capacity, dtype=np.float64)
    keys = entry_f.view(np.int64)
    entry_cell = np.empty(capacity, dtype=np.int32)
    entry_rc = np.empty(capacity, dtype=np.int64)
    nexts = np.empty(capacity, dtype=np.int32)
    heads = np.full(_RADIX_BUCKETS, -1, dtype=np.int32)
    least = np.full(_RADIX_BUCKETS, _NO_LIMIT, dtype=np.int64)
    scans = np.empty((4, 7), dtype=np.int64)
    # Per axis direction: its step as a change of padded index, of row, of column.
    step = np.empty(4, dtype=np.int64)
    drow = np.empty(4, dtype=np.int64)
    dcol = np.empty(4, dtype=np.int64)
    for d in range(4):
        along_rows = 1 if d >= _WEST else 0
        mirrored = d == _NORTH or d == _WEST
        scans[_u(d), 0] = lines[_u(d), 0]
        scans[_u(d), 1] = lines[_u(d), 1]
        scans[_u(d), 2] = along_rows
        scans[_u(d), 3] = -1 if mirrored else 1
        scans[_u(d), 4] = ((stride if along_rows else rows) - 1) if mirrored else 0
        scans[_u(d), 5] = gr if along_rows else gc
        scans[_u(d), 6] = scans[_u(d), 4] + (gc if along_rows else gr) * scans[_u(d), 3]
        drow[_u(d)] = _DROW[d]
        dcol[_u(d)] = _DCOL[d]
        step[_u(d)] = _DROW[d] * stride + _DCOL[d]
    # The successors of one expansion: cell, row, column, axis steps, diagonal steps, direction.
    # At most 4 straight runs and 4 diagonals of 2 per cell (the start), or 3 straight and 2
    # diagonals (a node reached along an axis).
    successors = np.empty((8 * (rows + stride) + 8, 6), dtype=np.int64)
    node[_u(pstart)] = _START
    parent[_u(pstart)] = pstart
    dr0 = abs(sr - gr)
    dc0 = abs(sc - gc)
    lo0 = min(dr0, dc0)
    entry_f[0] = (max(dr0, dc0) - lo0) + lo0 * _SQRT2
    entry_cell[0] = pstart
    entry_rc[0] = (sr << 32) | sc
    nexts[0] = -1
    heads[0] = 0
    last = keys[0]
    occupied = 0
    recycled = -1  # popped entries, linked through `nexts`
    used = 1
    waiting = 1
    found = False
    while waiting > 0:
        if heads[0] < 0:
            # Refill bucket 0 from the lowest non-empty bucket, around its smallest key.
            bucket = trailing_zeros(occupied) + 1
            last = least[_u(bucket)]
            least[_u(bucket)] = _NO_LIMIT
            entry = heads[_u(bucket)]
            heads[_u(bucket)] = -1
            occupied &= ~(1 << (bucket - 1))
            while entry >= 0:
                after = nexts[_u(entry)]
                occupied = _radix_insert(keys, nexts, heads, least, entry, last, occupied)
                entry = after
        entry = heads[0]
        heads[0] = nexts[_u(entry)]
        cell = entry_cell[_u(entry)]
        rc = entry_rc[_u(entry)]
        nexts[_u(entry)] = recycled
        recycled = entry
        waiting -= 1
        state = node[_u(cell)]
        if state & _CLOSED:
            continue
        if cell == pgoal:
            found = True
            break
        if expansions >= max_expansions:
            return np.empty((0, 2), dtype=np.int64), expansions
        node[_u(cell)] = state | _CLOSED
        expansions += 1
        r = rc >> 32
        c = rc & 0xFFFFFFFF
        came = (state & 7) - 1
        n = 0
        for i in range(4 if came == _START - 1 else 1):
            d = i if came == _START - 1 else came
            run = _scan(bits, stops, scans, d, r, c) if free[_u(cell + step[_u(d)])] else 0
            if run:
                n = _successor(successors, n, step, drow, dcol, cell, r, c, run, 0, d)
        for j in range(4 if came == _START - 1 else 2):
            if came == _START - 1:
                vertical = j >> 1
                horizontal = _WEST + (j & 1)
            else:
                # The side j of the axis the node was reached along, if its cell is forced.
                if came >= _WEST:
                    vertical = j
                    horizontal = came
                    side = vertical
                else:
                    vertical = came
                    horizontal = _WEST + j
                    side = horizontal
                beside = cell + step[_u(side)]
                if not free[_u(beside)] or free[_u(beside - step[_u(came)])]:
                    continue
                run = _scan(bits, stops, scans, side, r, c)
                if run:
                    n = _successor(successors, n, step, drow, dcol, cell, r, c, run, 0, side)
            sv = step[_u(vertical)]
            sh = step[_u(horizontal)]
            y = cell
            yr = r
            yc = c
            k = 0
            open_v = free[_u(y + sv)]
            open_h = free[_u(y + sh)]
            while open_v & open_h & free[_u(y + sv + sh)]:
                y += sv + sh
                yr += drow[_u(vertical)]
                yc += dcol[_u(horizontal)]
                k += 1
                if y == pgoal:
                    n = _successor(successors, n, step, drow, dcol, y, yr, yc, 0, k, horizontal)
                    break
                # A run whose first cell is blocked finds nothing (and ends the diagonal too).
                open_v = free[_u(y + sv)]
                open_h = free[_u(y + sh)]
                run = _scan(bits, stops, scans, horizontal, yr, yc) if open_h else 0
                if run:
                    n = _successor(successors, n, step, drow, dcol, y, yr, yc, run, k, horizontal)
                run = _scan(bits, stops, scans, vertical, yr, yc) if open_v else 0
                if run:
                    n = _successor(successors, n, step, drow, dcol, y, yr, yc, run, k, vertical)
        a = state >> 34
        dg = (state >> 4) & _STEPS_MASK
        for i in range(n):
            jp = successors[_u(i), 0]
            known = node[_u(jp)]
            if known & _CLOSED:
                continue
            na = a + successors[_u(i), 3]
            nd = dg + successors[_u(i), 4]
            if known and not (
                na + nd * _SQRT2 < (known >> 34) + ((known >> 4) & _STEPS_MASK) * _SQRT2
            ):
                continue
            node[_u(jp)] = (na << 34) | (nd << 4) | (successors[_u(i), 5] + 1)
            parent[_u(jp)] = cell
            hr = abs(successors[_u(i), 1] - gr)
            hc = abs(successors[_u(i), 2] - gc)
            lo = min(hr, hc)
            if recycled >= 0:
                entry = recycled
                recycled = nexts[_u(entry)]
            else:
                if used == capacity:
                    return np.empty((0, 2), dtype=np.int64), -1
                entry = used
                used += 1
            # f summed as one pair, so that equal f are equal floats.
            entry_f[_u(entry)] = (na + max(hr, hc) - lo) + (nd + lo) * _SQRT2
            entry_cell[_u(entry)] = jp
            entry_rc[_u(entry)] = (successors[_u(i), 1] << 32) | successors[_u(i), 2]
            occupied = _radix_insert(keys, nexts, heads, least, entry, last, occupied)
            waiting += 1
    if not found:
        return np.empty((0, 2), dtype=np.int64), expansions
    steps = (node[_u(pgoal)] >> 34) + ((node[_u(pgoal)] >> 4) & _STEPS_MASK)
    return _jps_path(parent, steps + 1, stride, pstart, pgoal), expansions


@numba.njit(cache=True, nogil=True)
def _jps_path(parent: np.ndarray, length: int, stride: int, pstart: int, pgoal: int) -> np.ndarray:
    """The ``length`` unit steps' cells from the start to ``pgoal`` (padded indices, rows of
    ``stride``), filling in each jump point's steps from its parent: diagonal ones first, so,
    walking back from the jump point, the straight ones first."""
    path = np.empty((length, 2), dtype=np.int64)
    i = length - 1
    cell = pgoal
    r = cell // stride
    c = cell - r * stride
    path[_u(i), 0] = r - 1
    path[_u(i), 1] = c - 1
    while cell != pstart:
        up = parent[_u(cell)]
        ur = up // stride
        uc = up - ur * stride
        while r != ur or c != uc:
            left_r = abs(ur - r)
            left_c = abs(uc - c)
            if left_r >= left_c:
                r += 1 if ur > r else -1
            if left_c >= left_r:
                c += 1 if uc > c else -1
            i -= 1
            path[_u(i), 0] = r - 1
            path[_u(i), 1] = c - 1
        cell = up
    return path


def _jps(grid: np.ndarray, start: int, goal: int, max_expansions: int) -> tuple[np.ndarray, int]:
    """``_octile_jps`` with room for n // 8 + 1024 open-list entries, then four times as many
    each time that was short (searches keep a few hundred entries open on a 128x128 random map).
    A node's fields hold paths of fewer than 2**29 steps, so the padded grid must have fewer
    cells than that."""
    if (grid.shape[0] + 9) * (grid.shape[1] + 9) >= 1 << 29:
        raise ValueError(f"a {grid.shape[0]}x{grid.shape[1]} grid is too large for jump points")
    capacity = grid.size // 8 + 1024
    while True:
        path, expansions = _octile_jps(grid, start, goal, max_expansions, capacity)
        if expansions >= 0:
            return path, expansions
        capacity *= 4


def _octile(
    grid: np.ndarray, start: int, goal: int, max_expansions: int, informed: bool
) -> tuple[np.ndarray, int]:
    """``_octile_search`` with room for n + 1024 open-list entries, and again with the 8n + 1
    that always suffice if that was short: searches keep far fewer entries open than n (a few
    hundred on a 128x128 random map), so the worst case is allocated only when needed."""
    n = grid.size
    path, expansions = _octile_search(grid, start, goal, max_expansions, informed, n + 1024)
    if expansions < 0:
        path, expansions = _octile_search(grid, start, goal, max_expansions, informed, 8 * n + 1)
    return path, expansions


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
        # Zipping the two columns' lists builds the tuples several times faster than a loop.
        cells = list(zip(path[:, 0].tolist(), path[:, 1].tolist(), strict=True))
        return PlanResult(path=cells, expansions=int(expansions))
    if limit is not None and expansions >= limit:
        failure = f"gave up after max_expansions={limit}"
    else:
        failure = "the goal is unreachable from the start"
    return PlanResult(path=None, expansions=int(expansions), failure=failure)


class AStar:
    """Optimal A* under ``Problem.moves``, with the model's heuristic (Manhattan, octile
    distance, Chebyshev); ties on f broken toward larger g. Under ``octile`` it is jump point
    search (ties on f to the entry pushed last), and ``expansions`` counts the jump points
    expanded."""

    def __init__(self, config: SearchConfig | None = None) -> None:
        self.config = config or SearchConfig()

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        """A shortest path from ``problem.start`` to ``problem.goal``, or None if there is none.

        A* is deterministic, so ``rng`` is unused; the runner enforces ``budget.time_s``.
        """
        grid, start, goal = _flat_query(problem)
        limit = self.config.max_expansions
        most = _NO_LIMIT if limit is None else limit
        if problem.moves == "4":
            path, expansions = _astar(grid, start, goal, most)
        elif problem.moves == "moore":
            path, expansions = _astar_moore(grid, start, goal, most)
        else:
            path, expansions = _jps(grid, start, goal, most)
        return _result(path, expansions, limit)


class BFS:
    """Uninformed optimal search, expanding cells in order of cost from the start: breadth-first
    search under the unit-cost models (``"4"``, ``"moore"``), Dijkstra's algorithm under
    ``"octile"`` (steps cost 1 and sqrt(2))."""

    def __init__(self, config: SearchConfig | None = None) -> None:
        self.config = config or SearchConfig()

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        """A shortest path from ``problem.start`` to ``problem.goal``, or None if there is none.

        BFS is deterministic, so ``rng`` is unused; the runner enforces ``budget.time_s``.
        """
        grid, start, goal = _flat_query(problem)
        limit = self.config.max_expansions
        most = _NO_LIMIT if limit is None else limit
        if problem.moves == "4":
            path, expansions = _bfs_path(grid, start, goal, most)
        elif problem.moves == "moore":
            path, expansions = _bfs_moore(grid, start, goal, most)
        else:
            path, expansions = _octile(grid, start, goal, most, False)
        return _result(path, expansions, limit)


def _warmed_up(planner: AStar | BFS) -> AStar | BFS:
    """Load the compiled kernels of every movement model now, so that the first timed
    ``plan()`` does not pay for it."""
    for moves in movement.MODELS:
        tiny = Problem(np.zeros((2, 2), dtype=bool), (0, 0), (1, 1), moves=moves)
        planner.plan(tiny, Budget(), np.random.default_rng(0))
    return planner


def make(**config: object) -> AStar:
    """A* (optimal, compiled; Manhattan, octile or Chebyshev heuristic); config: max_expansions."""
    return _warmed_up(AStar(parse_config(SearchConfig, config, "astar")))


def make_bfs(**config: object) -> BFS:
    """Breadth-first search, Dijkstra under octile (optimal, compiled); config: max_expansions."""
    return _warmed_up(BFS(parse_config(SearchConfig, config, "bfs")))
