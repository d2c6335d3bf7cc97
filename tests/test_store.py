"""The results store (``gridbench/store.py``): SQLite in WAL mode, the only module that knows
the schema.

- A new database gets the whole schema, in WAL mode; a run is found again by its identity
  (suite hash, planner, config, planner identity, seed, attempt) and nothing else.
- Results are committed as they arrive, each (run, scenario) once; a resume skips what is
  stored; ``drop_results``, ``finish_run``, ``forget`` and the preparations table.
- Older databases are migrated when opened for writing and read as they are read-only;
  read-only access writes nothing; foreign, newer or damaged files are refused, untouched.
- Faults: a busy database, a full disk, ``forget`` while a run writes, a read-only file system,
  two runs writing one database at once.
"""

from __future__ import annotations

import contextlib
import json
import math
import resource
import shutil
import signal
import sqlite3
import subprocess
from pathlib import Path

import pytest
from conftest import (
    ROOT,
    cli_command,
    cli_env,
    one_line_error,
    run_cli,
    wait_for_results,
    write_plugin,
    write_suite,
)

from gridbench.errors import GridbenchError
from gridbench.store import (
    NODE_FIELDS,
    PREPARATION_FIELDS,
    RESULT_FIELDS,
    SCHEMA_VERSION,
    RunKey,
    RunRemoved,
    Store,
    check_database,
    default_db,
)

PROVENANCE = {"versions": {"gridbench": "0.1.0"}, "git_commit": "abc", "machine": {"cpus": 2}}
NODE = {"node": "n1", "cpu": "Some CPU", "cores": 8, "calibration_s": 0.001}


def _key(**changes) -> RunKey:
    fields = {
        "suite": "small",
        "suite_path": "suites/small.yaml",
        "suite_hash": "00ff",
        "planner": "astar",
        "planner_config": {"w": 1, "tie": "h"},
        "seed": 3,
        "scenarios": 4,
        "planner_identity": {"version": "0.1.0"},
    }
    return RunKey(**{**fields, **changes})


def _result(index: int, status: str = "ok", **values) -> dict:
    row = {
        "scenario_id": f"s{index}",
        "scenario_index": index,
        "success": status == "ok",
        "status": status,
        "reason": "" if status == "ok" else f"why {index}",
        "optimal": 4,
        "path_length": 4 if status == "ok" else None,
        "accuracy": 1.0 if status == "ok" else None,
        "time_s": 0.001 * (index + 1),
        "expansions": 10 + index,
        "samples": 0,
        "steps": 0,
        "path": [[0, 0], [0, 1], [1, 1], [2, 1], [2, 2]] if status == "ok" else None,
        "info": {"k": index},
    }
    return row | values


def _query(db: Path, sql: str, *args) -> list[tuple]:
    """``sql`` on its own connection to ``db``, committed."""
    with contextlib.closing(sqlite3.connect(db)) as conn:
        rows = conn.execute(sql, args).fetchall()
        conn.commit()
        return rows


# --- schema, WAL ------------------------------------------------------------------------------


def test_a_new_database_has_the_schema_in_wal_mode(tmp_path):
    db = tmp_path / "r.sqlite"
    with Store(db) as store:
        assert store.version == SCHEMA_VERSION == 3
        assert store.runs() == [] and store.all_results() == [] and store.preparations() == []
        assert store.training_curves() == []
    tables = {r[0] for r in _query(db, "SELECT name FROM sqlite_master WHERE type='table'")}
    assert tables == {"meta", "nodes", "runs", "results", "preparations"}
    assert _query(db, "SELECT key, value FROM meta") == [("schema_version", "3")]
    assert _query(db, "PRAGMA journal_mode") == [("wal",)]
    with Store(db) as again:  # opening it again changes nothing
        assert again.version == 3
    assert _query(db, "SELECT COUNT(*) FROM meta") == [(1,)]


def test_a_missing_folder_or_a_non_database_is_refused(tmp_path):
    with pytest.raises(GridbenchError, match="the database's folder does not exist"):
        Store(tmp_path / "nowhere" / "r.sqlite")
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"not SQLite at all\n" * 100)
    before = junk.read_bytes()
    with pytest.raises(GridbenchError, match="junk.sqlite: not a usable gridbench database"):
        Store(junk)
    assert junk.read_bytes() == before
    empty = tmp_path / "empty.sqlite"
    empty.touch()
    check_database(empty)  # an empty file is a new database
    with Store(empty) as store:
        assert store.version == 3


def test_default_db_is_results_sqlite_or_the_environment(monkeypatch):
    monkeypatch.delenv("GRIDBENCH_DB", raising=False)
    assert default_db() == "results.sqlite"
    monkeypatch.setenv("GRIDBENCH_DB", "/data/mine.sqlite")
    assert default_db() == "/data/mine.sqlite"


# --- runs keyed by identity -------------------------------------------------------------------


