"""The planner contract: everything gridbench hands a planner, and everything a planner can
return or declare. Nothing outside this module is part of the contract.

Cells are ``(row, col)`` tuples; a grid is a 2-D numpy bool array with ``True`` = blocked.
No planner grades itself: the runner times every ``plan()`` call and validates every path.

What a plugin registers under the ``gridbench.planners`` entry-point group is one of:

- a *factory*: a callable ``(**config) -> Planner | Declared``; the suite's ``planners:``
  section supplies ``config``;
- a factory wrapped with :func:`suite_aware`: it is called ``(suite: SuiteInfo, **config)``, so a
  learned planner can find the weights trained on the suite's map distribution;
- a :class:`PlannerFamily` (entry-point name ending in ``:*``): one object, many planners.

A factory that has no weights for the suite raises :class:`Untrained`; one whose planner does not
apply to the suite (its movement model) raises :class:`NotApplicable`; one whose ``config`` is
wrong raises :class:`ConfigError` (:func:`parse_config` does both the checking and the message).
Trainers are registered under ``gridbench.trainers`` (see :class:`Trainer`); each is handed a
:class:`TrainingSpec` of the suite it trains for.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, TypeVar, runtime_checkable

import numpy as np

from gridbench import moves as movement
from gridbench.errors import GridbenchError, close_matches

Cell = tuple[int, int]

#: The four moves of a 4-connected grid, as (d_row, d_col): up, down, left, right.
#: The order is the action order of the paper's MDP (action 0 = up, ...).
MOVES: tuple[Cell, ...] = movement.AXIS


@dataclass(frozen=True)
class Problem:
    """One planning query: find a path from ``start`` to ``goal`` on ``grid``.

    ``start`` and ``goal`` must lie on the grid, on free cells (``ValueError`` otherwise).
    ``moves`` is the movement model (``"4"``, ``"octile"`` or ``"moore"``; see
    ``gridbench.moves``): which steps a path may take and what they cost.
    """

    grid: np.ndarray
    start: Cell
    goal: Cell
    moves: str = "4"

    def __post_init__(self) -> None:
        grid = np.asarray(self.grid)
        if grid.ndim != 2 or grid.dtype != np.bool_:
            raise ValueError(
                f"Problem.grid must be a 2-D bool array, got {grid.dtype} {grid.shape}"
            )
        if not isinstance(self.moves, str) or self.moves not in movement.MODELS:
            raise ValueError(
                f"Problem.moves must be one of {', '.join(movement.MODELS)}, got {self.moves!r}"
            )
        for what in ("start", "goal"):
            cell = getattr(self, what)
            try:
                r, c = int(cell[0]), int(cell[1])
            except (TypeError, ValueError, IndexError):
                raise ValueError(
                    f"Problem.{what} must be a (row, col) pair, got {cell!r}"
                ) from None
            if not (0 <= r < grid.shape[0] and 0 <= c < grid.shape[1]):
                raise ValueError(
                    f"Problem.{what} {(r, c)} is outside the {grid.shape[0]}x{grid.shape[1]} grid"
                )
            if grid[r, c]:
                raise ValueError(f"Problem.{what} {(r, c)} is a blocked cell")
            object.__setattr__(self, what, (r, c))

    @property
    def shape(self) -> tuple[int, int]:
        return self.grid.shape


@dataclass(frozen=True)
class Budget:
    """What a planner may spend on one query.

    ``time_s`` is the wall-clock limit the runner enforces. ``max_steps`` is the suite's step
    limit: a path with more steps than this is a failure (``too-long``) whoever returned it, and
    rollout planners stop there. ``train_episodes`` bounds learners that train on the query map
    itself. ``prepare_s`` bounds :meth:`Planner.prepare` on one map (the suite's
    ``budget.prepare_s``): over it, that map's queries are failures with the reason.
    """

    time_s: float = 1.0
    max_steps: int | None = None
    train_episodes: int | None = None
    prepare_s: float = 300.0


@dataclass
class PlanResult:
    """What ``plan()`` returns.

    ``path`` runs from start to goal inclusive (each step legal under ``Problem.moves``), or
    is None. ``failure`` says why there is no path, in a few words (``"crash"``, ``"no solution
    within the time limit"``); it becomes the failure's reason in the results and the
    leaderboard. Counters: ``expansions`` = nodes taken off the open list (search planners),
    ``samples`` = states sampled (sampling planners), ``steps`` = rollout steps (learners).
    ``info`` is free-form JSON-able detail, stored with the result.
    """

    path: list[Cell] | None
    expansions: int = 0
    samples: int = 0
    steps: int = 0
    info: dict[str, Any] = field(default_factory=dict)
    failure: str = ""


@runtime_checkable
class Planner(Protocol):
    """A planner: silent, no global state, all randomness from ``rng``; it keeps only the state
    of the map it prepared last (see :func:`prepare`).

    The runner builds one planner object per worker process and reuses it for every query of a
    batch, so whatever a factory does once (loading weights, JIT compilation, warming up) is not
    timed; only ``plan()`` is, and ``prepare()`` apart from it.
    """

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult: ...


def prepare(planner: Any, grid: np.ndarray, moves: str) -> int | None:
    """Call ``planner.prepare(grid, moves)``, the contract's optional per-map step, where the
    planner has one (None otherwise); what it returns must be a size in bytes or None.

    ``prepare(grid, moves) -> int | None`` is GPPC's PreprocessMap and PrepareForSearch: the
    work that depends on the map and not on the query (bit lines, scratch arrays, an index of
    jump points or subgoals). The runner calls it once per map in each worker, before that
    map's queries, timed apart from ``plan()`` (stored as ``prepare_s``, with the worker's peak
    memory growth during it) and bounded by ``Budget.prepare_s``. Afterwards ``plan()`` sees
    only problems on that map under ``moves``, and ``problem.grid`` is the very object that was
    prepared, so a planner may keep that one map's state (and check ``problem.grid is`` the
    grid it prepared; a planner used outside the runner should prepare lazily when it is not).
    The return value is the size in bytes of what the planner keeps for the map (its index and
    scratch space; ``index_bytes`` in the results), or None where it does not say.
    """
    method = getattr(type(planner), "prepare", None)
    if method is None:
        return None
    size = planner.prepare(grid, moves)
    if size is None:
        return None
    if isinstance(size, bool) or not isinstance(size, int | np.integer) or not 0 <= size < 2**63:
        raise TypeError(f"prepare() returned {size!r:.80}, not a size in bytes or None")
    return int(size)


@dataclass(frozen=True)
class SuiteInfo:
    """What a :func:`suite_aware` factory is told about the suite it runs on.

    ``distribution`` is ``Suite.distribution()``: the map distribution a learner was trained on
    (generator, size, parameters, step limit; ``generator`` is None for maps read from files),
    the same for every seed, count and time limit. ``ref`` names the suite on the command line
    (a shipped suite's name, or its file's path), for messages such as the train command.
    ``moves`` is the suite's movement model (``gridbench.moves``), that of every ``Problem``.
    """

    name: str
    distribution: Mapping[str, Any]
    budget: Budget
    ref: str = ""
    moves: str = "4"


@dataclass(frozen=True)
class Declaration:
    """What a planner declares about itself (return it from a factory inside :class:`Declared`).

    - ``rollout``: the planner walks a policy step by step, bounded by ``Budget.max_steps``
      (its ``PlanResult.steps`` are rollout steps).
    - ``weights``: a digest of the weights it loaded; part of the run's identity, so retrained
      or changed weights make a new run. ``weights_path`` says where they came from.
    - ``train_steps``, ``train_time_s``: what training those weights cost (stored with the run,
      shown beside planning time).
    - ``search_reference``: the planner is a plain search that others' expansions are measured
      against: on suites where it ran, the leaderboard reports every planner's Opt, Exp, Hmean
      and E / E_ref against it (the metrics of Neural A*; ``gridbench.stats.search_efficiency``).
      Stored in the run's identity as ``"role": "search-reference"``.
    - ``trained_on``: what the loaded weights were trained on, a small JSON-able mapping:
      ``suite`` (the training suite's name), ``distribution`` (the digest of its
      ``Suite.distribution()``, ``gridbench.training.distribution_digest``; given for generated
      maps only, since the distribution of maps read from files does not name the maps) and
      any cheap detail the weights record (``dataset``: a planning dataset's file). Empty where
      the planner loads no weights or its weights record nothing of their training. Not part
      of the identity: the runner stores it with the run (:meth:`trained_on_text`), with
      whether the suite evaluated on draws from that distribution (:func:`training_matches`),
      and the leaderboard shows it beside the entry and, where a learner was evaluated off its
      training distribution, a "trained on -> evaluated on" table.

    A planner's identity is its distribution's version (or ``version``, where set), the digest
    of its source (``gridbench.registry.source_digest``: its module's file, or its package's
    Python where it lives in a package below the top level) and ``weights``: editing its code,
    retraining it or releasing a new version makes a new run.
    """

    rollout: bool = False
    version: str = ""
    weights: str = ""
    weights_path: str = ""
    train_steps: int | None = None
    train_time_s: float | None = None
    search_reference: bool = False
    trained_on: Mapping[str, Any] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        if not isinstance(self.trained_on, Mapping) or not all(
            isinstance(k, str) for k in self.trained_on
        ):
            raise TypeError(
                f"Declaration.trained_on must be a mapping with str keys, got "
                f"{type(self.trained_on).__name__}"
            )
        object.__setattr__(self, "trained_on", dict(self.trained_on))

    def trained_on_text(self, suite: str, distribution: Mapping[str, Any]) -> str:
        """``trained_on`` as the run stores it (``runs.trained_on``): JSON text, with
        ``matches`` added: whether the suite evaluated on (named ``suite``, drawing
        ``distribution``, its ``Suite.distribution()``) is the training distribution
        (:func:`training_matches`; null where that cannot be told). "" where ``trained_on`` is
        empty."""
        if not self.trained_on:
            return ""
        record = {k: v for k, v in self.trained_on.items() if k != "matches"}
        record["matches"] = training_matches(self.trained_on, suite, distribution)
        return json.dumps(record, sort_keys=True, default=str)


def training_matches(
    trained_on: Mapping[str, Any], suite: str, distribution: Mapping[str, Any]
) -> bool | None:
    """Whether weights trained on ``trained_on`` (:attr:`Declaration.trained_on`) are evaluated
    on their own distribution by the suite named ``suite`` drawing ``distribution``: by the
    distribution's digest where the record has one (a suite of the same generator, size,
    parameters, distance and step limits matches, whatever its name, seed or count), else by
    the training suite's name (weights trained on map files, whose distribution does not name
    the maps); None where the record has neither."""
    digest = trained_on.get("distribution")
    if isinstance(digest, str) and digest:
        return digest == _distribution_digest(distribution)
    name = trained_on.get("suite")
    if isinstance(name, str) and name:
        return name == suite
    return None


def _distribution_digest(distribution: Mapping[str, Any]) -> str:
    """12 hex digits of sha256 over the canonical JSON of a ``Suite.distribution()``: what
    ``gridbench.training.distribution_digest`` gives (that module imports this one)."""
    blob = json.dumps(dict(distribution), sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


#: The identity's ``role`` of a planner that declares ``search_reference``.
SEARCH_REFERENCE = "search-reference"


@dataclass(frozen=True)
class Declared:
    """A factory's return value when it has something to declare: the planner and its
    :class:`Declaration`."""

    planner: Planner
    declaration: Declaration


class Untrained(Exception):
    """Raised by a factory that has no weights for the suite's distribution. The message is the
    command that trains them (``gridbench train pn-dqn --suite maze_31x31``); the runner records
    every query as ``untrained`` with it, and the leaderboard lists the planner apart."""


class NotApplicable(Exception):
    """Raised by a :func:`suite_aware` factory whose planner does not apply to the suite (its
    movement model, its kind of map): the message says why (``jps-plus plans under octile
    only, not moves '4'``). The runner records every query as ``not-applicable`` with it, and
    the leaderboard lists the planner apart, as it does untrained ones, with no train command
    (training would not help)."""


class ConfigError(GridbenchError, ValueError):
    """A planner's configuration is wrong: the message names the planner and the key or value
    at fault (one line)."""


F = TypeVar("F", bound=Callable[..., Any])


@dataclass(frozen=True)
class SuiteAwareFactory:
    """A factory that is called ``(suite: SuiteInfo, **config)``; made by :func:`suite_aware`."""

    factory: Callable[..., Any]

    def __call__(self, suite: SuiteInfo | None = None, **config: Any) -> Any:
        return self.factory(suite, **config)

    @property
    def __doc__(self) -> str | None:  # type: ignore[override]
        return self.factory.__doc__


def suite_aware(factory: Callable[..., Any]) -> SuiteAwareFactory:
    """Mark a factory as wanting the :class:`SuiteInfo` of the suite it runs on (first
    argument; None when the planner is made outside a suite)."""
    return SuiteAwareFactory(factory)


@runtime_checkable
class PlannerFamily(Protocol):
    """Many planners behind one entry point (``ompl:*``): members are ``prefix:name``."""

    def names(self) -> list[str]:
        """The member names, without the prefix."""
        ...

    def make(self, name: str, **config: Any) -> Planner | Declared:
        """Build member ``name`` with ``config``."""
        ...


class ScenarioArrays(NamedTuple):
    """Scenarios as arrays: ``grids`` (N, H, W) bool (True = blocked), ``starts`` and ``goals``
    (N,) int64 flat cells (``row * W + col``), ``optimal`` (N,) each one's optimal cost under
    the suite's movement model (int64 steps for ``"4"``)."""

    grids: np.ndarray
    starts: np.ndarray
    goals: np.ndarray
    optimal: np.ndarray


