"""Hostile planners and killed runs: nothing crashes the run or is lost (two runs writing one
database at once: test_store.py; bad arguments and --debug: test_cli.py)."""

from __future__ import annotations

import random
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest
from conftest import ROOT, cli_command, cli_env, run_cli, wait_for_results, write_plugin

HOSTILE = """
'''Deliberately hostile planners.'''
import ctypes
import os
import time

from gridbench.api import PlanResult


class Raises:
    def plan(self, problem, budget, rng):
        raise ValueError("hostile planner raised")


class Sleeps:
    def plan(self, problem, budget, rng):
        while True:
            time.sleep(60)


class Segfaults:
    def plan(self, problem, budget, rng):
        ctypes.string_at(0)


class Aborts:
    def plan(self, problem, budget, rng):
        os.abort()


class ThroughWall:
    '''A* path with a detour through a blocked neighbour (or off the grid if none).'''

    def __init__(self):
        from planners.astar import make

        self.astar = make()

    def plan(self, problem, budget, rng):
        path = self.astar.plan(problem, budget, rng).path
        grid = problem.grid
        for i, (r, c) in enumerate(path):
            for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                inside = 0 <= nr < grid.shape[0] and 0 <= nc < grid.shape[1]
                if inside and grid[nr, nc]:
                    return PlanResult(path=path[: i + 1] + [(nr, nc)] + path[i:])
        r, c = path[0]
        return PlanResult(path=[(r, c), (-1, c)] + path)


class Hogs:
    def plan(self, problem, budget, rng):
        hoard = []
        while True:
            hoard.append(b"x" * (32 << 20))


class Garbage:
    def plan(self, problem, budget, rng):
        return "not a result"


class WeirdPath:
    def plan(self, problem, budget, rng):
        return PlanResult(path=[problem.start, ("a", None), 3.5, problem.goal], info={1: object()})


def factory(cls):
    return lambda **config: cls()


raises = factory(Raises)
sleeps = factory(Sleeps)
segfaults = factory(Segfaults)
aborts = factory(Aborts)
through_wall = factory(ThroughWall)
hogs = factory(Hogs)
garbage = factory(Garbage)
weird_path = factory(WeirdPath)


class Slow:
    def __init__(self):
        from planners.astar import make

        self.inner = make()

    def plan(self, problem, budget, rng):
        time.sleep(0.004)
        return self.inner.plan(problem, budget, rng)


slow = factory(Slow)

"""

NAMES = {
    "h-raises": "raises",
    "h-sleeps": "sleeps",
    "h-segfaults": "segfaults",
    "h-aborts": "aborts",
    "h-wall": "through_wall",
    "h-hogs": "hogs",
    "h-garbage": "garbage",
    "h-weird": "weird_path",
    "h-slow": "slow",
}


@pytest.fixture
def hostile_env(tmp_path: Path) -> dict[str, str]:
    site = write_plugin(
        tmp_path / "site",
        "hostileplug",
        {k: f"hostileplug:{v}" for k, v in NAMES.items()},
        HOSTILE,
    )
    return cli_env(site)


def _suite(tmp_path: Path, count: int, seed: int = 11) -> Path:
    path = tmp_path / f"suite_{count}.yaml"
    path.write_text(
        f"seed: {seed}\ncount: {count}\n"
        "map: {generator: random, size: 8, density: 0.25}\n"
        "scenario: {min_distance: 4}\n"
        "budget: {time_s: 0.2}\n"
    )
    return path


def _statuses(db: Path) -> dict[str, set[str]]:
    with sqlite3.connect(db) as conn:
        rows = conn.execute(
            "SELECT planner, status, reason FROM results JOIN runs ON runs.id = run_id"
        ).fetchall()
    out: dict[str, set[str]] = {}
    for planner, status, _ in rows:
        out.setdefault(planner, set()).add(status)
    return out


