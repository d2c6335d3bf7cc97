"""Replay memory D (capacity N) that stores cell-resolution states.

A transition ex = (s, a, r, s') on an H x W map is kept as the map (H*W bools), the agent's
flat cell before and after, the goal's flat cell, the action, the reward and whether s' is
terminal: 64 + 11 bytes on 8x8 instead of 2 x 4 x 80 x 80 floats. Observation planes (and the
80x80 image, where that network is used) are built only for a sampled mini-batch
(``networks.q_input``). Adding and sampling are whole-batch numpy operations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Batch:
    """Sampled transitions as arrays (B, ...)."""

    grids: np.ndarray
    agents: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_agents: np.ndarray
    goals: np.ndarray
    terminals: np.ndarray


class ReplayBuffer:
    """A ring buffer of ``capacity`` transitions on ``height`` x ``width`` maps."""

    FIELDS = ("grids", "agents", "actions", "rewards", "next_agents", "goals", "terminals")

    def __init__(self, capacity: int, height: int, width: int) -> None:
        self.capacity = int(capacity)
        self.height, self.width = int(height), int(width)
        cell = np.int16 if height * width < 2**15 else np.int32
        self.grids = np.zeros((capacity, height, width), dtype=np.bool_)
        self.agents = np.zeros(capacity, dtype=cell)
        self.actions = np.zeros(capacity, dtype=np.int8)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.next_agents = np.zeros(capacity, dtype=cell)
        self.goals = np.zeros(capacity, dtype=cell)
        self.terminals = np.zeros(capacity, dtype=np.bool_)
        self.position = 0
        self.size = 0
        self.added = 0

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        grids: np.ndarray,
        agents: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_agents: np.ndarray,
        goals: np.ndarray,
        terminals: np.ndarray,
    ) -> None:
        """Append B transitions (arrays with a leading dimension B), overwriting the oldest."""
        count = len(agents)
        if count == 0:
            return
        if count > self.capacity:  # only the newest fit
            keep = slice(count - self.capacity, count)
            grids, agents, actions, rewards = (
                grids[keep],
                agents[keep],
                actions[keep],
                rewards[keep],
            )
            next_agents, goals, terminals = next_agents[keep], goals[keep], terminals[keep]
            count = self.capacity
        index = (self.position + np.arange(count)) % self.capacity
        self.grids[index] = grids
        self.agents[index] = agents
        self.actions[index] = actions
        self.rewards[index] = rewards
        self.next_agents[index] = next_agents
        self.goals[index] = goals
        self.terminals[index] = terminals
        self.position = int((self.position + count) % self.capacity)
        self.size = min(self.size + count, self.capacity)
        self.added += count

    def sample(self, count: int, rng: np.random.Generator) -> Batch:
        """``count`` transitions drawn uniformly with replacement."""
        index = rng.integers(self.size, size=count)
        return Batch(*(getattr(self, name)[index] for name in self.FIELDS))

    def state(self) -> dict[str, np.ndarray | int]:
        """Everything needed to restore the buffer exactly (only the filled part)."""
        out: dict[str, np.ndarray | int] = {
            name: getattr(self, name)[: self.size].copy() for name in self.FIELDS
        }
        out.update(position=self.position, size=self.size, added=self.added)
        return out

    def restore(self, state: dict) -> None:
        size = int(state["size"])
        for name in self.FIELDS:
            getattr(self, name)[:size] = np.asarray(state[name])
        self.position, self.size, self.added = int(state["position"]), size, int(state["added"])
