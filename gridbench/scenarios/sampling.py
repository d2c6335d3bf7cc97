"""Start and goal sampling: the one sampler, scalar (``sample_start_goal``) and batched
(``sample_start_goal_batch``).

Both draw the same distribution: the start uniform among the free cells, the goal uniform among
the cells whose optimal cost from the start under the movement model ``moves`` (the BFS
distance for ``4`` and ``moore``, the octile cost for ``octile``; ``gridbench.oracle``) lies in
``[min_distance, max_distance]``; a start without such a goal is redrawn, up to
``MAX_START_TRIES`` times. The draws are the same for every model (the same random numbers, the
same rule); only the distances they filter on and the optimum they return are the model's, so a
``4`` stream is what it was before movement models existed. Both use one core, the oracle's
search from the start, ``_count_within`` and ``_nth_within``; they differ only in where the
two picks of a try come from:

- scalar: ``rng.integers(free cells)`` and ``rng.integers(matching cells)``, drawn as needed
  (a suite's scenarios are drawn this way, so this stream must never change);
- batched: a table of uniforms drawn up front, ``FIRST_PASS_TRIES`` tries per map for the whole
  batch, then the rest for the few maps that failed them; 4-connected maps of at most 64 cells
  take a bit-parallel kernel (same rule, goals enumerated level by level).
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np

from gridbench.api import Cell
from gridbench.errors import GridbenchError
from gridbench.moves import check as check_moves
from gridbench.oracle import MODEL_CODES, _bfs, _model_distances
from gridbench.scenarios.scenario import ScenarioBatch

#: How many start cells are tried on one map before the sampler gives up on the map.
MAX_START_TRIES = 32

#: Start tries in the first batched pass; maps that fail them all get the remaining
#: ``MAX_START_TRIES - FIRST_PASS_TRIES`` tries in a second pass (a few percent of maps).
FIRST_PASS_TRIES = 2

#: ``max_distance=None`` as a number.
_NO_LIMIT = np.iinfo(np.int64).max


def check_distances(min_distance: object, max_distance: object) -> None:
    """``GridbenchError`` unless ``1 <= min_distance <= max_distance`` (None: no upper limit)."""
    if isinstance(min_distance, bool) or not isinstance(min_distance, int | np.integer):
        raise GridbenchError(f"min_distance must be an integer >= 1, got {min_distance!r}")
    if min_distance < 1:
        raise GridbenchError(f"min_distance must be an integer >= 1, got {min_distance!r}")
    if max_distance is None:
        return
    if isinstance(max_distance, bool) or not isinstance(max_distance, int | np.integer):
        raise GridbenchError(f"max_distance must be an integer or null, got {max_distance!r}")
    if max_distance < min_distance:
        raise GridbenchError(
            f"max_distance ({max_distance}) must be >= min_distance ({min_distance})"
        )


@numba.njit(cache=True, nogil=True)
def _count_within(dist: np.ndarray, min_distance: int, max_distance: int) -> int:
    """Cells of the flat distance array ``dist`` in ``[min_distance, max_distance]``."""
    matches = 0
    for d in dist:
        if min_distance <= d <= max_distance:
            matches += 1
    return matches


@numba.njit(cache=True, nogil=True)
def _nth_within(dist: np.ndarray, min_distance: int, max_distance: int, pick: int) -> int:
    """The ``pick``-th (0-based, row-major: as ``np.flatnonzero`` lists them) cell counted by
    ``_count_within``."""
    for cell in range(dist.size):
        d = dist[cell]
        if min_distance <= d <= max_distance:
            if pick == 0:
                return cell
            pick -= 1
    return -1


def _optimum(value: float | np.number, moves: str) -> int | float:
    """A distance of the oracle as ``Scenario.optimal``: an int for ``4``, else a float."""
    return int(value) if moves == "4" else float(value)


def sample_start_goal(
    grid: np.ndarray,
    rng: np.random.Generator,
    min_distance: int = 1,
    max_distance: int | None = None,
    moves: str = "4",
) -> tuple[Cell, Cell, int | float] | None:
    """Draw a connected start and goal on ``grid``; return ``(start, goal, optimal)`` or None.

    ``optimal`` is the optimal cost between them under ``moves`` (an int for ``4``, a float
    for ``octile`` and ``moore``), and ``min_distance``/``max_distance`` bound it. None
    when all ``MAX_START_TRIES`` starts fail (the map has no suitable pair, or it is too rare to
    find).
    """
    check_distances(min_distance, max_distance)
    model = MODEL_CODES[check_moves(moves)]
    grid = np.ascontiguousarray(grid, dtype=np.bool_)
    free = np.flatnonzero(~grid)
    if free.size < 2:
        return None
    width = grid.shape[1]
    upper = _NO_LIMIT if max_distance is None else int(max_distance)
    for _ in range(MAX_START_TRIES):
        start = int(free[rng.integers(free.size)])
        if model == 0:
            dist = _bfs(grid, start, -1).ravel()
        else:
            dist = _model_distances(grid, start, -1, model).ravel()
        matches = _count_within(dist, min_distance, upper)
        if matches:
            goal = _nth_within(dist, min_distance, upper, int(rng.integers(matches)))
            return divmod(start, width), divmod(goal, width), _optimum(dist[goal], moves)
    return None


# One skeleton for the batched samplers of every movement model: the distance search is the only
# difference. The kernel closes over a bool, not over the search itself: numba keys a cached
# kernel on its closure's contents, and a jitted function pickles with a fresh random id in
# every process, so a kernel closing over one would be compiled again (and cached again) on every
# run. The bool is a compile-time constant (numba prunes the other branch before typing), so each
# kernel holds one search call, as the two hand-written kernels it replaced did. The generated
# kernels time the same as those (which differ only in register allocation): median us per map
# (a call on 32 maps of 64x64 or 4 of 256x256, 20% random obstacles, the first pass's two start
# tries) over 61 interleaved rounds, hand-written vs generated, ratio = median of the rounds' own
# ratios; two runs: 64x64 "4" 104 vs 100 (1.00), 93.0 vs 89.8 (0.99); "moore" 79.4 vs 81.0
# (1.02), 61.2 vs 61.0 (0.99); "octile" 304 vs 305 (1.01), 277 vs 276 (1.00); 256x256 "4" 2239
# vs 2260 (1.00), 2264 vs 2248 (0.99); "moore" 1.02, 1.00; "octile" 3723 vs 3605 (0.99), 3645
# vs 3800 (1.01). Noise: a loaded 2-core machine (a test suite and benchmarks running beside
# it), 2026-12-24; rerun with ``python tests/benchmarks/test_bench_search_template.py 61
# sampler`` (or pytest ``-k sampler`` there), which keeps the hand-written pair as its baseline.
def _pairs_kernel(four: bool, name: str) -> Callable[..., None]:
    """The batched sampler kernel called ``name``: on ``_bfs``'s int distances when ``four``,
    else on ``_model_distances``' under the kernel's last argument, ``model``
    (``gridbench.oracle.MODEL_CODES``)."""

    def sample_pairs(
        grids: np.ndarray,
        width: int,
        uniforms: np.ndarray,
        min_distance: int,
        max_distance: int,
        starts: np.ndarray,
        goals: np.ndarray,
        optimal: np.ndarray,
        model: int = 0,
    ) -> None:
        count, n = grids.shape
        tries = uniforms.shape[1] // 2
        free = np.empty(n, dtype=np.int64)
        for b in range(count):
            if starts[b] >= 0:
                continue
            flat = grids[b]
            nfree = 0
            for cell in range(n):
                if not flat[cell]:
                    free[nfree] = cell
                    nfree += 1
            if nfree < 2:
                continue
            grid = flat.reshape(n // width, width)
            for t in range(tries):
                start = free[min(int(uniforms[b, 2 * t] * nfree), nfree - 1)]
                if four:
                    dist = _bfs(grid, start, -1).ravel()
                else:
                    dist = _model_distances(grid, start, -1, model).ravel()
                matches = _count_within(dist, min_distance, max_distance)
                if matches == 0:
                    continue
                pick = min(int(uniforms[b, 2 * t + 1] * matches), matches - 1)
                goal = _nth_within(dist, min_distance, max_distance, pick)
                starts[b] = start
                goals[b] = goal
                optimal[b] = dist[goal]
                break

    # Named like a module-level kernel: in profiles, numba's messages and its cache files.
    sample_pairs.__name__ = sample_pairs.__qualname__ = name
    return numba.njit(cache=True, nogil=True)(sample_pairs)


#: For each flat map ``grids[b]`` with ``starts[b] < 0``: try ``uniforms.shape[1] // 2``
#: starts, ``sample_start_goal``'s tries with picks ``min(int(u * n), n - 1)`` from the
#: uniforms ``grids[b]``'s row holds. Maps that fail every try keep ``starts < 0``.
#: ``(grids, width, uniforms, min_distance, max_distance, starts, goals, optimal)``; 4-connected.
_sample_pairs = _pairs_kernel(True, "_sample_pairs")

#: ``_sample_pairs`` under movement model ``model`` (a ninth argument,
#: ``gridbench.oracle.MODEL_CODES``): the same tries and picks on the model's distances;
#: ``optimal`` is float64.
_sample_pairs_model = _pairs_kernel(False, "_sample_pairs_model")


@numba.njit(cache=True, nogil=True, inline="always")
def _popcount(x: np.uint64) -> int:
    """Number of set bits (SWAR; numba has no popcount intrinsic)."""
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return int((x * np.uint64(0x0101010101010101)) >> np.uint64(56))


@numba.njit(cache=True, nogil=True, inline="always")
def _nth_bit(x: np.uint64, k: int) -> int:
    """Position of the ``k``-th (0-based, from the least significant) set bit of ``x``."""
    for _ in range(k):
        x &= x - np.uint64(1)
    low = x & (~x + np.uint64(1))
    position = 0
    while low > np.uint64(1):
        low >>= np.uint64(1)
        position += 1
    return position


@numba.njit(cache=True, nogil=True)
def _sample_pairs_bits(
    grids: np.ndarray,
    width: int,
    uniforms: np.ndarray,
    min_distance: int,
    max_distance: int,
    starts: np.ndarray,
    goals: np.ndarray,
    optimal: np.ndarray,
) -> None:
    """``_sample_pairs`` for maps of at most 64 cells, ten times faster: each map is one uint64
    (bit ``row * width + col``), and BFS moves a whole frontier per level with four shifts, so
    there are no data-dependent branches per cell. Start and goal are picked with the same
    uniforms and rule, the goal among the matching cells taken level by level instead of in
    row-major order: the same distribution, other draws than ``_sample_pairs`` would make."""
    count, n = grids.shape
    tries = uniforms.shape[1] // 2
    one = np.uint64(1)
    every = np.uint64(0xFFFFFFFFFFFFFFFF) if n == 64 else (one << np.uint64(n)) - one
    not_first = np.uint64(0)  # cells that have a left neighbour
    not_last = np.uint64(0)  # cells that have a right neighbour
    for cell in range(n):
        c = cell % width
        if c != 0:
            not_first |= one << np.uint64(cell)
        if c != width - 1:
            not_last |= one << np.uint64(cell)
    w = np.uint64(width)
    levels = np.empty(n + 1, dtype=np.uint64)
    for b in range(count):
        if starts[b] >= 0:
            continue
        flat = grids[b]
        free = np.uint64(0)
        for cell in range(n):
            if not flat[cell]:
                free |= one << np.uint64(cell)
        nfree = _popcount(free)
        if nfree < 2:
            continue
        for t in range(tries):
            start = _nth_bit(free, min(int(uniforms[b, 2 * t] * nfree), nfree - 1))
            frontier = one << np.uint64(start)
            visited = frontier
            depth = 0
            matches = 0
            while frontier:
                levels[depth] = frontier
                if min_distance <= depth <= max_distance:
                    matches += _popcount(frontier)
                spread = (
                    ((frontier & not_first) >> one)
                    | ((frontier & not_last) << one)
                    | (frontier >> w)
                    | ((frontier << w) & every)
                )
                frontier = spread & free & ~visited
                visited |= frontier
                depth += 1
            if matches == 0:
                continue
            pick = min(int(uniforms[b, 2 * t + 1] * matches), matches - 1)
            stop = depth if max_distance >= depth else max_distance + 1
            for level in range(min_distance, stop):
                k = _popcount(levels[level])
                if pick < k:
                    starts[b] = start
                    goals[b] = _nth_bit(levels[level], pick)
                    optimal[b] = level
                    break
                pick -= k
            break


def sample_start_goal_batch(
    grids: np.ndarray,
    rng: np.random.Generator,
    min_distance: int = 1,
    max_distance: int | None = None,
    moves: str = "4",
) -> ScenarioBatch:
    """Start and goal for every map of ``grids`` (B, H, W), from ``sample_start_goal``'s
    distribution under ``moves`` (module doc); ``optimal`` is int64 for ``4``, float64 for the
    8-connected models.

    Returns a batch of the maps that got a pair (in order); maps without one are left out.
    """
    check_distances(min_distance, max_distance)
    model = MODEL_CODES[check_moves(moves)]
    grids = np.ascontiguousarray(grids, dtype=np.bool_)
    count, height, width = grids.shape
    upper = _NO_LIMIT if max_distance is None else int(max_distance)
    flat = grids.reshape(count, height * width)
    starts = np.full(count, -1, dtype=np.int64)
    goals = np.full(count, -1, dtype=np.int64)
    optimal = np.zeros(count, dtype=np.int64 if model == 0 else np.float64)

    def kernel(flat, width, uniforms, lower, upper, starts, goals, optimal) -> None:
        if model != 0:
            _sample_pairs_model(flat, width, uniforms, lower, upper, starts, goals, optimal, model)
        elif height * width <= 64:
            _sample_pairs_bits(flat, width, uniforms, lower, upper, starts, goals, optimal)
        else:
            _sample_pairs(flat, width, uniforms, lower, upper, starts, goals, optimal)

    first = min(FIRST_PASS_TRIES, MAX_START_TRIES)
    kernel(flat, width, rng.random((count, 2 * first)), min_distance, upper, starts, goals, optimal)
    failed = np.flatnonzero(starts < 0)
    if failed.size and MAX_START_TRIES > first:
        rest = rng.random((failed.size, 2 * (MAX_START_TRIES - first)))
        s, g, o = starts[failed], goals[failed], optimal[failed]
        kernel(flat[failed], width, rest, min_distance, upper, s, g, o)
        starts[failed], goals[failed], optimal[failed] = s, g, o
    ok = starts >= 0
    if ok.all():
        return ScenarioBatch(grids, starts, goals, optimal)
    return ScenarioBatch(grids[ok], starts[ok], goals[ok], optimal[ok])
