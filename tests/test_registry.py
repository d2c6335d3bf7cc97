"""The planner registry: entry points, lazy loading, friendly errors, third-party plugins."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys

import numpy as np
import pytest
from conftest import cli_env, run_cli, write_plugin

from gridbench import registry
from gridbench.api import Budget, Planner, Problem
from gridbench.errors import GridbenchError

PLUGIN = """
'''A third-party test plugin.'''
from gridbench.api import PlanResult
from gridbench.oracle import bfs_distances


class Greedy:
    '''Descends the BFS distance field (a correct but oracle-based planner, for tests).'''

    def plan(self, problem, budget, rng):
        d = bfs_distances(problem.grid, problem.goal)
        cell = problem.start
        path = [cell]
        while cell != problem.goal:
            r, c = cell
            for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                if 0 <= nr < d.shape[0] and 0 <= nc < d.shape[1] and d[nr, nc] == d[r, c] - 1:
                    cell = (nr, nc)
                    break
            path.append(cell)
        return PlanResult(path=path)


def make(**config):
    '''Greedy descent of the BFS field (test plugin).'''
    return Greedy()
"""


def test_builtin_names_and_descriptions():
    names = registry.names()
    assert "astar" in names and "bfs" in names
    assert "A*" in registry.describe("astar")


def test_make_returns_a_planner_that_plans():
    planner = registry.make("astar")
    assert isinstance(planner, Planner)
    grid = np.zeros((4, 4), dtype=bool)
    res = planner.plan(Problem(grid, (0, 0), (3, 3)), Budget(), np.random.default_rng(0))
    assert len(res.path) == 7


def test_unknown_name_suggests_close_matches():
    with pytest.raises(GridbenchError, match="did you mean astar"):
        registry.make("astr")
    with pytest.raises(GridbenchError, match="did you mean astar"):
        registry.resolve("bfs,astr")


def test_resolve_all_and_lists():
    assert set(registry.resolve("all")) >= {"astar", "bfs"}
    assert registry.resolve("bfs, astar,bfs") == ["bfs", "astar"]
    with pytest.raises(GridbenchError):
        registry.resolve(" ")


def test_listing_imports_no_plugin_code():
    code = (
        "import sys; from gridbench import registry; "
        "names = registry.names(); d = registry.describe('astar'); "
        "assert 'astar' in names and d; "
        "assert 'planners.astar' not in sys.modules, 'listing imported the plugin'; "
        "assert 'torch' not in sys.modules and 'ompl' not in sys.modules; print('ok')"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


@pytest.mark.slow
def test_third_party_plugin_and_broken_plugin(tmp_path, small_suite):
    site = tmp_path / "site"
    write_plugin(site, "greedyplug", {"greedy": "greedyplug:make"}, PLUGIN)
    write_plugin(site, "brokenplug", {"broken": "brokenplug:make"}, "import no_such_module_xyz\n")
    env = cli_env(site)

    listing = run_cli("planners", env=env)
    assert listing.returncode == 0, listing.stderr
    lines = {line.split()[0]: line for line in listing.stdout.splitlines()}
    assert "available" in lines["greedy"] and "test plugin" in lines["greedy"]
    assert "unavailable" in lines["broken"] and "no_such_module_xyz" in lines["broken"]

    db = tmp_path / "r.sqlite"
    proc = run_cli("run", str(small_suite), "--planners", "all", "--db", str(db), env=env)
    assert proc.returncode == 0, proc.stderr
    assert "skipping planner 'broken': unavailable" in proc.stderr
    with sqlite3.connect(db) as conn:
        ran = {r[0] for r in conn.execute("SELECT planner FROM runs")}
        ok = conn.execute(
            "SELECT COUNT(*), SUM(success) FROM results JOIN runs ON runs.id = run_id "
            "WHERE planner = 'greedy'"
        ).fetchone()
    assert {"astar", "bfs", "greedy"} <= ran and "broken" not in ran
    assert ok == (40, 40)


SUITE_AWARE = """
from gridbench.api import PlanResult, suite_aware
from planners.astar import make as make_astar


class Aware:
    def __init__(self, suite):
        self.suite = suite
        self.inner = make_astar()

    def plan(self, problem, budget, rng):
        res = self.inner.plan(problem, budget, rng)
        info = {"trained_for": dict(self.suite.distribution), "suite": self.suite.name}
        return PlanResult(path=res.path, info=info)


@suite_aware
def make(suite, **config):
    '''Sees the suite's distribution (as learners do to find their checkpoint).'''
    return Aware(suite)
"""


def test_factories_that_take_suite_get_the_suite_distribution(tmp_path, small_suite):
    site = write_plugin(tmp_path / "site", "awareplug", {"aware": "awareplug:make"}, SUITE_AWARE)
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run", str(small_suite), "--planners", "aware", "--db", str(db), env=cli_env(site)
    )
    assert proc.returncode == 0, proc.stderr
    with sqlite3.connect(db) as conn:
        infos = {r[0] for r in conn.execute("SELECT info FROM results")}
    assert len(infos) == 1
    info = json.loads(infos.pop())
    seen = info["trained_for"]
    assert info["suite"] == "small"
    assert seen == {
        "generator": "random",
        "height": 8,
        "width": 8,
        "params": {"density": [0.1, 0.3]},
        "min_distance": 1,
        "max_distance": 25,
        "max_steps": 25,
    }