def test_a_run_is_found_again_by_its_identity_and_nothing_else(tmp_path):
    with Store(tmp_path / "r.sqlite") as store:
        first = store.open_run(_key(), PROVENANCE, started=100.0)
        assert store.open_run(_key(), PROVENANCE) == first
        # The config's key order is not part of it.
        assert store.open_run(_key(planner_config={"tie": "h", "w": 1}), PROVENANCE) == first
        # What is stored with a run but not part of its identity.
        for same in (
            _key(suite="renamed"),
            _key(suite_path="elsewhere.yaml"),
            _key(scenarios=99),
            _key(train_steps=5, train_time_s=1.0, weights_path="w.pt"),
            _key(moves="octile"),
        ):
            assert store.open_run(same, PROVENANCE) == first
        # Each part of the identity makes a run of its own.
        others = [
            _key(suite_hash="11ee"),
            _key(planner="bfs"),
            _key(planner_config={"w": 2, "tie": "h"}),
            _key(planner_identity={"version": "0.2.0"}),
            _key(planner_identity={"version": "0.1.0", "weights": "d1g3st"}),
            _key(seed=4),
        ]
        ids = [store.open_run(key, PROVENANCE) for key in others]
        assert len({first, *ids}) == 7
        assert [store.open_run(key, PROVENANCE) for key in others] == ids
        (row,) = [r for r in store.runs() if r["id"] == first]
    assert row["started"] == 100.0 and row["finished"] is None and row["attempt"] == 0
    assert json.loads(row["versions"]) == {"gridbench": "0.1.0"} and row["git_commit"] == "abc"
    assert json.loads(row["machine"]) == {"cpus": 2}
    assert json.loads(row["planner_config"]) == {"tie": "h", "w": 1}
    assert json.loads(row["planner_identity"]) == {"version": "0.1.0"}
    assert (row["suite"], row["scenarios"], row["moves"]) == ("small", 4, "4")  # the first's


def test_rerun_opens_the_next_attempt_and_later_runs_find_it(tmp_path):
    with Store(tmp_path / "r.sqlite") as store:
        first = store.open_run(_key(), PROVENANCE)
        store.add_results(first, [_result(0)])
        second = store.open_run(_key(), PROVENANCE, rerun=True)
        third = store.open_run(_key(), PROVENANCE, rerun=True)
        assert len({first, second, third}) == 3
        assert store.open_run(_key(), PROVENANCE) == third  # the latest attempt
        assert [r["attempt"] for r in store.runs()] == [0, 1, 2]
        assert store.done_ids(third) == set() and store.done_ids(first) == {"s0"}


def test_the_training_record_is_stored_with_the_run(tmp_path):
    key = _key(train_steps=1000, train_time_s=12.5, weights_path="/w/dqn.pt", moves="moore")
    with Store(tmp_path / "r.sqlite") as store:
        run_id = store.open_run(key, PROVENANCE)
        (row,) = store.runs()
    assert row["id"] == run_id
    assert (row["train_steps"], row["train_time_s"], row["weights_path"], row["moves"]) == (
        1000,
        12.5,
        "/w/dqn.pt",
        "moore",
    )


def test_matching_runs_by_planner_glob_suite_and_config(tmp_path):
    with Store(tmp_path / "r.sqlite") as store:
        a = store.open_run(_key(planner="ompl:RRT"), PROVENANCE)
        b = store.open_run(_key(planner="ompl:PRM", suite_hash="11ee", suite="other"), PROVENANCE)
        c = store.open_run(_key(planner="astar", planner_config={}), PROVENANCE)
        store.add_results(a, [_result(0), _result(1)])

        def ids(**query) -> list[int]:
            return [r["id"] for r in store.matching_runs(**query)]

        assert ids() == [a, b, c]
        assert ids(planner="ompl:*") == [a, b]
        assert ids(suite="small") == [a, c] and ids(suite="11ee") == [b]
        assert ids(config={}) == [c] and ids(config={"tie": "h", "w": 1}) == [a, b]
        assert ids(planner="ompl:*", suite="other") == [b]
        assert ids(planner="bfs") == []
        assert [r["results"] for r in store.matching_runs(planner="ompl:*")] == [2, 0]


# --- results ------------------------------------------------------------------------------------


def test_results_are_committed_as_they_arrive(tmp_path):
    """Another connection (another process: the leaderboard, a second run) sees each batch as
    soon as ``add_results`` returns, while this store stays open."""
    db = tmp_path / "r.sqlite"
    with Store(db) as store:
        run_id = store.open_run(_key(), PROVENANCE)
        assert store.add_results(run_id, [_result(0), _result(1)]) == 2
        assert _query(db, "SELECT COUNT(*) FROM results") == [(2,)]
        with Store(db, readonly=True) as reader:
            assert reader.stored(run_id) == 2
        assert store.add_results(run_id, [_result(2)]) == 1
        assert _query(db, "SELECT scenario_id FROM results ORDER BY rowid") == [
            ("s0",),
            ("s1",),
            ("s2",),
        ]
        assert store.add_results(run_id, []) == 0


def test_each_scenario_is_stored_once_and_the_first_result_kept(tmp_path):
    with Store(tmp_path / "r.sqlite") as store:
        run_id = store.open_run(_key(), PROVENANCE)
        other = store.open_run(_key(seed=9), PROVENANCE)
        assert store.add_results(run_id, [_result(0), _result(1)]) == 2
        # A batch that repeats one stored and one within itself: only the new one counts.
        again = [_result(1, "error"), _result(2), _result(2, "timeout")]
        assert store.add_results(run_id, again) == 1
        assert store.add_results(other, [_result(1)]) == 1  # another run's s1 is its own
        rows = store.results(run_id)
        assert [(r["scenario_id"], r["status"]) for r in rows] == [
            ("s0", "ok"),
            ("s1", "ok"),
            ("s2", "ok"),
        ]
        assert store.done_ids(run_id) == {"s0", "s1", "s2"} and store.stored(run_id) == 3
        assert store.stored(other) == 1


