"""The runner and store: grading, resume, and a SIGKILL halfway that loses nothing."""

from __future__ import annotations

import math
import signal
import sqlite3
import subprocess

import numpy as np
import pytest
from conftest import ROOT, cli_command, cli_env, run_cli, wait_for_results, write_plugin

from gridbench.api import Budget
from gridbench.runner import RawResult, grade, run_suite
from gridbench.scenarios import Scenario
from gridbench.store import Store
from gridbench.suite import load_suite

SLOW = """
'''Slow and misbehaving planners for runner tests.'''
import time
from gridbench.api import PlanResult
from planners.astar import make as make_astar


class Slow:
    def __init__(self):
        self.inner = make_astar()

    def plan(self, problem, budget, rng):
        time.sleep(0.01)
        return self.inner.plan(problem, budget, rng)


class Liar:
    '''Returns a path that jumps straight to the goal.'''

    def plan(self, problem, budget, rng):
        return PlanResult(path=[problem.start, problem.goal])


class Raiser:
    def plan(self, problem, budget, rng):
        raise RuntimeError("boom")


def make_slow(**config):
    '''A* after a 10 ms sleep.'''
    return Slow()


def make_liar(**config):
    return Liar()


def make_raiser(**config):
    return Raiser()
"""


def _scenario() -> Scenario:
    grid = np.zeros((3, 3), dtype=bool)
    grid[1, 1] = True
    return Scenario(id="x", index=0, grid=grid, start=(0, 0), goal=(2, 2), optimal=4)


def test_grade_success_and_accuracy():
    s = _scenario()
    path = [(0, 0), (0, 1), (0, 2), (1, 2), (2, 2)]
    row = grade(RawResult(0, "x", path=path, time_s=0.001), s, Budget())
    assert row["success"] and row["accuracy"] == 1.0 and row["path_length"] == 4


def test_grade_rejects_what_the_planner_cannot_claim():
    s = _scenario()
    jump = grade(RawResult(0, "x", path=[(0, 0), (2, 2)], time_s=0.0), s, Budget())
    assert jump["status"] == "invalid-path" and not jump["success"]
    wall = [(0, 0), (1, 0), (1, 1), (1, 2), (2, 2)]
    through = grade(RawResult(0, "x", path=wall, time_s=0.0), s, Budget())
    assert through["status"] == "invalid-path" and "blocked" in through["reason"]
    slow = grade(
        RawResult(0, "x", path=[(0, 0), (0, 1), (0, 2), (1, 2), (2, 2)], time_s=2.0),
        s,
        Budget(time_s=1.0),
    )
    assert slow["status"] == "timeout" and not slow["success"]
    long = [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)]
    # The suite's step limit is one rule for every planner: a longer path is a failure.
    limited = grade(RawResult(0, "x", path=long, time_s=0.0), s, Budget(max_steps=3))
    assert limited["status"] == "too-long" and not limited["success"]
    assert "4 steps, over the suite's max_steps 3" in limited["reason"]
    assert limited["path_length"] == 4
    fits = grade(RawResult(0, "x", path=long, time_s=0.0), s, Budget(max_steps=4))
    assert fits["success"]
    told = grade(RawResult(0, "x", path=None, failure="gave up early"), s, Budget())
    assert told["status"] == "no-path" and told["reason"] == "gave up early"
    silent = grade(RawResult(0, "x", path=None), s, Budget())
    assert silent["reason"] == "the planner returned no path"
    err = grade(RawResult(0, "x", status="error", reason="ValueError: no"), s, Budget())
    assert err["status"] == "error" and err["reason"] == "ValueError: no"


