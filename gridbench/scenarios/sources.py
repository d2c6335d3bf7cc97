"""Scenario sources: where the episodes of a training environment come from, in batches.

A ``ScenarioSource`` is anything with ``height``, ``width``, ``max_steps`` and
``draw(count, rng) -> ScenarioBatch``. ``DistributionSource`` draws fresh scenarios from a map
generator, as a suite's ``map:`` section describes it; ``FixedSource`` draws from a given list;
``as_source`` makes one from what a user hands an environment, and ``ScenarioQueue`` hands the
drawn scenarios out one or many at a time.

A learner trains on a suite's *distribution* (its generator, parameters, size and distance
limits), never on the suite's scenarios: those are held out for evaluation. ``DistributionSource``
draws from the distribution of ``generate_scenarios`` with ``sample_start_goal_batch``, from the
caller's generator, so its stream never coincides with the suite's
``SeedSequence(seed, spawn_key=(i,))`` streams. On small maps the same scenario can still come up
in both by chance, as with any two independent draws.

Environments reset far more often than a per-scenario Python loop can keep up with (a random
policy on 8x8 ends an episode every ~3 steps), so sources draw whole batches: ``random`` and
``empty`` maps with a few numpy calls, start and goal for all maps in one compiled loop.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gridbench.api import Cell, Problem
from gridbench.errors import GridbenchError
from gridbench.maps.generators import get_generator, validate_params
from gridbench.moves import check as check_moves
from gridbench.oracle import shortest_cost, shortest_path_length
from gridbench.scenarios.lists import MAX_MAP_TRIES, describe_generator
from gridbench.scenarios.sampling import check_distances, sample_start_goal_batch
from gridbench.scenarios.scenario import Scenario, ScenarioBatch


class _SuiteDistribution(Protocol):
    """What ``DistributionSource.from_suite`` reads of a ``gridbench.suite.Suite`` (named
    structurally: this package is imported by the suite module, not the other way round)."""

    @property
    def path(self) -> Any: ...
    @property
    def source(self) -> str: ...
    @property
    def generator(self) -> str | None: ...
    @property
    def params(self) -> Any: ...
    @property
    def height(self) -> int | None: ...
    @property
    def width(self) -> int | None: ...
    @property
    def min_distance(self) -> int: ...
    @property
    def max_distance(self) -> int | None: ...
    @property
    def budget(self) -> Any: ...
    @property
    def moves(self) -> str: ...


#: One scenario handed to a ``FixedSource``: a mapping has grid, start and goal.
FixedScenario = Scenario | Problem | Mapping[str, Any]

#: Step limits of the paper (its max_step) for the map sizes it uses; other sizes get
#: ``4 * (height + width)`` unless told otherwise.
PAPER_MAX_STEPS: dict[tuple[int, int], int] = {(5, 5): 15, (8, 8): 25}


def default_max_steps(height: int, width: int) -> int:
    """The paper's max_step for 5x5 and 8x8, else ``4 * (height + width)``."""
    return PAPER_MAX_STEPS.get((height, width), 4 * (height + width))


@runtime_checkable
class ScenarioSource(Protocol):
    """Anything that draws batches of scenarios on ``height`` x ``width`` maps."""

    height: int
    width: int
    #: The step limit episodes from this source should have (the suite's budget.max_steps).
    max_steps: int
    #: The movement model its scenarios' optima are under (``gridbench.moves``).
    moves: str

    def draw(self, count: int, rng: np.random.Generator) -> ScenarioBatch: ...


def _random_maps(
    rng: np.random.Generator, count: int, height: int, width: int, params: Mapping[str, Any]
) -> np.ndarray:
    """``count`` maps of ``gridbench.maps.generators.random_map`` in one go."""
    density = params["density"]
    p: float | np.ndarray
    if isinstance(density, list | tuple):
        p = rng.uniform(float(density[0]), float(density[1]), size=(count, 1, 1))
    else:
        p = float(density)
    return rng.random((count, height, width)) < p


def _empty_maps(
    rng: np.random.Generator, count: int, height: int, width: int, params: Mapping[str, Any]
) -> np.ndarray:
    return np.zeros((count, height, width), dtype=np.bool_)