def test_results_come_back_as_they_were_stored(tmp_path):
    rows = [_result(2, "no-path"), _result(0), _result(1, info={"nested": {"a": [1, 2]}})]
    with Store(tmp_path / "r.sqlite") as store:
        run_id = store.open_run(_key(), PROVENANCE)
        store.add_results(run_id, rows)
        got = store.results(run_id)
        raw = store.all_results()
        some = store.all_results(["scenario_id", "status"])
        with pytest.raises(ValueError, match="unknown result columns"):
            store.all_results(["scenario_id", "password"])
    # In scenario order, path and info parsed, success a bool.
    assert [r["scenario_index"] for r in got] == [0, 1, 2]
    for mine, back in zip(sorted(rows, key=lambda r: r["scenario_index"]), got, strict=True):
        assert {f: back[f] for f in RESULT_FIELDS} == mine
        assert back["run_id"] == run_id and back["created"] > 0
    assert isinstance(got[0]["success"], bool)
    # all_results: as stored (JSON text, 0/1), with the node record's fields.
    assert raw[0]["path"] == json.dumps(rows[1]["path"]) and raw[0]["success"] == 1
    assert raw[2]["path"] is None and raw[1]["info"] == '{"nested": {"a": [1, 2]}}'
    assert set(raw[0]) == {"run_id", *RESULT_FIELDS, "created", *NODE_FIELDS}
    assert [set(r) for r in some] == [{"run_id", "scenario_id", "status"}] * 3


def test_node_records_are_stored_once_per_node(tmp_path):
    db = tmp_path / "r.sqlite"
    other = {**NODE, "node": "n2"}
    with Store(db) as store:
        run_id = store.open_run(_key(), PROVENANCE)
        store.add_results(
            run_id,
            [
                _result(0, node=NODE),
                _result(1, node={**NODE, "calibration_s": 0.002}),
                _result(2, node=other),
                _result(3, node={}),  # nothing reported it (a Ray task lost with its node)
                _result(4, node={**NODE, "calibration_s": math.nan}),
            ],
        )
        store.add_results(run_id, [_result(5, node=NODE)])  # a later batch, the same node
        rows = {r["scenario_id"]: r for r in store.all_results(["scenario_id", *NODE_FIELDS])}
    assert _query(db, "SELECT name, cpu, cores FROM nodes ORDER BY id") == [
        ("n1", "Some CPU", 8),
        ("n2", "Some CPU", 8),
    ]
    assert [rows["s0"][f] for f in NODE_FIELDS] == ["n1", "Some CPU", 8, 0.001]
    assert rows["s1"]["calibration_s"] == 0.002 and rows["s2"]["node"] == "n2"
    assert [rows["s3"][f] for f in NODE_FIELDS] == [None] * 4
    assert rows["s4"]["node"] == "n1" and rows["s4"]["calibration_s"] is None  # not finite
    assert rows["s5"]["node"] == "n1"


def test_failed_results_drop_results_and_finish_run(tmp_path):
    with Store(tmp_path / "r.sqlite") as store:
        run_id = store.open_run(_key(), PROVENANCE)
        store.add_results(
            run_id,
            [
                _result(0),
                _result(1, "timeout", info={"stopped_by_limit": {"grace_s": 1.0}}),
                _result(2, "memory", info={"stopped_by_limit": {"memory_mb": 10}}),
                _result(3, "crash"),
            ],
        )
        store.finish_run(run_id, at=2000.0)
        assert store.runs()[0]["finished"] == 2000.0
        failed = store.failed_results(run_id, ["timeout", "memory"])
        assert failed == [
            {"scenario_id": "s1", "info": {"stopped_by_limit": {"grace_s": 1.0}}},
            {"scenario_id": "s2", "info": {"stopped_by_limit": {"memory_mb": 10}}},
        ]
        assert store.drop_results(run_id, []) == 0
        assert store.runs()[0]["finished"] == 2000.0
        # Dropped to be planned again: the run is no longer finished.
        assert store.drop_results(run_id, ["s1", "s2", "s-unknown"]) == 2
        assert store.done_ids(run_id) == {"s0", "s3"}
        assert store.runs()[0]["finished"] is None
        store.finish_run(run_id)
        assert store.runs()[0]["finished"] > 2000.0


def test_a_resumed_run_plans_only_what_is_not_stored(tmp_path, small_suite):
    """``run_suite`` on the same store: the run is found again, the scenarios stored skipped,
    those dropped planned again, and the run finished once all are in."""
    from gridbench.runner import run_suite
    from gridbench.suite import load_suite

    suite = load_suite(small_suite)
    with Store(tmp_path / "r.sqlite") as store:
        (first,) = run_suite(suite, ["astar"], store, isolate=False, progress=False)
        assert (first.new, first.skipped) == (40, 0)
        kept = store.results(first.run_id)
        dropped = sorted(store.done_ids(first.run_id))[:7]
        store.drop_results(first.run_id, dropped)
        (again,) = run_suite(suite, ["astar"], store, isolate=False, progress=False)
        assert again.run_id == first.run_id and (again.new, again.skipped) == (7, 33)
        assert store.runs()[0]["finished"] is not None
        back = store.results(first.run_id)
    assert [(r["scenario_id"], r["path"]) for r in back] == [
        (r["scenario_id"], r["path"]) for r in kept
    ]


# --- forget -------------------------------------------------------------------------------------


