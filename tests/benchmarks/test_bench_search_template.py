"""The breadth-first search kernels generated from one template (``planners.astar._bfs_kernel``:
``_bfs_path`` under ``"4"``, ``_bfs_moore`` under ``"moore"``) against the hand-written pair they
replaced, kept here verbatim as the baseline (``_hand_bfs_4``, ``_hand_bfs_moore``), side by side in
one process.

The machine is shared and noisy, so the two are not timed one after the other: each round plans
the same 500 queries with one kernel, then with the other (which goes first alternates), and the
figure is the median over the rounds of the mean time per query, in us. The kernels are called
directly on one prepared state (the planner's Python layer is the same for both and is left out).
Maps: 64x64 and 256x256 with 20% random obstacles; queries: free start and goal cells drawn at
random (some cut off from each other). Both kernels must return the same path and expansions on
every query.

The same way, the batched sampler kernels generated from one template
(``gridbench.scenarios.sampling._pairs_kernel``) against the hand-written pair they replaced
(``-k sampler``: us per map, under ``4``, ``moore`` and ``octile``), and the oracle's padded BFS
kernels with the step count fixed at compile time (``gridbench.oracle._bfs_padded_kernel``) against
the hand-written one that took it at run time (``-k oracle``: us per search, under ``4`` and
``moore``); for these two the ratio is the median of the rounds' own ratios (see
``_interleaved_us``).

Run: ``pytest tests/benchmarks/test_bench_search_template.py --benchmark-only -s`` (prints the
figures; ``extra_info`` holds them too), or ``python tests/benchmarks/test_bench_search_template.py
[rounds] [bfs,sampler,oracle]``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
import pytest

from gridbench.oracle import _bfs, _model_distances, _padded, _unpadded
from gridbench.scenarios.sampling import _count_within, _nth_within
from planners import astar
from planners.astar import (
    _DCOL,
    _DCOL8,
    _DROW,
    _DROW8,
    _HEIGHT,
    _NO_LIMIT,
    _OUTSIDE,
    _PAIRS,
    _WIDTH,
    _as,
    _chain_length,
    _new_search,
    _outside,
    _part,
    _state_4,
    _trace,
    _u,
    _view,
)

DENSITY = 0.2
SIZES = (64, 256)
QUERIES = 500
ROUNDS = 21
Kernel = Callable[[np.ndarray, int, int, int, int, int], tuple[int, int]]
Query = tuple[int, int, int, int]


# The hand-written kernels as they were in planners/astar.py before the template replaced them.
@numba.njit(cache=True, nogil=True)
def _hand_bfs_4(
    mem: np.ndarray, sr: int, sc: int, gr: int, gc: int, max_expansions: int
) -> tuple[int, int]:
    """Breadth-first search on the state ``mem`` (``_state_4`` with a queue); same return
    value as ``_astar``."""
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
        for k in range(4):
            nr = r + _DROW[k]
            nc = c + _DCOL[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width:
                continue
            nb = nr * width + nc
            if stamp[_u(nb)] != seen and not flat[_u(nb)]:
                stamp[_u(nb)] = seen
                parent[_u(nb)] = cell
                queue[_u(tail)] = nb
                tail += 1
    return 0, expansions


@numba.njit(cache=True, nogil=True)
def _hand_bfs_moore(
    mem: np.ndarray, sr: int, sc: int, gr: int, gc: int, max_expansions: int
) -> tuple[int, int]:
    """Breadth-first search under ``moore`` on the state ``mem`` (``_state_4`` with a queue);
    same return value as ``_astar``."""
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
    seen = _new_search(mem, stamp, 1)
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
        for k in range(8):
            nr = r + _DROW8[k]
            nc = c + _DCOL8[k]
            if nr < 0 or nr >= height or nc < 0 or nc >= width:
                continue
            nb = nr * width + nc
            if stamp[_u(nb)] != seen and not flat[_u(nb)]:
                stamp[_u(nb)] = seen
                parent[_u(nb)] = cell
                queue[_u(tail)] = nb
                tail += 1
    return 0, expansions


# model -> (hand-written, generated)
PAIRS: dict[str, tuple[Kernel, Kernel]] = {
    "4": (_hand_bfs_4, astar._bfs_path),
    "moore": (_hand_bfs_moore, astar._bfs_moore),
}


def random_queries(size: int, count: int, seed: int) -> tuple[np.ndarray, list[Query]]:
    """A size x size map with 20% random obstacles and ``count`` (start row, start col, goal
    row, goal col) queries between free cells drawn at random."""
    rng = np.random.default_rng(seed)
    grid = rng.random((size, size)) < DENSITY
    rows, cols = np.nonzero(~grid)
    ends = rng.integers(len(rows), size=(count, 2))
    return grid, [(int(rows[s]), int(cols[s]), int(rows[g]), int(cols[g])) for s, g in ends]


def answers(kernel: Kernel, mem: np.ndarray, queries: list[Query]) -> list[tuple]:
    """Each query's (path length, expansions, path as flat cells) from ``kernel``."""
    out = []
    for query in queries:
        length, expansions = kernel(mem, *query, _NO_LIMIT)
        path = _view(mem, int(mem[6]) - 1, np.int64)[: max(length, 0)].tolist()
        out.append((length, expansions, path))
    return out


