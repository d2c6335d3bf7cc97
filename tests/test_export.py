"""``gridbench export --format ompl``: OMPL benchmark logs that the ompl wheel's own
``ompl_benchmark_statistics`` turns into a Planner Arena database holding gridbench's values."""

from __future__ import annotations

import importlib.util
import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import run_cli, write_suite

from gridbench.errors import GridbenchError
from gridbench.export import STATUSES, export
from gridbench.moves import path_cost
from gridbench.store import RunKey, Store

needs_ompl = pytest.mark.skipif(
    importlib.util.find_spec("ompl") is None,
    reason="ompl is not installed: its ompl_benchmark_statistics reads the logs",
)


def _arena(logs: list[Path], db: Path) -> sqlite3.Connection:
    """The Planner Arena database the ompl wheel's ``ompl_benchmark_statistics`` builds."""
    proc = subprocess.run(
        [sys.executable, "-m", "ompl.ompl_benchmark_statistics", *map(str, logs), "-d", str(db)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    conn = sqlite3.connect(db)
    conn.row_factory = sqlite3.Row
    return conn


def _gridbench(db: Path) -> tuple[list[dict], dict[int, list[dict]]]:
    with Store(db, readonly=True) as store:
        runs = store.runs()
        return runs, {int(r["id"]): store.results(int(r["id"])) for r in runs}


def _arena_runs(conn: sqlite3.Connection) -> dict[int, list[sqlite3.Row]]:
    """Planner Arena's runs by the gridbench run they come from (its plannerConfigs row's
    ``gridbench.run`` setting), in the order they were read."""
    configs = {}
    for row in conn.execute("SELECT id, settings FROM plannerConfigs"):
        (line,) = [s for s in row["settings"].split("\n;") if s.startswith("gridbench.run = ")]
        configs[row["id"]] = int(line.split(" = ")[1])
    out: dict[int, list[sqlite3.Row]] = {run: [] for run in configs.values()}
    query = (
        "SELECT runs.*, enums.description AS status_name FROM runs JOIN enums "
        "ON enums.name = 'status' AND enums.value = runs.status ORDER BY runs.id"
    )
    for row in conn.execute(query):
        out[configs[row["plannerid"]]].append(row)
    return out


@needs_ompl
@pytest.mark.slow
def test_a_real_run_exported_builds_a_planner_arena_database_of_its_values(tmp_path: Path):
    small = write_suite(
        tmp_path / "small.yaml",
        """
        name: small
        seed: 3
        count: 12
        map: {generator: random, size: 8, density: [0.1, 0.3]}
        scenario: {max_distance: 25}
        budget: {time_s: 1.0, max_steps: 25}
        """,
    )
    corners = write_suite(
        tmp_path / "corners.yaml",
        """
        name: corners
        seed: 1
        count: 8
        moves: octile
        map: {generator: random, size: 10, density: 0.2}
        budget: {time_s: 0.5}
        """,
    )
    db = tmp_path / "results.sqlite"
    common = ("--db", str(db), "--no-progress", "--in-process")
    for args in (
        (str(small), "--planners", "astar,bfs,ompl:RRTConnect"),
        (str(small), "--planners", "astar", "--rerun"),  # a second run of astar on small
        (str(corners), "--planners", "astar,ompl:RRTConnect"),
    ):
        proc = run_cli("run", *args, *common, timeout=180)
        assert proc.returncode == 0, proc.stderr
    out = tmp_path / "logs"
    proc = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    logs = sorted(out.glob("*.log"))
    assert len(logs) == 2
    for log in logs:
        assert b"\r" not in log.read_bytes()

    conn = _arena(logs, tmp_path / "arena.db")
    runs, results = _gridbench(db)
    experiments = conn.execute("SELECT * FROM experiments ORDER BY name").fetchall()
    assert [e["name"] for e in experiments] == ["corners", "small"]
    by_suite = {e["name"]: e for e in experiments}
    assert by_suite["small"]["moves"] == "4" and by_suite["corners"]["moves"] == "octile"
    assert by_suite["small"]["timelimit"] == 1.0 and by_suite["corners"]["timelimit"] == 0.5
    assert by_suite["small"]["map_generator"] == "random"
    assert by_suite["small"]["seed"] == "3"
    assert {e["suite_hash"] for e in experiments} == {r["suite_hash"] for r in runs}

    assert conn.execute("SELECT COUNT(*) FROM plannerConfigs").fetchone()[0] == len(runs)
    names = {r[0] for r in conn.execute("SELECT name FROM plannerConfigs")}
    assert {"astar (run 1)", "astar (run 4)", "bfs", "ompl:RRTConnect", "astar"} == names
    total = sum(len(rows) for rows in results.values())
    assert conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == total
    arena = _arena_runs(conn)
    assert set(arena) == set(results)
    moves = {int(r["id"]): r["moves"] for r in runs}
    for run_id, rows in results.items():
        got = arena[run_id]
        assert len(got) == len(rows)
        for mine, theirs in zip(rows, got, strict=True):
            assert theirs["time"] == mine["time_s"]
            assert theirs["solved"] == int(mine["success"])
            assert theirs["status_name"] == mine["status"]
            assert theirs["solution_steps"] == mine["path_length"]
            if moves[run_id] == "4":
                assert theirs["solution_length"] == mine["path_length"]
            else:
                assert theirs["solution_length"] == path_cost(mine["path"], "octile")
            assert theirs["optimal_length"] == mine["optimal"]
            assert theirs["accuracy"] == mine["accuracy"]
            assert theirs["expanded_nodes"] == mine["expansions"]
            assert theirs["graph_states"] == mine["samples"]
            assert theirs["rollout_steps"] == mine["steps"]
            simplified = mine["info"].get("simplified_length")
            assert theirs["simplified_ompl_solution_length"] == simplified
    simplified = [r["simplified_ompl_solution_length"] for rows in arena.values() for r in rows]
    assert any(value is not None for value in simplified)  # OMPL's, where it simplified
    # The script's summary view, one row per planner name and experiment: every run's name is
    # unique in its experiment ("astar (run 1)", "astar (run 4)").
    best = conn.execute("SELECT * FROM bestPlannerConfigsPerExperiment").fetchall()
    assert len(best) == len(runs)


def _store(db: Path, runs: list[tuple[RunKey, list[dict]]]) -> None:
    provenance = {"versions": {"gridbench": "0.1.0"}, "git_commit": "", "machine": {}}
    with Store(db) as store:
        for key, rows in runs:
            run_id = store.open_run(key, provenance, started=1000.0)
            store.add_results(run_id, rows)
            store.finish_run(run_id, at=1010.0)


def _result(index: int, status: str, **values) -> dict:
    row = {
        "scenario_id": f"s{index}",
        "scenario_index": index,
        "success": status == "ok",
        "status": status,
        "reason": "",
        "optimal": 4,
        "path_length": None,
        "accuracy": None,
        "time_s": None,
        "expansions": 0,
        "samples": 0,
        "steps": 0,
        "path": None,
        "info": {},
    }
    return row | values


@needs_ompl
def test_what_the_database_lacks_or_that_the_format_cannot_hold_still_parses(tmp_path: Path):
    """A suite file that is gone, names with spaces, a status of a later gridbench, missing
    values, a run without results: the logs still parse, with NULL where a value is unknown."""
    key = RunKey(
        "my suite", "gone/suite.yaml", "0123456789abcdef", "astar", {"w": 2, "tie": "a; b"}, 5, 3
    )
    empty = RunKey("my suite", "gone/suite.yaml", "0123456789abcdef", "bfs", {}, 5, 3)
    rows = [
        _result(0, "ok", path_length=4, accuracy=1.0, time_s=0.25, path=[[0, 0]] * 5),
        _result(1, "untrained"),
        _result(2, "a-later-status", time_s=1e-7),
    ]
    db = tmp_path / "r.sqlite"
    _store(db, [(key, rows), (empty, [])])
    (written,) = export(db, tmp_path / "logs")
    assert not written.suite_found and (written.runs, written.results) == (2, 3)
    assert written.name == "my_suite-0123456789abcdef.log"
    conn = _arena([tmp_path / "logs" / written.name], tmp_path / "arena.db")
    (experiment,) = conn.execute("SELECT * FROM experiments").fetchall()
    assert experiment["name"] == "my_suite" and experiment["timelimit"] is None
    assert experiment["totaltime"] >= 10.0 and experiment["runcount"] == -1
    enum = [r[0] for r in conn.execute("SELECT description FROM enums ORDER BY value")]
    assert enum == [*STATUSES, "a-later-status"]
    settings = conn.execute("SELECT settings FROM plannerConfigs WHERE name='astar'").fetchone()[0]
    assert "tie = a;b\n;w = 2\n;gridbench.run = 1\n;" in settings
    got = conn.execute("SELECT time, solved, solution_length, accuracy FROM runs ORDER BY id")
    assert [tuple(r) for r in got] == [
        (0.25, 1, 4.0, 1.0),
        (None, 0, None, None),
        (1e-7, 0, None, None),
    ]


def test_bad_input_is_one_clear_error(tmp_path: Path):
    db = tmp_path / "r.sqlite"
    _store(db, [(RunKey("s", "s.yaml", "00ff", "astar", {}, 0, 1), [_result(0, "ok")])])
    with pytest.raises(GridbenchError, match=r"unknown format 'omlp' \(known: ompl\); did you"):
        export(db, tmp_path / "a", "omlp")
    with pytest.raises(GridbenchError, match="no such results database"):
        export(tmp_path / "missing.sqlite", tmp_path / "a")
    (tmp_path / "junk.sqlite").write_text("not a database")
    with pytest.raises(GridbenchError, match="not a usable gridbench database"):
        export(tmp_path / "junk.sqlite", tmp_path / "a")
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "mine.txt").write_text("keep me")
    with pytest.raises(GridbenchError, match="already holds files"):
        export(db, busy)
    assert [p.name for p in busy.iterdir()] == ["mine.txt"]
    with pytest.raises(GridbenchError, match="not a folder"):
        export(db, busy / "mine.txt")
    with pytest.raises(GridbenchError, match="cannot create the folder"):
        export(db, busy / "mine.txt" / "logs")
    assert not (tmp_path / "a").exists()  # nothing created by a failed export
    # The same through the command line: test_cli.py.


def test_an_empty_database_is_an_error_not_an_empty_folder(tmp_path: Path):
    db = tmp_path / "r.sqlite"
    Store(db).close()
    with pytest.raises(GridbenchError, match="holds no runs"):
        export(db, tmp_path / "logs")
    assert not (tmp_path / "logs").exists()


def test_values_written_as_text_come_back_exactly():
    """17 significant digits: SQLite's own text-to-real conversion returns the same double
    (the shortest repr does not always, in SQLite 3.40)."""
    from gridbench.export import _real

    values = [0.1, 1 / 3, 2.0**-30, 5.742000212194398e-06, 123456.789e-9, 1e-7]
    conn = sqlite3.connect(":memory:")
    conn.execute("CREATE TABLE t (x REAL)")
    conn.executemany("INSERT INTO t VALUES (?)", [(_real(v),) for v in values])
    assert [r[0] for r in conn.execute("SELECT x FROM t")] == values
    assert json.dumps(_real(None)) == '""'
