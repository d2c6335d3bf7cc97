"""The execution layer (``gridbench/execution/``): the in-process executor, the local process
pool and generic tasks, driven directly (no runner, no store, no Ray; Ray's executor is tested
in test_ray_executor.py, marked ``alone``).

- Results stream back as they arrive, one ``RawResult`` per query, none lost or doubled.
- A planner that raises, hangs, crashes, eats memory, cannot be built or takes too long to build
  becomes a failure with its reason (and the limit that stopped it) while the others go on.
- ``workers`` bounds how many batches run at once; a dead worker is replaced.
- ``prepare()`` runs once per map in each worker before that map's queries; a failing or hanging
  ``prepare()`` fails that map's queries only.
- ``run_tasks`` (training sweeps): outcomes by index, a raising or dying task reported, the rest
  finished.
- Workers end with their driver, however it ends.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, cli_command, cli_env, write_plugin, write_suite

from gridbench import registry
from gridbench.api import Budget
from gridbench.errors import GridbenchError
from gridbench.execution import (
    InProcess,
    Limits,
    PlanJob,
    Query,
    RawResult,
    WorkerPool,
    make_executor,
)
from gridbench.execution.pool import LIMIT_KEY
from gridbench.execution.tasks import TaskOutcome, call, run_tasks
from gridbench.scenarios.scenario import map_digest

PLUGIN = """
'''Planners that misbehave in every way a worker must survive, and two that record what they
were asked to do.'''
import ctypes
import json
import os
import time

from gridbench.api import PlanResult


class Raises:
    def plan(self, problem, budget, rng):
        raise ValueError("exec planner raised")


class Sleeps:
    def plan(self, problem, budget, rng):
        while True:
            time.sleep(60)


class Segfaults:
    def plan(self, problem, budget, rng):
        ctypes.string_at(0)


class Exits:
    def plan(self, problem, budget, rng):
        os._exit(7)


class Hogs:
    def plan(self, problem, budget, rng):
        hoard = []
        while True:
            hoard.append(b"x" * (32 << 20))


class Timed:
    '''A* after ``sleep_s``; says which process planned, when, and its first random draw.'''

    def __init__(self, sleep_s=0.0):
        from planners.astar import make

        self.inner = make()
        self.sleep_s = sleep_s

    def plan(self, problem, budget, rng):
        t0 = time.time()
        time.sleep(self.sleep_s)
        res = self.inner.plan(problem, budget, rng)
        res.info = {"pid": os.getpid(), "t0": t0, "t1": time.time(), "draw": float(rng.random())}
        return res


class Recorder:
    '''Logs every prepare() and plan() (pid, map shape) to ``log``; plans as A* does.
    ``fail_rows``: the height of the map whose prepare() raises (``how='raise'``) or hangs.'''

    def __init__(self, log, fail_rows=0, how=''):
        from planners.astar import make

        self.inner = make()
        self.log, self.fail_rows, self.how = log, fail_rows, how
        self.grid = None

    def _write(self, **event):
        with open(self.log, 'a') as fh:
            fh.write(json.dumps({'pid': os.getpid(), **event}) + '\\n')

    def prepare(self, grid, moves):
        self._write(event='prepare', rows=grid.shape[0])
        if grid.shape[0] == self.fail_rows:
            if self.how == 'raise':
                raise RuntimeError('no index for this map')
            time.sleep(600)
        self.grid = grid
        return 1000 + grid.size

    def plan(self, problem, budget, rng):
        self._write(event='plan', rows=problem.grid.shape[0], same=problem.grid is self.grid)
        return self.inner.plan(problem, budget, rng)


def factory(cls):
    return lambda **config: cls(**config)


raises = factory(Raises)
sleeps = factory(Sleeps)
segfaults = factory(Segfaults)
exits = factory(Exits)
hogs = factory(Hogs)
timed = factory(Timed)
recorder = factory(Recorder)


def unbuildable(**config):
    raise RuntimeError("no such model file")


def slow_to_build(**config):
    time.sleep(60)
