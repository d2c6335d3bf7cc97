"""Scenario sources: where the episodes of a training environment come from, in batches.

A learner trains on a suite's *distribution* (its generator, parameters, size and distance
limits), never on the suite's scenarios: those are held out for evaluation. ``DistributionSource``
draws from the same distribution as ``gridbench.scenarios.generate_scenarios`` (same map
generator; start uniform among free cells; goal uniform among the cells at a BFS distance in
``[min_distance, max_distance]``; up to ``MAX_START_TRIES`` starts per map, then a new map), but
from the caller's generator, so its stream never coincides with the suite's
``SeedSequence(seed, spawn_key=(i,))`` streams. On small maps the same scenario can still come up
in both by chance, as with any two independent draws.

Environments reset far more often than a per-scenario Python loop can keep up with (a random
policy on 8x8 ends an episode every ~3 steps), so sources draw whole batches: ``random`` and
``empty`` maps with a few numpy calls, start and goal for all maps in one compiled (numba) loop.
``ScenarioQueue`` hands them out one or many at a time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numba
import numpy as np

from gridbench.api import Cell, Problem
from gridbench.errors import GridbenchError
from gridbench.maps.generators import get_generator, validate_params
from gridbench.oracle import shortest_path_length
from gridbench.scenarios import MAX_START_TRIES, Scenario, _check_distances

#: Step limits of the paper (its max_step) for the map sizes it uses; other sizes get
#: ``4 * (height + width)`` unless told otherwise.
PAPER_MAX_STEPS: dict[tuple[int, int], int] = {(5, 5): 15, (8, 8): 25}

#: Start tries in the first compiled pass; maps that fail them all get the remaining
#: ``MAX_START_TRIES - FIRST_PASS_TRIES`` tries in a second pass (a few percent of maps).
FIRST_PASS_TRIES = 2

#: A distribution that yields no scenario from this many maps in a row cannot produce one
#: (the same bound as ``generate_scenarios``' ``max_map_tries``).
MAX_MAP_TRIES = 100


def default_max_steps(height: int, width: int) -> int:
    """The paper's max_step for 5x5 and 8x8, else ``4 * (height + width)``."""
    return PAPER_MAX_STEPS.get((height, width), 4 * (height + width))


