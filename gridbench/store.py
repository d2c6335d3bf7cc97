"""The results store: SQLite in WAL mode, one row per run and one per (run, scenario).

This module is the only one that knows the schema: everything else reads and writes through
``Store``. A run is identified by (suite hash, planner, planner config, planner identity, seed,
attempt): the planner identity is its package version plus, for learners, a digest of the weights
it loaded, so a retrained planner makes a new run. Running the same command again finds the same
run and skips the scenarios it already holds, so a killed run resumes where it stopped;
``--rerun`` opens the next attempt instead. Results are committed as they arrive;
``UNIQUE(run_id, scenario_id)`` guarantees each (planner, scenario) result is stored once.

An existing file is checked read-only before anything is written to it (``check_database``): a
SQLite file with tables of its own, a ``schema_version`` that is not an integer or is newer than
this version's, a file that is not SQLite: refused with one line and left byte for byte as it
was (not switched to WAL, no table added).
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

from gridbench.errors import GridbenchError
from gridbench.safe_yaml import check_regular

#: Where results go unless ``--db`` or ``GRIDBENCH_DB`` says otherwise.
DEFAULT_DB = "results.sqlite"

SCHEMA_VERSION = 2


_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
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
    UNIQUE (run_id, scenario_id)
);
CREATE INDEX IF NOT EXISTS results_run ON results(run_id);
"""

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


@dataclass(frozen=True)
class RunKey:
    """What identifies a run (and what is stored with it).

    ``planner_identity`` is ``{"version": ..., "weights": ...}`` (``registry.Built.identity``);
    ``train_steps``, ``train_time_s`` and ``weights_path`` are a learner's training record,
    stored with the run but not part of its identity. ``moves`` is the suite's movement model,
    stored for the leaderboard; not part of the identity either (the suite hash covers it).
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
        if readonly and not self.path.is_file():
            raise GridbenchError(f"{self.path}: no such results database")
        if self.path.parent and not self.path.parent.exists():
            raise GridbenchError(f"{self.path}: the database's folder does not exist")
        check_database(self.path, timeout_s)
        try:
            if readonly:
                uri = f"file:{quote(str(self.path.resolve()))}?mode=ro"
                self.conn = sqlite3.connect(uri, uri=True, timeout=timeout_s, isolation_level=None)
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
        self.version = version if readonly else SCHEMA_VERSION

    def _migrate(self, version: int) -> None:
        """Schema 1 -> 2: runs gain the planner identity, an attempt number and the training
        record, and the identity joins the run key. Old runs keep an empty identity, so the
        next run of the same planner plans again (what made the old results is unknown)."""
        if version != 1:
            raise GridbenchError(f"{self.path}: unknown schema version {version}")
        old = (
            "id, suite, suite_path, suite_hash, planner, planner_config, seed, scenarios, "
            "versions, git_commit, machine, started, finished"
        )
        self.conn.execute("PRAGMA foreign_keys=OFF")
        try:
            with self._transaction():
                self.conn.execute("ALTER TABLE runs RENAME TO runs_v1")
                create = _SCHEMA.split("CREATE TABLE IF NOT EXISTS runs")[1].split(";")[0]
                self.conn.execute("CREATE TABLE runs" + create)
                self.conn.execute(f"INSERT INTO runs ({old}) SELECT {old} FROM runs_v1")
                self.conn.execute("DROP TABLE runs_v1")
                self.conn.execute(
                    "UPDATE meta SET value=? WHERE key='schema_version'", (str(SCHEMA_VERSION),)
                )
        finally:
            self.conn.execute("PRAGMA foreign_keys=ON")

    def _add_moves_column(self) -> None:
        """Schema 2 gained ``runs.moves`` with movement models; a database written before
        gets the column, every run in it ``'4'`` (the only model there was)."""
        if "moves" in self._run_columns():
            return
        with self._transaction():  # checked again inside: another process may have added it
            if "moves" not in self._run_columns():
                self.conn.execute("ALTER TABLE runs ADD COLUMN moves TEXT NOT NULL DEFAULT '4'")

    def _run_columns(self) -> set[str]:
        return {row[1] for row in self.conn.execute("PRAGMA table_info(runs)")}

    def _transaction(self):
        return _Transaction(self.conn)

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
                return int(row["id"])
            attempt = 0 if row is None else int(row["attempt"]) + 1
            cur = self.conn.execute(
                "INSERT INTO runs (suite, suite_path, suite_hash, planner, planner_config, seed, "
                "scenarios, versions, git_commit, machine, started, planner_identity, attempt, "
                "train_steps, train_time_s, weights_path, moves) "
                "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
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
                ),
            )
            return int(cur.lastrowid)

    def done_ids(self, run_id: int) -> set[str]:
        rows = self.conn.execute("SELECT scenario_id FROM results WHERE run_id=?", (run_id,))
        return {r[0] for r in rows}

    def add_results(self, run_id: int, results: Iterable[dict[str, Any]]) -> int:
        """Insert results in one transaction; a result already stored is ignored. Returns the
        number of new rows."""
        rows = []
        now = time.time()
        for res in results:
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
                )
            )
        if not rows:
            return 0
        placeholders = ",".join("?" * (len(RESULT_FIELDS) + 2))
        with self._transaction():
            before = self.conn.total_changes
            self.conn.executemany(
                f"INSERT OR IGNORE INTO results (run_id, {', '.join(RESULT_FIELDS)}, created) "
                f"VALUES ({placeholders})",
                rows,
            )
            return self.conn.total_changes - before

    def failed_results(self, run_id: int, statuses: Sequence[str]) -> list[dict[str, Any]]:
        """``scenario_id`` and ``info`` (parsed) of the run's results with one of ``statuses``."""
        marks = ",".join("?" * len(statuses))
        rows = self.conn.execute(
            f"SELECT scenario_id, info FROM results WHERE run_id=? AND status IN ({marks})",
            (run_id, *statuses),
        )
        out = []
        for sid, info in rows:
            try:
                parsed = json.loads(info)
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
        rows = self.conn.execute(
            "SELECT * FROM results WHERE run_id=? ORDER BY scenario_index", (run_id,)
        ).fetchall()
        out = []
        for row in rows:
            d = dict(row)
            d["path"] = json.loads(d["path"]) if d["path"] is not None else None
            d["info"] = json.loads(d["info"])
            d["success"] = bool(d["success"])
            out.append(d)
        return out

    def all_results(self, columns: Sequence[str] | None = None) -> list[dict[str, Any]]:
        """Every stored result as stored (``path`` and ``info`` as JSON text, ``success`` 0/1),
        ``columns`` only where given (plus ``run_id``)."""
        known = ("run_id", *RESULT_FIELDS, "created")
        wanted = list(known) if columns is None else ["run_id", *columns]
        unknown = [c for c in wanted if c not in known]
        if unknown:
            raise ValueError(f"unknown result columns {unknown}")
        rows = self.conn.execute(
            f"SELECT {', '.join(dict.fromkeys(wanted))} FROM results ORDER BY run_id, "
            "scenario_index"
        )
        return [dict(r) for r in rows]

    def runs(self) -> list[dict[str, Any]]:
        """Every run, oldest first: all columns, JSON columns as text."""
        return [dict(r) for r in self.conn.execute("SELECT * FROM runs ORDER BY id").fetchall()]

    def training_curves(self) -> list[dict[str, Any]]:
        """Rows of the optional ``training`` table (``run_id``, ``step``, then any logged
        numbers, one row per run and logged step); [] where the database has none."""
        found = self.conn.execute(
            "SELECT 1 FROM sqlite_master WHERE type='table' AND name='training'"
        ).fetchone()
        if found is None:
            return []
        return [dict(r) for r in self.conn.execute("SELECT * FROM training").fetchall()]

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
            cur = self.conn.execute(f"DELETE FROM runs WHERE id IN ({marks})", ids)
            return cur.rowcount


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
    uri = f"file:{quote(str(path.resolve()))}?mode=ro"
    try:
        conn = sqlite3.connect(uri, uri=True, timeout=timeout_s)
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


class _Transaction:
    """BEGIN IMMEDIATE ... COMMIT, rolled back on error; waits for other writers (busy timeout)."""

    def __init__(self, conn: sqlite3.Connection) -> None:
        self.conn = conn

    def __enter__(self) -> None:
        try:
            self.conn.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            raise GridbenchError(f"the results database is busy or locked: {exc}") from None

    def __exit__(self, exc_type: Any, *rest: Any) -> None:
        if exc_type is None:
            self.conn.execute("COMMIT")
        else:
            self.conn.execute("ROLLBACK")


def default_db() -> str:
    return os.environ.get("GRIDBENCH_DB", DEFAULT_DB)
