"""Training-environment speed: the vector env, scenario draws, image planes, and Q-learning.

The issue's bars (measured with a random policy, so an episode ends every few steps and resets
are part of what is timed): ``GridNavVectorEnv`` with 256 environments on the paper's 8x8
distribution at >= 2 M env-steps/s with grid observations and >= 100 k with image observations.
``extra_info`` carries ``env_steps_per_s`` (or ``scenarios_per_s``, ``states_per_s``); every
benchmark checks what it timed. Each group times the same work per round in every entry:
``env-8x8-per-5120-env-steps`` (the vector env under both observations, 20 steps of 256, and the
single env, 5120 steps), ``env-8x8-draw-4096-scenarios`` (one batched draw against 4096 draws of
one), ``env-8x8-image-planes-per-batch-of-32`` (numpy against torch) and
``env-8x8-plan-all-50-queries`` (Q-learning against A*). Run with
``pytest tests/benchmarks/test_bench_env.py --benchmark-only``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gridbench.api import Budget
from gridbench.registry import make
from gridbench.rl.env import GridNavEnv
from gridbench.rl.observations import grid_planes_batch, grid_to_image_planes
from gridbench.rl.vector_env import GridNavVectorEnv
from gridbench.scenarios import DistributionSource
from gridbench.suite import load_suite

SUITE_8 = Path(__file__).resolve().parents[2] / "suites" / "random_8x8.yaml"
NUM_ENVS = 256
GROUP = "env-8x8"
#: Environment steps per round of every stepping benchmark (one group, the same work in each).
ENV_STEPS = 5120


def _throughput(benchmark: Any, key: str, count: int) -> None:
    if benchmark.stats:
        benchmark.extra_info[key] = count / benchmark.stats.stats.mean


@pytest.mark.parametrize("observation", ["grid", "image"])
def test_vector_env_step(benchmark: Any, observation: str) -> None:
    steps = ENV_STEPS // NUM_ENVS
    envs = GridNavVectorEnv(NUM_ENVS, observation=observation)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(20):  # past the start, where every environment is fresh
        envs.step(rng.integers(0, 4, size=NUM_ENVS))

    def setup() -> tuple[tuple[np.ndarray], dict[str, Any]]:
        return (rng.integers(0, 4, size=(steps, NUM_ENVS)),), {}

    def run(actions: np.ndarray) -> tuple[np.ndarray, int, int, float]:
        ended = reached = 0
        total = 0.0
        for row in actions:
            obs, rewards, terminated, truncated, info = envs.step(row)
            ended += int((terminated | truncated).sum())
            reached += int(info["reached"].sum())
            total += float(rewards.sum())
        return obs, ended, reached, total

    benchmark.group = f"{GROUP}-per-{ENV_STEPS}-env-steps"
    obs, ended, reached, total = benchmark.pedantic(
        run, setup=setup, rounds=100 if observation == "grid" else 10, warmup_rounds=2
    )
    assert obs.shape == (NUM_ENVS, *envs.single_observation_space.shape)
    np.testing.assert_array_equal(obs.sum(axis=1), 1.0)
    # A random policy crashes often and reaches the goal now and then.
    assert ended > steps * NUM_ENVS // 20 and reached > 0
    benchmark.extra_info.update(num_envs=NUM_ENVS, observation=observation, ended=ended)
    _throughput(benchmark, "env_steps_per_s", steps * NUM_ENVS)


def test_single_env_step(benchmark: Any) -> None:
    env = GridNavEnv()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    steps = ENV_STEPS

    def setup() -> tuple[tuple[np.ndarray], dict[str, Any]]:
        return (rng.integers(0, 4, size=steps),), {}

    def run(actions: np.ndarray) -> int:
        episodes = 0
        for action in actions:
            _, _, terminated, truncated, _ = env.step(int(action))
            if terminated or truncated:
                env.reset()
                episodes += 1
        return episodes

    benchmark.group = f"{GROUP}-per-{ENV_STEPS}-env-steps"
    episodes = benchmark.pedantic(run, setup=setup, rounds=10, warmup_rounds=1)
    assert episodes > steps // 20
    _throughput(benchmark, "env_steps_per_s", steps)


SCENARIOS = 4096


def test_scenario_draws(benchmark: Any) -> None:
    """4096 scenarios in one ``draw`` call (the vectorised path)."""
    source = DistributionSource(size=8, max_distance=25)
    rng = np.random.default_rng(0)
    benchmark.group = f"{GROUP}-draw-{SCENARIOS}-scenarios"
    batch = benchmark.pedantic(source.draw, args=(SCENARIOS, rng), rounds=20, warmup_rounds=2)
    assert len(batch) == SCENARIOS and batch.optimal.min() >= 1 and batch.optimal.max() <= 25
    _throughput(benchmark, "scenarios_per_s", SCENARIOS)


def test_scenario_draws_one_at_a_time(benchmark: Any) -> None:
    """The same 4096 scenarios' worth as 4096 ``draw(1)`` calls: what batching saves."""
    source = DistributionSource(size=8, max_distance=25)
    rng = np.random.default_rng(0)

    def run() -> list[Any]:
        return [source.draw(1, rng) for _ in range(SCENARIOS)]

    benchmark.group = f"{GROUP}-draw-{SCENARIOS}-scenarios"
    batches = benchmark.pedantic(run, rounds=3, warmup_rounds=1)
    assert len(batches) == SCENARIOS
    assert all(len(b) == 1 and 1 <= b.optimal[0] <= 25 for b in batches)
    _throughput(benchmark, "scenarios_per_s", SCENARIOS)


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_image_planes_of_a_replay_batch(benchmark: Any, backend: str) -> None:
    """What a DQN on the 80x80 input does per gradient step: upscale 32 stored cell states."""
    batch = DistributionSource(size=8).draw(32, np.random.default_rng(0))
    states = grid_planes_batch(batch.grids, batch.starts, batch.goals, dtype=np.uint8)
    if backend == "torch":
        torch = pytest.importorskip("torch")
        states = torch.from_numpy(states)
    benchmark.group = f"{GROUP}-image-planes-per-batch-of-32"
    images = benchmark.pedantic(grid_to_image_planes, args=(states,), rounds=200, warmup_rounds=5)
    assert tuple(images.shape) == (32, 4, 80, 80)
    assert int(images.sum()) == 32 * 80 * 80
    _throughput(benchmark, "states_per_s", 32)