"""

NAMES = {
    "x-raises": "raises",
    "x-sleeps": "sleeps",
    "x-segfaults": "segfaults",
    "x-exits": "exits",
    "x-hogs": "hogs",
    "x-timed": "timed",
    "x-recorder": "recorder",
    "x-unbuildable": "unbuildable",
    "x-slow-build": "slow_to_build",
}


@pytest.fixture(scope="module")
def plugins(tmp_path_factory):
    """The plugin above on this process's sys.path (and so on every worker's: a worker gets the
    driver's sys.path when it starts)."""
    site = write_plugin(
        tmp_path_factory.mktemp("site"),
        "execplug",
        {name: f"execplug:{attr}" for name, attr in NAMES.items()},
        PLUGIN,
    )
    with pytest.MonkeyPatch.context() as patch:
        patch.syspath_prepend(str(site))
        registry.refresh()
        yield site
    registry.refresh()


def _grid(rows: int, cols: int = 7) -> np.ndarray:
    """An open ``rows`` x ``cols`` map with a wall across most of row 2."""
    grid = np.zeros((rows, cols), dtype=bool)
    grid[2, : cols - 1] = True
    return grid


def _queries(grids: list[np.ndarray], per_map: int) -> list[Query]:
    """``per_map`` queries on each grid, map by map (as the runner orders them), start and goal
    in opposite corners (the wall makes the path go round it)."""
    out = []
    for grid in grids:
        digest = map_digest(grid)
        h, w = grid.shape
        for k in range(per_map):
            i = len(out)
            goal = (h - 1, w - 1 - k % 3)
            out.append(Query(i, f"q{i}", grid, (0, 0), goal, digest))
    return out


def _job(planner: str, time_s: float = 5.0, prepare_s: float = 300.0, **config) -> PlanJob:
    return PlanJob(planner, config, Budget(time_s=time_s, prepare_s=prepare_s), seed=3)


def _collect(batches) -> tuple[list[RawResult], int]:
    """Every result of a run's batches, and how many batches brought them."""
    out, count = [], 0
    for raws in batches:
        assert raws, "an empty batch of results"
        out += raws
        count += 1
    return out, count


def _by_job(pool, work, batch_size: int = 1) -> dict[int, list[RawResult]]:
    out: dict[int, list[RawResult]] = {}
    for k, raws in pool.run_jobs(work, batch_size):
        out.setdefault(k, []).extend(raws)
    return out


def _valid(raw: RawResult, q: Query) -> bool:
    """``raw`` is a path from ``q``'s start to its goal over free cells, one step at a time."""
    path = raw.path
    if not path or tuple(path[0]) != q.start or tuple(path[-1]) != q.goal:
        return False
    steps = zip(path, path[1:], strict=False)
    free = all(not q.grid[r, c] for r, c in path)
    return free and all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in steps)


# --- make_executor ------------------------------------------------------------------------------


def test_make_executor_picks_the_executor_the_flags_name():
    assert isinstance(make_executor("local", 3, isolate=False), InProcess)
    pool = make_executor("local", 3)
    assert isinstance(pool, WorkerPool) and pool.size == 3
    pool.close()
    one = make_executor("local", None)
    assert isinstance(one, WorkerPool) and one.size == 1
    one.close()
    assert WorkerPool(0).size == 1
    with pytest.raises(ValueError, match="executor must be one of local, ray, not 'slurm'"):
        make_executor("slurm")


def test_limits_deadline_and_applied():
    limits = Limits(grace_s=0.5, memory_mb=0, build_timeout_s=9.0)
    assert limits.deadline_s(Budget(time_s=2.0)) == 2.5
    assert limits.applied() == {"grace_s": 0.5, "memory_mb": None, "build_timeout_s": 9.0}


# --- the in-process executor ----------------------------------------------------------------


def test_in_process_plans_every_query_in_batches(plugins):
    queries = _queries([_grid(6), _grid(7)], per_map=4)
    raws, batches = _collect(InProcess().run(_job("astar"), queries, batch_size=3))
    assert batches == 3  # 8 queries, 3 at a time
    assert [r.index for r in raws] == [q.index for q in queries]
    assert all(r.status == "" and _valid(r, q) for r, q in zip(raws, queries, strict=True))
    assert all(r.time_s is not None and r.time_s >= 0 for r in raws)
    assert all(set(r.node) == {"node", "cpu", "cores", "calibration_s"} for r in raws)


