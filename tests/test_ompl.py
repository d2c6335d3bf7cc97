"""The OMPL adapter: exact geometry, valid and repeatable paths, every planner, quiet and robust.

The success-rate and clipping tests run seeded subsets (150 scenarios per suite per planner; 500
maps of 128x128 for clipping) and are marked slow; everything else takes seconds.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sqlite3
import subprocess
import sys
import textwrap
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, cli_env, run_cli, write_plugin, write_suite

from gridbench.api import Budget, Problem
from gridbench.errors import GridbenchError
from gridbench.metrics import validate_path
from gridbench.moves import illegal_step, path_cost
from gridbench.scenarios import generate_scenarios
from gridbench.suite import load_suite

HAVE_OMPL = importlib.util.find_spec("ompl") is not None
pytestmark = pytest.mark.skipif(not HAVE_OMPL, reason="ompl is not installed")
if HAVE_OMPL:
    from planners import ompl as adapter

#: What the ompl 2.0.1 wheel binds (the issue lists them); other versions may bind more.
BOUND_2_0_1 = {
    "AORRTC", "BFMT", "BITstar", "BKPIECE1", "FMT", "InformedRRTstar", "KPIECE1", "LBKPIECE1",
    "PRM", "PRMstar", "RRT", "RRTConnect", "RRTstar", "SORRTstar",
}  # fmt: skip
#: Planners whose paths depend on timing even in first-solution mode (PRM checks for a
#: solution in a thread of its own).
TIMING_DEPENDENT = {"PRM", "PRMstar"}


def subset(suite_path: Path | str, n: int) -> tuple[object, list]:
    """A seeded subset of ``n`` scenarios of a suite, in suite order."""
    suite = load_suite(suite_path)
    scenarios = suite.scenarios()
    picks = np.random.default_rng(2024).choice(len(scenarios), size=n, replace=False)
    return suite, [scenarios[i] for i in sorted(picks)]


def query_rng(index: int) -> np.random.Generator:
    return np.random.default_rng([11, index])


@pytest.fixture(scope="module")
def planners() -> dict:
    """One planner per supported name (making one compiles/loads the kernels once)."""
    return {name: adapter.make(name) for name in adapter.names()}


# --------------------------------------------------------------------------------------------
# Geometry: exact references.
# --------------------------------------------------------------------------------------------


def touches(p0: tuple, p1: tuple, cell: tuple[int, int], grow: Fraction = Fraction(0)) -> bool:
    """Whether the closed segment p0-p1 meets the closed square of ``cell`` grown by ``grow``,
    in exact rational arithmetic (Liang-Barsky clipping)."""
    r, c = cell
    x0, y0, x1, y1 = (Fraction(v) for v in (*p0, *p1))
    lo, hi = Fraction(0), Fraction(1)
    axes = ((x0, x1 - x0, c - grow, c + 1 + grow), (y0, y1 - y0, r - grow, r + 1 + grow))
    for start, delta, a, b in axes:
        if delta == 0:
            if not a <= start <= b:
                return False
            continue
        t1, t2 = (a - start) / delta, (b - start) / delta
        if t1 > t2:
            t1, t2 = t2, t1
        lo, hi = max(lo, t1), min(hi, t2)
    return lo <= hi


def nasty_segments(rng: np.random.Generator, n: int, side: int) -> list[tuple]:
    """Segments with endpoints on grid lines, corners and cell centres: diagonals through
    corners, runs along grid lines, points on edges."""
    values = np.arange(0, 2 * side + 1) / 2  # 0, 0.5, 1, ..., side
    out = []
    for _ in range(n):
        x0, y0 = rng.choice(values, 2)
        kind = rng.integers(3)
        if kind == 0:  # 45-degree diagonal through corners
            k = rng.integers(-side, side + 1) / 2
            x1, y1 = x0 + k, y0 + (k if rng.integers(2) else -k)
        elif kind == 1:  # along a grid line or through cell centres
            x1, y1 = (x0, rng.choice(values)) if rng.integers(2) else (rng.choice(values), y0)
        else:
            x1, y1 = rng.choice(values, 2)
        x1, y1 = float(np.clip(x1, 0, side)), float(np.clip(y1, 0, side))
        out.append(((float(x0), float(y0)), (x1, y1)))
    out.append(((1.0, 1.0), (1.0, 1.0)))  # a point on a corner
    out.append(((0.5, 2.0), (0.5, 2.0)))  # a point on an edge
    return out


def test_segment_check_is_exact_on_random_and_degenerate_segments():
    side = 6
    rng = np.random.default_rng(0)
    segments = nasty_segments(rng, 250, side)
    segments += [tuple(map(tuple, rng.uniform(0, side, (2, 2)))) for _ in range(150)]
    segment_is_free = adapter._kernels().segment_is_free
    one_blocked = {}
    for r in range(side):
        for c in range(side):
            grid = np.zeros((side, side), dtype=np.bool_)
            grid[r, c] = True
            one_blocked[r, c] = grid
    margin = Fraction(1, 10**6)
    for p0, p1 in segments:
        for cell, grid in one_blocked.items():
            free = segment_is_free(grid, p0[0], p0[1], p1[0], p1[1])
            if touches(p0, p1, cell):  # never lets a path touch a blocked cell
                assert not free, (p0, p1, cell)
            elif not touches(p0, p1, cell, grow=margin):  # and is exact up to rounding
                assert free, (p0, p1, cell)


def test_corner_and_edge_rules():
    k = adapter._kernels()
    grid = np.zeros((3, 3), dtype=np.bool_)
    grid[0, 1] = True  # one side cell of the corner (1, 1)
    # A diagonal through the corner (x=1, y=1) touches all four cells around it.
    assert not k.segment_is_free(grid, 0.5, 0.5, 1.5, 1.5)
    # Squeezing between two blocked diagonal neighbours is refused as well.
    squeeze = np.zeros((2, 2), dtype=np.bool_)
    squeeze[0, 1] = squeeze[1, 0] = True
    assert not k.segment_is_free(squeeze, 0.5, 0.5, 1.5, 1.5)
    # Running along the edge of a blocked cell touches it; one hair inside the free row does not.
    assert not k.segment_is_free(grid, 0.5, 1.0, 2.5, 1.0)
    assert k.segment_is_free(grid, 0.5, 1.0 + 1e-6, 2.5, 1.0 + 1e-6)
    # Points: inside a free cell, on an edge next to a blocked cell, out of bounds, NaN.
    assert k.point_is_free(grid, 0.5, 0.5)
    assert not k.point_is_free(grid, 1.0, 0.5)
    assert k.point_is_free(grid, 2.0, 2.5)
    assert not k.point_is_free(grid, -0.1, 0.5) and not k.point_is_free(grid, 0.5, 3.1)
    assert not k.point_is_free(grid, math.nan, 0.5)


def test_compiled_kernels_match_the_python_reference():
    k = adapter._kernels()
    rng = np.random.default_rng(1)
    for _ in range(300):
        grid = rng.random((7, 5)) < 0.25
        p = rng.uniform(-0.5, 7.5, 4)
        if rng.integers(3) == 0:
            p = np.round(p * 2) / 2
        args = (grid, p[0] * 5 / 7, p[1], p[2] * 5 / 7, p[3])
        assert k.segment_is_free(*args) == adapter._segment_is_free(*args)


def _free_polylines(k, rng: np.random.Generator, side: int, count: int):
    """``count`` random obstacle-free polylines on ``side`` x ``side`` maps of density 0.2,
    half of them through cell corners and centres: (grid, xs, ys)."""
    found = 0
    while found < count:
        grid = rng.random((side, side)) < 0.2
        points = rng.uniform(0, side, (int(rng.integers(2, 6)), 2))
        if rng.integers(2):  # corners and centres
            points = np.round(points * 2) / 2
        xs, ys = np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1])
        if k.polyline_is_free(grid, xs, ys):
            found += 1
            yield grid, xs, ys


def test_polyline_cells_is_the_4_connected_walk_the_polyline_traverses():
    k = adapter._kernels()
    rng = np.random.default_rng(2)
    side = 12
    for grid, xs, ys in _free_polylines(k, rng, side, 150):
        cells = k.polyline_cells(grid, xs, ys)
        assert (np.abs(np.diff(cells, axis=0)).sum(axis=1) == 1).all()
        assert tuple(cells[0]) == (min(int(ys[0]), side - 1), min(int(xs[0]), side - 1))
        assert tuple(cells[-1]) == (min(int(ys[-1]), side - 1), min(int(xs[-1]), side - 1))
        assert not grid[cells[:, 0], cells[:, 1]].any()
        points = np.column_stack([xs, ys])
        segments = list(zip(points[:-1], points[1:], strict=True))
        for r, c in cells:  # every cell of the walk is one the polyline touches
            assert any(touches(tuple(a), tuple(b), (r, c)) for a, b in segments), (r, c)


def test_path_cell_ids_are_the_walk_as_ids_and_refuse_a_blocked_polyline():
    k = adapter._kernels()
    rng = np.random.default_rng(5)
    height, width = 9, 6
    refused = 0
    for _ in range(200):
        grid = rng.random((height, width)) < 0.2
        points = rng.uniform(0, (width, height), (int(rng.integers(1, 6)), 2))
        if rng.integers(2):  # corners and centres
            points = np.round(points * 2) / 2
        xs, ys = np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1])
        xy = np.concatenate([xs, ys])
        walk = k.polyline_cells(grid, xs, ys)
        walk_ids = (walk[:, 0] * width + walk[:, 1]).tolist()
        free = k.polyline_is_free(grid, xs, ys)
        refused += not free
        for check in (False, True):
            ids = k.path_cell_ids(grid, xy, check).tolist()
            assert ids == adapter._path_cell_ids(grid, xy, check).tolist()
            assert ids == ([] if check and not free else walk_ids)
    assert refused > 0


def test_cell_tables_hold_one_shared_tuple_per_cell():
    for height, width in ((3, 5), (129, 130)):  # a list, and a dict filled on demand
        table = adapter._cell_table(height, width)
        ids = [0, width - 1, width, 2 * width + 3, height * width - 1]
        cells = [table[i] for i in ids]
        assert cells == [divmod(i, width) for i in ids]
        assert all(table[i] is cell for i, cell in zip(ids, cells, strict=True))


@pytest.mark.parametrize("blocked_side", [(1, 0), (0, 1)])
def test_corner_step_goes_through_the_free_side_cell(blocked_side):
    grid = np.zeros((2, 2), dtype=np.bool_)
    grid[blocked_side] = True
    xs, ys = np.array([0.5, 1.5]), np.array([0.5, 1.5])
    cells = [tuple(c) for c in adapter._polyline_cells(grid, xs, ys).tolist()]
    assert cells[0] == (0, 0) and cells[-1] == (1, 1) and len(cells) == 3
    assert not grid[cells[1]]


def _legal_under(grid: np.ndarray, cells: list, moves: str) -> bool:
    """Whether every step of ``cells`` is legal under ``moves`` (free end cells, neighbours,
    the corner rule)."""
    return all(
        not grid[b] and not illegal_step(grid, a, b, moves)
        for a, b in zip(cells, cells[1:], strict=False)
    )


def test_merged_walks_take_diagonals_where_the_model_allows_them():
    k = adapter._kernels()
    # A 45-degree segment through corners on an empty map: all diagonal steps, both models.
    grid = np.zeros((4, 4), dtype=np.bool_)
    xs, ys = np.array([0.5, 3.5]), np.array([0.5, 3.5])
    walk = k.polyline_cells(grid, xs, ys)
    assert len(walk) == 7
    for code in (1, 2):
        assert k.merge_diagonals(grid, walk, code == 2).tolist() == [[i, i] for i in range(4)]
    # A shallow segment from cell (0, 0) to cell (1, 3) walks (0, 1), (0, 2), then down into
    # (1, 2). The turn (0, 1) -> (0, 2) -> (1, 2) would be the diagonal (0, 1) -> (1, 2) past
    # the blocked (1, 1): moore takes it, octile keeps the axis steps and joins the next turn.
    grid = np.zeros((2, 4), dtype=np.bool_)
    grid[1, 1] = True
    xs, ys = np.array([0.5, 3.5]), np.array([0.4, 1.6])
    walk = k.polyline_cells(grid, xs, ys)
    assert walk.tolist() == [[0, 0], [0, 1], [0, 2], [1, 2], [1, 3]]
    assert k.merge_diagonals(grid, walk, False).tolist() == [[0, 0], [0, 1], [0, 2], [1, 3]]
    assert k.merge_diagonals(grid, walk, True).tolist() == [[0, 0], [0, 1], [1, 2], [1, 3]]
    assert adapter._merge_diagonals(grid, walk, False).tolist() == [[0, 0], [0, 1], [0, 2], [1, 3]]


@pytest.mark.parametrize("moves", ["octile", "moore"])
def test_merged_walks_are_legal_touched_cheaper_and_compiled_like_python(moves):
    k = adapter._kernels()
    code = adapter.DIAGONAL_CODES[moves]
    rng = np.random.default_rng(7)
    side = 10
    merged = 0
    for grid, xs, ys in _free_polylines(k, rng, side, 150):
        xy = np.concatenate([xs, ys])
        walk = [divmod(i, side) for i in k.path_cell_ids(grid, xy, False, 0).tolist()]
        ids = k.path_cell_ids(grid, xy, False, code).tolist()
        assert ids == adapter._path_cell_ids(grid, xy, False, code).tolist()
        cells = [divmod(i, side) for i in ids]
        assert cells[0] == walk[0] and cells[-1] == walk[-1]
        assert _legal_under(grid, cells, moves)
        assert set(cells) <= set(walk)  # only cells the polyline touches
        assert path_cost(cells, moves) <= path_cost(walk, moves) + 1e-9
        merged += len(cells) < len(walk)
    assert merged > 50


# --------------------------------------------------------------------------------------------
# Discovery, registry, configuration.
# --------------------------------------------------------------------------------------------


def test_every_bound_planner_is_found_from_the_stub():
    assert adapter.bound_planners() == adapter._imported_planners()
    from importlib.metadata import version

    if version("ompl") == "2.0.1":
        assert set(adapter.bound_planners()) == BOUND_2_0_1
    assert adapter.names() == [n for n in adapter.bound_planners() if n not in adapter.UNSUPPORTED]
    assert set(adapter.UNSUPPORTED) <= set(adapter.bound_planners())


def test_registry_lists_the_family_without_importing_ompl_or_numba():
    code = (
        "import sys; from gridbench import registry; names = registry.names(); "
        "assert 'ompl:RRTConnect' in names and 'ompl:AORRTC' not in names, names; "
        "assert 'ompl' not in sys.modules and 'numba' not in sys.modules; "
        "print(registry.check('ompl:RRTConnect').available)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "True" and proc.stderr == ""


def test_registry_makes_members_with_config():
    from gridbench import registry

    planner = registry.make("ompl:RRT", range=2.0, goal_bias=0.2, simplify=False)
    assert planner.name == "RRT" and not planner.config.simplify
    assert planner.config.params == {"range": 2.0, "goal_bias": 0.2}


def test_config_errors_name_the_key():
    with pytest.raises(GridbenchError, match="did you mean 'range'"):
        adapter.make("RRTConnect", rang=2.0)
    with pytest.raises(GridbenchError, match="mode"):
        adapter.make("RRTConnect", mode="fastest")
    with pytest.raises(GridbenchError, match="setRange"):
        adapter.make("RRTConnect", range="far")
    with pytest.raises(GridbenchError, match="not supported: in OMPL 2.0.1"):
        adapter.make("AORRTC")
    with pytest.raises(GridbenchError, match="cannot run in anytime mode"):
        adapter.make("SORRTstar", mode="anytime")
    with pytest.raises(GridbenchError, match="did you mean ompl:RRTConnect"):
        adapter.make("RRTConect")


def test_parameters_are_the_planners_setters():
    import ompl.geometric as og

    assert adapter.planner_parameters(og.RRT) == {
        "goal_bias": "setGoalBias",
        "intermediate_states": "setIntermediateStates",
        "range": "setRange",
    }
    assert adapter.planner_parameters(og.RRTstar)["delay_cc"] == "setDelayCC"


def test_a_parameter_reaches_the_planner():
    grid = np.zeros((32, 32), dtype=np.bool_)
    problem = Problem(grid, (0, 0), (31, 31))
    default = adapter.make("RRTConnect", simplify=False).plan(problem, Budget(), query_rng(0))
    short = adapter.make("RRTConnect", range=0.5, simplify=False).plan(
        problem, Budget(), query_rng(0)
    )
    # Range 0.5 needs a state every half cell along a 44-cell diagonal; OMPL's default (0.2 of
    # the extent, 9 cells) a handful.
    assert short.samples > 80 > 20 > default.samples


# --------------------------------------------------------------------------------------------
# Planning.
# --------------------------------------------------------------------------------------------


def test_every_planner_returns_valid_paths_and_records_what_it_did(planners):
    suite, scenarios = subset(ROOT / "suites" / "random_8x8.yaml", 8)
    for name, planner in planners.items():
        for s in scenarios:
            res = planner.plan(s.problem(), suite.budget, query_rng(s.index))
            assert res.path is not None, (name, s.index, res.info)
            cells, reason = validate_path(s.grid, s.start, s.goal, res.path)
            assert cells is not None, (name, reason)
            info = res.info
            assert info["status"] == "Exact solution"
            assert 0 < info["first_solution_s"] <= suite.budget.time_s
            assert info["simplified_length"] <= info["length"] + 1e-9
            straight = math.dist(s.start, s.goal)
            assert info["simplified_length"] >= straight - 1e-9
            assert res.samples >= 1 and info["motion_checks"] >= 1
        json.dumps(res.info)  # the store keeps info as JSON


def test_paths_are_valid_under_every_model_and_no_dearer_than_4_connected(planners):
    """The same query (same seed, so the same OMPL solution) under each movement model: a
    path valid under the model, whose cost is at most the 4-connected path's."""
    suite, scenarios = subset(ROOT / "suites" / "random_32x32.yaml", 10)
    diagonal_steps = 0
    for name, planner in planners.items():
        for s in scenarios:
            costs = {}
            for moves in ("4", "octile", "moore"):
                problem = Problem(s.grid, s.start, s.goal, moves)
                res = planner.plan(problem, suite.budget, query_rng(s.index))
                cells, reason = validate_path(s.grid, s.start, s.goal, res.path, moves=moves)
                assert cells is not None, (name, moves, s.index, reason)
                costs[moves] = path_cost(cells, moves)
                diagonal_steps += sum(
                    a[0] != b[0] and a[1] != b[1] for a, b in zip(cells, cells[1:], strict=False)
                )
            if name not in TIMING_DEPENDENT:
                assert costs["octile"] <= costs["4"] + 1e-9, (name, s.index, costs)
                assert costs["moore"] <= costs["octile"] + 1e-9, (name, s.index, costs)
    assert diagonal_steps > 0


