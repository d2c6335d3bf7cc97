"""Neural A*'s search at planning time: a compiled priority-queue A* over a guidance cost map.

This is the search of Yonetani et al. (ICML 2021) as their implementation defines it, on the
``moore`` grid (8 neighbours, every step allowed through corners), for one query:

- ``h(v) = chebyshev(v, goal) + 0.001 * euclidean(v, goal) + phi(v)``;
- expanding node ``u`` offers every free neighbour ``v`` the cost ``g(u) + phi(u)`` (the cost
  of the node being *left*); ``v`` takes it if it is in neither list, or if it is open with a
  larger ``g``; closed nodes are never reopened;
- the open node with the least ``f = g_ratio * g + (1 - g_ratio) * h`` is selected next, ties
  going to the lowest row-major cell index; the search stops when the goal is selected.
  (The differentiable search selects by a straight-through argmax of ``exp(-f / sqrt(W))``,
  which orders nodes the same way; both implementations here take the argmin of ``f`` itself,
  in float64, so that rounding in ``exp`` cannot merge two distinct ``f``.)

``expansions`` is the number of selected nodes, the goal included: the size of the search
history the paper's Exp metric counts. Vanilla A* in the paper's sense is this search with
``phi = 1`` on every cell. All arithmetic is float64 in the same order as
``planners.neural_astar.differentiable`` (``+``, ``*`` and ``sqrt`` are correctly rounded), so
both give the same path and the same expansions for the same ``phi``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: The weight of the Euclidean tie-breaker in the heuristic (the original implementation's).
TIE_BREAK = 0.001

_DR = (-1, -1, -1, 0, 0, 1, 1, 1)
_DC = (-1, 0, 1, -1, 1, -1, 0, 1)


def heuristic(height: int, width: int, goal: tuple[int, int]) -> np.ndarray:
    """``chebyshev + TIE_BREAK * euclidean`` to ``goal`` on every cell (float64, H x W), in the
    operation order both searches use."""
    rows = np.abs(np.arange(height, dtype=np.float64) - goal[0])[:, None]
    cols = np.abs(np.arange(width, dtype=np.float64) - goal[1])[None, :]
    dr, dc = np.broadcast_arrays(rows, cols)
    cheb = (dr + dc) - np.minimum(dr, dc)
    return cheb + TIE_BREAK * np.sqrt(dr * dr + dc * dc)


@numba.njit(cache=True, nogil=True, inline="always")
def _less(fa: float, ia: int, fb: float, ib: int) -> bool:
    return fa < fb or (fa == fb and ia < ib)


@numba.njit(cache=True, nogil=True)
def _softmax_grad(members, count, f, grad_in, grad_out, temperature, coef, scale) -> None:
    """Add ``scale`` times the backward of ``softmax(-f / temperature)`` over the open list
    (``members[:count]``) to ``grad_out``: ``coef * y * (G - <G, y>)`` with ``G = grad_in``."""
    low = f[members[0]]
    for j in range(1, count):
        low = min(low, f[members[j]])
    total = 0.0
    dot = 0.0
    for j in range(count):
        v = members[j]
        w = math.exp(-(f[v] - low) / temperature)
        total += w
        dot += w * grad_in[v]
    dot /= total
    for j in range(count):
        v = members[j]
        y = math.exp(-(f[v] - low) / temperature) / total
        grad_out[v] += scale * coef * y * (grad_in[v] - dot)


@numba.njit(cache=True, nogil=True)
def _search(
    free: np.ndarray,
    phi: np.ndarray,
    start: int,
    goal: int,
    g_ratio: float,
    limit: int,
    history: np.ndarray,
    parent: np.ndarray,
    grad_in: np.ndarray,
    grad_out: np.ndarray,
    temperature: float,
    extra: int,
) -> int:
    """A* as the module doc says on ``free`` and ``phi`` (H x W). Fills ``history`` (flat, 1
    where selected) and ``parent``; returns the number of selections, negated when the goal was
    not selected within ``limit`` selections (or cannot be reached).

    With a non-empty ``grad_in`` (dL/d history, flat) it also adds dL/d phi to ``grad_out``:
    the gradient of the straight-through selection, whose backward is that of
    ``softmax(-f / temperature)`` over the open list at every selection (see
    ``planners.neural_astar.train``). ``extra`` > 0 adds what a batched search gives a problem
    solved ``extra`` steps before the batch's last: the goal is expanded (its neighbours
    opened; it stays open) and selected again ``extra`` times, each selection adding its
    softmax backward over that final open list."""
    height, width = free.shape
    n = height * width
    gr = goal // width
    gc = goal - gr * width
    g = np.empty(n, dtype=np.float64)
    h = np.empty(n, dtype=np.float64)
    f = np.empty(n, dtype=np.float64)
    state = np.zeros(n, dtype=np.int8)  # 0 new, 1 open, 2 closed
    for cell in range(n):
        r = cell // width
        c = cell - r * width
        dr = float(abs(r - gr))
        dc = float(abs(c - gc))
        cheb = (dr + dc) - min(dr, dc)
        h[cell] = (cheb + TIE_BREAK * math.sqrt(dr * dr + dc * dc)) + phi.flat[cell]
    # A binary heap of (f, cell) with lazy deletion: an entry is stale once its cell is closed
    # or its f has since been lowered.
    heap_f = np.empty(8 * n + 1, dtype=np.float64)
    heap_c = np.empty(8 * n + 1, dtype=np.int64)
    size = 0
    g[start] = 0.0
    f[start] = g_ratio * 0.0 + (1.0 - g_ratio) * h[start]
    state[start] = 1
    parent[start] = start
    heap_f[0] = f[start]
    heap_c[0] = start
    size = 1
    selected = 0
    grad = grad_in.size > 0
    # The open list as a set (only needed for the gradient): members and their positions.
    members = np.empty(n if grad else 0, dtype=np.int64)
    where = np.empty(n if grad else 0, dtype=np.int64)
    count = 0
    if grad:
        members[0] = start
        where[start] = 0
        count = 1
    coef = -(1.0 - g_ratio) / temperature
    while size > 0:
        top_f = heap_f[0]
        top_c = heap_c[0]
        size -= 1
        if size > 0:
            # Sift the last entry down from the root.
            lf = heap_f[size]
            lc = heap_c[size]
            i = 0
            while True:
                child = 2 * i + 1
                if child >= size:
                    break
                if child + 1 < size and _less(
                    heap_f[child + 1], heap_c[child + 1], heap_f[child], heap_c[child]
                ):
                    child += 1
                if _less(heap_f[child], heap_c[child], lf, lc):
                    heap_f[i] = heap_f[child]
                    heap_c[i] = heap_c[child]
                    i = child
                else:
                    break
            heap_f[i] = lf
            heap_c[i] = lc
        if state[top_c] != 1 or top_f != f[top_c]:
            continue
        if selected >= limit:
            return -selected
        if grad:
            _softmax_grad(members, count, f, grad_in, grad_out, temperature, coef, 1.0)
        selected += 1
        history[top_c] = 1
        # The goal ends the search; with post-solve selections it is expanded first (it stays
        # open) and then selected ``extra`` more times over the final open list.
        finishing = top_c == goal
        if finishing and not (grad and extra > 0):
            return selected
        if not finishing:
            state[top_c] = 2
            if grad:
                j = where[top_c]
                count -= 1
                last = members[count]
                members[j] = last
                where[last] = j
        ur = top_c // width
        uc = top_c - ur * width
        offer = g[top_c] + phi.flat[top_c]
        for k in range(8):
            vr = ur + _DR[k]
            vc = uc + _DC[k]
            if vr < 0 or vr >= height or vc < 0 or vc >= width:
                continue
            v = vr * width + vc
            if not free.flat[v] or state[v] == 2:
                continue
            if state[v] == 1 and not (g[v] > offer):
                continue
            g[v] = offer
            f[v] = g_ratio * offer + (1.0 - g_ratio) * h[v]
            if grad and state[v] == 0:
                members[count] = v
                where[v] = count
                count += 1
            state[v] = 1
            parent[v] = top_c
            if finishing:
                continue  # nothing is selected after the goal: no heap entry needed
            # Sift the new entry up.
            i = size
            size += 1
            while i > 0:
                up = (i - 1) // 2
                if _less(f[v], v, heap_f[up], heap_c[up]):
                    heap_f[i] = heap_f[up]
                    heap_c[i] = heap_c[up]
                    i = up
                else:
                    break
            heap_f[i] = f[v]
            heap_c[i] = v
        if finishing:
            _softmax_grad(members, count, f, grad_in, grad_out, temperature, coef, float(extra))
            return selected
    return -selected


def search(
    free: np.ndarray,
    phi: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    g_ratio: float = 0.5,
    limit: int | None = None,
) -> tuple[list[tuple[int, int]] | None, int, np.ndarray]:
    """(path or None, expansions, history map) of the search on one map.

    ``free`` (H x W bool, True = free), ``phi`` (H x W, the guidance cost, converted to float64),
    ``limit``: most selections (default H * W, the paper's planning-time Tmax of 100%).
    """
    free = np.ascontiguousarray(free, dtype=np.bool_)
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    height, width = free.shape
    n = height * width
    history = np.zeros(n, dtype=np.uint8)
    parent = np.full(n, -1, dtype=np.int64)
    s = start[0] * width + start[1]
    t = goal[0] * width + goal[1]
    none = np.empty(0, dtype=np.float64)
    count = _search(
        free, phi, s, t, float(g_ratio), n if limit is None else int(limit), history, parent,
        none, none, 1.0, 0,
    )
    hist = history.reshape(height, width)
    if count <= 0:
        return None, -count, hist
    cells = [t]
    while cells[-1] != s:
        cells.append(int(parent[cells[-1]]))
    cells.reverse()
    return [divmod(c, width) for c in cells], count, hist


@numba.njit(cache=True, nogil=True, parallel=True)
def _search_batch(free, phi, starts, goals, g_ratio, limit, histories, counts, grad_in, grad_out,
                  temperature, extra):
    n = free.shape[0]
    cells = free.shape[1] * free.shape[2]
    grad = grad_in.shape[1] > 0
    for i in numba.prange(n):
        parent = np.empty(cells, dtype=np.int64)
        if grad:
            counts[i] = _search(free[i], phi[i], starts[i], goals[i], g_ratio, limit,
                                histories[i], parent, grad_in[i], grad_out[i], temperature,
                                extra[i])
        else:
            none = np.empty(0, dtype=np.float64)
            counts[i] = _search(free[i], phi[i], starts[i], goals[i], g_ratio, limit,
                                histories[i], parent, none, none, temperature, 0)


def post_solve_steps(counts: np.ndarray, limit: int) -> np.ndarray:
    """For each problem of a batch (signed counts as ``_search`` returns them): how many
    selections the batched search makes after its goal, until the batch's last problem is solved
    or ``limit`` selections are made (0 for unsolved problems)."""
    counts = np.asarray(counts)
    solved = counts > 0
    last = int(counts.max()) if solved.all() else int(limit)
    return np.where(solved, last - counts, 0).astype(np.int64)


def search_batch(
    free: np.ndarray,
    phi: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    g_ratio: float = 0.5,
    limit: int | None = None,
    grad_history: np.ndarray | None = None,
    extra: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The search on a batch (``free``, ``phi``: N x H x W; ``starts``, ``goals``: flat indices),
    in parallel over the problems: (histories N x H*W uint8, signed selection counts as
    ``_search`` returns them, and dL/d phi (N x H*W) when ``grad_history`` = dL/d histories is
    given). ``extra`` (N,): the post-solve selections of each problem (``post_solve_steps``) for
    the gradient; with them, a problem's goal entry of ``grad_history`` is taken as 0, as the
    clamp of the history at 1 makes it in the batched search."""
    free = np.ascontiguousarray(free, dtype=np.bool_)
    phi = np.ascontiguousarray(phi, dtype=np.float64)
    n, height, width = free.shape
    cells = height * width
    histories = np.zeros((n, cells), dtype=np.uint8)
    counts = np.zeros(n, dtype=np.int64)
    starts = np.asarray(starts, dtype=np.int64)
    goals = np.asarray(goals, dtype=np.int64)
    steps = np.zeros(n, dtype=np.int64) if extra is None else np.asarray(extra, dtype=np.int64)
    if grad_history is None:
        grad_in = np.zeros((n, 0), dtype=np.float64)
        grad_out = np.zeros((n, 0), dtype=np.float64)
    else:
        grad_in = np.array(grad_history, dtype=np.float64).reshape(n, cells)
        repeated = steps > 0
        grad_in[np.flatnonzero(repeated), goals[repeated]] = 0.0
        grad_out = np.zeros((n, cells), dtype=np.float64)
    _search_batch(
        free, phi, starts, goals, float(g_ratio), cells if limit is None else int(limit),
        histories, counts, grad_in, grad_out, float(np.sqrt(width)), steps,
    )
    return histories, counts, None if grad_history is None else grad_out
