"""The results store: SQLite in WAL mode, one row per run and one per (run, scenario).

This module is the only one that knows the schema: everything else reads and writes through
``Store``. A run is identified by (suite hash, planner, planner config, planner identity, seed,
attempt): the planner identity is its package version plus, for learners, a digest of the weights
it loaded, so a retrained planner makes a new run. Running the same command again finds the same
run and skips the scenarios it already holds, so a killed run resumes where it stopped;
``--rerun`` opens the next attempt instead. Results are committed as they arrive;
``UNIQUE(run_id, scenario_id)`` guarantees each (planner, scenario) result is stored once.

Each result records the node that timed it (schema 3): ``node_id`` into ``nodes`` (the node's
name, CPU model and logical CPUs, stored once per distinct node) and the worker's
``calibration_s`` (``gridbench.execution.worker.node_record``). Results stored before schema 3,
and queries no worker answered for (a Ray task lost with its node), have none.

Each map a planner prepared (``Planner.prepare``, ``gridbench.api.prepare``) is a row of
``preparations`` per (run, map, node): ``prepare_s``, ``index_bytes`` (what ``prepare()``
returned), ``peak_bytes`` (the worker's peak memory growth during it), and a ``status`` and
``reason`` where it failed; the first preparation of a map on a node is kept (a worker that
prepares the map again, say after a resume, adds nothing). A database written before the table
existed gets it, empty, when opened for writing; read-only it has none.

Older databases are migrated when opened for writing, one schema step at a time (1 -> 2: the
run's identity and training record; 2 -> 3: the results' node records, empty for the results
already there); read-only, they are read as they are.

An existing file is checked read-only before anything is written to it (``check_database``): a
SQLite file with tables of its own, a ``schema_version`` that is not an integer or is newer than
this version's, a file that is not SQLite: refused with one line and left byte for byte as it
was (not switched to WAL, no table added).
"""

from __future__ import annotations

import json
import math
import os
import sqlite3
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

from gridbench.errors import GridbenchError
from gridbench.safe_yaml import MAX_JSON_DEPTH, check_regular, loads_json, too_deep

#: Where results go unless ``--db`` or ``GRIDBENCH_DB`` says otherwise.
DEFAULT_DB = "results.sqlite"

SCHEMA_VERSION = 3