def test_run_suite_stores_each_result_once_and_resumes(tmp_path, small_suite):
    suite = load_suite(small_suite)
    db = tmp_path / "r.sqlite"
    with Store(db) as store:
        first = run_suite(suite, ["astar"], store, progress=False)
        assert first[0].new == 40 and first[0].skipped == 0
        again = run_suite(suite, ["astar"], store, progress=False)
        assert again[0].new == 0 and again[0].skipped == 40
        rows = store.results(first[0].run_id)
    assert len(rows) == 40
    assert all(r["success"] and r["accuracy"] == 1.0 for r in rows)
    # The stored path is the audit trail: it replays to the goal.
    assert all(tuple(r["path"][-1]) == s.goal for r, s in zip(rows, suite.scenarios(), strict=True))


def test_worker_processes_match_in_process(tmp_path, small_suite):
    suite = load_suite(small_suite)
    with Store(tmp_path / "a.sqlite") as a, Store(tmp_path / "b.sqlite") as b:
        (oa,) = run_suite(suite, ["astar"], a, isolate=False, progress=False)
        (ob,) = run_suite(suite, ["astar"], b, workers=2, progress=False)
        ra, rb = a.results(oa.run_id), b.results(ob.run_id)
    key = [(r["scenario_id"], r["success"], r["path"]) for r in ra]
    assert key == [(r["scenario_id"], r["success"], r["path"]) for r in rb]


def test_misbehaving_planners_are_recorded_and_the_run_goes_on(tmp_path, small_suite):
    site = write_plugin(
        tmp_path / "site",
        "slowplug",
        {"liar": "slowplug:make_liar", "raiser": "slowplug:make_raiser"},
        SLOW,
    )
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run",
        str(small_suite),
        "--planners",
        "liar,raiser,astar",
        "--db",
        str(db),
        env=cli_env(site),
    )
    assert proc.returncode == 0, proc.stderr
    with sqlite3.connect(db) as conn:
        rows = dict(
            conn.execute(
                "SELECT planner, group_concat(DISTINCT status) FROM results "
                "JOIN runs ON runs.id = run_id GROUP BY planner"
            ).fetchall()
        )
        reasons = {r[0] for r in conn.execute("SELECT DISTINCT reason FROM results")}
        # The liar's two-cell path is only valid where start and goal are neighbours.
        liar = conn.execute(
            "SELECT SUM(status = 'invalid-path'), SUM(optimal > 1) FROM results "
            "JOIN runs ON runs.id = run_id WHERE planner = 'liar'"
        ).fetchone()
    assert rows["raiser"] == "error" and rows["astar"] == "ok"
    assert liar[0] == liar[1] > 0
    assert "RuntimeError: boom" in reasons
    assert "error: 40" in proc.stdout and f"invalid-path: {liar[0]}" in proc.stdout


