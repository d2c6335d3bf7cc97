"""Red-team probe of "Hostile inputs, round three": cases that still break its promises.

Every test asserts the promised behaviour (bad input: one line naming the file, field or value,
exit 2, no traceback; nothing already written lost; no hang; a misbehaving planner recorded as a
failure with its reason while the run goes on) and fails now: each is marked
``xfail(strict=True)`` with what happens instead, so the suite stays green and a fix shows up
as an XPASS to remove the marker from.
"""

from __future__ import annotations

import os
import resource
import sqlite3
import subprocess
from pathlib import Path

import pytest
from conftest import cli_command, cli_env, one_line_error, run_cli, write_plugin, write_suite

#: Each of these waits on a real failure (timeouts among them: 82 s in all), so the list of open
#: breakages runs on request: ``GRIDBENCH_PROBE=1 pytest tests/test_hostile_round3_probe.py``.
pytestmark = pytest.mark.skipif(
    os.environ.get("GRIDBENCH_PROBE") != "1",
    reason="issue 40's open breakages (strict xfail); GRIDBENCH_PROBE=1 runs them",
)

PLUGIN = """
import os
import sys
import time

from gridbench.api import PlanResult
from gridbench.moves import STEPS
from gridbench.oracle import distances


def optimal(problem):
    cost = distances(problem.grid, problem.goal, problem.moves)
    cell, path = problem.start, [problem.start]
    while cell != problem.goal:
        r, c = cell
        options = [(r + dr, c + dc) for dr, dc in STEPS[problem.moves]
                   if 0 <= r + dr < cost.shape[0] and 0 <= c + dc < cost.shape[1]]
        cell = min(options, key=lambda x: cost[x])
        path.append(cell)
    return path


class Probe:
    def __init__(self, how):
        self.how = how

    def plan(self, problem, budget, rng):
        how = self.how
        if how == 'info-nan':
            return PlanResult(path=optimal(problem), info={'x': float('nan')})
        if how == 'keyboard-interrupt':
            raise KeyboardInterrupt
        if how == 'exit':
            sys.exit(0)
        if how == 'sleep':
            time.sleep(600)
        if how == 'print-esc':
            print('\\x1b[2J\\x1b]0;pwned\\x07 plan says hi')
        return PlanResult(path=optimal(problem))


def make(how='ok'):
    '''Probe planner.'''
    return Probe(how)


def plan_exit():
    return Probe('exit')


def plan_sleep():
    return Probe('sleep')


def factory_exit():
    sys.exit(4)


def factory_sleep():
    time.sleep(600)


def factory_print():
    print('\\x1b[2J\\x1b]0;pwned\\x07 factory says hi')
    return Probe('ok')


class Family:
    def names(self):
        print('\\x1b[2J\\x1b]0;pwned\\x07 names says hi')
        return ['one']

    def make(self, name, **config):
        return Probe('ok')


family = Family()
"""

ENTRY_POINTS = {
    "probe": "probeplug:make",
    "probe-plan-exit": "probeplug:plan_exit",
    "probe-plan-sleep": "probeplug:plan_sleep",
    "probe-factory-exit": "probeplug:factory_exit",
    "probe-factory-sleep": "probeplug:factory_sleep",
    "probe-factory-print": "probeplug:factory_print",
}


@pytest.fixture
def suite(tmp_path: Path) -> Path:
    return write_suite(
        tmp_path / "tiny.yaml",
        """
        name: tiny
        seed: 3
        count: 3
        map: {generator: random, size: 8, density: [0.1, 0.3]}
        scenario: {max_distance: 25}
        budget: {time_s: 1.0, max_steps: 25}
        """,
    )


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    return cli_env(write_plugin(tmp_path / "site", "probeplug", ENTRY_POINTS, PLUGIN))