_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS nodes (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    cpu TEXT NOT NULL,
    cores INTEGER NOT NULL,
    UNIQUE (name, cpu, cores)
);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY,
    suite TEXT NOT NULL,
    suite_path TEXT NOT NULL,
    suite_hash TEXT NOT NULL,
    planner TEXT NOT NULL,
    planner_config TEXT NOT NULL,
    seed INTEGER NOT NULL,
    scenarios INTEGER NOT NULL,
    versions TEXT NOT NULL,
    git_commit TEXT NOT NULL,
    machine TEXT NOT NULL,
    started REAL NOT NULL,
    finished REAL,
    planner_identity TEXT NOT NULL DEFAULT '{}',
    attempt INTEGER NOT NULL DEFAULT 0,
    train_steps INTEGER,
    train_time_s REAL,
    weights_path TEXT NOT NULL DEFAULT '',
    moves TEXT NOT NULL DEFAULT '4',
    suite_content TEXT NOT NULL DEFAULT '',
    trained_on TEXT NOT NULL DEFAULT '',
    UNIQUE (suite_hash, planner, planner_config, planner_identity, seed, attempt)
);
CREATE TABLE IF NOT EXISTS results (
    run_id INTEGER NOT NULL REFERENCES runs(id),
    scenario_id TEXT NOT NULL,
    scenario_index INTEGER NOT NULL,
    success INTEGER NOT NULL,
    status TEXT NOT NULL,
    reason TEXT NOT NULL,
    optimal INTEGER NOT NULL,
    path_length INTEGER,
    accuracy REAL,
    time_s REAL,
    expansions INTEGER NOT NULL,
    samples INTEGER NOT NULL,
    steps INTEGER NOT NULL,
    path TEXT,
    info TEXT NOT NULL,
    created REAL NOT NULL,
    node_id INTEGER REFERENCES nodes(id),
    calibration_s REAL,
    UNIQUE (run_id, scenario_id)
);
CREATE INDEX IF NOT EXISTS results_run ON results(run_id);
CREATE TABLE IF NOT EXISTS preparations (
    run_id INTEGER NOT NULL REFERENCES runs(id),
    map_id TEXT NOT NULL,
    node_id INTEGER REFERENCES nodes(id),
    prepare_s REAL,
    index_bytes INTEGER,
    peak_bytes INTEGER,
    status TEXT NOT NULL,
    reason TEXT NOT NULL,
    created REAL NOT NULL,
    UNIQUE (run_id, map_id, node_id)
);
"""

#: The ``training`` table the runner writes: a learner's curves, one row per (run, step, metric).
TRAINING_COLUMNS = ("run_id", "step", "metric", "value")
_TRAINING_SCHEMA = """CREATE TABLE training (
    run_id INTEGER NOT NULL REFERENCES runs(id),
    step INTEGER NOT NULL,
    metric TEXT NOT NULL,
    value REAL NOT NULL
)"""

#: What ``preparations`` gives of each stored preparation.
PREPARATION_FIELDS = (
    "run_id",
    "map_id",
    "node",
    "cpu",
    "cores",
    "prepare_s",
    "index_bytes",
    "peak_bytes",
    "status",
    "reason",
)

RESULT_FIELDS = (
    "scenario_id",
    "scenario_index",
    "success",
    "status",
    "reason",
    "optimal",
    "path_length",
    "accuracy",
    "time_s",
    "expansions",
    "samples",
    "steps",
    "path",
    "info",
)
#: What ``all_results`` gives of each result's node record (schema 3): the node's name, CPU
#: model and logical CPUs, and the worker's calibration figure; None where it has none.
NODE_FIELDS = ("node", "cpu", "cores", "calibration_s")
#: Where each of ``NODE_FIELDS`` is read from.
_NODE_SQL = {
    "node": "nodes.name",
    "cpu": "nodes.cpu",
    "cores": "nodes.cores",
    "calibration_s": "results.calibration_s",
}


@dataclass(frozen=True)
class RunKey:
    """What identifies a run (and what is stored with it).

    ``planner_identity`` is ``{"version": ..., "source": ..., "weights": ...}`` (the
    distribution's version, the digests of the planner's source and weights:
    ``registry.identity``);
    ``train_steps``, ``train_time_s`` and ``weights_path`` are a learner's training record,
    stored with the run but not part of its identity. ``moves`` is the suite's movement model,
    stored for the leaderboard; not part of the identity either (the suite hash covers it).
    ``suite_content`` is the suite as JSON text (what export and the leaderboard need without
    its file: ``Suite.content_text``); ``trained_on`` the training distribution of a learner's
    weights as JSON text (``Declaration.trained_on``), empty for planners that learn nothing.
    Neither is part of the identity.
    """

    suite: str
    suite_path: str
    suite_hash: str
    planner: str
    planner_config: dict[str, Any]
    seed: int
    scenarios: int
    planner_identity: dict[str, str] = field(default_factory=dict)
    train_steps: int | None = None
    train_time_s: float | None = None
    weights_path: str = ""
    moves: str = "4"
    suite_content: str = ""
    trained_on: str = ""

    def config_text(self) -> str:
        return json.dumps(self.planner_config, sort_keys=True, default=str)

    def identity_text(self) -> str:
        return json.dumps(self.planner_identity, sort_keys=True)


class Store:
    """A results database. Use as a context manager or call ``close()``.

    ``readonly`` opens an existing database for reading (the leaderboard): nothing is created
    or migrated, and a file that is missing or not a gridbench database is an error.
    """

    def __init__(self, path: str | Path, timeout_s: float = 30.0, readonly: bool = False) -> None:
        self.path = Path(path)
        self.readonly = readonly
        if readonly:
            require_database(self.path)
        if self.path.parent and not self.path.parent.exists():
            raise GridbenchError(f"{self.path}: the database's folder does not exist")
        check_database(self.path, timeout_s)
        try:
            if readonly:
                self.conn = _connect_readonly(self.path, timeout_s, isolation_level=None)
            else:
                self.conn = sqlite3.connect(self.path, timeout=timeout_s, isolation_level=None)
            self.conn.row_factory = sqlite3.Row
            if not readonly:
                self.conn.execute("PRAGMA journal_mode=WAL")
                self.conn.execute("PRAGMA synchronous=NORMAL")
                self.conn.execute("PRAGMA foreign_keys=ON")
                with self._transaction():
                    for statement in _SCHEMA.split(";"):
                        if statement.strip():
                            self.conn.execute(statement)
                    self.conn.execute(
                        "INSERT OR IGNORE INTO meta(key, value) VALUES ('schema_version', ?)",
                        (str(SCHEMA_VERSION),),
                    )
            version = self.conn.execute(
                "SELECT value FROM meta WHERE key = 'schema_version'"
            ).fetchone()[0]
        except (sqlite3.DatabaseError, TypeError) as exc:
            raise GridbenchError(f"{self.path}: not a usable gridbench database: {exc}") from None
        version = _schema_version(self.path, version)
        if version < SCHEMA_VERSION and not readonly:
            self._migrate(version)
        if not readonly:
            self._add_moves_column()
            self._add_text_columns()
        self.version = version if readonly else SCHEMA_VERSION

    def _migrate(self, version: int) -> None:
        """Bring a database of schema ``version`` up to ``SCHEMA_VERSION``, one step at a time,
        each in its own transaction."""
        if version == 1:
            self._migrate_1_to_2()
        self._migrate_2_to_3()

    def _set_version(self, version: int) -> None:
        self.conn.execute("UPDATE meta SET value=? WHERE key='schema_version'", (str(version),))

    def _migrate_1_to_2(self) -> None:
        """Schema 1 -> 2: runs gain the planner identity, an attempt number and the training
        record, and the identity joins the run key. Old runs keep an empty identity, so the
        next run of the same planner plans again (what made the old results is unknown).

        The new table is made beside the old one and renamed into its place, SQLite's own
        recipe: renaming the old table away instead would make SQLite (3.26 and later) point
        ``results.run_id``'s foreign key at the renamed table, gone once dropped."""
        old = (
            "id, suite, suite_path, suite_hash, planner, planner_config, seed, scenarios, "
            "versions, git_commit, machine, started, finished"
        )
        self.conn.execute("PRAGMA foreign_keys=OFF")
        try:
            with self._transaction():
                create = _SCHEMA.split("CREATE TABLE IF NOT EXISTS runs")[1].split(";")[0]
                self.conn.execute("CREATE TABLE runs_v2" + create)
                self.conn.execute(f"INSERT INTO runs_v2 ({old}) SELECT {old} FROM runs")
                self.conn.execute("DROP TABLE runs")
                self.conn.execute("ALTER TABLE runs_v2 RENAME TO runs")
                self._set_version(2)
        finally:
            self.conn.execute("PRAGMA foreign_keys=ON")

    def _migrate_2_to_3(self) -> None:
        """Schema 2 -> 3: results gain their node record (``node_id``, ``calibration_s``),
        empty for the results already stored (which node timed them was not recorded); the
        ``nodes`` table itself is created with the schema. Checked again inside the transaction:
        another process may have migrated meanwhile."""
        with self._transaction():
            have = self._columns("results")
            if "node_id" not in have:
                self.conn.execute(
                    "ALTER TABLE results ADD COLUMN node_id INTEGER REFERENCES nodes(id)"
                )
            if "calibration_s" not in have:
                self.conn.execute("ALTER TABLE results ADD COLUMN calibration_s REAL")
            self._set_version(3)

    def _add_moves_column(self) -> None:
        """Schema 2 gained ``runs.moves`` with movement models; a database written before
        gets the column, every run in it ``'4'`` (the only model there was)."""
        if "moves" in self._columns("runs"):
            return
        with self._transaction():  # checked again inside: another process may have added it
            if "moves" not in self._columns("runs"):
                self.conn.execute("ALTER TABLE runs ADD COLUMN moves TEXT NOT NULL DEFAULT '4'")

    def _add_text_columns(self) -> None:
        """``runs.suite_content`` and ``runs.trained_on`` came later than schema 3; a database
        written before gets them empty (its runs' suites are then read from their files, and
        what their weights were trained on is unknown)."""
        wanted = ("suite_content", "trained_on")
        if set(wanted) <= self._columns("runs"):
            return
        with self._transaction():  # checked again inside: another process may have added them
            for column in wanted:
                if column not in self._columns("runs"):
                    self.conn.execute(
                        f"ALTER TABLE runs ADD COLUMN {column} TEXT NOT NULL DEFAULT ''"
                    )

    def _columns(self, table: str) -> set[str]:
        return {row[1] for row in self.conn.execute(f"PRAGMA table_info({table})")}

    def _transaction(self):
        return _Transaction(self.conn, self.path)

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        self.conn.close()

    def _find(self, key: RunKey) -> sqlite3.Row | None:
        """The latest attempt of the run ``key`` names, if any."""
        return self.conn.execute(
            "SELECT id, attempt FROM runs WHERE suite_hash=? AND planner=? AND planner_config=? "
            "AND planner_identity=? AND seed=? ORDER BY attempt DESC LIMIT 1",
            (key.suite_hash, key.planner, key.config_text(), key.identity_text(), key.seed),
        ).fetchone()

    def open_run(
        self,
        key: RunKey,
        provenance: dict[str, Any],
        rerun: bool = False,
        started: float | None = None,
    ) -> int:
        """The id of the run for ``key`` (its latest attempt), created if new (``started`` at
        that time, default now); with ``rerun``, always a new attempt."""
        with self._transaction():
            row = self._find(key)
            if row is not None and not rerun:
                self._fill_in(int(row["id"]), key)
                return int(row["id"])
            attempt = 0 if row is None else int(row["attempt"]) + 1
            cur = self.conn.execute(
                "INSERT INTO runs (suite, suite_path, suite_hash, planner, planner_config, seed, "
                "scenarios, versions, git_commit, machine, started, planner_identity, attempt, "
                "train_steps, train_time_s, weights_path, moves, suite_content, trained_on) "
                "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (
                    key.suite,
                    key.suite_path,
                    key.suite_hash,
                    key.planner,
                    key.config_text(),
                    key.seed,
                    key.scenarios,
                    json.dumps(provenance.get("versions", {}), sort_keys=True),
                    provenance.get("git_commit", ""),
                    json.dumps(provenance.get("machine", {}), sort_keys=True),
                    time.time() if started is None else started,
                    key.identity_text(),
                    attempt,
                    key.train_steps,
                    key.train_time_s,
                    key.weights_path,
                    key.moves,
                    key.suite_content,
                    key.trained_on,
                ),
            )
            assert cur.lastrowid is not None  # an INSERT just ran
            return int(cur.lastrowid)

    def _fill_in(self, run_id: int, key: RunKey) -> None:
        """Give a run stored before ``suite_content`` and ``trained_on`` existed (or by a
        gridbench that left them empty) the values ``key`` has, and its suite's resolved path
        where a relative one is stored: none is part of the identity, so running it again
        stores what export and the leaderboard need, planning nothing."""
        for column in ("suite_content", "trained_on"):
            value = getattr(key, column)
            if value:
                self.conn.execute(
                    f"UPDATE runs SET {column}=? WHERE id=? AND {column}=''", (value, run_id)
                )
        if os.path.isabs(key.suite_path):  # a path stored relative to where that run started
            self.conn.execute(
                "UPDATE runs SET suite_path=? WHERE id=? AND suite_path NOT LIKE '/%'",
                (key.suite_path, run_id),
            )

    def done_ids(self, run_id: int) -> set[str]:
        rows = self.conn.execute("SELECT scenario_id FROM results WHERE run_id=?", (run_id,))
        return {r[0] for r in rows}

    def stored(self, run_id: int) -> int:
        """How many results of ``run_id`` are stored (by any process)."""
        return int(
            self.conn.execute("SELECT COUNT(*) FROM results WHERE run_id=?", (run_id,)).fetchone()[
                0
            ]
        )

    def add_results(self, run_id: int, results: Iterable[dict[str, Any]]) -> int:
        """Insert results in one transaction; a result already stored is ignored. Returns the
        number of new rows. A result's optional ``node`` (``{"node", "cpu", "cores",
        "calibration_s"}``: ``worker.node_record``) is its node record."""
        results = list(results)
        if not results:
            return 0
        now = time.time()
        columns = ("run_id", *RESULT_FIELDS, "created", "node_id", "calibration_s")
        placeholders = ",".join("?" * len(columns))
        with self._transaction():
            nodes: dict[tuple, int | None] = {}
            rows = []
            for res in results:
                record = res.get("node") or {}
                rows.append(
                    (
                        run_id,
                        *(
                            json.dumps(res[f])
                            if f in ("path", "info") and res[f] is not None
                            else res[f]
                            for f in RESULT_FIELDS
                        ),
                        now,
                        self._node_id(record, nodes),
                        _finite(record.get("calibration_s")),
                    )
                )
            before = self.conn.total_changes
            try:
                self.conn.executemany(
                    f"INSERT OR IGNORE INTO results ({', '.join(columns)}) VALUES ({placeholders})",
                    rows,
                )
            except sqlite3.IntegrityError as exc:
                self._integrity(run_id, exc)
            return self.conn.total_changes - before

    def _node_id(self, record: dict[str, Any], known: dict[tuple, int | None]) -> int | None:
        """The ``nodes`` row of a node record (added if new; inside a transaction), None for
        a record without a node name. ``known`` caches the ids of this transaction."""
        name = record.get("node")
        if not name:
            return None
        cores = record.get("cores")
        key = (
            str(name)[:200],
            str(record.get("cpu") or "")[:200],
            int(cores) if isinstance(cores, int) and 0 <= cores < 2**31 else 0,
        )
        if key not in known:
            self.conn.execute("INSERT OR IGNORE INTO nodes (name, cpu, cores) VALUES (?,?,?)", key)
            known[key] = self.conn.execute(
                "SELECT id FROM nodes WHERE name=? AND cpu=? AND cores=?", key
            ).fetchone()[0]
        return known[key]

    def add_preparations(self, run_id: int, records: Iterable[dict[str, Any]]) -> int:
        """Store what preparing maps cost (``worker.prepare_map``'s records: ``map_id``,
        ``prepare_s``, ``index_bytes``, ``peak_bytes``, ``status``, ``reason``, and the
        ``node`` record where it was done); a (map, node) already stored for the run is kept.
        Returns the number of new rows."""
        records = list(records)
        if not records:
            return 0
        now = time.time()
        with self._transaction():
            nodes: dict[tuple, int | None] = {}
            rows = [
                (
                    run_id,
                    str(rec.get("map_id") or "")[:64],
                    self._node_id(rec.get("node") or {}, nodes),
                    _finite(rec.get("prepare_s")),
                    _bytes(rec.get("index_bytes")),
                    _bytes(rec.get("peak_bytes")),
                    str(rec.get("status") or "")[:32],
                    str(rec.get("reason") or "")[:500],
                    now,
                )
                for rec in records
            ]
            before = self.conn.total_changes
            try:
                self.conn.executemany(
                    "INSERT OR IGNORE INTO preparations (run_id, map_id, node_id, prepare_s, "
                    "index_bytes, peak_bytes, status, reason, created) VALUES (?,?,?,?,?,?,?,?,?)",
                    rows,
                )
            except sqlite3.IntegrityError as exc:
                self._integrity(run_id, exc)
            return self.conn.total_changes - before

    def _integrity(self, run_id: int, exc: sqlite3.IntegrityError) -> None:
        """A write of ``run_id``'s rows refused by a constraint (inside the transaction): where
        the run's row is gone (``gridbench forget`` while this run wrote), ``RunRemoved``."""
        gone = self.conn.execute("SELECT 1 FROM runs WHERE id=?", (run_id,)).fetchone() is None
        if gone:
            raise RunRemoved(
                f"{self.path}: run {run_id} was removed from the database while this command "
                "wrote it (gridbench forget); its results since then are not stored; rerun to "
                "plan it again as a new run"
            ) from None
        raise GridbenchError(f"{self.path}: cannot store the results of run {run_id}: {exc}")

    def preparations(self) -> list[dict[str, Any]]:
        """Every stored preparation (``PREPARATION_FIELDS``), by run and map; [] for a
        database without the table (read-only, from before it existed)."""
        found = self.conn.execute(
            "SELECT 1 FROM sqlite_master WHERE type='table' AND name='preparations'"
        ).fetchone()
        if found is None:
            return []
        rows = self._fetch(
            "SELECT p.run_id, p.map_id, nodes.name AS node, nodes.cpu, nodes.cores, "
            "p.prepare_s, p.index_bytes, p.peak_bytes, p.status, p.reason FROM preparations p "
            "LEFT JOIN nodes ON nodes.id = p.node_id ORDER BY p.run_id, p.map_id, p.rowid"
        )
        return [dict(r) for r in rows]

    def failed_results(self, run_id: int, statuses: Sequence[str]) -> list[dict[str, Any]]:
        """``scenario_id`` and ``info`` (parsed) of the run's results with one of ``statuses``."""
        marks = ",".join("?" * len(statuses))
        rows = self._fetch(
            f"SELECT scenario_id, info FROM results WHERE run_id=? AND status IN ({marks})",
            (run_id, *statuses),
        )
        out = []
        for sid, info in rows:
            try:
                parsed = loads_json(info)
            except (TypeError, ValueError):
                parsed = {}
            out.append({"scenario_id": sid, "info": parsed if isinstance(parsed, dict) else {}})
        return out

    def drop_results(self, run_id: int, scenario_ids: Iterable[str]) -> int:
        """Remove these results of the run (to plan them again); the run is no longer
        finished. Returns the number removed."""
        ids = list(scenario_ids)
        if not ids:
            return 0
        removed = 0
        with self._transaction():
            for i in range(0, len(ids), 500):
                chunk = ids[i : i + 500]
                cur = self.conn.execute(
                    f"DELETE FROM results WHERE run_id=? AND scenario_id IN "
                    f"({','.join('?' * len(chunk))})",
                    (run_id, *chunk),
                )
                removed += cur.rowcount
            self.conn.execute("UPDATE runs SET finished=NULL WHERE id=?", (run_id,))
        return removed

    def finish_run(self, run_id: int, at: float | None = None) -> None:
        """Mark the run finished (at ``at``, default now)."""
        when = time.time() if at is None else at
        with self._transaction():
            self.conn.execute("UPDATE runs SET finished=? WHERE id=?", (when, run_id))

    def results(self, run_id: int) -> list[dict[str, Any]]:
        """One run's results in scenario order, ``path`` and ``info`` parsed."""
        rows = self._fetch(
            "SELECT * FROM results WHERE run_id=? ORDER BY scenario_index", (run_id,)
        )
        out = []
        for row in rows:
            d = dict(row)
            d["path"] = loads_json(d["path"]) if d["path"] is not None else None
            d["info"] = loads_json(d["info"])
            d["success"] = bool(d["success"])
            out.append(d)
        return out

    def all_results(self, columns: Sequence[str] | None = None) -> list[dict[str, Any]]:
        """Every stored result as stored (``path`` and ``info`` as JSON text, ``success`` 0/1),
        ``columns`` only where given (plus ``run_id``); the node record's fields
        (``NODE_FIELDS``) are None where a result has none (every result of a database from
        before schema 3, opened read-only)."""
        known = ("run_id", *RESULT_FIELDS, "created", *NODE_FIELDS)
        wanted = list(known) if columns is None else ["run_id", *columns]
        unknown = [c for c in wanted if c not in known]
        if unknown:
            raise ValueError(f"unknown result columns {unknown}")
        recorded = "node_id" in self._columns("results")
        select = [
            (f"{_NODE_SQL[c]} AS {c}" if recorded else f"NULL AS {c}")
            if c in NODE_FIELDS
            else f"results.{c}"
            for c in dict.fromkeys(wanted)
        ]
        join = " LEFT JOIN nodes ON nodes.id = results.node_id" if recorded else ""
        rows = self._fetch(
            f"SELECT {', '.join(select)} FROM results{join} ORDER BY results.run_id, "
            "results.scenario_index"
        )
        return [dict(r) for r in rows]

    def check_values(self, run_id: int | None = None) -> None:
        """``GridbenchError`` (one line naming the table, column and row) where a stored value
        does not have its column's type (``_VALUE_TYPES``: text in ``seed``, ``started`` or
        ``time_s``, a ``path`` or ``info`` that is not JSON): SQLite stores whatever is written
        with other tools, and such a value would break every reader. Every run and result, or
        with ``run_id`` that run's row and its results only."""
        for table, spec in _VALUE_TYPES.items():
            have = self._columns(table)
            checks = [(c, k) for c, k in spec.items() if c in have]
            key = "id" if table == "runs" else "rowid"
            where = " OR ".join(f"({_bad_value_sql(c, k)})" for c, k in checks)
            scope = ""
            if run_id is not None:
                scope = f"{'id' if table == 'runs' else 'run_id'} = ? AND "
            args = () if run_id is None else (run_id,)
            try:
                row = self.conn.execute(
                    f"SELECT {key}, {', '.join(c for c, _ in checks)} FROM {table} "
                    f"WHERE {scope}({where}) LIMIT 1",
                    args,
                ).fetchone()
            except sqlite3.Error as exc:
                raise GridbenchError(
                    f"{self.path}: not a usable gridbench database: {exc}"
                ) from None
            if row is None:
                continue
            for i, (column, kind) in enumerate(checks, start=1):
                bad = self.conn.execute(
                    f"SELECT 1 FROM {table} WHERE {key} = ? AND ({_bad_value_sql(column, kind)})",
                    (row[0],),
                ).fetchone()
                if bad is not None:
                    value = row[i]
                    shown = repr(value if not isinstance(value, str) else value[:30])
                    raise GridbenchError(
                        f"{self.path}: damaged database: table {table}, column {column}, row "
                        f"{'id' if table == 'runs' else 'rowid'} {row[0]} holds "
                        f"{type(value).__name__} {shown}, not {_KIND_NAMES[kind.rstrip('?')]}; "
                        "fix or remove that row (gridbench forget removes a run)"
                    )
        self._check_depths(run_id)

    def _check_depths(self, run_id: int | None) -> None:
        """``GridbenchError`` (one line naming table, column and row) where a JSON value (or
        ``runs.trained_on``, ``runs.suite_content``) nests more than ``MAX_JSON_DEPTH`` levels
        deep: SQLite's ``json_valid`` accepts more than Python reads without a RecursionError.
        Only values with that many opening brackets are looked at in Python."""
        for table, spec in _VALUE_TYPES.items():
            have = self._columns(table)
            columns = [c for c, k in spec.items() if c in have and _parsed(table, c, k)]
            key = "id" if table == "runs" else "rowid"
            many = " OR ".join(
                f"(typeof({c}) = 'text' AND length({c}) - "
                f"length(replace(replace({c}, '[', ''), '{{', '')) > {MAX_JSON_DEPTH})"
                for c in columns
            )
            args: tuple[int, ...] = ()
            scope = ""
            if run_id is not None:
                scope, args = f"{'id' if table == 'runs' else 'run_id'} = ? AND ", (run_id,)
            rows = self._fetch(
                f"SELECT {key}, {', '.join(columns)} FROM {table} WHERE {scope}({many})", args
            )
            for row in rows:
                for i, column in enumerate(columns, start=1):
                    value = row[i]
                    if isinstance(value, str) and too_deep(value):
                        raise GridbenchError(
                            f"{self.path}: damaged database: table {table}, column {column}, "
                            f"row {key} {row[0]} holds text {value[:30]!r} nested more than "
                            f"{MAX_JSON_DEPTH} levels deep; fix or remove that row (gridbench "
                            "forget removes a run)"
                        )

    def _fetch(self, sql: str, args: Sequence[Any] = ()) -> list[sqlite3.Row]:
        """The rows of a query that reads; a database that cannot answer it (a table or column
        it lacks, a damaged file) is a ``GridbenchError``, one line."""
        try:
            return self.conn.execute(sql, args).fetchall()
        except sqlite3.DatabaseError as exc:
            raise GridbenchError(f"{self.path}: not a usable gridbench database: {exc}") from None

    def runs(self) -> list[dict[str, Any]]:
        """Every run, oldest first: all columns, JSON columns as text."""
        return [dict(r) for r in self._fetch("SELECT * FROM runs ORDER BY id")]

    def _training_columns(self) -> list[str] | None:
        """The columns of the ``training`` table, None where the database has none."""
        found = self.conn.execute(
            "SELECT 1 FROM sqlite_master WHERE type='table' AND name='training'"
        ).fetchone()
        if found is None:
            return None
        return [r[1] for r in self.conn.execute("PRAGMA table_info(training)").fetchall()]

    def training_curves(self) -> list[dict[str, Any]]:
        """A learner's training curves, one row per run and logged step (``run_id``, ``step``,
        then each logged number by name); [] where the database has none. The runner stores
        them (``add_training_curves``) as (run, step, metric, value) rows; a ``training`` table
        written by hand with one column per metric is read as it is."""
        columns = self._training_columns()
        if columns is None:
            return []
        if columns != list(TRAINING_COLUMNS):
            return [dict(r) for r in self._fetch("SELECT * FROM training")]
        rows: dict[tuple[int, int], dict[str, Any]] = {}
        for run_id, step, metric, value in self._fetch(
            "SELECT run_id, step, metric, value FROM training ORDER BY run_id, step, rowid"
        ):
            rows.setdefault((run_id, step), {"run_id": run_id, "step": step})[metric] = value
        return list(rows.values())

    def add_training_curves(self, run_id: int, rows: Iterable[Mapping[str, Any]]) -> int:
        """Store a learner's curves for ``run_id`` (each row: ``step`` and logged values; only
        finite numbers are kept), once: a run that has curves keeps them. Returns the number
        of (step, metric) values stored; 0 where the database holds a hand-made ``training``
        table of another layout."""
        columns = self._training_columns()
        if columns is not None and columns != list(TRAINING_COLUMNS):
            return 0
        values = []
        for row in rows:
            step = row.get("step")
            if isinstance(step, bool) or not isinstance(step, int):
                continue
            for metric, value in row.items():
                if metric == "step" or isinstance(value, bool):
                    continue
                if isinstance(value, int | float) and math.isfinite(value):
                    values.append((run_id, step, str(metric)[:64], float(value)))
        with self._transaction():
            if columns is None:
                self.conn.execute(_TRAINING_SCHEMA)
            elif self.conn.execute(
                "SELECT 1 FROM training WHERE run_id = ? LIMIT 1", (run_id,)
            ).fetchone():
                return 0
            self.conn.executemany("INSERT INTO training VALUES (?, ?, ?, ?)", values)
        return len(values)

    def matching_runs(
        self,
        planner: str | None = None,
        suite: str | None = None,
        config: dict[str, Any] | None = None,
    ) -> list[dict[str, Any]]:
        """Runs of ``planner`` (a name, or a glob such as ``ompl:*``) on ``suite`` (its name or
        hash) with ``config``, each with its result count (``results``)."""
        clauses, args = [], []
        if planner is not None:
            clauses.append("planner GLOB ?")
            args.append(planner)
        if suite is not None:
            clauses.append("(suite = ? OR suite_hash = ?)")
            args += [suite, suite]
        if config is not None:
            clauses.append("planner_config = ?")
            args.append(json.dumps(config, sort_keys=True, default=str))
        where = f"WHERE {' AND '.join(clauses)}" if clauses else ""
        rows = self.conn.execute(
            "SELECT runs.*, (SELECT COUNT(*) FROM results WHERE results.run_id = runs.id) "
            f"AS results FROM runs {where} ORDER BY id",
            args,
        )
        return [dict(r) for r in rows]

    def forget(self, run_ids: Iterable[int]) -> int:
        """Remove these runs and their results; returns the number of runs removed."""
        ids = [int(i) for i in run_ids]
        if not ids:
            return 0
        marks = ",".join("?" * len(ids))
        with self._transaction():
            self.conn.execute(f"DELETE FROM results WHERE run_id IN ({marks})", ids)
            self.conn.execute(f"DELETE FROM preparations WHERE run_id IN ({marks})", ids)
            if self._training_columns() is not None and "run_id" in self._columns("training"):
                self.conn.execute(f"DELETE FROM training WHERE run_id IN ({marks})", ids)
            cur = self.conn.execute(f"DELETE FROM runs WHERE id IN ({marks})", ids)
            return cur.rowcount


#: What each column read back must hold (SQLite ``typeof``): "integer", "real" (an integer
#: too), "time" (a number of seconds since 1970 before the year 10000), "text", "json" (text
#: that parses as JSON; "json-list" a list or null); a trailing "?" allows NULL.
#: A column a database lacks (an older schema) is not checked.
_VALUE_TYPES = {
    "runs": {
        "id": "integer",
        "suite": "text",
        "suite_path": "text",
        "suite_hash": "text",
        "planner": "text",
        "planner_config": "json",
        "seed": "integer",
        "scenarios": "integer",
        "versions": "json",
        "git_commit": "text",
        "machine": "json",
        "started": "time",
        "finished": "time?",
        "planner_identity": "json",
        "attempt": "integer",
        "train_steps": "integer?",
        "train_time_s": "real?",
        "weights_path": "text",
        "moves": "text",
        "suite_content": "text",
        "trained_on": "text",
    },
    "results": {
        "run_id": "integer",
        "scenario_id": "text",
        "scenario_index": "integer",
        "success": "integer",
        "status": "text",
        "reason": "text",
        "optimal": "real",
        "path_length": "integer?",
        "accuracy": "real?",
        "time_s": "real?",
        "expansions": "integer",
        "samples": "integer",
        "steps": "integer",
        "path": "json-list?",
        "info": "json",
        "created": "time",
        "node_id": "integer?",
        "calibration_s": "real?",
    },
}
_KIND_NAMES = {
    "integer": "an integer",
    "real": "a number",
    "time": "a time (seconds since 1970, before the year 10000)",
    "text": "text",
    "json": "JSON text",
    "json-list": "a JSON list",
}
_SQL_TYPES = {
    "integer": "('integer')",
    "real": "('integer', 'real')",
    "time": "('integer', 'real')",
    "text": "('text')",
    "json": "('text')",
    "json-list": "('text')",
}