@runtime_checkable
class ScenarioSampler(Protocol):
    """Training scenarios from the map distribution of a suite with a map generator
    (:attr:`TrainingSpec.sampler`): the maps and queries a trainer learns from.

    ``draw(count, rng)`` returns ``count`` fresh scenarios as a batch with the fields of
    :class:`ScenarioArrays` (``gridbench.scenarios.ScenarioBatch``; maps that have no query
    within the suite's distance limits are replaced by new ones). Drawn with the generators of
    ``gridbench.training.generators``, they come from other random streams than the suite's
    evaluation scenarios (scenario ``i`` of a suite is drawn from ``SeedSequence(suite seed,
    spawn_key=(i,))``; the training streams have spawn keys of two entries), for every training
    seed, the suite's own included. (Both draw from the same distribution: on a distribution of
    few maps, such as empty ones, the same query can come up in both by chance.)

    ``height``, ``width`` are the maps' size, ``max_steps`` the suite's step limit and ``moves``
    its movement model. ``scenarios(count, seed)`` draws ``count`` scenarios as a suite of this
    distribution with ``seed`` draws them (:meth:`TrainingSpec.evaluation_scenarios` gives the
    suite's own).
    """

    height: int
    width: int
    max_steps: int
    moves: str

    def draw(self, count: int, rng: np.random.Generator) -> Any: ...

    def scenarios(self, count: int, seed: int) -> ScenarioArrays: ...


