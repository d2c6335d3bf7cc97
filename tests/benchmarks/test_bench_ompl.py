"""Every OMPL planner's planning time beside A*, on the suites' 8x8, 32x32 and 128x128 maps.

One group per map size (``ompl-8x8-one-of-40-queries``, ``ompl-32x32-one-of-40-queries``,
``ompl-128x128-one-of-20-queries``); each round plans the next of a fixed, seeded set of the
suite's scenarios, so a round is one query and a benchmark's statistics are over queries, as a
planner comparison's are (A* is ``test_a_star``: ``-k astar`` selects ``test_bench_astar.py``).
Every path is checked with the runner's validator.
``extra_info`` carries the success count, the mean graph states, and the share of the planning
time spent outside OMPL's solve() and simplify() calls: the adapter's overhead (building the
query, reading the result, converting it to cells). ``test_adapter_overhead_rrtconnect_32x32``
measures that share on its own (issue 6's target: under 10% for RRTConnect on 32x32), over the
first 200 scenarios of random_32x32, in passes timed as the runner times plan(); the same
measurement runs without pytest as ``python tests/benchmarks/test_bench_ompl.py [passes]``.
"""

from __future__ import annotations

import importlib.util
import time
from dataclasses import dataclass
from itertools import cycle
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gridbench.api import Budget, Problem
from gridbench.metrics import validate_path
from gridbench.suite import load_suite
from planners.astar import make as make_astar

if importlib.util.find_spec("ompl") is None:
    pytest.skip("ompl is not installed", allow_module_level=True)

from planners import ompl  # noqa: E402

SUITES = Path(__file__).resolve().parents[2] / "suites"
SIZES = {8: "random_8x8.yaml", 32: "random_32x32.yaml", 128: "random_128x128.yaml"}
QUERIES = {8: 40, 32: 40, 128: 20}  # scenarios per size
ROUNDS = {8: 80, 32: 80, 128: 20}  # each OMPL planner (A* gets 4x as many)


@dataclass(frozen=True)
class Query:
    """One scenario of a suite, as the planner gets it."""

    index: int
    problem: Problem


@dataclass(frozen=True)
class Bench:
    """The queries of one map size and the suite's budget."""

    size: int
    budget: Budget
    queries: list[Query]


@pytest.fixture(scope="module", params=sorted(SIZES), ids=lambda size: f"{size}x{size}")
def bench(request: pytest.FixtureRequest) -> Bench:
    size = request.param
    suite = load_suite(SUITES / SIZES[size])
    scenarios = suite.scenarios()
    picks = np.random.default_rng(0).choice(len(scenarios), size=QUERIES[size], replace=False)
    queries = [Query(int(i), scenarios[i].problem()) for i in sorted(picks)]
    return Bench(size, suite.budget, queries)


def _run(
    benchmark: Any, bench: Bench, planner: Any, label: str, rounds: int, group: str = ""
) -> None:
    """Benchmark ``planner`` over the queries, round-robin; record what each query did."""
    order = cycle(bench.queries)
    records: list[tuple[float, Query, Any]] = []

    def setup() -> tuple[tuple[Query], dict[str, Any]]:
        return (next(order),), {}

    def plan(query: Query) -> Any:
        rng = np.random.default_rng([3, query.index])
        t0 = time.perf_counter()
        result = planner.plan(query.problem, bench.budget, rng)
        records.append((time.perf_counter() - t0, query, result))
        return query, result

    size = f"{bench.size}x{bench.size}"
    benchmark.group = group or f"ompl-{size}-one-of-{len(bench.queries)}-queries"
    benchmark.pedantic(plan, setup=setup, rounds=rounds, warmup_rounds=1, iterations=1)
    records = records[1:]  # the warm-up round
    solved = 0
    for _, query, result in records:
        if result.path is None:
            continue
        problem = query.problem
        cells, reason = validate_path(problem.grid, problem.start, problem.goal, result.path)
        assert cells is not None, (label, query.index, reason)
        solved += 1
    benchmark.extra_info.update(planner=label, map_size=bench.size, queries=len(records))
    benchmark.extra_info["solved"] = solved
    benchmark.extra_info["mean_samples"] = float(np.mean([r.samples for _, _, r in records]))
    if label.startswith("ompl:"):
        benchmark.extra_info.update(overhead(records))


def overhead(records: list[tuple[float, Query, Any]]) -> dict[str, float]:
    """The adapter's share of the planning time: everything outside OMPL's solve and simplify."""
    wall = np.array([t for t, _, _ in records])
    solve = np.array([r.info.get("solve_s", 0.0) for _, _, r in records])
    simplify = np.array([r.info.get("simplify_s", 0.0) for _, _, r in records])
    setup = np.array([r.info.get("setup_s", 0.0) for _, _, r in records])
    outside = wall - solve - simplify
    return {
        "adapter_overhead_share": float(outside.sum() / wall.sum()),
        "median_wall_us": float(np.median(wall) * 1e6),
        "median_solve_us": float(np.median(solve) * 1e6),
        "median_simplify_us": float(np.median(simplify) * 1e6),
        "median_setup_us": float(np.median(setup) * 1e6),
        "median_outside_us": float(np.median(outside) * 1e6),
    }


