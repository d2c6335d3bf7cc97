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

A* under ``octile`` is jump point search (Harabor & Grastien 2011, without corner cutting): only
jump points enter its open list, so its ``expansions`` count the jump points taken off it, and
its path is expanded back into unit steps. It finds an optimal path like plain A*, expanding
far fewer nodes; Dijkstra (``bfs`` under ``octile``) stays a cell-by-cell search.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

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
        if keys[up] < key or (keys[up] == key and ties[up] <= tie):
            break
        keys[i] = keys[up]
        ties[i] = ties[up]
        cells[i] = cells[up]
        i = up
    keys[i] = key
    ties[i] = tie
    cells[i] = cell
    return size + 1


@numba.njit(cache=True, nogil=True)
def _heap2_pop(keys: np.ndarray, ties: np.ndarray, cells: np.ndarray, size: int) -> tuple[int, int]:
    """``_heap_pop`` for a min-heap ordered by (key, tie)."""
    top = cells[0]
    size -= 1
    key = keys[size]
    tie = ties[size]
    cell = cells[size]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        right = child + 1
        if right < size and (
            keys[right] < keys[child] or (keys[right] == keys[child] and ties[right] < ties[child])
        ):
            child = right
        if keys[child] > key or (keys[child] == key and ties[child] >= tie):
            break
        keys[i] = keys[child]
        ties[i] = ties[child]
        cells[i] = cells[child]
        i = child
    keys[i] = key
    ties[i] = tie
    cells[i] = cell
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
    if flat[start] or flat[goal]:
        return np.empty((0, 2), dtype=np.int64), expansions
    start_r = start // width
    f_now = max(abs(start_r - goal_r), abs(start - start_r * width - goal_c))
    g[start] = 0
    parent[start] = start
    entry_cell[0] = start
    entry_next[0] = -1
    head[f_now % 3, f_now] = 0
    level_size[f_now % 3] = 1
    level_min_h[f_now % 3] = f_now
    total = 1
    while total > 0:
        level = f_now % 3
        while level_size[level] == 0:
            f_now += 1
            level = f_now % 3
        h = level_min_h[level]
        while head[level, h] < 0:
            h += 1
        entry = head[level, h]
        head[level, h] = entry_next[entry]
        level_size[level] -= 1
        level_min_h[level] = h if level_size[level] else side
        total -= 1
        cell = entry_cell[entry]
        entry_next[entry] = free
        free = entry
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
        for k in range(8):
            nr = r + _DROW8[k]
            nc = c + _DCOL8[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width:
                continue
            nb = nr * width + nc
            if flat[nb] or closed[nb]:
                continue
            if g[nb] < 0 or g_next < g[nb]:
                g[nb] = g_next
                parent[nb] = cell
                h = max(abs(nr - goal_r), abs(nc - goal_c))
                level = (g_next + h) % 3
                if free >= 0:
                    entry = free
                    free = entry_next[entry]
                else:
                    entry = used
                    used += 1
                entry_cell[entry] = nb
                entry_next[entry] = head[level, h]
                head[level, h] = entry
                level_size[level] += 1
                if h < level_min_h[level]:
                    level_min_h[level] = h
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
        for k in range(8):
            nr = r + _DROW8[k]
            nc = c + _DCOL8[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width:
                continue
            nb = nr * width + nc
            if dist[nb] < 0 and not flat[nb]:
                dist[nb] = d
                parent[nb] = cell
                queue[tail] = nb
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
    if flat[start] or flat[goal]:
        return np.empty((0, 2), dtype=np.int64), expansions
    axis[start] = 0
    diag[start] = 0
    parent[start] = start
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
            entry = bucket_head[slot]
            bucket_head[slot] = -1
            while entry >= 0:
                if size == capacity:
                    return np.empty((0, 2), dtype=np.int64), -1
                size = _heap2_push(
                    heap_f, heap_h, heap_cell, size, wait_f[entry], wait_h[entry], wait_cell[entry]
                )
                waiting -= 1
                after = wait_next[entry]
                wait_next[entry] = free
                free = entry
                entry = after
        if size == 0:
            break
        cell, size = _heap2_pop(heap_f, heap_h, heap_cell, size)
        if closed[cell]:
            continue
        if cell == goal:
            return _trace(parent, width, goal, axis[goal] + diag[goal] + 1), expansions
        if expansions >= max_expansions:
            break
        closed[cell] = True
        expansions += 1
        a = axis[cell]
        d = diag[cell]
        r = cell // width
        c = cell - r * width
        for k in range(8):
            nr = r + _DROW8[k]
            nc = c + _DCOL8[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width:
                continue
            nb = nr * width + nc
            if flat[nb] or closed[nb]:
                continue
            na = a + 1
            nd = d
            if k >= 4:
                if flat[nr * width + c] or flat[r * width + nc]:
                    continue  # no corner cutting
                na = a
                nd = d + 1
            g_next = na + nd * _SQRT2
            if axis[nb] < 0 or g_next < axis[nb] + diag[nb] * _SQRT2:
                axis[nb] = na
                diag[nb] = nd
                parent[nb] = cell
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
                    free = wait_next[entry]
                else:
                    if used == capacity:
                        return np.empty((0, 2), dtype=np.int64), -1
                    entry = used
                    used += 1
                wait_f[entry] = f
                wait_h[entry] = h
                wait_cell[entry] = nb
                slot = to % ring
                wait_next[entry] = bucket_head[slot]
                bucket_head[slot] = entry
                waiting += 1
    return np.empty((0, 2), dtype=np.int64), expansions


@numba.njit(cache=True, nogil=True, inline="always")
def _jump_straight(free: np.ndarray, cell: int, step: int, side: int, goal: int) -> tuple[int, int]:
    """The first jump point after ``cell`` moving by ``step`` (an axis step of the padded grid),
    or -1 if the run ends at a blocked cell first, and the steps taken. ``side`` is the
    perpendicular unit offset.
    Under the no-corner-cutting rule a cell ``y`` of the run is a jump point when it is the goal
    or when a side neighbour of ``y`` is free but the same-side neighbour of the previous cell is
    blocked: that side cell (and the diagonal beyond it) can then only be reached optimally
    through ``y``."""
    prev = cell
    nxt = cell + step
    run = 1
    while free[nxt]:
        if (
            nxt == goal
            or ((free[nxt + side] & ~free[prev + side]) | (free[nxt - side] & ~free[prev - side]))
            & 1
        ):
            return nxt, run
        prev = nxt
        nxt += step
        run += 1
    return -1, run


@numba.njit(cache=True, nogil=True, inline="always")
def _jump_diagonal(
    free: np.ndarray, cell: int, vstep: int, hstep: int, goal: int
) -> tuple[int, int]:
    """The first jump point after ``cell`` moving by the diagonal ``vstep + hstep``, or -1, and
    the steps taken.
    A diagonal step needs both side cells free; a diagonal run has no forced neighbours under
    that rule, so a cell of it is a jump point when it is the goal or when a straight run from
    it along ``vstep`` or ``hstep`` reaches a jump point."""
    width = vstep if vstep > 0 else -vstep
    step = vstep + hstep
    run = 0
    while free[cell + vstep] & free[cell + hstep] & free[cell + step]:
        cell += step
        run += 1
        if cell == goal:
            return cell, run
        if _jump_straight(free, cell, vstep, 1, goal)[0] >= 0:
            return cell, run
        if _jump_straight(free, cell, hstep, width, goal)[0] >= 0:
            return cell, run
    return -1, run


@numba.njit(cache=True, nogil=True)
def _octile_jps(
    blocked: np.ndarray, start: int, goal: int, max_expansions: int, capacity: int
) -> tuple[np.ndarray, int]:
    """A* with jump point search under ``octile`` (Harabor & Grastien 2011, in its variant
    without corner cutting: runs go along axes and diagonals only, and forced neighbours are
    those of the no-corner-cutting rule); same return value as ``_astar``, the path expanded
    back into unit steps.

    Only jump points enter the open list, and ``expansions`` counts the jump points taken off
    it whose successors were generated (the goal is not expanded). Costs between jump points
    are runs of one kind of step, so g stays the exact pair (axis, diag) of ``_octile_search``
    and f is compared as there, popped in (f, larger g) order. A jump point is pruned to the
    successors of the direction it was reached in: all eight at the start; along a diagonal,
    the two axis directions and the diagonal; along an axis, straight on plus, for each side
    whose cell is free while the side cell behind is blocked, that side and the diagonal
    towards it.

    The grid is copied into an array of free cells (1) with a blocked border one cell wide, so
    runs need no bounds checks. The open list is the ring of buckets of ``_octile_search``, wide
    enough for the longest edge (a run of at most max(height, width) steps raises f by at most
    twice its cost), with the same ``capacity`` and -1 return when it is short (each expansion
    pushes at most eight successors: 8n + 1 always suffice).
    """
    height, width = blocked.shape
    pw = width + 2
    free = np.zeros((height + 2) * pw, dtype=np.uint8)
    for r in range(height):
        base = (r + 1) * pw + 1
        for c in range(width):
            free[base + c] = 0 if blocked[r, c] else 1
    sr = start // width
    sc = start - sr * width
    gr = goal // width
    gc = goal - gr * width
    pstart = (sr + 1) * pw + sc + 1
    pgoal = (gr + 1) * pw + gc + 1
    expansions = 0
    if not free[pstart] or not free[pgoal]:
        return np.empty((0, 2), dtype=np.int64), expansions
    m = free.size
    axis = np.full(m, -1, dtype=np.int32)
    diag = np.empty(m, dtype=np.int32)
    parent = np.empty(m, dtype=np.int32)
    closed = np.zeros(m, dtype=np.bool_)
    # The direction each node was reached in, as (d_row, d_col) signs; (0, 0) at the start.
    came_r = np.empty(m, dtype=np.int8)
    came_c = np.empty(m, dtype=np.int8)
    heap_f = np.empty(capacity, dtype=np.float64)
    heap_h = np.empty(capacity, dtype=np.float64)
    heap_cell = np.empty(capacity, dtype=np.int32)
    # The ring of buckets, a power of two long so that a slot is a mask away.
    ring = 1
    while ring < int(2.0 * _SQRT2 * max(height, width) * _OCTILE_BUCKETS) + 3:
        ring *= 2
    mask = ring - 1
    bucket_head = np.full(ring, -1, dtype=np.int32)
    wait_f = np.empty(capacity, dtype=np.float64)
    wait_h = np.empty(capacity, dtype=np.float64)
    wait_cell = np.empty(capacity, dtype=np.int32)
    wait_next = np.empty(capacity, dtype=np.int32)
    free_entry = -1
    used = 0
    waiting = 0
    dirs_r = np.empty(8, dtype=np.int64)
    dirs_c = np.empty(8, dtype=np.int64)
    axis[pstart] = 0
    diag[pstart] = 0
    parent[pstart] = pstart
    came_r[pstart] = 0
    came_c[pstart] = 0
    dr0 = abs(sr - gr)
    dc0 = abs(sc - gc)
    lo0 = min(dr0, dc0)
    h0 = (max(dr0, dc0) - lo0) + lo0 * _SQRT2
    bucket = np.int64(h0 * _OCTILE_BUCKETS)
    size = _heap2_push(heap_f, heap_h, heap_cell, 0, h0, h0, pstart)
    found = False
    while True:
        while size == 0 and waiting > 0:
            bucket += 1
            slot = bucket & mask
            entry = bucket_head[slot]
            bucket_head[slot] = -1
            while entry >= 0:
                if size == capacity:
                    return np.empty((0, 2), dtype=np.int64), -1
                size = _heap2_push(
                    heap_f, heap_h, heap_cell, size, wait_f[entry], wait_h[entry], wait_cell[entry]
                )
                waiting -= 1
                after = wait_next[entry]
                wait_next[entry] = free_entry
                free_entry = entry
                entry = after
        if size == 0:
            break
        cell, size = _heap2_pop(heap_f, heap_h, heap_cell, size)
        if closed[cell]:
            continue
        if cell == pgoal:
            found = True
            break
        if expansions >= max_expansions:
            return np.empty((0, 2), dtype=np.int64), expansions
        closed[cell] = True
        expansions += 1
        a = axis[cell]
        d = diag[cell]
        r = cell // pw
        c = cell - r * pw
        vr = came_r[cell]
        vc = came_c[cell]
        # The pruned neighbour directions.
        k = 0
        if vr == 0 and vc == 0:
            for s in range(8):
                dirs_r[s] = _DROW8[s]
                dirs_c[s] = _DCOL8[s]
            k = 8
        elif vr != 0 and vc != 0:
            dirs_r[0] = vr
            dirs_c[0] = 0
            dirs_r[1] = 0
            dirs_c[1] = vc
            dirs_r[2] = vr
            dirs_c[2] = vc
            k = 3
        elif vr == 0:
            dirs_r[0] = 0
            dirs_c[0] = vc
            k = 1
            for s in (-1, 1):
                if free[cell + s * pw] and not free[cell + s * pw - vc]:
                    dirs_r[k] = s
                    dirs_c[k] = 0
                    dirs_r[k + 1] = s
                    dirs_c[k + 1] = vc
                    k += 2
        else:
            dirs_r[0] = vr
            dirs_c[0] = 0
            k = 1
            for s in (-1, 1):
                if free[cell + s] and not free[cell + s - vr * pw]:
                    dirs_r[k] = 0
                    dirs_c[k] = s
                    dirs_r[k + 1] = vr
                    dirs_c[k + 1] = s
                    k += 2
        for i in range(k):
            er = dirs_r[i]
            ec = dirs_c[i]
            if er == 0:
                jp, run = _jump_straight(free, cell, ec, pw, pgoal)
            elif ec == 0:
                jp, run = _jump_straight(free, cell, er * pw, 1, pgoal)
            else:
                jp, run = _jump_diagonal(free, cell, er * pw, ec, pgoal)
            if jp < 0 or closed[jp]:
                continue
            jr = r + er * run
            jc = c + ec * run
            if er != 0 and ec != 0:
                na = a
                nd = d + run
            else:
                na = a + run
                nd = d
            if axis[jp] >= 0 and not (na + nd * _SQRT2 < axis[jp] + diag[jp] * _SQRT2):
                continue
            axis[jp] = na
            diag[jp] = nd
            parent[jp] = cell
            came_r[jp] = er
            came_c[jp] = ec
            hr = abs(jr - gr - 1)
            hc = abs(jc - gc - 1)
            lo = min(hr, hc)
            h = (max(hr, hc) - lo) + lo * _SQRT2
            # f summed as one pair, so that equal f are equal floats.
            f = (na + max(hr, hc) - lo) + (nd + lo) * _SQRT2
            to = np.int64(f * _OCTILE_BUCKETS)
            if to == bucket:
                if size == capacity:
                    return np.empty((0, 2), dtype=np.int64), -1
                size = _heap2_push(heap_f, heap_h, heap_cell, size, f, h, jp)
                continue
            if free_entry >= 0:
                entry = free_entry
                free_entry = wait_next[entry]
            else:
                if used == capacity:
                    return np.empty((0, 2), dtype=np.int64), -1
                entry = used
                used += 1
            wait_f[entry] = f
            wait_h[entry] = h
            wait_cell[entry] = jp
            slot = to & mask
            wait_next[entry] = bucket_head[slot]
            bucket_head[slot] = entry
            waiting += 1
    if not found:
        return np.empty((0, 2), dtype=np.int64), expansions
    return _jps_path(parent, axis[pgoal] + diag[pgoal] + 1, pw, pstart, pgoal), expansions


@numba.njit(cache=True, nogil=True)
def _jps_path(parent: np.ndarray, length: int, pw: int, pstart: int, pgoal: int) -> np.ndarray:
    """The ``length`` unit steps' cells from the start to ``pgoal`` (padded indices, rows of
    ``pw``), filling in the straight and diagonal run between each jump point and its parent."""
    path = np.empty((length, 2), dtype=np.int64)
    i = length - 1
    cell = pgoal
    r = cell // pw
    c = cell - r * pw
    path[i, 0] = r - 1
    path[i, 1] = c - 1
    while cell != pstart:
        up = parent[cell]
        ur = up // pw
        uc = up - ur * pw
        sr = 1 if ur > r else (-1 if ur < r else 0)
        sc = 1 if uc > c else (-1 if uc < c else 0)
        while r != ur or c != uc:
            r += sr
            c += sc
            i -= 1
            path[i, 0] = r - 1
            path[i, 1] = c - 1
        cell = up
    return path


def _jps(grid: np.ndarray, start: int, goal: int, max_expansions: int) -> tuple[np.ndarray, int]:
    """``_octile_jps`` with room for n + 1024 open-list entries, and again with the 8n + 1 that
    always suffice if that was short (as ``_octile``)."""
    n = grid.size
    path, expansions = _octile_jps(grid, start, goal, max_expansions, n + 1024)
    if expansions < 0:
        path, expansions = _octile_jps(grid, start, goal, max_expansions, 8 * n + 1)
    return path, expansions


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
        return PlanResult(path=[(r, c) for r, c in path.tolist()], expansions=int(expansions))
    if limit is not None and expansions >= limit:
        failure = f"gave up after max_expansions={limit}"
    else:
        failure = "the goal is unreachable from the start"
    return PlanResult(path=None, expansions=int(expansions), failure=failure)


class AStar:
    """Optimal A* under ``Problem.moves``, with the model's heuristic (Manhattan, octile
    distance, Chebyshev); ties on f broken toward larger g. Under ``octile`` it is jump point
    search, and ``expansions`` counts the jump points expanded."""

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
