"""Hostile inputs, round three, the cases a second red-team pass found open: a third-party entry
point inside the built-in ``ompl`` family's names, plugin code that ends the process
(``os._exit``, ``os.abort``) in the driver, a family whose ``describe()`` misbehaves asked for by
``show --planner``, ``leaderboard --force`` into a folder with other files (no staging folder
left), the leaderboard under a tiny file size limit, a checkpoint that is a device, a planner
that raises ``SystemExit`` in ``--in-process`` runs, and control characters in CSV cells. All
through the CLI with a plugin written here."""

from __future__ import annotations

import csv
import resource
import sqlite3
import subprocess
from pathlib import Path

import pytest
from conftest import (
    ROOT,
    clean,
    cli_command,
    cli_env,
    one_line_error,
    run_cli,
    write_plugin,
)
from test_hostile_plugins import _stored
from test_hostile_plugins4 import PLUGIN

EXTRA = """
import sys


def exits():
    '''Exiting factory.'''
    os._exit(3)


def aborts():
    '''Aborting factory.'''
    os.abort()


def exits_quietly():
    '''Exits, catches what stopped it, and builds.'''
    try:
        os._exit(5)
    except BaseException:
        pass
    return Walker()


class PlanExits(Walker):
    def plan(self, problem, budget, rng):
        raise SystemExit(0)


class PrepareExits(Walker):
    def prepare(self, grid, moves):
        sys.exit(4)


def plan_exits():
    '''Exits in plan().'''
    return PlanExits()


def prepare_exits():
    '''Exits in prepare().'''
    return PrepareExits()


class Shouts(Walker):
    def plan(self, problem, budget, rng):
        raise ValueError('\\x1b[2J\\x00\\u202egnp.live =cmd|calc')


def shouts():
    '''Raises with terminal escapes in its message.'''
    return Shouts()
"""

ENTRY_POINTS = {
    "h5-ok": "h5plug:ok",
    "h5-exits": "h5plug:exits",
    "h5-aborts": "h5plug:aborts",
    "h5-exits-quietly": "h5plug:exits_quietly",
    "h5-plan-exits": "h5plug:plan_exits",
    "h5-prepare-exits": "h5plug:prepare_exits",
    "h5-shouts": "h5plug:shouts",
}


def _site(tmp_path: Path, entry_points: dict[str, str] = ENTRY_POINTS) -> Path:
    return write_plugin(tmp_path / "site", "h5plug", entry_points, PLUGIN + EXTRA)


def _env(site: Path, timeout_s: str = "5") -> dict[str, str]:
    return {**cli_env(site), "GRIDBENCH_IMPORT_TIMEOUT_S": timeout_s}


@pytest.fixture
def suite(tiny_suite: Path) -> Path:
    return tiny_suite


def _run(suite: Path, planners: str, env: dict[str, str], db: Path, *more: str):
    return run_cli(
        "run", str(suite), "--planners", planners, "--db", str(db), "--no-progress", *more,
        env=env, timeout=60,
    )  # fmt: skip


# --- a family's names are the family's -------------------------------------------------------


def test_a_third_party_entry_point_cannot_take_a_member_of_the_ompl_family(tmp_path, suite):
    site = _site(
        tmp_path, {"ompl:RRT": "h5plug:ok", "ompl:Mine": "h5plug:ok", "h5-ok": "h5plug:ok"}
    )
    proc = run_cli("planners", env=_env(site), timeout=60)
    clean(proc)
    lines = {line.split()[0]: line for line in proc.stdout.splitlines() if line.strip()}
    assert proc.stdout.count("\nompl:RRT ") == 1, proc.stdout  # listed once: the family's
    assert "OMPL" in lines["ompl:RRT"] and "Plain walker" not in lines["ompl:RRT"]
    fenced = "unavailable: name is in gridbench's own planner family 'ompl:*'"
    assert fenced in lines["ompl:RRT@h5plug"], lines["ompl:RRT@h5plug"]
    assert fenced in lines["ompl:Mine@h5plug"], lines["ompl:Mine@h5plug"]
    assert "ompl:Mine" not in lines
    db = tmp_path / "o.sqlite"
    ran = _run(suite, "ompl:RRT@h5plug,h5-ok", _env(site), db)
    clean(ran)
    assert "skipping planner 'ompl:RRT@h5plug'" in ran.stderr, ran.stderr
    assert set(_stored(db)) == {"h5-ok"}


