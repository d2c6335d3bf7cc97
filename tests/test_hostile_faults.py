"""Hostile faults (issue 40, class 5): concurrency, faults and damaged databases, through the CLI.

- The same run started twice at once ends finished once all its results are in.
- A full disk (a file size limit, ``RLIMIT_FSIZE``) during ``leaderboard`` or ``export``: one
  line, exit 2, nothing stored lost, no partial export left.
- ``export`` writes atomically; a rerun into a folder holding only its own logs proceeds; a link
  planted in ``--out`` is never written through.
- Wrong-typed stored values, fuzzed with hypothesis: exit 0 or one line.

The store's own faults (``forget`` while a run writes, a full disk during ``run``, a read-only
file system, a wrong-typed value naming table, column and row) are in test_store.py.
"""

from __future__ import annotations

import contextlib
import io
import os
import resource
import shutil
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest
from conftest import (
    ROOT,
    cli_command,
    cli_env,
    one_line_error,
    run_cli,
    write_plugin,
    write_suite,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

PLUGIN = """
import os
import time


class Slow:
    '''Answers as A* does after 0.02 s; the STALL_AT-th call in a process (from the
    environment) sleeps STALL_S seconds first.'''

    def __init__(self):
        from planners.astar import make

        self.inner = make()
        self.calls = 0

    def plan(self, problem, budget, rng):
        self.calls += 1
        if self.calls == int(os.environ.get("STALL_AT", "0")):
            time.sleep(float(os.environ["STALL_S"]))
        time.sleep(0.02)
        return self.inner.plan(problem, budget, rng)


def slow(**config):
    return Slow()
"""


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    site = write_plugin(
        tmp_path / "site",
        "faultplug",
        {"slow-x": "faultplug:slow"},
        PLUGIN,
    )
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


def _query(db: Path, sql: str, *args) -> list[tuple]:
    with contextlib.closing(sqlite3.connect(db)) as conn:
        return conn.execute(sql, args).fetchall()


def _no_traceback(proc: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in proc.stderr, proc.stderr


def _stored_db(tmp_path: Path, count: int = 12, planner: str = "astar") -> Path:
    db = tmp_path / "r.sqlite"
    suite = _suite(tmp_path, count)
    proc = run_cli("run", str(suite), "--planners", planner, "--db", str(db), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    # The last writer closing removes the WAL and shared-memory files: a clean database.
    sqlite3.connect(db).close()
    return db


def _limited(max_bytes: int):
    """A ``preexec_fn``: files this process writes may grow to ``max_bytes`` (``ulimit -f``);
    Python ignores SIGXFSZ, so a write past it fails with EFBIG."""

    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, max_bytes))

    return apply


def _run_limited(max_bytes: int, *args: str, env=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        cli_command(*args),
        capture_output=True,
        text=True,
        env=env or cli_env(),
        cwd=ROOT,
        timeout=300,
        preexec_fn=_limited(max_bytes),
    )


# -- concurrency ------------------------------------------------------------------------------


@pytest.mark.slow
def test_the_same_run_started_twice_at_once_ends_finished(tmp_path, env):
    """Run A stores batches 1-7 (of 5 queries) then stalls on the last; run B stalls on its
    first query, then finds batches 1-7 stored (its results ignored) and stores batch 8; A's
    batch 8 is then ignored. Neither stored all 40 itself; the last to end must see them all."""
    suite, db = _suite(tmp_path, 40), tmp_path / "r.sqlite"
    args = cli_command("run", str(suite), "--planners", "slow-x", "--db", str(db), "--no-progress")
    procs = [
        subprocess.Popen(
            args,
            env={**env, "STALL_AT": at, "STALL_S": stall},
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        for at, stall in (("36", "9"), ("1", "3"))
    ]
    outs = [p.communicate(timeout=240) for p in procs]
    for proc, (_, err) in zip(procs, outs, strict=True):
        assert proc.returncode == 0, err.decode()
    rows = _query(db, "SELECT id, finished, (SELECT COUNT(*) FROM results) FROM runs")
    assert len(rows) == 1 and rows[0][2] == 40
    assert rows[0][1] is not None, "all 40 results are in but the run is not marked finished"


# -- full disk --------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_full_disk_while_writing_the_leaderboard_is_one_line(tmp_path):
    db = _stored_db(tmp_path)
    out = tmp_path / "board"
    proc = _run_limited(2048, "leaderboard", "--db", str(db), "--out", str(out))
    assert proc.returncode != 0
    _no_traceback(proc)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gridbench: error: "), proc.stderr
    assert _query(db, "SELECT COUNT(*) FROM results") == [(12,)]


@pytest.mark.slow
def test_a_full_disk_during_export_leaves_no_partial_log(tmp_path):
    db = _stored_db(tmp_path, count=1500)  # a log of some 80 KB
    out = tmp_path / "logs"
    # Room for SQLite's shared-memory file (32 KB), not for the log.
    proc = _run_limited(40 * 1024, "export", "--format", "ompl", "--db", str(db), "--out", str(out))
    one_line_error(proc, "cannot write there")
    assert not out.exists(), list(out.iterdir())
    assert not list(tmp_path.glob(".logs.export-*")), "the staging folder was left behind"
    again = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(out))
    assert again.returncode == 0, again.stderr


# -- export: atomic, resumable, no links ------------------------------------------------------


def test_export_reruns_into_its_own_logs_and_refuses_other_files(tmp_path):
    db = _stored_db(tmp_path)
    out = tmp_path / "logs"
    first = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(out))
    assert first.returncode == 0, first.stderr
    (log,) = out.iterdir()
    text = log.read_text()
    again = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert [p.name for p in out.iterdir()] == [log.name] and log.read_text() == text
    (out / "notes.txt").write_text("mine")
    refused = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(out))
    one_line_error(refused, "already holds files")
    assert (out / "notes.txt").read_text() == "mine"


