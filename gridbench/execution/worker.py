"""Worker-side code: what runs where a planner runs (a worker process, a Ray task, or the driver
with ``--in-process``). It builds planners by name through the registry, plans queries and times
``plan()``; it never grades a path (the driver does, in ``gridbench.runner``).
"""

from __future__ import annotations

import json
import time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gridbench import registry
from gridbench.api import Budget, PlanResult, Problem, SuiteInfo

#: Most characters of a planner's ``info`` kept with a result.
MAX_INFO_CHARS = 10_000


@dataclass(frozen=True)
class Query:
    """What a worker needs for one query (kept small: it crosses a process boundary)."""

    index: int
    scenario_id: str
    grid: np.ndarray
    start: tuple[int, int]
    goal: tuple[int, int]


@dataclass(frozen=True)
class PlanJob:
    """One planner's part of a run: everything a worker needs besides the queries."""

    planner: str
    config: dict[str, Any]
    budget: Budget
    seed: int
    suite: SuiteInfo | None = None
    moves: str = "4"


@dataclass
class RawResult:
    """What came back from a worker for one query, before the driver's own validation.

    ``status`` is empty when ``plan()`` returned; otherwise it says why there is no result:
    ``error`` (an exception, ``reason`` has its message), ``memory``, ``timeout``, ``crash`` or
    ``invalid-path``. ``failure`` is the planner's own reason for returning no path.
    """

    index: int
    scenario_id: str
    path: Any = None
    time_s: float | None = None
    expansions: int = 0
    samples: int = 0
    steps: int = 0
    info: dict[str, Any] = field(default_factory=dict)
    status: str = ""
    reason: str = ""
    failure: str = ""


def query_rng(seed: int, planner: str, index: int) -> np.random.Generator:
    """The generator a planner gets for one query: a function of (seed, planner, scenario)."""
    entropy = [seed, zlib.crc32(planner.encode())]
    return np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(index,)))


_PLANNERS: dict[str, Any] = {}


def build_planner(job: PlanJob) -> Any:
    """One planner instance per (name, config, suite) per process, made on first use."""
    key = json.dumps(
        [
            job.planner,
            job.config,
            job.suite and job.suite.name,
            job.suite and job.suite.distribution,
        ],
        sort_keys=True,
        default=str,
    )
    if key not in _PLANNERS:
        _PLANNERS[key] = registry.build(job.planner, job.config, job.suite).planner
    return _PLANNERS[key]


def _safe_int(value: Any) -> int:
    try:
        return int(value)
    except Exception:  # anything a planner put there
        return 0


def _json_safe(info: Any) -> dict[str, Any]:
    try:
        if not isinstance(info, dict):
            raise TypeError
        text = json.dumps(info, default=repr)
        if len(text) > MAX_INFO_CHARS:
            return {"info": f"(dropped: {len(text)} characters of info)"}
        return json.loads(text)
    except Exception:  # anything a planner put there
        return {"info": "(dropped: info was not a JSON-able dict)"}


def first_line(exc: BaseException) -> str:
    """``Type: first line of the message``, at most 500 characters."""
    text = str(exc)
    first = text.splitlines()[0] if text else ""
    return f"{type(exc).__name__}: {first}"[:500]


def plan_one(
    planner: Any, name: str, q: Query, budget: Budget, seed: int, moves: str = "4"
) -> RawResult:
    """Run and time one ``plan()`` call; whatever the planner does, return a RawResult."""
    problem = Problem(q.grid, q.start, q.goal, moves)
    rng = query_rng(seed, name, q.index)
    t0 = time.perf_counter()
    try:
        res = planner.plan(problem, budget, rng)
    except MemoryError as exc:
        elapsed = time.perf_counter() - t0
        return RawResult(
            q.index, q.scenario_id, time_s=elapsed, status="memory", reason=first_line(exc)
        )
    except Exception as exc:  # a planner's exception is a recorded failure
        elapsed = time.perf_counter() - t0
        return RawResult(
            q.index, q.scenario_id, time_s=elapsed, status="error", reason=first_line(exc)
        )
    elapsed = time.perf_counter() - t0
    if not isinstance(res, PlanResult):
        return RawResult(
            q.index,
            q.scenario_id,
            time_s=elapsed,
            status="invalid-path",
            reason=f"plan() returned {type(res).__name__}, not PlanResult",
        )
    try:
        path = res.path
        if path is not None:
            try:
                path = [(int(r), int(c)) for r, c in path]
            except Exception:  # described by the driver's validator
                path = repr(path)[:200]
        return RawResult(
            q.index,
            q.scenario_id,
            path=path,
            time_s=elapsed,
            expansions=_safe_int(res.expansions),
            samples=_safe_int(res.samples),
            steps=_safe_int(res.steps),
            info=_json_safe(res.info),
            failure=str(res.failure)[:500] if res.failure else "",
        )
    except Exception as exc:  # a PlanResult whose attributes misbehave
        return RawResult(
            q.index,
            q.scenario_id,
            time_s=elapsed,
            status="invalid-path",
            reason=f"unreadable PlanResult: {first_line(exc)}",
        )


def plan_batch(job: PlanJob, queries: Sequence[Query]) -> list[RawResult]:
    """Run one planner on a batch of queries in this process (no isolation)."""
    try:
        planner = build_planner(job)
    except Exception as exc:  # a planner that cannot be built fails its queries, not the run
        return failed_batch(queries, exc)
    return [plan_one(planner, job.planner, q, job.budget, job.seed, job.moves) for q in queries]


def failed_batch(queries: Sequence[Query], exc: BaseException) -> list[RawResult]:
    """The results of a batch whose planner could not be built."""
    reason = f"cannot build planner: {first_line(exc)}"
    return [RawResult(q.index, q.scenario_id, status="error", reason=reason) for q in queries]
