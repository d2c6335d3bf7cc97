"""The runner: plans every (planner, scenario) query, grades it, stores it.

Before any query, every planner is built once here in the driver (``registry.build``): a bad
config stops the run with one line naming the suite, planner and key; a learner without weights
for the suite (``api.Untrained``) has its queries recorded as ``untrained``, one that does not
apply to it (``api.NotApplicable``) as ``not-applicable``; one that is unavailable here
(``registry.Unavailable``: an ``ImportError``, a missing extra) is left out, with nothing stored;
and what identifies the planner (``registry.identity``: version, source digest, declared weights)
and its training record become part of the run. Then the queries go in
batches to an executor (``gridbench.execution``: isolated worker processes by default, Ray
tasks, or this process), which times ``plan()`` only. Here, never in a planner, each returned
path is validated and graded. Results are written to the store as each batch arrives, and
scenarios already in the store for the same run are skipped, so rerunning a killed command
resumes it; ``rerun=True`` plans everything again into a new run.

Locally the planners run one after another, each to the end. On Ray (``execution.PAIRED``) they
run together: every planner's run is opened first, then the executor plans batches of scenarios
with every planner's queries for them, so each scenario's planning times come from one node
(``ray_pool``). Each result is stored with the node that timed it (``RawResult.node``).

The worker limits (``--grace``, ``--memory-limit-mb``; ``execution.Limits``) are settings of a
run, not part of its identity: they decide only whether a query is stopped, not what a planner
computes. A result that a limit stopped (status ``timeout`` or ``memory``, recorded with the
limit and its value) stays stored while that limit is the same; resumed under another value of
it (or ``--in-process``, without limits), the query is planned again and its new result replaces
the old. Every other result is kept as it is.
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from gridbench import registry
from gridbench.api import Budget, ConfigError, NotApplicable, SuiteInfo, Untrained
from gridbench.errors import GridbenchError
from gridbench.execution import (
    PAIRED,
    Executor,
    InProcess,
    Limits,
    PlanJob,
    Query,
    RawResult,
    make_executor,
)
from gridbench.execution.pool import LIMIT_KEY
from gridbench.execution.worker import MAX_INFO_CHARS, first_line
from gridbench.metrics import path_cost, validate_path
from gridbench.registry import Built
from gridbench.safe_text import printable
from gridbench.store import RunKey, Store


def suite_ref(suite: Any) -> str:
    """How to name ``suite`` on the command line: its shipped name, else its file's path."""
    from gridbench.suite import shipped_suites

    path = Path(suite.path).resolve()
    for name, shipped in shipped_suites().items():
        if shipped.resolve() == path:
            return name
    return str(suite.path)


def suite_info(suite: Any) -> SuiteInfo:
    """What a ``suite_aware`` planner factory is told about ``suite``."""
    return SuiteInfo(
        name=suite.name,
        distribution=suite.distribution(),
        budget=suite.budget,
        ref=suite_ref(suite),
        moves=suite.moves,
    )


def _json_path(path: Any) -> Any:
    try:
        text = json.dumps(path)
    except (TypeError, ValueError, RecursionError):
        return None
    return json.loads(text) if len(text) <= MAX_INFO_CHARS else None


def _optimal(value: Any) -> int | float:
    """A scenario's optimum as stored: an int where it is whole (every ``4`` and ``moore``
    optimum), else the float (``octile``; SQLite keeps it in the INTEGER column as a REAL)."""
    value = float(value)
    return int(value) if value.is_integer() else value


def _row(raw: RawResult, scenario: Any) -> dict[str, Any]:
    return {
        "scenario_id": raw.scenario_id,
        "scenario_index": raw.index,
        "success": False,
        "status": "ok",
        "reason": "",
        "optimal": _optimal(scenario.optimal),
        "path_length": None,
        "accuracy": None,
        "time_s": raw.time_s,
        "expansions": raw.expansions,
        "samples": raw.samples,
        "steps": raw.steps,
        "path": None,
        "info": raw.info,
        "node": raw.node or None,
    }


#: The most characters of a failure's reason stored.
REASON_CHARS = 500


