"""Hostile data, round four (issue 40's round-three probe, class 5 and 6), through the CLI.

- JSON nested deeper than Python reads (in a stored column, ``--config``, ``--set``, ``forget
  --config``): one line naming the table, column and row, or the option; never a RecursionError.
- A database missing a table or column gridbench reads (``nodes``, ``nodes.cpu``): one line.
- A full disk while the leaderboard is written: one line, exit 2, the old leaderboard kept.
- The leaderboard never replaces a SQLite database (the one it reads among them) nor anything
  but a regular file, not even with ``--force``.
- A suite string that UTF-8 cannot encode (a lone surrogate): one line naming the field.
- Long but legal names: a 300-character suite name exports; a 230-character ``--out`` is
  written (the hidden staging folder beside it stays within 255 bytes).
"""

from __future__ import annotations

import contextlib
import os
import resource
import shutil
import signal
import sqlite3
import subprocess
from pathlib import Path

import pytest
from conftest import TINY_SUITE, cli_command, cli_env, one_line_error, run_cli, write_suite

SUITE = TINY_SUITE


@pytest.fixture(scope="module")
def stored(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(suite, database of astar on it), made once; tests copy the database."""
    folder = tmp_path_factory.mktemp("stored")
    suite = write_suite(folder / "tiny.yaml", SUITE)
    db = folder / "base.sqlite"
    proc = run_cli("run", str(suite), "--planners", "astar", "--db", str(db), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    sqlite3.connect(db).close()  # the last writer closing folds the WAL in
    return suite, db


@pytest.fixture
def db(tmp_path: Path, stored: tuple[Path, Path]) -> Path:
    path = tmp_path / "copy.sqlite"
    shutil.copyfile(stored[1], path)
    return path


def _execute(db: Path, sql: str, *args: object) -> None:
    with contextlib.closing(sqlite3.connect(db)) as conn, conn:
        conn.execute(sql, args)


def _export(db: Path, out: Path) -> subprocess.CompletedProcess:
    return run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(out))


def _leaderboard(db: Path, out: Path, *args: str) -> subprocess.CompletedProcess:
    return run_cli("leaderboard", "--db", str(db), "--out", str(out), *args)


def _tree(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _hidden_beside(folder: Path) -> list[str]:
    return [p.name for p in folder.parent.iterdir() if p.name.startswith(".")]


# --- deeply nested JSON ------------------------------------------------------------------


def test_deep_json_in_trained_on_names_table_column_and_row(tmp_path, db):
    _execute(db, "UPDATE runs SET trained_on = ? WHERE id = 1", '{"a":' + "[" * 100_000 + "}")
    line = one_line_error(_leaderboard(db, tmp_path / "out"), "runs", "trained_on", "row id 1")
    assert "nested more than 500 levels deep" in line
    assert not (tmp_path / "out").exists()


def test_deep_json_in_suite_content_is_one_line_for_export(tmp_path, db):
    _execute(db, "UPDATE runs SET suite_content = ? WHERE id = 1", "[" * 100_000)
    one_line_error(_export(db, tmp_path / "ex"), "runs", "suite_content", "row id 1")
    assert not (tmp_path / "ex").exists()


def test_valid_json_deeper_than_python_reads_is_one_line(tmp_path, db):
    """1500 levels: SQLite's json_valid takes it, Python's json would raise RecursionError."""
    deep = "[" * 1500 + "]" * 1500
    _execute(db, "UPDATE runs SET planner_config = ? WHERE id = 1", '{"x": ' + deep + "}")
    one_line_error(_leaderboard(db, tmp_path / "out"), "runs", "planner_config", "row id 1")
    _execute(db, "UPDATE runs SET planner_config = '{}' WHERE id = 1")
    _execute(db, "UPDATE results SET info = ? WHERE rowid = 2", deep)
    one_line_error(_export(db, tmp_path / "ex"), "results", "info", "rowid 2")


def test_deep_json_options_are_one_line(tmp_path, stored, db):
    suite, _ = stored
    deep = "[" * 5000
    run = ["run", str(suite), "--planners", "astar", "--db", str(db), "--no-progress"]
    line = one_line_error(run_cli(*run, "--config", 'astar={"x": ' + deep + "]" * 5000 + "}"))
    assert line.startswith('gridbench: error: --config astar={"x": [[[')
    assert line.endswith("...: JSON nested more than 500 levels deep")
    line = one_line_error(run_cli(*run, "--set", "astar.max_expansions=" + deep))
    assert line.startswith("gridbench: error: --set astar.max_expansions=[[[")
    assert line.endswith("...: JSON nested more than 500 levels deep")
    proc = run_cli("forget", "--db", str(db), "--config", deep, "--yes")
    assert "nested more than" in one_line_error(proc, "--config")
    # nothing was forgotten or stored
    with contextlib.closing(sqlite3.connect(db)) as conn:
        assert conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 1


def test_a_value_nested_but_not_too_deep_is_read(tmp_path, stored, db):
    """400 levels (under the limit of 500) in a stored config: the leaderboard reads it."""
    nested = "[" * 400 + "1" + "]" * 400
    _execute(db, "UPDATE runs SET planner_config = ? WHERE id = 1", '{"note": ' + nested + "}")
    proc = _leaderboard(db, tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    assert "note" in (tmp_path / "out" / "runs.jsonl").read_text()


# --- missing tables and columns ----------------------------------------------------------


@pytest.mark.parametrize("command", ["leaderboard", "export"])
def test_a_missing_nodes_table_is_one_line(tmp_path, db, command):
    _execute(db, "DROP TABLE nodes")
    out = tmp_path / "out"
    proc = _leaderboard(db, out) if command == "leaderboard" else _export(db, out)
    line = one_line_error(proc, str(db), "not a usable gridbench database", "nodes")
    assert "no such table" in line
    assert not out.exists()


def test_a_nodes_table_missing_a_column_is_one_line(tmp_path, db):
    with contextlib.closing(sqlite3.connect(db)) as conn, conn:
        conn.execute("ALTER TABLE nodes RENAME TO old_nodes")
        conn.execute("CREATE TABLE nodes (id INTEGER PRIMARY KEY, name TEXT, cores INTEGER)")
    one_line_error(_leaderboard(db, tmp_path / "out"), "not a usable gridbench database", "cpu")


# --- a full disk -------------------------------------------------------------------------


def _small_files(max_bytes: int):
    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, resource.RLIM_INFINITY))

    return apply


def test_leaderboard_on_a_full_disk_keeps_the_old_one(tmp_path, db):
    out = tmp_path / "board"
    assert _leaderboard(db, out).returncode == 0
    before = _tree(out)
    proc = subprocess.run(
        cli_command("leaderboard", "--db", str(db), "--out", str(out), "--seed", "7"),
        capture_output=True, text=True, env=cli_env(), timeout=60,
        preexec_fn=_small_files(60 * 1024),
    )  # fmt: skip
    line = one_line_error(proc, str(out), "cannot write the leaderboard", "left as it was")
    assert "File too large" in line
    assert _tree(out) == before
    assert _hidden_beside(out) == []  # the staging folder is gone


# --- the leaderboard never replaces a database -------------------------------------------


def test_a_database_at_a_leaderboard_file_name_is_never_replaced(tmp_path, db):
    out = tmp_path / "board"
    assert _leaderboard(db, out).returncode == 0
    inside = out / "runs.jsonl"
    inside.write_bytes(db.read_bytes())
    kept = inside.read_bytes()
    line = one_line_error(_leaderboard(inside, out), str(inside), "results database")
    assert "never replaces" in line
    assert inside.read_bytes() == kept
    # another database (not the one read) at one of its names: refused the same way
    line = one_line_error(_leaderboard(db, out), str(inside), "SQLite database")
    assert inside.read_bytes() == kept
    assert _hidden_beside(out) == []


def test_force_never_replaces_a_database_or_a_fifo(tmp_path, db):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    other = out / "summary.csv"
    other.write_bytes(db.read_bytes())
    kept = other.read_bytes()
    one_line_error(_leaderboard(db, out, "--force"), str(other), "SQLite database")
    assert other.read_bytes() == kept and sorted(os.listdir(out)) == ["notes.txt", "summary.csv"]
    other.unlink()
    os.mkfifo(out / "index.html")
    one_line_error(_leaderboard(db, out, "--force"), "index.html", "FIFO")
    assert sorted(os.listdir(out)) == ["index.html", "notes.txt"]


# --- strings UTF-8 cannot hold -----------------------------------------------------------


@pytest.mark.parametrize(
    ("line", "field"),
    [
        ('name: "\\ud800"', "name"),
        ('name: ok\nplanners: {astar: {tag: "a\\udfffb"}}', "planners.astar.tag"),
        ('name: ok\nplanners: {astar: {"\\ud801": 1}}', "planners.astar: key"),
    ],
)
def test_a_lone_surrogate_in_a_suite_is_one_line(tmp_path, line, field):
    suite = tmp_path / "s.yaml"
    suite.write_text(
        f"{line}\nseed: 1\ncount: 3\n"
        "map: {generator: random, size: 8, density: 0.1}\nbudget: {time_s: 1.0}\n"
    )
    db = tmp_path / "db.sqlite"
    proc = run_cli("run", str(suite), "--planners", "astar", "--db", str(db))
    assert "lone surrogate" in one_line_error(proc, str(suite), field)
    assert not db.exists() or db.stat().st_size == 0 or _runs(db) == 0


def _runs(db: Path) -> int:
    with contextlib.closing(sqlite3.connect(db)) as conn:
        return conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]


# --- long names --------------------------------------------------------------------------


def test_long_suite_names_export_to_distinct_short_logs(tmp_path):
    db = tmp_path / "db.sqlite"
    for seed, tail in enumerate("ab", start=1):  # another seed: another hash, another log
        suite = tmp_path / f"{tail}.yaml"
        suite.write_text(
            f"name: {'n' * 300}{tail}\nseed: {seed}\ncount: 3\n"
            "map: {generator: random, size: 8, density: 0.1}\nbudget: {time_s: 1.0}\n"
        )
        assert run_cli("run", str(suite), "--planners", "astar", "--db", str(db)).returncode == 0
    out = tmp_path / "ex"
    proc = _export(db, out)
    assert proc.returncode == 0, proc.stderr
    names = sorted(os.listdir(out))
    assert len(names) == 2 and all(n.startswith("n" * 100) and n.endswith(".log") for n in names)
    assert all(len(n.encode()) <= 255 for n in names)


@pytest.mark.parametrize("command", ["leaderboard", "export"])
def test_a_long_out_name_is_written_and_rewritten(tmp_path, db, command):
    out = tmp_path / ("é" * 115)  # 230 bytes
    write = _leaderboard if command == "leaderboard" else _export
    for _ in range(2):  # a second write replaces the first (a staging folder beside it again)
        proc = write(db, out)
        assert proc.returncode == 0, proc.stderr
    assert out.is_dir() and os.listdir(out)
    assert _hidden_beside(out) == []


def test_a_killed_writers_long_staging_folder_is_swept(tmp_path):
    """What ``staging.make`` names for a long output, ``sweep`` recognises (a writer gone)."""
    from gridbench import staging

    target = tmp_path / ("o" * 250)
    made = staging.make(target, "export")
    assert len(made.name.encode()) <= 255
    assert made.name.startswith(".ooo") and made.name.split(".")[1].count("~") == 1
    gone = made.name.replace(f"-{os.getpid()}-", "-999999999-", 1)
    made.rename(made.with_name(gone))
    assert [p.name for p in staging.sweep(target, "export")] == [gone]
