"""JPS+ (Harabor & Grastien 2014): jump point search with every jump precomputed per map,
optimal under the ``octile`` movement model, compiled with numba.

``prepare()`` builds, for every free cell and each of the eight directions (the order of
``gridbench.moves.STEPS["octile"]``: N, S, W, E, NW, NE, SW, SE), its *jump distance*, in the
variant without corner cutting (a diagonal step needs both side cells free, as in GPPC and
Warthog's JPS+):

- axis direction d: k > 0 when the k-th cell along d is the first jump point entered along d
  (all cells up to it free); otherwise -k, k >= 0 the number of free cells before the first
  blocked one. Entering cell y along d from x = y - d, y is a jump point when a cell beside y is
  free while the cell beside x on the same side is blocked: that cell (and the diagonal beyond
  it) is then reached optimally only through y (its *forced* neighbours). Without corner cutting
  this is the rule; the rule of the corner-cutting JPS (a blocked cell beside y itself) would
  miss paths, since the diagonal past that cell is not allowed.
- diagonal direction: k > 0 when k legal diagonal steps lead to the first cell from which an
  axis run along one of the diagonal's two components reaches a jump point (a positive axis
  jump distance there); otherwise -k, k the legal diagonal steps before the first illegal one.

A query is A* over jump points with the octile heuristic (admissible and consistent on the
jump-point graph: every edge is a straight run whose cost is its octile distance). Successors
of a node reached along axis d: d, plus, for each side whose cell is forced (free beside the
node, blocked beside its predecessor), that side and the diagonal towards it; of a node reached
diagonally: the diagonal and its two components; of the start: all eight. The goal is found by
the usual JPS+ target check: an axis run whose line holds the goal within its reach stops at
the goal, and a diagonal run with the goal in its quadrant that reaches the goal's row or
column first stops there (a *target* node, reached diagonally, from which the axis run finds
the goal; the diagonal's own jump point beyond it stays reachable through it). Every edge is one
straight line, so the path is expanded into unit steps by walking each.

Costs are exact, as in ``planners.astar``: g is a pair (axis steps, diagonal steps) compared
through the float ``axis + diag * sqrt(2)``, and f is summed from pairs. The open list is an
indexed binary heap with decrease-key, ordered by f, ties to the larger g, so it never holds
more entries than the map has cells.

Nothing in ``plan()`` grows with the map: ``prepare()`` allocates every per-cell array once
(the jump table, and the search's g, parent, direction and heap-position arrays plus the heap),
and each search stamps the cells it touches with its own search id (uint32), so a cell's
scratch entries are valid only where its stamp equals the current id and nothing is cleared
between queries. ``expansions`` counts the jump points taken off the open list whose
successors were generated (the start included, the goal not).
"""

from __future__ import annotations

import threading

import numba
import numpy as np

from gridbench import moves as movement
from gridbench.api import (
    Budget,
    NotApplicable,
    PlanResult,
    Problem,
    SuiteInfo,
    parse_config,
    suite_aware,
)
from planners.astar import SearchConfig

# The eight steps of octile, in gridbench.moves.STEPS order: N, S, W, E, NW, NE, SW, SE.
_DROW8 = tuple(dr for dr, _ in movement.STEPS["octile"])
_DCOL8 = tuple(dc for _, dc in movement.STEPS["octile"])
_SQRT2 = movement.SQRT2
# came[] of the start: it has no direction, so all eight are its successors.
_START = 8
_NO_LIMIT = np.iinfo(np.int64).max
# Indices are cast to unsigned before use: numba then skips its negative-index wraparound
# (see planners.astar); every index used is non-negative.
_u = np.uint64
_MAX_STAMP = np.iinfo(np.uint32).max


