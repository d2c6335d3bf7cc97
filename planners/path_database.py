"""Compressed path database (CPD; Botea 2011, Strasser, Botea & Harabor 2015): a first-move
table per free cell, run-length encoded over a cell order, optimal under ``octile``, compiled
with numba.

``prepare()`` builds the whole database of the map, and its cost is what ``prepare_s`` and
``index_bytes`` report:

1. the free cells are numbered by a depth-first order (preorder, neighbours in
   ``gridbench.moves.STEPS["octile"]`` order, from the free cell nearest the middle of the map,
   then from the first unnumbered cell in row-major order for each further component); each
   tree of that search is a connected component, and its number is kept per cell, so a goal in
   another component is answered at once (path None, with the reason);
2. from every free cell s, one Dijkstra over the grid (octile steps, no corner cutting; costs as
   in ``planners.astar``: the exact pair (axis steps, diagonal steps), compared through the
   float ``axis + diag * sqrt(2)``, so equal costs are equal floats and ties are exact) gives
   for every target t the *set* of optimal first moves from s (a bit per direction: the
   direction itself at s's neighbours, and at every other cell the union of the sets of its
   optimal predecessors, final when the cell is settled since they all settle before it). Two
   FIFO queues, one per step cost, replace the heap, as in ``gridbench.oracle``: cells settle
   in order of cost and each queue's keys never decrease;
3. the row of s is run-length encoded over the cell order, greedily: a run keeps the
   intersection of the sets of its targets and ends where the next target's set would make it
   empty (the classic "wildcard" trick; greedy is optimal for a fixed order). s itself and the
   cells of other components are never asked for, so their set is all eight moves. A run is
   stored as one uint32, ``start_index << 3 | move`` (the lowest move of its intersection), and
   the runs of all sources lie in one flat array, with an int64 offset per source (CSR).

A query walks from the start: the current cell's runs are binary-searched for the last run
starting at or before the goal's index, its move is taken, and so on until the goal: a step
costs one binary search over that cell's runs, so nothing grows with the map (the path buffer
is allocated by ``prepare()``). ``expansions`` counts the cells whose runs were read (the path's
steps).

Cost and limits. Building is one Dijkstra per free cell, O(V^2) in time; memory is the runs (4
bytes each) plus about 34 bytes a free cell (offsets, components, the path buffer, and a cell
index per cell of the padded grid). ``max_cells`` (config, default
65 536) bounds the free cells of a map: over it ``prepare()`` raises ValueError naming the
count, and the runner records that map's queries as failures with the reason. Measured on this
project's shared 2-core machine (nice'd, other jobs running): the seven MovingAI maps up to
64x64 (at most 3 270 free cells) build in at most 0.32 s each, warehouse-10-20-10-2-1 (5 699)
and den312d (2 445) in 0.34 s and 0.08 s, Berlin_1_256 (47 540 free cells) in 49 to 70 s, into
21.9 MB (106.8 runs a cell). Time grows with V^2, so 65 536 free cells would take 1.5 to 2.2
minutes here: the default keeps every map it accepts inside the default ``budget.prepare_s``
(300 s) with room to spare on a slower machine.

The order: preorder DFS (from the free cell nearest the middle; a random root gives the same
counts within 2%) against row-major order, runs per cell on the shared maps: 6.7 against 22.9
(maze-32-32-2), 45.6 against 101.7 (random-64-64-20), 19.4 against 41.5 (den312d), 24.5
against 35.2 (empty-16-16), 67.5 against 114.2 (warehouse-10-20-10-2-1): DFS is the order used.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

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

# The eight steps of octile, in gridbench.moves.STEPS order: N, S, W, E, NW, NE, SW, SE.
_DROW8 = tuple(dr for dr, _ in movement.STEPS["octile"])
_DCOL8 = tuple(dc for _, dc in movement.STEPS["octile"])
_SQRT2 = movement.SQRT2
# Indices are cast to unsigned before use: numba then skips its negative-index wraparound
# (see planners.astar); every index used is non-negative.
_u = np.uint64
# A run's start index sits above its 3-bit move in a uint32.
_MAX_CELLS = 1 << 29


@dataclass(frozen=True)
class DatabaseConfig:
    """Settings of the path-database planner (the registry's ``**config``)."""

    max_cells: int = 65536
    """The most free cells a map may have for its database to be built (one Dijkstra each);
    ``prepare()`` refuses larger maps with a ValueError."""

    def __post_init__(self) -> None:
        if not 1 <= self.max_cells <= _MAX_CELLS:
            raise ValueError(
                f"config key 'max_cells' must be an integer in 1..{_MAX_CELLS}, "
                f"got {self.max_cells!r}"
            )


@numba.njit(cache=True, nogil=True)
def _steps(stride: int) -> np.ndarray:
    steps = np.empty(8, dtype=np.int64)
    for k in range(8):
        steps[k] = _DROW8[k] * stride + _DCOL8[k]
    return steps


@numba.njit(cache=True, nogil=True)
def _legal_moves(free: np.ndarray, stride: int) -> np.ndarray:
    """The legal octile moves of every cell of the padded grid ``free`` (1 = free, rows of
    ``stride``, blocked border), as a bit set per cell (bit k: STEPS order; 0 where blocked)."""
    n = len(free)
    steps = _steps(stride)
    legal = np.zeros(n, dtype=np.uint8)
    for x in range(stride, n - stride):
        if not free[_u(x)]:
            continue
        bits = 0
        for k in range(4):
            if free[_u(x + steps[k])]:
                bits |= 1 << k
        for k in range(4, 8):
            v = (k - 4) >> 1  # its vertical component: N or S
            h = 2 + ((k - 4) & 1)  # its horizontal one: W or E
            if free[_u(x + steps[k])] and (bits >> v) & 1 and (bits >> h) & 1:
                bits |= 1 << k
        legal[_u(x)] = bits
    return legal


@numba.njit(cache=True, nogil=True)
def _dfs_order(
    legal: np.ndarray, free: np.ndarray, stride: int, root: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Number the free cells of the padded grid by a preorder depth-first search from ``root``
    (then from each unnumbered cell in row-major order): (index per padded cell, -1 where
    blocked; the padded cell of each index; the component of each index)."""
    n = len(free)
    steps = _steps(stride)
    index = np.full(n, -1, dtype=np.int32)
    count = 0
    for x in range(n):
        count += free[_u(x)] != 0
    order = np.empty(count, dtype=np.int32)
    comp = np.empty(count, dtype=np.int32)
    stack = np.empty(count, dtype=np.int64)
    next_move = np.empty(count, dtype=np.uint8)
    numbered = 0
    components = 0
    for i in range(-1, n):
        x0 = root if i < 0 else i
        if not free[_u(x0)] or index[_u(x0)] >= 0:
            continue
        index[_u(x0)] = numbered
        order[_u(numbered)] = x0
        comp[_u(numbered)] = components
        numbered += 1
        stack[0] = x0
        next_move[0] = 0
        top = 1
        while top > 0:
            x = stack[_u(top - 1)]
            k = next_move[_u(top - 1)]
            if k == 8:
                top -= 1
                continue
            next_move[_u(top - 1)] = k + 1
            if not (legal[_u(x)] >> k) & 1:
                continue
            y = x + steps[k]
            if index[_u(y)] >= 0:
                continue
            index[_u(y)] = numbered
            order[_u(numbered)] = y
            comp[_u(numbered)] = components
            numbered += 1
            stack[_u(top)] = y
            next_move[_u(top)] = 0
            top += 1
        components += 1
    return index, order, comp


@numba.njit(cache=True, nogil=True)
def _first_moves(
    legal: np.ndarray,
    steps: np.ndarray,
    source: int,
    sid: int,
    stamp: np.ndarray,
    done: np.ndarray,
    axis: np.ndarray,
    diag: np.ndarray,
    cost: np.ndarray,
    moves: np.ndarray,
    queue_a: np.ndarray,
    queue_d: np.ndarray,
    key_a: np.ndarray,
    key_d: np.ndarray,
) -> None:
    """Dijkstra from padded cell ``source`` (search id ``sid``): for every cell reached
    (``stamp`` == sid), its cost (``axis``, ``diag``, ``cost``) and in ``moves`` the set of
    optimal first moves from the source (bit k: STEPS order; 0 at the source). ``done`` marks
    settled cells. Two FIFO queues, one per step cost, with lazy deletion."""
    stamp[_u(source)] = sid
    axis[_u(source)] = 0
    diag[_u(source)] = 0
    cost[_u(source)] = 0.0
    moves[_u(source)] = 0
    queue_a[0] = source
    key_a[0] = 0.0
    head_a, tail_a = 0, 1
    head_d, tail_d = 0, 0
    while head_a < tail_a or head_d < tail_d:
        if head_d == tail_d or (head_a < tail_a and key_a[_u(head_a)] <= key_d[_u(head_d)]):
            x = queue_a[_u(head_a)]
            head_a += 1
        else:
            x = queue_d[_u(head_d)]
            head_d += 1
        if done[_u(x)] == sid:
            continue
        done[_u(x)] = sid
        bits = legal[_u(x)]
        a0 = axis[_u(x)]
        d0 = diag[_u(x)]
        inherited = moves[_u(x)]
        for k in range(8):
            if not (bits >> k) & 1:
                continue
            y = x + steps[k]
            if done[_u(y)] == sid:
                continue
            na = a0 + (k < 4)
            nd = d0 + (k >= 4)
            nc = na + nd * _SQRT2
            first = np.uint8(1 << k) if x == source else inherited
            if stamp[_u(y)] == sid:
                old = cost[_u(y)]
                if nc == old:
                    moves[_u(y)] |= first  # another optimal predecessor: its first moves too
                    continue
                if nc > old:
                    continue
            stamp[_u(y)] = sid
            axis[_u(y)] = na
            diag[_u(y)] = nd
            cost[_u(y)] = nc
            moves[_u(y)] = first
            if k < 4:
                queue_a[_u(tail_a)] = y
                key_a[_u(tail_a)] = nc
                tail_a += 1
            else:
                queue_d[_u(tail_d)] = y
                key_d[_u(tail_d)] = nc
                tail_d += 1


@numba.njit(cache=True, nogil=True)
def _build(legal: np.ndarray, stride: int, order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The compressed database: (offsets, int64 per source index plus one; runs, uint32
    ``start_index << 3 | move``), the runs of source i at ``offsets[i]:offsets[i + 1]``."""
    n = len(legal)
    count = len(order)
    steps = _steps(stride)
    stamp = np.full(n, -1, dtype=np.int32)
    done = np.full(n, -1, dtype=np.int32)
    axis = np.empty(n, dtype=np.int32)
    diag = np.empty(n, dtype=np.int32)
    cost = np.empty(n, dtype=np.float64)
    moves = np.empty(n, dtype=np.uint8)
    # Each cell enters a queue at most once per in-step of that cost: 4 of each.
    queue_a = np.empty(4 * count + 1, dtype=np.int32)
    queue_d = np.empty(4 * count + 1, dtype=np.int32)
    key_a = np.empty(4 * count + 1, dtype=np.float64)
    key_d = np.empty(4 * count + 1, dtype=np.float64)
    offsets = np.empty(count + 1, dtype=np.int64)
    runs = np.empty(max(16, 4 * count), dtype=np.uint32)
    total = 0
    for s in range(count):
        source = order[_u(s)]
        _first_moves(
            legal, steps, source, s, stamp, done, axis, diag, cost, moves,
            queue_a, queue_d, key_a, key_d,
        )  # fmt: skip
        offsets[_u(s)] = total
        # Greedy run-length encoding over the order: a run keeps the intersection of its
        # targets' sets; the source and unreached cells take any move.
        current = np.uint8(0xFF)
        wanted = current
        begin = 0
        for i in range(count + 1):
            if i < count:
                t = order[_u(i)]
                wanted = moves[_u(t)] if stamp[_u(t)] == s and t != source else np.uint8(0xFF)
                if not wanted:
                    raise RuntimeError("path-database: a reached cell without a first move")
                if current & wanted:
                    current &= wanted
                    continue
            if total == len(runs):
                grown = np.empty(2 * len(runs), dtype=np.uint32)
                grown[:total] = runs
                runs = grown
            move = 0
            while not (current >> move) & 1:
                move += 1
            runs[_u(total)] = (np.uint32(begin) << np.uint32(3)) | np.uint32(move)
            total += 1
            if i < count:
                begin = i
                current = wanted
    offsets[_u(count)] = total
    return offsets, runs[:total].copy()


@numba.njit(cache=True, nogil=True)
def _walk(
    index: np.ndarray,
    comp: np.ndarray,
    offsets: np.ndarray,
    runs: np.ndarray,
    path: np.ndarray,
    stride: int,
    start: int,
    goal: int,
) -> int:
    """Follow the first moves from padded cell ``start`` to ``goal``, writing (row, column)
    rows of the unpadded grid into ``path``; the cells written (0: the goal lies in another
    component; -1: a walk into a blocked cell or longer than the map, which would be a bug)."""
    target = index[_u(goal)]
    if comp[_u(index[_u(start)])] != comp[_u(target)]:
        return 0
    steps = _steps(stride)
    key = (np.uint32(target) << np.uint32(3)) | np.uint32(7)
    x = start
    r = x // stride
    path[0, 0] = r - 1
    path[0, 1] = x - r * stride - 1
    n = 1
    while x != goal:
        if n == len(path):
            return -1
        i = index[_u(x)]
        lo = offsets[_u(i)]
        hi = offsets[_u(i + 1)]
        # The last run starting at or before the target (the first starts at 0).
        while hi - lo > 1:
            mid = (lo + hi) >> 1
            if runs[_u(mid)] <= key:
                lo = mid
            else:
                hi = mid
        x += steps[_u(runs[_u(lo)] & np.uint32(7))]
        if index[_u(x)] < 0:
            return -1
        r = x // stride
        path[_u(n), 0] = r - 1
        path[_u(n), 1] = x - r * stride - 1
        n += 1
    return n


class PathDatabase:
    """A compressed path database under ``octile``: the first-move table of every free cell,
    run-length encoded, built by ``prepare()`` (once per map), then a walk of table lookups per
    query; optimal. Keeps the database of the map prepared last; ``plan()`` prepares lazily when
    handed another grid (or is used without ``prepare()``). Calls are serialised by a lock,
    since every query writes the map's path buffer."""

    def __init__(self, config: DatabaseConfig | None = None) -> None:
        self.config = config or DatabaseConfig()
        self._lock = threading.Lock()
        self._grid: np.ndarray | None = None
        self._moves = ""
        self._arrays: tuple[np.ndarray, ...] = ()
        self._stride = 0
        self.cells = 0
        """Free cells of the prepared map (its sources and targets)."""
        self.runs = 0
        """Runs of its database, over all sources."""

    def prepare(self, grid: np.ndarray, moves: str) -> int:
        """Build the compressed path database of ``grid`` (bool, True = blocked); the bytes kept
        (0 under a movement model other than ``octile``, where nothing is built). ValueError
        when the map has more than ``max_cells`` free cells."""
        with self._lock:
            return self._prepare(grid, moves)

    def _prepare(self, grid: np.ndarray, moves: str) -> int:
        self._grid = None
        self._arrays = ()
        self.cells = self.runs = 0
        if moves != "octile":
            self._grid = grid
            self._moves = moves
            return 0
        blocked = np.asarray(grid, dtype=np.bool_)
        height, width = blocked.shape
        count = int(blocked.size - np.count_nonzero(blocked))
        limit = self.config.max_cells
        if count > limit:
            raise ValueError(
                f"path-database: {count} free cells > max_cells={limit} (building its database "
                f"takes one Dijkstra per free cell; set max_cells to build it anyway)"
            )
        stride = width + 2
        n = (height + 2) * stride
        if n >= 2**31:
            raise ValueError(f"a {height}x{width} grid is too large for path-database")
        free = np.zeros((height + 2, stride), dtype=np.uint8)
        free[1:-1, 1:-1] = ~blocked
        free = free.ravel()
        legal = _legal_moves(free, stride)
        # The DFS starts at the free cell nearest the middle of the map.
        root = 0
        if count:
            cells = np.argwhere(~blocked)
            middle = np.abs(cells - np.array([height // 2, width // 2])).sum(axis=1).argmin()
            root = int((cells[middle, 0] + 1) * stride + cells[middle, 1] + 1)
        index, order, comp = _dfs_order(legal, free, stride, root)
        offsets, runs = _build(legal, stride, order)
        path = np.empty((max(count, 1), 2), dtype=np.int64)
        self._arrays = (index, comp, offsets, runs, path)
        self._stride = stride
        self._grid = grid
        self._moves = moves
        self.cells = count
        self.runs = len(runs)
        return int(sum(a.nbytes for a in self._arrays))

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        """A shortest path under ``octile`` from ``problem.start`` to ``problem.goal``, or None
        if there is none; ValueError under another movement model.

        The walk is deterministic, so ``rng`` is unused; the runner enforces ``budget.time_s``.
        """
        if problem.moves != "octile":
            raise ValueError(f"path-database plans under octile only, not moves {problem.moves!r}")
        with self._lock:
            if problem.grid is not self._grid or problem.moves != self._moves:
                self._prepare(problem.grid, problem.moves)
            stride = self._stride
            start = (problem.start[0] + 1) * stride + problem.start[1] + 1
            goal = (problem.goal[0] + 1) * stride + problem.goal[1] + 1
            index, comp, offsets, runs, path = self._arrays
            n = _walk(index, comp, offsets, runs, path, stride, start, goal)
            if n > 0:
                # Zipping the two columns' lists builds the tuples several times faster.
                cells = list(zip(path[:n, 0].tolist(), path[:n, 1].tolist(), strict=True))
        if n > 0:
            return PlanResult(path=cells, expansions=n - 1)
        if n < 0:  # a bug: the first moves led into a wall or round in circles
            raise RuntimeError(f"path-database lost its way from {problem.start} to {problem.goal}")
        return PlanResult(path=None, failure="the goal is unreachable from the start")


@suite_aware
def make(suite: SuiteInfo | None = None, **config: object) -> PathDatabase:
    """Compressed path database (optimal under octile, compiled; first-move runs per map)."""
    planner = PathDatabase(parse_config(DatabaseConfig, config, "path-database"))
    if suite is not None and suite.moves != "octile":
        raise NotApplicable(f"path-database plans under octile only, not moves {suite.moves!r}")
    # Load the compiled kernels now (on a throwaway planner), so that no timed call pays for it.
    warm = PathDatabase()
    grid = np.zeros((3, 4), dtype=bool)
    grid[1, 1] = True
    warm.prepare(grid, "octile")
    warm.plan(Problem(grid, (0, 0), (2, 3), "octile"), Budget(), np.random.default_rng(0))
    return planner
