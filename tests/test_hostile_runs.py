"""Hostile runs (issue 23, classes 4 and 6): stored outcomes a rerun can fix, canonical configs,
and Ray addresses (finite limits: test_cli.py; workers ending with their driver:
test_execution.py).

- A result a worker limit stopped (``--memory-limit-mb``, ``--grace``) is stored with the limit's
  value; a rerun under another value plans it again, one under the same value keeps it.
- A planner config must be JSON (a YAML ``!!set`` would give a new run key on every run).
- A Ray address that does not answer fails within seconds with one line.
"""

from __future__ import annotations

import importlib.util
import json
import sqlite3
import time
from pathlib import Path

import pytest
from conftest import cli_env, one_line_error, run_cli, write_plugin, write_suite

PLUGIN = """
import os
import time
from pathlib import Path


class Hungry:
    '''Holds some 300 MB for a moment, then answers as A* does.'''

    def __init__(self):
        from planners.astar import make

        self.inner = make()

    def plan(self, problem, budget, rng):
        hoard = b"x" * (300 << 20)
        time.sleep(0.3)
        del hoard
        return self.inner.plan(problem, budget, rng)


class Slow:
    '''Takes 0.3 s a query.'''

    def __init__(self):
        from planners.astar import make

        self.inner = make()

    def plan(self, problem, budget, rng):
        time.sleep(0.3)
        return self.inner.plan(problem, budget, rng)


def hungry(**config):
    return Hungry()


def slow(**config):
    return Slow()
"""


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    site = write_plugin(
        tmp_path / "site",
        "runplug",
        {"hungry-x": "runplug:hungry", "slow-x": "runplug:slow"},
        PLUGIN,
    )
    return cli_env(site)


def _suite(tmp_path: Path, count: int, time_s: float) -> Path:
    return write_suite(
        tmp_path / f"s{count}.yaml",
        f"""
        name: limits
        seed: 2
        count: {count}
        map: {{generator: random, size: 6, density: 0.2}}
        budget: {{time_s: {time_s}}}
        """,
    )


def _rows(db: Path) -> list[tuple]:
    with sqlite3.connect(db) as conn:
        return conn.execute(
            "SELECT runs.id, status, info FROM results JOIN runs ON runs.id = run_id "
            "ORDER BY runs.id, scenario_index"
        ).fetchall()


def _run(env, suite, db, *flags):
    proc = run_cli(
        "run", str(suite), "--db", str(db), "--no-progress", *flags, env=env, timeout=180
    )
    assert proc.returncode == 0, proc.stderr
    return proc


@pytest.mark.slow
def test_memory_limit_failures_are_retried_under_another_limit(tmp_path, env):
    suite, db = _suite(tmp_path, 3, 5.0), tmp_path / "r.sqlite"
    _run(env, suite, db, "--planners", "hungry-x", "--memory-limit-mb", "150")
    rows = _rows(db)
    assert [r[1] for r in rows] == ["memory"] * 3
    assert all(json.loads(r[2]) == {"stopped_by_limit": {"memory_mb": 150.0}} for r in rows)
    # The same limit: the same outcome, kept ("already stored" is right).
    proc = _run(env, suite, db, "--planners", "hungry-x", "--memory-limit-mb", "150")
    assert "3 results already in the database, 0 new" in proc.stdout
    assert "planned again" not in proc.stdout
    # Another limit: planned again into the same run, and now they succeed.
    proc = _run(env, suite, db, "--planners", "hungry-x", "--memory-limit-mb", "2000")
    assert "3 queries stopped by a limit" in proc.stdout and "planned again" in proc.stdout
    rows = _rows(db)
    assert [r[1] for r in rows] == ["ok"] * 3 and len({r[0] for r in rows}) == 1
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT COUNT(*), MIN(finished) FROM runs").fetchone()[1] is not None


