"""Worker-side code: what runs where a planner runs (a worker process, a Ray task, or the driver
with ``--in-process``). It builds planners by name through the registry, plans queries and times
``plan()``; it never grades a path (the driver does, in ``gridbench.runner``).

Every result says where it was timed (``RawResult.node``, :func:`node_record`): the node's name
(its hostname, or ``$GRIDBENCH_NODE``), its hardware (CPU model and logical CPUs: the hardware
class) and a calibration figure, the median time of a fixed pure-Python search, measured once
per worker process before its first query and never inside a timed ``plan()``. The leaderboard
pairs planning times only where both were timed on the same node.
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import time
import zlib
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gridbench import registry
from gridbench.api import Budget, Cell, Planner, PlanResult, Problem, SuiteInfo
from gridbench.api import prepare as api_prepare
from gridbench.errors import message_line
from gridbench.safe_text import install_warning_filter

#: The clock every time here is read from, bound when this module is imported, before any
#: planner code runs in the process: a planner (or a library it uses) that replaces
#: ``time.perf_counter`` changes none of the times measured of it or of the planners after it.
_clock = time.perf_counter

#: Most characters of a planner's ``info`` kept with a result (as strict JSON: NaN and the
#: infinities as the strings ``"NaN"``, ``"Infinity"``, ``"-Infinity"``).
MAX_INFO_CHARS = 10_000

#: Set in an isolated worker process (``pool``): there a ``BaseException`` from planner code
#: (``KeyboardInterrupt``, ``SystemExit``) is that query's ``error``, since no signal of the
#: driver's can raise one there (the worker ignores SIGINT; SIGTERM and SIGKILL end it). In
#: the driver (``--in-process``) Ctrl-C raises ``KeyboardInterrupt`` and must stop the run.
ISOLATED = False


@dataclass(frozen=True)
class Query:
    """What a worker needs for one query (kept small: it crosses a process boundary)."""

    index: int
    scenario_id: str
    grid: np.ndarray
    start: tuple[int, int]
    goal: tuple[int, int]
    #: The map's digest (``gridbench.scenarios.map_digest``): queries with the same one are
    #: planned after one ``prepare()`` of their map; empty: the query's own map.
    map_id: str = ""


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
    #: The planner's path as cells (:func:`_cells`), a description of what it returned instead
    #: (graded ``invalid-path`` by the driver), or None: no path.
    path: list[Cell] | str | None = None
    time_s: float | None = None
    expansions: int = 0
    samples: int = 0
    steps: int = 0
    info: dict[str, Any] = field(default_factory=dict)
    status: str = ""
    reason: str = ""
    failure: str = ""
    #: Where it was timed (:func:`node_record`); empty where nothing reported it (a Ray task
    #: lost with its node).
    node: dict[str, Any] = field(default_factory=dict)
    #: The first result after a ``prepare()`` of its map carries what that cost
    #: (:func:`prepare_map`: ``map_id``, ``prepare_s``, ``index_bytes``, ``peak_bytes``,
    #: ``status``, ``reason``); None on the others.
    prepared: dict[str, Any] | None = None
    #: Steps of a path the worker did not pass on (``too-long``: over ``max_steps``).
    path_length: int | None = None


#: Names this machine's node in the records of the queries it plans, instead of its hostname:
#: for hosts whose name changes between starts (containers) or several Ray nodes on one host.
NODE_ENV = "GRIDBENCH_NODE"
#: Timed rounds of the calibration search (and one untimed round before them).
CALIBRATION_ROUNDS = 5
#: The calibration search's grid side: about 1 ms a round on a 2020s server core.
_CALIBRATION_SIDE = 40


def hardware() -> dict[str, Any]:
    """This machine's node name (``$GRIDBENCH_NODE`` or the hostname), CPU model and logical
    CPUs: what a result's node record holds besides the calibration."""
    return {
        "node": os.environ.get(NODE_ENV) or platform.node() or "unknown",
        "cpu": _cpu_model(),
        "cores": os.cpu_count() or 0,
    }


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                if key.strip() in ("model name", "Model", "Hardware") and value.strip():
                    return value.strip()[:200]
    except OSError:  # not Linux
        pass
    return (platform.processor() or platform.machine() or "unknown")[:200]


