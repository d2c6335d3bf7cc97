"""The ``gridbench`` command line (``gridbench/cli.py``): every subcommand's ``--help``, exit
codes, the happy paths of ``run``, ``planners``, ``suites``, ``show``, ``leaderboard``,
``export``, ``forget`` and ``train --list``, and bad input: one line on stderr
(``gridbench: error: ...``), exit 2, no traceback (``--debug`` shows it instead). Ctrl-C stops
a run with exit 130 and one line.

Most commands run in this process through ``cli.main(argv)``; those that need a process of
their own (signals, a fresh interpreter) through ``python -m gridbench.cli``.
"""

from __future__ import annotations

import signal
import sqlite3
import subprocess
import time
import warnings
from pathlib import Path

import pytest
from conftest import (
    ROOT,
    cli_command,
    cli_env,
    one_line_error,
    run_cli,
    wait_for_results,
    write_plugin,
    write_suite,
)

from gridbench import cli

COMMANDS = ["run", "planners", "suites", "show", "leaderboard", "train", "forget", "export"]


@pytest.fixture
def gridbench(capsys, monkeypatch):
    """``gridbench *args`` in this process: (exit code, stdout, stderr). The signal handlers
    and warning hook ``main`` installs are put back afterwards."""
    monkeypatch.delenv("GRIDBENCH_DB", raising=False)
    handlers = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM))
    shown = warnings.showwarning

    def call(*args: str) -> tuple[int, str, str]:
        capsys.readouterr()
        try:
            code = cli.main(list(args))
        except SystemExit as exc:  # argparse: --help, and its own errors
            code = exc.code
        finally:
            signal.signal(signal.SIGINT, handlers[0])
            signal.signal(signal.SIGTERM, handlers[1])
            warnings.showwarning = shown
        out, err = capsys.readouterr()
        return code, out, err

    return call


def _one_line(code: int, err: str, *needles: str) -> str:
    """The bad-input promise (conftest.one_line_error) on an in-process call."""
    return one_line_error(subprocess.CompletedProcess([], code, "", err), *needles)


# --- --help and exit codes ----------------------------------------------------------------------


def test_top_level_help_lists_every_command(gridbench):
    code, out, err = gridbench("--help")
    assert code == 0 and err == ""
    assert out.startswith("usage: gridbench")
    for command in COMMANDS:
        assert command in out


@pytest.mark.parametrize("command", COMMANDS)
def test_each_command_has_help(gridbench, command):
    code, out, err = gridbench(command, "--help")
    assert code == 0 and err == ""
    assert out.startswith(f"usage: gridbench {command}")
    assert "-h, --help" in out


def test_help_names_the_main_options():
    helps = {name: sub.format_help() for name, sub in _subparsers().items()}
    for flag in ("--planners", "--workers", "--db", "--seed", "--rerun", "--grace", "--moves"):
        assert flag in helps["run"], flag
    for flag in ("--png", "--count", "--planner", "--scenario"):
        assert flag in helps["show"], flag
    for flag in ("--db", "--out", "--force", "--seed"):
        assert flag in helps["leaderboard"], flag
    for flag in ("--list", "--suite", "--steps", "--seeds", "--set", "--out"):
        assert flag in helps["train"], flag
    for flag in ("--planner", "--suite", "--config", "--yes"):
        assert flag in helps["forget"], flag
    assert "--format" in helps["export"] and "--out" in helps["export"]


def _subparsers() -> dict:
    import argparse

    parser = cli.build_parser()
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def test_no_command_is_one_line_exit_2(gridbench):
    code, _, err = gridbench()
    _one_line(code, err, "required", "command")


def test_an_unknown_option_is_one_line_exit_2(gridbench):
    code, _, err = gridbench("planners", "--colour")
    _one_line(code, err, "unrecognized arguments: --colour")


# --- the happy paths ----------------------------------------------------------------------------


def test_planners_lists_the_builtin_planners():
    proc = run_cli("planners")  # its own process: checking every planner imports them all
    assert proc.returncode == 0, proc.stderr
    lines = {line.split()[0]: line for line in proc.stdout.splitlines()}
    for name in ("astar", "bfs"):
        assert "  available  " in lines[name], lines[name]