def stored_reason(text: str) -> str:
    """A failure's reason as stored: control and bidi characters as visible escapes
    (``safe_text.printable``: a planner's text never reaches a terminal or page raw), at most
    ``REASON_CHARS`` characters."""
    return printable(text, REASON_CHARS)


def grade(raw: RawResult, scenario: Any, budget: Budget, moves: str = "4") -> dict[str, Any]:
    """Turn a worker's raw result into a stored result: the runner's own verdict.

    Statuses: ``ok``; ``no-path`` (reason: the planner's ``failure``, if it gave one);
    ``invalid-path`` (a step that ``moves``, the suite's movement model, does not allow, among
    others); ``too-long`` (more steps than the suite's ``max_steps``, whoever returned it);
    ``timeout`` (over the time limit); and what the executor reported (``error``, ``memory``,
    ``crash``, ``timeout``). ``path_length`` is the number of steps; ``accuracy`` is the
    scenario's optimal cost over the path's cost under ``moves``.
    """
    row = _row(raw, scenario)
    if raw.status:
        row.update(status=raw.status, reason=stored_reason(raw.reason))
        if raw.status == "too-long" and raw.path_length is not None:
            row["path_length"] = raw.path_length  # a path the worker did not pass on
        return row
    if raw.path is None:
        reason = raw.failure or "the planner returned no path"
        row.update(status="no-path", reason=stored_reason(reason))
        return row
    if isinstance(raw.path, str):
        reason = stored_reason(f"path is not a list of cells: {raw.path}")
        row.update(status="invalid-path", reason=reason)
        return row
    cells, reason = validate_path(
        scenario.grid, scenario.start, scenario.goal, raw.path, moves=moves
    )
    if cells is None:
        # Keep what the planner claimed, for auditing, where it is JSON-able.
        row.update(status="invalid-path", reason=stored_reason(reason), path=_json_path(raw.path))
        return row
    row["path"] = [list(c) for c in cells]
    length = len(cells) - 1
    row["path_length"] = length
    if budget.max_steps is not None and length > budget.max_steps:
        row.update(
            status="too-long",
            reason=f"path has {length} steps, over the suite's max_steps {budget.max_steps}",
        )
        return row
    if raw.time_s is not None and raw.time_s > budget.time_s:
        row.update(status="timeout", reason=f"plan() took {raw.time_s:.3f} s > {budget.time_s} s")
        return row
    row["success"] = True
    cost = path_cost(cells, moves)
    row["accuracy"] = float(scenario.optimal) / cost if cost > 0 else 1.0
    return row


#: The status of every query of a planner that does not apply to the suite.
NOT_APPLICABLE = "not-applicable"


def untrained_row(
    query: Query, scenario: Any, reason: str, status: str = "untrained"
) -> dict[str, Any]:
    """The stored result of a query a learner has no weights for (or, with ``status``
    ``not-applicable``, that the planner does not apply to)."""
    row = _row(RawResult(query.index, query.scenario_id), scenario)
    row.update(status=status, reason=stored_reason(reason))
    return row