def _calibration_search(side: int = _CALIBRATION_SIDE) -> int:
    """A breadth-first search over a fixed ``side`` x ``side`` grid in pure Python (the
    interpreter work of a simple planner); returns the cells it reached."""
    blocked = [[(r * 7 + c * 13) % 11 == 0 for c in range(side)] for r in range(side)]
    dist = [[-1] * side for _ in range(side)]
    dist[0][0] = 0
    todo = deque([(0, 0)])
    while todo:
        r, c = todo.popleft()
        d = dist[r][c] + 1
        for rr, cc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if 0 <= rr < side and 0 <= cc < side and not blocked[rr][cc] and dist[rr][cc] < 0:
                dist[rr][cc] = d
                todo.append((rr, cc))
    return sum(x >= 0 for row in dist for x in row)


def calibrate(rounds: int = CALIBRATION_ROUNDS) -> float:
    """The median wall time in seconds of :func:`_calibration_search` over ``rounds`` rounds
    (after one untimed round): a figure of how fast this process runs, about 6 ms in all."""
    _calibration_search()
    times = []
    for _ in range(rounds):
        t0 = _clock()
        _calibration_search()
        times.append(_clock() - t0)
    return statistics.median(times)


_NODE: dict[str, Any] = {}


def node_record() -> dict[str, Any]:
    """Where this process plans: :func:`hardware` and ``calibration_s`` (:func:`calibrate`),
    measured on the first call in each process (so a forked worker measures itself; again if
    ``$GRIDBENCH_NODE`` changed) and then reused; call it before timing anything."""
    key = (os.getpid(), os.environ.get(NODE_ENV))
    if _NODE.get("key") != key:
        _NODE.update(record={**hardware(), "calibration_s": calibrate()}, key=key)
    return _NODE["record"]


def query_rng(seed: int, planner: str, index: int) -> np.random.Generator:
    """The generator a planner gets for one query: a function of (seed, planner, scenario)."""
    entropy = [seed, zlib.crc32(planner.encode())]
    return np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(index,)))


_PLANNERS: dict[str, Planner] = {}


def build_planner(job: PlanJob) -> Planner:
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
        install_warning_filter()  # a plugin's or library's warnings reach the terminal escaped
        _PLANNERS[key] = registry.build(job.planner, job.config, job.suite).planner
    return _PLANNERS[key]


#: The largest counter (``expansions``, ``samples``, ``steps``) a result may carry: SQLite's
#: INTEGER range.
MAX_COUNT = 2**63 - 1
#: A path may have at most this many cells per grid cell (a valid walk may revisit cells; none
#: that a benchmark should store revisits each cell 16 times), and at least ``MIN_PATH_CAP``.
PATH_CELLS_PER_CELL = 16
MIN_PATH_CAP = 1024


def path_cap(shape: tuple[int, int], budget: Budget) -> int:
    """The most cells of a path the worker passes on: ``max_steps + 1`` where the suite has a
    step limit (a longer path is ``too-long`` whatever it holds), else 16 per grid cell."""
    if budget.max_steps is not None:
        return budget.max_steps + 1
    return max(MIN_PATH_CAP, PATH_CELLS_PER_CELL * shape[0] * shape[1])


class _Unfit(Exception):
    """A planner's output that cannot be stored as given: ``status`` and the reason (and the
    path's steps, where it was too long to pass on)."""

    def __init__(self, status: str, reason: str, steps: int | None = None) -> None:
        super().__init__(reason)
        self.status = status
        self.steps = steps


def _is_int(value: Any) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def _count(value: Any, name: str) -> int:
    """A counter of a PlanResult: an integer (an integral finite float too) in [0, 2**63)."""
    if _is_int(value) or (isinstance(value, float | np.floating) and float(value).is_integer()):
        number = int(value)
        if 0 <= number <= MAX_COUNT:
            return number
    text = repr(value)
    text = text if len(text) <= 40 else f"{text[:20]}... ({len(text)} characters)"
    raise _Unfit("error", f"PlanResult.{name} must be a count in [0, 2**63), got {text}")