def test_suites_lists_the_shipped_suites_by_name(gridbench):
    code, out, err = gridbench("suites")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].split() == ["SUITE", "STORED", "AS", "MAPS", "SIZE", "SCENARIOS"]
    names = [line.split()[0] for line in lines[1:]]
    assert "maze_31x31" in names and "movingai/random" in names
    assert not any("invalid" in line for line in lines)


def test_suites_dir_lists_its_files_and_marks_the_invalid_ones(gridbench, tmp_path):
    write_suite(
        tmp_path / "good.yaml",
        "name: good\ncount: 7\nmap: {generator: random, size: 6, density: 0.2}\n",
    )
    (tmp_path / "bad.yaml").write_text("count: [not a number\n")
    code, out, err = gridbench("suites", "--dir", str(tmp_path))
    assert code == 0, err
    (good,) = [line for line in out.splitlines() if "good.yaml" in line]
    assert good.split()[1:5] == ["good", "random", "6x6", "7"]
    (bad,) = [line for line in out.splitlines() if "bad.yaml" in line]
    assert "invalid: " in bad


def test_show_describes_a_suite_and_draws_a_scenario(gridbench, tmp_path, small_suite):
    code, out, err = gridbench("show", str(small_suite))
    assert code == 0, err
    fields = {line.split(":", 1)[0] for line in out.splitlines() if not line.startswith(" ")}
    assert {"suite", "description", "hash", "moves", "maps", "scenarios", "obstacles"} <= fields
    assert "scenarios:   40;" in out and "moves:       4 (4-connected" in out
    png = tmp_path / "one.png"
    code, out, err = gridbench(
        "show", str(small_suite), "--scenario", "3", "--planner", "astar", "--png", str(png)
    )
    assert code == 0, err
    assert "scenario:    #3 id " in out and f"wrote {png}" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_then_leaderboard_then_export(gridbench, tmp_path, small_suite):
    db = tmp_path / "r.sqlite"
    code, out, err = gridbench(
        "run", str(small_suite), "--planners", "astar,bfs", "--db", str(db), "--no-progress",
        "--in-process",
    )  # fmt: skip
    assert code == 0, err
    assert "Traceback" not in err
    head, table = out.split("\n", 1)
    assert head.startswith("suite small (") and "seed 3" in head and f"-> {db}" in head
    assert "40 scenarios" in head
    rows = [line.split(" | ") for line in table.splitlines() if " | " in line]
    assert [c.strip() for c in rows[0][:3]] == ["rank", "planner", "queries"]
    planners = {row[1].strip(): row for row in rows[1:]}
    assert set(planners) == {"astar", "bfs"}
    assert all(row[2].strip() == "40" for row in planners.values())
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT COUNT(*) FROM results").fetchone() == (80,)

    # The same command again: everything is stored, nothing planned.
    code, out, err = gridbench(
        "run", str(small_suite), "--planners", "astar", "--db", str(db), "--no-progress"
    )
    assert code == 0, err
    assert "astar: 40 results already in the database, 0 new" in out

    board = tmp_path / "board"
    code, out, err = gridbench("leaderboard", "--db", str(db), "--out", str(board))
    assert code == 0, err
    assert out.strip() == f"wrote {board}/ from {db}: 1 suites, 2 planner runs"
    assert (board / "README.md").is_file() and (board / "index.html").is_file()

    logs = tmp_path / "logs"
    code, out, err = gridbench("export", "--format", "ompl", "--db", str(db), "--out", str(logs))
    assert code == 0, err
    assert out.splitlines()[0] == f"wrote 1 ompl logs to {logs}/ from {db}: 80 results"
    assert "next: ompl_benchmark_statistics" in out
    assert len(list(logs.glob("*.log"))) == 1


