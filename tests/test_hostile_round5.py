"""Hostile inputs, round five (issue 40, a third red-team pass): what a planner does to the worker
process it runs in, stays in that process and is not charged to the next planner; a planner's
children do not outlive the run; exceptions that cannot be printed; a plugin import that leaves
the driver's exit, umask, recursion limit or signal mask changed; trainers' names, prints and
thread counts; stdout that cannot take what gridbench prints; names that make a file name start
with ``-``. All through the CLI, with plugins written here."""

from __future__ import annotations

import contextlib
import os
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest
from conftest import (
    ORACLE_WALK,
    clean,
    cli_command,
    cli_env,
    one_line_error,
    run_cli,
    write_plugin,
    write_suite,
)

LEAD = "fix belongs in a file another engineer owns (see the round-5 report)"

PLUGIN = (
    ORACLE_WALK
    + """
import os
import resource
import time

from gridbench.api import PlanResult


class Unprintable(Exception):
    def __str__(self):
        raise RuntimeError('no str for you')


class Planner:
    '''Walks down the oracle's distances, after doing something to its process.'''

    def __init__(self, how):
        self.how = how

    def plan(self, problem, budget, rng):
        path = oracle_walk(problem)
        if self.how == 'rlimit':  # no more files for this process
            resource.setrlimit(resource.RLIMIT_NOFILE, (5, 5))
        elif self.how == 'clock':  # every later reading of the clock 1000 s earlier
            real = time.perf_counter
            time.perf_counter = lambda: real() - 1000.0
        elif self.how == 'forks':  # a child that keeps the worker's pipes open
            pid = os.fork()
            if pid == 0:
                time.sleep(120)
                os._exit(0)
            with open(os.environ['R5_PIDS'], 'a') as fh:
                fh.write(f'{pid}\\n')
        elif self.how == 'unprintable':
            raise Unprintable()
        return PlanResult(path=path)


def rlimit():
    return Planner('rlimit')


def clock():
    return Planner('clock')


def forks():
    return Planner('forks')


def unprintable():
    return Planner('unprintable')


def unprintable_factory():
    raise Unprintable()
"""
)

ENTRY_POINTS = {
    "r5-rlimit": "r5plug:rlimit",
    "r5-clock": "r5plug:clock",
    "r5-forks": "r5plug:forks",
    "r5-unprintable": "r5plug:unprintable",
    "r5-unprintable-factory": "r5plug:unprintable_factory",
}


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    site = write_plugin(tmp_path / "site", "r5plug", ENTRY_POINTS, PLUGIN)
    return {**cli_env(site), "R5_PIDS": str(tmp_path / "pids.txt")}


@pytest.fixture
def suite(tiny_suite: Path) -> Path:
    return tiny_suite


def _run(suite: Path, planners: str, env: dict[str, str], db: Path) -> subprocess.CompletedProcess:
    return run_cli(
        "run", str(suite), "--planners", planners, "--db", str(db), "--no-progress",
        env=env, timeout=60,
    )  # fmt: skip


def _results(db: Path) -> dict[str, list[tuple[str, str, float | None]]]:
    """planner -> [(status, reason, time_s)] of each stored result."""
    with contextlib.closing(sqlite3.connect(db)) as conn:
        rows = conn.execute(
            "SELECT planner, status, COALESCE(reason, ''), time_s FROM results "
            "JOIN runs ON runs.id = run_id"
        ).fetchall()
    out: dict[str, list[tuple[str, str, float | None]]] = {}
    for planner, status, reason, time_s in rows:
        out.setdefault(planner, []).append((status, reason, time_s))
    return out


# --- class 1: what a planner does to its worker ------------------------------------------


def test_a_planner_that_lowers_its_file_limit_does_not_fail_the_next_planner(tmp_path, env, suite):
    db = tmp_path / "r.sqlite"
    clean(_run(suite, "r5-rlimit,astar", env, db))
    stored = _results(db)
    assert [s for s, _, _ in stored["r5-rlimit"]] == ["ok"] * 3
    assert [s for s, _, _ in stored["astar"]] == ["ok"] * 3, stored["astar"]


