"""The movement models: which steps a grid allows, what each costs, and the corner rule.

Three models, named as a suite's ``moves:`` key and ``Problem.moves`` name them:

| ``moves`` | neighbours | step cost | diagonal past a blocked side cell | who uses it |
| --- | --- | --- | --- | --- |
| ``"4"`` (default) | 4 | 1 | - | the 2019 DQN paper |
| ``"octile"`` | 8 | 1 and sqrt(2) | never (both side cells free) | MovingAI ``.scen``, GPPC |
| ``"moore"`` | 8 | 1 | allowed | GPPN, the Neural A* datasets |

A diagonal step from ``(r, c)`` to ``(r + dr, c + dc)`` has two *side cells*, ``(r + dr, c)``
and ``(r, c + dc)``. Under ``octile`` it is legal only if both are free (no corner cutting);
under ``moore`` only the two end cells matter.

``STEPS[moves]`` lists a model's steps in action order: the four axis steps ``AXIS`` (up,
down, left, right: ``gridbench.api.MOVES``, the 2019 paper's action order), then, for the
8-connected models, the diagonals up-left, up-right, down-left, down-right. Learning
environments use this order for their actions.

``neighbours(grid, cell, moves)`` gives the legal steps from a cell with their costs;
``illegal_step`` says why one step is not allowed, ``path_cost`` what a path costs. This module
is part of the planner contract: ``from gridbench import moves``.

The heuristic of each model (``heuristic``) is admissible and consistent: Manhattan for ``4``,
octile distance for ``octile``, Chebyshev for ``moore``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from gridbench.errors import GridbenchError

Cell = tuple[int, int]

#: The model names, default first.
MODELS: tuple[str, ...] = ("4", "octile", "moore")
DEFAULT = "4"

SQRT2 = math.sqrt(2.0)

#: The four axis steps as (d_row, d_col), in action order: up, down, left, right.
AXIS: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))
#: The four diagonal steps, in action order after the axis steps.
DIAGONALS: tuple[Cell, ...] = ((-1, -1), (-1, 1), (1, -1), (1, 1))

#: Each model's steps, in action order.
STEPS: dict[str, tuple[Cell, ...]] = {
    "4": AXIS,
    "octile": AXIS + DIAGONALS,
    "moore": AXIS + DIAGONALS,
}

#: Each model's step costs, in the order of ``STEPS``.
COSTS: dict[str, tuple[float, ...]] = {
    "4": (1.0,) * 4,
    "octile": (1.0,) * 4 + (SQRT2,) * 4,
    "moore": (1.0,) * 8,
}

#: Whether a diagonal step may pass a blocked side cell.
CORNER_CUTTING: dict[str, bool] = {"4": False, "octile": False, "moore": True}


def check(moves: object, where: str = "moves") -> str:
    """``moves`` as a model name (``4`` may be given as an int), or GridbenchError naming
    ``where`` and the value."""
    name = str(moves) if isinstance(moves, int) and not isinstance(moves, bool) else moves
    if not isinstance(name, str) or name not in MODELS:
        raise GridbenchError(
            f"{where}: {moves!r} is not a movement model; use one of {', '.join(MODELS)}"
        )
    return name


def unit_costs(moves: str) -> bool:
    """True when every step costs 1 (optimal costs are step counts, found by BFS)."""
    return moves != "octile"


def step_cost(a: Cell, b: Cell, moves: str) -> float:
    """The cost of the single step from ``a`` to ``b`` (no legality check)."""
    diagonal = a[0] != b[0] and a[1] != b[1]
    return SQRT2 if diagonal and moves == "octile" else 1.0


def illegal_step(grid: np.ndarray, a: Cell, b: Cell, moves: str) -> str:
    """Why the step from free cell ``a`` to cell ``b`` is not allowed under ``moves`` ("" when
    it is): not a neighbour, or (``octile``) a diagonal past a blocked side cell. Bounds and
    blocked end cells are checked by the caller."""
    dr, dc = b[0] - a[0], b[1] - a[1]
    if (dr, dc) not in STEPS[moves]:
        kind = "4-adjacent" if moves == "4" else "8-adjacent"
        return f"is not {kind} to"
    if dr and dc and not CORNER_CUTTING[moves]:
        height, width = grid.shape
        for r, c in ((a[0] + dr, a[1]), (a[0], a[1] + dc)):
            if 0 <= r < height and 0 <= c < width and grid[r, c]:
                return f"cuts the corner of blocked cell {(r, c)} from"
    return ""


def neighbours(grid: np.ndarray, cell: Cell, moves: str = DEFAULT) -> list[tuple[Cell, float]]:
    """The cells one legal step from ``cell`` under ``moves``, with each step's cost, in the
    order of ``STEPS[moves]``: in bounds, free, and (``octile``) not past a blocked side cell.
    The contract's way for a planner to expand a cell under ``problem.moves``::

        for nxt, cost in neighbours(problem.grid, cell, problem.moves): ...
    """
    height, width = grid.shape
    r, c = int(cell[0]), int(cell[1])
    out = []
    for (dr, dc), cost in zip(STEPS[moves], COSTS[moves], strict=True):
        nr, nc = r + dr, c + dc
        if not (0 <= nr < height and 0 <= nc < width) or grid[nr, nc]:
            continue
        if dr and dc and not CORNER_CUTTING[moves] and (grid[nr, c] or grid[r, nc]):
            continue
        out.append(((nr, nc), cost))
    return out


def path_cost(path: Sequence[Cell], moves: str = DEFAULT) -> float:
    """The cost of ``path`` (a sequence of cells) under ``moves``: its number of steps for ``4``
    and ``moore``, axis steps + sqrt(2) x diagonal steps for ``octile`` (no legality check)."""
    cells = [(int(r), int(c)) for r, c in path]
    return float(sum(step_cost(a, b, moves) for a, b in zip(cells, cells[1:], strict=False)))


def heuristic(a: Cell, b: Cell, moves: str) -> float:
    """An admissible, consistent estimate of the cost from ``a`` to ``b`` under ``moves``."""
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    if moves == "4":
        return float(dr + dc)
    if moves == "moore":
        return float(max(dr, dc))
    return float(max(dr, dc) + (SQRT2 - 1.0) * min(dr, dc))


def reference_distances(grid: np.ndarray, goal: Cell, moves: str = DEFAULT) -> np.ndarray:
    """Optimal cost from every cell to ``goal`` (``inf`` where blocked or unreachable), by a
    plain-Python Dijkstra over ``STEPS[moves]``: the reference the compiled oracle is tested
    against. Steps are symmetric under every model, so distances to the goal are distances
    from it."""
    import heapq

    moves = check(moves)
    dist = np.full(grid.shape, np.inf)
    if grid[goal]:
        return dist
    dist[goal] = 0.0
    heap = [(0.0, goal)]
    while heap:
        d, cell = heapq.heappop(heap)
        if d > dist[cell]:
            continue
        for nxt, cost in neighbours(grid, cell, moves):
            nd = d + cost
            if nd < dist[nxt] - 1e-12:
                dist[nxt] = nd
                heapq.heappush(heap, (nd, nxt))
    return dist
