"""Simple subgoal graphs (Uras, Koenig & Hernandez, ICAPS 2013): optimal search under octile.

The movement model is ``octile`` only (8 neighbours, diagonals cost sqrt(2), a diagonal step
needs both side cells free; ``gridbench.moves``); under ``4`` or ``moore`` ``prepare()`` and
``plan()`` raise ValueError.

Definitions (the paper's). A *subgoal* is a free cell s with a blocked diagonal neighbour b
whose two cells adjacent to both s and b are free: the free cells at the convex corners of the
obstacles, where shortest paths bend. Two cells are *h-reachable* when the shortest path between
them costs their octile distance h (an obstacle-free freespace-shortest path exists), and
*direct-h-reachable* when, moreover, no shortest path between them passes through a subgoal.
The shortest paths between u and v = u + i*d + j*c (d a diagonal step, c one of its two axis
steps) are the orderings of i steps d and j steps c; they sweep the parallelogram of cells
u + a*d + b*c, 0 <= a <= i, 0 <= b <= j. When v is direct-h-reachable from u, the whole
parallelogram is free of obstacles and of subgoals, so the *diagonal-first* path (i steps d,
then j steps c) is one of them, free.

``prepare(grid, moves)`` builds the map's index:

1. the subgoals, numbered in row-major order;
2. *clearances* for each of the 8 directions and every cell: the number of steps one can take
   from the cell in that direction through free cells that are not subgoals (diagonal steps
   only where both side cells are free);
3. the edges, by the paper's clearance-based scan (``GetDirectHReachable``, ``_scan``) from
   every subgoal: the subgoal at the end of each of the 8 rays (one step past its clearance);
   then, for each diagonal d, walking its ray and from each cell of it the rays of d's two axis
   directions, each bounded by the clearance of the previous one in that direction (a ray that
   stops earlier, at an obstacle or a subgoal, cuts every later ray short there, since every
   cell beyond that point has the stopping cell in its parallelogram). Every subgoal found
   this way lies at the end of a free diagonal-first path from the scanned cell, with a
   parallelogram free of obstacles and other subgoals, and every subgoal direct-h-reachable
   from it is found: the edges are exactly the direct-h-reachable pairs (the tests compare them
   with the definition, by the oracle's distances, on random grids).

Edges are kept in CSR arrays (``offsets``, then one int32 row per edge: the target subgoal and
the cost as the exact pair (axis steps, diagonal steps) of the octile distance), one per
direction of a pair. The clearances (8 per cell, uint16 while the sides fit) are most of the
index: about 20 bytes a cell with the subgoal numbers; each node has a 32-byte record of
scratch.

A query from s to g (``_query``): s and g join the graph as two more nodes unless they are
subgoals. The start's edges are the scan from s, with g as one more place where rays stop (so
"g is direct-h-reachable from s" is an edge too); the goal's are the scan from g (direct-h-
reachable subgoals), kept as a per-subgoal "link to the goal" valid for this query's stamp.
These nodes and edges are the subgoal graph of the subgoals plus s and g, so the shortest path
through it costs the grid's optimum (the paper's theorem: a shortest path bends only at
subgoals, and each of its straight-and-diagonal pieces splits at the nodes it passes into
direct-h-reachable pairs; edges between h-reachable pairs that are not direct, such as a
subgoal edge passing through s or g, cost a real path and change nothing). A* over the graph
uses the octile heuristic (consistent on it: every edge costs its octile distance); ties on f go
to the larger g. Each edge of the answer becomes cells by its diagonal-first path from the
end nearer the start (free: the parallelogram of a direct-h-reachable pair is free, and so are
the side cells of its diagonal steps, or a subgoal would lie on a shortest path), checked step
by step as it is written (a failed check would be a bug, and raises RuntimeError).

Costs stay exact as in ``planners/astar.py``: a cost is the pair (axis, diag), compared
through the float ``axis + diag * sqrt(2)``, which orders the real costs exactly at these sizes.

Nothing in a query grows with the map: the clearances make each ray one lookup, a scan touches
the cells of its four diagonals, and every per-node scratch value (g, parent, open and closed
marks, goal links) is valid only where its uint32 stamp equals the query's number, so nothing
is cleared between queries. ``expansions`` counts the graph nodes taken off the open list and
expanded (the start included, the goal not, stale entries not); the scans are not counted. One
planner object holds one map's index and scratch; ``plan()`` takes a lock, so threads that
share a planner take turns.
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

# The 8 steps in gridbench.moves.STEPS order: up, down, left, right, then the diagonals
# up-left, up-right, down-left, down-right. numba freezes the tuples into constants.
_DR = tuple(dr for dr, _ in movement.STEPS["octile"])
_DC = tuple(dc for _, dc in movement.STEPS["octile"])
_SQRT2 = movement.SQRT2

# A node limit no graph can reach; stands for "no limit" inside the kernel.
_NO_LIMIT = np.iinfo(np.int64).max
# Hot indices go through _u(i): numba wraps a negative signed index around (a compare and a
# select per access) but uses an unsigned one as it is (as in planners/astar.py).
_u = np.uint64

# The columns of a node's record (uint32; one 32-byte record per node). Three stamps, each
# valid where it equals the query's number: g and parent are set; expanded; linked to the goal.
_SEEN, _CLOSED, _LINKED = 0, 1, 2
_GA, _GD, _PARENT, _LINK_A, _LINK_D = 3, 4, 5, 6, 7  # g, parent, the edge to the goal (if linked)

# Query outcomes of _query.
_FOUND, _NO_PATH, _LIMIT, _BROKEN = 0, 1, 2, 3


@dataclass(frozen=True)
class SearchConfig:
    """Settings of the subgoal-graph planner (the registry's ``**config``)."""

    max_expansions: int | None = None
    """Give up (path None) after expanding this many graph nodes; None means search until done."""

    def __post_init__(self) -> None:
        # The compiled search counts in int64: a larger limit cannot be passed to it.
        if self.max_expansions is not None and not 0 <= self.max_expansions <= _NO_LIMIT:
            raise ValueError(
                f"config key 'max_expansions' must be a non-negative integer at most "
                f"{_NO_LIMIT} (2**63 - 1) or null, got {self.max_expansions!r}"
            )


@numba.njit(cache=True, nogil=True)
def _find_subgoals(blocked: np.ndarray, sub_id: np.ndarray) -> np.ndarray:
    """Number the subgoals of the (height, width) grid ``blocked`` in row-major order into
    ``sub_id`` (flat, -1 elsewhere); the graph's node table: the (row, col) of each subgoal,
    then two rows for a query's start and goal."""
    height, width = blocked.shape
    count = 0
    for r in range(height):
        for c in range(width):
            sub_id[r * width + c] = -1
            if blocked[r, c]:
                continue
            for k in range(4, 8):
                br = r + _DR[k]
                bc = c + _DC[k]
                if 0 <= br < height and 0 <= bc < width:
                    if blocked[br, bc] and not blocked[br, c] and not blocked[r, bc]:
                        sub_id[r * width + c] = count
                        count += 1
                        break
    nodes = np.zeros((count + 2, 2), dtype=np.int32)
    for p in range(height * width):
        if sub_id[p] >= 0:
            nodes[sub_id[p], 0] = p // width
            nodes[sub_id[p], 1] = p % width
    return nodes


@numba.njit(cache=True, nogil=True)
def _fill_clearances(blocked: np.ndarray, sub_id: np.ndarray, clear: np.ndarray) -> None:
    """``clear[p, k]``: how many steps ``k`` (``_DR``, ``_DC``) lead from free cell ``p`` through
    free cells that are not subgoals, each step legal under ``octile``; 0 on blocked cells."""
    height, width = blocked.shape
    for k in range(8):
        dr = _DR[k]
        dc = _DC[k]
        # Visit each cell after the one a step k away from it.
        r0, r1, rs = (height - 1, -1, -1) if dr > 0 else (0, height, 1)
        c0, c1, cs = (width - 1, -1, -1) if dc > 0 else (0, width, 1)
        for r in range(r0, r1, rs):
            for c in range(c0, c1, cs):
                p = r * width + c
                clear[p, k] = 0
                if blocked[r, c]:
                    continue
                qr = r + dr
                qc = c + dc
                if qr < 0 or qr >= height or qc < 0 or qc >= width or blocked[qr, qc]:
                    continue
                q = qr * width + qc
                if sub_id[q] >= 0:
                    continue
                if dr != 0 and dc != 0 and (blocked[qr, c] or blocked[r, qc]):
                    continue
                clear[p, k] = clear[q, k] + 1


@numba.njit(cache=True, nogil=True)
def _stop_distance(r: int, c: int, dr: int, dc: int, sr: int, sc: int, reach: int) -> int:
    """k in 1..``reach`` with (r + k dr, c + k dc) == (sr, sc), else 0 (also when sr < 0)."""
    if sr < 0:
        return 0
    if dr == 0:
        if sr != r:
            return 0
        k = (sc - c) * dc
    elif dc == 0:
        if sc != c:
            return 0
        k = (sr - r) * dr
    else:
        k = (sr - r) * dr
        if (sc - c) * dc != k:
            return 0
    return k if 1 <= k <= reach else 0


@numba.njit(cache=True, nogil=True)
def _scan(
    r0: int,
    c0: int,
    height: int,
    width: int,
    blocked: np.ndarray,
    sub_id: np.ndarray,
    clear: np.ndarray,
    sr: int,
    sc: int,
    stop_node: int,
    out: np.ndarray,
    at: int,
    write: bool,
) -> int:
    """GetDirectHReachable from cell (r0, c0): the subgoals direct-h-reachable from it, each at
    the end of a free diagonal-first path. The cell (sr, sc) (none when sr < 0) stops rays as a
    subgoal would and is reported as node ``stop_node``. When ``write``, the i-th node found,
    its axis and its diagonal steps go to ``out[at + i, 0..2]``; the number found."""
    n = 0
    p = r0 * width + c0
    for k in range(4):
        dr = _DR[k]
        dc = _DC[k]
        j = np.int64(clear[p, k])
        t = _stop_distance(r0, c0, dr, dc, sr, sc, j)
        node = -1
        if t:
            node = stop_node
            j = t - 1
        else:
            qr = r0 + (j + 1) * dr
            qc = c0 + (j + 1) * dc
            if 0 <= qr < height and 0 <= qc < width:
                node = sub_id[qr * width + qc]
        if node >= 0:
            if write:
                out[at + n, 0] = node
                out[at + n, 1] = j + 1
                out[at + n, 2] = 0
            n += 1
    for k in range(4, 8):
        dr = _DR[k]
        dc = _DC[k]
        kv = 0 if dr < 0 else 1  # d's axis steps: vertical, horizontal
        kh = 2 if dc < 0 else 3
        # The bounds of the axis rays, from those of the scanned cell itself.
        mv = np.int64(clear[p, kv])
        t = _stop_distance(r0, c0, dr, 0, sr, sc, mv)
        if t:
            mv = t - 1
        mh = np.int64(clear[p, kh])
        t = _stop_distance(r0, c0, 0, dc, sr, sc, mh)
        if t:
            mh = t - 1
        reach = np.int64(clear[p, k])
        t = _stop_distance(r0, c0, dr, dc, sr, sc, reach)
        node = -1
        if t:
            node = stop_node
            reach = t - 1
        else:
            lr = r0 + reach * dr
            lc = c0 + reach * dc
            qr = lr + dr
            qc = lc + dc
            if 0 <= qr < height and 0 <= qc < width:
                if not blocked[lr, qc] and not blocked[qr, lc]:
                    node = sub_id[qr * width + qc]
        if node >= 0:
            if write:
                out[at + n, 0] = node
                out[at + n, 1] = 0
                out[at + n, 2] = reach + 1
            n += 1
        for i in range(1, reach + 1):
            if mv == 0 and mh == 0:
                break
            r = r0 + i * dr
            c = c0 + i * dc
            q = r * width + c
            if mv > 0:
                j = np.int64(clear[q, kv])
                t = _stop_distance(r, c, dr, 0, sr, sc, j)
                if t:
                    j = t - 1
                if j < mv:
                    node = -1
                    if t:
                        node = stop_node
                    elif 0 <= r + (j + 1) * dr < height:
                        node = sub_id[q + (j + 1) * dr * width]
                    if node >= 0:
                        if write:
                            out[at + n, 0] = node
                            out[at + n, 1] = j + 1
                            out[at + n, 2] = i
                        n += 1
                    mv = j
            if mh > 0:
                j = np.int64(clear[q, kh])
                t = _stop_distance(r, c, 0, dc, sr, sc, j)
                if t:
                    j = t - 1
                if j < mh:
                    node = -1
                    if t:
                        node = stop_node
                    elif 0 <= c + (j + 1) * dc < width:
                        node = sub_id[q + (j + 1) * dc]
                    if node >= 0:
                        if write:
                            out[at + n, 0] = node
                            out[at + n, 1] = j + 1
                            out[at + n, 2] = i
                        n += 1
                    mh = j
    return n


@numba.njit(cache=True, nogil=True)
def _build_edges(
    blocked: np.ndarray, sub_id: np.ndarray, clear: np.ndarray, nodes: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The subgoal graph in CSR form: ``offsets`` (int64, one more than the subgoals) and
    ``edges`` (int32, one row per edge: target subgoal, axis steps, diagonal steps), by one
    counting and one writing scan from each subgoal (the first ``len(nodes) - 2`` nodes)."""
    height, width = blocked.shape
    count = nodes.shape[0] - 2
    offsets = np.empty(count + 1, dtype=np.int64)
    none = np.empty((0, 3), dtype=np.int32)
    total = 0
    for s in range(count):
        offsets[s] = total
        r, c = nodes[s, 0], nodes[s, 1]
        total += _scan(r, c, height, width, blocked, sub_id, clear, -1, -1, -1, none, 0, False)
    offsets[count] = total
    edges = np.empty((total, 3), dtype=np.int32)
    for s in range(count):
        r, c = nodes[s, 0], nodes[s, 1]
        _scan(r, c, height, width, blocked, sub_id, clear, -1, -1, -1, edges, offsets[s], True)
    return offsets, edges


@numba.njit(cache=True, nogil=True)
def _heap_push(
    keys: np.ndarray, nodes: np.ndarray, size: int, key: float, tie: float, node: int
) -> int:
    """Push ``node`` onto the min-heap ordered by (``keys[:, 0]``, ``keys[:, 1]``); the new size."""
    i = _u(size)
    while i > 0:
        up = (i - _u(1)) >> _u(1)
        if keys[up, 0] < key or (keys[up, 0] == key and keys[up, 1] <= tie):
            break
        keys[i, 0] = keys[up, 0]
        keys[i, 1] = keys[up, 1]
        nodes[i] = nodes[up]
        i = up
    keys[i, 0] = key
    keys[i, 1] = tie
    nodes[i] = node
    return size + 1


@numba.njit(cache=True, nogil=True)
def _heap_pop(keys: np.ndarray, nodes: np.ndarray, size: int) -> tuple[int, int]:
    """Remove the least item of the heap of ``size`` items; (its node, the new size)."""
    top = nodes[0]
    size -= 1
    last = _u(size)
    key = keys[last, 0]
    tie = keys[last, 1]
    node = nodes[last]
    i = _u(0)
    while True:
        child = _u(2) * i + _u(1)
        if child >= last:
            break
        right = child + _u(1)
        if right < last and (
            keys[right, 0] < keys[child, 0]
            or (keys[right, 0] == keys[child, 0] and keys[right, 1] < keys[child, 1])
        ):
            child = right
        if keys[child, 0] > key or (keys[child, 0] == key and keys[child, 1] >= tie):
            break
        keys[i, 0] = keys[child, 0]
        keys[i, 1] = keys[child, 1]
        nodes[i] = nodes[child]
        i = child
    keys[i, 0] = key
    keys[i, 1] = tie
    nodes[i] = node
    return top, size


@numba.njit(cache=True, nogil=True)
def _segment(path: np.ndarray, at: int, br: int, bc: int, blocked: np.ndarray) -> bool:
    """Write the diagonal-first octile path from ``path[at]`` to (br, bc) into
    ``path[at + 1 ...]``; whether every step is legal."""
    r = path[at, 0]
    c = path[at, 1]
    dr = 1 if br > r else (-1 if br < r else 0)
    dc = 1 if bc > c else (-1 if bc < c else 0)
    rows = abs(br - r)
    cols = abs(bc - c)
    diagonals = min(rows, cols)
    for _ in range(diagonals):
        if blocked[r + dr, c] or blocked[r, c + dc] or blocked[r + dr, c + dc]:
            return False
        r += dr
        c += dc
        at += 1
        path[at, 0] = r
        path[at, 1] = c
    ar = dr if rows > cols else 0  # the axis step
    ac = 0 if rows > cols else dc
    for _ in range(max(rows, cols) - diagonals):
        r += ar
        c += ac
        if blocked[r, c]:
            return False
        at += 1
        path[at, 0] = r
        path[at, 1] = c
    return True


@numba.njit(cache=True, nogil=True)
def _query(
    blocked: np.ndarray,
    sub_id: np.ndarray,
    clear: np.ndarray,
    offsets: np.ndarray,
    edges: np.ndarray,
    nodes: np.ndarray,
    state: np.ndarray,
    found: np.ndarray,
    heap_keys: np.ndarray,
    heap_nodes: np.ndarray,
    stamp: int,
    sr: int,
    sc: int,
    gr: int,
    gc: int,
    max_expansions: int,
) -> tuple[np.ndarray, int, int]:
    """A shortest path from (sr, sc) to (gr, gc) through the subgoal graph; (its cells as a
    (k, 2) array, empty if none, the expansions, the outcome ``_FOUND`` ... ``_BROKEN``).

    Nodes: the subgoals 0..S-1, the start S and the goal S + 1 where they are not subgoals;
    ``nodes`` holds their (row, col) (the last two rows written here). ``state`` holds each
    node's record (columns ``_SEEN`` ... ``_LINK_D``), valid where its stamps equal ``stamp``;
    ``found`` the scans' results (rows 0..S+1 the start's, the rest the goal's); the heap has
    room for every push (one per edge and goal link of each expanded node, plus the start)."""
    height, width = blocked.shape
    count = nodes.shape[0] - 2
    expansions = 0
    if sr == gr and sc == gc:
        path = np.empty((1, 2), dtype=np.int64)
        path[0, 0] = sr
        path[0, 1] = sc
        return path, expansions, _FOUND
    source = sub_id[sr * width + sc]
    if source < 0:
        source = count
        nodes[count, 0] = sr
        nodes[count, 1] = sc
    target = sub_id[gr * width + gc]
    if target < 0:
        target = count + 1
        nodes[count + 1, 0] = gr
        nodes[count + 1, 1] = gc
    start_edges = 0
    if source == count:
        if target == count + 1:
            start_edges = _scan(
                sr, sc, height, width, blocked, sub_id, clear, gr, gc, target, found, 0, True
            )
        else:
            start_edges = _scan(
                sr, sc, height, width, blocked, sub_id, clear, -1, -1, -1, found, 0, True
            )
    if target == count + 1:
        links = found[count + 2 :]
        n = _scan(gr, gc, height, width, blocked, sub_id, clear, -1, -1, -1, links, 0, True)
        for i in range(n):
            rec = state[_u(links[i, 0])]
            rec[_LINKED] = stamp
            rec[_LINK_A] = links[i, 1]
            rec[_LINK_D] = links[i, 2]
    rec = state[_u(source)]
    rec[_SEEN] = stamp
    rec[_GA] = 0
    rec[_GD] = 0
    hr = abs(sr - gr)
    hc = abs(sc - gc)
    lo = min(hr, hc)
    size = _heap_push(heap_keys, heap_nodes, 0, (max(hr, hc) - lo) + lo * _SQRT2, 0.0, source)
    reached = False
    gave_up = False
    while size > 0:
        node, size = _heap_pop(heap_keys, heap_nodes, size)
        rec = state[_u(node)]
        if rec[_CLOSED] == stamp:
            continue
        if node == target:
            reached = True
            break
        if expansions >= max_expansions:
            gave_up = True
            break
        rec[_CLOSED] = stamp
        expansions += 1
        ga = np.int64(rec[_GA])
        gd = np.int64(rec[_GD])
        if node == count:
            first = 0
            last = start_edges
            out = found
        else:
            first = offsets[_u(node)]
            last = offsets[_u(node) + _u(1)]
            out = edges
        linked = target == count + 1 and rec[_LINKED] == stamp
        for e in range(first, last + 1):
            if e < last:
                nxt = out[_u(e), 0]
                na = ga + out[_u(e), 1]
                nd = gd + out[_u(e), 2]
            elif linked:
                nxt = count + 1
                na = ga + rec[_LINK_A]
                nd = gd + rec[_LINK_D]
            else:
                break
            to = state[_u(nxt)]
            if to[_CLOSED] == stamp:
                continue
            g_new = na + nd * _SQRT2
            if to[_SEEN] == stamp and not (g_new < to[_GA] + to[_GD] * _SQRT2):
                continue
            to[_SEEN] = stamp
            to[_GA] = na
            to[_GD] = nd
            to[_PARENT] = node
            hr = abs(nodes[_u(nxt), 0] - gr)
            hc = abs(nodes[_u(nxt), 1] - gc)
            lo = min(hr, hc)
            f = (na + max(hr, hc) - lo) + (nd + lo) * _SQRT2  # summed as one pair
            size = _heap_push(heap_keys, heap_nodes, size, f, -g_new, nxt)
    if not reached:
        outcome = _LIMIT if gave_up else _NO_PATH
        return np.empty((0, 2), dtype=np.int64), expansions, outcome
    # The nodes from the goal back to the start, then their cells edge by edge.
    hops = 0
    node = target
    while node != source:
        node = state[node, _PARENT]
        hops += 1
    chain = np.empty(hops + 1, dtype=np.int64)
    node = target
    for i in range(hops, -1, -1):
        chain[i] = node
        node = state[node, _PARENT]
    length = state[target, _GA] + state[target, _GD] + 1
    path = np.empty((length, 2), dtype=np.int64)
    path[0, 0] = sr
    path[0, 1] = sc
    at = 0
    for i in range(1, hops + 1):
        br = nodes[chain[i], 0]
        bc = nodes[chain[i], 1]
        steps = max(abs(br - path[at, 0]), abs(bc - path[at, 1]))
        if not _segment(path, at, br, bc, blocked):
            return np.empty((0, 2), dtype=np.int64), expansions, _BROKEN
        at += steps
    if at != length - 1 or path[at, 0] != gr or path[at, 1] != gc:
        return np.empty((0, 2), dtype=np.int64), expansions, _BROKEN
    return path, expansions, _FOUND


def _octile_only(moves: str) -> None:
    if moves != "octile":
        raise ValueError(
            f"subgoal-graph plans under octile only, not moves {moves!r}: it is optimal for "
            f"8-connected grids with diagonal cost sqrt(2) and no corner cutting"
        )


class SubgoalGraph:
    """Optimal search under ``octile`` over the map's simple subgoal graph (built by
    ``prepare()``, or on the first query of a map); ``expansions`` counts the graph nodes
    expanded."""

    def __init__(self, config: SearchConfig | None = None) -> None:
        self.config = config or SearchConfig()
        self._lock = threading.Lock()
        self._grid: np.ndarray | None = None
        self._moves: str | None = None
        self._stamp = 0
        self.subgoals = 0
        """Number of subgoals of the prepared map."""
        self.edges = 0
        """Number of (directed) edges between them."""

    def prepare(self, grid: np.ndarray, moves: str) -> int:
        """Build the subgoal graph of ``grid`` (bool, True = blocked) and the search's scratch
        space; the bytes kept (every array this planner holds for the map)."""
        _octile_only(moves)
        with self._lock:
            return self._prepare(grid, moves)

    def _prepare(self, grid: np.ndarray, moves: str) -> int:
        blocked = np.ascontiguousarray(grid, dtype=np.bool_)
        if blocked.ndim != 2:
            raise ValueError(f"the grid must be 2-D, got shape {blocked.shape}")
        height, width = blocked.shape
        # Clearances are at most max(height, width) - 1.
        dtype = np.uint16 if max(height, width) <= np.iinfo(np.uint16).max else np.int32
        sub_id = np.empty(height * width, dtype=np.int32)
        nodes = _find_subgoals(blocked, sub_id)
        clear = np.empty((height * width, 8), dtype=dtype)
        _fill_clearances(blocked, sub_id, clear)
        offsets, edges = _build_edges(blocked, sub_id, clear, nodes)
        count = nodes.shape[0] - 2
        self._blocked = blocked
        self._sub_id = sub_id
        self._clear = clear
        self._nodes = nodes
        self._offsets = offsets
        self._edges = edges
        self._state = np.zeros((count + 2, 8), dtype=np.uint32)
        self._found = np.empty((2 * (count + 2), 3), dtype=np.int32)
        # Pushes: the start, then at most one per edge and goal link of each expanded node.
        capacity = edges.shape[0] + 2 * (count + 2) + 1
        self._heap_keys = np.empty((capacity, 2), dtype=np.float64)
        self._heap_nodes = np.empty(capacity, dtype=np.int32)
        self._stamp = 0
        self._grid = grid
        self._moves = moves
        self.subgoals = count
        self.edges = int(edges.shape[0])
        kept = [sub_id, clear, nodes, offsets, edges, self._state, self._found]
        kept += [self._heap_keys, self._heap_nodes]
        if not np.may_share_memory(blocked, grid):
            kept.append(blocked)
        return int(sum(a.nbytes for a in kept))

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        """An optimal path from ``problem.start`` to ``problem.goal`` under ``octile``, or None
        if there is none (ValueError under another movement model). Deterministic: ``rng`` is
        unused; the runner enforces ``budget.time_s``."""
        _octile_only(problem.moves)
        (sr, sc), (gr, gc) = problem.start, problem.goal
        height, width = problem.grid.shape
        for name, (r, c) in (("start", (sr, sc)), ("goal", (gr, gc))):
            if not (0 <= r < height and 0 <= c < width):
                raise ValueError(f"{name} {(r, c)} is outside the {height}x{width} grid")
        limit = self.config.max_expansions
        with self._lock:
            if problem.grid is not self._grid or problem.moves != self._moves:
                self._prepare(problem.grid, problem.moves)
            if self._blocked[sr, sc] or self._blocked[gr, gc]:
                return PlanResult(path=None, failure="the start or the goal is a blocked cell")
            if self._stamp == np.iinfo(np.uint32).max:
                self._state[:, :_GA] = 0
                self._stamp = 0
            self._stamp += 1
            path, expansions, outcome = _query(
                self._blocked,
                self._sub_id,
                self._clear,
                self._offsets,
                self._edges,
                self._nodes,
                self._state,
                self._found,
                self._heap_keys,
                self._heap_nodes,
                self._stamp,
                sr,
                sc,
                gr,
                gc,
                _NO_LIMIT if limit is None else limit,
            )
        if outcome == _FOUND:
            # Zipping the two columns' lists builds the tuples several times faster than a loop.
            cells = list(zip(path[:, 0].tolist(), path[:, 1].tolist(), strict=True))
            return PlanResult(path=cells, expansions=int(expansions))
        if outcome == _LIMIT:
            failure = f"gave up after max_expansions={limit}"
        elif outcome == _NO_PATH:
            failure = "the goal is unreachable from the start"
        else:  # a bug: an edge whose cells are not free
            raise RuntimeError(
                f"subgoal-graph built an invalid path from {problem.start} to {problem.goal}"
            )
        return PlanResult(path=None, expansions=int(expansions), failure=failure)


@suite_aware
def make(suite: SuiteInfo | None = None, **config: object) -> SubgoalGraph:
    """Subgoal graph (Uras et al. 2013; optimal, octile only, compiled); config: max_expansions."""
    planner = SubgoalGraph(parse_config(SearchConfig, config, "subgoal-graph"))
    if suite is not None and suite.moves != "octile":
        raise NotApplicable(f"subgoal-graph plans under octile only, not moves {suite.moves!r}")
    # Load the compiled kernels now, so that the first timed prepare() and plan() do not pay
    # for it: a map with subgoals, queries between subgoals and between other cells.
    grid = np.zeros((4, 4), dtype=bool)
    grid[1, 1] = True
    budget, rng = Budget(), np.random.default_rng(0)
    planner.prepare(grid, "octile")
    for start, goal in (((0, 0), (3, 3)), ((0, 2), (2, 0)), ((3, 3), (3, 3))):
        planner.plan(Problem(grid, start, goal, moves="octile"), budget, rng)
    planner.prepare(np.zeros((1, 1), dtype=bool), "octile")
    return planner