def test_a_star(benchmark: Any, bench: Bench) -> None:
    _run(benchmark, bench, make_astar(), "astar", 4 * ROUNDS[bench.size])


@pytest.mark.parametrize("name", ompl.names())
def test_ompl(benchmark: Any, bench: Bench, name: str) -> None:
    _run(benchmark, bench, ompl.make(name), f"ompl:{name}", ROUNDS[bench.size])


#: The adapter-overhead measurement (issue 6: under 10% of the planning time for RRTConnect on
#: 32x32): the first scenarios of random_32x32, planned in order, several passes after a warm-up.
OVERHEAD_SCENARIOS = 200
OVERHEAD_PASSES = 5


def overhead_problems(count: int = OVERHEAD_SCENARIOS) -> tuple[Budget, list[Query]]:
    suite = load_suite(SUITES / SIZES[32])
    return suite.budget, [Query(s.index, s.problem()) for s in suite.scenarios()[:count]]


def overhead_pass(planner: Any, budget: Budget, queries: list[Query]) -> tuple[float, float]:
    """Plan every query once, timed as the runner times plan(), results dropped as the runner
    drops them: (total planning time, total time in OMPL's solve and simplify calls)."""
    wall = inside = 0.0
    for query in queries:
        rng = np.random.default_rng([3, query.index])
        t0 = time.perf_counter()
        result = planner.plan(query.problem, budget, rng)
        wall += time.perf_counter() - t0
        inside += result.info.get("solve_s", 0.0) + result.info.get("simplify_s", 0.0)
    return wall, inside


def overhead_summary(passes: list[tuple[float, float]], queries: int) -> dict[str, float]:
    """The adapter's share of the planning time over the passes: the median pass, and the range."""
    shares = sorted((wall - inside) / wall for wall, inside in passes)
    outside = [(wall - inside) / queries * 1e6 for wall, inside in passes]
    return {
        "adapter_overhead_share": float(np.median(shares)),
        "adapter_overhead_share_min": shares[0],
        "adapter_overhead_share_max": shares[-1],
        "mean_outside_us": float(np.median(outside)),
        "mean_solve_simplify_us": float(np.median([i / queries * 1e6 for _, i in passes])),
        "passes": len(passes),
    }


def measure_overhead(simplify: bool, passes: int = OVERHEAD_PASSES) -> dict[str, float]:
    """RRTConnect's adapter overhead on random_32x32 (what ``python <this file>`` prints)."""
    budget, queries = overhead_problems()
    planner = ompl.make("RRTConnect", simplify=simplify)
    overhead_pass(planner, budget, queries)  # warm-up
    runs = [overhead_pass(planner, budget, queries) for _ in range(passes)]
    return overhead_summary(runs, len(queries))


def _report(simplify: bool, summary: dict[str, float]) -> str:
    return (
        f"RRTConnect 32x32 ({'simplified' if simplify else 'raw'}): adapter overhead "
        f"{summary['adapter_overhead_share']:.1%} of the planning time "
        f"(passes {summary['adapter_overhead_share_min']:.1%}..."
        f"{summary['adapter_overhead_share_max']:.1%}); per query {summary['mean_outside_us']:.0f} "
        f"us outside OMPL's solve and simplify, {summary['mean_solve_simplify_us']:.0f} us in them"
    )


@pytest.mark.parametrize("simplify", [True, False], ids=["simplified", "raw"])
def test_adapter_overhead_rrtconnect_32x32(benchmark: Any, simplify: bool) -> None:
    """RRTConnect on 200 scenarios of random_32x32: the adapter's share of the planning time
    (everything outside OMPL's solve and simplify calls). One round is one pass of all 200."""
    budget, queries = overhead_problems()
    planner = ompl.make("RRTConnect", simplify=simplify)
    runs: list[tuple[float, float]] = []

    def one_pass() -> None:
        runs.append(overhead_pass(planner, budget, queries))

    benchmark.group = f"ompl-rrtconnect-32x32-overhead-all-{OVERHEAD_SCENARIOS}-queries"
    benchmark.pedantic(one_pass, rounds=OVERHEAD_PASSES, warmup_rounds=1, iterations=1)
    summary = overhead_summary(runs[1:], len(queries))  # not the warm-up pass
    benchmark.extra_info.update(planner="ompl:RRTConnect", simplify=simplify, **summary)
    print("\n" + _report(simplify, summary))


if __name__ == "__main__":  # python tests/benchmarks/test_bench_ompl.py [passes]
    import sys

    count = int(sys.argv[1]) if len(sys.argv) > 1 else OVERHEAD_PASSES
    for simplify in (True, False):
        print(_report(simplify, measure_overhead(simplify, count)))