# --- plugin code that would end the driver ---------------------------------------------------


@pytest.mark.parametrize(
    ("planner", "called"),
    [("h5-exits", "os._exit(3)"), ("h5-aborts", "os.abort()"), ("h5-exits-quietly", "os._exit(5)")],
)
def test_a_factory_that_ends_its_process_fails_its_queries_and_the_run_goes_on(
    tmp_path, suite, planner, called
):
    db = tmp_path / "x.sqlite"
    proc = _run(suite, f"{planner},h5-ok", _env(_site(tmp_path)), db)
    clean(proc)
    assert "Best on success" in proc.stdout  # the summary: the driver lived on
    stored = _stored(db)
    assert [s for s, _ in stored["h5-ok"]] == ["ok"] * 3
    assert [s for s, _ in stored[planner]] == ["error"] * 3
    for _, reason in stored[planner]:
        assert f"its factory called {called}, which would have ended gridbench" in reason, reason


def test_show_refuses_a_factory_that_ends_its_process_in_one_line(tmp_path, suite):
    png = tmp_path / "x.png"
    proc = run_cli(
        "show", str(suite), "--planner", "h5-exits", "--png", str(png),
        env=_env(_site(tmp_path)), timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "gridbench: error: --planner h5-exits: cannot build it: its factory called "
        "os._exit(3), which would have ended gridbench"
    ]
    assert not png.exists()


def test_an_import_that_calls_os_exit_makes_the_planner_unavailable(tmp_path, suite):
    site = write_plugin(
        tmp_path / "site", "h5exit", {"h5-gone": "h5exit:make"}, "import os\nos._exit(7)\n"
    )
    site = write_plugin(site, "h5plug", {"h5-ok": "h5plug:ok"}, PLUGIN + EXTRA)
    proc = run_cli("planners", env=_env(site), timeout=60)
    clean(proc)
    (line,) = [x for x in proc.stdout.splitlines() if x.startswith("h5-gone")]
    assert "unavailable: importing it called os._exit(7), which would have ended gridbench" in line


@pytest.mark.parametrize("planner", ["h5-plan-exits", "h5-prepare-exits"])
def test_systemexit_from_planner_code_in_process_is_its_queries_error(tmp_path, suite, planner):
    db = tmp_path / "i.sqlite"
    proc = _run(suite, f"{planner},h5-ok", _env(_site(tmp_path)), db, "--in-process")
    clean(proc)
    assert "Best on success" in proc.stdout, proc.stdout
    stored = _stored(db)
    assert [s for s, _ in stored["h5-ok"]] == ["ok"] * 3
    where = "plan() raised SystemExit: 0" if planner == "h5-plan-exits" else "prepare() raised"
    assert [s for s, _ in stored[planner]] == ["error"] * 3
    assert all(where in r for _, r in stored[planner]), stored[planner]


# --- show asks what run asks -----------------------------------------------------------------


def test_show_refuses_a_member_of_a_family_whose_describe_sleeps(tmp_path, suite):
    site = write_plugin(
        tmp_path / "site",
        "h4plug",
        {"fam:*": "h4plug:describe_sleeps", "h4-ok": "h4plug:ok"},
        PLUGIN,
    )
    png = tmp_path / "f.png"
    proc = run_cli(
        "show", str(suite), "--planner", "fam:one", "--png", str(png),
        env=_env(site, "1"), timeout=60,
    )  # fmt: skip
    one_line_error(proc, "--planner: planner 'fam:one' is unavailable", "describe() took more")
    assert not png.exists()


# --- outputs ---------------------------------------------------------------------------------


def _suites_db(tmp_path: Path, suite: Path) -> Path:
    db = tmp_path / "lb.sqlite"
    clean(_run(suite, "astar,bfs", cli_env(), db))
    return db


