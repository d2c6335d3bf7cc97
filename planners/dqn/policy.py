"""How actions are chosen: the epsilon schedule, the greedy rules (argmax q, or argmax q*e for
policy change 1, eq. 13), and policy change 2 (Fig. 4): wandering detection, the greedy-random
policy and the parallel structure's state. Everything works on all K environments at once.
"""

from __future__ import annotations

import numpy as np
import torch

from gridbench.api import MOVES


def epsilon(step: int, pre_train_steps: int, decline_steps: int, start: float, end: float) -> float:
    """Exploration rate at environment step ``step``: 1 during pre-training (every action is
    random), then falling multiplicatively from ``start`` to ``end`` over ``decline_steps``
    (Algorithm 1: "epsilon decreases by a certain percentage"), then ``end``."""
    if step < pre_train_steps:
        return 1.0
    done = min(1.0, (step - pre_train_steps) / max(1, decline_steps))
    return float(max(end, start * (end / start) ** done))


def greedy(q: torch.Tensor, e: torch.Tensor | None = None) -> np.ndarray:
    """argmax_a q(s, a), or argmax_a q(s, a) e(s, a) (eq. 13) when E's output is given."""
    score = q if e is None else q * e
    return score.argmax(dim=1).cpu().numpy()


_DROW = np.array([dr for dr, _ in MOVES])
_DCOL = np.array([dc for _, dc in MOVES])


def towards_goal(
    agents: np.ndarray, goals: np.ndarray, width: int, p_random: float, rng: np.random.Generator
) -> np.ndarray:
    """The greedy-random policy: with probability ``p_random`` a random action, otherwise a move
    that brings the agent closer to the goal ignoring obstacles (uniform among such moves)."""
    count = len(agents)
    rows, cols = np.divmod(agents, width)
    goal_rows, goal_cols = np.divmod(goals, width)
    closer = (
        np.abs(goal_rows[:, None] - (rows[:, None] + _DROW))
        + np.abs(goal_cols[:, None] - (cols[:, None] + _DCOL))
    ) < (np.abs(goal_rows - rows) + np.abs(goal_cols - cols))[:, None]
    # A random choice among the closer moves: the largest of (closer + uniform noise).
    noise = rng.random((count, len(MOVES)))
    toward = np.argmax(closer + noise, axis=1)
    random = rng.integers(len(MOVES), size=count)
    return np.where(rng.random(count) < p_random, random, toward)


