"""Unavailable is not a failure (issue 38 item 4): a planner whose import, or whose factory,
raises ``ImportError`` (a missing extra) is listed by ``gridbench planners`` as unavailable with
the reason and the extra that provides the missing module; ``gridbench run`` leaves it out
(exit 0, a ``skipping planner`` line on stderr, no run and no results stored for it) and plans
it once it is available. Without the ``learn`` extra (torch and gymnasium blocked), the DQN
family is unavailable with ``pip install 'gridbench[learn]'`` while astar, bfs and qlearning
plan."""

from __future__ import annotations

import re
import sqlite3
from pathlib import Path

import pytest
from conftest import ROOT, cli_env, run_cli, write_plugin

#: A planner (its module imports a module an extra of its distribution provides).
NEEDS_EXTRA = """
import no_such_extra_mod  # provided by the distribution's extra "fast"


def make(**config):
    '''Needs its fast extra (test plugin).'''
    from planners.astar import make as make_astar

    return make_astar()
"""

#: Imports cleanly; its factory imports what is missing (what the DQN factories do for torch).
FACTORY_NEEDS = """
def make(**config):
    '''Imports what it needs when made (test plugin).'''
    import no_such_factory_mod  # noqa: F401
    from planners.astar import make as make_astar

    return make_astar()
"""

TINY = (
    "name: tiny\nseed: 5\ncount: 3\nmap: {generator: random, size: 8, density: 0.2}\n"
    "scenario: {max_distance: 25}\nbudget: {time_s: 1.0, max_steps: 25}\n"
)


def _with_extra(site: Path, dist: str, extra: str, requirement: str) -> None:
    """Declare in ``dist``'s metadata that ``extra`` requires ``requirement``."""
    (meta,) = site.glob(f"{dist}-*.dist-info/METADATA")
    meta.write_text(
        meta.read_text() + f'Provides-Extra: {extra}\nRequires-Dist: {requirement}; extra == "'
        f'{extra}"\n'
    )


def _listing(proc) -> dict[str, str]:
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    return {line.split()[0]: line for line in proc.stdout.splitlines() if line.strip()}


def _db(db: Path, sql: str) -> list[tuple]:
    with sqlite3.connect(db) as conn:
        return conn.execute(sql).fetchall()


def _stored(db: Path, planner: str) -> tuple[int, list[str]]:
    """(runs of ``planner``, statuses of its results)."""
    runs = _db(db, f"SELECT COUNT(*) FROM runs WHERE planner = '{planner}'")[0][0]
    statuses = _db(
        db,
        f"SELECT status FROM results JOIN runs ON runs.id = run_id WHERE planner = '{planner}'",
    )
    return runs, [s for (s,) in statuses]