@runtime_checkable
class PlanningDataset(Protocol):
    """The data of a planning-dataset suite (``map.source: planning-dataset``, a GPPN / Neural
    A* ``.npz``) for training (:attr:`TrainingSpec.dataset`); reading it is left until asked.

    ``name`` is the file's name, ``split`` the split the suite evaluates on. A split read here is
    an object with ``grids`` (N, H, W) bool, ``goals`` (N, 2), ``distances`` (N, H, W) float64
    (``inf`` where blocked or unreachable) and ``goal(i) -> (row, col)``
    (``gridbench.maps.planning_dataset.PlanningSplit``).

    - ``training_split()``: the ``train`` split, to learn from; refused (``GridbenchError``)
      when the suite evaluates on it, so that training never sees the evaluation maps.
    - ``training_directions()``: its optimal-direction maps, (N, H, W) int8 indices into
      ``direction_moves`` (-1 where none).
    - ``scenarios(split, seed, per_map)``: ``per_map`` queries on every map of ``split`` drawn
      as a suite of that split with ``seed`` and ``per_map`` times as many scenarios as maps
      draws them (``gridbench.scenarios.Scenario`` objects, in the suite's order).
    - ``draw_start(distances, goal, rng)``: a start for ``goal`` drawn as a suite draws them
      (the papers' distance bands), None where no cell but the goal reaches it.
    """

    @property
    def name(self) -> str: ...

    @property
    def split(self) -> str: ...

    @property
    def direction_moves(self) -> tuple[Cell, ...]: ...

    def training_split(self) -> Any: ...

    def training_directions(self) -> np.ndarray: ...

    def scenarios(self, split: str, seed: int, per_map: int) -> list[Any]: ...

    def draw_start(
        self, distances: np.ndarray, goal: Cell, rng: np.random.Generator
    ) -> Cell | None: ...


