"""A suite's scenarios: on generated maps, on map files with sampled start/goal, or .scen lines.

Sampled scenarios (``generate_scenarios``, ``sampled_scenarios``): scenario ``i`` draws
everything from its own generator ``default_rng(SeedSequence(seed, spawn_key=(i,)))``, so it does
not depend on how many scenarios are drawn, and any one of them can be rebuilt alone. Under every
movement model the draws are made the same way (``gridbench.scenarios.sampling``): the
``min_distance``/``max_distance`` filter and ``optimal`` are in the model's cost, so a ``4``
suite draws what it drew before movement models existed, and an ``octile`` or ``moore`` suite
on the same maps may draw other pairs (its distances differ). A generated
map without a suitable start/goal is replaced by the next map of the same generator (up to
``MAX_MAP_TRIES`` maps); on map files, scenario ``i`` lies on map ``i mod len(maps)`` and the
sampler gets ``MAX_SAMPLE_ROUNDS`` rounds on it.

MovingAI ``.scen`` lines (``scen_scenarios``): every line, in file order, up to ``per_map`` per map.
``optimal`` is the optimum under the suite's ``moves``; the line's ``optimal_length`` stays in
``Scenario.octile_optimal``:

- ``4`` and ``moore``: gridbench's oracle (``optimal_length`` is an octile length, so it cannot
  serve);
- ``octile``: the published ``optimal_length`` itself, the ground truth of the benchmark, after
  checking it against gridbench's octile search. A line that differs by more than
  ``SCEN_TOLERANCE`` is *skipped* (no result is graded against an optimum in doubt) and counted,
  with its file, line and both values, in the ``ScenarioReport`` that ``gridbench run`` and
  ``gridbench show`` print.

A line whose start or goal is water or swamp that the suite's water/swamp rule blocks, or whose
pair that rule cuts apart, is *skipped* and counted too: the suite chose that rule. A line that
is broken on the map as the file draws it (start or goal on ``@``, ``O`` or ``T``, or a pair that
is unreachable even with water and swamp passable) is an error naming the file and the line: a
MovingAI pair is always reachable with its own moves, and reachability is the same under ``4``
and ``octile`` (a diagonal without corner cutting is two axis steps) and only wider under
``moore``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import TYPE_CHECKING, Any

import numpy as np

from gridbench.errors import GridbenchError
from gridbench.maps.files import MapFile
from gridbench.maps.generators import get_generator, validate_params
from gridbench.oracle import shortest_cost, shortest_path_length
from gridbench.scenarios.sampling import check_distances, sample_start_goal
from gridbench.scenarios.scenario import Scenario, scenario_id

if TYPE_CHECKING:
    from gridbench.maps.movingai import ScenEntry

#: Generated maps tried for one scenario before the setting is declared unable to produce one.
MAX_MAP_TRIES = 100
#: Sampling rounds (each of ``MAX_START_TRIES`` starts) on a map file before it is given up.
MAX_SAMPLE_ROUNDS = 20

SKIP_BLOCKED = "start or goal on a cell the water/swamp rule blocks"
SKIP_UNREACHABLE = "not 4-connected reachable"
SKIP_DISTANCE = "optimum outside scenario.min_distance..max_distance"
SKIP_DUPLICATE = "duplicate of an earlier start/goal on the same map"
SKIP_DISAGREES = "optimal_length disagrees with gridbench's octile optimum"
#: How far a ``.scen`` line's ``optimal_length`` may be from gridbench's octile optimum.
SCEN_TOLERANCE = 1e-4


def skip_unreachable(moves: str) -> str:
    """The skip reason of a ``.scen`` pair the water/swamp rule cuts apart under ``moves``."""
    return SKIP_UNREACHABLE if moves == "4" else f"not reachable with {moves} moves"


@dataclass
class ScenarioReport:
    """What building a suite's scenarios from map files did: maps, .scen lines read, scenarios
    used, and lines skipped (by reason; ``first`` says where each reason first occurred, e.g.
    ``m.scen:7`` and, for disagreements, both lengths)."""

    maps: int = 0
    lines: int = 0
    used: int = 0
    skipped: Counter = field(default_factory=Counter)
    first: dict[str, str] = field(default_factory=dict)

    def skip(self, reason: str, where: str) -> None:
        """Count one skipped line."""
        self.skipped[reason] += 1
        self.first.setdefault(reason, where)

    def describe(self) -> str:
        maps = f"{self.maps} map{'' if self.maps == 1 else 's'}"
        if not self.lines:
            return f"{maps}, {self.used} scenarios sampled"
        total = sum(self.skipped.values())
        text = f"{maps}, {self.lines} .scen lines, {self.used} used, {total} skipped"
        if total:
            reasons = "; ".join(
                f"{n} {why}" + (f", first {self.first[why]}" if why in self.first else "")
                for why, n in sorted(self.skipped.items())
            )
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
    moves: str = "4",
) -> list[Scenario]:
    """Scenario ``i`` from ``SeedSequence(seed, spawn_key=(i,))``: up to ``tries`` times, a map
    from ``draw_map(i, rng)`` (grid and origin) and a start/goal on it under ``moves``;
    ``failure(i)`` is the message when every try fails."""
    scenarios = []
    for index in range(count):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
        for _ in range(tries):
            grid, origin = draw_map(index, rng)
            pair = sample_start_goal(grid, rng, min_distance, max_distance, moves)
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
                moves=moves,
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
    moves: str = "4",
) -> list[Scenario]:
    """``count`` scenarios on ``height`` x ``width`` maps from map generator ``generator``,
    their optimum and distance limits under movement model ``moves``.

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
        count, seed, draw_map, max_map_tries, min_distance, max_distance, failure, moves
    )


