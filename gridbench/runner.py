"""The runner: plans every (planner, scenario) query, times it, validates it, stores it.

Queries are sent in batches to an executor: ``serial`` (in this process) or a process pool of
``workers`` processes. Inside the worker only ``plan()`` is timed (``time.perf_counter``); the
returned path is validated here in the driver, never by the planner. Results are written to the
store as each batch arrives, and scenarios already in the store for the same run are skipped, so
rerunning a killed command resumes it.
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
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from importlib import metadata
from multiprocessing import get_context
from typing import Any

import numpy as np

from gridbench import registry
from gridbench.api import Budget, PlanResult, Problem
from gridbench.errors import GridbenchError
from gridbench.metrics import validate_path
from gridbench.store import RunKey, Store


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
    """What came back from a worker for one query, before validation."""

    index: int
    scenario_id: str
    path: Any = None
    time_s: float | None = None
    expansions: int = 0
    samples: int = 0
    steps: int = 0
    info: dict[str, Any] = field(default_factory=dict)
    error: str = ""


def query_rng(seed: int, planner: str, index: int) -> np.random.Generator:
    """The generator a planner gets for one query: a function of (seed, planner, scenario)."""
    entropy = [seed, zlib.crc32(planner.encode())]
    return np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(index,)))


_PLANNERS: dict[tuple[str, str], Any] = {}


def _planner(name: str, config: dict[str, Any]) -> Any:
    """One planner instance per (name, config) per process, made on first use."""
    key = (name, json.dumps(config, sort_keys=True, default=str))
    if key not in _PLANNERS:
        _PLANNERS[key] = registry.make(name, **config)
    return _PLANNERS[key]


def _safe_int(value: Any) -> int:
    try:
        return int(value)
    except (TypeError, ValueError, OverflowError):
        return 0


def _json_safe(info: Any) -> dict[str, Any]:
    if not isinstance(info, dict):
        return {"info": repr(info)[:200]}
    try:
        return json.loads(json.dumps(info, default=repr))
    except (TypeError, ValueError):
        return {"info": repr(info)[:200]}


def plan_batch(
    name: str, config: dict[str, Any], queries: Sequence[Query], budget: Budget, seed: int
) -> list[RawResult]:
    """Run one planner on a batch of queries (in a worker or in-process)."""
    out = []
    try:
        planner = _planner(name, config)
    except Exception as exc:  # a planner that cannot be built fails its queries, not the run
        msg = f"cannot build planner: {type(exc).__name__}: {exc}"
        return [RawResult(q.index, q.scenario_id, error=msg) for q in queries]
    for q in queries:
        problem = Problem(q.grid, q.start, q.goal)
        rng = query_rng(seed, name, q.index)
        t0 = time.perf_counter()
        try:
            res = planner.plan(problem, budget, rng)
        except Exception as exc:  # a planner's exception is a recorded failure
            elapsed = time.perf_counter() - t0
            first = str(exc).splitlines()[0] if str(exc) else ""
            out.append(
                RawResult(
                    q.index, q.scenario_id, time_s=elapsed, error=f"{type(exc).__name__}: {first}"
                )
            )
            continue
        elapsed = time.perf_counter() - t0
        if not isinstance(res, PlanResult):
            out.append(
                RawResult(
                    q.index,
                    q.scenario_id,
                    time_s=elapsed,
                    error=f"plan() returned {type(res).__name__}, not PlanResult",
                )
            )
            continue
        path = res.path
        if path is not None:
            try:
                path = [(int(r), int(c)) for r, c in path]
            except Exception:  # left for the driver's validator to describe
                path = repr(path)[:200]
        out.append(
            RawResult(
                q.index,
                q.scenario_id,
                path=path,
                time_s=elapsed,
                expansions=_safe_int(res.expansions),
                samples=_safe_int(res.samples),
                steps=_safe_int(res.steps),
                info=_json_safe(res.info),
            )
        )
    return out


def grade(raw: RawResult, scenario: Any, budget: Budget, step_limited: bool) -> dict[str, Any]:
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
    if raw.error:
        row.update(status="error", reason=raw.error[:500])
        return row
    if raw.path is None:
        row.update(status="no-path", reason="the planner returned no path")
        return row
    if isinstance(raw.path, str):
        row.update(status="invalid-path", reason=f"path is not a list of cells: {raw.path}")
        return row
    max_steps = budget.max_steps if step_limited else None
    cells, reason = validate_path(scenario.grid, scenario.start, scenario.goal, raw.path, max_steps)
    row["path"] = [list(c) for c in raw.path] if isinstance(raw.path, list) else None
    if cells is None:
        row.update(status="invalid-path", reason=reason)
        return row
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


def _batches(items: Sequence[Query], size: int) -> Iterator[list[Query]]:
    for i in range(0, len(items), size):
        yield list(items[i : i + size])


@dataclass
class PlannerOutcome:
    """What ``run_suite`` did for one planner."""

    planner: str
    run_id: int | None
    new: int = 0
    skipped: int = 0
    error: str = ""


def run_suite(
    suite: Any,
    planners: Sequence[str],
    store: Store,
    workers: int = 1,
    progress: bool | None = None,
    on_planner_error: Callable[[str, str], None] | None = None,
) -> list[PlannerOutcome]:
    """Run ``planners`` on every scenario of ``suite``, storing results as they arrive."""
    from tqdm import tqdm

    scenarios = suite.scenarios()
    by_index = {s.index: s for s in scenarios}
    prov = provenance()
    outcomes = []
    for name in planners:
        config = suite.config_for(name)
        try:
            planner = _planner(name, config)
        except GridbenchError as exc:
            outcomes.append(PlannerOutcome(name, None, error=str(exc)))
            if on_planner_error:
                on_planner_error(name, str(exc))
            continue
        except Exception as exc:  # a planner whose factory crashes is skipped with its reason
            msg = f"planner {name!r} cannot be built: {type(exc).__name__}: {exc}"
            outcomes.append(PlannerOutcome(name, None, error=msg.splitlines()[0]))
            if on_planner_error:
                on_planner_error(name, msg.splitlines()[0])
            continue
        step_limited = bool(getattr(planner, "step_limited", False))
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
        try:
            for raws in _execute(name, config, todo, suite.budget, suite.seed, workers):
                rows = [grade(r, by_index[r.index], suite.budget, step_limited) for r in raws]
                outcome.new += store.add_results(run_id, rows)
                bar.update(len(rows))
        finally:
            bar.close()
        store.finish_run(run_id)
        outcomes.append(outcome)
    return outcomes


def _execute(
    name: str,
    config: dict[str, Any],
    queries: Sequence[Query],
    budget: Budget,
    seed: int,
    workers: int,
) -> Iterator[list[RawResult]]:
    """Yield raw results batch by batch, in completion order."""
    if not queries:
        return
    if workers <= 1:
        # Small batches in-process: each batch is committed before the next starts.
        for batch in _batches(queries, 50):
            yield plan_batch(name, config, batch, budget, seed)
        return
    size = max(1, min(64, math.ceil(len(queries) / (workers * 8))))
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        batches: dict[Future, list[Query]] = {
            pool.submit(plan_batch, name, config, batch, budget, seed): batch
            for batch in _batches(queries, size)
        }
        pending = set(batches)
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    try:
                        yield fut.result()
                    except Exception as exc:  # the worker died: its queries are failures
                        reason = f"crash: worker failed: {type(exc).__name__}: {exc}"
                        yield [
                            RawResult(q.index, q.scenario_id, error=reason.splitlines()[0])
                            for q in batches[fut]
                        ]
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise
