"""The results store: SQLite in WAL mode, one row per run and one per (run, scenario).

A run is identified by (suite hash, planner, planner config, seed): running the same command again
finds the same run and skips the scenarios it already holds, so a killed run resumes where it
stopped. Results are committed as they arrive; ``UNIQUE(run_id, scenario_id)`` guarantees each
(planner, scenario) result is stored exactly once.
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gridbench.errors import GridbenchError

#: Where results go unless ``--db`` or ``GRIDBENCH_DB`` says otherwise.
DEFAULT_DB = "results.sqlite"

SCHEMA_VERSION = 1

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
    UNIQUE (suite_hash, planner, planner_config, seed)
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
    suite: str
    suite_path: str
    suite_hash: str
    planner: str
    planner_config: dict[str, Any]
    seed: int
    scenarios: int


class Store:
    """A results database. Use as a context manager or call ``close()``."""

    def __init__(self, path: str | Path, timeout_s: float = 30.0) -> None:
        self.path = Path(path)
        if self.path.parent and not self.path.parent.exists():
            raise GridbenchError(f"{self.path}: the database's folder does not exist")
        try:
            self.conn = sqlite3.connect(self.path, timeout=timeout_s, isolation_level=None)
            self.conn.row_factory = sqlite3.Row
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
        except sqlite3.DatabaseError as exc:
            raise GridbenchError(f"{self.path}: not a usable gridbench database: {exc}") from None
        if int(version) > SCHEMA_VERSION:
            raise GridbenchError(
                f"{self.path}: made by a newer gridbench (schema {version}, this one reads "
                f"{SCHEMA_VERSION})"
            )

    def _transaction(self):
        return _Transaction(self.conn)

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        self.conn.close()

    def open_run(self, key: RunKey, provenance: dict[str, Any]) -> int:
        """The id of the run for ``key``, created if new."""
        config = json.dumps(key.planner_config, sort_keys=True, default=str)
        with self._transaction():
            row = self.conn.execute(
                "SELECT id FROM runs WHERE suite_hash=? AND planner=? AND planner_config=? "
                "AND seed=?",
                (key.suite_hash, key.planner, config, key.seed),
            ).fetchone()
            if row is not None:
                return int(row["id"])
            cur = self.conn.execute(
                "INSERT INTO runs (suite, suite_path, suite_hash, planner, planner_config, seed, "
                "scenarios, versions, git_commit, machine, started) "
                "VALUES (?,?,?,?,?,?,?,?,?,?,?)",
                (
                    key.suite,
                    key.suite_path,
                    key.suite_hash,
                    key.planner,
                    config,
                    key.seed,
                    key.scenarios,
                    json.dumps(provenance.get("versions", {}), sort_keys=True),
                    provenance.get("git_commit", ""),
                    json.dumps(provenance.get("machine", {}), sort_keys=True),
                    time.time(),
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

    def finish_run(self, run_id: int) -> None:
        with self._transaction():
            self.conn.execute("UPDATE runs SET finished=? WHERE id=?", (time.time(), run_id))

    def results(self, run_id: int) -> list[dict[str, Any]]:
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

    def runs(self) -> list[dict[str, Any]]:
        return [dict(r) for r in self.conn.execute("SELECT * FROM runs ORDER BY id").fetchall()]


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