@pytest.mark.slow
def test_grace_failures_are_retried_and_other_failures_are_not(tmp_path, env):
    suite, db = _suite(tmp_path, 3, 0.1), tmp_path / "r.sqlite"
    _run(env, suite, db, "--planners", "slow-x", "--grace", "0.05")
    rows = _rows(db)
    assert [r[1] for r in rows] == ["timeout"] * 3
    assert json.loads(rows[0][2]) == {"stopped_by_limit": {"grace_s": 0.05}}
    # A longer grace lets plan() return: over the suite's budget, still a timeout, now the
    # suite's verdict (no limit recorded) ...
    _run(env, suite, db, "--planners", "slow-x", "--grace", "2")
    rows = _rows(db)
    assert [r[1] for r in rows] == ["timeout"] * 3 and all(r[2] == "{}" for r in rows)
    # ... which no other limit changes: kept.
    proc = _run(env, suite, db, "--planners", "slow-x", "--grace", "3")
    assert "3 results already in the database, 0 new" in proc.stdout


@pytest.mark.parametrize(
    "value, needle",
    [
        ("!!set {a, b}", "a set is not a JSON value"),  # the example
        ("{1: one}", "keys must be strings"),
        ("2024-01-01", "a date is not a JSON value"),
        ("[1, !!binary aGk=]", "weights[1]: a bytes is not a JSON value"),
        (".nan", "finite number"),
    ],
)
def test_planner_configs_hold_json_values_only(tmp_path, value, needle):
    suite = write_suite(
        tmp_path / "s.yaml",
        f"""
        name: configs
        count: 5
        map: {{generator: random, size: 6, density: 0.2}}
        planners:
          astar: {{weights: {value}}}
        """,
    )
    db = tmp_path / "r.sqlite"
    proc = run_cli("run", str(suite), "--planners", "astar", "--db", str(db), timeout=60)
    one_line_error(proc, str(suite), "planners.astar.weights", needle)
    assert not db.exists()


needs_ray = pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs ray")


@needs_ray
@pytest.mark.parametrize(
    "args",
    [
        ["run", "SUITE", "--planners", "astar", "--executor", "ray", "--ray-address",
         "127.0.0.1:1"],
        ["run", "SUITE", "--planners", "astar", "--executor", "ray", "--ray-address",
         "ray://127.0.0.1:1"],
        ["train", "dqn,pn-dqn", "--suite", "SUITE", "--steps", "100", "--executor", "ray",
         "--ray-address", "127.0.0.1:1"],
    ],
)  # fmt: skip
def test_a_ray_address_that_does_not_answer_fails_within_seconds(tmp_path, args):
    suite, db = _suite(tmp_path, 3, 1.0), tmp_path / "r.sqlite"
    argv = [str(suite) if a == "SUITE" else a for a in args]
    extra = ["--db", str(db)] if args[0] == "run" else []
    t0 = time.monotonic()
    proc = run_cli(*argv, *extra, timeout=60)
    assert time.monotonic() - t0 < 15
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("gridbench: error: ")]
    assert len(errors) == 1 and "cannot reach Ray at" in errors[0] and "127.0.0.1:1" in errors[0]
    assert not db.exists()


def test_check_address_leaves_auto_and_bare_hosts_to_ray():
    from gridbench.execution.ray_pool import check_address

    for address in ("auto", "local", "headnode", "ray://headnode"):
        check_address(address)  # nothing to probe: no error, no wait


@pytest.mark.parametrize("reply", [b"", b"HTTP/1.1 400 Bad Request\r\n\r\n"])
def test_an_address_that_accepts_but_is_not_ray_fails_within_seconds(reply):
    """A listener that is not a Ray cluster (a proxy, another service): the HTTP/2 probe sees no
    SETTINGS frame and says so, instead of Ray's minutes of retries."""
    import socket
    import threading
    import time

    from gridbench.errors import GridbenchError
    from gridbench.execution.ray_pool import check_address

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            conn.recv(64)
            if reply:
                conn.sendall(reply)
            time.sleep(2.5)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    started = time.monotonic()
    with pytest.raises(GridbenchError, match="does not answer as a Ray cluster"):
        check_address(f"127.0.0.1:{port}", timeout_s=1.0)
    assert time.monotonic() - started < 5
    server.close()