PLAN_QUERIES = 50


def _plan_all(benchmark: Any, name: str) -> int:
    """Plan the suite's first 50 scenarios with the registered planner ``name`` in each round;
    the optimal paths among them."""
    suite = load_suite(SUITE_8)
    scenarios = suite.scenarios()[:PLAN_QUERIES]
    planner = make(name)  # its factory returns the planner inside a Declared
    budget: Budget = suite.budget
    rng = np.random.default_rng(0)

    def run() -> int:
        solved = 0
        for scenario in scenarios:
            result = planner.plan(scenario.problem(), budget, rng)
            solved += result.path is not None and len(result.path) - 1 == scenario.optimal
        return solved

    benchmark.group = f"{GROUP}-plan-all-{PLAN_QUERIES}-queries"
    solved = benchmark.pedantic(run, rounds=5, warmup_rounds=1)
    _throughput(benchmark, "queries_per_s", len(scenarios))
    return solved


def test_qlearning_plan(benchmark: Any) -> None:
    assert _plan_all(benchmark, "qlearning") >= PLAN_QUERIES - 1


def test_a_star_plan(benchmark: Any) -> None:
    """gridbench's A* on the same queries: the reference beside Q-learning."""
    assert _plan_all(benchmark, "astar") == PLAN_QUERIES
