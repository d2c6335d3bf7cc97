"""A scenario and its id, and a batch of scenarios as arrays.

A scenario's ``id`` is a content hash of its map, start and goal, the same on every machine;
``scenarios_digest`` hashes a whole list.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from gridbench.api import Cell, Problem

_ID_PREFIX = b"gridbench-scenario-v1\0"


@dataclass(frozen=True, eq=False)
class Scenario:
    """One benchmark query on a map, with its optimum under its movement model.

    ``grid`` is bool (True = blocked); ``moves`` is the movement model (``gridbench.moves``)
    and ``optimal`` the cost of an optimal path under it: the number of steps (an int) for
    ``4``, a float for ``octile`` and ``moore`` (whose costs are step counts too). ``index``
    is its position in its suite, ``origin`` says where it came from (generator and seed, map
    file, or .scen line). Two scenarios are equal when id, index, optimal, origin and moves
    are (``id`` hashes the map, start and goal).
    ``octile_optimal`` is the ``optimal_length`` of a MovingAI ``.scen`` line (8-connected,
    diagonals sqrt 2, no corner cutting), as published; None for other scenarios.
    """

    id: str
    index: int
    grid: np.ndarray
    start: Cell
    goal: Cell
    optimal: int | float
    origin: str = ""
    octile_optimal: float | None = None
    moves: str = "4"

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", (int(self.start[0]), int(self.start[1])))
        object.__setattr__(self, "goal", (int(self.goal[0]), int(self.goal[1])))

    def problem(self) -> Problem:
        """The planning query a planner is handed (under the scenario's movement model)."""
        return Problem(self.grid, self.start, self.goal, self.moves)

    def _key(self) -> tuple[str, int, int | float, str, str]:
        return (self.id, self.index, self.optimal, self.origin, self.moves)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())


_MAP_PREFIX = b"gridbench-map-v1\0"


def map_digest(grid: np.ndarray) -> str:
    """Stable content hash (16 hex digits) of a map alone: its shape and bit-packed cells, as
    in :func:`scenario_id`. Scenarios with the same digest are planned after one
    ``prepare()`` of their map; the preparations are stored under it."""
    grid = np.asarray(grid, dtype=np.bool_)
    digest = hashlib.sha256(_MAP_PREFIX)
    digest.update(np.array(grid.shape, dtype="<i8").tobytes())
    digest.update(np.packbits(grid, axis=None, bitorder="big").tobytes())
    return digest.hexdigest()[:16]


def scenario_id(grid: np.ndarray, start: Cell, goal: Cell) -> str:
    """Stable content hash (16 hex digits) of a map, start and goal.

    sha256 over the shape, the row-major bit-packed grid and the cells, all as fixed-width
    little-endian integers, so it does not depend on dtype, memory layout, platform or version.
    """
    grid = np.asarray(grid, dtype=np.bool_)
    if grid.ndim != 2:
        raise ValueError(f"grid must be 2-D, got shape {grid.shape}")
    numbers = np.array([*grid.shape, *start, *goal], dtype="<i8")
    digest = hashlib.sha256(_ID_PREFIX)
    digest.update(numbers.tobytes())
    digest.update(np.packbits(grid, axis=None, bitorder="big").tobytes())
    return digest.hexdigest()[:16]


def scenarios_digest(scenarios: Iterable[Scenario]) -> str:
    """sha256 (hex) over the scenario ids in order: equal digests mean equal scenario lists."""
    digest = hashlib.sha256()
    for scenario in scenarios:
        digest.update(scenario.id.encode("ascii"))
        digest.update(b"\n")
    return digest.hexdigest()


@dataclass(frozen=True)
class ScenarioBatch:
    """``len(batch)`` scenarios as arrays: cells are flat indices ``row * width + col``.

    ``grids`` is (B, H, W) bool (True = blocked); ``starts``, ``goals`` (B,) int64;
    ``optimal`` (B,) the optimal cost from start to goal under the source's movement model:
    int64 step counts for ``4``, float64 for the 8-connected models. ``planes`` is
    optional per-scenario data a consumer prepared for the whole batch at once (the vector env
    puts its observation planes there); it travels along with ``select`` and ``concatenate``.
    """

    grids: np.ndarray
    starts: np.ndarray
    goals: np.ndarray
    optimal: np.ndarray
    planes: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.starts.shape[0])

    @property
    def width(self) -> int:
        return int(self.grids.shape[2])

    def cells(self, i: int) -> tuple[np.ndarray, Cell, Cell, int | float]:
        """Scenario ``i`` as ``(grid, start, goal, optimal)`` with (row, col) cells (``optimal``
        an int, or a float for a float64 batch)."""
        w = self.width
        s, g = int(self.starts[i]), int(self.goals[i])
        return self.grids[i], (s // w, s % w), (g // w, g % w), self.optimal[i].item()

    def select(self, index: slice | np.ndarray) -> ScenarioBatch:
        return ScenarioBatch(
            self.grids[index],
            self.starts[index],
            self.goals[index],
            self.optimal[index],
            None if self.planes is None else self.planes[index],
        )

    @staticmethod
    def concatenate(batches: Sequence[ScenarioBatch]) -> ScenarioBatch:
        planes = [b.planes for b in batches if b.planes is not None]
        return ScenarioBatch(
            np.concatenate([b.grids for b in batches]),
            np.concatenate([b.starts for b in batches]),
            np.concatenate([b.goals for b in batches]),
            np.concatenate([b.optimal for b in batches]),
            None if len(planes) < len(batches) else np.concatenate(planes),
        )