@pytest.mark.parametrize("name", ["RRT", "RRTConnect"])
def test_graph_size_counted_from_free_motions_is_the_planner_data_size(name):
    assert set(adapter.GRAPH_FROM_MOTIONS) == {"RRT", "RRTConnect"}
    assert adapter.make(name, intermediate_states=True)._roots == 0  # read from PlannerData
    for suite_name, config in (("random_32x32", {}), ("rooms_32x32", {"range": 2.0})):
        suite, scenarios = subset(ROOT / "suites" / f"{suite_name}.yaml", 40)
        counted = adapter.make(name, **config)
        assert counted._roots == adapter.GRAPH_FROM_MOTIONS[name]
        read = adapter.make(name, **config)
        read._roots = 0  # so that it reads the graph's size from a PlannerData
        for s in scenarios:
            a = counted.plan(s.problem(), suite.budget, query_rng(s.index))
            b = read.plan(s.problem(), suite.budget, query_rng(s.index))
            assert a.info["status"] == "Exact solution", (s.index, a.info)
            assert (a.path, a.samples) == (b.path, b.samples), (suite_name, s.index)


def test_an_approximate_solution_is_not_a_success():
    grid = np.zeros((8, 8), dtype=np.bool_)
    grid[:, 4] = True  # the goal is walled off
    problem = Problem(grid, (3, 0), (3, 7))
    for name in ("RRT", "KPIECE1", "RRTConnect"):
        res = adapter.make(name).plan(problem, Budget(time_s=0.1), query_rng(0))
        assert res.path is None
        assert res.info["first_solution_s"] is None and res.info["status"] != "Exact solution"


