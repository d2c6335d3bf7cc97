"""Path validation under every movement model, and path costs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gridbench import moves as movement
from gridbench.metrics import path_cost, validate_path

MODELS = ("4", "octile", "moore")

#: Row 1 blocked at column 2: the diagonal (1, 1) -> (2, 2) has side cells (2, 1) and (1, 2).
GRID = np.zeros((4, 4), dtype=bool)
GRID[1, 2] = True


def test_path_cost_is_the_one_definition() -> None:
    assert path_cost is movement.path_cost
    square = [(0, 0), (1, 1), (1, 2), (2, 3)]
    assert path_cost(square, "4") == 3.0
    assert path_cost(square, "moore") == 3.0
    assert path_cost(square, "octile") == pytest.approx(1 + 2 * math.sqrt(2))
    assert path_cost([(5, 5)], "octile") == 0.0


@pytest.mark.parametrize("moves", MODELS)
def test_axis_paths_are_valid_under_every_model(moves: str) -> None:
    path = [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)]
    assert validate_path(GRID, (0, 0), (2, 2), path, moves=moves) == (path, "")


def test_a_diagonal_past_a_blocked_side_cell_is_invalid_for_octile_valid_for_moore() -> None:
    path = [(0, 0), (1, 0), (1, 1), (2, 2)]
    cells, reason = validate_path(GRID, (0, 0), (2, 2), path, moves="octile")
    assert cells is None
    assert reason == "step 3 (2, 2) cuts the corner of blocked cell (1, 2) from step 2 (1, 1)"
    assert validate_path(GRID, (0, 0), (2, 2), path, moves="moore") == (path, "")
    cells, reason = validate_path(GRID, (0, 0), (2, 2), path, moves="4")
    assert cells is None and reason == "step 3 (2, 2) is not 4-adjacent to step 2 (1, 1)"


def test_a_diagonal_between_free_side_cells_is_valid_for_both_8_connected_models() -> None:
    path = [(0, 0), (1, 1), (2, 1)]
    for moves in ("octile", "moore"):
        assert validate_path(GRID, (0, 0), (2, 1), path, moves=moves) == (path, "")
    assert validate_path(GRID, (0, 0), (2, 1), path)[1].startswith("step 1 (1, 1) is not 4-adj")


@pytest.mark.parametrize("moves", MODELS)
@pytest.mark.parametrize(
    "jump", [[(0, 0), (0, 2)], [(0, 0), (2, 0)], [(0, 0), (2, 2)], [(0, 0), (1, 3)]]
)
def test_a_jump_of_two_cells_is_invalid_for_every_model(moves: str, jump: list) -> None:
    free = np.zeros((4, 4), dtype=bool)
    cells, reason = validate_path(free, jump[0], jump[-1], jump, moves=moves)
    adjacency = "4-adjacent" if moves == "4" else "8-adjacent"
    assert cells is None
    assert reason == f"step 1 {jump[1]} is not {adjacency} to step 0 (0, 0)"


@pytest.mark.parametrize("moves", MODELS)
def test_standing_still_is_not_a_step(moves: str) -> None:
    free = np.zeros((2, 2), dtype=bool)
    cells, reason = validate_path(free, (0, 0), (1, 1), [(0, 0), (0, 0), (1, 1)], moves=moves)
    assert cells is None and reason.startswith("step 1 (0, 0) is not")


@pytest.mark.parametrize("moves", MODELS)
def test_blocked_and_outside_cells_and_ends_under_every_model(moves: str) -> None:
    cells, reason = validate_path(GRID, (0, 1), (2, 3), [(0, 1), (1, 2), (2, 3)], moves=moves)
    assert cells is None and reason == "step 1 (1, 2) is a blocked cell"
    around = [(0, 0), (-1, 0), (-1, 1), (0, 1)]
    cells, reason = validate_path(GRID, (0, 0), (0, 1), around, moves=moves)
    assert cells is None and reason == "step 1 (-1, 0) is outside the 4x4 grid"
    cells, reason = validate_path(GRID, (0, 0), (1, 1), [(0, 1), (1, 1)], moves=moves)
    assert cells is None and reason == "path starts at (0, 1), not at the start (0, 0)"


def test_the_step_limit_counts_steps_not_cost() -> None:
    free = np.zeros((3, 3), dtype=bool)
    path = [(0, 0), (1, 1), (2, 2)]  # cost 2.83 under octile, 2 steps
    assert validate_path(free, (0, 0), (2, 2), path, 2, moves="octile") == (path, "")
    cells, reason = validate_path(free, (0, 0), (2, 2), path, 1, moves="octile")
    assert cells is None and reason == "path has 2 moves, over the step limit 1"


def test_an_unknown_model_is_a_programming_error() -> None:
    with pytest.raises(ValueError, match="moves must be one of"):
        validate_path(GRID, (0, 0), (0, 0), [(0, 0)], moves="8")