@numba.njit(cache=True, nogil=True)
def _fill_jumps(free: np.ndarray, stride: int, jumps: np.ndarray) -> None:
    """Write the jump distance of every cell of the padded grid ``free`` (1 = free, rows of
    ``stride``, blocked border) and direction into ``jumps`` (cell * 8 + direction; 0 where the
    cell is blocked). Each distance is that of the next cell along the direction plus one, so
    cells are visited against the direction's step: one pass per direction."""
    n = len(free)
    steps = np.empty(8, dtype=np.int64)
    for k in range(8):
        steps[k] = _DROW8[k] * stride + _DCOL8[k]
    jumps[:] = 0
    for d in range(4):
        s = steps[d]
        side = 1 if d < 2 else stride  # the step across the line
        for i in range(n):
            x = n - 1 - i if s > 0 else i
            if not free[_u(x)]:
                continue
            y = x + s
            if not free[_u(y)]:
                continue
            forced = (free[_u(y + side)] and not free[_u(x + side)]) or (
                free[_u(y - side)] and not free[_u(x - side)]
            )
            if forced:
                jumps[_u(x * 8 + d)] = 1
            else:
                j = jumps[_u(y * 8 + d)]
                jumps[_u(x * 8 + d)] = j + 1 if j > 0 else j - 1
    for d in range(4, 8):
        v = (d - 4) >> 1  # its vertical component: N or S
        h = 2 + ((d - 4) & 1)  # its horizontal one: W or E
        sv = steps[v]
        sh = steps[h]
        s = sv + sh  # its sign is that of sv
        for i in range(n):
            x = n - 1 - i if s > 0 else i
            if not free[_u(x)]:
                continue
            y = x + s
            if not (free[_u(y)] and free[_u(x + sv)] and free[_u(x + sh)]):
                continue
            if jumps[_u(y * 8 + v)] > 0 or jumps[_u(y * 8 + h)] > 0:
                jumps[_u(x * 8 + d)] = 1
            else:
                j = jumps[_u(y * 8 + d)]
                jumps[_u(x * 8 + d)] = j + 1 if j > 0 else j - 1


@numba.njit(cache=True, nogil=True, inline="always")
def _before(f: np.ndarray, axis: np.ndarray, diag: np.ndarray, a: int, b: int) -> bool:
    """Whether node ``a`` leaves the open list before ``b``: smaller f, then larger g."""
    fa = f[_u(a)]
    fb = f[_u(b)]
    if fa != fb:
        return fa < fb
    return axis[_u(a)] + diag[_u(a)] * _SQRT2 > axis[_u(b)] + diag[_u(b)] * _SQRT2


@numba.njit(cache=True, nogil=True)
def _sift_up(
    heap: np.ndarray, pos: np.ndarray, f: np.ndarray, axis: np.ndarray, diag: np.ndarray, i: int
) -> None:
    """Move the heap's entry at ``i`` up to its place, keeping ``pos`` (node -> slot)."""
    node = heap[_u(i)]
    while i > 0:
        up = (i - 1) >> 1
        other = heap[_u(up)]
        if not _before(f, axis, diag, node, other):
            break
        heap[_u(i)] = other
        pos[_u(other)] = i
        i = up
    heap[_u(i)] = node
    pos[_u(node)] = i


@numba.njit(cache=True, nogil=True)
def _sift_down(
    heap: np.ndarray,
    pos: np.ndarray,
    f: np.ndarray,
    axis: np.ndarray,
    diag: np.ndarray,
    i: int,
    size: int,
) -> None:
    """Move the heap's entry at ``i`` down to its place among ``size`` entries."""
    node = heap[_u(i)]
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and _before(f, axis, diag, heap[_u(child + 1)], heap[_u(child)]):
            child += 1
        other = heap[_u(child)]
        if not _before(f, axis, diag, other, node):
            break
        heap[_u(i)] = other
        pos[_u(other)] = i
        i = child
    heap[_u(i)] = node
    pos[_u(node)] = i


