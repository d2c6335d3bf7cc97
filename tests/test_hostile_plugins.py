"""Plugins whose import (or factory) misbehaves in the driver (issue 40, class 4): exiting,
raising KeyboardInterrupt, changing the working directory, the signal handlers or sys.stdout,
hanging, printing terminal escapes. Each is unavailable with the reason (or its queries fail),
astar beside it still runs, into the relative database where the user started gridbench, and
Ctrl-C / SIGTERM still stop gridbench."""

from __future__ import annotations

import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest
from conftest import cli_command, cli_env, run_cli, wait_for_results, write_plugin

#: A factory that is never reached where the import misbehaves first.
MAKE = """
def make(**config):
    from planners.astar import make as make_astar

    return make_astar()
"""

#: The import time limit where the sleeping plugin is installed: short, but not so short that
#: importing astar (numba) in a worker on a loaded machine passes it.
SHORT_TIMEOUT_S = "3"


#: Behaviour -> (module source run at import, what ``gridbench planners`` says about it).
HOSTILE = {
    "exits": ("raise SystemExit(0)\n", "importing it raised SystemExit(0)"),
    "interrupts": ("raise KeyboardInterrupt\n", "importing it raised KeyboardInterrupt()"),
    "chdir": (
        "import os\nos.makedirs(ELSEWHERE, exist_ok=True)\nos.chdir(ELSEWHERE)\n",
        "importing it changed the working directory",
    ),
    "signals": (
        "import signal\n"
        "for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):\n"
        "    signal.signal(s, signal.SIG_IGN)\n",
        "changed the SIGTERM handler",
    ),
    "sleeps": (
        "import time\ntime.sleep(1e6)\n",
        f"importing it took more than {SHORT_TIMEOUT_S} s",
    ),
    "stuck": (  # SIGALRM blocked: the timer cannot reach it, as in C code that never returns
        "import signal, time\nsignal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})\n"
        "time.sleep(1e6)\n",
        "importing it did not return in 8 s, even when interrupted",
    ),
    "stdout": (
        "import io, sys\nsys.stdout = io.StringIO()\n",
        "importing it replaced sys.stdout or sys.stderr",
    ),
    "prints": (
        "import os\nprint('\\x1b[2J\\x1b]0;pwned\\x07hello')\nos.write(1, b'\\x1b[31mraw\\n')\n",
        "",  # available; what it printed is a note on stderr, escaped
    ),
}

#: Imports cleanly; its factory, called in the driver, moves the cwd and exits.
BAD_FACTORY = """
import os


def make(**config):
    os.makedirs(ELSEWHERE, exist_ok=True)
    os.chdir(ELSEWHERE)
    raise SystemExit(3)
"""

SLOW_OK = """
import time


class Slow:
    def __init__(self):
        from planners.astar import make

        self.astar = make()

    def plan(self, problem, budget, rng):
        time.sleep(0.02)
        return self.astar.plan(problem, budget, rng)


def make(**config):
    return Slow()
"""


def _install(site: Path, elsewhere: Path, which: list[str]) -> None:
    for kind in which:
        body, _ = HOSTILE[kind]
        source = f"ELSEWHERE = {str(elsewhere)!r}\n{body}{MAKE}"
        write_plugin(site, f"hp_{kind}", {f"h-{kind}": f"hp_{kind}:make"}, source)


def _env(site: Path, timeout_s: str = "60") -> dict[str, str]:
    env = cli_env(site)
    env["GRIDBENCH_IMPORT_TIMEOUT_S"] = timeout_s
    return env


def _listing(proc: subprocess.CompletedProcess) -> dict[str, str]:
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    assert "\x1b" not in proc.stdout + proc.stderr
    return {line.split()[0]: line for line in proc.stdout.splitlines() if line.strip()}


def _stored(db: Path) -> dict[str, list[tuple[str, str]]]:
    with sqlite3.connect(db) as conn:
        rows = conn.execute(
            "SELECT planner, status, COALESCE(reason, '') FROM results "
            "JOIN runs ON runs.id = run_id"
        ).fetchall()
    out: dict[str, list[tuple[str, str]]] = {}
    for planner, status, reason in rows:
        out.setdefault(planner, []).append((status, reason))
    return out