@dataclass(frozen=True)
class TrainingSpec:
    """What a :class:`Trainer` is told about the suite it trains for (``gridbench.training.
    spec_for`` makes it from a suite; ``gridbench train`` hands it over). Nothing in it reads a
    map file until asked.

    - ``name``: the suite's name; ``ref``: how the suite is named on the command line (a shipped
      suite's name, or its file's path), for messages; ``path``: its file.
    - ``distribution``: ``Suite.distribution()``, what weights trained here must match (map
      distribution and step limit; ``generator`` is None for maps read from files), and
      ``distribution_digest`` its digest (``gridbench.training.distribution_digest``).
    - ``moves``: the movement model; ``budget``: the suite's :class:`Budget`.
    - ``seed``, ``count``: how the suite draws its evaluation scenarios (``count`` is None for
      ``.scen`` suites, whose scenarios are those the files hold).
    - ``maps``: the kind of map source (``"generator"``, ``"movingai"``, ``"images"``,
      ``"ros"``, ``"planning-dataset"``); ``height``, ``width`` the size of generated maps
      (None for maps from files).
    - ``sampler``: the training scenarios of a suite with a map generator
      (:class:`ScenarioSampler`), else None; :meth:`training_sampler` says why there is none.
    - ``dataset``: a planning-dataset suite's data (:class:`PlanningDataset`), else None.

    :meth:`suite_hash` is the suite's hash (for a trainer's records; it reads map files);
    :meth:`evaluation_scenarios` the suite's own first scenarios, to watch a training by (never
    to train on).
    """

    name: str
    ref: str
    path: str
    distribution: Mapping[str, Any]
    distribution_digest: str
    moves: str
    budget: Budget
    seed: int
    count: int | None
    maps: str
    height: int | None = None
    width: int | None = None
    sampler: ScenarioSampler | None = None
    dataset: PlanningDataset | None = None
    #: Why ``sampler`` is None (one line), for :meth:`training_sampler`.
    no_sampler: str = ""
    #: Computes :meth:`suite_hash` (a callable, so that making a spec reads no file).
    hash_of: Callable[[], str] | None = field(default=None, repr=False, compare=False)

    def training_sampler(self) -> ScenarioSampler:
        """``sampler``, or a ``GridbenchError`` saying why the suite has none."""
        if self.sampler is None:
            raise GridbenchError(self.no_sampler or f"{self.path}: no map distribution to train on")
        return self.sampler

    def evaluation_scenarios(self, count: int) -> ScenarioArrays:
        """The first ``count`` of the suite's own evaluation scenarios (at most ``count``), to
        report a training's progress on: a trainer must not learn from them."""
        limit = count if self.count is None else min(count, self.count)
        return self.training_sampler().scenarios(limit, self.seed)

    def suite_hash(self) -> str:
        """The suite's hash (``Suite.hash``; a suite of map files reads them for it)."""
        return self.hash_of() if self.hash_of is not None else ""