def _parsed(table: str, column: str, kind: str) -> bool:
    """Whether readers parse ``table.column`` as JSON (checked for its depth)."""
    return kind.startswith("json") or (table, column) in _JSON_TEXT


#: Text columns that hold JSON where not empty.
_JSON_TEXT = {("runs", "suite_content"), ("runs", "trained_on")}


def _bad_value_sql(column: str, kind: str) -> str:
    """A condition true where ``column`` does not hold a value of ``kind``."""
    base = kind.rstrip("?")
    allowed = _SQL_TYPES[base]
    if kind.endswith("?"):
        allowed = allowed[:-1] + ", 'null')"
    test = f"typeof({column}) NOT IN {allowed}"
    if base in ("json", "json-list"):
        test += f" OR (typeof({column}) = 'text' AND NOT json_valid({column}))"
    if base == "time":
        test += f" OR {column} < 0 OR {column} > 253402300799"
    if base == "json-list":
        test += f" OR (typeof({column}) = 'text' AND json_type({column}) NOT IN ('array', 'null'))"
    return test


#: The columns every gridbench database has had since schema 1, per table.
_COLUMNS_V1 = {
    "runs": {
        "id", "suite", "suite_path", "suite_hash", "planner", "planner_config", "seed",
        "scenarios", "versions", "git_commit", "machine", "started", "finished",
    },
    "results": {"run_id", *RESULT_FIELDS, "created"},
}  # fmt: skip