def _cells(path: Any, cap: int, max_steps: int | None) -> list[Cell] | str:
    """The path as (row, col) tuples of Python ints, or a description of it (a string, which
    the driver grades ``invalid-path``) where a cell is not a pair of integers: floats and
    strings are never rounded or parsed. A path over ``cap`` cells is not passed on."""
    try:
        size = len(path)
    except Exception:  # not sized: a generator, say
        size = None
    if size is not None and size > cap:
        if max_steps is not None:
            raise _Unfit(
                "too-long",
                f"path has {size - 1} steps, over the suite's max_steps {max_steps}",
                size - 1,
            )
        raise _Unfit("invalid-path", f"path has {size} cells, over the limit of {cap} for its grid")
    cells = []
    try:
        for i, cell in enumerate(path):
            if i >= cap:
                raise _Unfit("invalid-path", f"path has more than {cap} cells")
            if isinstance(cell, str | bytes) or len(cell) != 2:
                return f"cell {i} {_short(cell)} is not a (row, col) pair"
            r, c = cell
            if not (_is_int(r) and _is_int(c)):
                return f"cell {i} {_short(cell)} is not a pair of integers"
            cells.append((int(r), int(c)))
    except _Unfit:
        raise
    except Exception as exc:  # described by the driver's validator
        return f"{_short(path)} ({first_line(exc)})"
    return cells


def _short(value: Any) -> str:
    try:
        text = repr(value)
    except Exception:  # a repr that raises
        text = f"<{type(value).__name__}>"
    return text if len(text) <= 80 else text[:80] + "..."


#: The largest integer kept as a number in a result's ``info``; larger ones become strings.
_INFO_INT = 2**63 - 1


#: How a non-finite float of a planner's ``info`` is kept: as text (JSON has no NaN or
#: infinities; the store and every reader of it take strict JSON only).
_NON_FINITE = {"nan": "NaN", "inf": "Infinity", "-inf": "-Infinity"}


