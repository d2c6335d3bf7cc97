"""The movement models (gridbench.moves): names, steps, costs, the corner rule, heuristics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gridbench import moves as movement
from gridbench.api import MOVES
from gridbench.errors import GridbenchError
from gridbench.oracle import distances

MODELS = ("4", "octile", "moore")


def test_model_names_and_checking() -> None:
    assert movement.MODELS == MODELS and movement.DEFAULT == "4"
    assert movement.check(4) == "4" and movement.check("octile") == "octile"
    for bad in ("8", 8, True, None, "Octile", ["4"]):
        with pytest.raises(GridbenchError, match=r"moves: .* is not a movement model; use one of"):
            movement.check(bad)
    with pytest.raises(GridbenchError, match="^--moves: 'hex'"):
        movement.check("hex", "--moves")


def test_steps_in_action_order_and_costs() -> None:
    assert movement.STEPS["4"] == MOVES == ((-1, 0), (1, 0), (0, -1), (0, 1))
    for moves in ("octile", "moore"):
        assert movement.STEPS[moves][:4] == MOVES
        assert movement.STEPS[moves][4:] == ((-1, -1), (-1, 1), (1, -1), (1, 1))
        assert len(set(movement.STEPS[moves])) == 8
    for moves in MODELS:
        assert len(movement.COSTS[moves]) == len(movement.STEPS[moves])
        for step, cost in zip(movement.STEPS[moves], movement.COSTS[moves], strict=True):
            assert movement.step_cost((5, 5), (5 + step[0], 5 + step[1]), moves) == cost
    assert movement.step_cost((0, 0), (1, 1), "octile") == math.sqrt(2)
    assert [movement.unit_costs(m) for m in MODELS] == [True, False, True]


def test_illegal_step_messages() -> None:
    grid = np.zeros((3, 3), dtype=bool)
    grid[0, 1] = True
    assert movement.illegal_step(grid, (1, 1), (0, 0), "4") == "is not 4-adjacent to"
    assert movement.illegal_step(grid, (1, 1), (0, 0), "moore") == ""
    assert (
        movement.illegal_step(grid, (1, 1), (0, 0), "octile")
        == "cuts the corner of blocked cell (0, 1) from"
    )
    assert movement.illegal_step(grid, (1, 1), (2, 2), "octile") == ""
    for moves in MODELS:
        kind = "4-adjacent" if moves == "4" else "8-adjacent"
        assert movement.illegal_step(grid, (1, 1), (1, 1), moves) == f"is not {kind} to"
        assert movement.illegal_step(grid, (0, 0), (2, 0), moves) == f"is not {kind} to"


@pytest.mark.parametrize("moves", MODELS)
def test_heuristics_are_admissible_and_consistent(moves: str) -> None:
    """h(a) <= cost(a, goal) for every reachable a, and h(a) <= step(a, b) + h(b) for every
    legal step: checked against the oracle on random maps."""
    rng = np.random.default_rng(11)
    for _ in range(30):
        height, width = (int(v) for v in rng.integers(2, 20, size=2))
        grid = rng.random((height, width)) < 0.3
        goal = (int(rng.integers(height)), int(rng.integers(width)))
        grid[goal] = False
        dist = distances(grid, goal, moves)
        for r, c in zip(*np.nonzero(np.isfinite(dist)), strict=True):
            a = (int(r), int(c))
            h = movement.heuristic(a, goal, moves)
            assert h <= dist[a] + 1e-9
            for dr, dc in movement.STEPS[moves]:
                b = (a[0] + dr, a[1] + dc)
                if not (0 <= b[0] < height and 0 <= b[1] < width) or grid[b]:
                    continue
                if movement.illegal_step(grid, a, b, moves):
                    continue
                step = movement.step_cost(a, b, moves)
                assert h <= step + movement.heuristic(b, goal, moves) + 1e-9


def test_reference_distances_small_cases() -> None:
    grid = np.array([[False, True], [False, False]])
    assert movement.reference_distances(grid, (1, 1), "octile")[0, 0] == 2.0
    assert movement.reference_distances(grid, (1, 1), "moore")[0, 0] == 1.0
    assert np.isinf(movement.reference_distances(grid, (0, 1), "4")).all()
    with pytest.raises(GridbenchError):
        movement.reference_distances(grid, (0, 0), "8")


@pytest.mark.parametrize("model", MODELS)
def test_neighbours_are_the_legal_steps_with_their_costs(model):
    """``movement.neighbours`` (the contract's way to expand a cell) gives exactly the steps that
    ``illegal_step`` and the bounds allow, in ``STEPS`` order, with ``step_cost``'s costs."""
    rng = np.random.default_rng(5)
    for _ in range(30):
        grid = rng.random((7, 9)) < 0.35
        for r, c in zip(*np.nonzero(~grid), strict=True):
            cell = (int(r), int(c))
            expected = []
            for dr, dc in movement.STEPS[model]:
                nxt = (cell[0] + dr, cell[1] + dc)
                inside = 0 <= nxt[0] < 7 and 0 <= nxt[1] < 9
                if inside and not grid[nxt] and not movement.illegal_step(grid, cell, nxt, model):
                    expected.append((nxt, movement.step_cost(cell, nxt, model)))
            assert movement.neighbours(grid, cell, model) == expected
    # octile's corner rule: no diagonal past a blocked side cell; moore cuts it
    grid = np.zeros((3, 3), dtype=bool)
    grid[0, 1] = True
    octile = [n for n, _ in movement.neighbours(grid, (1, 1), "octile")]
    moore = [n for n, _ in movement.neighbours(grid, (1, 1), "moore")]
    assert (0, 0) not in octile and (0, 2) not in octile and (2, 2) in octile
    assert (0, 0) in moore and (0, 2) in moore