@runtime_checkable
class Trainer(Protocol):
    """What ``gridbench train NAME`` resolves NAME to (entry-point group ``gridbench.trainers``).

    ``train`` trains for the suite described by ``spec`` (:class:`TrainingSpec`: its map
    distribution, the training scenarios or dataset) and returns a one-line summary; it writes
    its weights where the matching planner's factory will find them (or to ``out``), resumes
    from its own saved state unless ``restart``, and raises :class:`ConfigError` for a bad
    setting in ``settings`` (``--set FIELD=VALUE``, values as strings). ``gridbench.training``
    holds what every trainer shares (settings, resumable state, curves, Ctrl-C, progress).
    """

    def train(
        self,
        spec: TrainingSpec,
        *,
        seed: int = 0,
        steps: int | None = None,
        settings: Mapping[str, str] | None = None,
        out: str | None = None,
        restart: bool = False,
        progress: bool | None = None,
    ) -> str: ...

    def threads(self, settings: Mapping[str, str] | None = None) -> int:
        """CPU threads one training with ``settings`` uses (a sweep reserves that many)."""
        ...


def _accepts(hint: Any, value: Any) -> Any:
    """``value`` as type ``hint`` (ints for floats, exact types otherwise), or raise TypeError."""
    origin = typing.get_origin(hint)
    if hint is Any:
        return value
    if origin is typing.Union or origin is types.UnionType:
        for arm in typing.get_args(hint):
            try:
                return _accepts(arm, value)
            except TypeError:
                continue
        raise TypeError
    if origin is typing.Literal:
        if (
            value in typing.get_args(hint)
            and type(value) is not bool
            or (isinstance(value, bool) and value in typing.get_args(hint))
        ):
            return value
        raise TypeError
    if hint is type(None):
        if value is None:
            return None
        raise TypeError
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise TypeError
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise TypeError
    if hint is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        raise TypeError
    if hint is str:
        if isinstance(value, str):
            return value
        raise TypeError
    if origin in (tuple, list) and isinstance(value, list | tuple):
        args = typing.get_args(hint)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise TypeError
            return tuple(_accepts(a, v) for a, v in zip(args, value, strict=True))
        inner = args[0] if args else Any
        items = [_accepts(inner, v) for v in value]
        return tuple(items) if origin is tuple else items
    if origin in (dict, Mapping) and isinstance(value, Mapping):
        return dict(value)
    if isinstance(hint, type) and isinstance(value, hint):
        return value
    raise TypeError