def _schema_version(path: Path, value: Any) -> int:
    """The stored ``schema_version`` as an int this version reads (1 .. SCHEMA_VERSION), or
    ``GridbenchError``."""
    text = value if isinstance(value, str) else repr(value)
    if not (isinstance(value, str) and value.isascii() and value.isdigit() and len(value) < 10):
        raise GridbenchError(
            f"{path}: not a usable gridbench database: schema_version {text[:20]!r}"
        )
    version = int(value)
    if version > SCHEMA_VERSION:
        raise GridbenchError(
            f"{path}: made by a newer gridbench (schema {version}, this one reads {SCHEMA_VERSION})"
        )
    if version < 1:
        raise GridbenchError(f"{path}: unknown schema version {version}")
    return version


def require_database(path: str | Path) -> None:
    """``GridbenchError`` (one line) unless ``path`` is a regular file: a FIFO, a folder or a
    device is named for what it is, anything else missing is "no such results database"."""
    check_regular(path, "results database")
    if not Path(path).is_file():
        raise GridbenchError(f"{path}: no such results database")


def check_database(path: str | Path, timeout_s: float = 30.0) -> None:
    """``GridbenchError`` (one line) unless ``path`` is missing, empty, or a gridbench results
    database this version reads; checked read-only, before anything is written to it. A SQLite
    file with tables of its own (no gridbench ``meta``, or ``runs`` and ``results`` without
    gridbench's columns), a ``schema_version`` that is not an integer or is newer than this
    version's, a file that is not SQLite or not a regular file: all refused, the file left
    byte for byte as it was."""
    path = Path(path)
    check_regular(path, "results database")
    try:
        if path.stat().st_size == 0:
            return  # a new database (SQLite treats an empty file as one)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise GridbenchError(f"{path}: cannot read the results database: {exc.strerror}") from None
    try:
        conn = _connect_readonly(path, timeout_s)
    except sqlite3.Error as exc:
        raise GridbenchError(f"{path}: not a usable gridbench database: {exc}") from None
    try:
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not tables:
            return  # an empty database
        if "meta" not in tables:
            names = ", ".join(sorted(tables)[:3]) + (", ..." if len(tables) > 3 else "")
            raise GridbenchError(
                f"{path}: not a gridbench results database (it holds other tables: {names}); "
                "choose another --db"
            )
        row = conn.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        if row is None:
            raise GridbenchError(f"{path}: not a usable gridbench database: no schema_version")
        _schema_version(path, row[0])
        for table, wanted in _COLUMNS_V1.items():
            have = {r[1] for r in conn.execute(f"PRAGMA table_info({table})")}
            missing = sorted(wanted - have)
            if missing:
                raise GridbenchError(
                    f"{path}: not a usable gridbench database: table {table} lacks "
                    f"{', '.join(missing[:3])}{', ...' if len(missing) > 3 else ''}"
                )
    except sqlite3.Error as exc:
        raise GridbenchError(f"{path}: not a usable gridbench database: {exc}") from None
    finally:
        conn.close()


