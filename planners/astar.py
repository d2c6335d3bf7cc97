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

``expansions`` counts nodes taken off the open list (A*, Dijkstra) or queue (BFS) whose
neighbours were generated; the goal itself is not expanded, so ``start == goal`` costs zero
expansions.

A* under ``octile`` is jump point search (Harabor & Grastien 2011, without corner cutting), with
the two improvements of Harabor & Grastien 2014 that need no preprocessing: straight runs scan
the grid as 64-cell words of bits, and the cells of a diagonal run never enter the open list
(the jump points its straight runs find are successors of the node it started from). Only jump
points enter its open list, so its ``expansions`` count the jump points taken off it (the start
included, the goal not), and its path is expanded back into unit steps. It finds an optimal path
like plain A*, expanding far fewer nodes; its open list is a radix heap on exact f, where ties
on f go to the entry pushed last. Dijkstra (``bfs`` under ``octile``) stays a cell-by-cell
search.

Per-map work is done once, in ``prepare(grid, moves)`` (the contract's optional per-map step, timed
apart from ``plan()``): a copy of the grid (and, for jump points, its bit lines and their stop
words), every per-cell array of the search (g, parent, closed state), the open list's storage, a
buffer for the path, and, on maps of at most ``_CELL_TABLE_CELLS`` cells, the cells as (row, col)
tuples in an object array, from which numpy takes a path's list. Each movement model's state is one
int64 array (``_pack``: a header, then its segments), so a kernel call unboxes one array, and the
kernel reads its segments through unowned views of it (``_part``). ``plan()`` reuses it without
clearing anything: each search takes a new search id, and a cell's g, parent and closed state are
valid only where its uint32 stamp holds a mark of the current id (ids start again from 1, after one
clearing of the stamps, when they would overflow); the open-list heads that outlive a search are
reset from the range it used. So a query costs what its search touches, not the size of the map.
Since stamps are valid for any map, the state of the map prepared before is reused for the next map
of the same shape and model (only the map's own segments are rewritten).

``plan()`` on a problem whose grid is not the object prepared last (``is``), or under another
model, prepares that grid first, without the cell tuples (the kernel then writes (row, col) pairs);
the grid must not be changed in place between queries: the same object is the same map. The
prepared state is kept per thread (``threading.local``), so concurrent ``plan()`` calls from
several threads stay correct (the compiled kernels release the GIL), each thread preparing its own
copy.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np
from numba.core import cgutils
from numba.cpython.unsafe.numbers import leading_zeros, trailing_zeros
from numba.extending import intrinsic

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

# A map's state (``_pack``): one int64 array, a header, then its segments. The header holds the
# current search id, the grid's height and width, the open list's capacity (in entries), two
# words of the model's own, the number of segments (the last is the path), whether the path is
# written as (row, col) pairs (else as flat indices), then per segment its offset in int64 words
# and its length in elements of its dtype. One array argument instead of
# a dozen makes a kernel call about 0.7 us cheaper (numba unboxes each array argument).
_SID, _HEIGHT, _WIDTH, _CAPACITY, _EXTRA, _EXTRA2, _COUNT, _PAIRS = range(8)
_SEGMENTS = 8
_ITEMSIZE = {np.uint8: 1, np.uint32: 4, np.int32: 4, np.int64: 8, np.float64: 8}
_MAX_STAMP = np.iinfo(np.uint32).max
# What a kernel returns as the path's length instead of one: the open list was short of room
# (the caller grows it and searches again), start or goal outside the grid.
_SHORT = -1
_OUTSIDE = -2
# Maps up to this many cells keep their cells as (row, col) tuples (64 bytes a cell), from which
# numpy picks a path's list: 2.3x faster than building its tuples per query (166 cells).
_CELL_TABLE_CELLS = 1 << 18


@dataclass(frozen=True)
class SearchConfig:
    """Settings of the A* and BFS planners (the registry's ``**config``)."""

    max_expansions: int | None = None
    """Give up (path None) after expanding this many nodes; None means search until done."""

    def __post_init__(self) -> None:
        # The compiled search counts in int64: a larger limit cannot be passed to it.
        if self.max_expansions is not None and not 0 <= self.max_expansions <= _NO_LIMIT:
            raise ValueError(
                f"config key 'max_expansions' must be a non-negative integer at most "
                f"{_NO_LIMIT} (2**63 - 1) or null, got {self.max_expansions!r}"
            )


def _pack(
    height: int,
    width: int,
    segments: list[tuple[int, type]],
    stamps: int,
    reuse: np.ndarray | None,
) -> np.ndarray:
    """A state for a ``height`` x ``width`` grid with room for ``segments`` (each a count and a
    numpy dtype), each starting on an int64 word; ``_view`` reads one back. Only the header and
    segment ``stamps`` (the stamps) are zeroed: a kernel reads no other entry before it wrote it
    in the same search, or its builder did (zeroing the rest cost 10 us on a 128x128 map).

    ``reuse``, the state of the map prepared before under the same model, is returned as it is
    when its layout is this one (a map of the same shape): its search id and stamps are valid for
    any map, and its memory is already mapped and in cache (fresh memory cost more in page faults
    than the search on a 128x128 map); the builder then writes the new map's segments."""
    at = _SEGMENTS + 2 * len(segments)
    header = [0] * at  # a list: building and comparing it is several us faster than in numpy
    header[_HEIGHT] = height
    header[_WIDTH] = width
    header[_COUNT] = len(segments)
    offset = at
    for i, (count, dtype) in enumerate(segments):
        header[_SEGMENTS + 2 * i] = offset
        header[_SEGMENTS + 2 * i + 1] = count
        offset += (count * _ITEMSIZE[dtype] + 7) >> 3
    if reuse is not None and len(reuse) == offset:
        old = reuse[:at].tolist()
        old[_SID] = old[_CAPACITY] = old[_EXTRA] = old[_EXTRA2] = old[_PAIRS] = 0
        if old == header:
            return reuse
    mem = np.empty(offset, dtype=np.int64)
    mem[:at] = header
    _view(mem, stamps, np.uint32)[:] = 0
    return mem


def _view(mem: np.ndarray, i: int, dtype: type) -> np.ndarray:
    """Segment ``i`` of the state ``mem`` as an array of ``dtype`` (Python side)."""
    at, count = mem[_SEGMENTS + 2 * i : _SEGMENTS + 2 * i + 2].tolist()
    at *= 8 // _ITEMSIZE[dtype]
    return mem.view(dtype)[at : at + count]


@intrinsic
def _unowned(typingctx, array):  # noqa: ANN001, ANN202 (numba's intrinsic signature)
    """``array`` without its reference: the same data, shape and strides, and no meminfo, so
    numba's reference counting skips it (an atomic increment and decrement per array and exit
    otherwise, about 8 ns each). Only for views of a kernel's argument, which outlives them."""

    def codegen(context, builder, signature, args):  # noqa: ANN001, ANN202
        source = context.make_array(array)(context, builder, args[0])
        view = context.make_array(array)(context, builder)
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        view.nitems = source.nitems
        view.itemsize = source.itemsize
        view.data = source.data
        view.shape = source.shape
        view.strides = source.strides
        return view._getvalue()

    return array(array), codegen


@numba.njit(cache=True, nogil=True, inline="always")
def _as(mem: np.ndarray, dtype: type) -> np.ndarray:
    """The whole state ``mem`` as an array of ``dtype``, unowned (see ``_part``)."""
    return _unowned(mem.view(dtype))


@numba.njit(cache=True, nogil=True, inline="always")
def _part(base: np.ndarray, mem: np.ndarray, i: int) -> np.ndarray:
    """Segment ``i`` of the state ``mem``, read through ``base``: ``mem`` itself or the whole of
    it as another dtype (``_as``). A kernel makes one view per dtype and slices them, unowned:
    in numba a view (``.view``, ``.reshape``) costs about 20-50 ns, a slice a few, and each
    owned array an atomic reference count at every exit."""
    at = mem[_u(_SEGMENTS + 2 * i)] * (8 // base.itemsize)
    return _unowned(base[at : at + mem[_u(_SEGMENTS + 2 * i + 1)]])


@numba.njit(cache=True, nogil=True, inline="always")
def _outside(mem: np.ndarray, sr: int, sc: int, gr: int, gc: int) -> bool:
    """Whether start (sr, sc) or goal (gr, gc) lies outside the state's grid."""
    height = mem[_HEIGHT]
    width = mem[_WIDTH]
    return not (0 <= sr < height and 0 <= sc < width and 0 <= gr < height and 0 <= gc < width)


@numba.njit(cache=True, nogil=True, inline="always")
def _new_search(mem: np.ndarray, stamp: np.ndarray, marks: int) -> int:
    """The id of a new search that stamps cells with ``marks`` values (mark m of search s is
    s * marks + m); when the largest would not fit a uint32, the stamps are cleared once and ids
    start again from 1, so no stamp left by an earlier search equals a mark of this one."""
    sid = mem[_SID] + 1
    if sid * marks + marks - 1 > _MAX_STAMP:
        stamp[:] = 0
        sid = 1
    mem[_SID] = sid
    return sid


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
def _chain_length(parent: np.ndarray, goal: int) -> int:
    """The number of cells from the start (its own parent) to ``goal`` along ``parent``: BFS
    keeps no distances (one store less per cell reached) and counts the path instead."""
    length = 1
    cell = goal
    while parent[_u(cell)] != cell:
        cell = parent[_u(cell)]
        length += 1
    return length


@numba.njit(cache=True, nogil=True)
def _trace(
    parent: np.ndarray, path: np.ndarray, goal: int, length: int, width: int, pairs: int
) -> int:
    """Write the ``length`` cells ending at ``goal``, following ``parent``, into ``path``, start
    first: as (row, col) pairs if ``pairs``, else as flat indices (rows of ``width``);
    ``length``."""
    cell = goal
    for i in range(length - 1, -1, -1):
        if pairs:
            r = cell // width
            path[_u(2 * i)] = r
            path[_u(2 * i + 1)] = cell - r * width
        else:
            path[_u(i)] = cell
        cell = parent[_u(cell)]
    return length


def _state_4(grid: np.ndarray, heap: int, reuse: np.ndarray | None) -> np.ndarray:
    """The state of ``_astar`` (``heap`` > 0: heap slots per cell) or of ``_bfs_path`` and
    ``_bfs_moore`` (``heap`` = 0: a queue instead): the grid, stamps, g (none for BFS), parent,
    open list, path."""
    n = grid.size
    segments = [(n, np.uint8), (n, np.uint32), (n if heap else 0, np.int32), (n, np.int32)]
    if heap:
        # Lazy deletion: a node is pushed again when its g improves. Every push comes from
        # expanding one of its neighbours, and each node is expanded once, so heap * n + 1 slots
        # suffice (heap: the neighbours a cell has).
        segments += [(heap * n + 1, np.int64), (heap * n + 1, np.int32)]
    else:
        segments += [(n, np.int32), (0, np.int32)]
    mem = _pack(*grid.shape, [*segments, (2 * n, np.int64)], 1, reuse)
    _view(mem, 0, np.uint8)[:n] = grid.ravel()
    return mem


@numba.njit(cache=True, nogil=True)
def _astar(
    mem: np.ndarray, sr: int, sc: int, gr: int, gc: int, max_expansions: int
) -> tuple[int, int]:
    """A* from (sr, sc) to (gr, gc) on the state ``mem`` (``_state_4``); (length of the path
    written into its path segment, 0 if none or ``_OUTSIDE``; expansions)."""
    if _outside(mem, sr, sc, gr, gc):
        return _OUTSIDE, 0
    height = mem[_HEIGHT]
    width = mem[_WIDTH]
    # The state as each dtype its segments have (see _part).
    u8 = _as(mem, np.uint8)
    u32 = _as(mem, np.uint32)
    i32 = _as(mem, np.int32)
    flat = _part(u8, mem, 0)
    stamp = _part(u32, mem, 1)
    g = _part(i32, mem, 2)
    parent = _part(i32, mem, 3)
    keys = _part(mem, mem, 4)
    cells = _part(i32, mem, 5)
    path = _part(mem, mem, 6)
    start = sr * width + sc
    goal = gr * width + gc
    expansions = 0
    if flat[_u(start)] or flat[_u(goal)]:
        return 0, expansions
    # A cell's g and parent are this search's where its stamp is `seen` or `shut` (closed).
    sid = _new_search(mem, stamp, 2)
    seen = 2 * sid
    shut = seen + 1
    # key = f * scale - g with scale > any g: orders by f, then by larger g.
    scale = height * width + 1
    h0 = abs(sr - gr) + abs(sc - gc)
    stamp[_u(start)] = seen
    g[_u(start)] = 0
    parent[_u(start)] = start
    size = _heap_push(keys, cells, 0, h0 * scale, start)
    while size > 0:
        cell, size = _heap_pop(keys, cells, size)
        if stamp[_u(cell)] == shut:
            continue
        if cell == goal:
            return _trace(parent, path, goal, g[_u(goal)] + 1, width, mem[_PAIRS]), expansions
        if expansions >= max_expansions:
            break
        stamp[_u(cell)] = shut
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
            if flat[_u(nb)]:
                continue
            mark = stamp[_u(nb)]
            if mark == shut:
                continue
            if mark != seen or g_next < g[_u(nb)]:
                stamp[_u(nb)] = seen
                g[_u(nb)] = g_next
                parent[_u(nb)] = cell
                f = g_next + abs(nr - gr) + abs(nc - gc)
                size = _heap_push(keys, cells, size, f * scale - g_next, nb)
    return 0, expansions


# One skeleton for the breadth-first searches of the unit-cost models ("4", "moore"): the step
# table is the only difference, frozen into each kernel as constants (a closure's tuples, like a
# global's). The generated kernels compile to the same machine code as the two hand-written ones
# they replaced (x86-64 assembly compared line by line: only the name string differs, and the
# name is kept), and time the same: median us per query over 21 interleaved rounds of 500
# random queries (20% obstacles), hand-written vs generated, ratio: 64x64 "4" 71.2 vs 69.7
# (0.98), "moore" 95.7 vs 94.8 (0.99); 256x256 "4" 699 vs 707 (1.01), "moore" 1334 vs 1261
# (0.95); a second run, 31 rounds: 0.975, 0.996, 1.014, 0.997. Noise (2-core shared machine,
# 2026-12-24; rerun with tests/benchmarks/test_bench_search_template.py, which keeps the
# hand-written pair as its baseline).
# A* is not generated this way: under "4" its open list is a binary heap on f * scale - g,
# under "moore" an exact three-level bucket queue, so the two share only the neighbour loop.
def _bfs_kernel(steps: tuple[tuple[int, int], ...], name: str) -> _Kernel:
    """The breadth-first search kernel, called ``name``, of the unit-cost movement model whose
    moves are ``steps`` ((row, col) offsets, in the order neighbours are generated), on the
    state ``mem`` (``_state_4`` with a queue); same return value as ``_astar``."""
    drow = tuple(dr for dr, _ in steps)
    dcol = tuple(dc for _, dc in steps)
    count = len(steps)

    def bfs(
        mem: np.ndarray, sr: int, sc: int, gr: int, gc: int, max_expansions: int
    ) -> tuple[int, int]:
        if _outside(mem, sr, sc, gr, gc):
            return _OUTSIDE, 0
        height = mem[_HEIGHT]
        width = mem[_WIDTH]
        # The state as each dtype its segments have (see _part).
        u8 = _as(mem, np.uint8)
        u32 = _as(mem, np.uint32)
        i32 = _as(mem, np.int32)
        flat = _part(u8, mem, 0)
        stamp = _part(u32, mem, 1)
        parent = _part(i32, mem, 3)
        queue = _part(i32, mem, 4)
        path = _part(mem, mem, 6)
        start = sr * width + sc
        goal = gr * width + gc
        expansions = 0
        if flat[_u(start)] or flat[_u(goal)]:
            return 0, expansions
        seen = _new_search(mem, stamp, 1)  # a cell's parent is valid where stamped
        stamp[_u(start)] = seen
        parent[_u(start)] = start
        queue[0] = start
        head = 0
        tail = 1
        while head < tail:
            cell = queue[_u(head)]
            head += 1
            if cell == goal:
                length = _chain_length(parent, goal)
                return _trace(parent, path, goal, length, width, mem[_PAIRS]), expansions
            if expansions >= max_expansions:
                break
            expansions += 1
            r = cell // width
            c = cell - r * width
            for k in range(count):
                nr = r + drow[k]
                nc = c + dcol[k]
                if nr < 0 or nr >= height or nc < 0 or nc >= width:
                    continue
                nb = nr * width + nc
                if stamp[_u(nb)] != seen and not flat[_u(nb)]:
                    stamp[_u(nb)] = seen
                    parent[_u(nb)] = cell
                    queue[_u(tail)] = nb
                    tail += 1
        return 0, expansions

    # Named like a module-level kernel: in profiles, numba's messages and its cache files.
    bfs.__name__ = bfs.__qualname__ = name
    return numba.njit(cache=True, nogil=True)(bfs)


_bfs_path = _bfs_kernel(movement.STEPS["4"], "_bfs_path")
_bfs_moore = _bfs_kernel(movement.STEPS["moore"], "_bfs_moore")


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


def _state_moore(grid: np.ndarray, reuse: np.ndarray | None) -> np.ndarray:
    """The state of ``_astar_moore``: the grid, stamps, g, parent, the bucket queue's stack
    heads (3 levels x max(height, width) values of h, all empty), its entries, its level sizes
    and smallest h, the path."""
    n = grid.size
    side = max(grid.shape)
    # At most eight pushes per expansion plus the start: 8n + 1 entries suffice (see _astar).
    mem = _pack(
        *grid.shape,
        [
            (n, np.uint8),
            (n, np.uint32),
            (n, np.int32),
            (n, np.int32),
            (3 * side, np.int32),
            (8 * n + 1, np.int32),
            (8 * n + 1, np.int32),
            (6, np.int64),
            (2 * n, np.int64),
        ],
        1,
        reuse,
    )
    _view(mem, 0, np.uint8)[:n] = grid.ravel()
    _view(mem, 4, np.int32)[:] = -1
    return mem


@numba.njit(cache=True, nogil=True)
def _astar_moore(
    mem: np.ndarray, sr: int, sc: int, gr: int, gc: int, max_expansions: int
) -> tuple[int, int]:
    """A* under ``moore`` (eight unit steps, corners may be cut) with the Chebyshev heuristic,
    on the state ``mem`` (``_state_moore``); same return value as ``_astar``.

    The open list is a bucket queue, exact and O(1) per operation. A step costs 1 and changes
    the Chebyshev distance by at most 1, so f rises by 0, 1 or 2 along it: every entry's f lies
    in [F, F + 2], F being the f of the node under expansion, and three f-levels (f mod 3)
    suffice. Each level holds one LIFO stack per h, popped smallest h first: ties on f go to the
    larger g = f - h. The stacks left non-empty when the search stops are emptied from the range
    of h it pushed, which is at most its expansions + 2 wide (the h of neighbours differ by at
    most 1).
    """
    if _outside(mem, sr, sc, gr, gc):
        return _OUTSIDE, 0
    height = mem[_HEIGHT]
    width = mem[_WIDTH]
    # The state as each dtype its segments have (see _part).
    u8 = _as(mem, np.uint8)
    u32 = _as(mem, np.uint32)
    i32 = _as(mem, np.int32)
    flat = _part(u8, mem, 0)
    stamp = _part(u32, mem, 1)
    g = _part(i32, mem, 2)
    parent = _part(i32, mem, 3)
    side = max(height, width)  # every h is below it
    head = _part(i32, mem, 4)  # top entry of stack (level, h), at level * side + h
    entry_cell = _part(i32, mem, 5)
    entry_next = _part(i32, mem, 6)
    levels = _part(mem, mem, 7)
    level_size = levels[0:3]
    level_min_h = levels[3:6]  # no stack of the level below it is non-empty
    path = _part(mem, mem, 8)
    start = sr * width + sc
    goal = gr * width + gc
    expansions = 0
    if flat[_u(start)] or flat[_u(goal)]:
        return 0, expansions
    sid = _new_search(mem, stamp, 2)
    seen = 2 * sid
    shut = seen + 1
    for level in range(3):
        level_size[_u(level)] = 0
        level_min_h[_u(level)] = side
    # The entries: a cell and the entry below it on its stack; popped entries are reused.
    free = -1
    used = 1
    f_now = max(abs(sr - gr), abs(sc - gc))
    h_low = f_now  # the range of h pushed
    h_high = f_now
    stamp[_u(start)] = seen
    g[_u(start)] = 0
    parent[_u(start)] = start
    entry_cell[0] = start
    entry_next[0] = -1
    head[_u((f_now % 3) * side + f_now)] = 0
    level_size[_u(f_now % 3)] = 1
    level_min_h[_u(f_now % 3)] = f_now
    total = 1
    length = 0
    while total > 0:
        level = f_now % 3
        while level_size[_u(level)] == 0:
            f_now += 1
            level = f_now % 3
        h = level_min_h[_u(level)]
        while head[_u(level * side + h)] < 0:
            h += 1
        entry = head[_u(level * side + h)]
        head[_u(level * side + h)] = entry_next[_u(entry)]
        level_size[_u(level)] -= 1
        level_min_h[_u(level)] = h if level_size[_u(level)] else side
        total -= 1
        cell = entry_cell[_u(entry)]
        entry_next[_u(entry)] = free
        free = entry
        if stamp[_u(cell)] == shut:
            continue
        if cell == goal:
            length = _trace(parent, path, goal, g[_u(goal)] + 1, width, mem[_PAIRS])
            break
        if expansions >= max_expansions:
            break
        stamp[_u(cell)] = shut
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
            if flat[_u(nb)]:
                continue
            mark = stamp[_u(nb)]
            if mark == shut:
                continue
            if mark != seen or g_next < g[_u(nb)]:
                stamp[_u(nb)] = seen
                g[_u(nb)] = g_next
                parent[_u(nb)] = cell
                h = max(abs(nr - gr), abs(nc - gc))
                h_low = min(h_low, h)
                h_high = max(h_high, h)
                level = (g_next + h) % 3
                if free >= 0:
                    entry = free
                    free = entry_next[_u(entry)]
                else:
                    entry = used
                    used += 1
                entry_cell[_u(entry)] = nb
                entry_next[_u(entry)] = head[_u(level * side + h)]
                head[_u(level * side + h)] = entry
                level_size[_u(level)] += 1
                if h < level_min_h[_u(level)]:
                    level_min_h[_u(level)] = h
                total += 1
    if total > 0:
        for level in range(3):
            for h in range(h_low, h_high + 1):
                head[_u(level * side + h)] = -1
    return length, expansions


# Buckets per unit of cost in the octile open list (a power of two: f * it is exact).
_OCTILE_BUCKETS = 16.0


# The ring of buckets of the octile open list: every entry's f lies within 2 sqrt(2) of the f
# under expansion (see _octile_search).
_OCTILE_RING = int(2.0 * _SQRT2 * _OCTILE_BUCKETS) + 3


def _state_octile(
    grid: np.ndarray, informed: bool, capacity: int, reuse: np.ndarray | None = None
) -> np.ndarray:
    """The state of ``_octile_search`` with ``capacity`` slots in the heap and as many waiting
    entries: the grid, stamps, axis and diagonal steps of g, parent, the heap (f, h, cell), the
    ring's bucket heads, the waiting entries (f, h, cell, next), the path; A* when
    ``informed``, else Dijkstra."""
    n = grid.size
    mem = _pack(
        *grid.shape,
        [
            (n, np.uint8),
            (n, np.uint32),
            (n, np.int32),
            (n, np.int32),
            (n, np.int32),
            (capacity, np.float64),
            (capacity, np.float64),
            (capacity, np.int32),
            (_OCTILE_RING, np.int32),
            (capacity, np.float64),
            (capacity, np.float64),
            (capacity, np.int32),
            (capacity, np.int32),
            (2 * n, np.int64),
        ],
        1,
        reuse,
    )
    mem[_CAPACITY] = capacity
    mem[_EXTRA] = informed
    _view(mem, 0, np.uint8)[:n] = grid.ravel()
    return mem


@numba.njit(cache=True, nogil=True)
def _octile_search(
    mem: np.ndarray, sr: int, sc: int, gr: int, gc: int, max_expansions: int
) -> tuple[int, int]:
    """Under ``octile`` (diagonals cost sqrt(2), no corner cutting), on the state ``mem``
    (``_state_octile``): A* with the octile heuristic when it is informed, else Dijkstra's
    algorithm (h = 0); same return value as ``_astar``.

    g is the exact pair (axis, diag) of step counts, cost ``axis + diag * sqrt(2)``, and so is f:
    g plus the octile distance ``(dmax - dmin) + dmin * sqrt(2)`` (see the module docstring).

    The open list is a ring of buckets of width 1 / _OCTILE_BUCKETS, by f. A step raises f by
    at least 0 (the heuristic is consistent; exactly 0 or at least 2 - sqrt(2)) and by at most
    2 * sqrt(2), so every entry lies in [F, F + 2 sqrt(2)], F being the f of the node under
    expansion, and the ring covers that window. Entries of later buckets wait unsorted; those
    of the lowest bucket form a binary heap ordered by (f, h), so the search pops in exact
    (f, larger g) order at the cost of a heap of a few entries.

    The heap and the waiting entries have the state's capacity in slots each; a search that
    needs more returns ``_SHORT`` (8n + 1 always suffice, as in _astar_moore).
    """
    if _outside(mem, sr, sc, gr, gc):
        return _OUTSIDE, 0
    height = mem[_HEIGHT]
    width = mem[_WIDTH]
    capacity = mem[_CAPACITY]
    informed = mem[_EXTRA] != 0
    # The state as each dtype its segments have (see _part).
    u8 = _as(mem, np.uint8)
    u32 = _as(mem, np.uint32)
    i32 = _as(mem, np.int32)
    f64 = _as(mem, np.float64)
    flat = _part(u8, mem, 0)
    stamp = _part(u32, mem, 1)
    axis = _part(i32, mem, 2)
    diag = _part(i32, mem, 3)
    parent = _part(i32, mem, 4)
    # The heap of the lowest bucket: f, h, cell.
    heap_f = _part(f64, mem, 5)
    heap_h = _part(f64, mem, 6)
    heap_cell = _part(i32, mem, 7)
    ring = _OCTILE_RING
    bucket_head = _part(i32, mem, 8)
    # The waiting entries, linked per bucket; moved entries are reused.
    wait_f = _part(f64, mem, 9)
    wait_h = _part(f64, mem, 10)
    wait_cell = _part(i32, mem, 11)
    wait_next = _part(i32, mem, 12)
    path = _part(mem, mem, 13)
    start = sr * width + sc
    goal = gr * width + gc
    expansions = 0
    if flat[_u(start)] or flat[_u(goal)]:
        return 0, expansions
    sid = _new_search(mem, stamp, 2)
    seen = 2 * sid
    shut = seen + 1
    for slot in range(ring):
        bucket_head[_u(slot)] = -1
    free = -1
    used = 0
    waiting = 0
    stamp[_u(start)] = seen
    axis[_u(start)] = 0
    diag[_u(start)] = 0
    parent[_u(start)] = start
    h0 = 0.0
    if informed:
        dr = abs(sr - gr)
        dc = abs(sc - gc)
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
                    return _SHORT, expansions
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
        if stamp[_u(cell)] == shut:
            continue
        if cell == goal:
            return _trace(
                parent, path, goal, axis[_u(goal)] + diag[_u(goal)] + 1, width, mem[_PAIRS]
            ), expansions
        if expansions >= max_expansions:
            break
        stamp[_u(cell)] = shut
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
            if flat[_u(nb)]:
                continue
            mark = stamp[_u(nb)]
            if mark == shut:
                continue
            na = a + 1
            nd = d
            if k >= 4:
                if flat[_u(nr * width + c)] or flat[_u(r * width + nc)]:
                    continue  # no corner cutting
                na = a
                nd = d + 1
            g_next = na + nd * _SQRT2
            if mark != seen or g_next < axis[_u(nb)] + diag[_u(nb)] * _SQRT2:
                stamp[_u(nb)] = seen
                axis[_u(nb)] = na
                diag[_u(nb)] = nd
                parent[_u(nb)] = cell
                h = 0.0
                f = g_next
                if informed:
                    dr = abs(nr - gr)
                    dc = abs(nc - gc)
                    lo = min(dr, dc)
                    h = (max(dr, dc) - lo) + lo * _SQRT2
                    # f summed as one pair, so that equal f are equal floats.
                    f = (na + max(dr, dc) - lo) + (nd + lo) * _SQRT2
                to = np.int64(f * _OCTILE_BUCKETS)
                if to == bucket:
                    if size == capacity:
                        return _SHORT, expansions
                    size = _heap2_push(heap_f, heap_h, heap_cell, size, f, h, nb)
                    continue
                if free >= 0:
                    entry = free
                    free = wait_next[_u(entry)]
                else:
                    if used == capacity:
                        return _SHORT, expansions
                    entry = used
                    used += 1
                wait_f[_u(entry)] = f
                wait_h[_u(entry)] = h
                wait_cell[_u(entry)] = nb
                slot = to % ring
                wait_next[_u(entry)] = bucket_head[_u(slot)]
                bucket_head[_u(slot)] = entry
                waiting += 1
    return 0, expansions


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
    ``_run``). ``scans[7 d : 7 d + 7]``: start of the lines, words per line, 1 for rows (0 for
    columns), the sign and offset turning a grid index into a position, and the goal's line and
    position."""
    along_rows = scans[_u(d * 7 + 2)]
    line = c + (r - c) * along_rows
    position = scans[_u(d * 7 + 4)] + (r + (c - r) * along_rows) * scans[_u(d * 7 + 3)]
    target = scans[_u(d * 7 + 6)] if line == scans[_u(d * 7 + 5)] else -1
    return _run(bits, stops, scans[_u(d * 7 + 0)] + line * scans[_u(d * 7 + 1)], position, target)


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
def _radix_clear(heads: np.ndarray, least: np.ndarray, occupied: int) -> None:
    """Empty the radix heap whose non-empty buckets 1..64 are the bit set ``occupied``: a
    bucket is empty (head -1, smallest key _NO_LIMIT) from the time it is emptied, so only
    bucket 0 and those of ``occupied`` need it, not all 65."""
    heads[0] = -1
    least[0] = _NO_LIMIT
    while occupied != 0:
        bucket = trailing_zeros(occupied) + 1
        heads[_u(bucket)] = -1
        least[_u(bucket)] = _NO_LIMIT
        occupied &= occupied - 1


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
    """Record as successor ``n`` (``successors[6 n : 6 n + 6]``) the cell ``run`` steps in axis
    direction ``d`` from padded ``cell`` at (``r``, ``c``), itself ``diag`` diagonal steps from
    the node expanded; n + 1."""
    successors[_u(n * 6 + 0)] = cell + run * step[_u(d)]
    successors[_u(n * 6 + 1)] = r + run * drow[_u(d)]
    successors[_u(n * 6 + 2)] = c + run * dcol[_u(d)]
    successors[_u(n * 6 + 3)] = run
    successors[_u(n * 6 + 4)] = diag
    successors[_u(n * 6 + 5)] = d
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
    mem: np.ndarray, sr: int, sc: int, gr: int, gc: int, max_expansions: int
) -> tuple[int, int]:
    """A* with jump point search under ``octile`` (Harabor & Grastien 2011, in its variant
    without corner cutting: runs go along axes and diagonals, and forced neighbours are those of
    the no-corner-cutting rule), on the state ``mem`` (``_state_jps``); same return value as
    ``_astar``, the path expanded back into unit steps.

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
    on f go to the entry pushed last. It holds the state's capacity in entries; a search that
    needs more returns ``_SHORT``.

    A node's fields (``_CLOSED``) are this search's where its stamp is the search id, and 0
    (not reached) elsewhere.
    """
    if _outside(mem, sr, sc, gr, gc):
        return _OUTSIDE, 0
    width = mem[_WIDTH]
    capacity = mem[_CAPACITY]
    stride = mem[_EXTRA]
    # The state as each dtype its segments have (see _part).
    u8 = _as(mem, np.uint8)
    u32 = _as(mem, np.uint32)
    i32 = _as(mem, np.int32)
    f64 = _as(mem, np.float64)
    free = _part(u8, mem, 0)
    bits = _part(mem, mem, 1)
    stops = _part(mem, mem, 2)
    stamp = _part(u32, mem, 3)
    node = _part(mem, mem, 4)
    parent = _part(i32, mem, 5)
    # Open-list entries: f (read as int64 through `keys`), cell, its padded row << 32 | column,
    # next entry of its bucket.
    keys = _part(mem, mem, 6)
    entry_f = _part(f64, mem, 6)
    entry_cell = _part(i32, mem, 7)
    entry_rc = _part(mem, mem, 8)
    nexts = _part(i32, mem, 9)
    heads = _part(i32, mem, 10)
    least = _part(mem, mem, 11)
    scans = _part(mem, mem, 12)
    # Per axis direction: its step as a change of padded index, of row, of column.
    step = _part(mem, mem, 13)
    drow = _part(mem, mem, 14)
    dcol = _part(mem, mem, 15)
    # The successors of one expansion, six words each: cell, row, column, axis steps, diagonal
    # steps, direction.
    successors = _part(mem, mem, 16)
    path = _part(mem, mem, 17)
    sr += 1
    sc += 1
    gr += 1
    gc += 1
    pstart = sr * stride + sc
    pgoal = gr * stride + gc
    expansions = 0
    if not free[_u(pstart)] or not free[_u(pgoal)]:
        return 0, expansions
    sid = _new_search(mem, stamp, 1)
    for d in range(4):  # the goal's line and position (the rest of scans is the map's)
        along_rows = scans[_u(d * 7 + 2)]
        scans[_u(d * 7 + 5)] = gr if along_rows else gc
        scans[_u(d * 7 + 6)] = (
            scans[_u(d * 7 + 4)] + (gc if along_rows else gr) * scans[_u(d * 7 + 3)]
        )
    stamp[_u(pstart)] = sid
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
            break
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
            jp = successors[_u(i * 6 + 0)]
            known = node[_u(jp)] if stamp[_u(jp)] == sid else 0
            if known & _CLOSED:
                continue
            na = a + successors[_u(i * 6 + 3)]
            nd = dg + successors[_u(i * 6 + 4)]
            if known and not (
                na + nd * _SQRT2 < (known >> 34) + ((known >> 4) & _STEPS_MASK) * _SQRT2
            ):
                continue
            stamp[_u(jp)] = sid
            node[_u(jp)] = (na << 34) | (nd << 4) | (successors[_u(i * 6 + 5)] + 1)
            parent[_u(jp)] = cell
            hr = abs(successors[_u(i * 6 + 1)] - gr)
            hc = abs(successors[_u(i * 6 + 2)] - gc)
            lo = min(hr, hc)
            if recycled >= 0:
                entry = recycled
                recycled = nexts[_u(entry)]
            else:
                if used == capacity:
                    _radix_clear(heads, least, occupied)
                    return _SHORT, expansions
                entry = used
                used += 1
            # f summed as one pair, so that equal f are equal floats.
            entry_f[_u(entry)] = (na + max(hr, hc) - lo) + (nd + lo) * _SQRT2
            entry_cell[_u(entry)] = jp
            entry_rc[_u(entry)] = (successors[_u(i * 6 + 1)] << 32) | successors[_u(i * 6 + 2)]
            occupied = _radix_insert(keys, nexts, heads, least, entry, last, occupied)
            waiting += 1
    _radix_clear(heads, least, occupied)
    if not found:
        return 0, expansions
    steps = (node[_u(pgoal)] >> 34) + ((node[_u(pgoal)] >> 4) & _STEPS_MASK)
    return _jps_path(parent, path, steps + 1, stride, width, pstart, pgoal, mem[_PAIRS]), expansions


@numba.njit(cache=True, nogil=True, inline="always")
def _put(path: np.ndarray, i: int, r: int, c: int, width: int, pairs: int) -> None:
    """Write cell (r, c) as the path's cell ``i`` (see ``_trace``)."""
    if pairs:
        path[_u(2 * i)] = r
        path[_u(2 * i + 1)] = c
    else:
        path[_u(i)] = r * width + c


@numba.njit(cache=True, nogil=True)
def _jps_path(
    parent: np.ndarray,
    path: np.ndarray,
    length: int,
    stride: int,
    width: int,
    pstart: int,
    pgoal: int,
    pairs: int,
) -> int:
    """Write the ``length`` unit steps' cells from the start to ``pgoal`` (padded indices, rows
    of ``stride``) into ``path`` as ``_trace`` does (grid cells), filling in each jump point's
    steps from its parent: diagonal ones first, so, walking back from the jump point, the
    straight ones first; ``length``."""
    i = length - 1
    cell = pgoal
    r = cell // stride
    c = cell - r * stride
    _put(path, i, r - 1, c - 1, width, pairs)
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
            _put(path, i, r - 1, c - 1, width, pairs)
        cell = up
    return length


def _state_jps(grid: np.ndarray, capacity: int, reuse: np.ndarray | None = None) -> np.ndarray:
    """The state of ``_octile_jps`` with room for ``capacity`` open-list entries: the padded
    grid, its bit lines and their stops (``_bit_lines``, ``_stop_words``), the stamps, nodes and
    parents of the padded cells, the open list's entries (f, cell, row and column, next) and
    radix-heap buckets (heads, smallest keys; all empty), each direction's scan constants (those
    of the goal set per search) and steps, the successors of one expansion, the path. A node's
    fields hold paths of fewer than 2**29 steps, so the padded grid must have fewer cells than
    that."""
    height, width = grid.shape
    if (height + 9) * (width + 9) >= 1 << 29:
        raise ValueError(f"a {height}x{width} grid is too large for jump points")
    free, bits, stride, rows, lines = _bit_lines(grid)
    stops = _stop_words(bits, lines)
    padded = rows * stride
    # At most 4 straight runs and 4 diagonals of 2 per cell (the start), or 3 straight and 2
    # diagonals (a node reached along an axis), each run one successor.
    successors = 8 * (rows + stride) + 8
    mem = _pack(
        height,
        width,
        [
            (padded, np.uint8),
            (len(bits), np.int64),
            (len(stops), np.int64),
            (padded, np.uint32),
            (padded, np.int64),
            (padded, np.int32),
            (capacity, np.int64),
            (capacity, np.int32),
            (capacity, np.int64),
            (capacity, np.int32),
            (_RADIX_BUCKETS, np.int32),
            (_RADIX_BUCKETS, np.int64),
            (4 * 7, np.int64),
            (4, np.int64),
            (4, np.int64),
            (4, np.int64),
            (successors * 6, np.int64),
            (2 * grid.size, np.int64),
        ],
        3,
        reuse,
    )
    mem[_CAPACITY] = capacity
    mem[_EXTRA] = stride
    mem[_EXTRA2] = rows
    _fill_jps(mem, free, bits, stops, lines)
    return mem


@numba.njit(cache=True, nogil=True)
def _fill_jps(
    mem: np.ndarray, free: np.ndarray, bits: np.ndarray, stops: np.ndarray, lines: np.ndarray
) -> None:
    """Write the map's segments of the jump-point state ``mem`` (``_state_jps``): the padded
    grid, the bit lines and their stops, the empty radix heap, the scan constants of each
    direction but the goal's, and the steps (compiled: a tenth of the time in Python)."""
    stride = mem[_EXTRA]
    rows = mem[_EXTRA2]
    _part(_as(mem, np.uint8), mem, 0)[: len(free)] = free
    _part(mem, mem, 1)[:] = bits
    _part(mem, mem, 2)[:] = stops
    _part(_as(mem, np.int32), mem, 10)[:] = -1
    _part(mem, mem, 11)[:] = _NO_LIMIT
    scans = _part(mem, mem, 12)
    step = _part(mem, mem, 13)
    drow = _part(mem, mem, 14)
    dcol = _part(mem, mem, 15)
    for d in range(4):
        along_rows = 1 if d >= _WEST else 0
        mirrored = d == _NORTH or d == _WEST
        scans[_u(d * 7 + 0)] = lines[_u(d), 0]
        scans[_u(d * 7 + 1)] = lines[_u(d), 1]
        scans[_u(d * 7 + 2)] = along_rows
        scans[_u(d * 7 + 3)] = -1 if mirrored else 1
        scans[_u(d * 7 + 4)] = ((stride if along_rows else rows) - 1) if mirrored else 0
        drow[_u(d)] = _DROW[d]
        dcol[_u(d)] = _DCOL[d]
        step[_u(d)] = _DROW[d] * stride + _DCOL[d]


# A kernel: (state, start row, start col, goal row, goal col, max_expansions) -> (path length,
# expansions); and a state builder: (grid, its open list's capacity or 0 for the default, the
# state to reuse or None; see _pack) -> state, with the capacity to try next when a search was
# short of room (0: it never is).
_Kernel = Callable[[np.ndarray, int, int, int, int, int], tuple[int, int]]
_Builder = Callable[[np.ndarray, int, np.ndarray | None], tuple[np.ndarray, int]]


def _fixed(build: Callable[[np.ndarray, np.ndarray | None], np.ndarray]) -> _Builder:
    """A builder for a kernel whose open list always has room."""
    return lambda grid, capacity, reuse: (build(grid, reuse), 0)


def _jps_builder(
    grid: np.ndarray, capacity: int, reuse: np.ndarray | None
) -> tuple[np.ndarray, int]:
    """Jump points with n // 8 + 1024 open-list entries at first (searches keep a few hundred
    entries open on a 128x128 random map), four times as many each time that was short."""
    capacity = capacity or grid.size // 8 + 1024
    return _state_jps(grid, capacity, reuse), 4 * capacity


def _octile_builder(informed: bool) -> _Builder:
    """``_octile_search`` with n + 1024 slots at first, the 8n + 1 that always suffice if that
    was short: searches keep far fewer entries open than n (a few hundred on a 128x128 random
    map), so the worst case is allocated only when needed."""

    def build(grid: np.ndarray, capacity: int, reuse: np.ndarray | None) -> tuple[np.ndarray, int]:
        if capacity:
            return _state_octile(grid, informed, capacity, reuse), 0
        return _state_octile(grid, informed, grid.size + 1024, reuse), 8 * grid.size + 1

    return build


class _Prepared:
    """One grid prepared under one movement model: the kernel, its state (``mem``), the state's
    path segment, and the grid's cells as (row, col) tuples in flat order (None on maps over
    ``_CELL_TABLE_CELLS`` cells)."""

    __slots__ = ("builder", "cells", "flat", "grid", "kernel", "mem", "moves", "pairs", "regrow")
    # flat: the state's path segment (int64, flat indices); pairs: the same as a memoryview, read
    # as (row, col) pairs (slicing one and .tolist() are about 0.1 us faster than on numpy).

    def __init__(
        self,
        grid: np.ndarray,
        moves: str,
        kernel: _Kernel,
        builder: _Builder,
        cells: bool,
        previous: _Prepared,
    ) -> None:
        """Prepare ``grid`` under ``moves``, with the cell tuples if ``cells``; the state and
        tuples of ``previous`` (the map this thread prepared before) are reused where they fit
        (same model and shape; see ``_pack``)."""
        self.grid = grid
        self.moves = moves
        self.kernel = kernel
        self.builder = builder
        blocked = np.ascontiguousarray(grid, dtype=np.bool_)
        if blocked.ndim != 2:
            raise ValueError(f"a grid must be a 2-D bool array, got shape {blocked.shape}")
        height, width = blocked.shape
        same_shape = previous.grid is not None and previous.shape == blocked.shape
        self.cells: np.ndarray | None = None  # the cells' tuples, in an object array
        if same_shape and previous.cells is not None:
            self.cells = previous.cells
        elif cells and blocked.size <= _CELL_TABLE_CELLS:
            columns = list(range(width))
            tuples = ((r, c) for r in range(height) for c in columns)
            self.cells = np.fromiter(tuples, dtype=object, count=blocked.size)
        reuse = previous.mem if same_shape and previous.kernel is kernel else None
        self._build(blocked, 0, reuse)

    @classmethod
    def nothing(cls) -> _Prepared:
        """What stands for "no grid prepared yet": no problem's grid is its grid (None)."""
        unprepared = cls.__new__(cls)
        unprepared.grid = unprepared.moves = None
        return unprepared

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.mem[_HEIGHT]), int(self.mem[_WIDTH])

    def _build(self, blocked: np.ndarray, capacity: int, reuse: np.ndarray | None) -> None:
        self.mem, self.regrow = self.builder(blocked, capacity, reuse)
        self.mem[_PAIRS] = self.cells is None
        self.flat = _view(self.mem, int(self.mem[_COUNT]) - 1, np.int64)
        self.pairs = memoryview(self.flat)

    def grow(self) -> None:
        """Rebuild the state with the larger open list of ``regrow`` (a search was short)."""
        self._build(np.ascontiguousarray(self.grid, dtype=np.bool_), self.regrow, None)

    def path_cells(self, length: int) -> list[tuple[int, int]]:
        """The path of the last search, ``length`` cells, as (row, col) tuples (``plan()`` has
        it inline where the map has its cell tuples)."""
        if self.cells is not None:
            return self.cells[self.flat[:length]].tolist()
        pairs = iter(self.pairs[: 2 * length].tolist())  # the kernel wrote (row, col) pairs
        return list(zip(pairs, pairs, strict=True))

    @property
    def nbytes(self) -> int:
        """Bytes kept for the map: the state, and the cell tuples (64 bytes a cell: an object
        array's slot and a 2-tuple; their ints are shared)."""
        return int(self.mem.nbytes) + (0 if self.cells is None else 64 * len(self.cells))