def sampled_scenarios(
    maps: Sequence[MapFile],
    count: int,
    seed: int,
    min_distance: int = 1,
    max_distance: int | None = None,
    moves: str = "4",
) -> tuple[list[Scenario], ScenarioReport]:
    """``count`` scenarios on map files, scenario ``i`` on map ``i mod len(maps)``, under
    movement model ``moves`` (module doc)."""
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
        count, seed, draw_map, MAX_SAMPLE_ROUNDS, min_distance, max_distance, failure, moves
    )
    return scenarios, ScenarioReport(maps=len(maps), used=len(scenarios))


def scen_scenarios(
    maps: Sequence[MapFile],
    per_map: int | None = None,
    min_distance: int = 0,
    max_distance: int | None = None,
    moves: str = "4",
) -> tuple[list[Scenario], ScenarioReport]:
    """The scenarios of every map's .scen files under ``moves`` (see the module doc for the
    optimum, what is skipped and what is an error)."""
    from gridbench.maps.movingai import MovingAIError, read_scen

    report = ScenarioReport(maps=len(maps))
    scenarios: list[Scenario] = []
    upper = max_distance if max_distance is not None else np.iinfo(np.int64).max
    for m in maps:
        height, width = m.grid.shape
        used = 0
        seen: set[str] = set()
        passable: np.ndarray | None = None  # the map with water and swamp passable, if needed
        for scen_path in m.scen:
            for entry in read_scen(scen_path):
                if per_map is not None and used >= per_map:
                    break
                report.lines += 1
                where = f"{scen_path.name}:{entry.line}"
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
                blocked = bool(m.grid[entry.start] or m.grid[entry.goal])
                optimal = None if blocked else _scen_optimum(m.grid, entry, moves)
                if optimal is None:
                    if passable is None:
                        passable = _passable_terrain(m)
                    _check_line_is_sound(passable, entry, moves, scen_path, m.path.name)
                    report.skip(SKIP_BLOCKED if blocked else skip_unreachable(moves), where)
                    continue
                if moves == "octile":
                    if abs(optimal - entry.optimal) > SCEN_TOLERANCE:
                        report.skip(
                            SKIP_DISAGREES,
                            f"{where}: {entry.optimal:g} in the file, {optimal:.6g} by gridbench",
                        )
                        continue
                    optimal = entry.optimal
                if not min_distance <= optimal <= upper:
                    report.skip(SKIP_DISTANCE, where)
                    continue
                sid = scenario_id(m.grid, entry.start, entry.goal)
                if sid in seen:
                    report.skip(SKIP_DUPLICATE, where)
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
                        origin=where,
                        octile_optimal=entry.optimal,
                        moves=moves,
                    )
                )
                used += 1
    report.used = len(scenarios)
    return scenarios, report


def _scen_optimum(grid: np.ndarray, entry: ScenEntry, moves: str) -> int | float | None:
    """The optimum of a ``.scen`` line's pair under ``moves`` (an int for ``4``), or None."""
    if moves == "4":
        return shortest_path_length(grid, entry.start, entry.goal)
    return shortest_cost(grid, entry.start, entry.goal, moves)


def _passable_terrain(m: MapFile) -> np.ndarray:
    """The grid of a MovingAI map with water and swamp passable: what its own lines may use."""
    from gridbench.maps.movingai import read_map

    return read_map(m.path, water="free", swamp="free")


def _check_line_is_sound(
    grid: np.ndarray, entry: ScenEntry, moves: str, scen_path: Path, map_name: str
) -> None:
    """``MovingAIError`` naming the line when its pair is unusable on the map as drawn (not only
    under the suite's water/swamp rule)."""
    from gridbench.maps.movingai import MovingAIError

    for label, (r, c) in (("start", entry.start), ("goal", entry.goal)):
        if grid[r, c]:
            raise MovingAIError(
                f"{scen_path}:{entry.line}: {label} (x={c}, y={r}) is a blocked cell of {map_name}"
            )
    if _scen_optimum(grid, entry, moves) is None:
        (sr, sc), (gr, gc) = entry.start, entry.goal
        raise MovingAIError(
            f"{scen_path}:{entry.line}: goal (x={gc}, y={gr}) cannot be reached from start "
            f"(x={sc}, y={sr}) on {map_name} with {moves} moves, though the line gives "
            f"optimal_length {entry.optimal:g}"
        )