def git_commit(folder: str | os.PathLike[str]) -> str:
    """The commit of the git checkout holding ``folder``, with ``-dirty`` appended where its
    tracked files differ from it (``git status --porcelain``; untracked files aside): results
    of uncommitted code do not claim a commit. "" outside a checkout (or without git)."""

    def git(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", *args], capture_output=True, text=True, timeout=5, cwd=folder)

    try:
        head = git("rev-parse", "HEAD")
        commit = head.stdout.strip() if head.returncode == 0 else ""
        if not commit:
            return ""
        status = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return ""
    if status.returncode != 0 or status.stdout.strip():
        return f"{commit}-dirty"  # changed (or unknown: not claimed clean)
    return commit


def provenance() -> dict[str, Any]:
    """Package versions, git commit (``-dirty`` with uncommitted changes: :func:`git_commit`)
    and machine, stored with every run."""
    versions = {"python": platform.python_version()}
    for dist in ("gridbench", "numpy", "numba", "ompl", "torch", "gymnasium"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    commit = git_commit(os.path.dirname(os.path.abspath(__file__)))
    machine = {
        "node": platform.node(),
        "system": platform.system(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "cpus": os.cpu_count(),
    }
    return {"versions": versions, "git_commit": commit, "machine": machine}


#: Queries per batch when planning in this process (no streaming concerns, few round trips).
IN_PROCESS_BATCH = 50


def batch_size(queries: int, workers: int) -> int:
    """Queries per job: about 8 jobs per worker (for balance), at most 64 (for streaming)."""
    return max(1, min(64, math.ceil(queries / (workers * 8))))


@dataclass
class Prepared:
    """One planner, built in the driver before any query: its run's key, or why it is
    untrained (or does not apply to the suite), or the error that stops it being built."""

    planner: str
    config: dict[str, Any]
    built: Built | None = None
    untrained: str = ""
    error: str = ""
    #: Why it cannot be had here (``registry.Unavailable``: a missing extra): left out of the
    #: run, nothing stored.
    unavailable: str = ""
    #: The status of its queries when ``untrained`` is set: ``untrained`` or ``not-applicable``.
    idle_status: str = "untrained"


def prepare(suite: Any, planners: Sequence[str], info: SuiteInfo | None = None) -> list[Prepared]:
    """Build each planner once for ``suite``. Raises GridbenchError, naming the suite, the
    planner and the setting, for a planner whose config is wrong (before any query runs)."""
    info = info or suite_info(suite)
    out = []
    for name in planners:
        config = suite.config_for(name)
        prepared = Prepared(name, config)
        try:
            prepared.built = registry.build(name, config, info)
        except NotApplicable as exc:
            prepared.untrained = str(exc) or f"{name} does not apply to this suite"
            prepared.idle_status = NOT_APPLICABLE
        except Untrained as exc:
            prepared.untrained = str(exc) or f"{name} has no weights for this suite"
        except registry.Unavailable as exc:  # an ImportError: left out, not failed
            prepared.unavailable = exc.reason
        except (ConfigError, GridbenchError) as exc:
            raise GridbenchError(
                f"suite {suite.name} ({suite.path}): "
                + (str(exc) if repr(name) in str(exc) else f"planner {name!r}: {exc}")
            ) from None
        except Exception as exc:  # a planner that cannot be built fails its queries, not the run
            prepared.error = f"cannot build planner: {first_line(exc)}"
        out.append(prepared)
    return out


def run_key(suite: Any, p: Prepared) -> RunKey:
    built = p.built
    declaration = built.declaration if built is not None else None
    return RunKey(
        suite=suite.name,
        suite_path=str(Path(suite.path).resolve()),
        suite_hash=suite.hash,
        planner=p.planner,
        planner_config=p.config,
        seed=suite.seed,
        scenarios=suite.count,
        planner_identity=built.identity if built is not None else registry.identity(p.planner),
        train_steps=declaration.train_steps if declaration else None,
        train_time_s=declaration.train_time_s if declaration else None,
        weights_path=declaration.weights_path if declaration else "",
        moves=suite.moves,
        suite_content=suite.content_text(),
        trained_on=(
            declaration.trained_on_text(suite.name, suite.distribution()) if declaration else ""
        ),
    )


@dataclass
class PlannerOutcome:
    """What ``run_suite`` did for one planner."""

    planner: str
    run_id: int
    new: int = 0
    skipped: int = 0
    untrained: str = ""
    #: ``untrained`` or ``not-applicable``, where ``untrained`` (the reason) is set.
    idle_status: str = "untrained"
    #: Results a limit stopped under another value of it, planned again (see the module doc).
    retried: int = 0
    #: Maps prepared (``Planner.prepare``) and stored for the first time on their node.
    prepared: int = 0


def limit_failures(store: Store, run_id: int, applied: dict[str, Any]) -> list[str]:
    """The scenario ids of ``run_id``'s results that a worker limit stopped under a value other
    than ``applied``'s (``Limits.applied()``; all None without limits)."""
    stale = []
    for row in store.failed_results(run_id, ("timeout", "memory")):
        cause = row["info"].get(LIMIT_KEY)
        if isinstance(cause, dict) and any(applied.get(k) != v for k, v in cause.items()):
            stale.append(row["scenario_id"])
    return stale


@dataclass
class _Part:
    """One planner's part of a ``run_suite`` call: its run, what is left to plan, its
    progress bar."""

    prepared: Prepared
    outcome: PlannerOutcome
    done: set[str]
    todo: list[Query]
    bar: Any = None

    @property
    def plans(self) -> bool:
        """Whether it needs the executor: queries left, and a planner that was built."""
        return bool(self.todo) and not (self.prepared.untrained or self.prepared.error)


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
    rerun: bool = False,
    on_unavailable: Callable[[str, str], None] | None = None,
) -> list[PlannerOutcome]:
    """Run ``planners`` on every scenario of ``suite``, storing results as they arrive.

    ``executor`` and ``workers`` choose where (``gridbench.execution.make_executor``): isolated
    local worker processes by default, under the hard limits of ``limits``; ``isolate=False``
    runs in this process (or in the Ray workers themselves); ``executor="ray"`` sends batches to
    Ray tasks (a cluster at ``ray_address``, or a local instance for this run), every planner's
    queries for a scenario in one task. Results come back here and only here are they stored.
    ``rerun`` plans every query again into a new run.

    A planner that turns out unavailable when built (``registry.Unavailable``: an
    ``ImportError``, a missing extra) is left out: no run is opened for it and no outcome
    returned; ``on_unavailable(name, reason)`` is told (by default a ``skipping planner``
    line on stderr), and once it is available the same command plans it.
    """
    info = suite_info(suite)
    prepared = []
    for p in prepare(suite, planners, info):
        if p.unavailable:
            (on_unavailable or _say_unavailable)(p.planner, p.unavailable)
        else:
            prepared.append(p)
    scenarios = suite.scenarios()
    by_index = {s.index: s for s in scenarios}
    distinct = len({s.id for s in scenarios})
    maps = map_ids(scenarios)
    prov = provenance()
    applied = (limits or Limits()).applied() if isolate else dict.fromkeys(Limits().applied())
    # On Ray every planner plans together, scenario by scenario; locally one after another.
    groups = [prepared] if executor in PAIRED else [[p] for p in prepared]
    outcomes = []
    pool: Executor | None = None
    try:
        for group in groups:
            parts = [_open(store, suite, p, scenarios, prov, applied, rerun, maps) for p in group]
            if pool is None and any(part.plans for part in parts):
                pool = make_executor(executor, workers, limits, ray_address, isolate)
            try:
                for part in parts:
                    part.bar = _bar(part, len(scenarios), progress)
                for part, rows, preps in _graded(parts, by_index, suite, info, pool):
                    part.outcome.prepared += store.add_preparations(part.outcome.run_id, preps)
                    part.outcome.new += store.add_results(part.outcome.run_id, rows)
                    part.bar.update(len(rows))
            finally:
                for part in parts:
                    if part.bar is not None:
                        part.bar.close()
            for part in parts:
                # Identical scenarios (same content hash) share one stored result. Counted in
                # the store, not from this call's own results: another `gridbench run` of the
                # same run may have stored some of them meanwhile.
                if store.stored(part.outcome.run_id) >= distinct:
                    store.finish_run(part.outcome.run_id)
                outcomes.append(part.outcome)
    finally:
        if pool is not None:
            pool.close()
    return outcomes


def training_curves(weights_path: str) -> list[dict[str, float | int]]:
    """The training curves logged beside a learner's weights (``gridbench.training.curves_path``,
    a CSV with a ``step`` column), numbers only; [] where there is no such file or it cannot be
    read (curves are shown where they exist; their absence is not an error)."""
    import csv

    path = Path(weights_path).with_suffix(".csv")  # training.curves_path (which imports us)
    rows: list[dict[str, float | int]] = []
    try:
        if not path.is_file() or path.stat().st_size > 64 << 20:
            return []
        with open(path, newline="", encoding="utf-8") as fh:
            for raw in csv.DictReader(fh):
                row: dict[str, float | int] = {}
                for key, text in raw.items():
                    try:
                        value = float(text) if key and text else math.nan
                    except (TypeError, ValueError):
                        continue
                    if math.isfinite(value):
                        row[key] = int(value) if key == "step" else value
                if isinstance(row.get("step"), int):
                    rows.append(row)
    except (OSError, UnicodeDecodeError, csv.Error):
        return []
    return rows


def _say_unavailable(name: str, reason: str) -> None:
    print(
        printable(f"gridbench: skipping planner {name!r}: unavailable: {reason}"), file=sys.stderr
    )


def map_ids(scenarios: Sequence[Any]) -> dict[int, str]:
    """Each scenario's map digest (``gridbench.scenarios.map_digest``), by scenario index;
    computed once per grid object."""
    from gridbench.scenarios.scenario import map_digest

    by_grid: dict[int, str] = {}
    out = {}
    for s in scenarios:
        key = id(s.grid)
        if key not in by_grid:
            by_grid[key] = map_digest(s.grid)
        out[s.index] = by_grid[key]
    return out


def map_by_map(queries: list[Query]) -> list[Query]:
    """``queries`` with each map's together, maps in the order they first appear and queries
    in scenario order within a map: each worker then prepares a map once before its queries."""
    first: dict[str, int] = {}
    for q in queries:
        first.setdefault(q.map_id, q.index)
    return sorted(queries, key=lambda q: (first[q.map_id], q.index))


def _open(
    store: Store,
    suite: Any,
    p: Prepared,
    scenarios: Sequence[Any],
    prov: dict[str, Any],
    applied: dict[str, Any],
    rerun: bool,
    maps: dict[int, str],
) -> _Part:
    """Open ``p``'s run (or find it, to resume) and list the queries it still needs."""
    run_id = store.open_run(run_key(suite, p), prov, rerun=rerun)
    store.check_values(run_id)  # a damaged stored value: one line, before anything is planned
    if p.built is not None and p.built.declaration.weights_path:
        store.add_training_curves(run_id, training_curves(p.built.declaration.weights_path))
    retried = store.drop_results(run_id, limit_failures(store, run_id, applied))
    done = store.done_ids(run_id)
    todo = map_by_map(
        [
            Query(s.index, s.id, s.grid, s.start, s.goal, maps[s.index])
            for s in scenarios
            if s.id not in done
        ]
    )
    outcome = PlannerOutcome(
        p.planner,
        run_id,
        skipped=len(scenarios) - len(todo),
        untrained=p.untrained,
        idle_status=p.idle_status,
        retried=retried,
    )
    return _Part(p, outcome, done, todo)


def _bar(part: _Part, total: int, progress: bool | None) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=part.outcome.skipped,
        desc=printable(part.prepared.planner),
        unit="q",
        disable=(not progress) if progress is not None else None,
        file=sys.stderr,
        leave=True,
    )


def _graded(
    parts: list[_Part],
    by_index: dict[int, Any],
    suite: Any,
    info: SuiteInfo,
    pool: Executor | None,
) -> Iterator[tuple[_Part, list[dict[str, Any]], list[dict[str, Any]]]]:
    """The stored rows of each part's queries, batch by batch as they are graded, with the
    records of the maps prepared for them."""
    planned = []
    for part in parts:
        p, todo = part.prepared, part.todo
        if not todo:
            continue
        if p.untrained:
            rows = [untrained_row(q, by_index[q.index], p.untrained, p.idle_status) for q in todo]
            yield part, rows, []
        elif p.error:
            raws = [RawResult(q.index, q.scenario_id, status="error", reason=p.error) for q in todo]
            yield part, [grade(r, by_index[r.index], suite.budget, suite.moves) for r in raws], []
        else:
            planned.append(part)
    if not planned:
        return
    assert pool is not None

    def job(p: Prepared) -> PlanJob:
        return PlanJob(p.planner, p.config, suite.budget, suite.seed, info, suite.moves)

    work = [(job(part.prepared), part.todo) for part in planned]
    queries = sum(len(part.todo) for part in planned)
    size = IN_PROCESS_BATCH if isinstance(pool, InProcess) else batch_size(queries, pool.size)
    for k, raws in pool.run_jobs(work, size):
        rows = [grade(r, by_index[r.index], suite.budget, suite.moves) for r in raws]
        preps = [{**r.prepared, "node": r.node} for r in raws if r.prepared]
        yield planned[k], rows, preps