@pytest.mark.slow
def test_sigkill_halfway_then_rerun_stores_each_result_exactly_once(tmp_path):
    suite_path = tmp_path / "kill.yaml"
    suite_path.write_text("seed: 5\ncount: 300\nmap: {generator: random, size: 8, density: 0.2}\n")
    site = write_plugin(tmp_path / "site", "slowplug", {"slow": "slowplug:make_slow"}, SLOW)
    db = tmp_path / "r.sqlite"
    args = cli_command(
        "run", str(suite_path), "--planners", "slow", "--db", str(db), "--no-progress"
    )
    proc = subprocess.Popen(
        args, env=cli_env(site), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    wait_for_results(db, at_least=60)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    with sqlite3.connect(db) as conn:
        stored = conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
    assert 0 < stored < 300, "the run was not caught halfway"

    rerun = run_cli(
        "run", str(suite_path), "--planners", "slow", "--db", str(db), env=cli_env(site)
    )
    assert rerun.returncode == 0, rerun.stderr
    assert "already in the database" in rerun.stdout
    with sqlite3.connect(db) as conn:
        total, distinct = conn.execute(
            "SELECT COUNT(*), COUNT(DISTINCT scenario_id) FROM results"
        ).fetchone()
        runs = conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    assert (total, distinct, runs) == (300, 300, 1)


def test_a_suite_with_identical_scenarios_is_finished(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text("seed: 1\ncount: 30\nmap: {generator: empty, size: 2}\n")
    suite = load_suite(path)
    distinct = {s.id for s in suite.scenarios()}
    assert len(distinct) < suite.count  # a 2x2 map has few distinct queries
    with Store(tmp_path / "r.sqlite") as store:
        (outcome,) = run_suite(suite, ["astar"], store, isolate=False, progress=False)
        assert len(store.results(outcome.run_id)) == len(distinct)
        (run,) = store.runs()
    assert run["finished"] is not None


# --- movement models ------------------------------------------------------------------------------

DESCEND = """
'''A planner that walks down the oracle's cost field: optimal under every movement model.'''
from gridbench.api import PlanResult
from gridbench.moves import STEPS, illegal_step, step_cost
from gridbench.oracle import distances


class Descend:
    def plan(self, problem, budget, rng):
        dist = distances(problem.grid, problem.goal, problem.moves)
        height, width = problem.shape
        path = [problem.start]
        while path[-1] != problem.goal:
            here = path[-1]
            for dr, dc in STEPS[problem.moves]:
                nxt = (here[0] + dr, here[1] + dc)
                if not (0 <= nxt[0] < height and 0 <= nxt[1] < width) or problem.grid[nxt]:
                    continue
                if illegal_step(problem.grid, here, nxt, problem.moves):
                    continue
                if abs(dist[nxt] + step_cost(here, nxt, problem.moves) - dist[here]) < 1e-9:
                    path.append(nxt)
                    break
        return PlanResult(path=path)


def make(**config):
    '''Follows the oracle's costs down to the goal.'''
    return Descend()
"""


def _corner_scenario(moves: str, optimal: float) -> Scenario:
    """3x3, (0, 1) blocked: from (0, 0) to (2, 2)."""
    grid = np.zeros((3, 3), dtype=bool)
    grid[0, 1] = True
    return Scenario("c", 0, grid, (0, 0), (2, 2), optimal, moves=moves)


def test_grade_under_octile_and_moore():
    octile = _corner_scenario("octile", 2 + math.sqrt(2))
    best = [(0, 0), (1, 0), (2, 1), (2, 2)]
    row = grade(RawResult(0, "c", path=best, time_s=0.0), octile, Budget(), "octile")
    assert row["success"] and row["accuracy"] == pytest.approx(1.0)
    assert row["path_length"] == 3 and row["optimal"] == pytest.approx(2 + math.sqrt(2))
    detour = [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)]
    row = grade(RawResult(0, "c", path=detour, time_s=0.0), octile, Budget(), "octile")
    assert row["success"] and row["accuracy"] == pytest.approx((2 + math.sqrt(2)) / 4)
    cut = [(0, 0), (1, 1), (2, 2)]
    row = grade(RawResult(0, "c", path=cut, time_s=0.0), octile, Budget(), "octile")
    assert row["status"] == "invalid-path"
    assert row["reason"] == (
        "step 1 (1, 1) cuts the corner of blocked cell (0, 1) from step 0 (0, 0)"
    )
    moore = _corner_scenario("moore", 2.0)
    row = grade(RawResult(0, "c", path=cut, time_s=0.0), moore, Budget(), "moore")
    assert row["success"] and row["accuracy"] == 1.0 and row["optimal"] == 2
    row = grade(RawResult(0, "c", path=best, time_s=0.0), moore, Budget(), "moore")
    assert row["accuracy"] == pytest.approx(2 / 3)
    # The step limit counts steps, not cost.
    row = grade(RawResult(0, "c", path=best, time_s=0.0), octile, Budget(max_steps=2), "octile")
    assert row["status"] == "too-long" and "3 steps" in row["reason"]
    # Under 4 the diagonal is not a step at all.
    four = grade(RawResult(0, "c", path=best, time_s=0.0), _scenario(), Budget())
    assert four["status"] == "invalid-path" and "is not 4-adjacent to step" in four["reason"]


@pytest.mark.slow
def test_an_octile_run_stores_its_model_and_float_optima(tmp_path):
    site = write_plugin(tmp_path / "site", "descendplug", {"descend": "descendplug:make"}, DESCEND)
    suite_path = tmp_path / "m.yaml"
    suite_path.write_text("seed: 2\ncount: 12\nmap: {generator: random, size: 10, density: 0.2}\n")
    db = tmp_path / "r.sqlite"
    args = ("run", str(suite_path), "--planners", "descend", "--db", str(db), "--no-progress")
    proc = run_cli(*args, "--moves", "octile", env=cli_env(site))
    assert proc.returncode == 0, proc.stderr
    assert "seed 2, moves octile, 12 scenarios" in proc.stdout.splitlines()[0]
    four = run_cli(*args, env=cli_env(site))
    assert four.returncode == 0 and "moves 4, 12 scenarios" in four.stdout
    expected = {s.id: s.optimal for s in load_suite(suite_path).with_moves("octile").scenarios()}
    with sqlite3.connect(db) as conn:
        runs = conn.execute("SELECT id, moves, suite_hash FROM runs ORDER BY id").fetchall()
        rows = conn.execute(
            "SELECT scenario_id, optimal, typeof(optimal), accuracy, path_length, success "
            "FROM results WHERE run_id = ?",
            (runs[0][0],),
        ).fetchall()
    assert [r[1] for r in runs] == ["octile", "4"] and runs[0][2] != runs[1][2]
    assert len(rows) == len(expected)
    for sid, optimal, kind, accuracy, length, success in rows:
        assert success and accuracy == pytest.approx(1.0) and length >= 1
        assert optimal == pytest.approx(expected[sid])
        assert kind == ("integer" if float(expected[sid]).is_integer() else "real")
    assert any(kind == "real" for _, _, kind, *_ in rows)

    from gridbench.leaderboard.html import render_html
    from gridbench.leaderboard.load import load
    from gridbench.leaderboard.model import build
    from gridbench.leaderboard.tables import render_markdown

    board = build(*load(db), n_boot=50)
    assert sorted(s.moves for s in board.sections) == ["4", "octile"]
    markdown, page = render_markdown(board), render_html(board)
    assert markdown.count("· moves octile ·") == 1 and markdown.count("· moves 4 ·") == 1
    assert "· moves octile ·" in page


def test_a_database_from_before_movement_models_gains_the_moves_column(tmp_path):
    from gridbench.store import _SCHEMA, RunKey

    db = tmp_path / "old.sqlite"
    old_schema = _SCHEMA.replace("    moves TEXT NOT NULL DEFAULT '4',\n", "")
    assert old_schema != _SCHEMA
    with sqlite3.connect(db) as conn:
        conn.executescript(old_schema)
        conn.execute("INSERT INTO meta VALUES ('schema_version', '2')")
        conn.execute(
            "INSERT INTO runs (suite, suite_path, suite_hash, planner, planner_config, seed, "
            "scenarios, versions, git_commit, machine, started) "
            "VALUES ('s', 's.yaml', 'h', 'astar', '{}', 0, 1, '{}', '', '{}', 0)"
        )
    with Store(db, readonly=True) as store:
        assert "moves" not in store.runs()[0]
    from gridbench.leaderboard.load import load

    assert list(load(db)[0]["moves"]) == ["4"]  # read-only: the runs of then were all 4
    with Store(db) as store:
        assert store.runs()[0]["moves"] == "4"
        key = RunKey("s", "s.yaml", "h2", "astar", {}, 0, 1, moves="moore")
        run_id = store.open_run(key, {})
        assert store.runs()[-1]["moves"] == "moore" and run_id == 2
    with Store(db) as again:  # opening it twice adds nothing twice
        assert [r["moves"] for r in again.runs()] == ["4", "moore"]


def _schema_before_nodes(version: int) -> str:
    """The store's schema as it was at ``version`` (1 or 2): no node records, and at 1 no run
    identity, attempt or training record either."""
    from gridbench.store import _SCHEMA

    runs = "CREATE TABLE IF NOT EXISTS runs"
    schema = _SCHEMA.split("CREATE TABLE IF NOT EXISTS nodes")[0] + runs + _SCHEMA.split(runs)[1]
    schema = schema.split("CREATE TABLE IF NOT EXISTS preparations")[0]  # added with prepare()
    schema = schema.replace("    node_id INTEGER REFERENCES nodes(id),\n", "")
    schema = schema.replace("    calibration_s REAL,\n", "")
    if version == 1:
        added = [
            "planner_identity TEXT NOT NULL DEFAULT '{}'",
            "attempt INTEGER NOT NULL DEFAULT 0",
            "train_steps INTEGER",
            "train_time_s REAL",
            "weights_path TEXT NOT NULL DEFAULT ''",
            "moves TEXT NOT NULL DEFAULT '4'",
        ]
        for column in added:
            schema = schema.replace(f"    {column},\n", "")
        schema = schema.replace("planner_identity, seed, attempt)", "seed)")
    assert "node_id" not in schema and "nodes" not in schema
    return schema


@pytest.mark.parametrize("version", [1, 2])
def test_an_older_database_gains_node_records_and_keeps_its_results(tmp_path, version):
    from gridbench.leaderboard.load import load
    from gridbench.store import NODE_FIELDS, RunKey

    db = tmp_path / f"v{version}.sqlite"
    with sqlite3.connect(db) as conn:
        conn.executescript(_schema_before_nodes(version))
        conn.execute("INSERT INTO meta VALUES ('schema_version', ?)", (str(version),))
        conn.execute(
            "INSERT INTO runs (suite, suite_path, suite_hash, planner, planner_config, seed, "
            "scenarios, versions, git_commit, machine, started) VALUES ('s', 's.yaml', 'h', "
            """'astar', '{}', 0, 2, '{}', '', '{"node": "old-host", "cpus": 4}', 0)"""
        )
        conn.execute(
            "INSERT INTO results VALUES (1, 'id0', 0, 1, 'ok', '', 3, 3, 1.0, 0.001, 3, 0, 0, "
            "NULL, '{}', 0)"
        )
    # Read-only (the leaderboard), as it is: no node records; counted on the run's machine.
    with Store(db, readonly=True) as store:
        assert store.version == version
        (row,) = store.all_results(["scenario_id", *NODE_FIELDS])
        assert [row[f] for f in NODE_FIELDS] == [None] * 4
    results = load(db)[1]
    assert list(results["node"]) == ["old-host"] and list(results["cores"]) == [4]

    # Opened for writing: migrated to schema 3, the old result kept without a node record.
    record = {"node": "n1", "cpu": "Some CPU", "cores": 8, "calibration_s": 0.001}
    new = {
        "scenario_id": "id1", "scenario_index": 1, "success": True, "status": "ok",
        "reason": "", "optimal": 2, "path_length": 2, "accuracy": 1.0, "time_s": 0.002,
        "expansions": 2, "samples": 0, "steps": 0, "path": None, "info": {}, "node": record,
    }  # fmt: skip
    with Store(db) as store:
        assert store.version == 3
        run_id = store.open_run(RunKey("s", "s.yaml", "h", "astar", {}, 0, 2), {})
        assert store.add_results(run_id, [new, {**new, "scenario_id": "id2", "node": record}]) == 2
    with Store(db) as again:  # opening it twice migrates nothing twice
        rows = {r["scenario_id"]: r for r in again.all_results(["scenario_id", *NODE_FIELDS])}
    assert [rows["id0"][f] for f in NODE_FIELDS] == [None] * 4
    assert [rows["id1"][f] for f in NODE_FIELDS] == ["n1", "Some CPU", 8, 0.001]
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT value FROM meta").fetchone() == ("3",)
        assert conn.execute("SELECT COUNT(*) FROM nodes").fetchone() == (1,)
