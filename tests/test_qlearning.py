"""Tabular Q-learning: it learns each query map within its budget and reports what it used."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, cli_env, run_cli

from gridbench import registry
from gridbench.api import Budget, Problem
from gridbench.errors import GridbenchError
from gridbench.metrics import validate_path
from gridbench.moves import SQRT2, path_cost, reference_distances
from gridbench.oracle import shortest_path_length
from gridbench.rl.mdp import transition_table
from gridbench.store import Store
from gridbench.suite import load_suite
from planners.qlearning import QLearning, QLearningConfig, greedy_path, make

SUITE_8 = ROOT / "suites" / "random_8x8.yaml"

# A detour: the straight line from (0, 0) to (0, 4) is blocked, the way round has 8 moves.
DETOUR = np.array(
    [
        [0, 0, 1, 0, 0],
        [0, 0, 1, 0, 0],
        [0, 0, 0, 0, 0],
    ],
    dtype=bool,
)
PROBLEM = Problem(DETOUR, (0, 0), (0, 4))
BUDGET = Budget(time_s=10.0, max_steps=25, train_episodes=500)


def test_it_learns_a_shortest_path_and_reports_its_counters() -> None:
    made = make()
    assert made.declaration.rollout is True
    planner = made.planner
    result = planner.plan(PROBLEM, BUDGET, np.random.default_rng(0))
    cells, reason = validate_path(DETOUR, PROBLEM.start, PROBLEM.goal, result.path, 25)
    assert cells is not None, reason
    assert len(cells) - 1 == shortest_path_length(DETOUR, PROBLEM.start, PROBLEM.goal) == 8
    assert result.steps == 8
    assert result.info["episodes"] == 500
    assert result.info["updates"] == result.expansions > 500
    assert result.info["stopped"] == "episodes" and result.info["reached"] is True


def test_it_is_repeatable_and_reentrant() -> None:
    planner = make().planner
    a = planner.plan(PROBLEM, BUDGET, np.random.default_rng(3))
    other = Problem(DETOUR, (2, 0), (0, 3))
    planner.plan(other, BUDGET, np.random.default_rng(4))
    b = planner.plan(PROBLEM, BUDGET, np.random.default_rng(3))
    assert a.info.pop("train_time_s") > 0 and b.info.pop("train_time_s") > 0  # wall time varies
    assert (a.path, a.expansions, a.info) == (b.path, b.expansions, b.info)


def test_the_episode_budget_comes_from_the_suite_unless_configured() -> None:
    rng = np.random.default_rng(0)
    assert make().planner.plan(PROBLEM, Budget(10.0, 25, 37), rng).info["episodes"] == 37
    assert make().planner.plan(PROBLEM, Budget(10.0, 25, None), rng).info["episodes"] == 2000
    assert make(episodes=12).planner.plan(PROBLEM, BUDGET, rng).info["episodes"] == 12


def test_the_time_budget_stops_learning() -> None:
    # 128x128 empty map, no step limit: two million episodes cannot finish in 50 ms.
    grid = np.zeros((128, 128), dtype=bool)
    problem = Problem(grid, (0, 0), (127, 127))
    result = make().planner.plan(problem, Budget(0.1, None, 2_000_000), np.random.default_rng(0))
    assert result.info["stopped"] == "time"
    assert 0 < result.info["episodes"] < 2_000_000


def test_no_path_when_the_greedy_policy_does_not_reach_the_goal() -> None:
    # One episode of one step cannot find a goal 8 moves away.
    result = make(episodes=1).planner.plan(PROBLEM, Budget(10.0, 1, None), np.random.default_rng(0))
    assert result.path is None and result.info["reached"] is False
    assert result.steps <= 1


def test_greedy_path_stops_at_crashes_and_loops() -> None:
    table = transition_table(DETOUR)
    q = np.zeros((15, 4))
    q[:, 3] = 1.0  # always right: from (0, 0) to (0, 1), then into the obstacle at (0, 2)
    assert greedy_path(table, q, 0, 4, 25) == [0, 1]
    q = np.zeros((15, 4))
    q[0, 1], q[5, 0] = 1.0, 1.0  # down, then up again: a loop
    assert greedy_path(table, q, 0, 4, 25) == [0, 5]


def test_its_mdp_is_the_environments() -> None:
    """Q-learning steps ``transition_table``; the env must agree with it move for move."""
    pytest.importorskip("gymnasium")
    from gridbench.rl.env import GridNavEnv

    env = GridNavEnv(PROBLEM)
    table = transition_table(DETOUR)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    state = 0
    for _ in range(300):
        action = int(rng.integers(4))
        _, reward, terminated, truncated, _ = env.step(action)
        target = table[state, action]
        assert (reward == -1.0) == (target < 0)
        assert (reward == 1.0) == (target == 4)
        state = env.agent[0] * 5 + env.agent[1]
        if target >= 0:
            assert state == target
        if terminated or truncated:
            env.reset()
            state = 0


def test_config_errors_are_clear() -> None:
    with pytest.raises(GridbenchError, match="unknown config key 'alhpa'.*did you mean 'alpha'"):
        make(alhpa=0.1)
    with pytest.raises(GridbenchError, match=r"'alpha' .* must be a number in \(0.0, 1.0\]"):
        make(alpha=0)
    with pytest.raises(GridbenchError, match="'gamma'"):
        make(gamma=1.5)
    with pytest.raises(GridbenchError, match="'episodes'"):
        make(episodes=0)
    with pytest.raises(GridbenchError, match="unknown reward 'win'"):
        make(rewards={"win": 1})
    assert make(alpha=1, q_init=0).planner.config == QLearningConfig(alpha=1.0, q_init=0.0)


def test_it_is_registered() -> None:
    assert "qlearning" in registry.names()
    assert isinstance(registry.make("qlearning", gamma=0.95), QLearning)
    assert "Q-learning" in registry.describe("qlearning")


def test_it_needs_neither_gymnasium_nor_opencv() -> None:
    """A light install (no ``learn`` extra) has no gymnasium; qlearning needs numpy (and numba)
    only: built through the registry with gymnasium and cv2 unimportable, it plans as here."""
    code = (
        "import sys\n"
        "sys.modules['gymnasium'] = None\n"
        "sys.modules['cv2'] = None\n"
        "import numpy as np\n"
        "from gridbench import registry\n"
        "from gridbench.api import Budget, Problem\n"
        f"grid = np.array({DETOUR.astype(int).tolist()}, dtype=bool)\n"
        "budget = Budget(time_s=10.0, max_steps=25, train_episodes=500)\n"
        "planner = registry.make('qlearning')\n"
        "result = planner.plan(Problem(grid, (0, 0), (0, 4)), budget, np.random.default_rng(0))\n"
        "print(result.path, result.expansions, result.info['episodes'])\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(), timeout=120
    )
    assert done.returncode == 0, done.stderr
    here = make().planner.plan(PROBLEM, BUDGET, np.random.default_rng(0))
    assert len(here.path) == 9
    assert done.stdout.strip() == f"{here.path} {here.expansions} 500"


def test_random_8x8_success_with_the_suites_budget() -> None:
    """The issue's bar: >= 0.99 success on the paper's 8x8 suite, here on 300 of its scenarios
    (the whole suite runs in the CLI test below)."""
    suite = load_suite(SUITE_8)
    planner = make(**suite.config_for("qlearning")).planner
    successes, accuracies = 0, []
    for scenario in suite.scenarios()[:300]:
        rng = np.random.default_rng(scenario.index)
        result = planner.plan(scenario.problem(), suite.budget, rng)
        cells, _ = validate_path(
            scenario.grid, scenario.start, scenario.goal, result.path, suite.budget.max_steps
        )
        if cells is not None:
            successes += 1
            accuracies.append(scenario.optimal / (len(cells) - 1))
    assert successes / 300 >= 0.99
    assert np.mean(accuracies) >= 0.99


@pytest.mark.slow
def test_gridbench_run_on_random_8x8(tmp_path) -> None:
    db = tmp_path / "q.sqlite"
    done = run_cli("run", str(SUITE_8), "--planners", "qlearning", "--db", str(db), "--no-progress")
    assert done.returncode == 0, done.stderr
    assert "qlearning" in done.stdout
    with Store(db) as store:
        (run,) = store.runs()
        rows = store.results(run["id"])
    assert len(rows) == 2000
    success = np.mean([row["success"] for row in rows])
    accuracy = np.mean([row["accuracy"] for row in rows if row["success"]])
    assert success >= 0.99 and accuracy >= 0.99
    assert all(row["info"]["episodes"] == 2000 for row in rows)


# -- movement models --------------------------------------------------------------------------

#: An open 3x6 map: under octile many paths of 5 moves lead from (1, 0) to (1, 5), and only the
#: straight one costs 5 (the others take diagonals at sqrt(2)).
OPEN = np.zeros((3, 6), dtype=bool)


@pytest.mark.parametrize("moves", ["octile", "moore"])
@pytest.mark.parametrize(
    ("grid", "start", "goal"), [(DETOUR, (0, 0), (0, 4)), (OPEN, (1, 0), (1, 5))]
)
def test_it_learns_a_least_cost_path_under_the_model(moves, grid, start, goal) -> None:
    planner = make().planner
    optimum = reference_distances(grid, goal, moves)[start]
    for seed in range(5):
        result = planner.plan(
            Problem(grid, start, goal, moves), BUDGET, np.random.default_rng(seed)
        )
        cells, reason = validate_path(grid, start, goal, result.path, 25, moves=moves)
        assert cells is not None, reason
        assert path_cost(cells, moves) == pytest.approx(optimum, abs=1e-9)
    # The models differ on the detour: moore cuts the obstacle's corners, octile may not.
    assert reference_distances(DETOUR, (0, 4), "moore")[0, 0] == 4
    assert reference_distances(DETOUR, (0, 4), "octile")[0, 0] == pytest.approx(4 + 2 * SQRT2)


def test_under_octile_it_never_cuts_a_corner() -> None:
    # The only 2-move route from (0, 0) to (1, 1) is the diagonal past the obstacle (0, 1):
    # legal under moore, a crash under octile (which goes round: 2 axis moves).
    grid = np.array([[0, 1], [0, 0]], dtype=bool)
    planner = make().planner
    budget = Budget(time_s=10.0, max_steps=10, train_episodes=200)
    for moves, cost in (("moore", 1.0), ("octile", 2.0)):
        result = planner.plan(
            Problem(grid, (0, 0), (1, 1), moves), budget, np.random.default_rng(0)
        )
        assert validate_path(grid, (0, 0), (1, 1), result.path, moves=moves)[0] is not None
        assert path_cost(result.path, moves) == cost
    assert (
        transition_table(grid, "octile")[0, 7] == -1 and transition_table(grid, "moore")[0, 7] == 3
    )


@pytest.mark.parametrize("moves", ["octile", "moore"])
def test_random_8x8_under_the_8_connected_models(moves: str) -> None:
    """The paper's 8x8 maps with the suite's budget, under each 8-connected model: every one
    of 60 queries succeeds with a least-cost path."""
    suite = load_suite(SUITE_8)
    planner = make(**suite.config_for("qlearning")).planner
    for scenario in suite.scenarios()[:60]:
        problem = Problem(scenario.grid, scenario.start, scenario.goal, moves)
        result = planner.plan(problem, suite.budget, np.random.default_rng(scenario.index))
        cells, reason = validate_path(
            scenario.grid, scenario.start, scenario.goal, result.path, moves=moves
        )
        assert cells is not None, reason
        optimum = reference_distances(scenario.grid, scenario.goal, moves)[scenario.start]
        assert path_cost(cells, moves) == pytest.approx(optimum, abs=1e-9)