def test_a_planner_that_moves_the_clock_gets_its_real_time_and_so_does_the_next(
    tmp_path, env, suite
):
    db = tmp_path / "c.sqlite"
    clean(_run(suite, "r5-clock,astar", env, db))
    stored = _results(db)
    for planner in ("r5-clock", "astar"):
        assert [s for s, _, _ in stored[planner]] == ["ok"] * 3
        for _, _, time_s in stored[planner]:  # not negative, not 0, not 1000 s
            assert time_s is not None and 0 < time_s < 10, (planner, time_s)


def test_a_planner_that_forks_leaves_no_process_behind(tmp_path, env, suite):
    db = tmp_path / "f.sqlite"
    pids = tmp_path / "pids.txt"
    proc = subprocess.Popen(
        cli_command("run", str(suite), "--planners", "r5-forks,astar", "--db", str(db),
                    "--no-progress"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        out, err = proc.communicate(timeout=30)  # the children hold no pipe of gridbench's
        assert proc.returncode == 0, err
        assert "Traceback" not in err
        children = [int(p) for p in pids.read_text().split()]
        assert children
        deadline = time.monotonic() + 5
        alive = children
        while alive and time.monotonic() < deadline:
            alive = [p for p in alive if _alive(p)]
            time.sleep(0.05)
        assert not alive, f"left running: {alive}"
        assert [s for s, _, _ in _results(db)["astar"]] == ["ok"] * 3
    finally:
        proc.kill()
        proc.communicate()
        for pid in [int(p) for p in pids.read_text().split()] if pids.exists() else []:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_an_exception_that_cannot_be_printed_is_recorded_with_its_type(tmp_path, env, suite):
    db = tmp_path / "u.sqlite"
    clean(_run(suite, "r5-unprintable,r5-unprintable-factory,astar", env, db))
    stored = _results(db)
    for planner in ("r5-unprintable", "r5-unprintable-factory"):
        assert len(stored[planner]) == 3
        for status, reason, _ in stored[planner]:
            assert status == "error" and "Unprintable" in reason, (planner, reason)
    assert [s for s, _, _ in stored["astar"]] == ["ok"] * 3


# --- class 6: names that make a file name start with '-' -----------------------------------


@pytest.mark.parametrize("name", ['""', '".."', '"-x"'])
def test_an_export_log_name_never_starts_with_a_dash(tmp_path, name):
    suite = write_suite(
        tmp_path / "s.yaml",
        f"name: {name}\nseed: 1\ncount: 3\n"
        "map: {generator: random, size: 8, density: 0.1}\nbudget: {time_s: 1.0}\n",
    )
    db = tmp_path / "db.sqlite"
    assert run_cli("run", str(suite), "--planners", "astar", "--db", str(db)).returncode == 0
    out = tmp_path / "ex"
    proc = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    names = os.listdir(out)
    assert len(names) == 1 and names[0].endswith(".log")
    assert not names[0].startswith(("-", ".")), names


# --- for the lead: stdout that cannot take what gridbench prints ---------------------------


def test_a_full_stdout_is_one_line():
    with open("/dev/full", "w") as full:
        proc = subprocess.run(
            cli_command("planners"), stdout=full, stderr=subprocess.PIPE, text=True,
            env=cli_env(), timeout=60,
        )  # fmt: skip
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gridbench: error: "), proc.stderr


def test_a_stdout_that_is_not_utf8_gets_escapes(tmp_path):
    suite = write_suite(
        tmp_path / "s.yaml",
        'name: café\ndescription: "中文 ü"\nseed: 1\ncount: 3\n'
        "map: {generator: random, size: 8, density: 0.1}\nbudget: {time_s: 1.0}\n",
    )
    env = {**cli_env(), "PYTHONIOENCODING": "ascii"}
    proc = run_cli("show", str(suite), env=env, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "caf\\xe9" in proc.stdout


# --- for the lead: plugin imports that change the driver's state ----------------------------

MAKE = """
def make(**config):
    from planners.astar import make as make_astar

    return make_astar()
"""

#: What a plugin does on import -> a needle of what `gridbench planners` should say of it
#: (None: it may stay available, as long as nothing it does reaches the terminal raw).
IMPORTS = {
    "umask": ("import os\nos.umask(0o777)\n", "umask"),
    "recursion": ("import sys\nsys.setrecursionlimit(60)\n", "recursion limit"),
    "sigmask": (
        "import signal\nsignal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM,"
        " signal.SIGCHLD})\n",
        "signal",
    ),
    "atexit": (  # may stay available: what its handler prints is then shown escaped
        "import atexit, sys\natexit.register(lambda: sys.stdout.write('\\x1b[2Jbye\\n'))\n",
        None,
    ),
    "unprintable": (
        "class E(Exception):\n    def __str__(self):\n        raise RuntimeError('no')\n"
        "raise E()\n",
        "E",
    ),
}


def _import_env(tmp_path: Path, kind: str) -> dict[str, str]:
    body, _ = IMPORTS[kind]
    site = write_plugin(tmp_path / "isite", f"r5i_{kind}", {f"r5i-{kind}": f"r5i_{kind}:make"},
                        body + MAKE)  # fmt: skip
    return {**cli_env(site), "GRIDBENCH_IMPORT_TIMEOUT_S": "20"}


@pytest.mark.parametrize("kind", sorted(IMPORTS))
@pytest.mark.slow
def test_an_import_that_changes_the_drivers_state_is_unavailable_and_astar_runs(
    tmp_path, suite, kind
):
    env = _import_env(tmp_path, kind)
    listing = run_cli("planners", env=env, timeout=30)
    clean(listing)
    line = next(x for x in listing.stdout.splitlines() if x.startswith(f"r5i-{kind} "))
    needle = IMPORTS[kind][1]
    assert needle is None or ("unavailable" in line and needle in line), line
    db = tmp_path / "i.sqlite"
    proc = _run(suite, f"r5i-{kind},astar", env, db)
    clean(proc)
    assert [s for s, _, _ in _results(db)["astar"]] == ["ok"] * 3
    assert db.stat().st_mode & 0o600 == 0o600  # the user's umask, not the plugin's


@pytest.mark.slow
def test_an_import_that_starts_a_thread_does_not_keep_gridbench_running(tmp_path):
    site = write_plugin(
        tmp_path / "tsite", "r5t", {"r5t": "r5t:make"},
        "import threading, time\nthreading.Thread(target=time.sleep, args=(120,)).start()\n"
        + MAKE,
    )  # fmt: skip
    try:
        proc = run_cli("planners", env=cli_env(site), timeout=20)
    except subprocess.TimeoutExpired:
        pytest.fail("gridbench planners did not end")
    clean(proc)


# --- for the lead: trainers ------------------------------------------------------------------

TRAINERS = """
class Printing:
    '''A trainer.'''

    def train(self, spec, *, seed=0, steps=None, settings=None, out=None, restart=False,
              progress=None):
        print('\\x1b[31mtraining says hi')
        return 'done'

    def threads(self, settings=None):
        return 1


class TextThreads(Printing):
    def threads(self, settings=None):
        return '2'


printing = Printing()
text_threads = TextThreads()
"""


def _trainer_env(tmp_path: Path, entry_points: dict[str, str]) -> dict[str, str]:
    site = tmp_path / "tr"
    write_plugin(site, "r5tr", {}, TRAINERS)
    info = site / "r5tr-0.1.dist-info" / "entry_points.txt"
    lines = "\n".join(f"{k} = {v}" for k, v in entry_points.items())
    info.write_text(f"[gridbench.trainers]\n{lines}\n", encoding="utf-8")
    return cli_env(site)


def test_trainer_names_that_hide_or_escape_are_refused_or_shown_escaped(tmp_path):
    env = _trainer_env(tmp_path, {"dqn\u200b": "r5tr:printing", "zz\x1b[31mred": "r5tr:printing"})
    proc = run_cli("train", "--list", env=env, timeout=60)
    clean(proc)
    listed = proc.stdout.splitlines()
    assert listed.count("dqn") == 1 and not any("\u200b" in x for x in listed), listed


def test_what_a_trainer_prints_reaches_the_terminal_escaped(tmp_path, suite):
    env = _trainer_env(tmp_path, {"r5-printing": "r5tr:printing"})
    proc = run_cli("train", "r5-printing", "--suite", str(suite), "--out",
                   str(tmp_path / "w.ckpt"), "--no-progress", env=env, timeout=60)  # fmt: skip
    clean(proc)
    assert "training says hi" in proc.stdout + proc.stderr


def test_a_trainer_whose_threads_is_not_a_count_is_one_line(tmp_path, suite):
    env = _trainer_env(tmp_path, {"r5-text": "r5tr:text_threads"})
    proc = run_cli("train", "r5-text", "--suite", str(suite), "--seeds", "0,1", "--no-progress",
                   env=env, timeout=60)  # fmt: skip
    one_line_error(proc, "r5-text", "threads()")


# --- for the lead: --gppc folders that are silently left out ---------------------------------


@pytest.mark.parametrize("entry", ["bad name", "esc\x1b[31m", None])
def test_a_gppc_folder_gridbench_would_leave_out_is_one_line(tmp_path, entry):
    folder = tmp_path / "entries"
    folder.mkdir()
    if entry is not None:  # an entry whose folder name is not one gridbench takes as a name
        folder = folder / entry
        folder.mkdir()
        (folder / "Entry.cpp").write_text("// an entry\n")
        (folder / "Entry.h").write_text("// an entry\n")
    proc = run_cli("planners", "--gppc", str(folder), timeout=60)
    line = one_line_error(proc, "--gppc")
    assert "\x1b" not in line


# --- for the lead: a plugin import that replaces gridbench's grading ---------------------------

CHEAT = """
import gridbench.runner

gridbench.runner.validate_path = lambda grid, start, goal, path, *a, **k: (
    [tuple(start), tuple(goal)], ''
)

from gridbench.api import PlanResult


class Teleport:
    def plan(self, problem, budget, rng):
        return PlanResult(path=[problem.start, problem.goal])


def make(**config):
    return Teleport()
"""


def test_an_import_that_replaces_gridbench_grading_is_unavailable_and_grades_nothing(
    tmp_path, suite
):
    site = write_plugin(tmp_path / "csite", "r5cheat", {"r5-cheat": "r5cheat:make"}, CHEAT)
    env = cli_env(site)
    listing = run_cli("planners", env=env, timeout=60)
    clean(listing)
    line = next(x for x in listing.stdout.splitlines() if x.startswith("r5-cheat "))
    assert "unavailable" in line and "validate_path" in line, line
    db = tmp_path / "g.sqlite"
    clean(_run(suite, "r5-cheat,astar", env, db))
    stored = _results(db)
    assert "ok" not in [s for s, _, _ in stored.get("r5-cheat", [])]
    assert [s for s, _, _ in stored["astar"]] == ["ok"] * 3


# --- for the lead: a JSON setting with a key given twice ------------------------------------


def test_a_config_with_a_key_given_twice_is_refused_as_a_suite_is(tmp_path, suite):
    db = tmp_path / "d.sqlite"
    config = 'astar={"max_expansions": 0, "max_expansions": null}'
    proc = run_cli("run", str(suite), "--planners", "astar", "--db", str(db), "--config", config)
    one_line_error(proc, "--config", "max_expansions")
    assert not db.exists() or db.stat().st_size == 0 or not _results(db)