@pytest.mark.slow
def test_hostile_planners_are_recorded_with_their_reason_and_astar_is_intact(tmp_path, hostile_env):
    suite = _suite(tmp_path, 4)
    db = tmp_path / "r.sqlite"
    planners = ",".join([*(n for n in NAMES if n != "h-slow"), "astar"])
    proc = run_cli(
        "run",
        str(suite),
        "--planners",
        planners,
        "--db",
        str(db),
        "--grace",
        "1.0",
        "--memory-limit-mb",
        "300",
        "--workers",
        "2",
        env=hostile_env,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    statuses = _statuses(db)
    assert statuses == {
        "h-raises": {"error"},
        "h-sleeps": {"timeout"},
        "h-segfaults": {"crash"},
        "h-aborts": {"crash"},
        "h-wall": {"invalid-path"},
        "h-hogs": {"memory"},
        "h-garbage": {"invalid-path"},
        "h-weird": {"invalid-path"},
        "astar": {"ok"},
    }
    with sqlite3.connect(db) as conn:
        reasons = dict(
            conn.execute(
                "SELECT planner, reason FROM results JOIN runs ON runs.id = run_id"
            ).fetchall()
        )
        counts = conn.execute(
            "SELECT planner, COUNT(*), SUM(success) FROM results JOIN runs ON runs.id = run_id "
            "GROUP BY planner"
        ).fetchall()
    assert "hostile planner raised" in reasons["h-raises"]
    assert "SIGSEGV" in reasons["h-segfaults"]
    assert "SIGABRT" in reasons["h-aborts"]
    assert "blocked" in reasons["h-wall"] or "outside" in reasons["h-wall"]
    assert "300 MB" in reasons["h-hogs"]
    for planner, n, ok in counts:
        assert n == 4, planner
        assert ok == (4 if planner == "astar" else 0), planner


def _final_rows(db: Path) -> list[tuple]:
    with sqlite3.connect(db) as conn:
        return conn.execute(
            "SELECT planner, scenario_id, success, path_length, path FROM results "
            "JOIN runs ON runs.id = run_id ORDER BY planner, scenario_id"
        ).fetchall()


@pytest.mark.slow
def test_sigkill_at_random_moments_then_resume_matches_an_uninterrupted_run(tmp_path, hostile_env):
    suite = _suite(tmp_path, 300, seed=2)
    reference = tmp_path / "reference.sqlite"
    proc = run_cli(
        "run", str(suite), "--planners", "h-slow,astar", "--db", str(reference), env=hostile_env
    )
    assert proc.returncode == 0, proc.stderr

    db = tmp_path / "killed.sqlite"
    args = cli_command(
        "run", str(suite), "--planners", "h-slow,astar", "--db", str(db), "--no-progress"
    )
    rng = random.Random(7)
    kills = 0
    for _ in range(4):
        child = subprocess.Popen(
            args, env=hostile_env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        time.sleep(rng.uniform(0.5, 1.6))
        if child.poll() is None:
            child.send_signal(signal.SIGKILL)
            kills += 1
        child.wait()
    assert kills >= 2
    final = run_cli(
        "run", str(suite), "--planners", "h-slow,astar", "--db", str(db), env=hostile_env
    )
    assert final.returncode == 0, final.stderr
    rows = _final_rows(db)
    assert len(rows) == 600
    assert len({(r[0], r[1]) for r in rows}) == 600
    assert rows == _final_rows(reference)


@pytest.mark.slow
def test_sigint_stops_cleanly_and_the_rerun_finishes(tmp_path, hostile_env):
    suite = _suite(tmp_path, 400, seed=4)
    db = tmp_path / "r.sqlite"
    args = cli_command("run", str(suite), "--planners", "h-slow", "--db", str(db), "--no-progress")
    # A shell's background job (make test &, nohup) starts with SIGINT ignored, and a child
    # inherits that; give the run Ctrl-C's default meaning, as a terminal would.
    child = subprocess.Popen(
        args,
        env=hostile_env,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    wait_for_results(db, at_least=20)
    child.send_signal(signal.SIGINT)
    out, err = child.communicate(timeout=30)
    assert child.returncode == 130, err
    assert "Traceback" not in err
    assert "interrupted" in err
    with sqlite3.connect(db) as conn:
        saved = conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
    assert 0 < saved < 400
    again = run_cli("run", str(suite), "--planners", "h-slow", "--db", str(db), env=hostile_env)
    assert again.returncode == 0, again.stderr
    assert f"{saved} results already in the database" in again.stdout
    with sqlite3.connect(db) as conn:
        assert conn.execute(
            "SELECT COUNT(DISTINCT scenario_id), COUNT(*) FROM results"
        ).fetchone() == (400, 400)
