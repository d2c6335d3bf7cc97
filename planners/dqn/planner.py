"""The four learned planners: a greedy rollout of a trained Q network (argmax q*e for the
models with ``depth``) on the query map, up to the suite's step limit.

``make_dqn``, ``make_p_dqn``, ``make_n_dqn`` and ``make_pn_dqn`` are the registry's factories.
Each finds the checkpoint trained on the suite's distribution (``checkpoint.find``: model,
observation kind and the hash of ``Suite.distribution()``; the user's own first, then the ones
shipped in the package), or takes ``checkpoint=PATH``;
when there is none it raises ``GridbenchError`` naming the ``gridbench train`` command that
makes one. Loading and warming up happen in the factory; ``plan()`` only runs the rollout. The
runner holds the planner to the step limit itself (``step_limited``) and validates the path.

A rollout succeeds only if it enters the goal without a crash within the step limit; a crash or
the step limit gives ``path=None`` with ``info["outcome"]`` saying which.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gridbench.api import Budget, PlanResult, Problem
from gridbench.errors import GridbenchError
from planners.dqn import checkpoint


class DQNPlanner:
    """A trained DQN-family policy as a planner."""

    step_limited = True

    def __init__(self, path: str | Path, model: str | None = None, threads: int = 1) -> None:
        import torch

        from planners.dqn.config import from_dict
        from planners.dqn.networks import ENetwork, q_network

        tensors, meta = checkpoint.load(path)
        if model is not None and meta["model"] != model:
            raise GridbenchError(f"{path}: a {meta['model']} checkpoint, not {model}")
        # Inference per query is tiny, and the runner runs one planner per worker process.
        torch.set_num_threads(max(1, int(threads)))
        self.path = Path(path)
        self.meta = meta
        self.config = from_dict(meta["config"])
        self.observation = meta["observation"]
        self.height, self.width = int(meta["height"]), int(meta["width"])
        self.max_steps = int(meta["max_steps"])
        self.q_net = q_network(self.config.network, self.observation, self.height, self.width)
        self.q_net.load_state_dict(tensors["q"])
        self.q_net.eval()
        self.e_net = None
        if self.config.depth:
            self.e_net = ENetwork()
            self.e_net.load_state_dict(tensors["e"])
            self.e_net.eval()
        warm = np.zeros((1, self.height, self.width), dtype=bool)
        self._rollout(warm, np.array([0]), np.array([self.height * self.width - 1]), 1)

    def _rollout(self, grids, starts, goals, max_steps):
        from planners.dqn.policy import greedy_rollout

        return greedy_rollout(
            self.q_net, self.e_net, self.observation, grids, starts, goals, max_steps
        )

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        grid = np.asarray(problem.grid, dtype=np.bool_)
        if grid.shape != (self.height, self.width):
            raise GridbenchError(
                f"{self.path.name} was trained on {self.height}x{self.width} maps, "
                f"this query is {grid.shape[0]}x{grid.shape[1]}"
            )
        limit = budget.max_steps if budget.max_steps is not None else self.max_steps
        w = self.width
        start = problem.start[0] * w + problem.start[1]
        goal = problem.goal[0] * w + problem.goal[1]
        if start == goal:
            return PlanResult(path=[problem.start], steps=0, info={"outcome": "reach"})
        reached, crashed, steps, trace = self._rollout(
            grid[None].copy(), np.array([start]), np.array([goal]), int(limit)
        )
        n = int(steps[0])
        outcome = "reach" if reached[0] else "crash" if crashed[0] else "step-limit"
        info = {"outcome": outcome, "model": self.meta["model"], "observation": self.observation}
        if not reached[0]:
            return PlanResult(path=None, steps=n, info=info)
        path = [divmod(int(c), w) for c in trace[: n + 1, 0]]
        return PlanResult(path=path, steps=n, info=info)


def _make(
    model: str,
    suite: dict[str, Any] | None,
    checkpoint_path: str | None,
    observation: str,
    threads: int,
) -> DQNPlanner:
    from gridbench.env import check_observation

    check_observation(observation)
    if checkpoint_path is None:
        if suite is None:
            raise GridbenchError(
                f"{model} needs a checkpoint: run it on a suite (gridbench run), or pass "
                f"checkpoint=PATH in the suite's planners section"
            )
        path = checkpoint.find(model, observation, suite)
        if path is None:
            raise GridbenchError(checkpoint.missing_message(model, observation, suite))
    else:
        path = Path(checkpoint_path)
    planner = DQNPlanner(path, model=model, threads=threads)
    if suite is not None and checkpoint_path is None:
        # The default path is the distribution's hash; the file must agree with its name.
        if planner.meta.get("distribution_hash") != checkpoint.distribution_hash(suite):
            raise GridbenchError(f"{path}: trained on another distribution than its name says")
    return planner


def make_dqn(
    suite: dict[str, Any] | None = None,
    checkpoint: str | None = None,
    obs: str = "grid",
    threads: int = 1,
) -> DQNPlanner:
    """DQN (Lv et al. 2019): plain Q network, greedy rollout; needs `gridbench train dqn`."""
    return _make("dqn", suite, checkpoint, obs, threads)


def make_p_dqn(
    suite: dict[str, Any] | None = None,
    checkpoint: str | None = None,
    obs: str = "grid",
    threads: int = 1,
) -> DQNPlanner:
    """P-DQN (Lv et al. 2019): plain Q net + 3 policy changes; needs `gridbench train p-dqn`."""
    return _make("p-dqn", suite, checkpoint, obs, threads)


def make_n_dqn(
    suite: dict[str, Any] | None = None,
    checkpoint: str | None = None,
    obs: str = "grid",
    threads: int = 1,
) -> DQNPlanner:
    """N-DQN (Lv et al. 2019): dense Q network of Table 1; needs `gridbench train n-dqn`."""
    return _make("n-dqn", suite, checkpoint, obs, threads)


def make_pn_dqn(
    suite: dict[str, Any] | None = None,
    checkpoint: str | None = None,
    obs: str = "grid",
    threads: int = 1,
) -> DQNPlanner:
    """PN-DQN (Lv et al. 2019): dense Q net + 3 policy changes; needs `gridbench train pn-dqn`."""
    return _make("pn-dqn", suite, checkpoint, obs, threads)