def test_forget_removes_those_runs_with_their_results_and_preparations_only(tmp_path):
    with Store(tmp_path / "r.sqlite") as store:
        gone = store.open_run(_key(), PROVENANCE)
        also = store.open_run(_key(seed=5), PROVENANCE)
        kept = store.open_run(_key(planner="bfs"), PROVENANCE)
        for run_id in (gone, also, kept):
            store.add_results(run_id, [_result(0), _result(1)])
            store.add_preparations(run_id, [{"map_id": "m1", "prepare_s": 0.1, "node": NODE}])
        assert store.forget([]) == 0
        assert store.forget([gone, also, 999]) == 2
        assert [r["id"] for r in store.runs()] == [kept]
        assert {r["run_id"] for r in store.all_results()} == {kept}
        assert {p["run_id"] for p in store.preparations()} == {kept}
        # The same identity again is a new run, with nothing stored.
        new = store.open_run(_key(), PROVENANCE)
        assert new not in (gone, also, kept) and store.done_ids(new) == set()


def test_a_run_forgotten_while_it_writes_stops_with_one_line(tmp_path):
    db = tmp_path / "r.sqlite"
    with Store(db) as writer, Store(db) as other:
        run_id = writer.open_run(_key(), PROVENANCE)
        writer.add_results(run_id, [_result(0)])
        writer.add_preparations(run_id, [{"map_id": "m1", "node": NODE}])
        assert other.forget([run_id]) == 1
        with pytest.raises(RunRemoved, match=f"run {run_id} was removed from the database"):
            writer.add_results(run_id, [_result(1)])
        with pytest.raises(RunRemoved, match="gridbench forget"):
            writer.add_preparations(run_id, [{"map_id": "m2", "node": NODE}])
    assert _query(db, "SELECT COUNT(*) FROM results") == [(0,)]


# --- preparations -------------------------------------------------------------------------------


def test_preparations_are_stored_once_per_run_map_and_node(tmp_path):
    record = {"prepare_s": 0.25, "index_bytes": 4096, "peak_bytes": 10_000, "node": NODE}
    with Store(tmp_path / "r.sqlite") as store:
        run_id = store.open_run(_key(), PROVENANCE)
        other = store.open_run(_key(seed=1), PROVENANCE)
        assert store.add_preparations(run_id, []) == 0
        assert store.add_preparations(run_id, [{"map_id": "m1", **record}]) == 1
        # The same map on the same node again (a resume): the first is kept.
        assert store.add_preparations(run_id, [{"map_id": "m1", **record, "prepare_s": 9}]) == 0
        fresh = [
            {"map_id": "m1", **record, "node": {**NODE, "node": "n2"}},  # another node
            {"map_id": "m2", **record, "status": "error", "reason": "prepare() failed: X"},
        ]
        assert store.add_preparations(run_id, fresh) == 2
        assert store.add_preparations(other, [{"map_id": "m1", **record}]) == 1
        rows = store.preparations()
    assert [set(r) for r in rows] == [set(PREPARATION_FIELDS)] * 4
    assert [(r["run_id"], r["map_id"], r["node"]) for r in rows] == [
        (run_id, "m1", "n1"),
        (run_id, "m1", "n2"),
        (run_id, "m2", "n1"),
        (other, "m1", "n1"),
    ]
    first = rows[0]
    assert (first["prepare_s"], first["index_bytes"], first["peak_bytes"]) == (0.25, 4096, 10_000)
    assert (first["cpu"], first["cores"], first["status"], first["reason"]) == (
        "Some CPU",
        8,
        "",
        "",
    )
    assert (rows[2]["status"], rows[2]["reason"]) == ("error", "prepare() failed: X")


def test_a_preparations_odd_values_are_stored_as_unknown(tmp_path):
    """Whatever a planner's prepare() returned: sizes that are not non-negative integers and
    times that are not finite are stored as NULL; long ids and reasons are cut."""
    odd = [
        {"map_id": "a", "prepare_s": math.inf, "index_bytes": -1, "peak_bytes": True},
        {"map_id": "b", "prepare_s": "fast", "index_bytes": 2.5, "peak_bytes": 2**64},
        {"map_id": "x" * 100, "reason": "r" * 1000, "status": "s" * 100},
        {"index_bytes": 7},  # no map id, no node
    ]
    with Store(tmp_path / "r.sqlite") as store:
        run_id = store.open_run(_key(), PROVENANCE)
        assert store.add_preparations(run_id, odd) == 4
        rows = {r["map_id"]: r for r in store.preparations()}
    for map_id in ("a", "b"):
        assert [rows[map_id][f] for f in ("prepare_s", "index_bytes", "peak_bytes")] == [None] * 3
    (long_id,) = [m for m in rows if m.startswith("x")]
    assert len(long_id) == 64
    assert len(rows[long_id]["reason"]) == 500 and len(rows[long_id]["status"]) == 32
    assert rows[""]["index_bytes"] == 7 and rows[""]["node"] is None


# --- older databases, read-only access --------------------------------------------------------


def _schema_v1() -> str:
    """The store's schema at version 1: no nodes or preparations, no node records, no run
    identity, attempt or training record."""
    from gridbench.store import _SCHEMA

    runs = "CREATE TABLE IF NOT EXISTS runs"
    schema = _SCHEMA.split("CREATE TABLE IF NOT EXISTS nodes")[0] + runs + _SCHEMA.split(runs)[1]
    schema = schema.split("CREATE TABLE IF NOT EXISTS preparations")[0]
    for column in (
        "node_id INTEGER REFERENCES nodes(id)",
        "calibration_s REAL",
        "planner_identity TEXT NOT NULL DEFAULT '{}'",
        "attempt INTEGER NOT NULL DEFAULT 0",
        "train_steps INTEGER",
        "train_time_s REAL",
        "weights_path TEXT NOT NULL DEFAULT ''",
        "moves TEXT NOT NULL DEFAULT '4'",
    ):
        assert f"    {column},\n" in schema, column
        schema = schema.replace(f"    {column},\n", "")
    return schema.replace("planner_identity, seed, attempt)", "seed)")