def _connect_readonly(path: Path, timeout_s: float, **kwargs: Any) -> sqlite3.Connection:
    """``path`` opened read-only (``mode=ro``). A database in WAL mode needs its ``-shm`` file
    even to be read; in a folder this process cannot write (a read-only file system, a
    read-only bind) where none exists, SQLite cannot make one and cannot open the file: then it
    is opened ``immutable=1`` (no locks, no shared memory), which is right for a file that
    nothing can change there."""
    base = f"file:{quote(str(path.resolve()))}?mode=ro"
    conn = sqlite3.connect(base, uri=True, timeout=timeout_s, **kwargs)
    try:
        conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()
        return conn
    except sqlite3.OperationalError as exc:
        conn.close()
        if os.access(path.resolve().parent, os.W_OK):
            limit = _file_size_limit()
            if limit is not None and limit < SHM_BYTES and "I/O" in str(exc):
                raise GridbenchError(
                    f"{path}: cannot read the results database: SQLite writes its "
                    f"shared-memory file ({path.name}-shm, {SHM_BYTES // 1024} KiB) to read "
                    f"it, and this process may write files of {limit} bytes at most (ulimit "
                    "-f); raise that limit"
                ) from None
            raise
    return sqlite3.connect(base + "&immutable=1", uri=True, timeout=timeout_s, **kwargs)