@pytest.mark.parametrize(
    "kind",
    # Two kinds in the default run, every kind in CI (SLOW=1): each is a subprocess or two.
    [
        k if k in ("chdir", "exits") else pytest.param(k, marks=pytest.mark.slow)
        for k in sorted(HOSTILE)
    ],
)
def test_a_misbehaving_import_is_unavailable_and_astar_runs(tmp_path, small_suite, kind):
    site, elsewhere, work = tmp_path / "site", tmp_path / "elsewhere", tmp_path / "work"
    work.mkdir()
    _install(site, elsewhere, [kind])
    env = _env(site, SHORT_TIMEOUT_S if kind in ("sleeps", "stuck") else "60")
    reason = HOSTILE[kind][1]

    listing = run_cli("planners", env=env, cwd=work, timeout=60)
    lines = _listing(listing)
    assert "available" in lines["astar"] and "qlearning" in lines  # after h-*: not truncated
    line = lines[f"h-{kind}"]
    if reason:
        assert "unavailable" in line and reason in line, line
    else:
        assert "unavailable" not in line, line
        assert "note: planner 'h-prints' printed" in listing.stderr
        assert "\\x1b[2J" in listing.stderr and "hello" in listing.stderr

    proc = run_cli(
        "run", str(small_suite), "--planners", f"astar,h-{kind}", "--db", "relative.sqlite",
        env=env, cwd=work, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "\x1b" not in proc.stdout + proc.stderr
    assert not elsewhere.exists() or not list(elsewhere.iterdir())
    stored = _stored(work / "relative.sqlite")
    assert len(stored["astar"]) == 40 and {s for s, _ in stored["astar"]} == {"ok"}
    if reason:
        assert f"skipping planner 'h-{kind}': unavailable" in proc.stderr
        assert f"h-{kind}" not in stored
    else:
        assert {s for s, _ in stored[f"h-{kind}"]} == {"ok"}
    if kind == "stuck":  # started again once, saying why, and listed once
        for out in (listing, proc):
            assert out.stderr.count("starting this command again without it") == 1, out.stderr
        assert [line.split()[0] for line in listing.stdout.splitlines()].count("astar") == 1


def test_a_factory_that_moves_the_cwd_and_exits_fails_only_its_queries(tmp_path, small_suite):
    site, elsewhere, work = tmp_path / "site", tmp_path / "elsewhere", tmp_path / "work"
    work.mkdir()
    source = f"ELSEWHERE = {str(elsewhere)!r}\n{BAD_FACTORY}"
    write_plugin(site, "hp_factory", {"h-factory": "hp_factory:make"}, source)
    proc = run_cli(
        "run", str(small_suite), "--planners", "astar,h-factory", "--db", "relative.sqlite",
        env=_env(site), cwd=work, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert not list(elsewhere.iterdir())
    stored = _stored(work / "relative.sqlite")
    assert {s for s, _ in stored["astar"]} == {"ok"} and len(stored["astar"]) == 40
    reasons = {r for s, r in stored["h-factory"] if s == "error"}
    assert len(stored["h-factory"]) == 40 and len(reasons) == 1, stored["h-factory"][:3]
    (reason,) = reasons
    assert "SystemExit(3)" in reason and "changed the working directory" in reason


@pytest.mark.slow
def test_all_of_them_beside_every_planner(tmp_path):
    site, elsewhere, work = tmp_path / "site", tmp_path / "elsewhere", tmp_path / "work"
    work.mkdir()
    kinds = sorted(set(HOSTILE) - {"stuck"})  # stuck: 8 s a command, tested on its own above
    _install(site, elsewhere, kinds)
    suite = work / "tiny.yaml"
    suite.write_text(
        "name: tiny\nseed: 5\ncount: 3\nmap: {generator: random, size: 8, density: 0.2}\n"
        "scenario: {max_distance: 25}\nbudget: {time_s: 1.0, max_steps: 25}\n"
    )
    env = _env(site, SHORT_TIMEOUT_S)
    lines = _listing(run_cli("planners", env=env, cwd=work, timeout=60))
    for kind in kinds:
        assert HOSTILE[kind][1] in lines[f"h-{kind}"], lines[f"h-{kind}"]
    proc = run_cli(
        "run", "tiny.yaml", "--planners", "all", "--db", "relative.sqlite",
        env=env, cwd=work, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "\x1b" not in proc.stdout + proc.stderr
    stored = _stored(work / "relative.sqlite")
    assert {s for s, _ in stored["astar"]} == {"ok"} and len(stored["astar"]) == 3
    assert set(stored) & {f"h-{kind}" for kind in kinds} == {"h-prints"}


def test_sigterm_still_stops_a_run_beside_a_plugin_that_ignores_it(tmp_path):
    site, elsewhere, work = tmp_path / "site", tmp_path / "elsewhere", tmp_path / "work"
    work.mkdir()
    _install(site, elsewhere, ["signals"])
    write_plugin(site, "hp_slow", {"h-slow": "hp_slow:make"}, SLOW_OK)
    suite = work / "long.yaml"
    suite.write_text(
        "name: long\nseed: 6\ncount: 400\nmap: {generator: random, size: 8, density: 0.2}\n"
        "scenario: {max_distance: 25}\nbudget: {time_s: 1.0, max_steps: 25}\n"
    )
    args = ["run", "long.yaml", "--planners", "h-signals,h-slow", "--db", "relative.sqlite"]
    child = subprocess.Popen(
        cli_command(*args, "--no-progress"),
        env=_env(site),
        cwd=work,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        wait_for_results(work / "relative.sqlite", at_least=20, timeout_s=30)
        child.send_signal(signal.SIGTERM)
        _, err = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    assert child.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    saved = sum(len(v) for v in _stored(work / "relative.sqlite").values())
    assert 0 < saved < 400


def test_a_real_ctrl_c_during_an_import_still_interrupts(tmp_path):
    site, marker = tmp_path / "site", tmp_path / "importing"
    source = f"import time\nopen({str(marker)!r}, 'w').close()\ntime.sleep(1e6)\n{MAKE}"
    write_plugin(site, "hp_slowimport", {"h-slowimport": "hp_slowimport:make"}, source)
    env = cli_env(site)
    env["GRIDBENCH_IMPORT_TIMEOUT_S"] = "50"
    child = subprocess.Popen(
        cli_command("planners"),
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 30
        while not marker.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert marker.exists(), "the plugin was never imported"
        started = time.monotonic()
        child.send_signal(signal.SIGINT)
        _, err = child.communicate(timeout=20)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    assert child.returncode == 130, err
    assert "Traceback" not in err
    # `planners` stores nothing: no "results so far are saved, rerun to resume"
    assert err.splitlines()[-1] == "gridbench: interrupted", err
    assert time.monotonic() - started < 10


def test_a_bad_import_timeout_is_one_line(tmp_path):
    from conftest import one_line_error

    env = cli_env()
    env["GRIDBENCH_IMPORT_TIMEOUT_S"] = "soon"
    one_line_error(run_cli("planners", env=env, timeout=60), "GRIDBENCH_IMPORT_TIMEOUT_S")


def test_a_module_that_failed_inside_one_import_is_not_imported_again(tmp_path):
    """Two plugins need one broken package: the second is not made to execute it again (a
    package such as torch, run again over its loaded C extension, crashes gridbench at exit);
    it is unavailable, naming the first failure."""
    site, work = tmp_path / "site", tmp_path / "work"
    work.mkdir()
    (site / "hheavy").mkdir(parents=True)
    (site / "hheavy" / "__init__.py").write_text(
        "import pathlib\n"
        f"with open({str(tmp_path / 'ran')!r}, 'a') as f:\n"
        "    f.write('x')\n"
        "raise RuntimeError('broken on purpose')\n"
    )
    for name in ("a", "b"):
        write_plugin(site, f"hp_{name}", {f"h-{name}": f"hp_{name}:make"}, f"import hheavy\n{MAKE}")
    lines = _listing(run_cli("planners", env=_env(site), cwd=work, timeout=60))
    assert "unavailable: RuntimeError: broken on purpose" in lines["h-a"], lines["h-a"]
    assert "needs hheavy, not imported again" in lines["h-b"], lines["h-b"]
    assert "planner 'h-a'" in lines["h-b"] and "available" in lines["astar"]
    assert (tmp_path / "ran").read_text() == "x"  # executed once
