"""Tabular Q-learning, trained from scratch on each query's map: the simplest learned planner.

It knows nothing in advance. For each query it learns on that map with the MDP of
``gridbench.rl.mdp`` (state = the agent's cell; the map, start and goal stay fixed; a crash into an
obstacle or off the grid ends an episode with -1, entering the goal with +1, the step limit
truncates), every episode from the query's start, within a budget of episodes
(``budget.train_episodes`` from the suite) and of time (``time_fraction`` of
``budget.time_s``). Then it follows its greedy policy from the start for at most the step limit
(``budget.max_steps``); the path is returned only when that rollout reaches the goal. Its
planning time, measured by the runner, includes the learning. It declares no
``trained_on`` (``gridbench.api.Declaration``): it loads no weights, and what it learns on a
query's map it learns from that map alone and forgets after the query, so it has no training
distribution that a suite could be off (the leaderboard shows no "trained on" for it).

The update is Watkins' Q-learning, ``Q(s, a) += alpha * (y - Q(s, a))`` with
``y = r`` when the move terminates (reach or crash) and ``y = r + gamma * max_a' Q(s', a')``
otherwise, also on the move that hits the step limit (a time limit is not a terminal state).
Exploration is epsilon-greedy (greedy ties broken at random) from optimistic initial values:
every untried action looks as good as reaching the goal, so the agent tries each once instead of
wandering, which is what lets it find distant goals within the paper's step limits.

Movement models: it plans under ``problem.moves`` (``gridbench.moves``), with the actions and
the corner rule of ``gridbench.rl.mdp`` (4 actions for ``"4"``; 8 for ``"octile"`` and
``"moore"``, and under ``"octile"`` a diagonal past a blocked side cell is a crash), so its
path is legal under the model. Under ``"4"`` and ``"moore"`` every move costs 1 and the update
is the one above. Under ``"octile"`` a diagonal costs sqrt(2), and a discount per move would
make the greedy policy take the fewest moves, not the least cost (two diagonals cost more than
two axis moves that end in the same row). So a move of cost ``c`` counts as ``c`` time units
(a semi-MDP discount): ``y = r + gamma**c * max_a' Q(s', a')``, and a move of cost ``c`` into
the goal earns ``gamma**(c - 1) * r_reach``. Following a path of cost ``C`` to the goal is then
worth ``gamma**(C - 1) * r_reach``, largest for the least-cost path. (The step reward stays per
move, as in the environment; with the default 0 it does not matter.) For cost-1 moves the
factors are exactly ``gamma`` and 1: the 4-connected learner is unchanged.

The learning loop is compiled (numba) and draws its randomness from the query's generator in
chunks of ``CHUNK_STEPS`` uniforms; the time budget is checked between chunks. Counters:
``expansions`` and ``info["updates"]`` are Q updates (one per training move),
``info["episodes"]`` the episodes run, ``steps`` the moves of the greedy rollout.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from gridbench import api
from gridbench import moves as movement
from gridbench.api import Budget, Cell, PlanResult, Problem
from gridbench.rl.mdp import Rewards, transition_table

#: Uniforms drawn (and training moves made at most) per call of the compiled loop.
CHUNK_STEPS = 8192


@dataclass(frozen=True)
class QLearningConfig:
    """Settings of the Q-learning planner (the suite's ``planners: qlearning: {...}``).

    The defaults solve all 2000 scenarios of ``suites/random_8x8.yaml`` with its budget (2000
    episodes, 25 steps) at accuracy 1.000, and all of ``suites/random_5x5.yaml`` (1000
    episodes, 15 steps). With zero initial values instead, 97% of the 8x8 queries succeed: the
    rest never met the goal while exploring. alpha = 1 and gamma = 0.99 do as well as the
    defaults.
    """

    alpha: float = 0.5
    """Learning rate. Transitions are deterministic, so any value in (0, 1] converges."""
    gamma: float = 0.9
    """Discount, the paper's 0.9: with it, shorter paths to the goal have larger values."""
    epsilon_start: float = 1.0
    """Exploration rate of the first episode."""
    epsilon_end: float = 0.05
    """Exploration rate once the decay is over."""
    epsilon_decay: float = 0.5
    """Fraction of the episodes over which epsilon falls linearly from start to end."""
    q_init: float = 1.0
    """Initial value of every Q(s, a): optimistic (the reach reward), so untried moves get tried."""
    episodes: int | None = None
    """Training episodes per query; None: the suite's budget.train_episodes, else 2000."""
    time_fraction: float = 0.5
    """Stop learning after this fraction of budget.time_s (the rest is for the rollout)."""
    rewards: Mapping[str, float] | None = None
    """Reward values (reach, crash, step), as gridbench.rl.mdp.Rewards; None: +1, -1, 0."""

    def __post_init__(self) -> None:
        _check(self)


DEFAULT_EPISODES = 2000

_FLOATS = {
    "alpha": (0.0, 1.0, False),  # (low, high, low allowed)
    "gamma": (0.0, 1.0, True),
    "epsilon_start": (0.0, 1.0, True),
    "epsilon_end": (0.0, 1.0, True),
    "epsilon_decay": (0.0, 1.0, True),
    "time_fraction": (0.0, 1.0, False),
}


def _check(cfg: QLearningConfig) -> None:
    """The ranges of QLearningConfig's values (ValueError names the key)."""
    for key, (low, high, low_ok) in _FLOATS.items():
        value = getattr(cfg, key)
        if not (low <= value <= high) or (value == low and not low_ok):
            interval = f"{'[' if low_ok else '('}{low}, {high}]"
            raise ValueError(
                f"config key {key!r} for planner 'qlearning' must be a number in {interval}, "
                f"got {value!r}"
            )
    if cfg.episodes is not None and cfg.episodes < 1:
        raise ValueError(
            f"config key 'episodes' for planner 'qlearning' must be an integer >= 1 or null, "
            f"got {cfg.episodes!r}"
        )
    Rewards.of(cfg.rewards)  # checks the reward names and values


def parse_config(config: Mapping[str, Any]) -> QLearningConfig:
    """Check ``config`` against QLearningConfig; ConfigError names any key or value at fault."""
    return api.parse_config(QLearningConfig, config, "qlearning")


@numba.njit(cache=True, nogil=True)
def _learn(
    table: np.ndarray,
    q: np.ndarray,
    start: int,
    goal: int,
    episodes: int,
    max_steps: int,
    alpha: float,
    discounts: np.ndarray,
    reach_weights: np.ndarray,
    eps_start: float,
    eps_end: float,
    decay_episodes: float,
    rewards: np.ndarray,
    uniforms: np.ndarray,
    progress: np.ndarray,
) -> None:
    """Q-learning moves until ``uniforms`` (one per move) or the episodes run out.

    ``progress`` = [episode, state, step in episode, updates] carries the loop between calls.
    ``rewards`` = [reach, crash, step]; per action ``a`` (A = ``table.shape[1]`` of them),
    ``discounts[a]`` = gamma ** cost and ``reach_weights[a]`` = gamma ** (cost - 1). Each
    uniform ``x`` both decides and picks: ``x < eps`` explores with action ``floor(A x / eps)``;
    otherwise ``(x - eps) / (1 - eps)`` picks one of the greedy actions uniformly.
    """
    actions = table.shape[1]
    episode, state, step, updates = progress[0], progress[1], progress[2], progress[3]
    used = 0
    while episode < episodes and used < uniforms.shape[0]:
        fraction = min(1.0, episode / decay_episodes) if decay_episodes > 0 else 1.0
        eps = eps_start + (eps_end - eps_start) * fraction
        x = uniforms[used]
        used += 1
        action = 0
        if x < eps:
            action = min(int(x / eps * actions), actions - 1)
        else:
            best = q[state, 0]
            for b in range(1, actions):
                best = max(best, q[state, b])
            ties = 0
            for b in range(actions):
                if q[state, b] == best:
                    ties += 1
            pick = min(int((x - eps) / (1.0 - eps) * ties), ties - 1)
            for b in range(actions):
                if q[state, b] == best:
                    if pick == 0:
                        action = b
                        break
                    pick -= 1
        nxt = table[state, action]
        if nxt < 0:
            target = rewards[1]
        elif nxt == goal:
            target = rewards[0] * reach_weights[action]
        else:
            best = q[nxt, 0]
            for b in range(1, actions):
                best = max(best, q[nxt, b])
            target = rewards[2] + discounts[action] * best
        q[state, action] += alpha * (target - q[state, action])
        updates += 1
        step += 1
        if nxt < 0 or nxt == goal or step >= max_steps:
            episode += 1
            state = start
            step = 0
        else:
            state = nxt
    progress[0], progress[1], progress[2], progress[3] = episode, state, step, updates


def greedy_path(
    table: np.ndarray, q: np.ndarray, start: int, goal: int, max_steps: int
) -> list[int]:
    """Flat cells of the greedy rollout from ``start``: it stops at the goal, at a crash (the
    crash is not part of the path), at a cell seen before (a loop never ends) or after
    ``max_steps`` moves."""
    greedy = q.argmax(axis=1)
    path = [start]
    seen = {start}
    state = start
    for _ in range(max_steps):
        nxt = int(table[state, greedy[state]])
        if nxt < 0 or nxt in seen:
            break
        path.append(nxt)
        if nxt == goal:
            break
        seen.add(nxt)
        state = nxt
    return path


class QLearning:
    """Tabular Q-learning on the query map, then its greedy policy up to the step limit."""

    #: The runner enforces budget.max_steps on the returned path.

    def __init__(self, config: QLearningConfig | None = None) -> None:
        self.config = config or QLearningConfig()
        r = Rewards.of(self.config.rewards)
        self._rewards = np.array([r.reach, r.crash, r.step], dtype=np.float64)

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        t0 = time.perf_counter()
        cfg = self.config
        grid = np.ascontiguousarray(problem.grid, dtype=np.bool_)
        height, width = grid.shape
        for name, (r, c) in (("start", problem.start), ("goal", problem.goal)):
            if not (0 <= r < height and 0 <= c < width):
                raise ValueError(f"{name} {(r, c)} is outside the {height}x{width} grid")
        start = problem.start[0] * width + problem.start[1]
        goal = problem.goal[0] * width + problem.goal[1]
        # Without a step limit, height * width moves: no simple path is longer.
        max_steps = budget.max_steps or height * width
        episodes = cfg.episodes or budget.train_episodes or DEFAULT_EPISODES
        deadline = t0 + cfg.time_fraction * budget.time_s
        table = transition_table(grid, problem.moves)
        costs = np.array(movement.COSTS[problem.moves])
        # Exactly gamma and 1 for cost-1 moves (pow is not trusted to be exact there).
        discounts = np.where(costs == 1.0, cfg.gamma, cfg.gamma**costs)
        reach_weights = np.where(costs == 1.0, 1.0, cfg.gamma ** (costs - 1.0))
        q = np.full((height * width, len(costs)), cfg.q_init, dtype=np.float64)
        progress = np.array([0, start, 0, 0], dtype=np.int64)
        stopped = "episodes"
        if start != goal:
            while progress[0] < episodes:
                if time.perf_counter() > deadline:
                    stopped = "time"
                    break
                _learn(
                    table,
                    q,
                    start,
                    goal,
                    episodes,
                    max_steps,
                    cfg.alpha,
                    discounts,
                    reach_weights,
                    cfg.epsilon_start,
                    cfg.epsilon_end,
                    cfg.epsilon_decay * episodes,
                    self._rewards,
                    rng.random(CHUNK_STEPS),
                    progress,
                )
        learned_s = time.perf_counter() - t0
        flat = greedy_path(table, q, start, goal, max_steps)
        cells: list[Cell] = [divmod(int(cell), width) for cell in flat]
        reached = flat[-1] == goal
        info = {
            "episodes": int(progress[0]),
            "updates": int(progress[3]),
            # The leaderboard's training columns: learning is part of this planner's query.
            "train_steps": int(progress[3]),
            "train_time_s": learned_s,
            "stopped": stopped,
            "reached": bool(reached),
        }
        return PlanResult(
            path=cells if reached else None,
            expansions=int(progress[3]),
            steps=len(flat) - 1,
            info=info,
            failure="" if reached else "the learned greedy policy does not reach the goal",
        )


def make(**config: Any) -> api.Declared:
    """Tabular Q-learning trained on each query map (episode and time budget from the suite)."""
    planner = QLearning(parse_config(config))
    # Compile (or load from numba's cache) now, so the first query's time does not include it.
    tiny = Problem(np.zeros((1, 2), dtype=np.bool_), (0, 0), (0, 1))
    planner.plan(tiny, Budget(time_s=60.0, max_steps=2, train_episodes=1), np.random.default_rng(0))
    return api.Declared(planner, api.Declaration(rollout=True))
