"""The planner contract (gridbench.api) as a plugin author meets it, through the CLI.

Each test is one finding of the walk-through in issue 18: a plugin's version is part of the
run's identity; a bad planner config stops the run before any query; the suite's step limit
binds every planner; a plugin's failure reason is kept; retrained weights plan again; runs can
be re-planned and forgotten.
"""

from __future__ import annotations

import ast
import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, cli_env, run_cli, write_plugin, write_suite

from gridbench.api import ConfigError, Problem, parse_config

WALKER = """
from gridbench.api import PlanResult

MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1))


class Walker:
    '''A random walk until the goal: valid paths, far longer than a step limit allows.'''

    def plan(self, problem, budget, rng):
        grid, cell, path = problem.grid, problem.start, [problem.start]
        for _ in range(100_000):
            if cell == problem.goal:
                return PlanResult(path=path)
            dr, dc = MOVES[int(rng.integers(4))]
            r, c = cell[0] + dr, cell[1] + dc
            if 0 <= r < grid.shape[0] and 0 <= c < grid.shape[1] and not grid[r, c]:
                cell = (r, c)
                path.append(cell)
        return PlanResult(path=None, failure="walked 100000 steps without reaching the goal")


class Quitter:
    def plan(self, problem, budget, rng):
        return PlanResult(path=None, failure="refuses on principle")


def make_walker(**config):
    '''A random walk.'''
    if config:
        from gridbench.api import ConfigError
        raise ConfigError(f"unknown config key {sorted(config)[0]!r} for planner 'walker'")
    return Walker()


def make_quitter(**config):
    '''Never plans.'''
    return Quitter()
"""

POINTS = {"walker": "walkplug:make_walker", "quitter": "walkplug:make_quitter"}


def _db_rows(db: Path, sql: str) -> list[tuple]:
    with sqlite3.connect(db) as conn:
        return conn.execute(sql).fetchall()


def _plugin(tmp_path: Path, version: str = "0.1") -> dict[str, str]:
    return cli_env(write_plugin(tmp_path / "site", "walkplug", POINTS, WALKER, version))


@pytest.mark.slow
def test_a_plugin_version_bump_plans_again(tmp_path, small_suite):
    db = tmp_path / "r.sqlite"
    args = ("run", str(small_suite), "--planners", "quitter", "--db", str(db), "--no-progress")
    first = run_cli(*args, env=_plugin(tmp_path, "0.1"))
    assert first.returncode == 0, first.stderr
    again = run_cli(*args, env=_plugin(tmp_path, "0.1"))
    assert "40 results already in the database, 0 new" in again.stdout
    bumped = run_cli(*args, env=_plugin(tmp_path, "0.2"))
    assert bumped.returncode == 0, bumped.stderr
    assert "already in the database" not in bumped.stdout
    identities = _db_rows(db, "SELECT planner_identity FROM runs ORDER BY id")
    first_id, bumped_id = (json.loads(row[0]) for row in identities)
    assert [first_id.pop("version"), bumped_id.pop("version")] == ["0.1", "0.2"]
    assert first_id == bumped_id and set(first_id) == {"source"}  # the same code, another version
    assert _db_rows(db, "SELECT COUNT(*) FROM results") == [(80,)]


def test_a_bad_planner_config_exits_2_before_any_query(tmp_path):
    suite = write_suite(
        tmp_path / "typo.yaml",
        """
        name: typo
        count: 5
        map: {generator: random, size: 8, density: 0.2}
        planners:
          astar: {max_expansion: 10}
        """,
    )
    db = tmp_path / "r.sqlite"
    proc = run_cli("run", str(suite), "--planners", "bfs,astar", "--db", str(db))
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert "typo" in line and "'astar'" in line and "'max_expansion'" in line
    assert "did you mean 'max_expansions'" in line
    # Nothing planned, nothing stored: not even bfs, which came first.
    assert not db.exists() or _db_rows(db, "SELECT COUNT(*) FROM results") == [(0,)]


def test_a_plugin_config_error_names_the_plugin(tmp_path, small_suite):
    suite = small_suite.read_text() + "planners:\n  walker: {bogus: 1}\n"
    path = write_suite(tmp_path / "bogus.yaml", suite)
    proc = run_cli(
        "run",
        str(path),
        "--planners",
        "walker",
        "--db",
        str(tmp_path / "r.sqlite"),
        env=_plugin(tmp_path),
    )
    assert proc.returncode == 2
    assert "'bogus'" in proc.stderr and "walker" in proc.stderr


