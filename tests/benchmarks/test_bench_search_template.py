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

Run: ``pytest tests/benchmarks/test_bench_search_template.py --benchmark-only -s`` (prints the
figures; ``extra_info`` holds them too), or ``python tests/benchmarks/test_bench_search_template.py
[rounds]``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
import pytest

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


if __name__ == "__main__":
    count = int(sys.argv[1]) if len(sys.argv) > 1 else ROUNDS
    for size in SIZES:
        for model in sorted(PAIRS):
            print(_line(model, size, measure(model, size, count)), flush=True)
