"""Path validation and the metrics of a benchmark: success, accuracy, planning time.

- success: a valid path (every step legal under the suite's movement model, ``gridbench.moves``:
  in bounds, no blocked cell, a neighbour under the model, no corner cut under ``octile``;
  starts at the start, ends at the goal) within the time limit and, where the suite sets one,
  the step limit (counted in steps, whatever they cost);
- accuracy: optimal cost / path cost (``path_cost``), over successful queries only (the paper's
  definition for ``4``, where both are step counts);
- planning time: wall time of ``plan()`` measured by the runner.

Aggregates of these metrics and their intervals are in :mod:`gridbench.stats`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gridbench.api import Cell
from gridbench.moves import DEFAULT, MODELS, illegal_step, path_cost

__all__ = ["path_cost", "validate_path"]


def validate_path(
    grid: np.ndarray,
    start: Cell,
    goal: Cell,
    path: Any,
    max_steps: int | None = None,
    *,
    moves: str = DEFAULT,
) -> tuple[list[Cell] | None, str]:
    """Check a planner's path under movement model ``moves``. Returns ``(cells, "")`` if
    valid, else ``(None, reason)``; the reason names the first bad step, e.g. ``step 3 (2, 2)
    cuts the corner of blocked cell (1, 2) from step 2 (1, 1)``. ``max_steps`` limits the
    number of steps.

    Never raises, whatever ``path`` is: it comes from a planner and is not trusted.
    """
    if moves not in MODELS:
        raise ValueError(f"moves must be one of {', '.join(MODELS)}, got {moves!r}")
    try:
        cells = [_cell(step) for step in path]
    except (TypeError, ValueError) as exc:
        return None, f"path is not a sequence of (row, col) cells: {exc}"[:200]
    if not cells:
        return None, "path is empty"
    height, width = grid.shape
    if cells[0] != tuple(start):
        return None, f"path starts at {cells[0]}, not at the start {tuple(start)}"
    if cells[-1] != tuple(goal):
        return None, f"path ends at {cells[-1]}, not at the goal {tuple(goal)}"
    prev: Cell | None = None
    for i, (r, c) in enumerate(cells):
        if not (0 <= r < height and 0 <= c < width):
            return None, f"step {i} {(r, c)} is outside the {height}x{width} grid"
        if grid[r, c]:
            return None, f"step {i} {(r, c)} is a blocked cell"
        if prev is not None:
            why = illegal_step(grid, prev, (r, c), moves)
            if why:
                return None, f"step {i} {(r, c)} {why} step {i - 1} {prev}"
        prev = (r, c)
    if max_steps is not None and len(cells) - 1 > max_steps:
        return None, f"path has {len(cells) - 1} moves, over the step limit {max_steps}"
    return cells, ""


def _cell(step: Any) -> Cell:
    if isinstance(step, str | bytes) or len(step) != 2:
        raise ValueError(f"{step!r} is not a (row, col) pair")
    r, c = step
    for v in (r, c):
        if isinstance(v, bool) or not isinstance(v, int | np.integer):
            raise ValueError(f"{step!r} has a non-integer coordinate")
    return int(r), int(c)