@pytest.fixture
def v1_db(tmp_path) -> Path:
    """A schema 1 database with one run of astar and two of its results."""
    db = tmp_path / "v1.sqlite"
    with contextlib.closing(sqlite3.connect(db)) as conn:
        conn.executescript(_schema_v1())
        conn.execute("INSERT INTO meta VALUES ('schema_version', '1')")
        conn.execute(
            "INSERT INTO runs (suite, suite_path, suite_hash, planner, planner_config, seed, "
            "scenarios, versions, git_commit, machine, started) VALUES ('small', 's.yaml', "
            "'00ff', 'astar', '{}', 3, 4, '{}', '', '{}', 50)"
        )
        for i in range(2):
            conn.execute(
                "INSERT INTO results VALUES (1, ?, ?, 1, 'ok', '', 4, 4, 1.0, 0.001, 3, 0, 0, "
                "NULL, '{}', 60)",
                (f"s{i}", i),
            )
        conn.commit()
    return db


def test_read_only_an_older_database_is_read_as_it_is(v1_db):
    before = v1_db.read_bytes()
    with Store(v1_db, readonly=True) as store:
        assert store.version == 1
        (run,) = store.runs()
        assert "planner_identity" not in run and "moves" not in run
        assert [r["scenario_id"] for r in store.results(1)] == ["s0", "s1"]
        assert store.preparations() == [] and store.training_curves() == []
        with pytest.raises(GridbenchError, match="cannot write the results database"):
            store.open_run(_key(), PROVENANCE)
    assert v1_db.read_bytes() == before
    assert _query(v1_db, "SELECT value FROM meta") == [("1",)]


def test_opened_for_writing_an_older_database_is_migrated_and_keeps_its_results(v1_db):
    with Store(v1_db) as store:
        assert store.version == 3
        (run,) = store.runs()
        # What made the old results is unknown: an empty identity, attempt 0, moves 4.
        assert (run["planner_identity"], run["attempt"], run["moves"]) == ("{}", 0, "4")
        assert store.open_run(_key(planner_config={}, planner_identity={}), PROVENANCE) == 1
        # The same planner with a known identity plans again, into a run of its own.
        new = store.open_run(_key(planner_config={}), PROVENANCE)
        assert new == 2
        assert store.add_results(1, [_result(2, node=NODE)]) == 1  # the old run takes more
        store.add_preparations(1, [{"map_id": "m", "node": NODE}])
        assert [r["scenario_id"] for r in store.results(1)] == ["s0", "s1", "s2"]
    assert _query(v1_db, "SELECT value FROM meta") == [("3",)]
    # The rebuilt runs table left no foreign key pointing at a table that is gone.
    assert _query(v1_db, "PRAGMA foreign_key_check") == []
    assert _query(v1_db, "PRAGMA integrity_check") == [("ok",)]
    schema = _query(v1_db, "SELECT sql FROM sqlite_master WHERE name = 'results'")[0][0]
    assert "REFERENCES runs(id)" in schema and "runs_v2" not in schema


def test_read_only_access_of_a_missing_file_creates_nothing(tmp_path):
    db = tmp_path / "missing.sqlite"
    with pytest.raises(GridbenchError, match="missing.sqlite: no such results database"):
        Store(db, readonly=True)
    assert list(tmp_path.iterdir()) == []


def test_a_reader_reads_while_a_writer_holds_the_database(tmp_path):
    """WAL: the leaderboard reads a database that a run is writing, seeing what is committed."""
    db = tmp_path / "r.sqlite"
    with Store(db) as store:
        run_id = store.open_run(_key(), PROVENANCE)
        store.add_results(run_id, [_result(0)])
    writer = sqlite3.connect(db, isolation_level=None)
    try:
        writer.execute("BEGIN IMMEDIATE")
        writer.execute("UPDATE runs SET planner = 'changed'")
        with Store(db, readonly=True) as reader:
            assert [r["planner"] for r in reader.runs()] == ["astar"]
            assert reader.stored(run_id) == 1
        writer.execute("COMMIT")
    finally:
        writer.close()


def test_a_busy_database_is_one_line(tmp_path):
    db = tmp_path / "r.sqlite"
    Store(db).close()
    writer = sqlite3.connect(db, isolation_level=None)
    try:
        writer.execute("BEGIN IMMEDIATE")
        with pytest.raises(GridbenchError, match="the results database is busy or locked"):
            Store(db, timeout_s=0.1)
    finally:
        writer.close()


def test_a_busy_database_error_names_the_file(tmp_path):
    db = tmp_path / "r.sqlite"
    Store(db).close()
    writer = sqlite3.connect(db, isolation_level=None)
    try:
        writer.execute("BEGIN IMMEDIATE")
        with pytest.raises(GridbenchError, match="r.sqlite"):
            Store(db, timeout_s=0.1)
    finally:
        writer.close()


# --- foreign and damaged databases --------------------------------------------------------------


@pytest.fixture
def suite(tmp_path: Path) -> Path:
    return write_suite(
        tmp_path / "tiny.yaml",
        """
        name: tiny
        seed: 1
        count: 20
        map: {generator: random, size: 5, density: 0.2}
        budget: {time_s: 1.0, max_steps: 15}
        """,
    )