_BATCH_GENERATORS = {"random": _random_maps, "empty": _empty_maps}


def _positive_int(value: object, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise GridbenchError(f"{what} must be an integer >= 1, got {value!r}")
    return int(value)


def _size(size: object) -> tuple[int, int]:
    if isinstance(size, list | tuple):
        if len(size) != 2:
            raise GridbenchError(f"size must be N or (height, width), got {size!r}")
        return _positive_int(size[0], "size[0] (height)"), _positive_int(size[1], "size[1]")
    side = _positive_int(size, "size")
    return side, side


class DistributionSource:
    """Fresh scenarios from a map generator and its parameters, like a suite describes them.

    ``size`` is N or (height, width); ``params`` are the generator's (``density`` etc.), merged
    with its defaults; ``max_steps`` defaults to ``default_max_steps(height, width)``. ``moves``
    is the movement model the distance limits and ``ScenarioBatch.optimal`` are in.
    """

    def __init__(
        self,
        generator: str = "random",
        params: Mapping[str, Any] | None = None,
        size: int | Sequence[int] = 8,
        min_distance: int = 1,
        max_distance: int | None = None,
        max_steps: int | None = None,
        moves: str = "4",
    ) -> None:
        self.moves = check_moves(moves)
        self.generator = str(generator)
        self._make_map = get_generator(self.generator)
        self.params = validate_params(self.generator, dict(params or {}))
        self.height, self.width = _size(size)
        check_distances(min_distance, max_distance)
        self.min_distance = int(min_distance)
        self.max_distance = None if max_distance is None else int(max_distance)
        self.max_steps = (
            default_max_steps(self.height, self.width)
            if max_steps is None
            else _positive_int(max_steps, "max_steps")
        )

    @classmethod
    def from_suite(cls, suite: _SuiteDistribution) -> DistributionSource:
        """The distribution of a ``gridbench.suite.Suite`` (not its evaluation scenarios).

        Only suites with a map generator have one; suites of map files raise GridbenchError.
        """
        if suite.generator is None or suite.height is None or suite.width is None:
            raise GridbenchError(
                f"{suite.path}: its maps come from files ({suite.source}), so it "
                "has no map distribution to train on; use a suite with map.generator"
            )
        return cls(
            suite.generator,
            suite.params,
            (suite.height, suite.width),
            suite.min_distance,
            suite.max_distance,
            suite.budget.max_steps,
            suite.moves,
        )

    def __repr__(self) -> str:
        upper = "inf" if self.max_distance is None else self.max_distance
        moves = "" if self.moves == "4" else f", moves={self.moves}"
        return (
            f"DistributionSource({describe_generator(self.generator, self.params)}, "
            f"{self.height}x{self.width}, distance {self.min_distance}..{upper}, "
            f"max_steps={self.max_steps}{moves})"
        )

    def _maps(self, rng: np.random.Generator, count: int) -> np.ndarray:
        batch = _BATCH_GENERATORS.get(self.generator)
        if batch is not None:
            return batch(rng, count, self.height, self.width, self.params)
        return np.stack(
            [self._make_map(rng, self.height, self.width, **self.params) for _ in range(count)]
        )

    def draw(self, count: int, rng: np.random.Generator) -> ScenarioBatch:
        """``count`` scenarios; maps without a suitable start/goal are replaced by new ones."""
        count = _positive_int(count, "count")
        parts: list[ScenarioBatch] = []
        have = 0
        tried = 0
        failed_in_a_row = 0
        while have < count:
            # Ask for a few more than needed: a few percent of maps have no suitable pair.
            want = count - have
            ask = want + want // 16 + 1
            batch = sample_start_goal_batch(
                self._maps(rng, ask), rng, self.min_distance, self.max_distance, self.moves
            )
            tried += ask
            failed_in_a_row = 0 if len(batch) else failed_in_a_row + ask
            if failed_in_a_row >= MAX_MAP_TRIES:  # as many maps as generate_scenarios tries
                upper = "inf" if self.max_distance is None else str(self.max_distance)
                raise GridbenchError(
                    f"map generator {describe_generator(self.generator, self.params)} on "
                    f"{self.height}x{self.width} cannot produce a connected start/goal with "
                    f"{self.min_distance} <= distance <= {upper} ({failed_in_a_row} maps tried)"
                )
            if len(batch):
                parts.append(batch.select(slice(0, want)) if len(batch) > want else batch)
                have += len(parts[-1])
        return parts[0] if len(parts) == 1 else ScenarioBatch.concatenate(parts)


def _as_scenario_arrays(item: object, where: str) -> tuple[np.ndarray, Cell, Cell]:
    if isinstance(item, Scenario | Problem):
        return np.asarray(item.grid, dtype=np.bool_), item.start, item.goal
    if isinstance(item, Mapping) and {"grid", "start", "goal"} <= set(item):
        return np.asarray(item["grid"], dtype=np.bool_), item["start"], item["goal"]
    raise GridbenchError(
        f"{where} must be a Scenario, a Problem or a mapping with grid, start and goal; "
        f"got {type(item).__name__}"
    )


def check_fixed_scenario(
    item: object, where: str = "scenario", moves: str = "4"
) -> tuple[np.ndarray, Cell, Cell, int | float]:
    """A scenario handed in by a user, checked: ``(grid, start, goal, optimal)``, ``optimal``
    under ``moves`` (an int for ``4``, else a float).

    Raises ``GridbenchError`` when the grid is not 2-D, start or goal lie outside it or are
    blocked, they coincide, or the goal cannot be reached from the start.
    """
    moves = check_moves(moves)
    grid, start, goal = _as_scenario_arrays(item, where)
    if grid.ndim != 2 or grid.size == 0:
        raise GridbenchError(f"{where}: grid must be a non-empty 2-D array, got {grid.shape}")
    height, width = grid.shape
    cells = []
    for name, cell in (("start", start), ("goal", goal)):
        try:
            r, c = (int(v) for v in cell)
        except (TypeError, ValueError):
            raise GridbenchError(
                f"{where}: {name} must be a (row, col) pair, got {cell!r}"
            ) from None
        if not (0 <= r < height and 0 <= c < width):
            raise GridbenchError(f"{where}: {name} {(r, c)} is outside the {height}x{width} grid")
        if grid[r, c]:
            raise GridbenchError(f"{where}: {name} {(r, c)} is a blocked cell")
        cells.append((r, c))
    start, goal = cells
    if start == goal:
        raise GridbenchError(f"{where}: start and goal are the same cell {start}")
    if moves == "4":
        optimal: int | float | None = shortest_path_length(grid, start, goal)
    else:
        optimal = shortest_cost(grid, start, goal, moves)
    if optimal is None:
        raise GridbenchError(f"{where}: the goal {goal} cannot be reached from the start {start}")
    return np.ascontiguousarray(grid), start, goal, optimal


class FixedSource:
    """Draws uniformly at random (with replacement) from a given list of scenarios.

    Items are ``Scenario`` or ``Problem`` objects, or mappings with grid, start and goal; all on
    maps of one shape. Each is checked (``check_fixed_scenario``, its optimum under ``moves``)
    when the source is made.
    """

    def __init__(
        self,
        scenarios: FixedScenario | Sequence[FixedScenario],
        max_steps: int | None = None,
        moves: str = "4",
    ) -> None:
        self.moves = check_moves(moves)
        if isinstance(scenarios, Scenario | Problem | Mapping):
            scenarios = [scenarios]
        items = list(scenarios)
        if not items:
            raise GridbenchError("a fixed scenario source needs at least one scenario")
        checked = [
            check_fixed_scenario(item, f"scenario {i}", self.moves) for i, item in enumerate(items)
        ]
        shapes = {grid.shape for grid, *_ in checked}
        if len(shapes) > 1:
            raise GridbenchError(
                f"the scenarios of one source must share a map shape, got {sorted(shapes)}"
            )
        self.height, self.width = checked[0][0].shape
        w = self.width
        self._all = ScenarioBatch(
            np.stack([grid for grid, *_ in checked]),
            np.array([s[0] * w + s[1] for _, s, _, _ in checked], dtype=np.int64),
            np.array([g[0] * w + g[1] for _, _, g, _ in checked], dtype=np.int64),
            np.array([o for *_, o in checked], dtype=np.int64 if moves == "4" else np.float64),
        )
        self.max_steps = (
            default_max_steps(self.height, self.width)
            if max_steps is None
            else _positive_int(max_steps, "max_steps")
        )

    def __len__(self) -> int:
        return len(self._all)

    def __repr__(self) -> str:
        return f"FixedSource({len(self)} scenarios, {self.height}x{self.width})"

    def draw(self, count: int, rng: np.random.Generator) -> ScenarioBatch:
        count = _positive_int(count, "count")
        if len(self._all) == 1:
            return self._all.select(np.zeros(count, dtype=np.int64))
        return self._all.select(rng.integers(len(self._all), size=count))


def as_source(
    source: object = None, max_steps: int | None = None, **distribution: Any
) -> ScenarioSource:
    """Turn what a user hands an environment into a ``ScenarioSource``.

    - None: ``DistributionSource(**distribution)`` (the paper's 8x8 setting by default);
    - a ``ScenarioSource``: itself;
    - (a suite is turned into ``DistributionSource.from_suite(suite)`` by the caller that loads
      it: ``gridbench.rl.mdp.make_source``; this package does not know suites);
    - a ``Scenario``, ``Problem`` or mapping, or a list of them: a ``FixedSource``.

    ``max_steps`` replaces the source's step limit; ``distribution`` (generator, params, size,
    min_distance, max_distance) is only allowed with ``source=None``.
    """
    if source is None:
        return DistributionSource(max_steps=max_steps, **distribution)
    if distribution:
        raise GridbenchError(
            f"{', '.join(sorted(distribution))} cannot be given together with a source "
            f"({type(source).__name__}): the source already says where scenarios come from"
        )
    if isinstance(source, Scenario | Problem | Mapping | list | tuple):
        source = FixedSource(source)
    elif not isinstance(source, ScenarioSource):
        raise GridbenchError(
            "source must be a suite (name or file), a ScenarioSource, or scenarios; "
            f"got {type(source).__name__}"
        )
    if max_steps is not None:
        source = _WithStepLimit(source, _positive_int(max_steps, "max_steps"))
    return source


class _WithStepLimit:
    """A source with another step limit."""

    def __init__(self, source: ScenarioSource, max_steps: int) -> None:
        self.source = source
        self.height, self.width = source.height, source.width
        self.max_steps = max_steps
        self.moves = source.moves

    def __repr__(self) -> str:
        return f"{self.source!r} with max_steps={self.max_steps}"

    def draw(self, count: int, rng: np.random.Generator) -> ScenarioBatch:
        return self.source.draw(count, rng)


class ScenarioQueue:
    """Hands out the scenarios of ``source`` in order, drawing ``batch_size`` at a time.

    ``prepare``, if given, is applied to every batch drawn (once per batch, not per scenario).
    """

    def __init__(
        self,
        source: ScenarioSource,
        rng: np.random.Generator,
        batch_size: int = 1024,
        prepare: Callable[[ScenarioBatch], ScenarioBatch] | None = None,
    ) -> None:
        self.source = source
        self.rng = rng
        self.batch_size = _positive_int(batch_size, "batch_size")
        self.prepare = prepare
        self._batch: ScenarioBatch | None = None
        self._next = 0

    def take(self, count: int) -> ScenarioBatch:
        """The next ``count`` scenarios (a batch; its arrays may be views into the queue's)."""
        parts = []
        while count > 0:
            if self._batch is None or self._next >= len(self._batch):
                self._batch = self.source.draw(max(self.batch_size, count), self.rng)
                if self.prepare is not None:
                    self._batch = self.prepare(self._batch)
                self._next = 0
            stop = min(self._next + count, len(self._batch))
            parts.append(self._batch.select(slice(self._next, stop)))
            count -= stop - self._next
            self._next = stop
        return parts[0] if len(parts) == 1 else ScenarioBatch.concatenate(parts)