@pytest.mark.slow
def test_a_missing_extra_is_unavailable_skipped_and_plans_once_installed(tmp_path):
    site, work = tmp_path / "site", tmp_path / "work"
    work.mkdir()
    write_plugin(site, "uplug", {"needs-fast": "uplug:make"}, NEEDS_EXTRA)
    # Named with a dash and in capitals in the metadata: matched to the module all the same.
    _with_extra(site, "uplug", "fast", "No-Such_Extra-Mod>=1")
    (work / "tiny.yaml").write_text(TINY)
    env = cli_env(site)
    reason = "No module named 'no_such_extra_mod' (pip install 'uplug[fast]')"

    line = _listing(run_cli("planners", env=env, cwd=work, timeout=120))["needs-fast"]
    assert f"unavailable: {reason}" in line, line
    assert "Needs its fast extra" in line  # the description still shows

    args = ("run", "tiny.yaml", "--planners", "all", "--db", "r.sqlite", "--no-progress")
    proc = run_cli(*args, env=env, cwd=work, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"gridbench: skipping planner 'needs-fast': unavailable: {reason}" in proc.stderr
    assert _stored(work / "r.sqlite", "needs-fast") == (0, [])
    assert _stored(work / "r.sqlite", "astar") == (1, ["ok"] * 3)
    assert "needs-fast" not in proc.stdout

    (site / "no_such_extra_mod.py").write_text("")  # the extra is installed
    line = _listing(run_cli("planners", env=env, cwd=work, timeout=120))["needs-fast"]
    assert "unavailable" not in line and "available" in line, line
    again = run_cli(
        "run", "tiny.yaml", "--planners", "astar,needs-fast", "--db", "r.sqlite", "--no-progress",
        env=env, cwd=work, timeout=300,
    )  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert "skipping" not in again.stderr
    assert _stored(work / "r.sqlite", "needs-fast") == (1, ["ok"] * 3)
    assert "astar: 3 results already in the database, 0 new" in again.stdout


@pytest.mark.slow
def test_a_factory_import_error_is_unavailable_not_a_failure(tmp_path):
    site, work = tmp_path / "site", tmp_path / "work"
    work.mkdir()
    write_plugin(site, "fplug", {"made-late": "fplug:make"}, FACTORY_NEEDS)
    (work / "tiny.yaml").write_text(TINY)
    env = cli_env(site)

    # Nothing says so before it is made (no extra of its distribution provides the module).
    line = _listing(run_cli("planners", env=env, cwd=work, timeout=120))["made-late"]
    assert "unavailable" not in line, line

    args = ("run", "tiny.yaml", "--planners", "astar,made-late", "--db", "r.sqlite")
    proc = run_cli(*args, "--no-progress", env=env, cwd=work, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    skip = "gridbench: skipping planner 'made-late': unavailable: No module named "
    assert f"{skip}'no_such_factory_mod'" in proc.stderr, proc.stderr
    assert "cannot build planner" not in proc.stdout + proc.stderr
    assert _stored(work / "r.sqlite", "made-late") == (0, [])
    assert _stored(work / "r.sqlite", "astar") == (1, ["ok"] * 3)

    (site / "no_such_factory_mod.py").write_text("")
    again = run_cli(*args, "--no-progress", env=env, cwd=work, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "skipping" not in again.stderr
    assert _stored(work / "r.sqlite", "made-late") == (1, ["ok"] * 3)


def test_a_factory_error_that_is_no_import_error_still_fails_its_queries(tmp_path):
    """Today's behaviour for any other exception from a factory (tests/test_hostile_plugins.py
    covers the misbehaving ones): the queries are stored as errors with the reason."""
    site, work = tmp_path / "site", tmp_path / "work"
    work.mkdir()
    source = "def make(**config):\n    raise RuntimeError('no licence server')\n"
    write_plugin(site, "eplug", {"licensed": "eplug:make"}, source)
    (work / "tiny.yaml").write_text(TINY)
    proc = run_cli(
        "run", "tiny.yaml", "--planners", "licensed", "--db", "r.sqlite", "--no-progress",
        env=cli_env(site), cwd=work, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "skipping" not in proc.stderr
    assert _stored(work / "r.sqlite", "licensed") == (1, ["error"] * 3)
    reasons = _db(work / "r.sqlite", "SELECT DISTINCT reason FROM results")
    assert reasons == [("cannot build planner: RuntimeError: no licence server",)]


#: Without the learn extra: torch and gymnasium cannot be imported (in workers too).
NO_LEARN = "import sys\nsys.modules['torch'] = None\nsys.modules['gymnasium'] = None\n"


def _no_learn(tmp_path: Path) -> tuple[dict[str, str], Path]:
    blocker = tmp_path / "blocker"
    blocker.mkdir()
    (blocker / "sitecustomize.py").write_text(NO_LEARN)
    suite = (ROOT / "suites" / "random_8x8.yaml").read_text()
    small = re.sub(r"(?m)^count: \d+$", "count: 4", suite)
    small = re.sub(r"(?m)^(\s+train_episodes:) \d+$", r"\1 50", small)
    assert small != suite
    path = tmp_path / "random_8x8.yaml"
    path.write_text(small)
    return cli_env(blocker), path


def test_without_the_learn_extra_dqn_is_unavailable_and_search_plans(tmp_path):
    env, suite = _no_learn(tmp_path)
    check = run_cli("planners", env=env, cwd=tmp_path, timeout=120)
    lines = _listing(check)
    for name in ("dqn", "p-dqn", "n-dqn", "pn-dqn", "neural-astar"):
        assert "unavailable: " in lines[name], lines[name]
        assert "(pip install 'gridbench[learn]')" in lines[name], lines[name]
    assert "unavailable" not in lines["astar"] + lines["bfs"]
    # Neural A*'s vanilla search needs no torch (only the CNN encoder does): it stays available.
    assert "unavailable" not in lines["neural-astar-vanilla"], lines["neural-astar-vanilla"]

    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run", str(suite), "--planners", "astar,bfs,dqn", "--db", str(db), "--no-progress",
        env=env, cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    skip = [line for line in proc.stderr.splitlines() if "skipping planner 'dqn'" in line]
    assert len(skip) == 1 and "(pip install 'gridbench[learn]')" in skip[0], proc.stderr
    assert _stored(db, "dqn") == (0, [])
    for name in ("astar", "bfs"):
        assert _stored(db, name) == (1, ["ok"] * 4), name


def test_without_the_learn_extra_qlearning_plans(tmp_path):
    env, suite = _no_learn(tmp_path)
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run", str(suite), "--planners", "qlearning,dqn", "--db", str(db), "--no-progress",
        env=env, cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "skipping planner 'qlearning'" not in proc.stderr, proc.stderr
    runs, statuses = _stored(db, "qlearning")
    assert runs == 1 and len(statuses) == 4 and "error" not in statuses, statuses


def test_the_extra_is_read_from_the_distribution_metadata():
    """gridbench's own extras (pyproject.toml): torch and gymnasium are ``learn``, pandas
    ``leaderboard``, ray ``ray``; a module no extra provides gets no hint."""
    from importlib.metadata import distribution

    from gridbench import registry

    dist = distribution("gridbench")
    assert registry._extra_for("torch", dist) == "learn"
    assert registry._extra_for("gymnasium", dist) == "learn"
    assert registry._extra_for("pandas", dist) == "leaderboard"
    assert registry._extra_for("ray", dist) == "ray"
    assert registry._extra_for("no_such_module_xyz", dist) is None
    missing = ModuleNotFoundError("No module named 'no_such_module_xyz'", name="no_such_module_xyz")
    assert registry.import_reason(missing) == "No module named 'no_such_module_xyz'"
    said = ImportError("ompl is not installed (pip install 'gridbench[ompl]')", name="ompl")
    assert registry.import_reason(said) == "ompl is not installed (pip install 'gridbench[ompl]')"