def test_the_step_limit_binds_every_planner_and_failure_reasons_are_kept(tmp_path, small_suite):
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run",
        str(small_suite),
        "--planners",
        "walker,quitter",
        "--db",
        str(db),
        "--no-progress",
        env=_plugin(tmp_path),
    )
    assert proc.returncode == 0, proc.stderr
    rows = _db_rows(
        db,
        "SELECT planner, status, reason, path_length FROM results JOIN runs ON runs.id = run_id",
    )
    walks = [r for r in rows if r[0] == "walker"]
    too_long = [r for r in walks if r[1] == "too-long"]
    # A random walk on an 8x8 map almost never fits in 25 steps; every longer one is a failure.
    assert len(too_long) >= 30
    assert all(r[3] > 25 and "over the suite's max_steps 25" in r[2] for r in too_long)
    assert all(r[1] == "ok" and r[3] <= 25 for r in walks if r[1] != "too-long")
    quits = [r for r in rows if r[0] == "quitter"]
    assert {(r[1], r[2]) for r in quits} == {("no-path", "refuses on principle")}
    assert "quitter: most common failure: no-path 40 of 40 failures (refuses on principle)" in (
        proc.stdout
    )


@pytest.mark.slow
def test_rerun_plans_again_and_forget_removes_runs(tmp_path, small_suite):
    db = tmp_path / "r.sqlite"
    base = ("run", str(small_suite), "--planners", "astar,bfs", "--db", str(db), "--no-progress")
    assert run_cli(*base).returncode == 0
    rerun = run_cli(*base, "--rerun")
    assert rerun.returncode == 0 and "already in the database" not in rerun.stdout
    assert _db_rows(db, "SELECT planner, attempt FROM runs ORDER BY id") == [
        ("astar", 0),
        ("bfs", 0),
        ("astar", 1),
        ("bfs", 1),
    ]
    # Without a terminal, forget says what it would remove and removes nothing without --yes.
    asked = run_cli("forget", "--db", str(db), "--planner", "astar")
    assert asked.returncode == 2 and "--yes" in asked.stderr
    assert "2 run(s)" in asked.stdout and "astar {} on small" in asked.stdout
    gone = run_cli("forget", "--db", str(db), "--planner", "astar", "--yes")
    assert gone.returncode == 0 and "removed 2 run(s)" in gone.stdout
    assert _db_rows(db, "SELECT DISTINCT planner FROM runs") == [("bfs",)]
    assert _db_rows(db, "SELECT COUNT(*) FROM results") == [(40 * 2,)]
    none = run_cli("forget", "--db", str(db), "--suite", "nothing-like-it", "--yes")
    assert none.returncode == 0 and "no stored run matches" in none.stdout


@pytest.mark.slow
def test_changed_weights_plan_again(tmp_path):
    torch = pytest.importorskip("torch")
    from planners.dqn import checkpoint

    shipped = ROOT / "planners" / "dqn" / "shipped" / "dqn-grid-cb769bfe2ee7.pt"
    copy = tmp_path / "dqn-copy.pt"
    shutil.copy(shipped, copy)
    suite = write_suite(
        tmp_path / "five.yaml",
        (ROOT / "suites" / "random_5x5.yaml").read_text().replace("count: 2000", "count: 30"),
    )
    db = tmp_path / "r.sqlite"
    args = (
        "run",
        str(suite),
        "--planners",
        "dqn",
        "--db",
        str(db),
        "--no-progress",
        "--checkpoint",
        f"dqn={copy}",
    )
    assert run_cli(*args).returncode == 0
    assert "already in the database" in run_cli(*args).stdout
    tensors, meta = checkpoint.load(copy)
    layer = next(iter(tensors["q"]))
    tensors["q"][layer] = tensors["q"][layer] + 0.01 * torch.ones_like(tensors["q"][layer])
    checkpoint.save(copy, tensors, meta)
    changed = run_cli(*args)
    assert changed.returncode == 0, changed.stderr
    assert "already in the database" not in changed.stdout
    runs = _db_rows(db, "SELECT planner_identity, weights_path, train_steps FROM runs")
    assert len(runs) == 2 and runs[0][0] != runs[1][0]
    steps = meta["steps"]
    assert all('"weights": "' in r[0] and r[1] == str(copy) and r[2] == steps for r in runs)


def test_problem_rejects_cells_outside_or_blocked():
    grid = np.zeros((3, 4), dtype=bool)
    grid[1, 1] = True
    Problem(grid, (0, 0), (2, 3))
    with pytest.raises(ValueError, match="outside the 3x4 grid"):
        Problem(grid, (0, 0), (3, 0))
    with pytest.raises(ValueError, match="start .* is outside"):
        Problem(grid, (-1, 0), (0, 0))
    with pytest.raises(ValueError, match=r"goal \(1, 1\) is a blocked cell"):
        Problem(grid, (0, 0), (1, 1))