def test_in_process_failures_are_results_with_their_reason(plugins):
    queries = _queries([_grid(6)], per_map=3)
    work = [(_job("x-raises"), queries), (_job("x-unbuildable"), queries), (_job("astar"), queries)]
    got = _by_job(InProcess(), work, batch_size=2)
    assert {r.status for r in got[0]} == {"error"}
    assert {r.reason for r in got[0]} == {"ValueError: exec planner raised"}
    assert {r.reason for r in got[1]} == {"cannot build planner: RuntimeError: no such model file"}
    assert [r.index for r in got[1]] == [q.index for q in queries]
    assert all(r.status == "" and _valid(r, q) for r, q in zip(got[2], queries, strict=True))


# --- the process pool -------------------------------------------------------------------------


def test_the_pool_gives_what_in_process_gives(plugins):
    """The same paths, and the same random draws: a query's generator is a function of (seed,
    planner, scenario), wherever it is planned."""
    queries = _queries([_grid(6), _grid(8)], per_map=5)
    job = _job("x-timed")
    here, _ = _collect(InProcess().run(job, queries, batch_size=4))
    with WorkerPool(2) as pool:
        there, _ = _collect(pool.run(job, queries, batch_size=2))
    there.sort(key=lambda r: r.index)
    assert [r.path for r in there] == [r.path for r in here]
    assert [r.info["draw"] for r in there] == [r.info["draw"] for r in here]
    assert len({r.info["draw"] for r in here}) == len(queries)
    assert {r.info["pid"] for r in here} == {os.getpid()}
    assert os.getpid() not in {r.info["pid"] for r in there}  # planned in workers, not here


def test_results_stream_back_as_they_arrive(plugins):
    queries = _queries([_grid(6)], per_map=4)
    with WorkerPool(1) as pool:
        started = time.monotonic()
        arrivals = []
        for raws in pool.run(_job("x-timed", sleep_s=0.3), queries, batch_size=4):
            arrivals.append((time.monotonic() - started, len(raws)))
    # One batch of four queries, yet the results come back one by one, as each is planned.
    assert sum(n for _, n in arrivals) == 4 and len(arrivals) >= 3, arrivals
    assert arrivals[-1][0] - arrivals[0][0] >= 0.5, arrivals


def test_workers_bound_how_many_batches_run_at_once(plugins):
    queries = _queries([_grid(6)], per_map=6)
    with WorkerPool(2) as pool:
        raws, _ = _collect(pool.run(_job("x-timed", sleep_s=0.25), queries, batch_size=1))
    assert sorted(r.index for r in raws) == [q.index for q in queries]
    assert len({r.info["pid"] for r in raws}) == 2
    spans = [(r.info["t0"], r.info["t1"]) for r in raws]
    most = max(sum(1 for a, b in spans if a <= t < b) for t, _ in spans)
    assert most == 2  # both workers busy at some moment, never a third


@pytest.mark.slow
def test_hostile_planners_fail_with_their_reason_and_the_others_go_on(plugins):
    queries = _queries([_grid(6)], per_map=2)
    names = ["x-raises", "x-sleeps", "x-segfaults", "x-exits", "x-hogs", "astar"]
    # A short time limit for the one that hangs; the memory hog gets time to reach its limit.
    work = [(_job(name, time_s=5.0 if name == "x-hogs" else 0.2), queries) for name in names]
    with WorkerPool(2, Limits(grace_s=0.3, memory_mb=300)) as pool:
        got = _by_job(pool, work)
    by_name = {names[k]: raws for k, raws in got.items()}
    assert {name: sorted(r.index for r in raws) for name, raws in by_name.items()} == {
        name: [0, 1] for name in names
    }
    statuses = {name: {r.status for r in raws} for name, raws in by_name.items()}
    assert statuses == {
        "x-raises": {"error"},
        "x-sleeps": {"timeout"},
        "x-segfaults": {"crash"},
        "x-exits": {"crash"},
        "x-hogs": {"memory"},
        "astar": {""},
    }
    reasons = {name: {r.reason for r in raws} for name, raws in by_name.items()}
    assert reasons["x-raises"] == {"ValueError: exec planner raised"}
    assert reasons["x-sleeps"] == {"plan() did not return within 0.5 s; the worker was killed"}
    assert reasons["x-segfaults"] == {"the worker died from SIGSEGV"}
    assert reasons["x-exits"] == {"the worker exited with code 7"}
    assert reasons["x-hogs"] == {"the worker exceeded 300 MB and was killed"}
    # The limits that stopped a query are recorded with their values; a crash names none.
    assert [r.info for r in by_name["x-sleeps"]] == [{LIMIT_KEY: {"grace_s": 0.3}}] * 2
    assert [r.info for r in by_name["x-hogs"]] == [{LIMIT_KEY: {"memory_mb": 300}}] * 2
    assert all(r.info == {} for r in by_name["x-segfaults"])
    # The driver times the query it killed; the failures carry this machine's node record.
    assert all(r.time_s is not None and r.time_s >= 0.5 for r in by_name["x-sleeps"])
    assert all(r.node["node"] and "calibration_s" not in r.node for r in by_name["x-exits"])
    assert all(_valid(r, queries[r.index]) for r in by_name["astar"])


