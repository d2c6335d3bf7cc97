"""The per-map step of the contract (``Planner.prepare``, issue 36), through ``gridbench run``
with a plugin written here: prepare() once per map per worker before that map's queries, plan()
only on the grid prepared last (the very object), its time apart from planning time, its
failures (raising, hanging, eating memory) recorded for that map's queries while the run goes
on, and a resume after SIGKILL that prepares again and loses nothing."""

from __future__ import annotations

import json
import signal
import sqlite3
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, cli_command, cli_env, run_cli, wait_for_results, write_plugin

from gridbench.api import Budget, prepare
from gridbench.maps.movingai import write_map
from gridbench.scenarios.scenario import map_digest

PLUGIN = """
import hashlib, json, os, time

import numpy as np

from gridbench.api import PlanResult
from gridbench.oracle import distances
from gridbench.moves import STEPS


def digest(grid):
    return hashlib.sha256(np.packbits(grid).tobytes() + bytes(str(grid.shape), 'ascii')).hexdigest()


class Recorder:
    '''Logs every prepare() and plan() (pid, map digest) to a file; plans by descending the
    oracle's cost field. ``fail`` names a map height whose prepare() raises, hangs or hogs.'''

    def __init__(self, log, fail_height=0, how='', sleep_s=0.0, plan_sleep_s=0.0):
        self.log, self.fail_height, self.how = log, fail_height, how
        self.sleep_s, self.plan_sleep_s = sleep_s, plan_sleep_s
        self.grid = None

    def _write(self, **event):
        with open(self.log, 'a') as fh:
            fh.write(json.dumps({'pid': os.getpid(), **event}) + '\\n')

    def prepare(self, grid, moves):
        self._write(event='prepare', map=digest(grid), moves=moves)
        if grid.shape[0] == self.fail_height:
            if self.how == 'raise':
                raise RuntimeError('no index for this map')
            if self.how == 'hang':
                time.sleep(600)
            if self.how == 'hog':
                self.hog = np.ones(100_000_000)  # 800 MB
                time.sleep(30)
        time.sleep(self.sleep_s)
        self.grid = grid
        return 1000 + grid.size

    def plan(self, problem, budget, rng):
        self._write(event='plan', map=digest(problem.grid), same=problem.grid is self.grid)
        time.sleep(self.plan_sleep_s)
        cost = distances(problem.grid, problem.goal, problem.moves)
        cell, path = problem.start, [problem.start]
        while cell != problem.goal:
            r, c = cell
            options = [(r + dr, c + dc) for dr, dc in STEPS[problem.moves]
                       if 0 <= r + dr < cost.shape[0] and 0 <= c + dc < cost.shape[1]]
            cell = min(options, key=lambda x: cost[x])
            path.append(cell)
        return PlanResult(path=path)


def make(**config):
    '''Records its prepare() and plan() calls.'''
    distances(np.zeros((2, 2), dtype=bool), (0, 0), '4')  # loads the oracle's kernels untimed
    return Recorder(**config)
"""


