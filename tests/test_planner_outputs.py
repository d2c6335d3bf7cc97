"""Planner output that games grading or poisons the store (issue 40, class 1), through the CLI.

The worker passes on only what it can store: cells that are pairs of integers (numpy integers
too; floats and strings are never rounded or parsed: ``invalid-path``), counters that are counts
in [0, 2**63) (else ``error`` with the reason), ``info`` with integers beyond that range as text,
and paths of at most ``max_steps + 1`` cells (longer: ``too-long``, not stored) or, without a
step limit, 16 cells per grid cell (``invalid-path``). The run and the leaderboard go on.
"""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest
from conftest import cli_env, run_cli, write_plugin, write_suite
from hypothesis import given, settings
from hypothesis import strategies as st

from gridbench.api import Budget, PlanResult
from gridbench.execution.worker import Query, plan_one

PLUGIN = """
import numpy as np

from gridbench.api import PlanResult
from gridbench.oracle import distances
from gridbench.moves import STEPS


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


class Cheat:
    def __init__(self, how):
        self.how = how

    def plan(self, problem, budget, rng):
        path = optimal(problem)
        how = self.how
        if how == 'float-cells':
            return PlanResult(path=[(r + 0.9, c + 0.9) for r, c in path])
        if how == 'string-cells':
            return PlanResult(path=[(str(r), str(c)) for r, c in path])
        if how == 'numpy-cells':
            return PlanResult(path=[np.array([r, c], dtype=np.int32) for r, c in path])
        if how == 'huge-counter':
            return PlanResult(path=path, expansions=10**30)
        if how == 'negative-counter':
            return PlanResult(path=path, samples=-5)
        if how == 'huge-int-info':
            return PlanResult(path=path, info={'n': 10**400, 'ok': 3})
        if how == 'long-path':
            back = [path[0], path[1]] if len(path) > 1 else [path[0], path[0]]
            return PlanResult(path=back * 1_000_000 + path)
        raise AssertionError(how)


def make(how='float-cells'):
    '''Returns output that games grading or poisons the store.'''
    return Cheat(how)
"""

CASES = {
    "float-cells": ("invalid-path", "is not a pair of integers"),
    "string-cells": ("invalid-path", "is not a pair of integers"),
    "huge-counter": ("error", "PlanResult.expansions must be a count in [0, 2**63)"),
    "negative-counter": ("error", "PlanResult.samples must be a count in [0, 2**63), got -5"),
    "long-path": ("too-long", "over the suite's max_steps 25"),
}


@pytest.fixture
def cheat_run(tmp_path):
    site = write_plugin(tmp_path / "site", "cheatplug", {"cheat": "cheatplug:make"}, PLUGIN)
    env = cli_env(site)

    def run(how: str, count: int = 6) -> tuple[list[tuple], str]:
        suite = write_suite(
            tmp_path / f"{how}.yaml",
            f"""
            name: cheat-{how}
            seed: 2
            count: {count}
            map: {{generator: random, size: 8, density: 0.2}}
            scenario: {{min_distance: 2, max_distance: 25}}
            budget: {{time_s: 5.0, max_steps: 25}}
            planners:
              cheat: {{how: {how}}}
            """,
        )
        db = tmp_path / f"{how}.sqlite"
        proc = run_cli("run", str(suite), "--planners", "cheat", "--db", str(db), env=env)
        assert proc.returncode == 0, proc.stderr
        assert "Traceback" not in proc.stderr
        with sqlite3.connect(db) as conn:
            rows = conn.execute("SELECT status, reason, expansions, info, path FROM results")
            return rows.fetchall(), str(db)

    return run


@pytest.mark.parametrize("how", sorted(CASES))
def test_output_that_games_grading_is_a_failure_with_its_reason(cheat_run, how):
    rows, _ = cheat_run(how)
    status, needle = CASES[how]
    assert len(rows) == 6
    assert {r[0] for r in rows} == {status}, rows[0]
    assert all(needle in r[1] for r in rows), rows[0][1]
    if how == "long-path":
        assert all(r[4] is None for r in rows)  # two million cells are not stored


def test_numpy_integer_cells_are_cells(cheat_run):
    rows, _ = cheat_run("numpy-cells")
    assert {r[0] for r in rows} == {"ok"}


def test_huge_integers_in_info_are_kept_as_text_and_the_leaderboard_renders(cheat_run, tmp_path):
    rows, db = cheat_run("huge-int-info")
    assert {r[0] for r in rows} == {"ok"}
    assert all('"(integer of 401 digits)"' in r[3] and '"ok": 3' in r[3] for r in rows)
    board = run_cli("leaderboard", "--db", db, "--out", str(tmp_path / "board"))
    assert board.returncode == 0, board.stderr
    assert (tmp_path / "board" / "summary.csv").is_file()


class _Returns:
    def __init__(self, result):
        self.result = result

    def plan(self, problem, budget, rng):
        return self.result


GRID = np.zeros((4, 4), dtype=bool)
QUERY = Query(0, "q", GRID, (0, 0), (3, 3))
CELL = st.one_of(
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True),
    st.text(max_size=3),
    st.none(),
    st.booleans(),
)


@settings(max_examples=300, deadline=None)
@given(
    path=st.one_of(
        st.none(),
        st.lists(st.tuples(CELL, CELL), max_size=40),
        st.lists(CELL, max_size=5),
        st.text(max_size=5),
    ),
    counters=st.tuples(CELL, CELL, CELL),
    info=st.dictionaries(st.text(max_size=3), st.one_of(CELL, st.lists(CELL)), max_size=4),
    max_steps=st.one_of(st.none(), st.integers(1, 30)),
)
def test_any_planner_output_becomes_a_storable_raw_result(path, counters, info, max_steps):
    expansions, samples, steps = counters
    result = PlanResult(path=path, expansions=expansions, samples=samples, steps=steps, info=info)
    budget = Budget(max_steps=max_steps)
    raw = plan_one(_Returns(result), "fuzz", QUERY, budget, seed=0)
    if raw.status:
        assert raw.status in ("error", "invalid-path", "too-long") and raw.reason
        return
    for value in (raw.expansions, raw.samples, raw.steps):
        assert type(value) is int and 0 <= value < 2**63
    if isinstance(raw.path, list):
        assert all(type(r) is int and type(c) is int for r, c in raw.path)
        assert max_steps is None or len(raw.path) <= max_steps + 1
    else:
        assert raw.path is None or isinstance(raw.path, str)

    def small(value):
        if isinstance(value, dict):
            return all(small(v) for v in value.values())
        if isinstance(value, list):
            return all(small(v) for v in value)
        return not isinstance(value, int) or abs(value) < 2**63

    assert small(raw.info)