def _json_value(value: Any) -> Any:
    """``value`` (from json.loads) with integers beyond SQLite's and pandas' range as text, and
    NaN and the infinities as the strings ``"NaN"``, ``"Infinity"`` and ``"-Infinity"``."""
    if isinstance(value, float) and not math.isfinite(value):
        return _NON_FINITE[repr(value)]
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > _INFO_INT:
        return (
            f"(integer of {len(str(abs(value)))} digits)" if abs(value) < 10**4000 else "(integer)"
        )
    if isinstance(value, dict):
        return {k: _json_value(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_value(v) for v in value]
    return value


def _json_safe(info: Any) -> dict[str, Any]:
    try:
        if not isinstance(info, dict):
            raise TypeError
        text = json.dumps(info, default=repr)
        if len(text) <= MAX_INFO_CHARS:
            value = _json_value(json.loads(text))
            text = json.dumps(value, allow_nan=False)  # as stored: strict JSON
        if len(text) > MAX_INFO_CHARS:
            return {"info": f"(dropped: {len(text)} characters of info)"}
        return value
    except Exception:  # anything a planner put there
        return {"info": "(dropped: info was not a JSON-able dict)"}


def _contained(exc: BaseException) -> bool:
    """Whether ``exc`` (not an ``Exception``) from planner code is recorded as its query's
    failure rather than raised: in an isolated worker (``ISOLATED``) any; in the driver
    (``--in-process``) a ``SystemExit`` (the driver's signals raise ``KeyboardInterrupt``)."""
    if isinstance(exc, GeneratorExit):
        return False
    return ISOLATED or isinstance(exc, SystemExit)


def raised_text(exc: BaseException) -> str:
    """What a ``BaseException`` that is not an ``Exception`` is recorded as:
    ``raised KeyboardInterrupt``, ``raised SystemExit: 0``."""
    return f"raised {type(exc).__name__}: {first_line(exc).partition(': ')[2]}".rstrip(": ")


def first_line(exc: BaseException) -> str:
    """``Type: first line of the message``, at most 500 characters (``Type: (message
    unprintable: ...)`` where turning the exception into text fails: ``message_line``)."""
    return f"{type(exc).__name__}: {message_line(exc)}"[:500]


def _status_kib(field_name: str) -> int | None:
    """A ``VmRSS``/``VmHWM`` figure of this process in bytes (Linux), else None."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith(field_name + ":"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _reset_peak() -> bool:
    """Reset this process's peak resident set size (``VmHWM``; Linux 4.0+)."""
    try:
        with open("/proc/self/clear_refs", "w", encoding="ascii") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _peak_rss() -> int:
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
    return int(peak) * (1 if platform.system() == "Darwin" else 1024)


class PreparedMaps:
    """Which map each planner of this process prepared last, and what happened.

    The contract (``gridbench.api.prepare``): ``prepare(grid, moves)`` once per map in each
    worker before that map's queries, and then ``plan()`` sees only that map, as the very grid
    object prepared. A failed preparation is remembered, so that map's other queries in this
    process fail with the same reason without preparing again.
    """

    def __init__(self) -> None:
        self._last: dict[int, tuple[str, np.ndarray, str, str]] = {}
        self._pending: dict[int, dict[str, Any]] = {}

    def needs(self, planner: Planner, q: Query) -> bool:
        """Whether ``planner`` has a ``prepare()`` and ``q``'s map is not the one it prepared
        last in this process."""
        if getattr(type(planner), "prepare", None) is None:
            return False
        last = self._last.get(id(planner))
        return last is None or last[0] != (q.map_id or q.scenario_id)

    def prepare(self, planner: Planner, q: Query, moves: str, budget: Budget) -> None:
        """Prepare ``q``'s map (:func:`prepare_map`); its record goes with the next result."""
        key = q.map_id or q.scenario_id
        record = prepare_map(planner, q.grid, moves, budget)
        record["map_id"] = key
        self._last[id(planner)] = (key, q.grid, record["status"], record["reason"])
        self._pending[id(planner)] = record

    def grid_for(
        self, planner: Planner, q: Query, moves: str, budget: Budget
    ) -> tuple[np.ndarray, dict[str, Any] | None, tuple[str, str] | None]:
        """The grid to plan ``q`` on (its map as prepared, which is done here if it was not),
        what preparing it cost (None where that was told before) and, where the preparation
        failed, ``(status, reason)``."""
        if self.needs(planner, q):
            self.prepare(planner, q, moves, budget)
        elif getattr(type(planner), "prepare", None) is None:
            return q.grid, None, None
        _, grid, status, reason = self._last[id(planner)]
        record = self._pending.pop(id(planner), None)
        return grid, record, (status, reason) if status else None


def prepare_map(planner: Planner, grid: np.ndarray, moves: str, budget: Budget) -> dict[str, Any]:
    """Run and time ``planner.prepare(grid, moves)`` (``gridbench.api.prepare``), measuring the
    process's peak memory growth during it; whatever the planner does, return its record:
    ``prepare_s``, ``index_bytes`` (what it returned), ``peak_bytes`` (None where the system
    cannot tell), ``status`` (empty, or ``error``, ``memory``, ``timeout``) and ``reason``."""
    rss = _status_kib("VmRSS")
    exact = rss is not None and _reset_peak()
    before = rss if exact else _peak_rss()
    status = reason = ""
    size = None
    t0 = _clock()
    try:
        size = api_prepare(planner, grid, moves)
    except MemoryError as exc:
        status, reason = "memory", f"prepare() failed: {first_line(exc)}"
    except Exception as exc:  # a planner's exception fails that map's queries, not the run
        status, reason = "error", f"prepare() failed: {first_line(exc)}"
    except BaseException as exc:
        if not _contained(exc):
            raise
        status, reason = "error", f"prepare() {raised_text(exc)}"
    elapsed = _clock() - t0
    after = _status_kib("VmHWM") if exact else _peak_rss()
    peak = max(0, after - before) if after is not None and before is not None else None
    if not status and elapsed > budget.prepare_s:
        status = "timeout"
        reason = (
            f"prepare() took {elapsed:.3f} s > the suite's budget.prepare_s {budget.prepare_s} s"
        )
    return {
        "prepare_s": elapsed,
        "index_bytes": size,
        "peak_bytes": peak,
        "status": status,
        "reason": reason,
    }


#: The one module whose planners are timed by gridbench's own code outside this process: the
#: GPPC bridge, whose C++ driver (gridbench's, not the entry's) times the GetPath calls.
_DRIVER_TIMED_MODULE = "gridbench.gppc"


def _timed_by_driver(planner: Planner) -> bool:
    cls = type(planner)
    return cls.__module__ == _DRIVER_TIMED_MODULE and getattr(cls, "TIMED_BY_DRIVER", False)


def _driver_time(info: dict[str, Any], elapsed: float) -> float:
    """A GPPC entry's planning time: the driver's timing of its GetPath calls
    (``info["getpath_ns"]``), with the whole ``plan()`` call (pipe round trip included) kept as
    ``info["plan_call_s"]``; the call's time where the driver reported none."""
    ns = info.get("getpath_ns")
    if not isinstance(ns, int) or isinstance(ns, bool) or not 0 <= ns <= elapsed * 1e9:
        return elapsed
    info["plan_call_s"] = elapsed
    return ns / 1e9


def plan_one(
    planner: Planner,
    name: str,
    q: Query,
    budget: Budget,
    seed: int,
    moves: str = "4",
    grid: np.ndarray | None = None,
) -> RawResult:
    """Run and time one ``plan()`` call on ``grid`` (the prepared map; ``q.grid`` by default);
    whatever the planner does, return a RawResult."""
    problem = Problem(q.grid if grid is None else grid, q.start, q.goal, moves)
    rng = query_rng(seed, name, q.index)
    t0 = _clock()
    try:
        res = planner.plan(problem, budget, rng)
    except MemoryError as exc:
        elapsed = _clock() - t0
        return RawResult(
            q.index, q.scenario_id, time_s=elapsed, status="memory", reason=first_line(exc)
        )
    except Exception as exc:  # a planner's exception is a recorded failure
        elapsed = _clock() - t0
        return RawResult(
            q.index, q.scenario_id, time_s=elapsed, status="error", reason=first_line(exc)
        )
    except BaseException as exc:  # KeyboardInterrupt, SystemExit: in a worker, a failure too
        elapsed = _clock() - t0
        if not _contained(exc):
            raise
        reason = f"plan() {raised_text(exc)}"
        return RawResult(q.index, q.scenario_id, time_s=elapsed, status="error", reason=reason)
    elapsed = _clock() - t0
    if not isinstance(res, PlanResult):
        return RawResult(
            q.index,
            q.scenario_id,
            time_s=elapsed,
            status="invalid-path",
            reason=f"plan() returned {type(res).__name__}, not PlanResult",
        )
    try:
        info = _json_safe(res.info)
        if _timed_by_driver(planner):
            elapsed = _driver_time(info, elapsed)
        path = None
        if res.path is not None:
            path = _cells(res.path, path_cap(problem.shape, budget), budget.max_steps)
        return RawResult(
            q.index,
            q.scenario_id,
            path=path,
            time_s=elapsed,
            expansions=_count(res.expansions, "expansions"),
            samples=_count(res.samples, "samples"),
            steps=_count(res.steps, "steps"),
            info=info,
            failure=str(res.failure)[:500] if res.failure else "",
        )
    except _Unfit as exc:
        return RawResult(
            q.index,
            q.scenario_id,
            time_s=elapsed,
            status=exc.status,
            reason=str(exc),
            path_length=exc.steps,
        )
    except BaseException as exc:  # a PlanResult whose attributes misbehave
        if not isinstance(exc, Exception) and not _contained(exc):
            raise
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
    node = node_record()
    return [plan_prepared(planner, job, q, node) for q in queries]


#: This process's prepared maps (one per planner).
MAPS = PreparedMaps()


def plan_prepared(planner: Planner, job: PlanJob, q: Query, node: dict[str, Any]) -> RawResult:
    """``q`` planned after its map's ``prepare()`` (done here when this process has not
    prepared that map last): the result carries the preparation's record where there was
    one, and a failed preparation is the query's failure, with its reason."""
    grid, record, failed = MAPS.grid_for(planner, q, job.moves, job.budget)
    if failed is not None:
        raw = RawResult(q.index, q.scenario_id, status=failed[0], reason=failed[1])
    else:
        raw = plan_one(planner, job.planner, q, job.budget, job.seed, job.moves, grid)
    raw.node = node
    raw.prepared = record
    return raw


def failed_batch(queries: Sequence[Query], exc: BaseException) -> list[RawResult]:
    """The results of a batch whose planner could not be built."""
    reason = f"cannot build planner: {first_line(exc)}"
    node = hardware()
    return [
        RawResult(q.index, q.scenario_id, status="error", reason=reason, node=node) for q in queries
    ]