#: Bytes of the shared-memory (``-shm``) file SQLite writes beside a WAL database to read it.
SHM_BYTES = 32 * 1024


def _file_size_limit() -> int | None:
    """This process's file size limit (``ulimit -f``) in bytes; None where there is none."""
    try:
        import resource
    except ImportError:  # not POSIX
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    return None if soft == resource.RLIM_INFINITY else int(soft)


def _write_error(path: Path | None, exc: sqlite3.Error) -> GridbenchError:
    """One line for a write the database refused: a full disk, a file size limit, an I/O
    error, a file that became read-only. Nothing already committed is lost: SQLite rolls the
    transaction back."""
    where = f"{path}: " if path is not None else ""
    return GridbenchError(
        f"{where}cannot write the results database ({exc}); what was stored before is kept: "
        "free some space (or fix the file) and rerun to resume"
    )


class RunRemoved(GridbenchError):
    """The run a command writes was removed meanwhile (``gridbench forget``)."""


class _Transaction:
    """BEGIN IMMEDIATE ... COMMIT, rolled back on error; waits for other writers (busy timeout).
    A write the database refuses (``sqlite3.OperationalError``: disk full, I/O error, read-only)
    is a ``GridbenchError``, one line."""

    def __init__(self, conn: sqlite3.Connection, path: Path | None = None) -> None:
        self.conn = conn
        self.path = path

    def __enter__(self) -> None:
        try:
            self.conn.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            if "lock" in str(exc) or "busy" in str(exc):
                where = f"{self.path}: " if self.path is not None else ""
                raise GridbenchError(
                    f"{where}the results database is busy or locked: {exc}"
                ) from None
            raise _write_error(self.path, exc) from None

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            try:
                self.conn.execute("COMMIT")
                return
            except sqlite3.OperationalError as error:
                exc = error
        if self.conn.in_transaction:
            try:
                self.conn.execute("ROLLBACK")
            except sqlite3.Error:
                pass  # SQLite rolled it back itself (a full disk, an I/O error)
        if isinstance(exc, sqlite3.OperationalError):
            raise _write_error(self.path, exc) from None


def _bytes(value: Any) -> int | None:
    """A size in bytes as stored: a non-negative int SQLite holds, else None."""
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2**63:
        return value
    return None


def _finite(value: Any) -> float | None:
    """``value`` as a finite float, else None."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


def default_db() -> str:
    return os.environ.get("GRIDBENCH_DB", DEFAULT_DB)