def _per_query_us(kernel: Kernel, mem: np.ndarray, queries: list[Query]) -> float:
    begin = time.perf_counter()
    for sr, sc, gr, gc in queries:
        kernel(mem, sr, sc, gr, gc, _NO_LIMIT)
    return (time.perf_counter() - begin) / len(queries) * 1e6


def measure(model: str, size: int, rounds: int = ROUNDS) -> dict[str, float]:
    """Median us per query of the hand-written and the generated kernel of ``model`` on one
    random size x size map, over ``rounds`` interleaved rounds of the same 500 queries; their
    answers are checked equal first."""
    hand, generated = PAIRS[model]
    grid, queries = random_queries(size, QUERIES, seed=size)
    mem = _state_4(grid, 0, None)
    assert answers(hand, mem, queries) == answers(generated, mem, queries)
    times: dict[Kernel, list[float]] = {hand: [], generated: []}
    for i in range(rounds):
        for kernel in (hand, generated) if i % 2 else (generated, hand):
            times[kernel].append(_per_query_us(kernel, mem, queries))
    hand_us = float(np.median(times[hand]))
    generated_us = float(np.median(times[generated]))
    return {"hand_us": hand_us, "generated_us": generated_us, "ratio": generated_us / hand_us}


def _line(model: str, size: int, figures: dict[str, float]) -> str:
    return (
        f"bfs {model:>5} {size}x{size}: hand-written {figures['hand_us']:8.2f} us, generated "
        f"{figures['generated_us']:8.2f} us per query, ratio {figures['ratio']:.3f}"
    )


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("model", sorted(PAIRS))
def test_generated_against_hand_written(benchmark: Any, model: str, size: int) -> None:
    figures = benchmark.pedantic(measure, args=(model, size), rounds=1, iterations=1)
    # The hand-written against generated comparison is inside each entry (extra_info, -s):
    # interleaved rounds in one call. The table times the whole measurement.
    benchmark.group = f"search-template-{QUERIES}-queries-x-{ROUNDS}-rounds-per-measurement"
    benchmark.extra_info.update(figures, model=model, size=size, queries=QUERIES, rounds=ROUNDS)
    print(_line(model, size, figures))


# --- the batched sampler and the oracle's padded BFS --------------------------------------------
# gridbench/scenarios/sampling.py's ``_sample_pairs`` / ``_sample_pairs_model`` come from one
# template (``_pairs_kernel``), gridbench/oracle.py's ``_bfs_padded_4`` / ``_bfs_padded_moore``
# from another (``_bfs_padded_kernel``, the step count fixed at compile time). The kernels they
# replaced, as they were, are the baselines, timed against them in the same way (interleaved
# rounds, median of the per-call means): ``-k sampler`` and ``-k oracle`` select these.


