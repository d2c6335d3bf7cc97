"""Scenarios on a planning dataset (GPPN / Neural A*): the dataset's goal, a start drawn as the
papers draw it, the dataset's distance as the optimum.

Scenario ``i`` lies on map ``i mod N`` of the split and draws its start from its own generator
``default_rng(SeedSequence(seed, spawn_key=(i,)))``, like every other seeded scenario: take the
distances of the map's reachable cells (the goal's 0 included), their percentiles
``BANDS`` (55-70, 70-85, 85-100; numpy's default, linear interpolation), pick one band
uniformly, then a cell whose distance lies in it (both ends included) uniformly, in row-major
order. Bands that hold no cell other than the goal are left out of the first pick (with
interpolated percentiles a narrow band can fall between two distances). A start that an earlier
scenario on the same map already has is drawn again from the same generator (up to
``MAX_START_TRIES`` draws), so a suite's scenarios are distinct, as its results are stored once
per scenario; scenario ``i`` still depends only on the seed and the scenarios before it.

The optimum of a scenario is the dataset's distance at its start. Before that is used, the
dataset's distances on the map are compared, on every cell, with gridbench's oracle for the
suite's movement model (``TOLERANCE``); a dataset made under another model (``moves: octile``
on a ``*_moore_*`` dataset) is an error naming the map index, not a suite of wrong optima.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gridbench.api import Cell
from gridbench.errors import GridbenchError
from gridbench.maps.planning_dataset import DatasetMap
from gridbench.oracle import distances
from gridbench.scenarios.lists import ScenarioReport
from gridbench.scenarios.scenario import Scenario, scenario_id

#: The distance-percentile bands a start is drawn from (the GPPN / Neural A* protocol).
BANDS: tuple[tuple[float, float], ...] = ((55.0, 70.0), (70.0, 85.0), (85.0, 100.0))
#: How far the dataset's distances may be from gridbench's optimum.
TOLERANCE = 1e-4
#: Draws for a start that no earlier scenario on the same map has, before giving up.
MAX_START_TRIES = 32


def check_dataset_distances(m: DatasetMap, moves: str) -> None:
    """``GridbenchError`` naming the map unless the dataset's distances on ``m`` are gridbench's
    optimum to its goal under ``moves`` on every cell (``inf`` on the same cells)."""
    assert m.distances is not None
    ours = distances(m.grid, m.goal, moves)
    theirs = m.distances
    differ = np.isinf(ours) != np.isinf(theirs)
    both = np.isfinite(ours) & np.isfinite(theirs)
    differ[both] |= np.abs(ours[both] - theirs[both]) > TOLERANCE
    if differ.any():
        r, c = (int(v) for v in np.argwhere(differ)[0])
        raise GridbenchError(
            f"{m.path} ({m.split}) map {m.index}: the dataset's distance from {(r, c)} to the "
            f"goal {m.goal} is {_text(theirs[r, c])}, gridbench's optimum under moves "
            f"{moves!r} is {_text(ours[r, c])} ({int(differ.sum())} cells differ); the dataset "
            f"was not made with moves: {moves}"
        )


def _text(value: float) -> str:
    return "unreachable" if np.isinf(value) else f"{value:g}"


def draw_start(dist: np.ndarray, goal: Cell, rng: np.random.Generator) -> Cell | None:
    """A start cell for ``goal`` from the distances ``dist`` (``inf`` = unreachable), drawn as
    the module doc says; None when no cell but the goal is reachable."""
    flat = dist.ravel()
    reachable = np.flatnonzero(np.isfinite(flat))
    values = flat[reachable]
    edges = np.percentile(values, [BANDS[0][0], *(hi for _, hi in BANDS)])
    goal_flat = goal[0] * dist.shape[1] + goal[1]
    bands = []
    for lo, hi in zip(edges, edges[1:], strict=False):
        cells = reachable[(values >= lo) & (values <= hi) & (reachable != goal_flat)]
        if cells.size:
            bands.append(cells)
    if not bands:
        return None
    cells = bands[int(rng.integers(len(bands)))]
    cell = int(cells[int(rng.integers(cells.size))])
    return cell // dist.shape[1], cell % dist.shape[1]


def planning_scenarios(
    maps: Sequence[DatasetMap], count: int, seed: int, moves: str = "4"
) -> tuple[list[Scenario], ScenarioReport]:
    """``count`` scenarios over the maps of a dataset split (module doc)."""
    if not maps:
        raise GridbenchError("no maps to draw scenarios on")
    checked: set[int] = set()
    starts: dict[int, set[Cell]] = {}
    scenarios = []
    for index in range(count):
        m = maps[index % len(maps)]
        assert m.distances is not None
        if m.index not in checked:
            check_dataset_distances(m, moves)
            checked.add(m.index)
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
        taken = starts.setdefault(m.index, set())
        for _ in range(MAX_START_TRIES):
            start = draw_start(m.distances, m.goal, rng)
            if start is None:
                raise GridbenchError(
                    f"{m.path} ({m.split}) map {m.index}: no cell but the goal {m.goal} can "
                    "reach the goal, so there is no start to draw"
                )
            if start not in taken:
                break
        else:
            raise GridbenchError(
                f"{m.path} ({m.split}) map {m.index}: no new start for scenario {index} in "
                f"{MAX_START_TRIES} draws; count asks for more starts per map than its bands hold"
            )
        taken.add(start)
        optimal = float(m.distances[start])
        scenarios.append(
            Scenario(
                id=scenario_id(m.grid, start, m.goal),
                index=index,
                grid=m.grid,
                start=start,
                goal=m.goal,
                optimal=int(round(optimal)) if moves == "4" else optimal,
                origin=f"{m.name} #{index}",
                moves=moves,
            )
        )
    return scenarios, ScenarioReport(maps=len(maps), used=len(scenarios))