def test_trivial_and_bad_queries():
    planner = adapter.make("RRTConnect")
    grid = np.zeros((4, 4), dtype=np.bool_)
    assert planner.plan(Problem(grid, (2, 2), (2, 2)), Budget(), query_rng(0)).path == [(2, 2)]
    with pytest.raises(ValueError, match="outside"):
        planner.plan(Problem(grid, (0, 0), (4, 0)), Budget(), query_rng(0))


def test_anytime_improves_on_the_first_solution():
    suite, scenarios = subset(ROOT / "suites" / "random_32x32.yaml", 3)
    first = adapter.make("RRTstar", simplify=False)
    anytime = adapter.make("RRTstar", mode="anytime", simplify=False)
    budget = Budget(time_s=0.2)
    for s in scenarios:
        a = first.plan(s.problem(), budget, query_rng(s.index))
        b = anytime.plan(s.problem(), budget, query_rng(s.index))
        # The anytime run's first phase is the first-solution run (same seed), then it improves.
        assert b.info["length"] <= a.info["length"] + 1e-9
        assert b.info["first_solution_s"] <= b.info["setup_s"] + b.info["solve_s"]
        assert b.samples > a.samples
    # A planner that does not optimise stops at its first solution in either mode.
    s = scenarios[0]
    one = adapter.make("RRTConnect").plan(s.problem(), budget, query_rng(1))
    other = adapter.make("RRTConnect", mode="anytime").plan(s.problem(), budget, query_rng(1))
    assert one.path == other.path