# The hand-written sampler kernels as they were in gridbench/scenarios/sampling.py.
@numba.njit(cache=True, nogil=True)
def _hand_sample_pairs(
    grids: np.ndarray,
    width: int,
    uniforms: np.ndarray,
    min_distance: int,
    max_distance: int,
    starts: np.ndarray,
    goals: np.ndarray,
    optimal: np.ndarray,
) -> None:
    """For each flat map ``grids[b]`` with ``starts[b] < 0``: try ``uniforms.shape[1] // 2``
    starts, ``sample_start_goal``'s tries with picks ``min(int(u * n), n - 1)`` from the
    uniforms ``grids[b]``'s row holds. Maps that fail every try keep ``starts < 0``."""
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
            dist = _bfs(grid, start, -1).ravel()
            matches = _count_within(dist, min_distance, max_distance)
            if matches == 0:
                continue
            pick = min(int(uniforms[b, 2 * t + 1] * matches), matches - 1)
            goal = _nth_within(dist, min_distance, max_distance, pick)
            starts[b] = start
            goals[b] = goal
            optimal[b] = dist[goal]
            break


@numba.njit(cache=True, nogil=True)
def _hand_sample_pairs_model(
    grids: np.ndarray,
    width: int,
    uniforms: np.ndarray,
    min_distance: int,
    max_distance: int,
    starts: np.ndarray,
    goals: np.ndarray,
    optimal: np.ndarray,
    model: int,
) -> None:
    """``_sample_pairs`` under movement model ``model`` (``gridbench.oracle.MODEL_CODES``):
    the same tries and picks on the model's distances; ``optimal`` is float64."""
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


# The oracle's BFS as it was in gridbench/oracle.py: the step count an argument.
@numba.njit(cache=True, nogil=True)
def _hand_bfs_padded(blocked: np.ndarray, source: int, target: int, neighbours: int) -> np.ndarray:
    """BFS over the first ``neighbours`` (4: ``4``, 8: ``moore``, corners may be cut) steps of
    ``gridbench.moves.STEPS`` from flat cell ``source``; stops once ``target`` (>= 0) is
    reached. float64 (H, W), ``inf`` where unreachable."""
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


SAMPLER_MAPS = {64: 32, 256: 4}  # maps per call; each call tries FIRST_PASS_TRIES starts a map
ORACLE_SOURCES = {64: 40, 256: 6}  # searches per round
Call = Callable[[], Any]


def _interleaved_us(hand: Call, generated: Call, per: int, rounds: int) -> dict[str, float]:
    """Median over ``rounds`` of the mean us per unit (``per`` units a call) of each, run side by
    side: each round calls one, then the other, and which goes first alternates. ``ratio`` is
    the median of the rounds' own ratios (generated / hand-written): the two calls of a round
    share the machine's load of the moment, so this is steadier than the ratio of the medians
    on a loaded machine."""
    times: dict[Call, list[float]] = {hand: [], generated: []}
    for i in range(rounds):
        for call in (hand, generated) if i % 2 else (generated, hand):
            begin = time.perf_counter()
            call()
            times[call].append((time.perf_counter() - begin) / per * 1e6)
    hand_us = float(np.median(times[hand]))
    generated_us = float(np.median(times[generated]))
    ratios = np.array(times[generated]) / np.array(times[hand])
    return {"hand_us": hand_us, "generated_us": generated_us, "ratio": float(np.median(ratios))}


def measure_sampler(model: str, size: int, rounds: int = ROUNDS) -> dict[str, float]:
    """Median us per map of the hand-written and the generated batched sampler kernel under
    ``model`` on ``SAMPLER_MAPS[size]`` random size x size maps (first-pass tries), over
    ``rounds`` interleaved rounds; their draws are checked equal first."""
    from gridbench.oracle import MODEL_CODES
    from gridbench.scenarios import sampling

    code = MODEL_CODES[model]
    count = SAMPLER_MAPS[size]
    rng = np.random.default_rng(size)
    flat = (rng.random((count, size, size)) < DENSITY).reshape(count, size * size)
    uniforms = rng.random((count, 2 * sampling.FIRST_PASS_TRIES))
    dtype = np.int64 if code == 0 else np.float64

    def run(kernel: Callable[..., None], *extra: int) -> Call:
        def call() -> tuple[np.ndarray, ...]:
            out = (np.full(count, -1), np.full(count, -1), np.zeros(count, dtype=dtype))
            kernel(flat, size, uniforms, 1, sampling._NO_LIMIT, *out, *extra)
            return out

        return call

    if code == 0:
        hand, generated = run(_hand_sample_pairs), run(sampling._sample_pairs)
    else:
        hand = run(_hand_sample_pairs_model, code)
        generated = run(sampling._sample_pairs_model, code)
    for ours, theirs in zip(hand(), generated(), strict=True):
        assert ours.dtype == theirs.dtype and np.array_equal(ours, theirs)
    return _interleaved_us(hand, generated, count, rounds)


