"""Found by the second red-team pass over issue 40's fixes: a config number too large for a
float, a non-UTF-8 ``forget`` argument, a damaged ``entry_points.txt`` in any installed
package. Each is one line and exit 2, with nothing stored."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
from conftest import cli_env, one_line_error, run_cli, write_suite

SUITE = """
name: tiny
seed: 3
count: 3
map: {generator: random, size: 8, density: 0.2}
scenario: {max_distance: 25}
budget: {time_s: 1.0, max_steps: 25}
"""


@pytest.mark.parametrize(
    "flags",
    [("--config", 'astar={"max_expansions": 1e999}'), ("--set", "astar.max_expansions=1e999")],
)
def test_a_config_number_too_large_for_a_float_is_refused_before_anything_is_stored(
    tmp_path: Path, flags: tuple[str, str]
):
    suite = write_suite(tmp_path / "tiny.yaml", SUITE)
    db = tmp_path / "r.sqlite"
    ok = run_cli("run", str(suite), "--planners", "bfs", "--db", str(db), "--no-progress")
    assert ok.returncode == 0, ok.stderr
    proc = run_cli("run", str(suite), "--planners", "astar", *flags, "--db", str(db))
    one_line_error(proc, "max_expansions")
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT planner FROM runs").fetchall() == [("bfs",)]
    board = run_cli("leaderboard", "--db", str(db), "--out", str(tmp_path / "board"))
    assert board.returncode == 0, board.stderr


def test_forget_refuses_a_name_that_is_not_utf8(tmp_path: Path):
    proc = run_cli("forget", "--db", str(tmp_path / "r.sqlite"), "--planner", "a\udcff", "--yes")
    one_line_error(proc, "not valid UTF-8")


def test_a_damaged_entry_points_file_is_one_line(tmp_path: Path):
    info = tmp_path / "site" / "bad-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: bad\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[gridbench.planners]\nnoequals\n")
    proc = run_cli("planners", env=cli_env(tmp_path / "site"))
    one_line_error(proc, "entry points cannot be read")