def test_a_dead_worker_hands_back_the_rest_of_its_batch(plugins):
    """One batch of three on one worker: the worker dies on the first query; the other two go
    back to the queue, are planned by its replacement (and die the same way), none lost."""
    queries = _queries([_grid(6)], per_map=3)
    with WorkerPool(1) as pool:
        raws, _ = _collect(pool.run(_job("x-segfaults"), queries, batch_size=3))
        assert sorted(r.index for r in raws) == [0, 1, 2]
        assert {r.status for r in raws} == {"crash"}
        # The pool is whole again: the next job plans on a fresh worker.
        after, _ = _collect(pool.run(_job("astar"), queries, batch_size=3))
    assert all(_valid(r, queries[r.index]) for r in after)


def test_a_planner_that_cannot_be_built_fails_its_queries(plugins):
    queries = _queries([_grid(6)], per_map=3)
    # 2 s, not less: each planner gets a fresh worker, whose start counts towards the limit
    # (0.5 s was passed under a loaded machine by the start and the plugin's import alone).
    with WorkerPool(1, Limits(build_timeout_s=2.0)) as pool:
        work = [(_job("x-unbuildable"), queries), (_job("x-slow-build"), queries)]
        got = _by_job(pool, work, batch_size=3)
    assert {r.reason for r in got[0]} == {"cannot build planner: RuntimeError: no such model file"}
    assert {r.status for r in got[0]} == {"error"}
    # Stuck while building: the whole batch fails at once, with the limit that stopped it.
    assert sorted(r.index for r in got[1]) == [0, 1, 2]
    assert {r.status for r in got[1]} == {"timeout"}
    assert {r.reason for r in got[1]} == {
        "building the planner did not return within 2.0 s; the worker was killed"
    }
    assert all(r.info == {LIMIT_KEY: {"build_timeout_s": 2.0}} for r in got[1])


# --- prepare(), map by map --------------------------------------------------------------------


def _events(log: Path) -> list[dict]:
    return [json.loads(line) for line in log.read_text().splitlines()]


def _check_map_by_map(events: list[dict]) -> None:
    """In each process: every plan() follows a prepare() of its map (the very grid prepared),
    and each map is prepared once there."""
    last: dict[int, int] = {}
    prepared: Counter = Counter()
    for event in events:
        if event["event"] == "prepare":
            last[event["pid"]] = event["rows"]
            prepared[(event["pid"], event["rows"])] += 1
        else:
            assert last.get(event["pid"]) == event["rows"], event
            assert event["same"], event
    assert set(prepared.values()) == {1}, prepared