def test_parse_config_checks_keys_types_and_ranges():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Settings:
        radius: float = 1.0
        mode: str = "a"
        limit: int | None = None

        def __post_init__(self):
            if self.radius <= 0:
                raise ValueError(f"radius must be > 0, got {self.radius}")

    assert parse_config(Settings, {"radius": 2, "limit": 3}, "p") == Settings(2.0, "a", 3)
    with pytest.raises(ConfigError, match="unknown config key 'radus'.*did you mean 'radius'"):
        parse_config(Settings, {"radus": 2}, "p")
    with pytest.raises(ConfigError, match="'limit' for planner 'p' must be int | None, got 'x'"):
        parse_config(Settings, {"limit": "x"}, "p")
    with pytest.raises(ConfigError, match="'mode' .* must be str, got 3"):
        parse_config(Settings, {"mode": 3}, "p")
    with pytest.raises(ConfigError, match="radius must be > 0"):
        parse_config(Settings, {"radius": -1}, "p")
    with pytest.raises(ConfigError, match="must be float"):
        parse_config(Settings, {"radius": True}, "p")


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports, at any depth (inside functions too), made absolute."""
    tree = ast.parse(path.read_text())
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            found.add(module)
            found.update(f"{module}.{alias.name}" for alias in node.names)
    return found


def _module(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def test_the_framework_imports_no_planner_and_has_no_import_cycle():
    files = sorted((ROOT / "gridbench").rglob("*.py"))
    modules = {_module(p): p for p in files}
    graph = {}
    for name, path in modules.items():
        imports = _imports(path)
        bad = sorted(m for m in imports if m == "planners" or m.startswith("planners."))
        assert not bad, f"{name} imports {bad}"
        graph[name] = {m for m in imports if m in modules and m != name}
    # A module importing its own package's __init__ is not a cycle worth flagging when the
    # package's __init__ imports nothing of it; everything else must be acyclic.
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = trail[trail.index(nxt) :] + [nxt] if nxt in trail else [node, nxt]
                raise AssertionError(f"import cycle: {' -> '.join(cycle)}")
            if nxt not in state:
                visit(nxt, [*trail, nxt])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])


def _shipped_copy(tmp_path: Path, name: str, count: int) -> Path:
    text = (ROOT / "suites" / f"{name}.yaml").read_text()
    lines = [f"count: {count}" if line.startswith("count:") else line for line in text.splitlines()]
    return write_suite(tmp_path / f"{name}.yaml", "\n".join(lines) + "\n")


@pytest.mark.slow
def test_an_untrained_learner_is_listed_apart_and_a_trained_one_shows_its_training(tmp_path):
    pytest.importorskip("torch")
    pytest.importorskip("pandas")
    db = tmp_path / "r.sqlite"
    maze = _shipped_copy(tmp_path, "maze_31x31", 20)
    proc = run_cli("run", str(maze), "--planners", "astar,pn-dqn", "--db", str(db), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert "pn-dqn: not trained for this suite" in proc.stdout
    assert f"gridbench train pn-dqn --suite {maze}" in proc.stdout
    assert _db_rows(
        db,
        "SELECT DISTINCT status FROM results JOIN runs ON runs.id = run_id "
        "WHERE planner = 'pn-dqn'",
    ) == [("untrained",)]
    eight = _shipped_copy(tmp_path, "random_8x8", 20)
    proc = run_cli("run", str(eight), "--planners", "pn-dqn", "--db", str(db), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "board"
    board = run_cli("leaderboard", "--db", str(db), "--out", str(out))
    assert board.returncode == 0, board.stderr
    import pandas as pd

    summary = pd.read_csv(out / "summary.csv")
    untrained = summary[(summary.suite == "maze_31x31") & (summary.planner == "pn-dqn")]
    assert len(untrained) == 1 and untrained["rank"].isna().all()
    ranked = summary[(summary.suite == "maze_31x31") & (summary.planner == "astar")]
    assert ranked["rank"].tolist() == [1]
    trained = summary[(summary.suite == "random_8x8") & (summary.planner == "pn-dqn")]
    # The training the shipped 8x8 checkpoint records, as the board shows it.
    from planners.dqn import checkpoint

    _, meta = checkpoint.load(ROOT / "planners" / "dqn" / "shipped" / "pn-dqn-grid-f26119edf982.pt")
    assert trained["train_steps"].tolist() == [meta["steps"]]
    assert trained["train_time_s"].tolist() == [pytest.approx(meta["wall_s"])]
    page = (out / "README.md").read_text().replace("\\_", "_")  # Markdown escapes _
    assert "not trained for this suite" in page
    assert f"gridbench train pn-dqn --suite {maze}" in page
    assert f"{meta['steps'] / 1e6:.1f} M steps" in page
    comparisons = (out / "comparisons.csv").read_text()
    assert "pn-dqn" not in "\n".join(
        line for line in comparisons.splitlines() if "maze_31x31" in line
    )


def test_shipped_suites_by_name_from_an_empty_folder(tmp_path):
    code = (
        "import gymnasium, gridbench; "
        "env = gymnasium.make('gridbench/GridNav-v0', source='random_5x5'); "
        "obs, info = env.reset(seed=0); print(obs.shape)"
    )
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=cli_env()
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "(4, 5, 5)"
    listed = run_cli("suites", cwd=tmp_path)
    assert listed.returncode == 0 and "random_5x5" in listed.stdout
