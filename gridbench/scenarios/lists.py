"""A suite's scenarios: on generated maps, on map files with sampled start/goal, or .scen lines.

Sampled scenarios (``generate_scenarios``, ``sampled_scenarios``): scenario ``i`` draws
everything from its own generator ``default_rng(SeedSequence(seed, spawn_key=(i,)))``, so it does
not depend on how many scenarios are drawn, and any one of them can be rebuilt alone. A generated
map without a suitable start/goal is replaced by the next map of the same generator (up to
``MAX_MAP_TRIES`` maps); on map files, scenario ``i`` lies on map ``i mod len(maps)`` and the
sampler gets ``MAX_SAMPLE_ROUNDS`` rounds on it.

MovingAI ``.scen`` lines (``scen_scenarios``): every line, in file order, up to ``per_map`` per map.
A line whose start or goal is blocked under the suite's water/swamp rule, or whose cells are not
4-connected reachable from each other, is *skipped* and counted in the ``ScenarioReport`` (a
MovingAI pair is always reachable with 8-connected moves without corner cutting, which on the
same cells means 4-connected reachable, so only water and swamp can cause this). ``optimal`` is
the 4-connected BFS optimum; the ``.scen`` length stays in ``Scenario.octile_optimal``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import PurePath
from typing import Any

import numpy as np

from gridbench.errors import GridbenchError
from gridbench.maps.files import MapFile
from gridbench.maps.generators import get_generator, validate_params
from gridbench.oracle import shortest_path_length
from gridbench.scenarios.sampling import check_distances, sample_start_goal
from gridbench.scenarios.scenario import Scenario, scenario_id

#: Generated maps tried for one scenario before the setting is declared unable to produce one.
MAX_MAP_TRIES = 100
#: Sampling rounds (each of ``MAX_START_TRIES`` starts) on a map file before it is given up.
MAX_SAMPLE_ROUNDS = 20

SKIP_BLOCKED = "start or goal on a blocked cell"
SKIP_UNREACHABLE = "not 4-connected reachable"
SKIP_DISTANCE = "BFS distance outside scenario.min_distance..max_distance"
SKIP_DUPLICATE = "duplicate of an earlier start/goal on the same map"


@dataclass
class ScenarioReport:
    """What building a suite's scenarios from map files did: maps, .scen lines read, scenarios
    used, and lines skipped (by reason)."""

    maps: int = 0
    lines: int = 0
    used: int = 0
    skipped: Counter = field(default_factory=Counter)

    def describe(self) -> str:
        maps = f"{self.maps} map{'' if self.maps == 1 else 's'}"
        if not self.lines:
            return f"{maps}, {self.used} scenarios sampled"
        total = sum(self.skipped.values())
        text = f"{maps}, {self.lines} .scen lines, {self.used} used, {total} skipped"
        if total:
            reasons = "; ".join(f"{n} {why}" for why, n in sorted(self.skipped.items()))
            text += f" ({reasons})"
        return text


def describe_generator(generator: str, params: Mapping[str, Any]) -> str:
    """``random(density=[0.1, 0.3])``: a map generator with its parameters, for messages."""
    inner = ", ".join(f"{key}={value!r}" for key, value in sorted(params.items()))
    return f"{generator}({inner})"


def _distance_text(min_distance: int, max_distance: int | None) -> str:
    upper = "inf" if max_distance is None else str(max_distance)
    return f"{min_distance} <= distance <= {upper}"


def _seeded_scenarios(
    count: int,
    seed: int,
    draw_map: Callable[[int, np.random.Generator], tuple[np.ndarray, str]],
    tries: int,
    min_distance: int,
    max_distance: int | None,
    failure: Callable[[int], str],
) -> list[Scenario]:
    """Scenario ``i`` from ``SeedSequence(seed, spawn_key=(i,))``: up to ``tries`` times, a map
    from ``draw_map(i, rng)`` (grid and origin) and a start/goal on it; ``failure(i)`` is the
    message when every try fails."""
    scenarios = []
    for index in range(count):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
        for _ in range(tries):
            grid, origin = draw_map(index, rng)
            pair = sample_start_goal(grid, rng, min_distance, max_distance)
            if pair is not None:
                break
        else:
            raise GridbenchError(failure(index))
        start, goal, optimal = pair
        scenarios.append(
            Scenario(
                id=scenario_id(grid, start, goal),
                index=index,
                grid=grid,
                start=start,
                goal=goal,
                optimal=optimal,
                origin=origin,
            )
        )
    return scenarios


def generate_scenarios(
    generator: str,
    params: Mapping[str, Any],
    height: int,
    width: int,
    count: int,
    seed: int,
    min_distance: int = 1,
    max_distance: int | None = None,
    max_map_tries: int = MAX_MAP_TRIES,
) -> list[Scenario]:
    """``count`` scenarios on ``height`` x ``width`` maps from map generator ``generator``.

    A map without a suitable pair is redrawn from the same generator, up to ``max_map_tries``
    maps, after which a ``GridbenchError`` says the setting cannot produce one.
    """
    make_map = get_generator(generator)
    params = dict(params or {})
    validate_params(generator, params)
    check_distances(min_distance, max_distance)
    for label, value, lowest in (
        ("height", height, 1),
        ("width", width, 1),
        ("count", count, 0),
        ("seed", seed, 0),
        ("max_map_tries", max_map_tries, 1),
    ):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lowest:
            raise GridbenchError(f"{label} must be an integer >= {lowest}, got {value!r}")
    described = describe_generator(generator, params)
    where = f"{described} {height}x{width} seed={seed}"

    def draw_map(index: int, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        return make_map(rng, height, width, **params), f"{where} #{index}"

    def failure(index: int) -> str:
        return (
            f"map generator {described} on {height}x{width} cannot produce a connected "
            f"start/goal with {_distance_text(min_distance, max_distance)} (scenario {index}, "
            f"{max_map_tries} maps tried)"
        )

    return _seeded_scenarios(
        count, seed, draw_map, max_map_tries, min_distance, max_distance, failure
    )


def sampled_scenarios(
    maps: Sequence[MapFile],
    count: int,
    seed: int,
    min_distance: int = 1,
    max_distance: int | None = None,
) -> tuple[list[Scenario], ScenarioReport]:
    """``count`` scenarios on map files, scenario ``i`` on map ``i mod len(maps)`` (module doc)."""
    if not maps:
        raise GridbenchError("no maps to draw scenarios on")

    def draw_map(index: int, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        m = maps[index % len(maps)]
        return m.grid, f"{m.name} #{index}"

    def failure(index: int) -> str:
        return (
            f"{maps[index % len(maps)].path}: no connected start/goal with "
            f"{_distance_text(min_distance, max_distance)} found (scenario {index})"
        )

    scenarios = _seeded_scenarios(
        count, seed, draw_map, MAX_SAMPLE_ROUNDS, min_distance, max_distance, failure
    )
    return scenarios, ScenarioReport(maps=len(maps), used=len(scenarios))


def scen_scenarios(
    maps: Sequence[MapFile],
    per_map: int | None = None,
    min_distance: int = 0,
    max_distance: int | None = None,
) -> tuple[list[Scenario], ScenarioReport]:
    """The scenarios of every map's .scen files (see the module doc for what is skipped)."""
    from gridbench.maps.movingai import MovingAIError, read_scen

    report = ScenarioReport(maps=len(maps))
    scenarios: list[Scenario] = []
    upper = max_distance if max_distance is not None else np.iinfo(np.int64).max
    for m in maps:
        height, width = m.grid.shape
        used = 0
        seen: set[str] = set()
        for scen_path in m.scen:
            for entry in read_scen(scen_path):
                if per_map is not None and used >= per_map:
                    break
                report.lines += 1
                if (entry.width, entry.height) != (width, height):
                    raise MovingAIError(
                        f"{scen_path}:{entry.line}: map size {entry.width}x{entry.height} "
                        f"(width x height) does not match {m.path.name} ({width}x{height})"
                    )
                if PurePath(entry.map.replace("\\", "/")).name != m.path.name:
                    raise MovingAIError(
                        f"{scen_path}:{entry.line}: names map {entry.map!r}, but the suite pairs "
                        f"it with {m.path.name}"
                    )
                if m.grid[entry.start] or m.grid[entry.goal]:
                    report.skipped[SKIP_BLOCKED] += 1
                    continue
                optimal = shortest_path_length(m.grid, entry.start, entry.goal)
                if optimal is None:
                    report.skipped[SKIP_UNREACHABLE] += 1
                    continue
                if not min_distance <= optimal <= upper:
                    report.skipped[SKIP_DISTANCE] += 1
                    continue
                sid = scenario_id(m.grid, entry.start, entry.goal)
                if sid in seen:
                    report.skipped[SKIP_DUPLICATE] += 1
                    continue
                seen.add(sid)
                scenarios.append(
                    Scenario(
                        id=sid,
                        index=len(scenarios),
                        grid=m.grid,
                        start=entry.start,
                        goal=entry.goal,
                        optimal=optimal,
                        origin=f"{scen_path.name}:{entry.line}",
                        octile_optimal=entry.optimal,
                    )
                )
                used += 1
    report.used = len(scenarios)
    return scenarios, report
