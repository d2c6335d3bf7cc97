"""The runner: plans every (planner, scenario) query, times it, validates it, stores it.

Queries are sent in batches to ``workers`` isolated worker processes (``gridbench.workers``:
hard time and memory limits, crashes recorded), to Ray tasks (``gridbench.ray_executor``: the
same limits, on a cluster), or run in this process for debugging. Inside the worker only
``plan()`` is timed (``time.perf_counter``); the returned path is validated here in the driver,
never by the planner. Results are written to the store as each batch arrives, and scenarios
already in the store for the same run are skipped, so rerunning a killed command resumes it.
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
import time
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any

import numpy as np

from gridbench import registry
from gridbench.api import Budget, PlanResult, Problem
from gridbench.metrics import validate_path
from gridbench.store import RunKey, Store
from gridbench.workers import Limits, WorkerPool


@dataclass(frozen=True)
class Query:
    """What a worker needs for one query (kept small: it crosses a process boundary)."""

    index: int
    scenario_id: str
    grid: np.ndarray
    start: tuple[int, int]
    goal: tuple[int, int]


@dataclass
class RawResult:
    """What came back from a worker for one query, before the runner's own validation.

    ``status`` is empty when ``plan()`` returned; otherwise it says why there is no result:
    ``error`` (an exception, ``reason`` has its message), ``memory``, ``timeout`` or ``crash``.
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
    step_limited: bool = False


def query_rng(seed: int, planner: str, index: int) -> np.random.Generator:
    """The generator a planner gets for one query: a function of (seed, planner, scenario)."""
    entropy = [seed, zlib.crc32(planner.encode())]
    return np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(index,)))


_PLANNERS: dict[tuple[str, str], Any] = {}

#: Most characters of a planner's ``info`` kept with a result.
MAX_INFO_CHARS = 10_000


def build_planner(name: str, config: dict[str, Any], suite: dict[str, Any] | None = None) -> Any:
    """One planner instance per (name, config, suite) per process, made on first use."""
    key = (name, json.dumps([config, suite], sort_keys=True, default=str))
    if key not in _PLANNERS:
        _PLANNERS[key] = registry.make(name, suite=suite, **config)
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


def _first_line(exc: BaseException) -> str:
    text = str(exc)
    first = text.splitlines()[0] if text else ""
    return f"{type(exc).__name__}: {first}"[:500]


def plan_one(planner: Any, name: str, q: Query, budget: Budget, seed: int) -> RawResult:
    """Run and time one ``plan()`` call; whatever the planner does, return a RawResult."""
    problem = Problem(q.grid, q.start, q.goal)
    rng = query_rng(seed, name, q.index)
    t0 = time.perf_counter()
    try:
        res = planner.plan(problem, budget, rng)
    except MemoryError as exc:
        elapsed = time.perf_counter() - t0
        return RawResult(
            q.index, q.scenario_id, time_s=elapsed, status="memory", reason=_first_line(exc)
        )
    except Exception as exc:  # a planner's exception is a recorded failure
        elapsed = time.perf_counter() - t0
        return RawResult(
            q.index, q.scenario_id, time_s=elapsed, status="error", reason=_first_line(exc)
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
            step_limited=bool(getattr(planner, "step_limited", False)),
        )
    except Exception as exc:  # a PlanResult whose attributes misbehave
        return RawResult(
            q.index,
            q.scenario_id,
            time_s=elapsed,
            status="invalid-path",
            reason=f"unreadable PlanResult: {_first_line(exc)}",
        )


def plan_batch(
    name: str,
    config: dict[str, Any],
    queries: Sequence[Query],
    budget: Budget,
    seed: int,
    suite: dict[str, Any] | None = None,
) -> list[RawResult]:
    """Run one planner on a batch of queries in this process (no isolation)."""
    try:
        planner = build_planner(name, config, suite)
    except Exception as exc:  # a planner that cannot be built fails its queries, not the run
        reason = f"cannot build planner: {_first_line(exc)}"
        return [RawResult(q.index, q.scenario_id, status="error", reason=reason) for q in queries]
    return [plan_one(planner, name, q, budget, seed) for q in queries]


def _json_path(path: Any) -> Any:
    try:
        text = json.dumps(path)
    except (TypeError, ValueError, RecursionError):
        return None
    return json.loads(text) if len(text) <= MAX_INFO_CHARS else None