def test_export_writes_through_no_link_planted_in_out(tmp_path):
    db = _stored_db(tmp_path)
    first = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(tmp_path / "a"))
    (name,) = [p.name for p in (tmp_path / "a").iterdir()]
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "logs"
    out.mkdir()
    (out / name).symlink_to(victim)
    proc = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(out))
    one_line_error(proc, "already holds files")
    assert victim.read_text() == "precious"
    assert first.returncode == 0


def _suites_db(tmp_path: Path, suites: int) -> Path:
    """A database of astar on ``suites`` suites of 30 scenarios (one export log each)."""
    db = tmp_path / "r.sqlite"
    for n in range(suites):
        suite = _suite(tmp_path, 30, name=f"s{n}", seed=n)
        proc = run_cli("run", str(suite), "--planners", "astar", "--db", str(db), "--no-progress")
        assert proc.returncode == 0, proc.stderr
    return db


def _export_signalled_when_staged(db: Path, out: Path, sig: int) -> subprocess.Popen:
    """``export`` into ``out``, sent ``sig`` as soon as its staging folder appears."""
    args = cli_command("export", "--format", "ompl", "--db", str(db), "--out", str(out))
    child = subprocess.Popen(args, cwd=ROOT, env=cli_env(), stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and child.poll() is None:
        if list(out.parent.glob(f".{out.name}.export-*")):
            child.send_signal(sig)
            break
        time.sleep(0.002)
    return child


@pytest.mark.slow
def test_sigterm_during_export_then_rerun_gives_every_log(tmp_path, env):
    db, out = _suites_db(tmp_path, 6), tmp_path / "logs"  # several logs, one per suite
    child = _export_signalled_when_staged(db, out, signal.SIGTERM)
    _, err = child.communicate(timeout=60)
    assert "Traceback" not in err
    assert child.returncode in (0, 130), err
    if out.exists():  # whole logs only, never a part of one
        for log in out.iterdir():
            assert log.read_text().endswith(".\n")
    again = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert len(list(out.iterdir())) == 6


def _dead_pid() -> int:
    child = subprocess.Popen(["true"])
    child.wait()
    return child.pid


@pytest.mark.slow
def test_kill_9_during_export_leaves_nothing_the_rerun_keeps(tmp_path):
    db, out = _suites_db(tmp_path, 4), tmp_path / "logs"
    child = _export_signalled_when_staged(db, out, signal.SIGKILL)
    child.communicate(timeout=60)
    # Where the kill came in time, a staging folder is left: of a writer that is gone.
    left = list(tmp_path.glob(".logs.export-*"))
    again = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert not list(tmp_path.glob(".logs.export-*")), left
    assert len(list(out.iterdir())) == 4


@pytest.mark.parametrize("command", ["export", "leaderboard"])
def test_staging_left_by_a_killed_writer_is_removed_and_a_live_ones_kept(tmp_path, command):
    db = _stored_db(tmp_path)
    out = tmp_path / "out"
    kind = "export" if command == "export" else "leaderboard"
    dead = tmp_path / f".out.{kind}-{_dead_pid()}-1-abc"
    dead.mkdir()
    (dead / "part.log").write_text("gridbench version 1, cut short")
    live = tmp_path / f".out.{kind}-{os.getpid()}-0-def"  # this test's own process: running
    live.mkdir()
    other = tmp_path / f".out.{kind}-notapid"  # not a name gridbench makes: never touched
    other.mkdir()
    args = ["--format", "ompl"] if command == "export" else []
    proc = run_cli(command, *args, "--db", str(db), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert not dead.exists() and live.is_dir() and other.is_dir()
    assert out.is_dir() and not [p for p in tmp_path.iterdir() if p.name.startswith(".out.x")]


# -- damaged values ---------------------------------------------------------------------------

stored_values = st.one_of(
    st.text(max_size=20),
    st.sampled_from(["", "{}", "[]", "null", "[[0, 0]]", "[1, 2]", '{"a": 1}', "nan", "1e999"]),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.binary(max_size=12),
)
COLUMNS = {
    "runs": (
        "suite", "suite_path", "suite_hash", "planner", "planner_config", "seed", "scenarios",
        "versions", "git_commit", "machine", "started", "finished", "planner_identity",
        "attempt", "train_steps", "train_time_s", "weights_path", "moves", "suite_content",
        "trained_on",
    ),
    "results": (
        "scenario_id", "scenario_index", "success", "status", "reason", "optimal",
        "path_length", "accuracy", "time_s", "expansions", "samples", "steps", "path", "info",
        "created", "calibration_s",
    ),
}  # fmt: skip
cells = st.sampled_from([(t, c) for t, cs in COLUMNS.items() for c in cs])


def _in_process(*args: str) -> tuple[int, str]:
    """``gridbench *args`` in this process: its exit code and stderr (no traceback escapes)."""
    from gridbench.cli import main

    err = io.StringIO()
    handlers = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM))
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(list(args))
    finally:
        signal.signal(signal.SIGINT, handlers[0])
        signal.signal(signal.SIGTERM, handlers[1])
    return code, err.getvalue()