@pytest.mark.parametrize("executor", ["in-process", "pool-1", "pool-2"])
def test_each_map_is_prepared_once_per_worker_before_its_queries(plugins, tmp_path, executor):
    log = tmp_path / "log.jsonl"
    grids = [_grid(6), _grid(7), _grid(8)]
    queries = _queries(grids, per_map=4)
    job = _job("x-recorder", log=str(log))
    if executor == "in-process":
        raws, _ = _collect(InProcess().run(job, queries, batch_size=5))
    else:
        with WorkerPool(int(executor[-1])) as pool:
            raws, _ = _collect(pool.run(job, queries, batch_size=2))
    assert sorted(r.index for r in raws) == list(range(12))
    assert all(r.status == "" and _valid(r, queries[r.index]) for r in raws)
    events = _events(log)
    _check_map_by_map(events)
    # The first result after each prepare() carries what it cost; the others carry nothing.
    records = [r.prepared for r in raws if r.prepared is not None]
    assert len(records) == sum(e["event"] == "prepare" for e in events)
    digests = {map_digest(g): g.size for g in grids}
    for record in records:
        assert record["status"] == "" and record["reason"] == ""
        assert record["index_bytes"] == 1000 + digests[record["map_id"]]
        assert record["prepare_s"] >= 0
    assert {rec["map_id"] for rec in records} == set(digests)
    if executor != "pool-2":  # one process plans all: each map prepared exactly once
        assert len(records) == 3


def test_a_raising_prepare_fails_its_maps_queries_only(plugins, tmp_path):
    log = tmp_path / "log.jsonl"
    queries = _queries([_grid(6), _grid(7), _grid(8)], per_map=3)
    job = _job("x-recorder", log=str(log), fail_rows=7, how="raise")
    with WorkerPool(1) as pool:
        raws, _ = _collect(pool.run(job, queries, batch_size=9))
    rows = {r.index: queries[r.index].grid.shape[0] for r in raws}
    failed = sorted(r.index for r in raws if r.status)
    assert failed == [i for i, h in rows.items() if h == 7] == [3, 4, 5]
    for r in raws:
        if r.status:
            assert r.status == "error"
            assert r.reason == "prepare() failed: RuntimeError: no index for this map"
        else:
            assert _valid(r, queries[r.index])
    (record,) = [r.prepared for r in raws if r.prepared and r.prepared["status"]]
    assert record["reason"] == "prepare() failed: RuntimeError: no index for this map"
    # That map is not prepared again for its other queries, nor planned on.
    events = _events(log)
    assert sum(e["event"] == "prepare" and e["rows"] == 7 for e in events) == 1
    assert not [e for e in events if e["event"] == "plan" and e["rows"] == 7]


def test_a_hanging_prepare_fails_every_query_of_its_map_and_the_run_goes_on(plugins, tmp_path):
    log = tmp_path / "log.jsonl"
    queries = _queries([_grid(6), _grid(7), _grid(8)], per_map=3)
    job = _job("x-recorder", prepare_s=0.3, log=str(log), fail_rows=7, how="hang")
    with WorkerPool(1, Limits(grace_s=0.3)) as pool:
        raws, _ = _collect(pool.run(job, queries, batch_size=2))
    assert sorted(r.index for r in raws) == list(range(9))
    failed = {r.index: r for r in raws if r.status}
    assert sorted(failed) == [3, 4, 5]
    assert {r.status for r in failed.values()} == {"timeout"}
    assert {r.reason for r in failed.values()} == {
        "prepare() did not return within 0.6 s; the worker was killed"
    }
    # The first of them carries the failed preparation's record; no planning time for any.
    records = [r.prepared for r in failed.values() if r.prepared]
    assert len(records) == 1 and records[0]["status"] == "timeout"
    assert records[0]["map_id"] == queries[3].map_id and records[0]["prepare_s"] >= 0.6
    assert all(r.time_s is None for r in failed.values())
    assert all(_valid(r, queries[r.index]) for r in raws if not r.status)


# --- generic tasks (training sweeps) ----------------------------------------------------------


def square(x: int) -> int:
    return x * x


def square_or_fail(x: int) -> int:
    if x == 2:
        raise GridbenchError("task 2: bad settings")
    if x == 3:
        raise KeyError("missing")
    return x * x


def die(x: int) -> int:
    os.kill(os.getpid(), signal.SIGKILL)
    return x


def test_call_reports_a_tasks_failure_instead_of_raising():
    good = call(0, square, {"x": 4})
    assert isinstance(good, TaskOutcome) and good.ok and (good.index, good.value) == (0, 16)
    bad = call(2, square_or_fail, {"x": 2})
    assert not bad.ok and bad.error == "task 2: bad settings" and bad.index == 2
    assert call(3, square_or_fail, {"x": 3}).error == "KeyError: 'missing'"
    assert call(1, square, {"y": 1}).error.startswith("TypeError: ")


