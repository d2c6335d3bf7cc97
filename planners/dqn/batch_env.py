"""K copies of the paper's MDP stepped together with numpy, for the training loop.

The rules are ``gridbench.env``'s (its ``neighbour_table`` and ``Rewards``): a move into a free
cell goes there, a move into an obstacle or off the grid is a crash (the agent stays, the
episode terminates with r_crash), entering the goal terminates with r_reach, and ``max_steps``
moves without either truncate the episode. Scenarios come from a scenario source (a suite's
distribution) drawn ``pool_size`` at a time with the caller's generator.

This is the trainer's own small engine rather than the gymnasium vector env because the
training loop needs the cell-resolution state (map, agent, goal) of every copy, separates
stepping from resetting (the parallel structure looks at the final state first), and saves its
exact state for resuming.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gridbench.env import Rewards, neighbour_table


@dataclass
class StepResult:
    """What one vector step did, per copy (arrays of shape (K,))."""

    agents: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_agents: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    reached: np.ndarray
    crashed: np.ndarray

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


class BatchEnv:
    """``num_envs`` episodes at once; ``step`` moves all, ``reset(mask)`` starts new ones."""

    def __init__(
        self,
        source,
        num_envs: int,
        rng: np.random.Generator,
        max_steps: int,
        rewards: Rewards | None = None,
        pool_size: int = 1024,
    ) -> None:
        self.source = source
        self.num_envs = int(num_envs)
        self.rng = rng
        self.max_steps = int(max_steps)
        self.rewards = rewards or Rewards()
        self.pool_size = int(pool_size)
        self.height, self.width = int(source.height), int(source.width)
        self.cells = self.height * self.width
        self._neighbours = neighbour_table(self.height, self.width)
        k = self.num_envs
        self.grids = np.zeros((k, self.height, self.width), dtype=np.bool_)
        self.agents = np.zeros(k, dtype=np.int64)
        self.goals = np.zeros(k, dtype=np.int64)
        self.optimal = np.zeros(k, dtype=np.int64)
        self.steps = np.zeros(k, dtype=np.int64)
        self._pool = None
        self._next = 0
        self.reset(np.ones(k, dtype=np.bool_))

    def _take(self, count: int):
        parts = []
        while count > 0:
            if self._pool is None or self._next >= len(self._pool):
                self._pool = self.source.draw(max(self.pool_size, count), self.rng)
                self._next = 0
            stop = min(self._next + count, len(self._pool))
            parts.append(self._pool.select(slice(self._next, stop)))
            count -= stop - self._next
            self._next = stop
        return parts

    def reset(self, mask: np.ndarray) -> None:
        """New scenarios for the copies where ``mask`` is True."""
        index = np.flatnonzero(mask)
        at = 0
        for part in self._take(len(index)):
            where = index[at : at + len(part)]
            self.grids[where] = part.grids
            self.agents[where] = part.starts
            self.goals[where] = part.goals
            self.optimal[where] = part.optimal
            at += len(part)
        self.steps[index] = 0

    def step(self, actions: np.ndarray) -> StepResult:
        """Apply one action per copy. Finished copies keep their final state until ``reset``."""
        k = np.arange(self.num_envs)
        before = self.agents.copy()
        target = self._neighbours[before, actions]
        blocked = np.append(
            self.grids.reshape(self.num_envs, -1), np.ones((self.num_envs, 1), bool), 1
        )
        crashed = blocked[k, target]  # index -1 (off the grid) reads the True appended above
        after = np.where(crashed, before, target)
        reached = ~crashed & (after == self.goals)
        self.agents = after
        self.steps += 1
        terminated = crashed | reached
        truncated = ~terminated & (self.steps >= self.max_steps)
        rewards = np.where(
            reached, self.rewards.reach, np.where(crashed, self.rewards.crash, self.rewards.step)
        ).astype(np.float32)
        return StepResult(before, actions, rewards, after, terminated, truncated, reached, crashed)

    def state(self) -> dict:
        pool = self._pool
        return {
            "grids": self.grids.copy(),
            "agents": self.agents.copy(),
            "goals": self.goals.copy(),
            "optimal": self.optimal.copy(),
            "steps": self.steps.copy(),
            "next": self._next,
            "pool": None
            if pool is None
            else {
                "grids": pool.grids,
                "starts": pool.starts,
                "goals": pool.goals,
                "optimal": pool.optimal,
            },
        }

    def restore(self, state: dict) -> None:
        from gridbench.scenario_source import ScenarioBatch

        for name in ("grids", "agents", "goals", "optimal", "steps"):
            setattr(self, name, np.array(state[name]))
        self._next = int(state["next"])
        pool = state["pool"]
        self._pool = (
            None
            if pool is None
            else ScenarioBatch(
                np.array(pool["grids"]),
                np.array(pool["starts"]),
                np.array(pool["goals"]),
                np.array(pool["optimal"]),
            )
        )