FOREIGN = {
    "own-runs-table": "CREATE TABLE runs (id INTEGER PRIMARY KEY, name TEXT);"
    "INSERT INTO runs VALUES (1, 'mine');",
    "other-tables": "CREATE TABLE photos (path TEXT); CREATE TABLE tags (tag TEXT);",
    "schema-abc": "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);"
    "INSERT INTO meta VALUES ('schema_version', 'abc');",
    "schema-newer": "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);"
    "INSERT INTO meta VALUES ('schema_version', '99');",
    "schema-float": "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);"
    "INSERT INTO meta VALUES ('schema_version', '2.0');",
    "meta-but-other-runs": "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);"
    "INSERT INTO meta VALUES ('schema_version', '2'); CREATE TABLE runs (id, name);",
}
NEEDLES = {
    "own-runs-table": "not a gridbench results database",
    "other-tables": "photos, tags",
    "schema-abc": "schema_version 'abc'",
    "schema-newer": "newer gridbench",
    "schema-float": "schema_version '2.0'",
    "meta-but-other-runs": "table runs lacks",
}


def _foreign(db: Path, kind: str) -> None:
    with contextlib.closing(sqlite3.connect(db)) as conn:
        conn.executescript(FOREIGN[kind])


@pytest.mark.parametrize("kind", sorted(FOREIGN))
def test_a_foreign_database_is_refused_through_the_api_untouched(tmp_path, kind):
    db = tmp_path / "foreign.sqlite"
    _foreign(db, kind)
    before = db.read_bytes()
    for readonly in (False, True):
        with pytest.raises(GridbenchError, match=NEEDLES[kind].replace("(", r"\(")):
            Store(db, readonly=readonly)
    with pytest.raises(GridbenchError, match=str(db)):
        check_database(db)
    assert db.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["foreign.sqlite"]


@pytest.mark.parametrize("kind", sorted(FOREIGN))
def test_a_foreign_database_is_refused_before_anything_is_written(tmp_path, suite, kind):
    db = tmp_path / "foreign.sqlite"
    with sqlite3.connect(db) as conn:
        conn.executescript(FOREIGN[kind])
    conn.close()
    before = db.read_bytes()
    commands = [
        ["run", str(suite), "--planners", "astar", "--db", str(db), "--no-progress"],
        ["leaderboard", "--db", str(db), "--out", str(tmp_path / "board")],
        ["forget", "--db", str(db), "--planner", "astar", "--yes"],
    ]
    for argv in commands:
        proc = run_cli(*argv, timeout=120)
        one_line_error(proc, str(db), NEEDLES[kind])
        assert db.read_bytes() == before, argv
    # Nothing beside it either: no WAL or shared-memory files, no leaderboard.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreign.sqlite", "tiny.yaml"]


def test_a_file_that_is_not_a_database_is_refused_and_left_alone(tmp_path, small_suite):
    db = tmp_path / "notes.txt"
    db.write_text("my precious notes\n" * 100)
    before = db.read_bytes()
    proc = run_cli("run", str(small_suite), "--planners", "astar", "--db", str(db))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert str(db) in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert db.read_bytes() == before


def test_check_values_names_the_table_column_and_row_of_a_wrong_typed_value(tmp_path):
    db = tmp_path / "r.sqlite"
    with Store(db) as store:
        good = store.open_run(_key(), PROVENANCE)
        bad = store.open_run(_key(seed=4), PROVENANCE)
        store.add_results(good, [_result(0)])
        store.add_results(bad, [_result(0), _result(1)])
        store.check_values()
    _query(db, "UPDATE results SET time_s = 'fast' WHERE run_id = ? AND scenario_id = 's1'", bad)
    with Store(db) as store:
        store.check_values(good)  # only that run's row and results are looked at
        with pytest.raises(GridbenchError) as caught:
            store.check_values(bad)
        with pytest.raises(GridbenchError, match="table results, column time_s"):
            store.check_values()
    message = str(caught.value)
    assert message.startswith(f"{db}: damaged database: table results, column time_s, row rowid")
    assert "holds str 'fast', not a number" in message and "gridbench forget" in message


# --- faults through the CLI ---------------------------------------------------------------------

PLUGIN = """
import time


class Slow:
    '''Answers as A* does after ``sleep_s``.'''

    def __init__(self, sleep_s):
        from planners.astar import make

        self.inner = make()
        self.sleep_s = sleep_s

    def plan(self, problem, budget, rng):
        time.sleep(self.sleep_s)
        return self.inner.plan(problem, budget, rng)


def slow(**config):
    return Slow(0.02)


def quick(**config):
    return Slow(0.004)
"""


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    site = write_plugin(
        tmp_path / "site", "storeplug", {"slow-x": "storeplug:slow", "quick-x": "storeplug:quick"},
        PLUGIN,
    )  # fmt: skip
    return cli_env(site)


def _suite(tmp_path: Path, count: int, name: str = "faults", seed: int = 4) -> Path:
    return write_suite(
        tmp_path / f"{name}{count}.yaml",
        f"""
        name: {name}
        seed: {seed}
        count: {count}
        map: {{generator: random, size: 8, density: 0.2}}
        budget: {{time_s: 5.0, max_steps: 40}}
        """,
    )


