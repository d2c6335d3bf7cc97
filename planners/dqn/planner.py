"""The four learned planners: a greedy rollout of a trained Q network (argmax q*e for the
models with ``depth``) on the query map, up to the suite's step limit.

``make_dqn``, ``make_p_dqn``, ``make_n_dqn`` and ``make_pn_dqn`` are the registry's factories,
``suite_aware`` (gridbench.api): each finds the checkpoint trained on the suite's distribution
(``checkpoint.find``: model, observation kind and the hash of ``Suite.distribution()``; the
user's own first, then the ones shipped in the package: 5x5 and 8x8 random maps), or takes
``checkpoint=PATH``. Without one it raises ``api.Untrained`` with the ``gridbench train`` command
that makes one. Each declares a rollout, the digest of its weights (part of the run's identity),
their training steps and wall time, and what they were trained on (:func:`trained_on`: the
training suite and the digest of its distribution, as the checkpoint records them). Loading
and warming up happen in the factory; ``plan()`` only runs the rollout; the runner holds every
path to the suite's step limit and validates it.

A rollout succeeds only if it enters the goal without a crash within the step limit; a crash or
the step limit gives ``path=None`` with ``failure`` (and ``info["outcome"]``) saying which.

The four models are the paper's 4-action models: on a suite whose movement model
(``SuiteInfo.moves``) is not ``"4"`` the factories raise ``api.NotApplicable`` saying so
(``moves_refusal``), with or without ``checkpoint=PATH``.

The planners need torch (the ``learn`` extra): it is imported with this module, so without it
the factories cannot even be loaded (ModuleNotFoundError for 'torch') and the registry lists
the four as unavailable instead of building planners that fail on every query.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from gridbench.api import (
    Budget,
    Declaration,
    Declared,
    NotApplicable,
    PlanResult,
    Problem,
    SuiteInfo,
    Untrained,
    parse_config,
    suite_aware,
)
from gridbench.errors import GridbenchError
from gridbench.rl.observations import check_observation
from gridbench.training import file_digest
from planners.dqn import checkpoint
from planners.dqn.config import check_threads

#: Why a rollout returned no path (``info["outcome"]`` -> ``PlanResult.failure``).
FAILURES = {
    "crash": "the rollout moved into an obstacle or off the map",
    "step-limit": "the rollout reached the step limit before the goal",
}


class DQNPlanner:
    """A trained DQN-family policy as a planner."""

    def __init__(self, path: str | Path, model: str | None = None, threads: int = 1) -> None:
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
            return PlanResult(path=None, steps=n, info=info, failure=FAILURES[outcome])
        path = [divmod(int(c), w) for c in trace[: n + 1, 0]]
        return PlanResult(path=path, steps=n, info=info)


@dataclass(frozen=True)
class DQNPlannerConfig:
    """Settings of the four DQN planners (the suite's ``planners: pn-dqn: {...}``)."""

    checkpoint: str | None = None
    """A checkpoint file to use instead of the one trained on the suite's distribution."""
    obs: str = "grid"
    """Observation the network was trained on: ``grid`` (the default) or ``image`` (80x80)."""
    threads: int = 1
    """Torch threads for inference (the runner runs one planner per worker process)."""

    def __post_init__(self) -> None:
        check_observation(self.obs)
        check_threads(self.threads)  # 100000 torch threads segfault the process


def weights_digest(path: Path) -> str:
    """The first 16 hex digits of the checkpoint file's SHA-256."""
    return file_digest(path)


def train_command(model: str, observation: str, suite: SuiteInfo) -> str:
    """The command that trains ``model`` for ``suite``."""
    obs = "" if observation == "grid" else f" --set obs={observation}"
    return f"gridbench train {model} --suite {suite.ref or suite.name}{obs}"


def moves_refusal(model: str, moves: str) -> str:
    """Why ``model`` cannot plan under movement model ``moves`` (anything but ``"4"``)."""
    return f"{model} has 4 actions (the 2019 paper's MDP); this suite's movement model is {moves}"


def _make(model: str, suite: SuiteInfo | None, config: dict) -> Declared:
    cfg = parse_config(DQNPlannerConfig, config, model)
    if suite is not None and suite.moves != "4":
        raise NotApplicable(moves_refusal(model, suite.moves))
    if cfg.checkpoint is None:
        if suite is None:
            raise GridbenchError(
                f"{model} needs a checkpoint: run it on a suite (gridbench run), or pass "
                f"checkpoint=PATH in the suite's planners section"
            )
        distribution = dict(suite.distribution)
        if distribution.get("generator") is None:
            raise Untrained(
                f"{model} trains on generated maps of one size; this suite reads its maps from "
                "files, so no weights can be trained for it (pass checkpoint=PATH to try others)"
            )
        path = checkpoint.find(model, cfg.obs, distribution)
        if path is None:
            where = checkpoint.default_path(model, cfg.obs, distribution)
            raise Untrained(
                f"no {model} weights for this suite's maps (none at {where} or shipped); "
                f"train them with: {train_command(model, cfg.obs, suite)}"
            )
    else:
        path = Path(cfg.checkpoint)
        if not path.is_file():
            raise GridbenchError(f"{model}: checkpoint {path} not found")
    planner = DQNPlanner(path, model=model, threads=cfg.threads)
    if suite is not None and cfg.checkpoint is None:
        # The default path is the distribution's hash; the file must agree with its name.
        if planner.meta.get("distribution_hash") != checkpoint.distribution_hash(
            dict(suite.distribution)
        ):
            raise GridbenchError(f"{path}: trained on another distribution than its name says")
    meta = planner.meta
    declaration = Declaration(
        rollout=True,
        weights=weights_digest(path),
        weights_path=str(path),
        train_steps=int(meta["steps"]) if "steps" in meta else None,
        train_time_s=float(meta["wall_s"]) if "wall_s" in meta else None,
        trained_on=trained_on(meta),
    )
    return Declared(planner, declaration)


def trained_on(meta: dict) -> dict[str, str]:
    """What a checkpoint's ``meta`` says it was trained on (``Declaration.trained_on``): the
    training suite's ``suite`` name and ``suite_hash`` and the ``distribution`` digest (of the
    recorded ``distribution`` where there is one, else its recorded ``distribution_hash``);
    only the facts the file holds, nothing where it records none."""
    out: dict[str, str] = {}
    suite = meta.get("suite")
    if isinstance(suite, dict):
        if isinstance(suite.get("name"), str) and suite["name"]:
            out["suite"] = suite["name"]
        if isinstance(suite.get("hash"), str) and suite["hash"]:
            out["suite_hash"] = suite["hash"]
    elif isinstance(suite, str) and suite:
        out["suite"] = suite
    if isinstance(meta.get("distribution"), dict):
        out["distribution"] = checkpoint.distribution_hash(meta["distribution"])
    elif isinstance(meta.get("distribution_hash"), str) and meta["distribution_hash"]:
        out["distribution"] = meta["distribution_hash"]
    return out


@suite_aware
def make_dqn(suite: SuiteInfo | None, **config: object) -> Declared:
    """DQN (Lv et al. 2019): plain Q network, greedy rollout; shipped weights for 5x5 and 8x8."""
    return _make("dqn", suite, config)


@suite_aware
def make_p_dqn(suite: SuiteInfo | None, **config: object) -> Declared:
    """P-DQN (Lv et al. 2019): plain Q net + 3 policy changes; shipped weights for 5x5 and 8x8."""
    return _make("p-dqn", suite, config)


@suite_aware
def make_n_dqn(suite: SuiteInfo | None, **config: object) -> Declared:
    """N-DQN (Lv et al. 2019): dense Q network of Table 1; shipped weights for 5x5 and 8x8."""
    return _make("n-dqn", suite, config)


@suite_aware
def make_pn_dqn(suite: SuiteInfo | None, **config: object) -> Declared:
    """PN-DQN (Lv et al. 2019): dense Q net + 3 policy changes; shipped weights for 5x5, 8x8."""
    return _make("pn-dqn", suite, config)
