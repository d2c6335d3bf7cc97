"""The paper's grid navigation MDP, one step of N episodes at once (numpy).

The MDP is that of Lv et al., "Path Planning via an Improved DQN-based Learning Policy" (IEEE
Access 2019), §III-A and eq. 9, with the choices of gridbench's docs: an H x W map, action ``a``
moves by ``gridbench.moves.STEPS[moves][a]``, and

- a move into a free cell goes there;
- a move into an obstacle or off the grid is a *crash*: the agent stays where it was and the
  episode terminates with ``Rewards.crash``;
- entering the goal terminates with ``Rewards.reach``; any other move earns ``Rewards.step``;
- after ``max_steps`` moves without either, the episode is truncated (not terminated).

The movement model ``moves`` (``gridbench.moves``) says which actions there are: ``"4"`` (the
paper's, the default) has the four actions up, down, left, right (``gridbench.api.MOVES``);
``"octile"`` and ``"moore"`` have eight, the same four and then up-left, up-right, down-left,
down-right. Under ``"octile"`` a diagonal move past a blocked side cell (``(r + dr, c)`` or
``(r, c + dc)``) is illegal, so it is a crash like a move into an obstacle: the agent stays and
the episode terminates with ``Rewards.crash``. Under ``"moore"`` only the target cell matters.
Rewards are per move whatever the move costs: a diagonal earns ``Rewards.step`` too, not
sqrt(2) times it (the step limit also counts moves, not cost).

This module is the only place those rules are written. ``GridMDP.step`` applies them to a batch
of episodes given as arrays (cells are flat indices ``row * width + col``; maps are "blocked"
rows of ``H * W + 1`` bools whose last entry, read by the index -1 of "off the grid", is always
True). ``Episodes`` holds N episodes of one map size, steps them with ``GridMDP.step`` and
restarts finished ones on scenarios drawn from a scenario source; its state can be saved and
restored exactly.

Who uses it: ``gridbench.rl.env.GridNavEnv`` is one ``Episodes`` episode behind gymnasium's
``Env``; ``gridbench.rl.vector_env.GridNavVectorEnv`` is N of them behind ``VectorEnv``
(observations, from ``gridbench.rl.observations``, and autoreset are the wrappers' business);
learners that need the cell-resolution state, stepping apart from resetting, their own generator
and exact resumption (the DQN trainer in ``planners/dqn``) use ``Episodes`` directly; greedy
rollouts call ``GridMDP.step`` on the episodes still running; tabular learners step
``transition_table``. ``make_source`` turns the environments' ``source`` argument into a
scenario source for ``Episodes``.

This module needs numpy only (no gymnasium): a planner may import it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from gridbench import moves as movement
from gridbench.errors import GridbenchError

if TYPE_CHECKING:
    from gridbench.scenarios import ScenarioBatch, ScenarioQueue, ScenarioSource

#: The names of the actions of the 4-connected MDP: action ``a`` moves by
#: ``gridbench.api.MOVES[a]``.
ACTIONS: tuple[str, ...] = ("up", "down", "left", "right")

#: The names of each movement model's actions: action ``a`` moves by
#: ``gridbench.moves.STEPS[moves][a]``.
ACTION_NAMES: dict[str, tuple[str, ...]] = {
    "4": ACTIONS,
    "octile": (*ACTIONS, "up-left", "up-right", "down-left", "down-right"),
    "moore": (*ACTIONS, "up-left", "up-right", "down-left", "down-right"),
}


def check_action(action: object, moves: str = "4") -> int:
    """``action`` as an int in 0..3 (0..7 for the 8-connected models); ValueError otherwise."""
    names = ACTION_NAMES[moves]
    last = len(names) - 1
    if isinstance(action, np.ndarray) and action.shape == ():
        action = action.item()
    if isinstance(action, bool | np.bool_) or not isinstance(action, int | np.integer):
        raise ValueError(
            f"action must be an integer in 0..{last} ({', '.join(names)}), "
            f"got {type(action).__name__} {action!r}"
        )
    if not 0 <= action < len(names):
        raise ValueError(f"action must be in 0..{last} ({', '.join(names)}), got {action}")
    return int(action)


@dataclass(frozen=True)
class Rewards:
    """Reward values (the paper's eq. 9 with our choice r_reach = +1, r_crash = -1)."""

    reach: float = 1.0
    """Entering the goal (terminates)."""
    crash: float = -1.0
    """Moving into an obstacle or off the grid (terminates; the agent does not move)."""
    step: float = 0.0
    """Every other move, including one that ends the episode by the step limit."""

    @classmethod
    def of(cls, value: Rewards | Mapping[str, float] | None) -> Rewards:
        """``value`` as Rewards: None gives the defaults, a mapping overrides some of them."""
        if value is None:
            return cls()
        if isinstance(value, Rewards):
            return value
        if not isinstance(value, Mapping):
            raise GridbenchError(f"rewards must be a Rewards or a mapping, got {value!r}")
        known = [f.name for f in fields(cls)]
        for key, number in value.items():
            if key not in known:
                raise GridbenchError(f"unknown reward {key!r}; known: {', '.join(known)}")
            if isinstance(number, bool) or not isinstance(number, int | float | np.number):
                raise GridbenchError(f"reward {key!r} must be a number, got {number!r}")
        return cls(**{key: float(number) for key, number in value.items()})


def neighbour_table(height: int, width: int, moves: str = "4") -> np.ndarray:
    """(H*W, A) int64: the flat cell that action ``a`` leads to from each cell, -1 off the grid
    (A = 4 for ``"4"``, 8 for ``"octile"`` and ``"moore"``; actions in ``STEPS[moves]`` order).
    The corner rule is not in it: see ``side_tables``."""
    steps = movement.STEPS[movement.check(moves)]
    rows, cols = np.divmod(np.arange(height * width), width)
    table = np.empty((height * width, len(steps)), dtype=np.int64)
    for action, (dr, dc) in enumerate(steps):
        r, c = rows + dr, cols + dc
        inside = (r >= 0) & (r < height) & (c >= 0) & (c < width)
        table[:, action] = np.where(inside, r * width + c, -1)
    return table


def side_tables(height: int, width: int, moves: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The two side cells of every move from every cell, for a model without corner cutting:
    two (H*W, A) int64 arrays, ``(r + dr, c)`` and ``(r, c + dc)`` (-1 off the grid). For an
    axis move they are the target and the cell itself, so they add nothing to its legality.
    None for models where side cells do not matter (``"4"``, and ``"moore"``: it cuts
    corners)."""
    moves = movement.check(moves)
    if moves == "4" or movement.CORNER_CUTTING[moves]:
        return None
    steps = movement.STEPS[moves]
    rows, cols = np.divmod(np.arange(height * width), width)
    vertical = np.empty((height * width, len(steps)), dtype=np.int64)
    horizontal = np.empty_like(vertical)
    for action, (dr, dc) in enumerate(steps):
        r, c = rows + dr, cols + dc
        vertical[:, action] = np.where((r >= 0) & (r < height), r * width + cols, -1)
        horizontal[:, action] = np.where((c >= 0) & (c < width), rows * width + c, -1)
    return vertical, horizontal


def blocked_cells(grids: np.ndarray) -> np.ndarray:
    """(N, H*W + 1) bool: the maps (N, H, W) flattened, each with an always-blocked last entry
    (the cell that index -1, "off the grid", reads)."""
    grids = np.asarray(grids, dtype=np.bool_)
    count = grids.shape[0]
    blocked = np.ones((count, grids.shape[1] * grids.shape[2] + 1), dtype=np.bool_)
    blocked[:, :-1] = grids.reshape(count, -1)
    return blocked


def transition_table(grid: np.ndarray, moves: str = "4") -> np.ndarray:
    """(H*W, A) int64: where action ``a`` takes the agent from each cell; -1 means a crash
    (into an obstacle, off the grid, or, under ``"octile"``, past a blocked side cell).

    The deterministic dynamics of the MDP on one map, for learners that step it many times.
    """
    grid = np.asarray(grid, dtype=np.bool_)
    height, width = grid.shape
    table = neighbour_table(height, width, moves)
    blocked = blocked_cells(grid[None])[0]
    crash = blocked[table]
    sides = side_tables(height, width, moves)
    if sides is not None:
        crash |= blocked[sides[0]] | blocked[sides[1]]
    return np.where(crash, -1, table)


@dataclass
class Transition:
    """What one step did to B episodes (arrays of shape (B,))."""

    agents: np.ndarray
    """Cells before the move (the array that was given)."""
    next_agents: np.ndarray
    """Cells after it: the target cell, or the same cell after a crash."""
    steps: np.ndarray
    """Moves made, this one included."""
    rewards: np.ndarray
    """float64: ``Rewards.reach``, ``.crash`` or ``.step``."""
    terminated: np.ndarray
    """Reached the goal or crashed."""
    truncated: np.ndarray
    """Neither, and ``steps`` reached the step limit."""
    reached: np.ndarray
    crashed: np.ndarray

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


class GridMDP:
    """The rules on ``height`` x ``width`` maps with step limit ``max_steps``, ``rewards`` and
    movement model ``moves`` (``actions`` actions: 4, or 8 for ``"octile"`` and ``"moore"``)."""

    def __init__(
        self,
        height: int,
        width: int,
        max_steps: int,
        rewards: Rewards | Mapping[str, float] | None = None,
        moves: str = "4",
    ) -> None:
        self.height, self.width = int(height), int(width)
        self.cells = self.height * self.width
        self.max_steps = int(max_steps)
        self.rewards = Rewards.of(rewards)
        self.moves = movement.check(moves)
        self.actions = len(movement.STEPS[self.moves])
        # Flat, so that a move is one 1-D gather: cell * actions + action.
        self._neighbours = neighbour_table(self.height, self.width, self.moves).ravel()
        sides = side_tables(self.height, self.width, self.moves)
        self._sides = None if sides is None else (sides[0].ravel(), sides[1].ravel())
        # Indexed by crashed + 2 * reached (never both).
        self._reward_of = np.array(
            [self.rewards.step, self.rewards.crash, self.rewards.reach], dtype=np.float64
        )

    def step(
        self,
        blocked: np.ndarray,
        agents: np.ndarray,
        goals: np.ndarray,
        steps: np.ndarray,
        actions: np.ndarray,
        rows: np.ndarray | None = None,
    ) -> Transition:
        """Move B agents once. ``blocked`` holds the maps (see ``blocked_cells``); episode ``i``
        is on map ``rows[i]`` (default: map ``i``); ``agents``, ``goals`` are flat cells,
        ``steps`` the moves made so far and ``actions`` ints in 0..actions-1, all (B,). Nothing
        given is changed: the caller writes back ``next_agents`` and ``steps``."""
        if rows is None:
            rows = np.arange(len(agents))
        index = agents * self.actions + actions
        target = self._neighbours[index]
        crashed = blocked[rows, target]
        if self._sides is not None:  # no corner cutting: a blocked side cell is a crash too
            crashed |= blocked[rows, self._sides[0][index]] | blocked[rows, self._sides[1][index]]
        reached = ~crashed & (target == goals)
        next_agents = np.where(crashed, agents, target)
        steps = steps + 1
        terminated = crashed | reached
        truncated = ~terminated & (steps >= self.max_steps)
        rewards = self._reward_of[crashed + 2 * reached]
        return Transition(
            agents, next_agents, steps, rewards, terminated, truncated, reached, crashed
        )


class Episodes:
    """``num_envs`` episodes on maps of one size, stepped together with ``GridMDP.step``.

    Scenarios come from ``source`` (a ``gridbench.scenarios`` source: ``draw(count, rng)``
    and ``height``, ``width``, ``max_steps``), drawn ``batch_size`` at a time with the generator
    given to ``seed`` (a ``ScenarioQueue``). ``step`` moves every episode, finished or not;
    finished ones keep their final state until ``reset`` gives them new scenarios, so a caller
    can look at the final state first. ``prepare`` is applied to every batch of scenarios as it
    is drawn (the vector env renders its observation planes there); ``reset`` returns the
    scenarios it handed out, prepared.

    ``moves`` is the movement model of the MDP (``GridMDP``); the source must draw under it
    (its ``moves``, ``"4"`` if it does not say; GridbenchError otherwise), so that a scenario's
    ``optimal`` is its optimal cost under the model: the BFS shortest-path length (int64) for
    ``"4"``, a float64 cost for ``"octile"`` and ``"moore"``.

    The state is public arrays, owned by this object and changed in place: ``blocked``
    (N, H*W + 1), ``agents``, ``goals``, ``optimal`` (the optimum above), ``steps`` (moves
    made), all (N,); ``grids`` is a (N, H, W) view of the maps.
    """

    def __init__(
        self,
        source: ScenarioSource,
        num_envs: int,
        rng: np.random.Generator | None = None,
        *,
        max_steps: int | None = None,
        rewards: Rewards | Mapping[str, float] | None = None,
        batch_size: int = 1024,
        prepare: Callable[[ScenarioBatch], ScenarioBatch] | None = None,
        moves: str = "4",
    ) -> None:
        self.source = source
        self.num_envs = int(num_envs)
        self.height, self.width = int(source.height), int(source.width)
        limit = source.max_steps if max_steps is None else max_steps
        self.mdp = GridMDP(self.height, self.width, int(limit), rewards, moves)
        self.max_steps = self.mdp.max_steps
        self.moves = self.mdp.moves
        drawn_under = source.moves
        if drawn_under != self.moves:
            raise GridbenchError(
                f"the scenario source draws under movement model {drawn_under}; these "
                f"episodes are under {self.moves}"
            )
        self.batch_size = batch_size  # checked by the queue
        self.prepare = prepare
        n = self.num_envs
        self.blocked = np.ones((n, self.mdp.cells + 1), dtype=np.bool_)
        self.agents = np.zeros(n, dtype=np.int64)
        self.goals = np.zeros(n, dtype=np.int64)
        self.optimal = np.zeros(n, dtype=np.int64 if self.moves == "4" else np.float64)
        self.steps = np.zeros(n, dtype=np.int64)
        self._rows = np.arange(n)
        self.queue: ScenarioQueue | None = None
        if rng is not None:
            self.seed(rng)

    @property
    def grids(self) -> np.ndarray:
        """The maps, (N, H, W) bool (a view: do not write to it)."""
        return self.blocked[:, :-1].reshape(self.num_envs, self.height, self.width)

    def seed(self, rng: np.random.Generator) -> None:
        """Draw the scenarios of every later ``reset`` with ``rng`` (a fresh queue)."""
        from gridbench.scenarios import ScenarioQueue

        self.queue = ScenarioQueue(self.source, rng, self.batch_size, prepare=self.prepare)

    def start(self, which: np.ndarray, batch: ScenarioBatch) -> None:
        """Start episodes ``which`` (indices) on the scenarios of ``batch`` (one each)."""
        self.blocked[which, :-1] = batch.grids.reshape(len(batch), self.mdp.cells)
        self.agents[which] = batch.starts
        self.goals[which] = batch.goals
        self.optimal[which] = batch.optimal
        self.steps[which] = 0

    def reset(self, which: np.ndarray | None = None) -> ScenarioBatch | None:
        """New scenarios from the queue for episodes ``which`` (indices, or a bool mask of
        shape (N,); None: all). Returns the scenarios, or None when ``which`` is empty."""
        if self.queue is None:
            raise GridbenchError("Episodes.reset before seed(): no generator to draw with")
        if which is None:
            which = np.arange(self.num_envs)
        which = np.asarray(which)
        if which.dtype == np.bool_:
            which = np.flatnonzero(which)
        if which.size == 0:
            return None
        batch = self.queue.take(which.size)
        self.start(which, batch)
        return batch

    def step(self, actions: np.ndarray) -> Transition:
        """Move every episode by its action (ints in 0..actions-1, shape (N,), not checked
        here)."""
        t = self.mdp.step(
            self.blocked, self.agents.copy(), self.goals, self.steps, actions, self._rows
        )
        self.agents[:] = t.next_agents
        self.steps[:] = t.steps
        return t

    # -- exact save and restore (resumable training) -------------------------------------------

    def state(self) -> dict[str, Any]:
        """Everything ``restore`` needs to go on exactly (numpy arrays, ints, None); the
        generator's own state is the caller's to save."""
        queue = self.queue
        # ScenarioQueue has no public state: its current batch and position are read here.
        batch = None if queue is None else queue._batch
        return {
            "grids": self.grids.copy(),
            "agents": self.agents.copy(),
            "goals": self.goals.copy(),
            "optimal": self.optimal.copy(),
            "steps": self.steps.copy(),
            "next": 0 if queue is None else queue._next,
            "pool": None
            if batch is None
            else {
                "grids": batch.grids,
                "starts": batch.starts,
                "goals": batch.goals,
                "optimal": batch.optimal,
            },
        }

    def restore(self, state: Mapping[str, Any]) -> None:
        """Go back to a ``state()`` (``seed`` first, with the generator in its saved state)."""
        from gridbench.scenarios import ScenarioBatch

        if self.queue is None:
            raise GridbenchError("Episodes.restore before seed(): no queue to restore")
        grids = np.asarray(state["grids"], dtype=np.bool_)
        self.blocked[:, :-1] = grids.reshape(self.num_envs, self.mdp.cells)
        for name in ("agents", "goals", "optimal", "steps"):
            getattr(self, name)[:] = np.asarray(state[name])
        pool = state["pool"]
        batch = None
        if pool is not None:
            names = ("grids", "starts", "goals", "optimal")
            batch = ScenarioBatch(*(np.array(pool[name]) for name in names))
            if self.prepare is not None:
                batch = self.prepare(batch)
        self.queue._batch = batch
        self.queue._next = int(state["next"])


def make_source(
    source: Any,
    max_steps: int | None,
    distribution: Mapping[str, Any],
    moves: str | None = None,
) -> tuple[ScenarioSource, str]:
    """The scenario source of an environment (``gridbench.rl.env.GridNavEnv``'s ``source``)
    and its movement model: ``moves`` if given, else the source's (a suite's ``moves``, that of the
    ``Scenario`` or ``Problem`` objects given when they agree, a scenario source's ``moves``),
    else ``"4"``. Sources made here draw under that model (distance limits, optimum); a
    ``ScenarioSource`` handed in must already draw under it."""
    known = {"generator", "params", "size", "min_distance", "max_distance"}
    unknown = sorted(set(distribution) - known)
    if unknown:
        raise GridbenchError(
            f"unknown environment argument {unknown[0]!r}; the scenario distribution takes "
            f"{', '.join(sorted(known))}"
        )
    from pathlib import Path

    from gridbench.api import Problem
    from gridbench.scenarios import DistributionSource, FixedSource, Scenario, as_source
    from gridbench.suite import Suite, load_suite

    if isinstance(source, str | Path):
        source = load_suite(source)
    given = None if moves is None else movement.check(moves, "moves")
    if isinstance(source, Suite):
        if distribution:
            raise GridbenchError(
                f"{', '.join(sorted(distribution))} cannot be given together with a source "
                "(a suite): the source already says where scenarios come from"
            )
        moves = given or source.moves
        if source.moves != moves:
            source = source.with_moves(moves)
        source = DistributionSource.from_suite(source)
    elif isinstance(source, Scenario | Problem | Mapping | list | tuple):
        items = source if isinstance(source, list | tuple) else [source]
        models = {item.moves for item in items if isinstance(item, Scenario | Problem)}
        if given is None and len(models) > 1:
            raise GridbenchError(
                f"the scenarios have different movement models ({', '.join(sorted(models))}); "
                "pass moves= to say which one the environment uses"
            )
        moves = given or (models.pop() if models else movement.DEFAULT)
        source = FixedSource(source, moves=moves)
    elif source is not None:
        declared = source.moves
        moves = given or declared
        if declared != moves:
            raise GridbenchError(
                f"the scenario source draws under movement model {declared}, not {moves}: "
                "make it with that model, or leave moves= out"
            )
    else:
        moves = given or movement.DEFAULT
    distribution = dict(distribution)
    if source is None:
        distribution["moves"] = moves
        if "max_distance" not in distribution:
            # Every episode of the default distribution can be solved within the step limit.
            distribution["max_distance"] = as_source(None, max_steps, **distribution).max_steps
    return as_source(source, max_steps=max_steps, **distribution), moves
