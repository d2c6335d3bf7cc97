"""Planners that misbehave under ``gridbench show --planner`` and in ``run``'s workers (issue
40, round three): one line where the planner cannot plan the suite at all; otherwise each
panel's query planned in an isolated worker under ``run``'s limits, its failure drawn with its
reason; a ``KeyboardInterrupt``/``BaseException`` from ``plan()`` a recorded ``error`` naming
it; non-finite floats in ``info`` stored as strict JSON; what ``plan()`` prints shown escaped.
"""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, TINY_SUITE, cli_env, one_line_error, run_cli, write_plugin, write_suite

from gridbench.api import Budget
from gridbench.execution import worker

PLUGIN = """
import sys
import time

from gridbench.api import PlanResult, Untrained


class Misbehaves:
    def __init__(self, how):
        self.how = how

    def plan(self, problem, budget, rng):
        how = self.how
        if how == 'exit':
            sys.exit(0)
        if how == 'interrupt':
            raise KeyboardInterrupt
        if how == 'base':
            raise BaseException('\\x1b[31mbase\\nsecond line')
        if how == 'sleep':
            time.sleep(600)
        if how == 'nan':
            return PlanResult(path=None, info={'x': float('nan'), 'y': [float('inf')],
                                               'z': {'w': float('-inf')}, 'n': 1.5})
        if how == 'print':
            print('\\x1b[2J\\x1b]0;pwned\\x07 plan says hi', flush=True)
            print('\\x1b[31m to stderr', file=sys.stderr, flush=True)
        return PlanResult(path=None, failure='gave up')


def make(how='ok'):
    '''Misbehaving planner.'''
    return Misbehaves(how)


def untrained():
    raise Untrained('gridbench train hs-untrained --suite tiny')


def factory_interrupt():
    raise KeyboardInterrupt


def factory_raises():
    raise RuntimeError('no such backend')
"""

ENTRY_POINTS = {
    "hs": "hsplug:make",
    "hs-untrained": "hsplug:untrained",
    "hs-factory-interrupt": "hsplug:factory_interrupt",
    "hs-factory-raises": "hsplug:factory_raises",
}

SUITE = TINY_SUITE


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    return cli_env(write_plugin(tmp_path / "site", "hsplug", ENTRY_POINTS, PLUGIN))


def _suite(tmp_path: Path, how: str | None = None) -> Path:
    text = SUITE + (f"planners:\n  hs: {{how: {how}}}\n" if how else "")
    return write_suite(tmp_path / f"tiny-{how}.yaml", text)


# --- show: a planner that cannot plan the suite is one line ----------------------------------


@pytest.mark.parametrize("name", ["jps-plus", "subgoal-graph"])
def test_show_a_planner_that_does_not_apply_says_why_in_one_line(tmp_path, name):
    proc = run_cli(
        "show", str(_suite(tmp_path)), "--planner", name, "--png", str(tmp_path / "x.png"),
        timeout=60,
    )  # fmt: skip
    line = one_line_error(proc, name, "does not apply to this suite", "octile")
    assert not (tmp_path / "x.png").exists(), line


@pytest.mark.parametrize(
    ("name", "needles"),
    [
        ("hs-untrained", ["not trained for this suite", "gridbench train hs-untrained"]),
        ("hs-factory-interrupt", ["cannot build it", "KeyboardInterrupt"]),
        ("hs-factory-raises", ["cannot build planner", "RuntimeError: no such backend"]),
    ],
)
def test_show_a_planner_that_cannot_be_built_is_one_line(tmp_path, env, name, needles):
    png = tmp_path / "x.png"
    proc = run_cli(
        "show", str(_suite(tmp_path)), "--planner", name, "--png", str(png), env=env, timeout=60
    )
    one_line_error(proc, name, *needles)
    assert not png.exists()


# --- show: each panel planned in an isolated worker ------------------------------------------

#: Plans the scenarios of a suite as ``show --png --planner`` does (in a fresh process, where
#: the plugin is installed) and prints each panel's status and reason as JSON.
_PANELS = """
import json, sys
from gridbench import cli
from gridbench.suite import load_suite

suite = load_suite(sys.argv[1])
scenarios = suite.scenarios()[: int(sys.argv[3])]
cli._check_show_planner(suite, sys.argv[2])
raws = cli._planned_isolated(suite, scenarios, sys.argv[2])
rows = [cli._graded(suite, s, raws[s.index])[0] for s in scenarios]
print(json.dumps([[r["status"], r["reason"]] for r in rows]))
"""


