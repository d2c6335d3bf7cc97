"""The three policy changes of planners/dqn, each on its own; E's target; the schedule."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from planners.dqn.config import DQNConfig, PNDQNConfig, config_from  # noqa: E402
from planners.dqn.policy import (  # noqa: E402
    ParallelStructure,
    WanderTracker,
    epsilon,
    greedy,
    is_wandering,
    structure_ends,
    towards_goal,
)
from planners.dqn.replay import Batch  # noqa: E402
from planners.dqn.train import e_loss, e_target, stored_transitions  # noqa: E402

A, B, C = 3, 4, 9


def test_e_target_is_one_plus_abs_reward():
    r = torch.tensor([1.0, -1.0, 0.0, 0.5])
    assert e_target(r).tolist() == [2.0, 2.0, 1.0, 1.5]


def test_e_loss_regresses_the_taken_action_onto_one_plus_abs_reward():
    from planners.dqn.networks import ENetwork

    torch.manual_seed(0)
    net = ENetwork().eval()
    rng = np.random.default_rng(0)
    batch = Batch(
        rng.random((6, 5, 5)) < 0.2,
        np.arange(6),
        np.array([0, 1, 2, 3, 0, 1]),
        np.array([1, -1, 0, 0, -1, 0], np.float32),
        np.arange(6),
        np.full(6, 24),
        np.zeros(6, bool),
    )
    from planners.dqn.networks import e_input

    with torch.no_grad():
        out = net(e_input(batch.grids, batch.agents, batch.goals))
        expected = (out[np.arange(6), batch.actions] - torch.tensor([2, 2, 1, 1, 2, 1.0])) ** 2
        assert float(e_loss(net, batch)) == pytest.approx(float(expected.mean()), rel=1e-5)


def test_greedy_uses_q_times_e_when_given():
    q = torch.tensor([[0.5, 0.4, 0.1, 0.0]])
    e = torch.tensor([[1.0, 2.0, 1.0, 1.0]])
    assert greedy(q).tolist() == [0]
    assert greedy(q, e).tolist() == [1]


def test_wandering_is_a_b_a_b_and_not_a_b_c_b():
    history = np.array([[A, B, A, B], [A, B, C, B], [A, A, A, A], [B, A, B, A], [C, A, B, A]])
    assert is_wandering(history, np.full(5, 4)).tolist() == [True, False, False, True, False]
    # Fewer than four cells of this episode: not yet.
    assert not is_wandering(np.array([[A, B, A, B]]), np.array([3])).any()


def test_tracker_counts_only_greedy_moves_of_the_current_episode():
    tracker = WanderTracker(2)
    tracker.start(np.array([True, True]), np.array([A, A]))
    seen = []
    for cell, was_greedy in ((B, [True, False]), (A, [True, True]), (B, [True, True])):
        seen.append(tracker.push(np.array([cell, cell]), np.array(was_greedy)).tolist())
    assert seen == [[False, False], [False, False], [True, True]]
    tracker.start(np.array([True, False]), np.array([A, A]))  # env 0 starts a new episode
    assert tracker.push(np.array([B, A]), np.array([True, True])).tolist() == [False, True]


def test_parallel_structure_ends_on_terminal_w_or_episode_end():
    active = np.array([True, True, True, True, False])
    wander_actions = np.array([[3, 2]] * 5)
    greedy_now = np.array([[3, 2], [1, 2], [3, 2], [3, 0], [1, 1]])
    done = np.array([False, False, True, False, True])
    ends = structure_ends(active, greedy_now, wander_actions, done)
    # 0: same actions, episode runs on -> continues; 1, 3: terminal_w; 2: episode over;
    # 4: not active.
    assert ends.tolist() == [False, True, True, True, False]


def test_parallel_structure_keeps_both_wandering_experiences():
    s = ParallelStructure(2)
    prev = {
        "agents": np.array([A, 0]),
        "actions": np.array([3, 0]),
        "rewards": np.zeros(2),
        "next_agents": np.array([B, 0]),
        "terminals": np.zeros(2, bool),
    }
    cur = {
        "agents": np.array([B, 0]),
        "actions": np.array([2, 0]),
        "rewards": np.zeros(2),
        "next_agents": np.array([A, 0]),
        "terminals": np.zeros(2, bool),
    }
    s.start(np.array([True, False]), prev, cur)
    assert s.active.tolist() == [True, False]
    assert s.agents[0].tolist() == [A, B] and s.actions[0].tolist() == [3, 2]
    assert s.next_agents[0].tolist() == [B, A] and s.started == 1


def test_greedy_random_policy_moves_towards_the_goal_ignoring_obstacles():
    rng = np.random.default_rng(0)
    # Agent at (2, 2) of a 5x5 map, goal at (0, 2): only "up" (0) gets closer.
    actions = towards_goal(np.full(200, 12), np.full(200, 2), 5, 0.0, rng)
    assert (actions == 0).all()
    # Goal at (0, 4): up (0) or right (3), both taken.
    actions = towards_goal(np.full(200, 12), np.full(200, 4), 5, 0.0, rng)
    assert set(actions.tolist()) == {0, 3}
    # With p_random = 1 every action comes up.
    assert set(towards_goal(np.full(400, 12), np.full(400, 4), 5, 1.0, rng).tolist()) == {
        0,
        1,
        2,
        3,
    }


def test_step_limit_transitions_per_switch():
    terminated = np.array([True, False, False, True])
    truncated = np.array([False, True, False, False])
    keep, term = stored_transitions(terminated, truncated, "drop")
    assert keep.tolist() == [True, False, True, True] and term.tolist() == [
        True,
        False,
        False,
        True,
    ]
    keep, term = stored_transitions(terminated, truncated, "terminal")
    assert keep.all() and term.tolist() == [True, True, False, True]
    keep, term = stored_transitions(terminated, truncated, "bootstrap")
    assert keep.all() and term.tolist() == [True, False, False, True]


def test_epsilon_schedule():
    assert epsilon(0, 100, 1000, 1.0, 0.01) == 1.0
    assert epsilon(99, 100, 1000, 1.0, 0.01) == 1.0
    assert epsilon(600, 100, 1000, 1.0, 0.01) == pytest.approx(0.1)
    assert epsilon(1100, 100, 1000, 1.0, 0.01) == pytest.approx(0.01)
    assert epsilon(10**6, 100, 1000, 1.0, 0.01) == pytest.approx(0.01)


def test_configs_are_dqn_plus_switches():
    dqn, pn = DQNConfig(), PNDQNConfig()
    assert (dqn.batch_size, dqn.gamma, dqn.buffer_size, dqn.target_every, dqn.decline_steps) == (
        32,
        0.9,
        150_000,
        5,
        30_000,
    )
    assert dqn.budgets(5, 5) == (50_000, 1_500_000) and dqn.budgets(8, 8) == (150_000, 2_000_000)
    assert (dqn.num_envs, dqn.gradient_steps) == (1, 1)
    assert (pn.network, pn.depth, pn.breadth, pn.truncation) == ("dense", True, True, "drop")
    p = config_from("p-dqn", {"depth": "false"})
    assert (p.network, p.depth, p.breadth) == ("plain", False, True)
    from gridbench.errors import GridbenchError

    with pytest.raises(GridbenchError, match="unknown p-dqn setting 'dept'"):
        config_from("p-dqn", {"dept": "1"})
    with pytest.raises(GridbenchError, match="truncation"):
        config_from("dqn", {"truncation": "maybe"})