def test_ompl_reseeds_after_sampling_started():
    """The premise of the seeding: in this OMPL, setSeed after the first generator still works."""
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    draws = []
    for seed in (5, 7, 5):
        ou.RNG.setSeed(seed)
        draws.append(ou.RNG().uniform01())
    assert draws[0] == draws[2] != draws[1]


def test_same_seed_same_paths_in_any_order_and_process(planners):
    suite, scenarios = subset(ROOT / "suites" / "random_32x32.yaml", 12)
    deterministic = [n for n in adapter.names() if n not in TIMING_DEPENDENT]
    first = {
        (name, s.index): planners[name].plan(s.problem(), suite.budget, query_rng(s.index)).path
        for name in deterministic
        for s in scenarios
    }
    # New instances, queries in reverse order, other planners' queries in between.
    again = {}
    fresh = {name: adapter.make(name) for name in deterministic}
    for s in reversed(scenarios):
        for name in reversed(deterministic):
            planners["PRM"].plan(s.problem(), suite.budget, query_rng(s.index + 1))
            again[name, s.index] = (
                fresh[name].plan(s.problem(), suite.budget, query_rng(s.index)).path
            )
    assert again == first
    # And a fresh process.
    code = textwrap.dedent(
        f"""
        import json
        from test_ompl import query_rng, subset
        from planners import ompl
        suite, scenarios = subset({str(ROOT / "suites" / "random_32x32.yaml")!r}, 12)
        planner = ompl.make("RRTConnect")
        print(json.dumps([planner.plan(s.problem(), suite.budget, query_rng(s.index)).path
                          for s in scenarios]))
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=cli_env(ROOT / "tests"),
    )
    assert proc.returncode == 0, proc.stderr
    paths = [[tuple(cell) for cell in path] for path in json.loads(proc.stdout)]
    assert paths == [first["RRTConnect", s.index] for s in scenarios]


@pytest.mark.slow
@pytest.mark.parametrize("suite_file", ["random_8x8.yaml", "random_32x32.yaml"])
def test_every_planner_solves_95_percent_within_1_s(planners, suite_file):
    suite, scenarios = subset(ROOT / "suites" / suite_file, 150)
    assert suite.budget.time_s == 1.0
    rates = {}
    for name, planner in planners.items():
        solved = 0
        for s in scenarios:
            res = planner.plan(s.problem(), suite.budget, query_rng(s.index))
            if res.path is None:
                continue
            cells, reason = validate_path(s.grid, s.start, s.goal, res.path)
            assert cells is not None, (name, s.index, reason)  # the runner's validator
            solved += 1
        rates[name] = solved / len(scenarios)
    assert min(rates.values()) >= 0.95, rates


def crossing_cells(p0: tuple, p1: tuple, shape: tuple[int, int]) -> set[tuple[int, int]]:
    """Every in-bounds cell the closed segment touches, by a method independent of the adapter's:
    cut the segment at every grid-line crossing; the piece between two cuts lies in one cell
    (its midpoint's), and each cut point touches the one, two or four cells around it."""
    (x0, y0), (x1, y1) = p0, p1
    ts = {0.0, 1.0}
    for a, b in ((x0, x1), (y0, y1)):
        if a != b:
            for k in range(math.ceil(min(a, b)), math.floor(max(a, b)) + 1):
                ts.add((k - a) / (b - a))
    ts = sorted(t for t in ts if 0.0 <= t <= 1.0)
    cells = set()

    def around(v: float) -> list[int]:
        k = round(v)
        return [k - 1, k] if abs(v - k) < 1e-9 else [math.floor(v)]

    for i, t in enumerate(ts):
        x, y = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
        cells.update((r, c) for r in around(y) for c in around(x))
        if i + 1 < len(ts):
            tm = (t + ts[i + 1]) / 2
            cells.add((math.floor(y0 + tm * (y1 - y0)), math.floor(x0 + tm * (x1 - x0))))
    height, width = shape
    return {(r, c) for r, c in cells if 0 <= r < height and 0 <= c < width}


@pytest.mark.slow
def test_no_path_clips_an_obstacle_on_250_random_128x128_maps():
    scenarios = generate_scenarios("random", {"density": 0.2}, 128, 128, 250, 5, min_distance=50)
    budget = Budget(time_s=2.0)
    planners = {
        "RRTConnect raw": adapter.make("RRTConnect", simplify=False, record_polyline=True),
        "RRT simplified": adapter.make("RRT", record_polyline=True),
    }
    solved = 0
    for i, s in enumerate(scenarios):
        name = "RRTConnect raw" if i % 2 == 0 else "RRT simplified"
        res = planners[name].plan(s.problem(), budget, query_rng(s.index))
        if res.path is None:
            continue
        solved += 1
        cells, reason = validate_path(s.grid, s.start, s.goal, res.path)
        assert cells is not None, (name, i, reason)
        polyline = res.info["polyline"]
        for a, b in zip(polyline[:-1], polyline[1:], strict=True):
            touched = crossing_cells(tuple(a), tuple(b), s.grid.shape)
            blocked = [cell for cell in touched if s.grid[cell]]
            assert not blocked, (name, i, a, b, blocked)
    assert solved >= 0.95 * len(scenarios)


# --------------------------------------------------------------------------------------------
# Quiet and robust.
# --------------------------------------------------------------------------------------------


def test_planning_prints_nothing_and_leaks_nothing():
    code = textwrap.dedent(
        """
        import numpy as np
        from gridbench.api import Budget, Problem
        from planners import ompl
        grid = np.zeros((8, 8), dtype=bool)
        walled = grid.copy(); walled[:, 4] = True
        queries = [Problem(grid, (0, 0), (7, 7)), Problem(walled, (0, 0), (0, 7))]
        for name in ompl.names():
            for mode in ("first", "anytime"):
                if mode == "anytime" and name in ompl.NO_ANYTIME:
                    continue
                planner = ompl.make(name, mode=mode)
                for i, problem in enumerate(queries):
                    planner.plan(problem, Budget(time_s=0.05), np.random.default_rng(i))
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and proc.stderr == "", proc.stderr[-2000:]


BLOCK_OMPL = """
import sys


class _BlockOMPL:
    '''Pretends that ompl is not installed.'''

    def find_spec(self, name, path=None, target=None):
        if name == "ompl" or name.startswith("ompl."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


sys.meta_path.insert(0, _BlockOMPL())
"""


@pytest.mark.slow
def test_without_ompl_the_family_is_unavailable_and_all_still_runs(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(BLOCK_OMPL)
    env = cli_env(site)
    listing = run_cli("planners", env=env)
    assert listing.returncode == 0, listing.stderr
    lines = {line.split()[0]: line for line in listing.stdout.splitlines() if line.strip()}
    assert "unavailable" in lines["ompl:*"] and "ompl is not installed" in lines["ompl:*"]
    assert not any(name.startswith("ompl:") and name != "ompl:*" for name in lines)
    suite = write_suite(
        tmp_path / "tiny.yaml",
        """
        name: tiny
        seed: 1
        count: 3
        map: {generator: random, size: 5, density: 0.2}
        scenario: {max_distance: 10}
        budget: {time_s: 1.0, max_steps: 10, train_episodes: 20}
        """,
    )
    db = tmp_path / "r.sqlite"
    proc = run_cli("run", str(suite), "--planners", "all", "--db", str(db), env=env)
    assert proc.returncode == 0, proc.stderr
    assert "skipping planner 'ompl:*': unavailable" in proc.stderr
    with sqlite3.connect(db) as conn:
        ran = {r[0] for r in conn.execute("SELECT planner FROM runs")}
    assert "astar" in ran and not any(name.startswith("ompl") for name in ran)


CRASHER = """
'''A planner that crashes inside OMPL (test plugin).'''
from ompl import base as ob, geometric as og


class Crasher:
    def plan(self, problem, budget, rng):
        space = ob.RealVectorStateSpace(2)
        space.setBounds(0.0, 1.0)
        # OMPL 2.0.1: freeing an AORRTC that was never set up dereferences a null pointer.
        og.AORRTC(ob.SpaceInformation(space))
        raise AssertionError("OMPL did not crash")


def make(**config):
    '''Segfaults inside OMPL on every query.'''
    return Crasher()
"""


@pytest.mark.slow
def test_a_crash_inside_ompl_is_a_recorded_failure(tmp_path, small_suite):
    site = write_plugin(tmp_path / "site", "omplcrash", {"omplcrash": "omplcrash:make"}, CRASHER)
    env = cli_env(site)
    probe = subprocess.run(
        [sys.executable, "-c", "import omplcrash; omplcrash.make().plan(None, None, None)"],
        capture_output=True,
        text=True,
        env=env,
    )
    if probe.returncode >= 0:
        pytest.skip(f"this OMPL does not crash here: {probe.stderr[-200:]}")
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run", str(small_suite), "--planners", "omplcrash,ompl:RRTConnect", "--workers", "2",
        "--db", str(db), env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    with sqlite3.connect(db) as conn:
        rows = dict(
            conn.execute(
                "SELECT planner, SUM(success) FROM results JOIN runs ON runs.id = run_id "
                "GROUP BY planner"
            ).fetchall()
        )
        reasons = {
            r[0]
            for r in conn.execute(
                "SELECT reason FROM results JOIN runs ON runs.id = run_id "
                "WHERE planner = 'omplcrash'"
            )
        }
        count = conn.execute(
            "SELECT COUNT(*) FROM results JOIN runs ON runs.id = run_id WHERE planner = 'omplcrash'"
        ).fetchone()[0]
    assert count == 40 and rows["omplcrash"] == 0
    assert all("SIGSEGV" in reason or "signal 11" in reason for reason in reasons), reasons
    assert rows["ompl:RRTConnect"] == 40
