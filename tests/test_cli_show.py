"""``gridbench show --png --planner P`` (``gridbench/cli.py``): each panel's query is planned
and graded as ``run`` plans and grades it (the worker's ``plan_prepared``, the runner's
``grade``), so the title carries the status ``run`` stores, with its reason and the path's
cost; the drawing itself is ``gridbench.render``'s."""

from __future__ import annotations

import sqlite3

import cv2
import numpy as np
from conftest import write_suite

from gridbench import cli, registry, render
from gridbench.api import PlanResult
from gridbench.runner import suite_info
from gridbench.suite import load_suite

#: Step limit 3: astar's paths to goals farther away are stored as ``too-long``.
SHORT = """
name: short
seed: 5
count: 30
map: {generator: random, size: 8, density: [0.1, 0.3]}
scenario: {max_distance: 8}
budget: {time_s: 1.0, max_steps: 3}
"""


def _stored(db):
    with sqlite3.connect(db) as conn:
        return conn.execute(
            "SELECT scenario_index, status, reason, path_length, success FROM results "
            "ORDER BY scenario_index"
        ).fetchall()


def test_show_grades_each_query_as_run_stores_it(tmp_path):
    path = write_suite(tmp_path / "short.yaml", SHORT)
    db = tmp_path / "r.sqlite"
    code = cli.main(
        ["run", str(path), "--planners", "astar", "--db", str(db), "--no-progress", "--in-process"]
    )
    assert code == 0
    stored = _stored(db)
    assert {row[1] for row in stored} == {"ok", "too-long"}  # both statuses are exercised

    suite = load_suite(path)
    planner = registry.build("astar", suite.config_for("astar"), suite_info(suite)).planner
    for s, (index, status, reason, length, success) in zip(suite.scenarios(), stored, strict=True):
        row, drawn = cli._planned(suite, s, planner, "astar")
        assert (s.index, row["status"], row["reason"], row["path_length"], row["success"]) == (
            index,
            status,
            reason,
            length,
            bool(success),
        )
        title = cli._result_title(suite, "astar", row)
        steps = f"{length} step{'s' * (length != 1)}"
        if status == "ok":
            assert title == f"astar: ok, {steps}, cost {length}"
        else:
            # The worker stops a path past max_steps: its length is kept, not its cells.
            assert title == f"astar: too-long, {steps} ({reason})"
            assert "over the suite's max_steps 3" in title
        assert (drawn is not None and len(drawn) == length + 1) == (status == "ok")


class _Jumper:
    """A planner whose path jumps from the start straight to the goal."""

    def plan(self, problem, budget, rng):
        return PlanResult(path=[problem.start, problem.goal])


class _GivesUp:
    def plan(self, problem, budget, rng):
        return PlanResult(path=None, failure="nothing found")


def test_show_titles_an_invalid_path_and_no_path_with_the_runners_reason(tmp_path):
    suite = load_suite(write_suite(tmp_path / "short.yaml", SHORT))
    far = next(s for s in suite.scenarios() if s.optimal >= 3)
    row, drawn = cli._planned(suite, far, _Jumper(), "jumper")
    assert row["status"] == "invalid-path" and row["reason"]
    assert cli._result_title(suite, "jumper", row) == f"jumper: invalid-path ({row['reason']})"
    assert [tuple(c) for c in drawn] == [far.start, far.goal]  # the claimed cells, on the map

    row, drawn = cli._planned(suite, far, _GivesUp(), "quitter")
    assert (row["status"], row["reason"], drawn) == ("no-path", "nothing found", None)
    assert cli._result_title(suite, "quitter", row) == "quitter: no-path (nothing found)"


def test_show_png_with_a_planner_writes_its_panels(tmp_path):
    path = write_suite(tmp_path / "short.yaml", SHORT)
    png = tmp_path / "p.png"
    code = cli.main(["show", str(path), "--png", str(png), "--planner", "astar", "--count", "2"])
    assert code == 0
    image = cv2.imread(str(png))
    suite = load_suite(path)
    shapes = [render.scenario_panel_shape(s.grid.shape, 2) for s in suite.scenarios()[:2]]
    height, width = render.tiled_shape(shapes, 2)
    assert image.shape[1] == width and image.shape[0] > height  # the legend goes below


def test_draw_scenario_is_draw_map_with_rings_on_big_maps():
    grid = np.zeros((8, 8), dtype=bool)
    grid[2, 3] = True

    class S:  # the scenario fields draw_scenario reads
        def __init__(self, grid, start, goal):
            self.grid, self.start, self.goal = grid, start, goal

    small = S(grid, (0, 0), (7, 7))
    path = [(0, 0), (0, 1), (1, 1)]
    px = render.scenario_px(grid.shape)
    assert np.array_equal(
        render.draw_scenario(small, path), render.draw_map(grid, (0, 0), (7, 7), path, cell_px=px)
    )
    big = S(np.zeros((400, 400), dtype=bool), (10, 10), (390, 390))
    plain = render.draw_map(big.grid, big.start, big.goal, cell_px=render.scenario_px((400, 400)))
    drawn = render.draw_scenario(big)
    assert drawn.shape == plain.shape
    px = render.scenario_px((400, 400))
    assert px < 4
    rows, cols = np.nonzero((drawn != plain).any(axis=2))
    assert len(rows)  # rings were drawn, around start and goal only
    radius = max(5, 3 * px)
    for r, c in zip(rows, cols, strict=True):
        near = [
            abs(r - (cr * px + px // 2)) <= radius + 2
            and abs(c - (cc * px + px // 2)) <= radius + 2
            for cr, cc in (big.start, big.goal)
        ]
        assert any(near)
    titled = render.titled(drawn, ["a", "b"])
    assert titled.shape[:2] == render.scenario_panel_shape((400, 400), 2)