@pytest.fixture(scope="module")
def healthy_db(tmp_path_factory) -> Path:
    return _stored_db(tmp_path_factory.mktemp("healthy"), count=8)


@settings(
    max_examples=15,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(damage=st.lists(st.tuples(cells, stored_values), min_size=1, max_size=3))
@pytest.mark.slow
def test_fuzzed_stored_values_give_exit_0_or_one_line(healthy_db, tmp_path, damage):
    work = tmp_path / f"fuzz-{time.monotonic_ns()}"
    work.mkdir()
    db = work / "r.sqlite"
    shutil.copy(healthy_db, db)
    with contextlib.closing(sqlite3.connect(db)) as conn:
        for (table, column), value in damage:
            key = "id" if table == "runs" else "rowid"
            try:
                conn.execute(
                    f"UPDATE {table} SET {column} = ? WHERE {key} = "
                    f"(SELECT MIN({key}) FROM {table})",
                    (value,),
                )
            except sqlite3.IntegrityError:
                pass  # NULL where NOT NULL holds, a duplicate key: SQLite refuses it itself
        conn.commit()
    for args in (
        ("export", "--format", "ompl", "--db", str(db), "--out", str(work / "logs")),
        ("leaderboard", "--db", str(db), "--out", str(work / "board")),
    ):
        code, err = _in_process(*args)
        assert code in (0, 2), (args[0], code, err)
        assert "Traceback" not in err
        if code == 2:
            lines = err.splitlines()
            assert len(lines) == 1 and lines[0].startswith("gridbench: error: "), err
