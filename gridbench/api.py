"""The planner contract: what gridbench hands a planner and what it gets back.

Cells are ``(row, col)`` tuples; a grid is a 2-D numpy bool array with ``True`` = blocked.
No planner grades itself: the runner times every ``plan()`` call and validates every path.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

Cell = tuple[int, int]

#: The four moves of a 4-connected grid, as (d_row, d_col): up, down, left, right.
#: The order is the action order of the paper's MDP (action 0 = up, ...).
MOVES: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))


@dataclass(frozen=True)
class Problem:
    """One planning query: find a path from ``start`` to ``goal`` on ``grid``."""

    grid: np.ndarray
    start: Cell
    goal: Cell
    connectivity: int = 4

    def __post_init__(self) -> None:
        grid = np.asarray(self.grid)
        if grid.ndim != 2 or grid.dtype != np.bool_:
            raise ValueError(
                f"Problem.grid must be a 2-D bool array, got {grid.dtype} {grid.shape}"
            )
        if self.connectivity != 4:
            raise ValueError(f"Problem.connectivity must be 4, got {self.connectivity}")
        object.__setattr__(self, "start", (int(self.start[0]), int(self.start[1])))
        object.__setattr__(self, "goal", (int(self.goal[0]), int(self.goal[1])))

    @property
    def shape(self) -> tuple[int, int]:
        return self.grid.shape  # type: ignore[return-value]


@dataclass(frozen=True)
class Budget:
    """What a planner may spend on one query.

    ``time_s`` is the wall-clock limit the runner enforces; ``max_steps`` is the rollout step
    limit for learned planners (the paper's max_step); ``train_episodes`` bounds learners that
    train on the query map itself.
    """

    time_s: float = 1.0
    max_steps: int | None = None
    train_episodes: int | None = None


@dataclass
class PlanResult:
    """What a planner returns. ``path`` runs from start to goal inclusive, or is None."""

    path: list[Cell] | None
    expansions: int = 0
    samples: int = 0
    steps: int = 0
    info: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Planner(Protocol):
    """A planner: re-entrant, silent, no global state, all randomness from ``rng``."""

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult: ...


@runtime_checkable
class Learner(Planner, Protocol):
    """A planner that is trained before it plans, and whose weights can be saved and loaded."""

    def train(self, source: Any, budget: Budget, **kwargs: Any) -> dict[str, Any]: ...

    def save(self, path: str) -> None: ...

    def load(self, path: str) -> None: ...