@pytest.fixture
def db(tmp_path: Path, suite: Path) -> Path:
    """A results database of astar and bfs on the tiny suite."""
    path = tmp_path / "base.sqlite"
    proc = run_cli("run", str(suite), "--planners", "astar,bfs", "--db", str(path), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    return path


def no_traceback_or_one_line(proc: subprocess.CompletedProcess) -> None:
    """The damaged-database promise: the command works (0), or says so in one line (2)."""
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert proc.returncode in (0, 2), (proc.returncode, proc.stderr[-2000:])
    if proc.returncode == 2:
        one_line_error(proc)


# --- class 1: planner output that poisons the store --------------------------------------


@pytest.mark.xfail(
    strict=True,
    reason="info={'x': nan} is stored as the non-JSON text NaN; afterwards leaderboard and "
    "export refuse the whole database as damaged (exit 2)",
)
def test_nan_in_a_planners_info_does_not_poison_the_store(tmp_path, suite, env):
    db = tmp_path / "nan.sqlite"
    ran = run_cli(
        "run", str(suite), "--planners", "probe", "--set", "probe.how=info-nan",
        "--db", str(db), "--no-progress", env=env,
    )  # fmt: skip
    assert ran.returncode == 0, ran.stderr
    board = run_cli("leaderboard", "--db", str(db), "--out", str(tmp_path / "board"), env=env)
    assert board.returncode == 0, board.stderr
    assert (tmp_path / "board" / "summary.csv").is_file()


@pytest.mark.xfail(
    strict=True,
    reason="plan() raising KeyboardInterrupt in a worker prints multiprocessing's traceback "
    "(one per query) and is stored as 'crash: the worker exited with code 1'",
)
def test_keyboard_interrupt_in_plan_is_a_failure_with_its_reason(tmp_path, suite, env):
    db = tmp_path / "ki.sqlite"
    proc = run_cli(
        "run", str(suite), "--planners", "probe", "--set", "probe.how=keyboard-interrupt",
        "--db", str(db), "--no-progress", env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    with sqlite3.connect(db) as conn:
        reasons = [r for (r,) in conn.execute("SELECT reason FROM results")]
    assert len(reasons) == 3 and all("KeyboardInterrupt" in r for r in reasons), reasons


# --- class 3/4: plugin code printing ESC sequences ----------------------------------------


@pytest.mark.xfail(
    strict=True,
    reason="what a factory prints reaches the terminal raw (import-time prints are escaped)",
)
def test_what_a_factory_prints_is_shown_escaped(suite, env, tmp_path):
    proc = run_cli(
        "run", str(suite), "--planners", "probe-factory-print,astar",
        "--db", str(tmp_path / "p.sqlite"), "--no-progress", env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "\x1b" not in proc.stdout + proc.stderr


@pytest.mark.xfail(
    strict=True,
    reason="what plan() prints in a worker reaches the terminal raw (import-time prints are "
    "escaped)",
)
def test_what_plan_prints_is_not_passed_raw_to_the_terminal(suite, env, tmp_path):
    proc = run_cli(
        "run", str(suite), "--planners", "probe", "--set", "probe.how=print-esc",
        "--db", str(tmp_path / "p.sqlite"), "--no-progress", env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "\x1b" not in proc.stdout + proc.stderr


@pytest.mark.xfail(
    strict=True, reason="what a family's names() prints reaches `gridbench planners` raw"
)
def test_what_a_familys_names_prints_is_shown_escaped(tmp_path):
    site = write_plugin(tmp_path / "fam", "probeplug", {"probefam:*": "probeplug:family"}, PLUGIN)
    proc = run_cli("planners", env=cli_env(site), timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "probefam:one" in proc.stdout
    assert "\x1b" not in proc.stdout + proc.stderr


@pytest.mark.xfail(
    strict=True,
    reason="variation selectors (U+FE0F) are not refused in planner names: 'astar\\ufe0f' is "
    "listed available and shows as 'astar'",
)
def test_a_name_with_an_invisible_variation_selector_is_refused(tmp_path):
    site = write_plugin(tmp_path / "vs", "probeplug", {"astar\ufe0f": "probeplug:make"}, PLUGIN)
    proc = run_cli("planners", env=cli_env(site), timeout=60)
    assert proc.returncode == 0, proc.stderr
    line = next(x for x in proc.stdout.splitlines() if x.startswith("astar") and "Probe" in x)
    assert "\ufe0f" not in line and "unavailable" in line, line


# --- factories and plan() without a bound ----------------------------------------------------


@pytest.mark.xfail(
    strict=True,
    reason="a factory runs in the driver (runner.prepare -> registry.build) with no time bound: "
    "the run hangs (an import is bounded by $GRIDBENCH_IMPORT_TIMEOUT_S, a factory is not)",
)
def test_a_sleeping_factory_does_not_hang_the_run(suite, env, tmp_path):
    env = {**env, "GRIDBENCH_IMPORT_TIMEOUT_S": "1"}
    proc = run_cli(
        "run", str(suite), "--planners", "probe-factory-sleep,astar",
        "--db", str(tmp_path / "s.sqlite"), "--no-progress", env=env, timeout=8,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "astar" in proc.stdout


# --- show --planner -------------------------------------------------------------------------


@pytest.mark.xfail(
    strict=True,
    reason="show --planner lets NotApplicable from a shipped planner's factory escape: traceback",
)
def test_show_planner_that_does_not_apply_is_one_line(suite, tmp_path):
    proc = run_cli(
        "show", str(suite), "--planner", "jps-plus", "--png", str(tmp_path / "j.png"), timeout=60
    )
    one_line_error(proc, "jps-plus")


@pytest.mark.xfail(
    strict=True,
    reason="show --planner: a factory raising SystemExit is a PluginMisbehaved traceback",
)
def test_show_planner_whose_factory_exits_is_one_line(suite, env, tmp_path):
    proc = run_cli(
        "show", str(suite), "--planner", "probe-factory-exit", "--png", str(tmp_path / "x.png"),
        env=env, timeout=60,
    )  # fmt: skip
    one_line_error(proc, "probe-factory-exit")


@pytest.mark.xfail(
    strict=True,
    reason="show --planner plans in the driver: sys.exit(0) in plan() ends show with exit 0, "
    "no PNG and no word",
)
def test_show_planner_whose_plan_exits_still_draws(suite, env, tmp_path):
    png = tmp_path / "x.png"
    proc = run_cli(
        "show", str(suite), "--planner", "probe-plan-exit", "--png", str(png), env=env, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    assert png.is_file() and "wrote" in proc.stdout


@pytest.mark.xfail(
    strict=True,
    reason="show --planner plans in the driver with no time limit: a sleeping plan() hangs it",
)
def test_show_planner_whose_plan_sleeps_does_not_hang(suite, env, tmp_path):
    png = tmp_path / "x.png"
    proc = run_cli(
        "show", str(suite), "--planner", "probe-plan-sleep", "--png", str(png), env=env, timeout=8
    )
    assert proc.returncode == 0, proc.stderr
    assert png.is_file()


# --- class 5: damaged databases, disk full -------------------------------------------------

DEEP = "[" * 100_000


@pytest.mark.xfail(
    strict=True,
    reason="deeply nested JSON in runs.trained_on: leaderboard RecursionError traceback; in "
    "runs.suite_content: export RecursionError traceback",
)
@pytest.mark.parametrize(
    ("column", "command"), [("trained_on", "leaderboard"), ("suite_content", "export")]
)
def test_deeply_nested_json_in_the_new_run_columns_is_no_traceback(tmp_path, db, column, command):
    with sqlite3.connect(db) as conn:
        conn.execute(f"UPDATE runs SET {column} = ? WHERE id = 1", ('{"a":' + DEEP + "}",))
    out = str(tmp_path / "out")
    args = ["--format", "ompl"] if command == "export" else []
    no_traceback_or_one_line(run_cli(command, *args, "--db", str(db), "--out", out))


@pytest.mark.xfail(strict=True, reason="a database without its nodes table: traceback")
@pytest.mark.parametrize("command", ["leaderboard", "export"])
def test_a_database_missing_its_nodes_table_is_no_traceback(tmp_path, db, command):
    with sqlite3.connect(db) as conn:
        conn.execute("DROP TABLE nodes")
    args = ["--format", "ompl"] if command == "export" else []
    proc = run_cli(command, *args, "--db", str(db), "--out", str(tmp_path / "out"))
    no_traceback_or_one_line(proc)


@pytest.mark.xfail(
    strict=True,
    reason="leaderboard on a full disk (RLIMIT_FSIZE): OSError [Errno 27] traceback, exit 1",
)
def test_leaderboard_on_a_full_disk_is_one_line(tmp_path, db):
    def small_files() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (60 * 1024, resource.RLIM_INFINITY))

    out = tmp_path / "board"
    proc = subprocess.run(
        cli_command("leaderboard", "--db", str(db), "--out", str(out)),
        capture_output=True, text=True, env=cli_env(), timeout=60, preexec_fn=small_files,
    )  # fmt: skip
    one_line_error(proc)
    assert not out.exists()


@pytest.mark.xfail(
    strict=True,
    reason="a results database at one of the leaderboard's file names in a folder it wrote "
    "(runs.jsonl, journal_mode=delete) is replaced by that file: the database is lost",
)
def test_leaderboard_never_overwrites_the_database_it_reads(tmp_path, db):
    out = tmp_path / "board"
    assert run_cli("leaderboard", "--db", str(db), "--out", str(out)).returncode == 0
    inside = out / "runs.jsonl"
    inside.write_bytes(db.read_bytes())
    with sqlite3.connect(inside) as conn:
        conn.execute("PRAGMA journal_mode=DELETE")
    run_cli("leaderboard", "--db", str(inside), "--out", str(out))
    assert inside.read_bytes().startswith(b"SQLite format 3\x00")


# --- class 6: names and values at the edges ------------------------------------------------


@pytest.mark.xfail(
    strict=True,
    reason="run --config / --set / forget --config with deeply nested JSON: RecursionError "
    "traceback",
)
@pytest.mark.parametrize("how", ["config", "set", "forget"])
def test_deeply_nested_json_options_are_one_line(tmp_path, suite, db, how):
    deep = "[" * 5000
    if how == "forget":
        args = ["forget", "--db", str(db), "--config", deep, "--yes"]
    else:
        option = ["--config", 'astar={"x": ' + deep] if how == "config" else []
        option = option or ["--set", "astar.max_expansions=" + deep]
        args = ["run", str(suite), "--planners", "astar", "--db", str(db), "--no-progress"]
        args += option
    one_line_error(run_cli(*args))


@pytest.mark.xfail(
    strict=True,
    reason="a suite name holding a lone surrogate ('\\ud800' in YAML) passes the suite check "
    "and fails storing the run: UnicodeEncodeError traceback",
)
def test_a_suite_name_with_a_lone_surrogate_is_one_line(tmp_path):
    suite = tmp_path / "s.yaml"
    suite.write_text(
        'name: "\\ud800"\nseed: 1\ncount: 3\n'
        "map: {generator: random, size: 8, density: 0.1}\nbudget: {time_s: 1.0}\n"
    )
    proc = run_cli("run", str(suite), "--planners", "astar", "--db", str(tmp_path / "db.sqlite"))
    one_line_error(proc, "name")


@pytest.mark.xfail(
    strict=True,
    reason="export names its log after the suite without shortening it: a 300-character suite "
    "name (accepted by run, rendered by leaderboard) makes export fail with '--out ...: cannot "
    "write there: File name too long'",
)
def test_a_long_suite_name_exports(tmp_path):
    suite = tmp_path / "s.yaml"
    suite.write_text(
        f"name: {'n' * 300}\nseed: 1\ncount: 3\n"
        "map: {generator: random, size: 8, density: 0.1}\nbudget: {time_s: 1.0}\n"
    )
    db = tmp_path / "db.sqlite"
    assert run_cli("run", str(suite), "--planners", "astar", "--db", str(db)).returncode == 0
    proc = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(tmp_path / "ex"))
    assert proc.returncode == 0, proc.stderr


@pytest.mark.xfail(
    strict=True,
    reason="a legal 230-character --out name fails ('File name too long'): the hidden staging "
    "folder .NAME.KIND-PID-START-XXXX beside it is over 255 bytes",
)
@pytest.mark.parametrize("command", ["leaderboard", "export"])
def test_a_legal_long_out_name_is_written(tmp_path, db, command):
    out = tmp_path / ("o" * 230)
    args = ["--format", "ompl"] if command == "export" else []
    proc = run_cli(command, *args, "--db", str(db), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert out.is_dir() and os.listdir(out)