def grade(raw: RawResult, scenario: Any, budget: Budget) -> dict[str, Any]:
    """Turn a worker's raw result into a stored result: the runner's own verdict."""
    row: dict[str, Any] = {
        "scenario_id": raw.scenario_id,
        "scenario_index": raw.index,
        "success": False,
        "status": "ok",
        "reason": "",
        "optimal": int(scenario.optimal),
        "path_length": None,
        "accuracy": None,
        "time_s": raw.time_s,
        "expansions": raw.expansions,
        "samples": raw.samples,
        "steps": raw.steps,
        "path": None,
        "info": raw.info,
    }
    if raw.status:
        row.update(status=raw.status, reason=raw.reason[:500])
        return row
    if raw.path is None:
        row.update(status="no-path", reason="the planner returned no path")
        return row
    if isinstance(raw.path, str):
        row.update(status="invalid-path", reason=f"path is not a list of cells: {raw.path}")
        return row
    # Rollout planners (learners) declare ``step_limited``; their paths must fit the step limit.
    max_steps = budget.max_steps if raw.step_limited else None
    cells, reason = validate_path(scenario.grid, scenario.start, scenario.goal, raw.path, max_steps)
    if cells is None:
        # Keep what the planner claimed, for auditing, where it is JSON-able.
        row.update(status="invalid-path", reason=reason, path=_json_path(raw.path))
        return row
    row["path"] = [list(c) for c in cells]
    length = len(cells) - 1
    row["path_length"] = length
    if raw.time_s is not None and raw.time_s > budget.time_s:
        row.update(status="timeout", reason=f"plan() took {raw.time_s:.3f} s > {budget.time_s} s")
        return row
    row["success"] = True
    row["accuracy"] = scenario.optimal / length if length > 0 else 1.0
    return row


def provenance() -> dict[str, Any]:
    """Package versions, git commit and machine, stored with every run."""
    versions = {"python": platform.python_version()}
    for dist in ("gridbench", "numpy", "numba", "ompl", "torch", "gymnasium"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=os.path.dirname(os.path.abspath(__file__)),
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    machine = {
        "node": platform.node(),
        "system": platform.system(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "cpus": os.cpu_count(),
    }
    return {"versions": versions, "git_commit": commit, "machine": machine}


def batch_size(queries: int, workers: int) -> int:
    """Queries per job: about 8 jobs per worker (for balance), at most 64 (for streaming)."""
    return max(1, min(64, math.ceil(queries / (workers * 8))))


def _batches(items: Sequence[Query], size: int) -> Iterator[list[Query]]:
    for i in range(0, len(items), size):
        yield list(items[i : i + size])


@dataclass
class PlannerOutcome:
    """What ``run_suite`` did for one planner."""

    planner: str
    run_id: int
    new: int = 0
    skipped: int = 0


def run_suite(
    suite: Any,
    planners: Sequence[str],
    store: Store,
    workers: int | None = 1,
    progress: bool | None = None,
    isolate: bool = True,
    limits: Limits | None = None,
    executor: str = "local",
    ray_address: str | None = None,
) -> list[PlannerOutcome]:
    """Run ``planners`` on every scenario of ``suite``, storing results as they arrive.

    With ``isolate`` (the default) planners run in ``workers`` worker processes under the hard
    limits of ``limits``; without it they run in this process, one batch at a time (for
    debugging: a planner that crashes or hangs then takes the run with it). ``executor="ray"``
    sends the batches to Ray tasks instead (``gridbench.ray_executor``: a cluster at
    ``ray_address``, or a local instance for this run), ``workers`` of them at a time (default:
    every CPU of the cluster), isolated as the process pool is unless ``isolate`` is false;
    results still come back here and only here are they stored.
    """
    from tqdm import tqdm

    scenarios = suite.scenarios()
    by_index = {s.index: s for s in scenarios}
    prov = provenance()
    context = suite.distribution()
    outcomes = []
    if executor not in ("local", "ray"):
        raise ValueError(f"executor must be 'local' or 'ray', not {executor!r}")
    pool: Any = None
    if executor == "ray":
        from gridbench.ray_executor import RayPool

        pool = RayPool(workers, limits, address=ray_address, isolate=isolate)
    elif isolate:
        pool = WorkerPool(workers or 1, limits)
    try:
        for name in planners:
            config = suite.config_for(name)
            key = RunKey(
                suite=suite.name,
                suite_path=str(suite.path),
                suite_hash=suite.hash,
                planner=name,
                planner_config=config,
                seed=suite.seed,
                scenarios=suite.count,
            )
            run_id = store.open_run(key, prov)
            done = store.done_ids(run_id)
            todo = [
                Query(s.index, s.id, s.grid, s.start, s.goal) for s in scenarios if s.id not in done
            ]
            outcome = PlannerOutcome(name, run_id, skipped=len(scenarios) - len(todo))
            bar = tqdm(
                total=len(scenarios),
                initial=outcome.skipped,
                desc=name,
                unit="q",
                disable=(not progress) if progress is not None else None,
                file=sys.stderr,
                leave=True,
            )
            if pool is not None:
                size = batch_size(len(todo), pool.size)
                stream = pool.run(name, config, todo, suite.budget, suite.seed, size, context)
            else:
                stream = (
                    plan_batch(name, config, batch, suite.budget, suite.seed, context)
                    for batch in _batches(todo, 50)
                )
            try:
                for raws in stream:
                    rows = [grade(r, by_index[r.index], suite.budget) for r in raws]
                    outcome.new += store.add_results(run_id, rows)
                    bar.update(len(rows))
            finally:
                bar.close()
            # Identical scenarios (same content hash) share one stored result.
            if len(done) + outcome.new >= len({s.id for s in scenarios}):
                store.finish_run(run_id)
            outcomes.append(outcome)
    finally:
        if pool is not None:
            pool.close()
    return outcomes