def test_forget_removes_the_runs_it_lists(gridbench, tmp_path, small_suite, monkeypatch):
    db = tmp_path / "r.sqlite"
    code, _, err = gridbench(
        "run", str(small_suite), "--planners", "astar,bfs", "--db", str(db), "--no-progress",
        "--in-process",
    )  # fmt: skip
    assert code == 0, err
    code, out, err = gridbench("forget", "--db", str(db), "--planner", "nothing-like-it")
    assert code == 0 and out.strip() == f"no stored run matches in {db}"
    # Without a terminal, nothing is removed unless --yes says so.
    monkeypatch.setattr("sys.stdin.isatty", lambda: False)
    code, out, err = gridbench("forget", "--db", str(db), "--planner", "bfs")
    _one_line(code, err, "nothing removed", "--yes")
    assert "1 run(s) in" in out and "run 2: bfs {} on small" in out
    code, out, err = gridbench("forget", "--db", str(db), "--planner", "bfs", "--yes")
    assert code == 0, err
    assert out.splitlines()[-1] == "removed 1 run(s)"
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT planner FROM runs").fetchall() == [("astar",)]
        assert conn.execute("SELECT COUNT(*) FROM results").fetchone() == (40,)


def test_train_list_shows_the_registered_trainers(gridbench):
    from gridbench import registry

    code, out, err = gridbench("train", "--list")
    assert code == 0, err
    assert out.splitlines() == list(registry.trainer_names())
    assert "dqn" in out.splitlines()


def test_run_summary_helpers():
    """``failure_text``: a run's most common failure by status, then by reason."""
    ok = {"success": True, "status": "ok", "reason": ""}
    rows = [ok] * 3 + [{"success": False, "status": "timeout", "reason": "slow"}] * 2
    rows += [{"success": False, "status": "error", "reason": "boom"}]
    assert cli.failure_text([ok]) == ""
    assert cli.failure_text(rows) == "most common failure: timeout 2 of 3 failures (slow)"
    mixed = [{"success": False, "status": "no-path", "reason": r} for r in ("a", "a", "b")]
    assert cli.failure_text(mixed) == "most common failure: no-path 3 of 3 failures (2 of 3: a)"
    many = [{"success": False, "status": "crash", "reason": r} for r in ("a", "b", "c")]
    assert cli.failure_text(many) == (
        "most common failure: crash 3 of 3 failures (3 distinct reasons, e.g. a)"
    )


# --- bad input: one line, exit 2 ----------------------------------------------------------------


@pytest.mark.parametrize(
    "args, needles",
    [
        (["run", "no-such-suite"], ["no-such-suite"]),
        (["run", "SUITE", "--planners", "astar", "--ray-address", "x:1"], ["needs --executor ray"]),
        (["run", "SUITE", "--checkpoint", "astar"], ["--checkpoint wants NAME=VALUE"]),
        (["run", "SUITE", "--checkpoint", "nope=x.pt"], ["--checkpoint nope=x.pt", "no planner"]),
        (["run", "SUITE", "--executor", "slurm"], ["invalid choice: 'slurm'"]),
        (["show", "SUITE", "--scenario", "999"], ["--scenario: no scenario #999"]),
        (["show", "SUITE", "--scenario", "zz"], ["--scenario: no scenario with id 'zz'"]),
        (["leaderboard", "--db", "MISSING", "--out", "OUT"], ["MISSING"]),
        (["forget", "--db", "MISSING", "--planner", "x"], ["no such results database"]),
        (["forget", "--db", "MISSING"], ["forget: say which runs"]),
        (["forget", "--db", "MISSING", "--config", "{w: 2"], ["--config is not JSON"]),
        (["forget", "--db", "MISSING", "--config", "[1]"], ["--config must be a JSON object"]),
        (["export", "--format", "ompl", "--db", "MISSING", "--out", "OUT"], ["MISSING"]),
        (["suites", "--dir", "OUT"], ["no suite files"]),
        (["train"], ["train: name a trainer"]),
        (["train", "dqn"], ["--suite is required"]),
        (["train", "dqn", "--suite", "SUITE", "--seeds", "1,x"], ["--seeds must be integers"]),
        (["train", "dqn", "--suite", "SUITE", "--seeds", "1,1"], ["--seeds must be distinct"]),
        (["run", "SUITE", "--gppc", "MISSING"], ["--gppc", "no such folder"]),
    ],
)
def test_bad_input_is_one_line(gridbench, tmp_path, small_suite, args, needles):
    (tmp_path / "out").mkdir()
    names = {
        "SUITE": str(small_suite),
        "MISSING": str(tmp_path / "missing.sqlite"),
        "OUT": str(tmp_path / "out"),
    }
    argv = [names.get(a, a) for a in args]
    if argv[0] == "run":
        argv += ["--db", str(tmp_path / "r.sqlite"), "--no-progress"]
    code, out, err = gridbench(*argv)
    _one_line(code, err, *(names.get(n, n) for n in needles))
    assert not (tmp_path / "r.sqlite").exists() and not (tmp_path / "missing.sqlite").exists()
    assert list((tmp_path / "out").iterdir()) == []