@pytest.mark.parametrize("workers", [1, 2])
def test_run_tasks_gives_every_outcome_by_index(workers):
    items = [{"x": x} for x in range(5)]
    outcomes = sorted(run_tasks(square_or_fail, items, workers=workers), key=lambda o: o.index)
    assert [o.index for o in outcomes] == [0, 1, 2, 3, 4]
    assert [o.value for o in outcomes if o.ok] == [0, 1, 16]
    assert [o.error for o in outcomes if not o.ok] == [
        "task 2: bad settings",
        "KeyError: 'missing'",
    ]
    assert all(o.wall_s >= 0 for o in outcomes)


def test_a_task_whose_process_dies_is_reported():
    outcomes = list(run_tasks(die, [{"x": 0}, {"x": 1}], workers=2))
    assert sorted(o.index for o in outcomes) == [0, 1]
    assert all(not o.ok and o.error.startswith("worker process died") for o in outcomes)


def test_run_tasks_refuses_an_unknown_executor():
    with pytest.raises(ValueError, match="executor must be 'local' or 'ray', not 'dask'"):
        run_tasks(square, [{"x": 1}], executor="dask")


# --- workers end with the driver ----------------------------------------------------------------

SPIN = """
import os
from pathlib import Path


class Spin:
    '''Writes its pid where $PIDDIR says, then spins at 100% CPU, forever.'''

    def plan(self, problem, budget, rng):
        Path(os.environ["PIDDIR"], str(os.getpid())).touch()
        while True:
            pass


def spin(**config):
    return Spin()
"""


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped by init, does not)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.parametrize("workers", [1, 2])
def test_workers_die_with_a_killed_driver(tmp_path, workers):
    env = cli_env(write_plugin(tmp_path / "site", "runplug", {"spin-x": "runplug:spin"}, SPIN))
    suite = write_suite(
        tmp_path / "s6.yaml",
        """
        name: limits
        seed: 2
        count: 6
        map: {generator: random, size: 6, density: 0.2}
        budget: {time_s: 60.0}
        """,
    )
    db = tmp_path / "r.sqlite"
    piddir = tmp_path / "pids"
    piddir.mkdir()
    args = cli_command(
        "run", str(suite), "--planners", "spin-x,astar", "--workers", str(workers),
        "--db", str(db), "--no-progress",
    )  # fmt: skip
    child = subprocess.Popen(
        args,
        env={**env, "PIDDIR": str(piddir)},
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while len(list(piddir.iterdir())) < workers and time.monotonic() < deadline:
            time.sleep(0.05)
        pids = [int(p.name) for p in piddir.iterdir()]
        assert len(pids) == workers and all(_alive(p) for p in pids)
        child.send_signal(signal.SIGKILL)
        # The pipes close only when every process holding them (the workers too) has ended.
        out, err = child.communicate(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    deadline = time.monotonic() + 5
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(p) for p in pids)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err


def test_a_worker_whose_driver_is_gone_ends_quietly(tmp_path):
    """The pipe to the driver closed while the worker sends: no traceback, exit 0."""
    code = (
        "import multiprocessing as mp, os\n"
        "from gridbench.execution.pool import _worker_main\n"
        "if __name__ == '__main__':\n"
        "    ours, theirs = mp.Pipe()\n"
        "    ours.close()\n"
        "    _worker_main(theirs, os.getpid())\n"
        "    print('ended')\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert proc.returncode == 0 and proc.stdout.strip() == "ended", proc.stderr
    assert proc.stderr == ""


def test_closing_the_pool_ends_its_workers(plugins):
    queries = _queries([_grid(6)], per_map=4)
    pool = WorkerPool(2)
    raws, _ = _collect(pool.run(_job("x-timed"), queries, batch_size=1))
    pids = {r.info["pid"] for r in raws}
    assert len(pids) == 2 and all(_alive(p) for p in pids)
    pool.close()
    deadline = time.monotonic() + 5
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(p) for p in pids)