@dataclass(frozen=True)
class ScenarioBatch:
    """``len(batch)`` scenarios as arrays: cells are flat indices ``row * width + col``.

    ``grids`` is (B, H, W) bool (True = blocked); ``starts``, ``goals`` (B,) int64;
    ``optimal`` (B,) int64, the BFS shortest-path length from start to goal. ``planes`` is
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

    def cells(self, i: int) -> tuple[np.ndarray, Cell, Cell, int]:
        """Scenario ``i`` as ``(grid, start, goal, optimal)`` with (row, col) cells."""
        w = self.width
        s, g = int(self.starts[i]), int(self.goals[i])
        return self.grids[i], (s // w, s % w), (g // w, g % w), int(self.optimal[i])

    def select(self, index: Any) -> ScenarioBatch:
        return ScenarioBatch(
            self.grids[index],
            self.starts[index],
            self.goals[index],
            self.optimal[index],
            None if self.planes is None else self.planes[index],
        )

    @staticmethod
    def concatenate(batches: Sequence[ScenarioBatch]) -> ScenarioBatch:
        planes = [b.planes for b in batches]
        return ScenarioBatch(
            np.concatenate([b.grids for b in batches]),
            np.concatenate([b.starts for b in batches]),
            np.concatenate([b.goals for b in batches]),
            np.concatenate([b.optimal for b in batches]),
            None if any(p is None for p in planes) else np.concatenate(planes),
        )


@runtime_checkable
class ScenarioSource(Protocol):
    """Anything that draws batches of scenarios on ``height`` x ``width`` maps."""

    height: int
    width: int
    #: The step limit episodes from this source should have (the suite's budget.max_steps).
    max_steps: int

    def draw(self, count: int, rng: np.random.Generator) -> ScenarioBatch: ...


@numba.njit(cache=True, nogil=True, inline="always")
def _popcount(x: np.uint64) -> int:
    """Number of set bits (SWAR; numba has no popcount intrinsic)."""
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return int((x * np.uint64(0x0101010101010101)) >> np.uint64(56))


@numba.njit(cache=True, nogil=True, inline="always")
def _nth_bit(x: np.uint64, k: int) -> int:
    """Position of the ``k``-th (0-based, from the least significant) set bit of ``x``."""
    for _ in range(k):
        x &= x - np.uint64(1)
    low = x & (~x + np.uint64(1))
    position = 0
    while low > np.uint64(1):
        low >>= np.uint64(1)
        position += 1
    return position


@numba.njit(cache=True, nogil=True)
def _sample_pairs_bits(
    grids: np.ndarray,
    width: int,
    uniforms: np.ndarray,
    min_distance: int,
    max_distance: int,
    starts: np.ndarray,
    goals: np.ndarray,
    optimal: np.ndarray,
) -> None:
    """``_sample_pairs`` for maps of at most 64 cells, ten times faster: each map is one uint64
    (bit ``row * width + col``), and BFS moves a whole frontier per level with four shifts, so
    there are no data-dependent branches per cell. The goal is uniform among the matching cells
    (taken level by level instead of in row-major order: the same distribution)."""
    count, n = grids.shape
    tries = uniforms.shape[1] // 2
    one = np.uint64(1)
    every = np.uint64(0xFFFFFFFFFFFFFFFF) if n == 64 else (one << np.uint64(n)) - one
    not_first = np.uint64(0)  # cells that have a left neighbour
    not_last = np.uint64(0)  # cells that have a right neighbour
    for cell in range(n):
        c = cell % width
        if c != 0:
            not_first |= one << np.uint64(cell)
        if c != width - 1:
            not_last |= one << np.uint64(cell)
    w = np.uint64(width)
    levels = np.empty(n + 1, dtype=np.uint64)
    for b in range(count):
        if starts[b] >= 0:
            continue
        flat = grids[b]
        free = np.uint64(0)
        for cell in range(n):
            if not flat[cell]:
                free |= one << np.uint64(cell)
        nfree = _popcount(free)
        if nfree < 2:
            continue
        for t in range(tries):
            start = _nth_bit(free, min(int(uniforms[b, 2 * t] * nfree), nfree - 1))
            frontier = one << np.uint64(start)
            visited = frontier
            depth = 0
            matches = 0
            while frontier:
                levels[depth] = frontier
                if min_distance <= depth <= max_distance:
                    matches += _popcount(frontier)
                spread = (
                    ((frontier & not_first) >> one)
                    | ((frontier & not_last) << one)
                    | (frontier >> w)
                    | ((frontier << w) & every)
                )
                frontier = spread & free & ~visited
                visited |= frontier
                depth += 1
            if matches == 0:
                continue
            pick = min(int(uniforms[b, 2 * t + 1] * matches), matches - 1)
            stop = depth if max_distance >= depth else max_distance + 1
            for level in range(min_distance, stop):
                k = _popcount(levels[level])
                if pick < k:
                    starts[b] = start
                    goals[b] = _nth_bit(levels[level], pick)
                    optimal[b] = level
                    break
                pick -= k
            break


@numba.njit(cache=True, nogil=True)
def _sample_pairs(
    grids: np.ndarray,
    width: int,
    uniforms: np.ndarray,
    min_distance: int,
    max_distance: int,
    starts: np.ndarray,
    goals: np.ndarray,
    optimal: np.ndarray,
) -> None:
    """For each flat map ``grids[b]`` with ``starts[b] < 0``: try ``uniforms.shape[1] // 2``
    starts (uniform among free cells), each with a full BFS, and take the first that has goals at
    a distance in range (goal uniform among them). Maps that fail every try keep ``starts < 0``."""
    count, n = grids.shape
    tries = uniforms.shape[1] // 2
    free = np.empty(n, dtype=np.int64)
    dist = np.empty(n, dtype=np.int64)
    queue = np.empty(n, dtype=np.int64)
    for b in range(count):
        if starts[b] >= 0:
            continue
        flat = grids[b]
        nfree = 0
        for cell in range(n):
            if not flat[cell]:
                free[nfree] = cell
                nfree += 1
        if nfree < 2:
            continue
        for t in range(tries):
            start = free[min(int(uniforms[b, 2 * t] * nfree), nfree - 1)]
            dist[:] = -1
            dist[start] = 0
            queue[0] = start
            head = 0
            tail = 1
            matches = 0
            while head < tail:
                cell = queue[head]
                head += 1
                d = dist[cell]
                if min_distance <= d <= max_distance:
                    matches += 1
                r = cell // width
                c = cell - r * width
                for k in range(4):
                    if k == 0:
                        if r == 0:
                            continue
                        nb = cell - width
                    elif k == 1:
                        nb = cell + width
                        if nb >= n:
                            continue
                    elif k == 2:
                        if c == 0:
                            continue
                        nb = cell - 1
                    else:
                        if c == width - 1:
                            continue
                        nb = cell + 1
                    if dist[nb] < 0 and not flat[nb]:
                        dist[nb] = d + 1
                        queue[tail] = nb
                        tail += 1
            if matches == 0:
                continue
            pick = min(int(uniforms[b, 2 * t + 1] * matches), matches - 1)
            # The pick-th matching cell in row-major order, as np.flatnonzero would list them.
            for cell in range(n):
                d = dist[cell]
                if min_distance <= d <= max_distance:
                    if pick == 0:
                        starts[b] = start
                        goals[b] = cell
                        optimal[b] = d
                        break
                    pick -= 1
            break


def sample_start_goal_batch(
    grids: np.ndarray,
    rng: np.random.Generator,
    min_distance: int = 1,
    max_distance: int | None = None,
) -> ScenarioBatch:
    """Start and goal for every map of ``grids`` (B, H, W), as ``sample_start_goal`` draws them.

    Returns a batch of the maps that got a pair (in order); maps without one are left out.
    """
    _check_distances(min_distance, max_distance)
    grids = np.ascontiguousarray(grids, dtype=np.bool_)
    count, height, width = grids.shape
    upper = np.iinfo(np.int64).max if max_distance is None else int(max_distance)
    flat = grids.reshape(count, height * width)
    starts = np.full(count, -1, dtype=np.int64)
    goals = np.full(count, -1, dtype=np.int64)
    optimal = np.zeros(count, dtype=np.int64)
    kernel = _sample_pairs_bits if height * width <= 64 else _sample_pairs
    first = min(FIRST_PASS_TRIES, MAX_START_TRIES)
    kernel(flat, width, rng.random((count, 2 * first)), min_distance, upper, starts, goals, optimal)
    failed = np.flatnonzero(starts < 0)
    if failed.size and MAX_START_TRIES > first:
        rest = rng.random((failed.size, 2 * (MAX_START_TRIES - first)))
        s, g, o = starts[failed], goals[failed], optimal[failed]
        kernel(flat[failed], width, rest, min_distance, upper, s, g, o)
        starts[failed], goals[failed], optimal[failed] = s, g, o
    ok = starts >= 0
    if ok.all():
        return ScenarioBatch(grids, starts, goals, optimal)
    return ScenarioBatch(grids[ok], starts[ok], goals[ok], optimal[ok])


def _random_maps(
    rng: np.random.Generator, count: int, height: int, width: int, params: Mapping[str, Any]
) -> np.ndarray:
    """``count`` maps of ``gridbench.maps.generators.random_map`` in one go."""
    density = params["density"]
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


def _describe(generator: str, params: Mapping[str, Any]) -> str:
    inner = ", ".join(f"{key}={value!r}" for key, value in sorted(params.items()))
    return f"{generator}({inner})"


def _positive_int(value: Any, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise GridbenchError(f"{what} must be an integer >= 1, got {value!r}")
    return int(value)


def _size(size: Any) -> tuple[int, int]:
    if isinstance(size, list | tuple):
        if len(size) != 2:
            raise GridbenchError(f"size must be N or (height, width), got {size!r}")
        return _positive_int(size[0], "size[0] (height)"), _positive_int(size[1], "size[1]")
    side = _positive_int(size, "size")
    return side, side


class DistributionSource:
    """Fresh scenarios from a map generator and its parameters, like a suite describes them.

    ``size`` is N or (height, width); ``params`` are the generator's (``density`` etc.), merged
    with its defaults; ``max_steps`` defaults to ``default_max_steps(height, width)``.
    """

    def __init__(
        self,
        generator: str = "random",
        params: Mapping[str, Any] | None = None,
        size: int | Sequence[int] = 8,
        min_distance: int = 1,
        max_distance: int | None = None,
        max_steps: int | None = None,
    ) -> None:
        self.generator = str(generator)
        self._make_map = get_generator(self.generator)
        self.params = validate_params(self.generator, dict(params or {}))
        self.height, self.width = _size(size)
        _check_distances(min_distance, max_distance)
        self.min_distance = int(min_distance)
        self.max_distance = None if max_distance is None else int(max_distance)
        self.max_steps = (
            default_max_steps(self.height, self.width)
            if max_steps is None
            else _positive_int(max_steps, "max_steps")
        )

    @classmethod
    def from_suite(cls, suite: Any) -> DistributionSource:
        """The distribution of a ``gridbench.suite.Suite`` (not its evaluation scenarios).

        Only suites with a map generator have one; suites of map files raise GridbenchError.
        """
        if getattr(suite, "generator", None) is None:
            raise GridbenchError(
                f"{suite.path}: its maps come from files ({getattr(suite, 'source', '?')}), so it "
                "has no map distribution to train on; use a suite with map.generator"
            )
        return cls(
            suite.generator,
            suite.params,
            (suite.height, suite.width),
            suite.min_distance,
            suite.max_distance,
            suite.budget.max_steps,
        )

    def __repr__(self) -> str:
        upper = "inf" if self.max_distance is None else self.max_distance
        return (
            f"DistributionSource({_describe(self.generator, self.params)}, "
            f"{self.height}x{self.width}, distance {self.min_distance}..{upper}, "
            f"max_steps={self.max_steps})"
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
                self._maps(rng, ask), rng, self.min_distance, self.max_distance
            )
            tried += ask
            failed_in_a_row = 0 if len(batch) else failed_in_a_row + ask
            if failed_in_a_row >= MAX_MAP_TRIES:
                upper = "inf" if self.max_distance is None else str(self.max_distance)
                raise GridbenchError(
                    f"map generator {_describe(self.generator, self.params)} on "
                    f"{self.height}x{self.width} cannot produce a connected start/goal with "
                    f"{self.min_distance} <= distance <= {upper} ({failed_in_a_row} maps tried)"
                )
            if len(batch):
                parts.append(batch.select(slice(0, want)) if len(batch) > want else batch)
                have += len(parts[-1])
        return parts[0] if len(parts) == 1 else ScenarioBatch.concatenate(parts)


def _as_scenario_arrays(item: Any, where: str) -> tuple[np.ndarray, Cell, Cell]:
    if isinstance(item, Scenario | Problem):
        return np.asarray(item.grid, dtype=np.bool_), item.start, item.goal
    if isinstance(item, Mapping) and {"grid", "start", "goal"} <= set(item):
        return np.asarray(item["grid"], dtype=np.bool_), item["start"], item["goal"]
    raise GridbenchError(
        f"{where} must be a Scenario, a Problem or a mapping with grid, start and goal; "
        f"got {type(item).__name__}"
    )


def check_fixed_scenario(item: Any, where: str = "scenario") -> tuple[np.ndarray, Cell, Cell, int]:
    """A scenario handed in by a user, checked: ``(grid, start, goal, optimal)``.

    Raises ``GridbenchError`` when the grid is not 2-D, start or goal lie outside it or are
    blocked, they coincide, or the goal cannot be reached from the start.
    """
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
    optimal = shortest_path_length(grid, start, goal)
    if optimal is None:
        raise GridbenchError(f"{where}: the goal {goal} cannot be reached from the start {start}")
    return np.ascontiguousarray(grid), start, goal, int(optimal)


class FixedSource:
    """Draws uniformly at random (with replacement) from a given list of scenarios.

    Items are ``Scenario`` or ``Problem`` objects, or mappings with grid, start and goal; all on
    maps of one shape. Each is checked (``check_fixed_scenario``) when the source is made.
    """

    def __init__(self, scenarios: Sequence[Any], max_steps: int | None = None) -> None:
        if isinstance(scenarios, Scenario | Problem | Mapping):
            scenarios = [scenarios]
        items = list(scenarios)
        if not items:
            raise GridbenchError("a fixed scenario source needs at least one scenario")
        checked = [check_fixed_scenario(item, f"scenario {i}") for i, item in enumerate(items)]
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
            np.array([o for *_, o in checked], dtype=np.int64),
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


def as_source(source: Any = None, max_steps: int | None = None, **distribution: Any) -> Any:
    """Turn what a user hands an environment into a ``ScenarioSource``.

    - None: ``DistributionSource(**distribution)`` (the paper's 8x8 setting by default);
    - a ``ScenarioSource``: itself;
    - a ``gridbench.suite.Suite``, or the path of a suite file: its distribution;
    - a ``Scenario``, ``Problem`` or mapping, or a list of them: a ``FixedSource``.

    ``max_steps`` replaces the source's step limit; ``distribution`` (generator, params, size,
    min_distance, max_distance) is only allowed with ``source=None``.
    """
    from pathlib import Path

    from gridbench.suite import Suite, load_suite

    if source is None:
        return DistributionSource(max_steps=max_steps, **distribution)
    if distribution:
        raise GridbenchError(
            f"{', '.join(sorted(distribution))} cannot be given together with a source "
            f"({type(source).__name__}): the source already says where scenarios come from"
        )
    if isinstance(source, str | Path):
        source = load_suite(source)
    if isinstance(source, Suite):
        source = DistributionSource.from_suite(source)
    elif isinstance(source, Scenario | Problem | Mapping | list | tuple):
        source = FixedSource(source)
    elif not isinstance(source, ScenarioSource):
        raise GridbenchError(
            "source must be a Suite, a suite file, a ScenarioSource, or scenarios; "
            f"got {type(source).__name__}"
        )
    if max_steps is not None:
        source = _WithStepLimit(source, _positive_int(max_steps, "max_steps"))
    return source


class _WithStepLimit:
    """A source with another step limit."""

    def __init__(self, source: Any, max_steps: int) -> None:
        self.source = source
        self.height, self.width = source.height, source.width
        self.max_steps = max_steps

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
        source: Any,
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