@pytest.mark.slow
def test_leaderboard_force_into_a_folder_with_other_files_leaves_no_staging_folder(tmp_path, suite):
    db = _suites_db(tmp_path, suite)
    where = tmp_path / "place"
    out = where / "board"
    out.mkdir(parents=True)
    (out / "notes.txt").write_text("mine\n")
    for _ in range(2):
        proc = run_cli("leaderboard", "--db", str(db), "--out", str(out), "--force", timeout=120)
        clean(proc)
        assert sorted(p.name for p in where.iterdir()) == ["board"]
        assert (out / "notes.txt").read_text() == "mine\n"
        assert (out / "index.html").is_file() and (out / "plots").is_dir()


def _limited(bytes_: int):
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (bytes_, bytes_))

    return limit


def test_the_leaderboard_under_a_tiny_file_size_limit_says_so(tmp_path, suite):
    db = _suites_db(tmp_path, suite)
    before = db.read_bytes()
    out = tmp_path / "board"
    proc = subprocess.run(
        cli_command("leaderboard", "--db", str(db), "--out", str(out)),
        capture_output=True, text=True, env=cli_env(), cwd=ROOT, timeout=120,
        preexec_fn=_limited(20 * 1024),
    )  # fmt: skip
    one_line_error(proc, str(db), "ulimit -f", "20480 bytes")
    assert not out.exists()
    assert db.read_bytes() == before


@pytest.mark.parametrize(("target", "kind"), [("/dev/zero", "a device"), ("folder", "a folder")])
def test_a_checkpoint_that_is_not_a_regular_file_is_named_for_what_it_is(tmp_path, target, kind):
    if target == "folder":
        target = str(tmp_path)
    db = tmp_path / "c.sqlite"
    proc = run_cli(
        "run", str(ROOT / "suites" / "random_8x8.yaml"), "--planners", "dqn",
        "--checkpoint", f"dqn={target}", "--db", str(db), "--no-progress", timeout=60,
    )  # fmt: skip
    one_line_error(proc, f"--checkpoint dqn={target}", f"checkpoint file is {kind}")
    assert not db.exists()


def test_csv_cells_hold_no_raw_control_or_bidi_characters(tmp_path, suite):
    db = tmp_path / "s.sqlite"
    clean(_run(suite, "h5-shouts,h5-ok", _env(_site(tmp_path)), db))
    with sqlite3.connect(db) as conn:  # stored escaped; a database edited elsewhere may not be
        reasons = [r[0] for r in conn.execute("SELECT reason FROM results WHERE status='error'")]
        assert reasons and all("\x1b" not in r and "\\x1b" in r for r in reasons)
        raw = "\x1b[2J\x00\u202egnp.live =cmd|calc"
        conn.execute("UPDATE results SET reason = ? WHERE status = 'error'", (raw,))
        conn.execute("UPDATE runs SET suite = ? ", ("\u202etiny\x1b]0;t\x07",))
    out = tmp_path / "board"
    clean(run_cli("leaderboard", "--db", str(db), "--out", str(out), timeout=120))
    files = [out / "summary.csv", out / "failures.csv", *sorted((out / "results").glob("*.csv"))]
    seen = ""
    for f in files:
        text = f.read_text(encoding="utf-8")
        for bad in ("\x1b", "\x00", "\u202e"):
            assert bad not in text, (f.name, bad)
        with open(f, newline="", encoding="utf-8") as fh:
            cells = [cell for row in csv.reader(fh) for cell in row]
        seen += "\n".join(c for c in cells if "gnp.live" in c)
    assert "\\x1b[2J\\x00\\u202egnp.live =cmd|calc" in seen, seen
    summary = (out / "summary.csv").read_text(encoding="utf-8")
    assert "\\u202etiny\\x1b]0;t\\x07" in summary, summary


@pytest.mark.parametrize("command", ["leaderboard", "forget", "export"])
@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_a_database_that_is_not_a_regular_file_is_named_for_what_it_is(tmp_path, command, kind):
    import os

    db = tmp_path / "db"
    if kind == "fifo":
        os.mkfifo(db)
    else:
        db.mkdir()
    more = {
        "leaderboard": ["--out", str(tmp_path / "board")],
        "forget": ["--planner", "astar"],
        "export": ["--out", str(tmp_path / "logs"), "--format", "ompl"],
    }[command]
    proc = run_cli(command, "--db", str(db), *more, timeout=60)
    what = "a FIFO (named pipe)" if kind == "fifo" else "a folder"
    one_line_error(proc, f"{db}: results database file is {what}, not a regular file")