def is_wandering(history: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Wandering (A B A B): the last four cells of each row of ``history`` (K, 4), oldest
    first, alternate between two different cells. ``length`` (K,) says how many of the four
    are from the current episode."""
    a, b, c, d = history.T
    return (length >= 4) & (a == c) & (b == d) & (a != b)


class WanderTracker:
    """The last four cells visited and whether the last two moves were greedy, per env.

    Only greedy moves count: a random back-and-forth under epsilon says nothing about the
    network (choice: the paper does not say)."""

    def __init__(self, num_envs: int) -> None:
        self.history = np.zeros((num_envs, 4), dtype=np.int64)
        self.length = np.zeros(num_envs, dtype=np.int64)
        self.greedy = np.zeros((num_envs, 2), dtype=np.bool_)

    def start(self, mask: np.ndarray, agents: np.ndarray) -> None:
        """Episodes starting in ``mask`` at cells ``agents``."""
        self.history[mask, -1] = agents[mask]
        self.length[mask] = 1
        self.greedy[mask] = False

    def push(self, agents: np.ndarray, was_greedy: np.ndarray) -> np.ndarray:
        """Record one move of every env; returns where it is now wandering greedily."""
        self.history[:, :-1] = self.history[:, 1:]
        self.history[:, -1] = agents
        self.length += 1
        self.greedy[:, 0] = self.greedy[:, 1]
        self.greedy[:, 1] = was_greedy
        return is_wandering(self.history, self.length) & self.greedy.all(axis=1)


def structure_ends(
    active: np.ndarray, greedy_now: np.ndarray, wander_actions: np.ndarray, episode_done: np.ndarray
) -> np.ndarray:
    """Where the parallel structure ends: terminal_w (the current weights choose, at either
    wandering state, an action other than the one in the wandering experience) or the
    episode's end (goal, crash or the map's step limit). ``greedy_now`` and
    ``wander_actions`` are (K, 2)."""
    terminal_w = (greedy_now != wander_actions).any(axis=1)
    return active & (terminal_w | episode_done)


class ParallelStructure:
    """Per-env state of policy change 2: whether the structure runs, and the two wandering
    experiences ex_{t-1}, ex_t (agent, action, reward, next agent, terminal) it keeps adding to
    replay while the episode goes on under the greedy-random policy."""

    def __init__(self, num_envs: int) -> None:
        self.active = np.zeros(num_envs, dtype=np.bool_)
        self.agents = np.zeros((num_envs, 2), dtype=np.int64)
        self.actions = np.zeros((num_envs, 2), dtype=np.int64)
        self.rewards = np.zeros((num_envs, 2), dtype=np.float32)
        self.next_agents = np.zeros((num_envs, 2), dtype=np.int64)
        self.terminals = np.zeros((num_envs, 2), dtype=np.bool_)
        self.started = 0

    def start(self, mask: np.ndarray, previous: dict, current: dict) -> None:
        """Start where ``mask``; ``previous`` and ``current`` hold arrays (K,) of ex_{t-1}, ex_t."""
        for slot, ex in enumerate((previous, current)):
            self.agents[mask, slot] = ex["agents"][mask]
            self.actions[mask, slot] = ex["actions"][mask]
            self.rewards[mask, slot] = ex["rewards"][mask]
            self.next_agents[mask, slot] = ex["next_agents"][mask]
            self.terminals[mask, slot] = ex["terminals"][mask]
        self.active |= mask
        self.started += int(mask.sum())

    def state(self) -> dict:
        names = ("active", "agents", "actions", "rewards", "next_agents", "terminals")
        return {**{n: getattr(self, n).copy() for n in names}, "started": self.started}

    def restore(self, state: dict) -> None:
        for name, value in state.items():
            setattr(self, name, value if name == "started" else np.array(value))


@torch.no_grad()
def greedy_rollout(
    q_net: torch.nn.Module,
    e_net: torch.nn.Module | None,
    observation: str,
    grids: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    max_steps: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run the greedy policy (argmax q, or argmax q*e with E) on B scenarios at once, up to
    ``max_steps`` moves each. Returns (reached (B,), crashed (B,), steps (B,), trace), where
    ``trace`` (max_steps + 1, B) holds each episode's cell after every move (it stays put once
    the episode ends). The moves are the MDP's (``gridbench.rl.mdp.GridMDP.step``). Networks must
    be in eval mode."""
    from gridbench.rl.mdp import GridMDP, blocked_cells
    from planners.dqn.networks import e_input, q_input

    count, height, width = grids.shape
    mdp = GridMDP(height, width, max_steps)
    blocked = blocked_cells(grids)
    agents = starts.astype(np.int64).copy()
    goals = goals.astype(np.int64)
    running = np.ones(count, dtype=np.bool_)
    reached = np.zeros(count, dtype=np.bool_)
    crashed = np.zeros(count, dtype=np.bool_)
    steps = np.zeros(count, dtype=np.int64)
    trace = np.empty((max_steps + 1, count), dtype=np.int64)
    trace[0] = agents
    for t in range(max_steps):
        idx = np.flatnonzero(running)
        if idx.size == 0:
            trace[t + 1 :] = agents
            break
        g, a, goal = grids[idx], agents[idx], goals[idx]
        q = q_net(q_input(g, a, goal, observation))
        e = e_net(e_input(g, a, goal)) if e_net is not None else None
        moved = mdp.step(blocked, a, goal, steps[idx], greedy(q, e), rows=idx)
        agents[idx] = moved.next_agents
        steps[idx] = moved.steps
        crashed[idx] = moved.crashed
        reached[idx] = moved.reached
        running[idx] = ~moved.done
        trace[t + 1] = agents
    return reached, crashed, steps, trace