def _stored_db(tmp_path: Path, count: int = 12, planner: str = "astar") -> Path:
    db = tmp_path / "r.sqlite"
    suite = _suite(tmp_path, count)
    proc = run_cli("run", str(suite), "--planners", planner, "--db", str(db), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    # The last writer closing removes the WAL and shared-memory files: a clean database.
    sqlite3.connect(db).close()
    return db


def _no_traceback(proc: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in proc.stderr, proc.stderr


def _limited(max_bytes: int):
    """A ``preexec_fn``: files this process writes may grow to ``max_bytes`` (``ulimit -f``);
    Python ignores SIGXFSZ, so a write past it fails with EFBIG."""

    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, max_bytes))

    return apply


def test_two_runs_on_one_database_do_not_corrupt_it(tmp_path, env):
    suite = _suite(tmp_path, 150, seed=9)
    db = tmp_path / "shared.sqlite"
    args = cli_command(
        "run", str(suite), "--planners", "quick-x,astar", "--db", str(db), "--no-progress"
    )
    children = [
        subprocess.Popen(
            args,
            env=env,
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    for child in children:
        _, err = child.communicate(timeout=120)
        assert child.returncode == 0, err
    with sqlite3.connect(db) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 2
        total, distinct = conn.execute(
            "SELECT COUNT(*), COUNT(DISTINCT run_id || scenario_id) FROM results"
        ).fetchone()
    assert total == distinct == 300


def test_forget_while_a_run_writes_stops_the_run_with_one_line(tmp_path, env):
    suite, db = _suite(tmp_path, 200), tmp_path / "r.sqlite"
    args = cli_command("run", str(suite), "--planners", "slow-x", "--db", str(db), "--no-progress")
    run = subprocess.Popen(args, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        wait_for_results(db, at_least=10)
        forget = run_cli("forget", "--planner", "slow-x", "--db", str(db), "--yes", env=env)
        assert forget.returncode == 0, forget.stderr
        _, err = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    proc = subprocess.CompletedProcess(args, run.returncode, "", err.decode())
    line = one_line_error(proc, "was removed", "gridbench forget", "rerun")
    assert "FOREIGN KEY" not in line
    assert _query(db, "SELECT COUNT(*) FROM runs") == [(0,)]
    assert _query(db, "SELECT COUNT(*) FROM results") == [(0,)]


@pytest.mark.slow
def test_a_full_disk_during_a_run_is_one_line_and_loses_nothing(tmp_path):
    db = _stored_db(tmp_path, count=12)
    before = _query(db, "SELECT * FROM results ORDER BY rowid")
    big = _suite(tmp_path, 600, name="bigger")
    limit = db.stat().st_size + 24 * 1024
    proc = subprocess.run(
        cli_command("run", str(big), "--planners", "astar", "--db", str(db), "--no-progress"),
        capture_output=True,
        text=True,
        env=cli_env(),
        cwd=ROOT,
        timeout=300,
        preexec_fn=_limited(limit),
    )
    one_line_error(proc, "cannot write the results database", "rerun to resume")
    assert _query(db, "PRAGMA integrity_check") == [("ok",)]
    run_ids = {r[0] for r in before}
    kept = _query(
        db,
        f"SELECT * FROM results WHERE run_id IN ({','.join('?' * len(run_ids))}) ORDER BY rowid",
        *run_ids,
    )
    assert kept == before
    # With room again, the rerun resumes the bigger run to its end.
    again = run_cli("run", str(big), "--planners", "astar", "--db", str(db), "--no-progress")
    assert again.returncode == 0, again.stderr
    assert _query(db, "SELECT COUNT(*) FROM results") == [(612,)]


@pytest.fixture
def readonly_copy(tmp_path: Path):
    """A read-only bind mount of a folder holding a clean database (WAL mode, no -shm)."""
    db = _stored_db(tmp_path)
    assert not Path(f"{db}-shm").exists()
    source, view = tmp_path / "src", tmp_path / "ro"
    source.mkdir()
    view.mkdir()
    shutil.move(db, source / db.name)
    mounted = subprocess.run(["mount", "--bind", str(source), str(view)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot bind-mount here: {mounted.stderr.decode().strip()}")
    try:
        ro = subprocess.run(
            ["mount", "-o", "remount,bind,ro", str(view)], capture_output=True, text=True
        )
        if ro.returncode != 0:
            pytest.skip(f"cannot remount read-only here: {ro.stderr.strip()}")
        yield view / db.name
    finally:
        subprocess.run(["umount", str(view)], check=False)


def test_a_database_on_a_read_only_file_system_is_read(readonly_copy, tmp_path):
    db = readonly_copy
    board = run_cli("leaderboard", "--db", str(db), "--out", str(tmp_path / "board"))
    assert board.returncode == 0, board.stderr
    assert (tmp_path / "board").is_dir()
    logs = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(tmp_path / "logs"))
    assert logs.returncode == 0, logs.stderr
    assert "12 results" in logs.stdout


DAMAGE = [
    ("runs", "seed", "abc", "id"),
    ("runs", "started", "yesterday", "id"),
    ("runs", "planner_config", "{not json", "id"),
    ("results", "time_s", "fast", "rowid"),
    ("results", "path", "[[0, 0], [0,", "rowid"),
    ("results", "info", "not json", "rowid"),
    ("results", "created", 1e300, "rowid"),
]


def _damage(db: Path, table: str, column: str, value, key: str) -> None:
    with contextlib.closing(sqlite3.connect(db)) as conn:
        first = conn.execute(f"SELECT {key} FROM {table} ORDER BY {key} LIMIT 1").fetchone()[0]
        conn.execute(f"UPDATE {table} SET {column} = ? WHERE {key} = ?", (value, first))
        conn.commit()


@pytest.mark.parametrize(("table", "column", "value", "key"), DAMAGE)
@pytest.mark.slow
def test_a_wrong_typed_value_is_one_line_naming_table_column_and_row(
    tmp_path, table, column, value, key
):
    db = _stored_db(tmp_path)
    _damage(db, table, column, value, key)
    needles = (f"table {table}", f"column {column}")
    board = run_cli("leaderboard", "--db", str(db), "--out", str(tmp_path / "board"))
    one_line_error(board, *needles)
    logs = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(tmp_path / "logs"))
    one_line_error(logs, *needles)
    suite = _suite(tmp_path, 12)
    run = run_cli("run", str(suite), "--planners", "astar", "--db", str(db), "--no-progress")
    _no_traceback(run)
    if (table, column) not in (("runs", "seed"), ("runs", "planner_config")):
        one_line_error(run, *needles)
    else:  # the damaged run no longer has the identity asked for: another run, which runs
        assert run.returncode == 0, run.stderr


# --- training curves ----------------------------------------------------------------------------

LEARNER = """
from pathlib import Path
from gridbench.api import Declaration, Declared
from planners.astar import make as make_astar

def make(**config):
    '''A search that declares weights with curves beside them (test plugin).'''
    weights = Path(__file__).with_name("learner.pt")
    return Declared(make_astar(), Declaration(weights="abc", weights_path=str(weights),
                                              train_steps=300))
"""


def test_training_curves_are_stored_once_per_run_and_read_back_by_step(tmp_path):
    with Store(tmp_path / "r.sqlite") as store:
        assert store.training_curves() == []
        one = store.open_run(_key(), PROVENANCE)
        two = store.open_run(_key(planner="bfs"), PROVENANCE)
        rows = [
            {"step": 100, "success": 0.5, "loss": 1.5, "phase": "x", "bad": math.nan},
            {"step": 200, "success": 0.75, "loss": 1.25, "flag": True},
            {"success": 1.0},  # no step: left out
        ]
        assert store.add_training_curves(one, rows) == 4
        assert store.add_training_curves(one, rows) == 0  # a run keeps the curves it has
        assert store.add_training_curves(two, rows[:1]) == 2
        assert store.training_curves() == [
            {"run_id": one, "step": 100, "success": 0.5, "loss": 1.5},
            {"run_id": one, "step": 200, "success": 0.75, "loss": 1.25},
            {"run_id": two, "step": 100, "success": 0.5, "loss": 1.5},
        ]
        assert store.forget([one]) == 1
        assert [r["run_id"] for r in store.training_curves()] == [two]


@pytest.mark.slow
def test_a_learners_curves_reach_the_store_and_the_leaderboard(tmp_path):
    site, work = tmp_path / "site", tmp_path / "work"
    work.mkdir()
    write_plugin(site, "learnerplug", {"learner": "learnerplug:make"}, LEARNER)
    (site / "learner.pt").write_bytes(b"weights")
    (site / "learner.csv").write_text(
        "step,phase,success,loss,wall_s\n100,pre,0.25,2.0,1.0\n200,train,0.5,,2.0\n"
    )
    suite = write_suite(
        work / "tiny.yaml",
        """
        name: tiny
        seed: 1
        count: 6
        map: {generator: random, size: 5, density: 0.2}
        budget: {time_s: 1.0, max_steps: 25}
        """,
    )
    args = ("run", str(suite), "--planners", "learner", "--db", "r.sqlite", "--no-progress")
    for _ in range(2):  # the second run resumes: the curves are not stored twice
        proc = run_cli(*args, env=cli_env(site), cwd=work, timeout=300)
        assert proc.returncode == 0, proc.stderr
    with sqlite3.connect(work / "r.sqlite") as conn:
        stored = conn.execute("SELECT step, metric, value FROM training ORDER BY rowid").fetchall()
    assert stored == [
        (100, "success", 0.25), (100, "loss", 2.0), (100, "wall_s", 1.0),
        (200, "success", 0.5), (200, "wall_s", 2.0),
    ]  # fmt: skip
    board = run_cli("leaderboard", "--db", "r.sqlite", "--out", "board", cwd=work, timeout=300)
    assert board.returncode == 0, board.stderr
    assert list((work / "board").rglob("*training*.svg")), sorted(
        p.name for p in (work / "board").rglob("*")
    )


def test_a_run_found_again_gets_what_older_gridbench_left_empty(tmp_path):
    """suite_content, trained_on and a resolved suite path are not part of the identity: the
    same run found again stores them once (never over a value already there)."""
    import dataclasses

    key = RunKey(
        suite="s", suite_path="suites/s.yaml", suite_hash="h", planner="a",
        planner_config={}, seed=0, scenarios=1,
    )  # fmt: skip
    with Store(tmp_path / "r.sqlite") as store:
        run = store.open_run(key, {})
        full = dataclasses.replace(
            key, suite_path="/abs/suites/s.yaml", suite_content='{"a": 1}', trained_on='{"x": 1}'
        )
        assert store.open_run(full, {}) == run
        again = dataclasses.replace(full, suite_path="/b/s.yaml", suite_content='{"a": 2}')
        assert store.open_run(again, {}) == run
        (row,) = store.runs()
    assert (row["suite_path"], row["suite_content"], row["trained_on"]) == (
        "/abs/suites/s.yaml", '{"a": 1}', '{"x": 1}',
    )  # fmt: skip
