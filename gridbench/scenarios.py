"""Scenarios: a map, a connected start and goal, and the BFS optimum between them.

Scenario ``i`` of a generated list draws everything from its own generator
``default_rng(SeedSequence(seed, spawn_key=(i,)))``, so it does not depend on how many scenarios
are generated, and any one of them can be rebuilt alone. A scenario's ``id`` is a content hash of
its map, start and goal, the same on every machine; ``scenarios_digest`` hashes a whole list.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gridbench.api import Cell, Problem
from gridbench.errors import GridbenchError
from gridbench.maps.generators import get_generator, validate_params
from gridbench.oracle import bfs_distances

#: How many start cells ``sample_start_goal`` tries on one map before it gives up on the map.
MAX_START_TRIES = 32

_ID_PREFIX = b"gridbench-scenario-v1\0"


@dataclass(frozen=True, eq=False)
class Scenario:
    """One benchmark query on a map, with its BFS optimum.

    ``grid`` is bool (True = blocked); ``optimal`` is the BFS shortest-path length in moves.
    ``index`` is its position in its suite, ``source`` says where the map came from. Two
    scenarios are equal when id, index, optimal and source are (``id`` hashes the content).
    ``octile_optimal`` is the ``optimal_length`` of a MovingAI ``.scen`` line (8-connected,
    diagonals sqrt 2, no corner cutting), kept for reference; None for other scenarios.
    """

    id: str
    index: int
    grid: np.ndarray
    start: Cell
    goal: Cell
    optimal: int
    source: str = ""
    octile_optimal: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", (int(self.start[0]), int(self.start[1])))
        object.__setattr__(self, "goal", (int(self.goal[0]), int(self.goal[1])))

    def problem(self) -> Problem:
        """The planning query a planner is handed."""
        return Problem(self.grid, self.start, self.goal)

    def _key(self) -> tuple[str, int, int, str]:
        return (self.id, self.index, self.optimal, self.source)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())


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


def _check_distances(min_distance: Any, max_distance: Any) -> None:
    if isinstance(min_distance, bool) or not isinstance(min_distance, int | np.integer):
        raise GridbenchError(f"min_distance must be an integer >= 1, got {min_distance!r}")
    if min_distance < 1:
        raise GridbenchError(f"min_distance must be an integer >= 1, got {min_distance!r}")
    if max_distance is None:
        return
    if isinstance(max_distance, bool) or not isinstance(max_distance, int | np.integer):
        raise GridbenchError(f"max_distance must be an integer or null, got {max_distance!r}")
    if max_distance < min_distance:
        raise GridbenchError(
            f"max_distance ({max_distance}) must be >= min_distance ({min_distance})"
        )


def sample_start_goal(
    grid: np.ndarray,
    rng: np.random.Generator,
    min_distance: int = 1,
    max_distance: int | None = None,
) -> tuple[Cell, Cell, int] | None:
    """Draw a connected start and goal; return ``(start, goal, optimal)`` or None.

    The start is uniform among free cells, the goal uniform among the cells whose BFS distance
    from it lies in ``[min_distance, max_distance]``.

    A start with no such goal is redrawn, up to ``MAX_START_TRIES`` times; None when all fail
    (the map has no suitable pair, or it is too rare to find).
    """
    _check_distances(min_distance, max_distance)
    grid = np.ascontiguousarray(grid, dtype=np.bool_)
    free = np.flatnonzero(~grid)
    if free.size < 2:
        return None
    width = grid.shape[1]
    upper = np.iinfo(np.int32).max if max_distance is None else int(max_distance)
    for _ in range(MAX_START_TRIES):
        start_flat = int(free[rng.integers(free.size)])
        start = (start_flat // width, start_flat % width)
        dist = bfs_distances(grid, start).ravel()
        goals = np.flatnonzero((dist >= min_distance) & (dist <= upper))
        if goals.size:
            goal_flat = int(goals[rng.integers(goals.size)])
            return start, (goal_flat // width, goal_flat % width), int(dist[goal_flat])
    return None


def _describe(generator: str, params: Mapping[str, Any]) -> str:
    inner = ", ".join(f"{key}={value!r}" for key, value in sorted(params.items()))
    return f"{generator}({inner})"


def generate_scenarios(
    generator: str,
    params: Mapping[str, Any],
    height: int,
    width: int,
    count: int,
    seed: int,
    min_distance: int = 1,
    max_distance: int | None = None,
    max_map_tries: int = 100,
) -> list[Scenario]:
    """``count`` scenarios on ``height`` x ``width`` maps from map generator ``generator``.

    Scenario ``i`` uses ``default_rng(SeedSequence(seed, spawn_key=(i,)))`` for its map and its
    start/goal; a map without a suitable pair is redrawn from the same generator, up to
    ``max_map_tries`` maps, after which a ``GridbenchError`` says the setting cannot produce one.
    """
    make_map = get_generator(generator)
    params = dict(params or {})
    validate_params(generator, params)
    _check_distances(min_distance, max_distance)
    for label, value, lowest in (
        ("height", height, 1),
        ("width", width, 1),
        ("count", count, 0),
        ("seed", seed, 0),
        ("max_map_tries", max_map_tries, 1),
    ):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lowest:
            raise GridbenchError(f"{label} must be an integer >= {lowest}, got {value!r}")
    where = f"{_describe(generator, params)} {height}x{width} seed={seed}"
    scenarios = []
    for index in range(count):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
        for _ in range(max_map_tries):
            grid = make_map(rng, height, width, **params)
            pair = sample_start_goal(grid, rng, min_distance, max_distance)
            if pair is not None:
                break
        else:
            upper = "inf" if max_distance is None else str(max_distance)
            raise GridbenchError(
                f"map generator {_describe(generator, params)} on {height}x{width} cannot produce"
                f" a connected start/goal with {min_distance} <= distance <= {upper}"
                f" (scenario {index}, {max_map_tries} maps tried)"
            )
        start, goal, optimal = pair
        scenarios.append(
            Scenario(
                id=scenario_id(grid, start, goal),
                index=index,
                grid=grid,
                start=start,
                goal=goal,
                optimal=optimal,
                source=f"{where} #{index}",
            )
        )
    return scenarios