@numba.njit(cache=True, nogil=True)
def _search(
    free: np.ndarray,
    jumps: np.ndarray,
    stamp: np.ndarray,
    axis: np.ndarray,
    diag: np.ndarray,
    parent: np.ndarray,
    came: np.ndarray,
    pos: np.ndarray,
    f: np.ndarray,
    heap: np.ndarray,
    stride: int,
    sid: int,
    start: int,
    goal: int,
    max_expansions: int,
) -> tuple[np.ndarray, int]:
    """A* over jump points from padded cell ``start`` to ``goal`` (search id ``sid``); (the path
    as (k, 2) unpadded rows and columns, or empty, and the expansions). Scratch entries of a
    cell (``axis``, ``diag``, ``parent``, ``came``, ``pos``: heap slot, -1 once closed, ``f``)
    are valid where ``stamp`` holds ``sid``."""
    expansions = 0
    if not free[_u(start)] or not free[_u(goal)]:
        return np.empty((0, 2), dtype=np.int64), expansions
    sr = start // stride
    gr = goal // stride
    gc = goal - gr * stride
    if start == goal:
        path = np.empty((1, 2), dtype=np.int64)
        path[0, 0] = sr - 1
        path[0, 1] = start - sr * stride - 1
        return path, expansions
    steps = np.empty(8, dtype=np.int64)
    for k in range(8):
        steps[k] = _DROW8[k] * stride + _DCOL8[k]
    stamp[_u(start)] = sid
    axis[_u(start)] = 0
    diag[_u(start)] = 0
    parent[_u(start)] = start
    came[_u(start)] = _START
    hr = abs(sr - gr)
    hc = abs(start - sr * stride - gc)
    lo = min(hr, hc)
    f[_u(start)] = (max(hr, hc) - lo) + lo * _SQRT2
    heap[0] = start
    pos[_u(start)] = 0
    size = 1
    found = False
    while size > 0:
        x = heap[0]
        size -= 1
        if size > 0:
            heap[0] = heap[_u(size)]
            _sift_down(heap, pos, f, axis, diag, 0, size)
        pos[_u(x)] = -1
        if x == goal:
            found = True
            break
        if expansions >= max_expansions:
            return np.empty((0, 2), dtype=np.int64), expansions
        expansions += 1
        r = x // stride
        c = x - r * stride
        d_in = np.int64(came[_u(x)])
        # The directions of x's successors, as a bit set.
        if d_in == _START:
            mask = 0xFF
        elif d_in < 4:
            mask = 1 << d_in
            first = 2 if d_in < 2 else 0  # the sides: W and E, or N and S
            for p in range(first, first + 2):
                beside = x + steps[p]
                if free[_u(beside)] and not free[_u(beside - steps[d_in])]:
                    vertical = d_in if d_in < 2 else p
                    horizontal = p if d_in < 2 else d_in
                    mask |= (1 << p) | (1 << (4 + 2 * vertical + horizontal - 2))
        else:
            mask = (1 << d_in) | (1 << ((d_in - 4) >> 1)) | (1 << (2 + ((d_in - 4) & 1)))
        a0 = axis[_u(x)]
        d0 = diag[_u(x)]
        for k in range(8):
            if not (mask >> k) & 1:
                continue
            j = jumps[_u(x * 8 + k)]
            reach = abs(j)
            dr = _DROW8[k]
            dc = _DCOL8[k]
            if k < 4:
                if dr != 0:
                    to_goal = (gr - r) * dr if gc == c else 0
                else:
                    to_goal = (gc - c) * dc if gr == r else 0
                if 0 < to_goal <= reach:
                    run = to_goal
                elif j > 0:
                    run = j
                else:
                    continue
                na = a0 + run
                nd = d0
            else:
                rows_to_goal = (gr - r) * dr
                cols_to_goal = (gc - c) * dc
                m = min(rows_to_goal, cols_to_goal)
                if 0 < m <= reach:
                    run = m
                elif j > 0:
                    run = j
                else:
                    continue
                na = a0
                nd = d0 + run
            y = x + run * steps[k]
            if stamp[_u(y)] == sid:
                if pos[_u(y)] < 0:
                    continue  # closed: the heuristic is consistent, so its g is optimal
                if not na + nd * _SQRT2 < axis[_u(y)] + diag[_u(y)] * _SQRT2:
                    continue
                slot = pos[_u(y)]
            else:
                stamp[_u(y)] = sid
                slot = size
                heap[_u(slot)] = y
                size += 1
            axis[_u(y)] = na
            diag[_u(y)] = nd
            parent[_u(y)] = x
            came[_u(y)] = k
            hr = abs(r + run * dr - gr)
            hc = abs(c + run * dc - gc)
            lo = min(hr, hc)
            # f summed as one pair, so that equal f are equal floats.
            f[_u(y)] = (na + max(hr, hc) - lo) + (nd + lo) * _SQRT2
            _sift_up(heap, pos, f, axis, diag, slot)
    if not found:
        return np.empty((0, 2), dtype=np.int64), expansions
    length = axis[_u(goal)] + diag[_u(goal)] + 1
    path = np.empty((length, 2), dtype=np.int64)
    i = length - 1
    y = goal
    r = gr
    c = gc
    path[_u(i), 0] = r - 1
    path[_u(i), 1] = c - 1
    while y != start:
        up = parent[_u(y)]
        ur = up // stride
        uc = up - ur * stride
        step_r = 1 if ur > r else (-1 if ur < r else 0)
        step_c = 1 if uc > c else (-1 if uc < c else 0)
        while r != ur or c != uc:
            r += step_r
            c += step_c
            i -= 1
            path[_u(i), 0] = r - 1
            path[_u(i), 1] = c - 1
        y = up
    return path, expansions