def _panels(suite: Path, name: str, env: dict[str, str], count: int = 3, timeout: float = 30):
    proc = subprocess.run(
        [sys.executable, "-c", _PANELS, str(suite), name, str(count)],
        capture_output=True, text=True, env=env, cwd=ROOT, timeout=timeout,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    return [tuple(row) for row in json.loads(proc.stdout.splitlines()[-1])], proc


@pytest.mark.parametrize(
    ("how", "reason"),
    [
        ("exit", "plan() raised SystemExit: 0"),
        ("interrupt", "plan() raised KeyboardInterrupt"),
        ("base", "plan() raised BaseException: \\x1b[31mbase"),
    ],
)
def test_show_draws_a_plan_that_exits_or_interrupts_itself_as_an_error(tmp_path, env, how, reason):
    suite = _suite(tmp_path, how)
    rows, _ = _panels(suite, "hs", env)
    assert rows == [("error", reason)] * 3
    png = tmp_path / "x.png"
    proc = run_cli(
        "show", str(suite), "--planner", "hs", "--png", str(png), "--count", "1", env=env,
        timeout=30,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stderr == ""
    assert png.is_file() and f"wrote {png}" in proc.stdout


def test_show_stops_a_plan_that_sleeps_at_the_suites_time_limit(tmp_path, env):
    suite = _suite(tmp_path, "sleep")
    rows, _ = _panels(suite, "hs", env, count=1, timeout=9)
    # budget.time_s 1.0 plus run's default grace of 1 s
    assert rows == [("timeout", "plan() did not return within 2.0 s; the worker was killed")]


def test_show_with_a_plan_that_sleeps_writes_its_picture(tmp_path, env):
    png = tmp_path / "x.png"
    proc = run_cli(
        "show", str(_suite(tmp_path, "sleep")), "--planner", "hs", "--png", str(png),
        "--scenario", "0", env=env, timeout=9,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert png.is_file()


def test_show_passes_what_plan_prints_escaped(tmp_path, env):
    rows, proc = _panels(_suite(tmp_path, "print"), "hs", env, count=1)
    assert rows == [("no-path", "gave up")]
    assert "\x1b" not in proc.stdout + proc.stderr
    assert "\\x1b[2J\\x1b]0;pwned\\x07 plan says hi\n" in proc.stdout
    assert "\\x1b[31m to stderr\n" in proc.stderr


# --- run: the same misbehaviour in run's workers ---------------------------------------------


def _results(db: Path) -> list[tuple[str, str, str]]:
    with sqlite3.connect(db) as conn:
        return conn.execute(
            "SELECT status, reason, info FROM results ORDER BY scenario_index"
        ).fetchall()


@pytest.mark.parametrize(
    ("how", "reason"),
    [
        ("interrupt", "plan() raised KeyboardInterrupt"),
        ("base", "plan() raised BaseException: \\x1b[31mbase"),
        ("exit", "plan() raised SystemExit: 0"),
    ],
)
def test_run_records_a_plan_that_raises_a_base_exception_with_its_reason(
    tmp_path, env, how, reason
):
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run", str(_suite(tmp_path, how)), "--planners", "hs", "--db", str(db), "--no-progress",
        env=env, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert [(s, r) for s, r, _ in _results(db)] == [("error", reason)] * 3


def test_run_stores_non_finite_floats_of_info_as_strict_json(tmp_path, env):
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run", str(_suite(tmp_path, "nan")), "--planners", "hs", "--db", str(db), "--no-progress",
        env=env, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr

    def strict(constant: str):
        raise AssertionError(f"{constant} stored: not JSON")

    infos = [json.loads(info, parse_constant=strict) for _, _, info in _results(db)]
    assert infos == [{"x": "NaN", "y": ["Infinity"], "z": {"w": "-Infinity"}, "n": 1.5}] * 3


def test_run_passes_what_plan_prints_escaped(tmp_path, env):
    proc = run_cli(
        "run", str(_suite(tmp_path, "print")), "--planners", "hs", "--db",
        str(tmp_path / "r.sqlite"), "--no-progress", env=env, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "\x1b" not in proc.stdout + proc.stderr
    assert proc.stdout.count("\\x1b[2J\\x1b]0;pwned\\x07 plan says hi\n") == 3
    assert proc.stderr.count("\\x1b[31m to stderr\n") == 3


# --- the worker's side, in this process ------------------------------------------------------


def test_info_keeps_finite_values_and_caps_what_non_finite_ones_become():
    info = {"a": float("nan"), "b": np.float64("inf"), "c": [1, -float("inf")], "d": 2**70}
    assert worker._json_safe(info) == {
        "a": "NaN",
        "b": "Infinity",
        "c": [1, "-Infinity"],
        "d": "(integer of 22 digits)",
    }
    # The cap counts what is stored: 1 700 NaNs are under it as NaN, over it as "NaN".
    many = {"x": [float("nan")] * 1_700}
    stored = len(json.dumps({"x": ["NaN"] * 1_700}))
    assert len(json.dumps(many)) < worker.MAX_INFO_CHARS < stored
    assert worker._json_safe(many) == {"info": f"(dropped: {stored} characters of info)"}


class _Interrupts:
    def plan(self, problem, budget, rng):
        raise KeyboardInterrupt


def test_a_keyboard_interrupt_in_the_driver_still_stops_the_run(monkeypatch):
    """Outside an isolated worker (``--in-process``), Ctrl-C raises KeyboardInterrupt inside
    whatever plan() runs: it must stop the run, not become that query's error."""
    grid = np.zeros((4, 4), dtype=bool)
    query = worker.Query(0, "s0", grid, (0, 0), (3, 3))
    budget = Budget(time_s=1.0)
    with pytest.raises(KeyboardInterrupt):
        worker.plan_one(_Interrupts(), "ki", query, budget, 0)
    monkeypatch.setattr(worker, "ISOLATED", True)
    raw = worker.plan_one(_Interrupts(), "ki", query, budget, 0)
    assert (raw.status, raw.reason) == ("error", "plan() raised KeyboardInterrupt")
    assert raw.time_s is not None