def _type_text(hint: Any) -> str:
    if typing.get_origin(hint) is typing.Literal:
        return " or ".join(repr(a) for a in typing.get_args(hint))
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


C = TypeVar("C")


def parse_config(cls: type[C], config: Mapping[str, Any], planner: str) -> C:
    """``cls(**config)`` for a dataclass ``cls``, checked against its type hints: an unknown
    key gets "did you mean", a value of the wrong type names the key, its value and the type
    wanted (an int is accepted for a float), and a ValueError raised by the dataclass's own
    ``__post_init__`` (range checks) becomes a ConfigError with its message. Every built-in
    planner checks its config with this."""
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for key, value in config.items():
        if key not in fields:
            hint = close_matches(str(key), fields, quote=True)
            known = ", ".join(sorted(fields)) or "none"
            raise ConfigError(
                f"unknown config key {key!r} for planner {planner!r}{hint}; known keys: {known}"
            )
        try:
            values[key] = _accepts(hints[key], value)
        except TypeError:
            raise ConfigError(
                f"config key {key!r} for planner {planner!r} must be {_type_text(hints[key])}, "
                f"got {value!r}"[:300]
            ) from None
    try:
        return cls(**values)
    except GridbenchError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"planner {planner!r}: {exc}".splitlines()[0][:300]) from None