def _maps(folder: Path) -> list[Path]:
    """Three maps of different heights (8, 9, 10 rows) with a few walls."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for height in (8, 9, 10):
        grid = np.zeros((height, 12), dtype=bool)
        grid[2, 1:9] = True
        grid[5, 3:12] = True
        path = folder / f"m{height}.map"
        write_map(path, grid)
        paths.append(path)
    return paths


def _suite(tmp_path: Path, count: int = 30, prepare_s: float | None = None, **config) -> Path:
    _maps(tmp_path / "maps")
    # A generous time limit: these tests are about when prepare() runs, not how fast plan() is
    # (a Ray worker's first query can take over a second on a loaded machine).
    limit = f", prepare_s: {prepare_s}" if prepare_s else ""
    budget = f"budget: {{time_s: 30.0{limit}}}\n"
    planner = json.dumps({"log": str(tmp_path / "log.jsonl"), **config})
    path = tmp_path / "prep.yaml"
    path.write_text(
        f"name: prep\nseed: 1\ncount: {count}\n"
        "map: {source: movingai, files: [maps/m8.map, maps/m9.map, maps/m10.map]}\n"
        f"{budget}planners:\n  recorder: {planner}\n"
    )
    return path


def _env(tmp_path: Path) -> dict[str, str]:
    return cli_env(
        write_plugin(tmp_path / "site", "prepplug", {"recorder": "prepplug:make"}, PLUGIN)
    )


def _events(tmp_path: Path) -> list[dict]:
    return [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]


def _rows(db: Path, sql: str) -> list[tuple]:
    with sqlite3.connect(db) as conn:
        return conn.execute(sql).fetchall()


def _run(tmp_path: Path, suite: Path, *extra: str) -> subprocess.CompletedProcess:
    db = tmp_path / "r.sqlite"
    args = ("run", str(suite), "--planners", "recorder", "--db", str(db), "--no-progress")
    return run_cli(*args, *extra, env=_env(tmp_path))


@pytest.mark.parametrize("workers", ["1", "2"])
def test_prepare_once_per_map_per_worker_before_its_queries(tmp_path, workers):
    suite = _suite(tmp_path, count=45)
    proc = _run(tmp_path, suite, "--workers", workers)
    assert proc.returncode == 0, proc.stderr
    events = _events(tmp_path)
    prepared: dict[int, str] = {}
    seen: set[tuple[int, str]] = set()
    for e in events:
        if e["event"] == "prepare":
            assert (e["pid"], e["map"]) not in seen, "a worker prepared one map twice"
            seen.add((e["pid"], e["map"]))
            prepared[e["pid"]] = e["map"]
        else:  # plan() sees only the grid prepared last in its process, as that very object
            assert prepared.get(e["pid"]) == e["map"] and e["same"], e
    assert sum(e["event"] == "plan" for e in events) == 45
    assert len({m for _, m in seen}) == 3
    db = tmp_path / "r.sqlite"
    rows = _rows(db, "SELECT map_id, index_bytes, status FROM preparations")
    assert len(rows) == 3  # one per (run, map, node): this machine is one node
    assert sorted(r[1] for r in rows) == [1000 + 8 * 12, 1000 + 9 * 12, 1000 + 10 * 12]
    assert {r[2] for r in rows} == {""}
    assert _rows(db, "SELECT DISTINCT status FROM results") == [("ok",)]


def test_prepare_time_is_not_planning_time(tmp_path):
    suite = _suite(tmp_path, count=9, sleep_s=0.05)
    proc = _run(tmp_path, suite)
    assert proc.returncode == 0, proc.stderr
    db = tmp_path / "r.sqlite"
    (slowest,) = _rows(db, "SELECT MAX(time_s) FROM results")[0]
    prepare_s = [r[0] for r in _rows(db, "SELECT prepare_s FROM preparations")]
    assert len(prepare_s) == 3 and min(prepare_s) >= 0.05
    assert slowest < 0.05  # the oracle's descent on a 10x12 map takes well under a millisecond


@pytest.mark.parametrize(
    ("how", "status", "reason", "extra"),
    [
        ("raise", "error", "prepare() failed: RuntimeError: no index for this map", ()),
        ("hang", "timeout", "prepare() did not return within 1.2 s", ("--grace", "0.2")),
        ("hog", "memory", "exceeded 500 MB in prepare()", ("--memory-limit-mb", "500")),
    ],
)
def test_a_failing_prepare_fails_its_maps_queries_and_the_run_goes_on(
    tmp_path, how, status, reason, extra
):
    # The hog's limit is generous, so that on a loaded machine its memory, not the clock, stops it.
    prepare_s = 60.0 if how == "hog" else 1.0
    suite = _suite(tmp_path, count=30, prepare_s=prepare_s, fail_height=9, how=how)
    proc = _run(tmp_path, suite, *extra)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    db = tmp_path / "r.sqlite"
    results = _rows(db, "SELECT scenario_index, status, reason FROM results")
    assert len(results) == 30
    failed = [r for r in results if r[0] % 3 == 1]  # scenario i lies on map i mod 3: m9
    assert len(failed) == 10
    assert {r[1] for r in failed} == {status}, failed[:2]
    assert all(reason in r[2] for r in failed), failed[0]
    assert {r[1] for r in results if r[0] % 3 != 1} == {"ok"}
    (stored,) = _rows(db, "SELECT status, reason FROM preparations WHERE status != ''")
    assert stored[0] == status and reason in stored[1]
    # The failing map was prepared once: its other queries were failed without trying again.
    prepares = [e for e in _events(tmp_path) if e["event"] == "prepare"]
    assert len(prepares) == 3


@pytest.mark.slow
def test_resume_after_sigkill_prepares_again_and_loses_nothing(tmp_path):
    suite = _suite(tmp_path, count=120, plan_sleep_s=0.02)
    db = tmp_path / "r.sqlite"
    args = cli_command(
        "run", str(suite), "--planners", "recorder", "--db", str(db), "--no-progress"
    )
    proc = subprocess.Popen(
        args, env=_env(tmp_path), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    wait_for_results(db, at_least=50)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    (stored,) = _rows(db, "SELECT COUNT(*) FROM results")[0]
    assert 0 < stored < 120, "the run was not caught halfway"
    before = len(_events(tmp_path))

    rerun = _run(tmp_path, suite)
    assert rerun.returncode == 0, rerun.stderr
    later = _events(tmp_path)[before:]
    planned = [e for e in later if e["event"] == "plan"]
    prepared = {e["map"] for e in later if e["event"] == "prepare"}
    assert planned and {e["map"] for e in planned} <= prepared
    assert all(e["same"] for e in planned)
    total, distinct = _rows(db, "SELECT COUNT(*), COUNT(DISTINCT scenario_id) FROM results")[0]
    assert (total, distinct) == (120, 120)
    assert _rows(db, "SELECT COUNT(*) FROM runs")[0][0] == 1
    assert _rows(db, "SELECT COUNT(DISTINCT map_id) FROM preparations")[0][0] == 3


class _Sized:
    def __init__(self, size):
        self.size = size

    def prepare(self, grid, moves):
        return self.size

    def plan(self, problem, budget, rng):  # pragma: no cover - not called
        raise AssertionError


def test_api_prepare_accepts_sizes_and_none_only():
    grid = np.zeros((3, 3), dtype=bool)
    assert prepare(_Sized(12), grid, "4") == 12
    assert prepare(_Sized(np.int64(5)), grid, "4") == 5
    assert prepare(_Sized(None), grid, "4") is None
    assert prepare(object(), grid, "4") is None  # no prepare(): nothing to do
    for bad in (-1, 1.5, "12", True, 2**70):
        with pytest.raises(TypeError, match="not a size in bytes"):
            prepare(_Sized(bad), grid, "4")
    assert Budget().prepare_s == 300.0


def test_map_digest_is_the_map_alone():
    grid = np.zeros((4, 5), dtype=bool)
    other = grid.copy()
    other[1, 1] = True
    assert map_digest(grid) == map_digest(grid.copy())
    assert map_digest(grid) != map_digest(other)
    assert map_digest(grid) != map_digest(np.zeros((5, 4), dtype=bool))


@pytest.mark.alone
@pytest.mark.parametrize("isolation", [(), ("--in-process",)])
def test_on_ray_each_worker_prepares_a_map_before_its_queries(tmp_path, isolation):
    pytest.importorskip("ray")
    suite = _suite(tmp_path, count=45)
    proc = _run(tmp_path, suite, "--executor", "ray", "--workers", "2", *isolation)
    assert proc.returncode == 0, proc.stderr
    events = _events(tmp_path)
    prepared: dict[int, str] = {}
    for e in events:
        if e["event"] == "prepare":
            prepared[e["pid"]] = e["map"]
        else:
            assert prepared.get(e["pid"]) == e["map"] and e["same"], e
    assert sum(e["event"] == "plan" for e in events) == 45
    db = tmp_path / "r.sqlite"
    assert _rows(db, "SELECT DISTINCT status FROM results") == [("ok",)]
    assert _rows(db, "SELECT COUNT(DISTINCT map_id) FROM preparations")[0][0] == 3


def test_rerun_keeps_and_forget_removes_the_preparations(tmp_path):
    suite = _suite(tmp_path, count=9)
    assert _run(tmp_path, suite).returncode == 0
    again = _run(tmp_path, suite, "--rerun")
    assert again.returncode == 0, again.stderr
    db = tmp_path / "r.sqlite"
    assert _rows(db, "SELECT run_id, COUNT(*) FROM preparations GROUP BY run_id") == [
        (1, 3),
        (2, 3),
    ]
    gone = run_cli("forget", "--db", str(db), "--planner", "recorder", "--yes", env=_env(tmp_path))
    assert gone.returncode == 0, gone.stderr
    assert _rows(db, "SELECT COUNT(*) FROM preparations") == [(0,)]
    assert _rows(db, "SELECT COUNT(*) FROM runs") == [(0,)]