def measure_oracle(model: str, size: int, rounds: int = ROUNDS) -> dict[str, float]:
    """Median us per search (all distances from one source) of the hand-written padded BFS
    (step count at run time) and the generated kernel of ``model`` on one random size x size
    map, ``ORACLE_SOURCES[size]`` sources a round, over ``rounds`` interleaved rounds; their
    distances are checked equal first."""
    from gridbench import oracle

    generated_kernel = {"4": oracle._bfs_padded_4, "moore": oracle._bfs_padded_moore}[model]
    neighbours = {"4": 4, "moore": 8}[model]
    grid, queries = random_queries(size, ORACLE_SOURCES[size], seed=size)
    sources = [sr * size + sc for sr, sc, _, _ in queries]
    for source in sources:
        assert np.array_equal(
            _hand_bfs_padded(grid, source, -1, neighbours), generated_kernel(grid, source, -1)
        )

    def hand() -> None:
        for source in sources:
            _hand_bfs_padded(grid, source, -1, neighbours)

    def generated() -> None:
        for source in sources:
            generated_kernel(grid, source, -1)

    return _interleaved_us(hand, generated, len(sources), rounds)


def _unit_line(kind: str, unit: str, model: str, size: int, figures: dict[str, float]) -> str:
    return (
        f"{kind} {model:>6} {size}x{size}: hand-written {figures['hand_us']:8.2f} us, generated "
        f"{figures['generated_us']:8.2f} us per {unit}, ratio {figures['ratio']:.3f}"
    )


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("model", ["4", "moore", "octile"])
def test_sampler_generated_against_hand_written(benchmark: Any, model: str, size: int) -> None:
    figures = benchmark.pedantic(measure_sampler, args=(model, size), rounds=1, iterations=1)
    # As above: the comparison is inside each entry; the table times the whole measurement.
    benchmark.group = f"search-template-sampler-x-{ROUNDS}-rounds-per-measurement"
    benchmark.extra_info.update(
        figures, model=model, size=size, maps=SAMPLER_MAPS[size], rounds=ROUNDS
    )
    print(_unit_line("sampler", "map", model, size, figures))


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("model", ["4", "moore"])
def test_oracle_generated_against_hand_written(benchmark: Any, model: str, size: int) -> None:
    figures = benchmark.pedantic(measure_oracle, args=(model, size), rounds=1, iterations=1)
    benchmark.group = f"search-template-oracle-x-{ROUNDS}-rounds-per-measurement"
    benchmark.extra_info.update(
        figures, model=model, size=size, sources=ORACLE_SOURCES[size], rounds=ROUNDS
    )
    print(_unit_line("oracle", "search", model, size, figures))


if __name__ == "__main__":
    count = int(sys.argv[1]) if len(sys.argv) > 1 else ROUNDS
    which = sys.argv[2] if len(sys.argv) > 2 else "bfs,sampler,oracle"
    for size in SIZES:
        if "bfs" in which:
            for model in sorted(PAIRS):
                print(_line(model, size, measure(model, size, count)), flush=True)
        if "sampler" in which:
            for model in ("4", "moore", "octile"):
                figures = measure_sampler(model, size, count)
                print(_unit_line("sampler", "map", model, size, figures), flush=True)
        if "oracle" in which:
            for model in ("4", "moore"):
                figures = measure_oracle(model, size, count)
                print(_unit_line("oracle", "search", model, size, figures), flush=True)