class JPSPlus:
    """JPS+ under ``octile``: jump distances per cell and direction built by ``prepare()``
    (once per map), then A* over jump points per query; optimal, ``expansions`` counts the jump
    points expanded. Keeps the index of the map prepared last; ``plan()`` prepares lazily when
    handed another grid (or is used without ``prepare()``). Calls are serialised by a lock,
    since every query reuses the map's scratch arrays."""

    def __init__(self, config: SearchConfig | None = None) -> None:
        self.config = config or SearchConfig()
        self._lock = threading.Lock()
        self._grid: np.ndarray | None = None
        self._moves = ""
        self._arrays: tuple[np.ndarray, ...] = ()
        self._stride = 0
        self._sid = 0

    def prepare(self, grid: np.ndarray, moves: str) -> int:
        """Build the jump-distance table and the search's scratch arrays for ``grid``; the bytes
        kept (0 under a movement model other than ``octile``, where nothing is built)."""
        with self._lock:
            return self._prepare(grid, moves)

    def _prepare(self, grid: np.ndarray, moves: str) -> int:
        self._grid = None
        self._arrays = ()
        if moves != "octile":
            self._grid = grid
            self._moves = moves
            return 0
        blocked = np.asarray(grid, dtype=np.bool_)
        height, width = blocked.shape
        stride = width + 2
        n = (height + 2) * stride
        if n * 8 >= 2**31:
            raise ValueError(f"a {height}x{width} grid is too large for jps-plus")
        free = np.zeros((height + 2, stride), dtype=np.uint8)
        free[1:-1, 1:-1] = ~blocked
        free = free.ravel()
        dtype = np.int16 if max(height, width) < np.iinfo(np.int16).max else np.int32
        jumps = np.empty(n * 8, dtype=dtype)
        _fill_jumps(free, stride, jumps)
        self._arrays = (
            free,
            jumps,
            np.zeros(n, dtype=np.uint32),  # stamp: search id of the last search to touch a cell
            np.empty(n, dtype=np.int32),  # axis steps of g
            np.empty(n, dtype=np.int32),  # diagonal steps of g
            np.empty(n, dtype=np.int32),  # parent
            np.empty(n, dtype=np.uint8),  # direction the cell was reached in
            np.empty(n, dtype=np.int32),  # heap slot, -1 once closed
            np.empty(n, dtype=np.float64),  # f
            np.empty(n, dtype=np.int32),  # the heap
        )
        self._stride = stride
        self._sid = 0
        self._grid = grid
        self._moves = moves
        return int(sum(a.nbytes for a in self._arrays))

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        """A shortest path under ``octile`` from ``problem.start`` to ``problem.goal``, or None
        if there is none; ValueError under another movement model.

        JPS+ is deterministic, so ``rng`` is unused; the runner enforces ``budget.time_s``.
        """
        if problem.moves != "octile":
            raise ValueError(f"jps-plus plans under octile only, not moves {problem.moves!r}")
        with self._lock:
            if problem.grid is not self._grid or problem.moves != self._moves:
                self._prepare(problem.grid, problem.moves)
            self._sid += 1
            if self._sid > _MAX_STAMP:
                self._arrays[2].fill(0)
                self._sid = 1
            stride = self._stride
            start = (problem.start[0] + 1) * stride + problem.start[1] + 1
            goal = (problem.goal[0] + 1) * stride + problem.goal[1] + 1
            limit = self.config.max_expansions
            path, expansions = _search(
                *self._arrays,
                stride,
                self._sid,
                start,
                goal,
                _NO_LIMIT if limit is None else limit,
            )
        if len(path):
            # Zipping the two columns' lists builds the tuples several times faster than a loop.
            cells = list(zip(path[:, 0].tolist(), path[:, 1].tolist(), strict=True))
            return PlanResult(path=cells, expansions=int(expansions))
        if limit is not None and expansions >= limit:
            failure = f"gave up after max_expansions={limit}"
        else:
            failure = "the goal is unreachable from the start"
        return PlanResult(path=None, expansions=int(expansions), failure=failure)


@suite_aware
def make(suite: SuiteInfo | None = None, **config: object) -> JPSPlus:
    """JPS+ (optimal under octile, compiled; jump distances per map); config: max_expansions."""
    planner = JPSPlus(parse_config(SearchConfig, config, "jps-plus"))
    if suite is not None and suite.moves != "octile":
        raise NotApplicable(f"jps-plus plans under octile only, not moves {suite.moves!r}")
    # Load the compiled kernels now (on a throwaway planner), so that no timed call pays for it.
    warm = JPSPlus()
    grid = np.zeros((3, 4), dtype=bool)
    grid[1, 1] = True
    warm.prepare(grid, "octile")
    warm.plan(Problem(grid, (0, 0), (2, 3), "octile"), Budget(), np.random.default_rng(0))
    return planner
