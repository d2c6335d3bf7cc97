"""Ground truth under every movement model: the optimum every planner is measured against.

- ``distances(grid, goal, moves)``: the optimal cost from every cell to ``goal`` under a
  movement model of ``gridbench.moves`` (float64, ``inf`` where blocked or unreachable);
  ``shortest_cost(grid, start, goal, moves)`` the one number (None when there is no path).
- ``bfs_distances`` / ``shortest_path_length``: the 4-connected step counts as ints (-1 / None
  where unreachable), the oracle of the 2019 paper's setting.

Compiled with numba. ``4`` and ``moore`` (every step costs 1) are breadth-first searches
(measured against scipy.sparse.csgraph and a vectorised numpy wavefront in
``tests/benchmarks/test_bench_oracle.py``; numba's flat-queue BFS is the fastest and needs no
graph construction). ``octile`` is Dijkstra's algorithm with two FIFO queues instead of a heap,
one per step cost (1 and sqrt 2): cells are settled in order of cost, so the costs pushed onto
each queue never decrease and the cheaper of the two queue heads is always the next cell to
settle (``_octile``). Measured on 128x128 maps against a numba binary-heap Dijkstra and scipy's
Dijkstra in the same benchmark file: about 2.4x faster than either (0.53 ms a field).
``distances`` searches a copy of the grid with a blocked border, so no step needs a bounds check
(for ``4`` that makes it faster than ``bfs_distances``, which keeps its int output). The steps
and the corner rule are those of ``gridbench.moves``; the pure-Python references are
``gridbench.moves.reference_distances`` and ``reference_bfs_distances``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

import numba
import numpy as np

from gridbench.api import MOVES, Cell
from gridbench.moves import check as check_moves

SQRT2 = math.sqrt(2.0)

#: Kernel codes of the movement models (``gridbench.moves.MODELS``).
MODEL_CODES = {"4": 0, "octile": 1, "moore": 2}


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


@numba.njit(cache=True, nogil=True)
def _padded(blocked: np.ndarray) -> np.ndarray:
    """The flat grid with a blocked border of one cell: (H + 2) x (W + 2), row-major."""
    height, width = blocked.shape
    out = np.ones((height + 2, width + 2), dtype=np.bool_)
    out[1 : height + 1, 1 : width + 1] = blocked
    return out.ravel()


@numba.njit(cache=True, nogil=True)
def _unpadded(dist: np.ndarray, height: int, width: int) -> np.ndarray:
    """The (H, W) interior of a flat padded distance array."""
    out = np.empty((height, width), dtype=np.float64)
    w2 = width + 2
    for r in range(height):
        base = (r + 1) * w2 + 1
        for c in range(width):
            out[r, c] = dist[base + c]
    return out


# One skeleton for the breadth-first searches of the unit-cost models on the padded grid ("4",
# "moore"): the number of steps taken from ``gridbench.moves.STEPS`` is the only difference,
# frozen into each kernel as a constant (a closure's int, like a global's), so the neighbour loop
# has a fixed trip count. It replaced one hand-written kernel that took the count at run time, and
# is no slower, mostly faster: median us per search (all distances from one source) over
# interleaved rounds, hand-written vs generated, ratio = median of the rounds' own ratios, 20%
# random obstacles; 61 rounds, two runs: 64x64 "4" 39.1 vs 36.8 (0.94), 38.2 vs 35.3 (0.91);
# "moore" 46.1 vs 41.9 (0.91), 44.9 vs 41.7 (0.92); 256x256 "4" 599 vs 566 (0.92), 839 vs 869
# (1.04); "moore" 1081 vs 1299 (0.98), 1214 vs 967 (0.85); a third run, 101 rounds: 0.88, 0.82,
# 0.84, 0.82. Loaded 2-core machine (a test suite and benchmarks running beside it), 2026-12-24;
# rerun with ``python tests/benchmarks/test_bench_search_template.py 61 oracle`` (or pytest
# ``-k oracle`` there), which keeps the hand-written kernel as its baseline.
def _bfs_padded_kernel(neighbours: int, name: str) -> Callable[[np.ndarray, int, int], np.ndarray]:
    """The kernel called ``name``: BFS over the first ``neighbours`` (4: ``4``, 8: ``moore``,
    corners may be cut) steps of ``gridbench.moves.STEPS`` from flat cell ``source``; stops once
    ``target`` (>= 0) is reached. float64 (H, W), ``inf`` where unreachable."""

    def bfs_padded(blocked: np.ndarray, source: int, target: int) -> np.ndarray:
        height, width = blocked.shape
        w2 = width + 2
        free = ~_padded(blocked)
        dist = np.full(free.size, np.inf)
        s = (source // width + 1) * w2 + source % width + 1
        t = -1 if target < 0 else (target // width + 1) * w2 + target % width + 1
        if not free[s]:
            return _unpadded(dist, height, width)
        offsets = np.array([-w2, w2, -1, 1, -w2 - 1, -w2 + 1, w2 - 1, w2 + 1])
        queue = np.empty(height * width, dtype=np.int32)
        queue[0] = s
        dist[s] = 0.0
        free[s] = False  # from here on, free means free and not reached yet
        head = 0
        tail = 1
        while head < tail:
            cell = queue[head]
            head += 1
            if cell == t:
                break
            d = dist[cell] + 1.0
            for k in range(neighbours):
                nb = cell + offsets[k]
                if free[nb]:
                    free[nb] = False
                    dist[nb] = d
                    queue[tail] = nb
                    tail += 1
        return _unpadded(dist, height, width)

    # Named like a module-level kernel: in profiles, numba's messages and its cache files.
    bfs_padded.__name__ = bfs_padded.__qualname__ = name
    return numba.njit(cache=True, nogil=True)(bfs_padded)


_bfs_padded_4 = _bfs_padded_kernel(4, "_bfs_padded_4")
_bfs_padded_moore = _bfs_padded_kernel(8, "_bfs_padded_moore")


@numba.njit(cache=True, nogil=True)
def _octile(blocked: np.ndarray, source: int, target: int) -> np.ndarray:
    """``octile``: Dijkstra from flat cell ``source`` with axis steps 1 and diagonal steps
    sqrt 2, a diagonal only where both its side cells are free; stops once ``target`` (>= 0)
    is settled. float64 (H, W), ``inf`` where unreachable.

    Two FIFO queues, one per step cost, hold the cells reached by an axis / a diagonal step.
    Cells are settled in order of cost, so each queue's costs never decrease and the next cell
    to settle is the cheaper of the two heads. A cell is pushed only when its cost improves,
    so at most once per queue (a later push from the same queue would come from a cell settled
    later, hence no cheaper): each queue needs one slot per cell, and no cost is stored with
    it — an entry's cost is its cell's current ``dist``, which is only ever lower (the cell is
    then settled from the other queue at that same cost, and this entry skipped)."""
    height, width = blocked.shape
    w2 = width + 2
    passable = ~_padded(blocked)
    open_ = passable.copy()  # passable and not settled yet
    dist = np.full(passable.size, np.inf)
    s = (source // width + 1) * w2 + source % width + 1
    t = -1 if target < 0 else (target // width + 1) * w2 + target % width + 1
    if not passable[s]:
        return _unpadded(dist, height, width)
    axis = np.empty(height * width, dtype=np.int32)
    diag = np.empty(height * width, dtype=np.int32)
    dist[s] = 0.0
    axis[0] = s
    axis_head, axis_tail, diag_head, diag_tail = 0, 1, 0, 0
    while True:
        if axis_head < axis_tail:
            if diag_head < diag_tail and dist[diag[diag_head]] < dist[axis[axis_head]]:
                cell = diag[diag_head]
                diag_head += 1
            else:
                cell = axis[axis_head]
                axis_head += 1
        elif diag_head < diag_tail:
            cell = diag[diag_head]
            diag_head += 1
        else:
            break
        if not open_[cell]:
            continue  # settled from the other queue
        open_[cell] = False
        if cell == t:
            break
        # Unrolled: the side cells of a diagonal are the axis neighbours already looked at.
        up, down, left, right = cell - w2, cell + w2, cell - 1, cell + 1
        d = dist[cell] + 1.0
        if open_[up] and d < dist[up]:
            dist[up] = d
            axis[axis_tail] = up
            axis_tail += 1
        if open_[down] and d < dist[down]:
            dist[down] = d
            axis[axis_tail] = down
            axis_tail += 1
        if open_[left] and d < dist[left]:
            dist[left] = d
            axis[axis_tail] = left
            axis_tail += 1
        if open_[right] and d < dist[right]:
            dist[right] = d
            axis[axis_tail] = right
            axis_tail += 1
        d = dist[cell] + SQRT2
        if passable[up]:
            if passable[left]:
                nb = up - 1
                if open_[nb] and d < dist[nb]:
                    dist[nb] = d
                    diag[diag_tail] = nb
                    diag_tail += 1
            if passable[right]:
                nb = up + 1
                if open_[nb] and d < dist[nb]:
                    dist[nb] = d
                    diag[diag_tail] = nb
                    diag_tail += 1
        if passable[down]:
            if passable[left]:
                nb = down - 1
                if open_[nb] and d < dist[nb]:
                    dist[nb] = d
                    diag[diag_tail] = nb
                    diag_tail += 1
            if passable[right]:
                nb = down + 1
                if open_[nb] and d < dist[nb]:
                    dist[nb] = d
                    diag[diag_tail] = nb
                    diag_tail += 1
    return _unpadded(dist, height, width)


@numba.njit(cache=True, nogil=True)
def _model_distances(blocked: np.ndarray, source: int, target: int, model: int) -> np.ndarray:
    """Costs from flat cell ``source`` under model ``model`` (``MODEL_CODES``), float64
    (H, W), ``inf`` where unreachable; the search may stop once ``target`` (>= 0) is settled,
    leaving farther cells unknown. Callable from other compiled code (the sampler)."""
    if model == 1:
        return _octile(blocked, source, target)
    if model == 2:
        return _bfs_padded_moore(blocked, source, target)
    return _bfs_padded_4(blocked, source, target)


def _check(grid: np.ndarray, cell: Cell, name: str) -> tuple[np.ndarray, int]:
    grid = np.ascontiguousarray(grid, dtype=np.bool_)
    if grid.ndim != 2:
        raise ValueError(f"grid must be 2-D, got shape {grid.shape}")
    r, c = int(cell[0]), int(cell[1])
    if not (0 <= r < grid.shape[0] and 0 <= c < grid.shape[1]):
        raise ValueError(f"{name} {cell} is outside the {grid.shape[0]}x{grid.shape[1]} grid")
    return grid, r * grid.shape[1] + c


def distances(grid: np.ndarray, goal: Cell, moves: str = "4") -> np.ndarray:
    """The optimal cost from every cell to ``goal`` under movement model ``moves`` (``"4"``,
    ``"octile"`` or ``"moore"``; ``gridbench.moves``): float64, ``inf`` where blocked or
    unreachable (everywhere when ``goal`` is blocked). Steps are symmetric under every model,
    so these are also the costs from ``goal``."""
    model = MODEL_CODES[check_moves(moves)]
    grid, source = _check(grid, goal, "goal")
    return _model_distances(grid, source, -1, model)


def shortest_cost(grid: np.ndarray, start: Cell, goal: Cell, moves: str = "4") -> float | None:
    """The cost of an optimal path from ``start`` to ``goal`` under ``moves``, or None when
    there is none (also when either cell is blocked). The search stops at ``goal``."""
    model = MODEL_CODES[check_moves(moves)]
    grid, source = _check(grid, start, "start")
    _, target = _check(grid, goal, "goal")
    flat = grid.ravel()
    if flat[source] or flat[target]:
        return None
    d = float(_model_distances(grid, source, target, model).ravel()[target])
    return d if math.isfinite(d) else None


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