class _PerThread(threading.local):
    """The grid each thread prepared last (each thread searches its own state)."""

    prepared = _Prepared.nothing()


class _GridSearch:
    """What A* and BFS share: ``prepare()`` and a ``plan()`` that prepares lazily; a subclass
    names its kernel and state builder per movement model (``_MODELS``)."""

    _MODELS: dict[str, tuple[_Kernel, _Builder]]

    def __init__(self, config: SearchConfig | None = None) -> None:
        self._config = config or SearchConfig()
        limit = self._config.max_expansions
        self._most = _NO_LIMIT if limit is None else limit
        self._local = _PerThread()

    @property
    def config(self) -> SearchConfig:
        return self._config

    def prepare(self, grid: np.ndarray, moves: str) -> int:
        """Build the per-map state of ``grid`` (2-D bool, True = blocked) under ``moves`` for
        this thread's later ``plan()`` calls on that very grid object; its size in bytes."""
        return self._prepare(grid, moves, cells=True).nbytes

    def _prepare(self, grid: np.ndarray, moves: str, cells: bool) -> _Prepared:
        """``prepare``; the cell tuples only if ``cells``: ``plan()`` preparing lazily leaves
        them out, since building them (about 50 ns a cell, 0.8 ms on 128x128) pays only over
        many queries on one map, which is what an explicit ``prepare()`` announces."""
        if moves not in self._MODELS:
            raise ValueError(f"moves must be one of {', '.join(movement.MODELS)}, got {moves!r}")
        prepared = _Prepared(grid, moves, *self._MODELS[moves], cells, self._local.prepared)
        self._local.prepared = prepared
        return prepared

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        """A shortest path from ``problem.start`` to ``problem.goal``, or None if there is none.

        The search is deterministic, so ``rng`` is unused; the runner enforces
        ``budget.time_s``.
        """
        prepared = self._local.prepared
        if problem.grid is not prepared.grid or problem.moves != prepared.moves:
            prepared = self._prepare(problem.grid, problem.moves, cells=False)
        (sr, sc), (gr, gc) = problem.start, problem.goal
        length, expansions = prepared.kernel(prepared.mem, sr, sc, gr, gc, self._most)
        if length > 0 and prepared.cells is not None:
            # The common case inline, PlanResult's first two fields given by position (about
            # 0.1 us each), and the path's tuples taken by numpy from the map's (half the time
            # of building them, or of picking them in Python: 1.5 us for 166 cells).
            return PlanResult(prepared.cells[prepared.flat[:length]].tolist(), expansions)
        while length == _SHORT:
            prepared.grow()
            length, expansions = prepared.kernel(prepared.mem, sr, sc, gr, gc, self._most)
        if length > 0:
            return PlanResult(prepared.path_cells(length), expansions)
        if length == _OUTSIDE:
            height, width = problem.grid.shape
            for name, (r, c) in (("start", problem.start), ("goal", problem.goal)):
                if not (0 <= r < height and 0 <= c < width):
                    raise ValueError(f"{name} {(r, c)} is outside the {height}x{width} grid")
        limit = self._config.max_expansions
        if limit is not None and expansions >= limit:
            failure = f"gave up after max_expansions={limit}"
        else:
            failure = "the goal is unreachable from the start"
        return PlanResult(path=None, expansions=expansions, failure=failure)


class AStar(_GridSearch):
    """Optimal A* under ``Problem.moves``, with the model's heuristic (Manhattan, octile
    distance, Chebyshev); ties on f broken toward larger g. Under ``octile`` it is jump point
    search (ties on f to the entry pushed last), and ``expansions`` counts the jump points
    expanded."""

    _MODELS = {
        "4": (_astar, _fixed(lambda grid, reuse: _state_4(grid, 4, reuse))),
        "octile": (_octile_jps, _jps_builder),
        "moore": (_astar_moore, _fixed(_state_moore)),
    }


class BFS(_GridSearch):
    """Uninformed optimal search, expanding cells in order of cost from the start: breadth-first
    search under the unit-cost models (``"4"``, ``"moore"``), Dijkstra's algorithm under
    ``"octile"`` (steps cost 1 and sqrt(2))."""

    _MODELS = {
        "4": (_bfs_path, _fixed(lambda grid, reuse: _state_4(grid, 0, reuse))),
        "octile": (_octile_search, _octile_builder(informed=False)),
        "moore": (_bfs_moore, _fixed(lambda grid, reuse: _state_4(grid, 0, reuse))),
    }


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