def test_export_bad_input_is_one_line(tmp_path):
    from gridbench.store import RunKey, Store

    db = tmp_path / "r.sqlite"
    with Store(db) as store:
        store.open_run(RunKey("s", "s.yaml", "00ff", "astar", {}, 0, 1), {})
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "mine.txt").write_text("keep me")
    proc = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(busy))
    assert proc.returncode == 2
    assert proc.stderr.startswith("gridbench: error: --out") and proc.stderr.count("\n") == 1
    proc = run_cli("export", "--db", str(db), "--out", str(tmp_path / "b"))
    assert proc.returncode == 2 and "--format" in proc.stderr


@pytest.mark.parametrize(
    "args,needle",
    [
        (["run", "SUITE", "--workers", "0"], "--workers"),
        (["run", "SUITE", "--workers", "two"], "--workers"),
        (["run", "SUITE", "--planners", "astr"], "did you mean astar"),
        (["run", "SUITE", "--seed", "-1"], "--seed"),
        (["run", "SUITE", "--grace", "-1"], "--grace"),
        (["frobnicate"], "invalid choice"),
        (["run"], "suite"),
    ],
)
def test_bad_cli_arguments_are_one_line_exit_2(small_suite, args, needle, tmp_path):
    args = [str(small_suite) if a == "SUITE" else a for a in args]
    proc = (
        run_cli(*args, "--db", str(tmp_path / "r.sqlite"))
        if args[0] == "run" and len(args) > 1
        else run_cli(*args)
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert needle in proc.stderr


def test_debug_shows_the_traceback(tmp_path):
    proc = run_cli("--debug", "run", str(tmp_path / "missing.yaml"))
    assert proc.returncode != 0
    assert "Traceback" in proc.stderr and "SuiteError" in proc.stderr


@pytest.mark.parametrize(
    "flag, value",
    [
        ("--grace", "inf"),
        ("--grace", "nan"),
        ("--grace=-inf", None),
        ("--memory-limit-mb", "inf"),
        ("--memory-limit-mb", "nan"),
        ("--memory-limit-mb", "1e999"),
    ],
)
def test_limits_must_be_finite(tmp_path, flag, value):
    suite = write_suite(
        tmp_path / "s3.yaml",
        """
        name: limits
        seed: 2
        count: 3
        map: {generator: random, size: 6, density: 0.2}
        budget: {time_s: 1.0}
        """,
    )
    db = tmp_path / "r.sqlite"
    values = [flag] if value is None else [flag, value]
    proc = run_cli("run", str(suite), "--planners", "astar", "--db", str(db), *values)
    one_line_error(proc, flag.split("=")[0], "finite")
    assert not db.exists()


# --- hostile flags (issue 23): integers, worker counts, settings, Ctrl-C ------------------------

SLOW = """
import time


class Slow:
    def __init__(self):
        from planners.astar import make

        self.inner = make()

    def plan(self, problem, budget, rng):
        time.sleep(0.25)
        return self.inner.plan(problem, budget, rng)


def slow(**config):
    return Slow()
"""

INT64_PAST = str(2**63)


@pytest.fixture
def suite(tmp_path: Path) -> Path:
    return write_suite(
        tmp_path / "tiny.yaml",
        """
        name: tiny
        seed: 1
        count: 200
        map: {generator: random, size: 6, density: 0.2}
        budget: {time_s: 1.0}
        """,
    )


@pytest.mark.parametrize(
    "args, needles",
    [
        # Past SQLite's signed 64-bit integers (the seed is stored with every run).
        (["run", "SUITE", "--seed", INT64_PAST], ["--seed", "2**63 - 1", INT64_PAST]),
        (["run", "SUITE", "--seed", str(10**30)], ["--seed", "2**63 - 1"]),
        (["run", "SUITE", "--seed", "-1"], ["--seed", "-1"]),
        (["leaderboard", "--db", "DB", "--seed", "-1"], ["--seed", "-1"]),
        (["leaderboard", "--db", "DB", "--seed", INT64_PAST], ["--seed", "2**63 - 1"]),
        (["train", "astar-x", "--suite", "SUITE", "--seed", INT64_PAST], ["--seed"]),
        (["train", "dqn", "--suite", "SUITE", "--seeds", f"0,{INT64_PAST}"], ["--seeds"]),
        (["train", "dqn", "--suite", "SUITE", "--steps", INT64_PAST], ["--steps"]),
        # Thousands of worker processes from one flag: refused before any starts.
        (["run", "SUITE", "--workers", "10000"], ["--workers", "10000", "per CPU"]),
        (["run", "SUITE", "--workers", str(2**40), "--in-process"], ["--workers", "per CPU"]),
        (["train", "dqn,pn-dqn", "--suite", "SUITE", "--jobs", "100000"], ["--jobs", "per CPU"]),
        # No trainer in the list.
        (["train", ","], ["no trainer", "','"]),
        (["train", " , ,", "--suite", "SUITE"], ["no trainer"]),
        # nan and inf in a float setting of the DQN trainers.
        (["train", "dqn", "--suite", "SUITE", "--set", "lr=nan"], ["lr", "nan"]),
        (["train", "dqn", "--suite", "SUITE", "--set", "lr=inf"], ["lr", "inf"]),
        (["train", "dqn", "--suite", "SUITE", "--set", "lr=-inf"], ["lr", "-inf"]),
        (["train", "pn-dqn", "--suite", "SUITE", "--set", "gamma=NaN"], ["gamma"]),
        (["train", "dqn", "--suite", "SUITE", "--set", "max_grad_norm=1e999"], ["max_grad_norm"]),
    ],
)
def test_hostile_flags_end_with_one_line_naming_the_flag(tmp_path, suite, args, needles):
    db = tmp_path / "r.sqlite"
    argv = [str(suite) if a == "SUITE" else str(db) if a == "DB" else a for a in args]
    extra = ["--out", str(tmp_path / "board")] if args[0] == "leaderboard" else ["--no-progress"]
    proc = run_cli(*argv, *extra, timeout=60)
    one_line_error(proc, *needles)
    assert not db.exists()  # refused before anything was stored
    assert not (tmp_path / "board").exists()


def test_workers_within_the_limit_still_run(tmp_path, suite):
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run", str(suite), "--planners", "astar", "--workers", "2", "--seed", str(2**63 - 1),
        "--db", str(db), "--no-progress", timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert f"seed {2**63 - 1}" in proc.stdout


@pytest.mark.parametrize("presses", [(0.2,), (0.0, 0.0, 0.05)], ids=["twice", "three-quickly"])
@pytest.mark.slow
def test_repeated_ctrl_c_exits_130_with_one_line(tmp_path, suite, presses):
    site = write_plugin(tmp_path / "site", "slowplug", {"slow-x": "slowplug:slow"}, SLOW)
    db = tmp_path / "r.sqlite"
    args = cli_command("run", str(suite), "--planners", "slow-x", "--db", str(db), "--no-progress")
    # As in test_hostile.py: Ctrl-C with its default meaning, as under a terminal.
    child = subprocess.Popen(
        args,
        env=cli_env(site),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        wait_for_results(db, at_least=2)
        child.send_signal(signal.SIGINT)
        for delay in presses:  # while the worker is closed (it is inside a slow plan())
            time.sleep(delay)
            child.send_signal(signal.SIGINT)
        out, err = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == 130, err
    assert "Traceback" not in err
    assert err.splitlines() == [
        "gridbench: interrupted; results so far are saved, rerun to resume"
    ], err
