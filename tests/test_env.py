"""The gymnasium environments: API conformance, the MDP's rules, observations, vector stepping."""

from __future__ import annotations

import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from conftest import ROOT, cli_env
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import gridbench
from gridbench import render
from gridbench.api import MOVES, Problem
from gridbench.errors import GridbenchError
from gridbench.moves import MODELS, STEPS, illegal_step, reference_distances
from gridbench.oracle import bfs_distances
from gridbench.rl.env import (
    AGENT_COLOUR,
    ENV_ID,
    PAPER_COLOURS,
    GridNavEnv,
    image_to_planes,
    paper_rgb_image,
)
from gridbench.rl.mdp import Rewards, transition_table
from gridbench.rl.observations import (
    grid_planes,
    grid_planes_batch,
    grid_to_image_planes,
    pixel_counts,
)
from gridbench.rl.vector_env import GridNavVectorEnv
from gridbench.scenarios import (
    DistributionSource,
    FixedSource,
    ScenarioQueue,
    generate_scenarios,
    sample_start_goal_batch,
)
from gridbench.scenarios.sampling import _sample_pairs, _sample_pairs_bits
from gridbench.suite import load_suite

SUITE_8 = ROOT / "suites" / "random_8x8.yaml"
SUITE_5 = ROOT / "suites" / "random_5x5.yaml"

# A 3x4 map: '#' blocked. Start (0, 0), goal (2, 3); the shortest path has 5 moves.
CORRIDOR = np.array(
    [
        [0, 0, 0, 0],
        [0, 1, 1, 0],
        [0, 0, 0, 0],
    ],
    dtype=bool,
)
UP, DOWN, LEFT, RIGHT = range(4)


def corridor_env(**kwargs) -> GridNavEnv:
    return GridNavEnv(Problem(CORRIDOR, (0, 0), (2, 3)), **kwargs)


# -- gymnasium conformance --------------------------------------------------------------------


@pytest.mark.parametrize("observation", ["grid", "image"])
@pytest.mark.parametrize("render_mode", [None, "rgb_array", "ansi"])
def test_check_env_passes(observation: str, render_mode: str | None) -> None:
    env = gymnasium.make(ENV_ID, observation=observation, render_mode=render_mode)
    check_env(env.unwrapped)


@pytest.mark.filterwarnings(
    # gymnasium.make wraps every env (OrderEnforcing, PassiveEnvChecker) and check_env then
    # warns that the env is wrapped; that warning is about gymnasium's own wrappers.
    "ignore:.*is different from the unwrapped version:UserWarning"
)
@pytest.mark.parametrize("observation", ["grid", "image"])
def test_check_env_passes_on_the_made_env(observation: str) -> None:
    check_env(gymnasium.make(ENV_ID, observation=observation))


def test_importing_gridbench_registers_the_env_and_patches_nothing() -> None:
    code = (
        "import sys\n"
        "finders, hooks = list(sys.meta_path), list(sys.path_hooks)\n"
        "import gridbench\n"
        "assert sys.meta_path == finders and sys.path_hooks == hooks\n"
        "import gymnasium\n"
        "print(gymnasium.spec('gridbench/GridNav-v0').entry_point)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(), timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "gridbench.rl.env:GridNavEnv"
    # And the other order: gymnasium first.
    code = "import gymnasium, gridbench\nprint(gymnasium.spec('gridbench/GridNav-v0').id)\n"
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(), timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == ENV_ID == gridbench.ENV_ID


def _python(code: str) -> subprocess.CompletedProcess[str]:
    """Run ``code`` in a fresh interpreter (nothing imported yet)."""
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(), timeout=120
    )


def test_the_ids_work_without_importing_gridbench_first() -> None:
    # gymnasium 1.x loads no plugins by entry point (it dropped import-time plugin loading);
    # naming the module in the id ("module:id") makes gymnasium import it, which registers.
    code = (
        "import sys, gymnasium\n"
        "assert 'gridbench' not in sys.modules\n"
        "env = gymnasium.make('gridbench:gridbench/GridNav-v0', observation='image')\n"
        "obs, info = env.reset(seed=0)\n"
        "envs = gymnasium.make_vec('gridbench:gridbench/GridNav-v0', num_envs=3)\n"
        "obs_v, _ = envs.reset(seed=0)\n"
        "spec = gymnasium.spec('gridbench/GridNav-v0')\n"
        "print(type(env.unwrapped).__name__, obs.shape, type(envs).__name__, obs_v.shape)\n"
        "print(spec.entry_point, spec.vector_entry_point)\n"
    )
    done = _python(code)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == [
        "GridNavEnv (4, 80, 80) GridNavVectorEnv (3, 4, 8, 8)",
        "gridbench.rl.env:GridNavEnv gridbench.rl.vector_env:GridNavVectorEnv",
    ]


def test_the_numpy_layer_needs_neither_gymnasium_nor_opencv() -> None:
    # gridbench.rl.mdp and .observations import and work with gymnasium and cv2 made
    # unimportable.
    code = (
        "import sys\n"
        "sys.modules['gymnasium'] = None\n"
        "sys.modules['cv2'] = None\n"
        "import numpy as np\n"
        "from gridbench.rl import mdp, observations\n"
        "from gridbench.rl.observations import check_observation, grid_to_image_planes\n"
        "from gridbench.rl.mdp import Episodes, Transition\n"
        "from gridbench.scenarios import DistributionSource\n"
        "episodes = Episodes(DistributionSource(size=8), 4, np.random.default_rng(0))\n"
        "episodes.reset()\n"
        "t = episodes.step(np.zeros(4, dtype=np.int64))\n"
        "assert isinstance(t, Transition)\n"
        "planes = observations.grid_planes_batch(episodes.grids, episodes.agents, "
        "episodes.goals)\n"
        "image = observations.encode_observation(planes, check_observation('image'))\n"
        "assert (image == grid_to_image_planes(planes)).all()\n"
        "table = mdp.transition_table(episodes.grids[0], 'octile')\n"
        "print(image.shape, table.shape, mdp.Rewards.of({'step': -0.1}).step)\n"
    )
    done = _python(code)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["(4,", "4,", "80,", "80)", "(64,", "8)", "-0.1"]


def test_the_numpy_layer_loads_neither_opencv_nor_torch() -> None:
    code = (
        "import sys\n"
        "import gridbench.rl.mdp, gridbench.rl.observations\n"
        "print(sorted(m for m in ('gymnasium', 'cv2', 'torch') if m in sys.modules))\n"
    )
    done = _python(code)
    assert done.returncode == 0, done.stderr
    # gridbench itself imports gymnasium (when installed) to register the id; nothing else.
    assert done.stdout.strip() == "['gymnasium']"


def test_observation_space_is_the_encoded_observation() -> None:
    from gridbench.rl.env import observation_space
    from gridbench.rl.observations import encode_observation, observation_shape

    planes = grid_planes(CORRIDOR, (0, 0), (2, 3))
    for observation in ("grid", "image"):
        for dtype in ("float32", "uint8"):
            for flatten in (False, True):
                space = observation_space(observation, 3, 4, dtype=dtype, flatten=flatten)
                obs = encode_observation(planes, observation, dtype=dtype, flatten=flatten)
                assert space.shape == observation_shape(observation, 3, 4, flatten=flatten)
                assert obs.shape == space.shape and obs.dtype == space.dtype
                assert obs in space


def test_reset_with_a_seed_repeats() -> None:
    env = gymnasium.make(ENV_ID)
    first = [env.reset(seed=7)[0]] + [env.reset()[0] for _ in range(5)]
    again = [env.reset(seed=7)[0]] + [env.reset()[0] for _ in range(5)]
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    other = env.reset(seed=8)[0]
    assert not all(np.array_equal(other, a) for a in first)


def test_made_env_runs_episodes_cleanly() -> None:
    env = gymnasium.make(ENV_ID, observation="image")
    env.action_space.seed(0)
    env.reset(seed=0)
    ends = 0
    for _ in range(200):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert obs in env.observation_space
        if terminated or truncated:
            ends += 1
            env.reset()
    assert ends > 10


def test_make_vec_builds_the_numpy_vector_env() -> None:
    envs = gymnasium.make_vec(ENV_ID, num_envs=5)
    assert isinstance(envs.unwrapped, GridNavVectorEnv)
    obs, info = envs.reset(seed=3)
    assert obs.shape == (5, 4, 8, 8) and obs in envs.observation_space
    again, _ = envs.reset(seed=3)
    np.testing.assert_array_equal(obs, again)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP


# -- the MDP's rules ----------------------------------------------------------------------------


def test_moves_crashes_reach_and_info() -> None:
    env = corridor_env()
    obs, info = env.reset(seed=0)
    assert info == {"optimal": 5, "steps": 0, "reached": False}
    assert env.agent == (0, 0) and env.goal == (2, 3)
    for action, cell in ((RIGHT, (0, 1)), (RIGHT, (0, 2)), (RIGHT, (0, 3)), (DOWN, (1, 3))):
        obs, reward, terminated, truncated, info = env.step(action)
        assert (reward, terminated, truncated) == (0.0, False, False)
        assert env.agent == cell
    obs, reward, terminated, truncated, info = env.step(DOWN)
    assert (reward, terminated, truncated) == (1.0, True, False)
    assert info == {"optimal": 5, "steps": 5, "reached": True}
    # Standing on the goal, the agent hides it.
    assert obs[2, 2, 3] == 1 and obs[3].sum() == 0


@pytest.mark.parametrize(
    "actions", [[UP], [LEFT], [DOWN, RIGHT]], ids=["off-top", "off-left", "obstacle"]
)
def test_a_crash_terminates_and_the_agent_stays(actions: list[int]) -> None:
    env = corridor_env()
    env.reset(seed=0)
    for action in actions[:-1]:
        env.step(action)
    before = env.agent
    obs, reward, terminated, truncated, info = env.step(actions[-1])
    assert (reward, terminated, truncated) == (-1.0, True, False)
    assert env.agent == before and obs[2][before] == 1
    assert info["reached"] is False and info["steps"] == len(actions)


def test_the_step_limit_truncates() -> None:
    env = corridor_env(max_steps=3)
    env.reset(seed=0)
    results = [env.step(action)[1:4] for action in (RIGHT, LEFT, RIGHT)]
    assert results == [(0.0, False, False), (0.0, False, False), (0.0, False, True)]
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(RIGHT)


def test_rewards_are_configurable() -> None:
    env = corridor_env(rewards={"reach": 10, "crash": -5, "step": -0.1})
    assert env.rewards == Rewards(10.0, -5.0, -0.1)
    env.reset(seed=0)
    assert env.step(RIGHT)[1] == pytest.approx(-0.1)
    assert env.step(UP)[1] == -5.0
    with pytest.raises(GridbenchError, match="unknown reward 'goal'"):
        corridor_env(rewards={"goal": 1})


def test_transition_table_agrees_with_the_env() -> None:
    batch = DistributionSource(size=8, max_distance=25).draw(10, np.random.default_rng(0))
    for i in range(len(batch)):
        grid, _, goal, _ = batch.cells(i)
        table = transition_table(grid)
        reachable = np.flatnonzero(bfs_distances(grid, goal).ravel() > 0)
        env = GridNavEnv(Problem(grid, divmod(int(reachable[0]), 8), goal))
        for cell in reachable:
            start = divmod(int(cell), 8)
            for action in range(4):
                env.reset(options={"scenario": Problem(grid, start, goal)})
                _, reward, terminated, _, _ = env.step(action)
                target = table[cell, action]
                if target < 0:
                    assert (reward, terminated, env.agent) == (-1.0, True, start)
                else:
                    assert env.agent == divmod(int(target), 8)
                    assert terminated == (env.agent == goal)


# -- observations --------------------------------------------------------------------------------


def test_grid_planes_are_one_hot() -> None:
    batch = DistributionSource(size=8).draw(50, np.random.default_rng(1))
    planes = grid_planes_batch(batch.grids, batch.starts, batch.goals)
    assert planes.shape == (50, 4, 8, 8) and planes.dtype == np.float32
    np.testing.assert_array_equal(planes.sum(axis=1), 1.0)
    np.testing.assert_array_equal(planes[:, 1].astype(bool), batch.grids)
    rows = np.arange(50)
    assert (planes[rows, 2].reshape(50, -1)[rows, batch.starts] == 1).all()
    assert (planes[rows, 3].reshape(50, -1)[rows, batch.goals] == 1).all()
    one = grid_planes(*batch.cells(0)[:3])
    np.testing.assert_array_equal(one, planes[0])


def test_pixel_counts() -> None:
    assert (pixel_counts(5) == 16).all() and (pixel_counts(8) == 10).all()
    counts = pixel_counts(7)
    assert counts.sum() == 80 and set(counts) == {11, 12}
    assert pixel_counts(80).tolist() == [1] * 80


def _states(size: int, count: int, seed: int) -> list[tuple[np.ndarray, tuple, tuple]]:
    """Scenarios of the paper's distribution, each with the agent at the start, somewhere
    along the way, and on the goal."""
    batch = DistributionSource(size=size, max_distance=3 * size).draw(
        count, np.random.default_rng(seed)
    )
    rng = np.random.default_rng(seed + 1)
    states = []
    for i in range(count):
        grid, start, goal, _ = batch.cells(i)
        free = np.argwhere(~grid)
        elsewhere = tuple(int(v) for v in free[rng.integers(len(free))])
        states += [(grid, start, goal), (grid, elsewhere, goal), (grid, goal, goal)]
    return states


@pytest.mark.parametrize(("size", "cell_px"), [(5, 16), (8, 10)])
def test_image_planes_equal_the_papers_pipeline_pixel_for_pixel(size: int, cell_px: int) -> None:
    for grid, agent, goal in _states(size, 60, seed=size):
        rgb = paper_rgb_image(grid, agent, goal)
        assert rgb.shape == (80, 80, 3) and rgb.dtype == np.uint8
        # One colour per cell_px x cell_px block: the picture really has the paper's cell size.
        r, c = agent
        block = rgb[r * cell_px : (r + 1) * cell_px, c * cell_px : (c + 1) * cell_px]
        assert (block == PAPER_COLOURS["agent"]).all()
        expected = image_to_planes(rgb)
        fast = grid_to_image_planes(grid_planes(grid, agent, goal))
        assert fast.dtype == np.float32 and fast.shape == (4, 80, 80)
        np.testing.assert_array_equal(fast, expected)


def test_image_planes_of_odd_sizes_match_too() -> None:
    for grid, agent, goal in _states(7, 10, seed=3):
        expected = image_to_planes(paper_rgb_image(grid, agent, goal))
        np.testing.assert_array_equal(
            grid_to_image_planes(grid_planes(grid, agent, goal)), expected
        )


def test_env_image_observation_is_the_papers_picture() -> None:
    env = GridNavEnv(SUITE_5, observation="image")
    obs, _ = env.reset(seed=4)
    assert obs.shape == (4, 80, 80)
    for _ in range(20):
        expected = image_to_planes(paper_rgb_image(env.grid, env.agent, env.goal))
        np.testing.assert_array_equal(obs, expected)
        obs, _, terminated, truncated, _ = env.step(int(env.np_random.integers(4)))
        if terminated or truncated:
            obs, _ = env.reset()


def test_grid_to_image_planes_batches_dtypes_and_torch() -> None:
    torch = pytest.importorskip("torch")
    batch = DistributionSource(size=8).draw(6, np.random.default_rng(2))
    planes = grid_planes_batch(batch.grids, batch.starts, batch.goals, dtype=np.uint8)
    images = grid_to_image_planes(planes)
    assert images.shape == (6, 4, 80, 80) and images.dtype == np.uint8
    for i in range(6):
        grid, start, goal, _ = batch.cells(i)
        np.testing.assert_array_equal(
            images[i], image_to_planes(paper_rgb_image(grid, start, goal))
        )
    stacked = grid_to_image_planes(planes.reshape(2, 3, 4, 8, 8))
    np.testing.assert_array_equal(stacked.reshape(6, 4, 80, 80), images)
    as_torch = grid_to_image_planes(torch.from_numpy(planes.astype(np.float32)))
    assert isinstance(as_torch, torch.Tensor) and as_torch.dtype == torch.float32
    np.testing.assert_array_equal(as_torch.numpy(), images.astype(np.float32))
    odd = grid_planes_batch(np.zeros((2, 7, 9), bool), np.array([0, 5]), np.array([3, 62]))
    np.testing.assert_array_equal(
        grid_to_image_planes(torch.from_numpy(odd)).numpy(), grid_to_image_planes(odd)
    )


def test_render_draws_map_trail_and_agent() -> None:
    env = corridor_env(render_mode="rgb_array")
    env.reset(seed=0)
    for action in (RIGHT, RIGHT):
        env.step(action)
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    px = image.shape[0] // CORRIDOR.shape[0]
    r, c = env.agent
    centre = image[r * px + px // 2, c * px + px // 2]
    assert tuple(centre) == AGENT_COLOUR
    # The trail is drawn: the cell between start and agent is not plain white.
    passed = image[0 * px + px // 2, 1 * px + px // 2]
    assert tuple(passed) != (255, 255, 255)


def _cell_centre(image: np.ndarray, cell: tuple[int, int], cells: int) -> tuple[int, ...]:
    px = image.shape[0] // cells
    return tuple(image[cell[0] * px + px // 2, cell[1] * px + px // 2])


def test_the_render_modes_are_declared_and_checked() -> None:
    assert GridNavEnv.metadata["render_modes"] == ["rgb_array", "ansi"]
    assert GridNavVectorEnv.metadata["render_modes"] == ["rgb_array", "ansi"]
    for make in (
        lambda mode: corridor_env(render_mode=mode),
        lambda mode: GridNavVectorEnv(2, render_mode=mode),
    ):
        for mode in ("human", "rgb", 1):
            with pytest.raises(GridbenchError) as caught:
                make(mode)
            assert str(caught.value) == (
                f"render_mode must be None, 'rgb_array' or 'ansi', got {mode!r}"
            )
    assert corridor_env().render_mode is None
    assert gymnasium.make(ENV_ID, render_mode="ansi").render_mode == "ansi"


def test_rgb_array_colours_agent_goal_start_trail_and_walls_at_their_cells() -> None:
    env = corridor_env(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(RIGHT)
    env.step(RIGHT)
    image = env.render()
    px = 150  # 600 px across 4 columns
    assert image.dtype == np.uint8 and image.shape == (3 * px, 4 * px, 3)
    h = CORRIDOR.shape[0]
    assert _cell_centre(image, (0, 2), h) == render.AGENT == AGENT_COLOUR
    assert _cell_centre(image, (2, 3), h) == render.GOAL
    assert _cell_centre(image, (0, 0), h) == render.START
    assert _cell_centre(image, (0, 1), h) == render.PATH_LINE  # the trail's line
    assert _cell_centre(image, (1, 1), h) == _cell_centre(image, (1, 2), h) == render.BLOCKED
    assert _cell_centre(image, (2, 0), h) == render.FREE
    # The agent is a square inset by a quarter cell: the cell's corner shows the trail's tint.
    assert tuple(image[2, 2 * px + 2]) == render.PATH_CELL
    # Standing on the goal, the agent hides it.
    for action in (RIGHT, DOWN, DOWN):
        env.step(action)
    assert env.agent == (2, 3)
    assert _cell_centre(env.render(), (2, 3), h) == render.AGENT


def test_ansi_is_a_text_picture_of_walls_trail_agent_and_goal() -> None:
    env = corridor_env(render_mode="ansi")
    env.reset(seed=0)
    assert env.render() == "A...\n.##.\n...G\n"
    env.step(RIGHT)
    env.step(RIGHT)
    assert env.render() == "S*A.\n.##.\n...G\n"
    _, _, terminated, _, _ = env.step(DOWN)  # into the wall: a crash, the agent stays
    assert terminated and env.render() == "S*A.\n.##.\n...G\n"
    env.reset()
    for action in (DOWN, DOWN, RIGHT, RIGHT, RIGHT):
        env.step(action)
    assert env.render() == "S...\n*##.\n***A\n"


def test_on_cells_under_4_px_the_agent_fills_its_cell_and_bad_cells_are_named() -> None:
    grid = np.zeros((5, 200), dtype=bool)  # 3 px cells
    image = render.draw_episode(grid, (0, 0), (4, 199), (2, 100))
    assert (image[6:9, 300:303] == render.AGENT).all()
    assert not (image[6:9, 297:300] == render.AGENT).all(axis=-1).any()
    with pytest.raises(GridbenchError, match=r"agent \(5, 0\) is outside the 5x200 map"):
        render.episode_text(grid, (0, 0), (4, 199), (5, 0))
    with pytest.raises(GridbenchError, match="agent"):
        render.draw_episode(grid, (0, 0), (4, 199), (0, 200))


def test_without_a_render_mode_render_warns_and_returns_none() -> None:
    env = corridor_env()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render\\(\\) without a render mode"):
        assert env.render() is None
    with pytest.raises(gymnasium.error.ResetNeeded):
        corridor_env(render_mode="ansi").render()


@pytest.mark.parametrize("mode", ["rgb_array", "ansi"])
def test_the_vector_env_renders_one_frame_per_environment(mode: str) -> None:
    envs = GridNavVectorEnv(3, Problem(CORRIDOR, (0, 0), (2, 3)), render_mode=mode)
    with pytest.raises(GridbenchError, match="call reset\\(\\) before render\\(\\)"):
        envs.render()
    envs.reset(seed=0)
    envs.step(np.array([RIGHT, DOWN, UP]))
    frames = envs.render()
    assert isinstance(frames, tuple) and len(frames) == 3
    if mode == "ansi":
        assert frames[0] == "SA..\n.##.\n...G\n"  # no trail: the vector env keeps none
    agents = [(0, 1), (1, 0), (0, 0)]  # the third crashed off the map and stayed
    for frame, agent in zip(frames, agents, strict=True):
        if mode == "ansi":
            assert frame == render.episode_text(CORRIDOR, (0, 0), (2, 3), agent)
            assert frame.count("A") == 1 and frame.endswith("...G\n")
        else:
            np.testing.assert_array_equal(
                frame, render.draw_episode(CORRIDOR, (0, 0), (2, 3), agent)
            )
            assert _cell_centre(frame, agent, 3) == render.AGENT
            assert _cell_centre(frame, (2, 3), 3) == render.GOAL
    made = gymnasium.make_vec(ENV_ID, num_envs=2, render_mode=mode)
    assert isinstance(made.unwrapped, GridNavVectorEnv) and made.render_mode == mode
    made.reset(seed=0)
    assert len(made.render()) == 2


# -- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize("action", [4, -1, 1.0, "up", True, np.array([1, 2])])
def test_an_action_outside_0_to_3_is_a_clear_error(action: object) -> None:
    env = corridor_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be"):
        env.step(action)
    # np integers and 0-d arrays are fine.
    env.step(np.int64(RIGHT))
    env.step(np.array(LEFT))


def test_a_fixed_scenario_whose_start_is_blocked_is_a_clear_error() -> None:
    # A mapping: a Problem with a blocked start cannot be made at all.
    blocked_start = {"grid": CORRIDOR, "start": (1, 1), "goal": (2, 3)}
    with pytest.raises(GridbenchError, match=r"start \(1, 1\) is a blocked cell"):
        GridNavEnv(blocked_start)
    env = corridor_env()
    with pytest.raises(GridbenchError, match=r"start \(1, 1\) is a blocked cell"):
        env.reset(options={"scenario": blocked_start})


@pytest.mark.parametrize(
    ("scenario", "message"),
    [
        ({"grid": CORRIDOR, "start": (0, 0), "goal": (1, 2)}, r"goal \(1, 2\) is a blocked cell"),
        (
            {"grid": CORRIDOR, "start": (0, 0), "goal": (3, 0)},
            r"goal \(3, 0\) is outside the 3x4 grid",
        ),
        (Problem(CORRIDOR, (0, 0), (0, 0)), "start and goal are the same cell"),
        (Problem(np.array([[0, 1, 0]], bool), (0, 0), (0, 2)), "cannot be reached"),
        (Problem(np.zeros((4, 4), bool), (0, 0), (3, 3)), "the map is 4x4"),
        ("not a scenario", "must be a Scenario, a Problem or a mapping"),
    ],
)
def test_bad_fixed_scenarios_are_clear_errors(scenario: object, message: str) -> None:
    env = corridor_env()
    with pytest.raises(GridbenchError, match=message):
        env.reset(options={"scenario": scenario})


def test_a_map_too_large_for_the_image_is_a_clear_error() -> None:
    with pytest.raises(GridbenchError, match="a 81x81 map cannot be drawn as a 80x80 image"):
        GridNavEnv(generator="empty", size=81, observation="image")
    with pytest.raises(GridbenchError, match="at most 80 cells a side"):
        GridNavVectorEnv(2, generator="random", size=(10, 100), observation="image")
    with pytest.raises(GridbenchError, match="cannot be drawn"):
        grid_to_image_planes(np.zeros((4, 90, 90), np.float32))
    # Grid observations of large maps are fine, and 80 cells fit the image one pixel each.
    assert GridNavEnv(generator="empty", size=81).observation_space.shape == (4, 81, 81)
    assert GridNavEnv(generator="empty", size=80, observation="image").reset(seed=0)[0].shape == (
        4,
        80,
        80,
    )


def test_other_bad_arguments_are_clear_errors() -> None:
    with pytest.raises(GridbenchError, match="observation must be one of grid, image"):
        GridNavEnv(observation="pixels")
    with pytest.raises(GridbenchError, match="unknown environment argument 'sizes'"):
        GridNavEnv(sizes=8)
    with pytest.raises(GridbenchError, match="cannot be given together with a source"):
        GridNavEnv(SUITE_8, size=5)
    with pytest.raises(GridbenchError, match="unknown reset option 'seed'"):
        GridNavEnv().reset(options={"seed": 1})
    with pytest.raises(GridbenchError, match="unknown map generator 'radnom'"):
        GridNavEnv(generator="radnom")
    with pytest.raises(gymnasium.error.ResetNeeded):
        GridNavEnv().step(0)


# -- scenario sources ------------------------------------------------------------------------------


def test_a_suite_source_draws_its_distribution_not_its_scenarios() -> None:
    suite = load_suite(SUITE_8)
    env = GridNavEnv(suite)
    assert (env.height, env.width, env.max_steps) == (8, 8, 25)
    held_out = {s.id for s in suite.scenarios()[:500]}
    from gridbench.scenarios import scenario_id

    drawn = DistributionSource.from_suite(suite).draw(500, np.random.default_rng(suite.seed))
    ids = {scenario_id(*drawn.cells(i)[:3]) for i in range(len(drawn))}
    # Independent draws can coincide on an 8x8 map, but not wholesale.
    assert len(ids & held_out) < 5
    assert drawn.optimal.max() <= suite.max_distance
    # A suite file path works as well.
    assert GridNavEnv(str(SUITE_5)).max_steps == 15


def test_batched_draws_are_valid_scenarios() -> None:
    for size, max_distance in ((5, 15), (8, 25), (9, 6), ((4, 16), None)):
        source = DistributionSource(size=size, min_distance=2, max_distance=max_distance)
        batch = source.draw(300, np.random.default_rng(0))
        assert len(batch) == 300
        for i in range(len(batch)):
            grid, start, goal, optimal = batch.cells(i)
            assert not grid[start] and not grid[goal]
            assert bfs_distances(grid, goal)[start] == optimal
            assert 2 <= optimal <= (max_distance or 10**9)


def test_batched_draws_follow_generate_scenarios_distribution() -> None:
    """Same distribution as the suites' own sampler: compare means with a 5-sigma margin."""
    source = DistributionSource(size=8, max_distance=25)
    drawn = source.draw(20_000, np.random.default_rng(0))
    reference = generate_scenarios("random", {}, 8, 8, 4000, seed=1, max_distance=25)
    ref_optimal = np.array([s.optimal for s in reference], dtype=float)
    ref_density = np.array([s.grid.mean() for s in reference])
    for ours, theirs in (
        (drawn.optimal.astype(float), ref_optimal),
        (drawn.grids.reshape(len(drawn), -1).mean(axis=1), ref_density),
    ):
        margin = 5 * np.sqrt(ours.var() / ours.size + theirs.var() / theirs.size)
        assert abs(ours.mean() - theirs.mean()) < margin


def test_the_bit_parallel_sampler_agrees_with_the_queue_sampler() -> None:
    rng = np.random.default_rng(5)
    grids = (rng.random((500, 8, 8)) < rng.uniform(0.1, 0.5, (500, 1, 1))).reshape(500, 64)
    uniforms = rng.random((500, 8))
    results = []
    for kernel in (_sample_pairs, _sample_pairs_bits):
        out = [np.full(500, -1, np.int64), np.full(500, -1, np.int64), np.zeros(500, np.int64)]
        kernel(grids, 8, uniforms, 3, 9, *out)
        results.append(out)
    (s1, _, o1), (s2, g2, o2) = results
    # The same start choices; the goal may differ (another order), its distance range not.
    np.testing.assert_array_equal(s1, s2)
    ok = s2 >= 0
    assert ok.mean() > 0.8
    for i in np.flatnonzero(ok):
        start = divmod(int(s2[i]), 8)
        assert bfs_distances(grids[i].reshape(8, 8), start).ravel()[g2[i]] == o2[i]
    assert ((3 <= o2[ok]) & (o2[ok] <= 9)).all()


def test_impossible_distributions_are_clear_errors() -> None:
    source = DistributionSource(generator="empty", size=3, min_distance=5)
    with pytest.raises(GridbenchError, match="cannot produce a connected start/goal"):
        source.draw(4, np.random.default_rng(0))
    assert len(sample_start_goal_batch(np.ones((3, 4, 4), bool), np.random.default_rng(0))) == 0


def test_fixed_source_and_queue() -> None:
    scenarios = load_suite(SUITE_5).scenarios()[:3]
    source = FixedSource(scenarios)
    queue = ScenarioQueue(source, np.random.default_rng(0), batch_size=4)
    batch = queue.take(10)  # crosses batch boundaries
    assert len(batch) == 10
    ids = {s.id for s in scenarios}
    from gridbench.scenarios import scenario_id

    assert {scenario_id(*batch.cells(i)[:3]) for i in range(10)} <= ids
    env = GridNavEnv(scenarios)
    assert env.max_steps == 15
    with pytest.raises(GridbenchError, match="share a map shape"):
        FixedSource([scenarios[0], Problem(CORRIDOR, (0, 0), (2, 3))])


def test_file_suites_have_no_distribution() -> None:
    class FileSuite:
        path = "maps.yaml"
        source = "movingai"
        generator = None

    with pytest.raises(GridbenchError, match="no map distribution to train on"):
        DistributionSource.from_suite(FileSuite())


# -- the vector environment ------------------------------------------------------------------------


def _scenario_of(planes: np.ndarray) -> Problem:
    """The map, agent and goal shown by grid planes (4, H, W)."""
    agent = tuple(int(v) for v in np.argwhere(planes[2])[0])
    goal = np.argwhere(planes[3])
    return Problem(planes[1].astype(bool), agent, tuple(int(v) for v in goal[0]))


@pytest.mark.parametrize("moves", MODELS)
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_env_steps_like_single_envs(mode: AutoresetMode, moves: str) -> None:
    n = 16
    envs = GridNavVectorEnv(n, SUITE_8, max_steps=6, autoreset_mode=mode, moves=moves)
    singles = [GridNavEnv(SUITE_8, max_steps=6, moves=moves) for _ in range(n)]
    obs, info = envs.reset(seed=11)
    for i, env in enumerate(singles):
        single_obs, single_info = env.reset(options={"scenario": _scenario_of(obs[i])})
        np.testing.assert_array_equal(single_obs, obs[i])
        assert single_info["optimal"] == info["optimal"][i]
    rng = np.random.default_rng(0)
    restarting = np.zeros(n, dtype=bool)
    seen = {"terminated": 0, "truncated": 0, "reached": 0}
    for _ in range(200):
        actions = rng.integers(0, len(STEPS[moves]), size=n)
        obs, rewards, terminated, truncated, info = envs.step(actions)
        assert not (terminated & truncated).any()
        for i, env in enumerate(singles):
            if restarting[i]:  # NEXT_STEP: this step only reset environment i
                assert (rewards[i], terminated[i], truncated[i]) == (0.0, False, False)
                assert info["steps"][i] == 0
                env.reset(options={"scenario": _scenario_of(obs[i])})
                continue
            s_obs, s_reward, s_term, s_trunc, s_info = env.step(int(actions[i]))
            assert (rewards[i], terminated[i], truncated[i]) == (s_reward, s_term, s_trunc)
            ended = s_term or s_trunc
            if mode == AutoresetMode.SAME_STEP and ended:
                assert info["_final_obs"][i]
                np.testing.assert_array_equal(info["final_obs"][i], s_obs)
                assert info["final_info"]["reached"][i] == s_info["reached"]
                assert info["final_info"]["steps"][i] == s_info["steps"]
                env.reset(options={"scenario": _scenario_of(obs[i])})
                assert info["steps"][i] == 0
            else:
                np.testing.assert_array_equal(s_obs, obs[i])
                assert info["steps"][i] == s_info["steps"]
                assert info["reached"][i] == s_info["reached"]
            assert info["optimal"][i] == s_info["optimal"] or ended
        restarting = (terminated | truncated) if mode == AutoresetMode.NEXT_STEP else restarting
        seen["terminated"] += int(terminated.sum())
        seen["truncated"] += int(truncated.sum())
        seen["reached"] += int(info.get("final_info", info)["reached"].sum())
    assert min(seen.values()) > 0, seen


def test_vector_env_image_observations_and_grid_state() -> None:
    envs = GridNavVectorEnv(8, SUITE_5, observation="image")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (8, 4, 80, 80) and obs in envs.observation_space
    rng = np.random.default_rng(1)
    for _ in range(20):
        grid_state = envs.grid_observation()
        np.testing.assert_array_equal(grid_to_image_planes(grid_state), obs)
        for i in range(8):
            p = _scenario_of(grid_state[i]) if grid_state[i][3].any() else None
            if p is not None:
                expected = image_to_planes(paper_rgb_image(p.grid, p.start, p.goal))
                np.testing.assert_array_equal(obs[i], expected)
        obs, *_ = envs.step(rng.integers(0, 4, size=8))


def test_vector_env_returns_fresh_arrays_and_repeats_with_a_seed() -> None:
    envs = GridNavVectorEnv(4)
    first, _ = envs.reset(seed=5)
    second, *_ = envs.step(np.zeros(4, dtype=np.int64))
    assert not np.shares_memory(first, second)
    trajectory = [first, second] + [envs.step(np.full(4, RIGHT))[0] for _ in range(10)]
    envs.reset(seed=5)
    envs.step(np.zeros(4, dtype=np.int64))
    again = [envs.step(np.full(4, RIGHT))[0] for _ in range(10)]
    for a, b in zip(trajectory[2:], again, strict=True):
        np.testing.assert_array_equal(a, b)


def test_vector_env_reset_mask() -> None:
    envs = GridNavVectorEnv(6)
    obs, _ = envs.reset(seed=0)
    mask = np.array([True, False] * 3)
    new, info = envs.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(new[~mask], obs[~mask])
    assert not all(np.array_equal(new[i], obs[i]) for i in np.flatnonzero(mask))
    with pytest.raises(GridbenchError, match="reset_mask must be a bool array"):
        envs.reset(options={"reset_mask": [1, 0]})


def test_vector_env_bad_actions_are_clear_errors() -> None:
    envs = GridNavVectorEnv(3)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="environment 1 got 4"):
        envs.step(np.array([0, 4, 1]))
    with pytest.raises(ValueError, match="environment 2 got -1"):
        envs.step([0, 1, -1])
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        envs.step(np.array([0, 1]))
    with pytest.raises(ValueError, match="integer array"):
        envs.step(np.array([0.0, 1.0, 2.0]))
    with pytest.raises(GridbenchError, match="num_envs must be an integer >= 1"):
        GridNavVectorEnv(0)
    with pytest.raises(GridbenchError, match="one integer"):
        envs.reset(seed=[1, 2, 3])


def test_moves_match_the_api_action_order() -> None:
    assert MOVES == ((-1, 0), (1, 0), (0, -1), (0, 1))
    env = GridNavEnv(Problem(np.zeros((3, 3), bool), (1, 1), (0, 0)))
    for action, (dr, dc) in enumerate(MOVES):
        env.reset(seed=0)
        env.step(action)
        assert env.agent == (1 + dr, 1 + dc)


# -- the MDP step itself (gridbench.rl.mdp) ---------------------------------------------------


def test_the_mdp_step_moves_crashes_reaches_and_truncates_a_batch() -> None:
    from gridbench.rl.mdp import GridMDP, blocked_cells

    mdp = GridMDP(3, 4, max_steps=3, rewards={"step": -0.1})
    # Two maps; the four episodes are on maps 0, 0, 1, 1 (``rows``).
    blocked = blocked_cells(np.stack([CORRIDOR, np.zeros((3, 4), bool)]))
    agents = np.array([0, 0, 4, 10])  # cells (0, 0), (0, 0), (1, 0), (2, 2)
    goals = np.array([11, 1, 11, 11])
    steps = np.array([0, 0, 2, 1])
    actions = np.array([UP, RIGHT, RIGHT, RIGHT])
    t = mdp.step(blocked, agents, goals, steps, actions, rows=np.array([0, 0, 1, 1]))
    # off the grid: a crash, the agent stays; into the goal: reach; a free cell on the step
    # limit: truncated; a free cell before it: a plain move.
    assert t.next_agents.tolist() == [0, 1, 5, 11]
    assert t.crashed.tolist() == [True, False, False, False]
    assert t.reached.tolist() == [False, True, False, True]
    assert t.terminated.tolist() == [True, True, False, True]
    assert t.truncated.tolist() == [False, False, True, False]
    assert t.done.tolist() == [True, True, True, True]
    assert t.rewards.tolist() == [-1.0, 1.0, -0.1, 1.0] and t.steps.tolist() == [1, 1, 3, 2]
    # From (0, 1) down into the obstacle (1, 1) of map 0: a crash; the inputs are unchanged.
    t = mdp.step(blocked, np.array([1]), np.array([11]), np.array([0]), np.array([DOWN]))
    assert t.crashed.tolist() == [True] and t.next_agents.tolist() == [1]
    assert agents.tolist() == [0, 0, 4, 10] and steps.tolist() == [0, 0, 2, 1]


def test_episodes_save_and_restore_their_state_exactly() -> None:
    from gridbench.rl.mdp import Episodes

    source = DistributionSource.from_suite(load_suite(SUITE_5))

    def play(episodes: Episodes, rng: np.random.Generator, count: int) -> list:
        seen = []
        for _ in range(count):
            t = episodes.step(rng.integers(4, size=episodes.num_envs))
            seen.append((t.next_agents.copy(), t.rewards.copy(), episodes.grids.copy()))
            episodes.reset(t.done)
        return seen

    draws, actions = np.random.default_rng(1), np.random.default_rng(2)
    episodes = Episodes(source, 6, draws, batch_size=16)
    episodes.reset()
    play(episodes, actions, 25)
    saved, saved_rngs = episodes.state(), (draws.bit_generator.state, actions.bit_generator.state)
    expected = play(episodes, actions, 40)  # more than the 16 scenarios drawn at a time
    draws2, actions2 = np.random.default_rng(), np.random.default_rng()
    draws2.bit_generator.state, actions2.bit_generator.state = saved_rngs
    again = Episodes(source, 6, draws2, batch_size=16)
    again.restore(saved)
    for (a, r, g), (a2, r2, g2) in zip(expected, play(again, actions2, 40), strict=True):
        assert (a == a2).all() and (r == r2).all() and (g == g2).all()


# -- movement models (gridbench.moves) ----------------------------------------------------------

#: A 3x3 map with one obstacle in the middle of the top row.
NOTCH = np.array([[0, 1, 0], [0, 0, 0], [0, 0, 0]], dtype=bool)
UP_LEFT, UP_RIGHT, DOWN_LEFT, DOWN_RIGHT = range(4, 8)


@pytest.mark.parametrize("moves", ["octile", "moore"])
@pytest.mark.parametrize("observation", ["grid", "image"])
@pytest.mark.parametrize("render_mode", [None, "rgb_array", "ansi"])
def test_check_env_passes_under_every_model(
    moves: str, observation: str, render_mode: str | None
) -> None:
    env = gymnasium.make(ENV_ID, moves=moves, observation=observation, render_mode=render_mode)
    assert env.action_space == gymnasium.spaces.Discrete(8)
    check_env(env.unwrapped)


def test_the_action_spaces_follow_the_model() -> None:
    assert GridNavEnv().action_space == gymnasium.spaces.Discrete(4)
    assert GridNavEnv(moves=4).moves == "4"
    for moves in MODELS:
        envs = GridNavVectorEnv(3, moves=moves)
        assert envs.single_action_space == gymnasium.spaces.Discrete(len(STEPS[moves]))
    with pytest.raises(GridbenchError, match="moves: 'hex' is not a movement model"):
        GridNavEnv(moves="hex")
    with pytest.raises(GridbenchError, match="moves: 6 is not a movement model"):
        GridNavVectorEnv(2, moves=6)


@pytest.mark.parametrize("moves", ["octile", "moore"])
def test_the_eight_actions_follow_the_documented_order(moves: str) -> None:
    assert STEPS[moves][4:] == ((-1, -1), (-1, 1), (1, -1), (1, 1))
    env = GridNavEnv(Problem(np.zeros((3, 3), bool), (1, 1), (0, 0)), moves=moves)
    for action, (dr, dc) in enumerate(STEPS[moves]):
        env.reset(seed=0)
        _, reward, terminated, _, _ = env.step(action)
        assert env.agent == (1 + dr, 1 + dc)
        assert (reward, terminated) == ((1.0, True) if action == UP_LEFT else (0.0, False))
    with pytest.raises(ValueError, match=r"action must be in 0..7 \(up, .*down-right\), got 8"):
        env.step(8)
    envs = GridNavVectorEnv(2, moves=moves)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"in 0..7 .*environment 1 got 8"):
        envs.step(np.array([7, 8]))


def test_a_diagonal_past_a_blocked_side_cell_crashes_under_octile_only() -> None:
    # From (0, 0) down-right to (1, 1) passes the obstacle (0, 1): illegal under octile (a
    # crash: the agent stays), legal under moore. From (1, 0) up-right is into the obstacle.
    for moves, crash in (("octile", True), ("moore", False)):
        env = GridNavEnv(Problem(NOTCH, (0, 0), (2, 2)), moves=moves)
        env.reset(seed=0)
        _, reward, terminated, _, _ = env.step(DOWN_RIGHT)
        assert (reward, terminated) == ((-1.0, True) if crash else (0.0, False))
        assert env.agent == ((0, 0) if crash else (1, 1))
        env.reset(seed=0)
        env.step(DOWN)  # (1, 0)
        _, reward, terminated, _, _ = env.step(UP_RIGHT)  # into the obstacle
        assert (reward, terminated, env.agent) == (-1.0, True, (1, 0))


@pytest.mark.parametrize("moves", MODELS)
def test_transition_table_is_the_models_rule_and_the_envs(moves: str) -> None:
    batch = DistributionSource(size=6, max_distance=30).draw(6, np.random.default_rng(1))
    for i in range(len(batch)):
        grid, _, goal, _ = batch.cells(i)
        table = transition_table(grid, moves)
        assert table.shape == (36, len(STEPS[moves]))
        reachable = bfs_distances(grid, goal).ravel() > 0
        env = GridNavEnv(Problem(grid, divmod(int(np.argmax(reachable)), 6), goal), moves=moves)
        for cell in np.flatnonzero(~grid.ravel()):
            here = divmod(int(cell), 6)
            for action, (dr, dc) in enumerate(STEPS[moves]):
                there = (here[0] + dr, here[1] + dc)
                legal = (
                    0 <= there[0] < 6
                    and 0 <= there[1] < 6
                    and not grid[there]
                    and not illegal_step(grid, here, there, moves)
                )
                assert table[cell, action] == (there[0] * 6 + there[1] if legal else -1)
                if not reachable[cell]:  # a fixed scenario's goal must be reachable
                    continue
                env.reset(options={"scenario": Problem(grid, here, goal)})
                _, reward, terminated, _, _ = env.step(action)
                assert env.agent == (there if legal else here)
                assert (reward == -1.0) == (not legal)
                assert terminated == (not legal or there == goal)


@pytest.mark.parametrize("moves", ["octile", "moore"])
def test_the_optimum_in_info_is_the_models(moves: str) -> None:
    env = GridNavEnv(SUITE_8, moves=moves)
    envs = GridNavVectorEnv(32, SUITE_8, moves=moves)
    obs, info = envs.reset(seed=4)
    assert info["optimal"].dtype == np.float64
    for i in range(32):
        problem = _scenario_of(obs[i])
        expected = reference_distances(problem.grid, problem.goal, moves)[problem.start]
        assert info["optimal"][i] == pytest.approx(expected, abs=1e-9)
        assert envs.optimal[i] == info["optimal"][i]
        _, single = env.reset(options={"scenario": problem})
        assert isinstance(single["optimal"], float)
        assert single["optimal"] == pytest.approx(expected, abs=1e-9)
    for _ in range(5):
        _, info = env.reset()
        grid, start, goal = env.grid, env.agent, env.goal
        assert info["optimal"] == pytest.approx(reference_distances(grid, goal, moves)[start])
    # The 4-connected optimum stays the BFS length, an int.
    _, info = corridor_env().reset(seed=0)
    assert info["optimal"] == 5 and isinstance(info["optimal"], int)


def test_the_model_defaults_to_the_sources() -> None:
    assert GridNavEnv(Problem(CORRIDOR, (0, 0), (2, 3), moves="moore")).moves == "moore"
    suite = load_suite(SUITE_8)
    octile_suite = suite.with_moves("octile")
    assert GridNavEnv(octile_suite).moves == "octile"
    assert GridNavVectorEnv(2, octile_suite).moves == "octile"
    assert GridNavEnv(octile_suite, moves="4").moves == "4"  # an explicit model wins
    assert GridNavEnv(suite).moves == GridNavEnv().moves == "4"
    mixed = [Problem(CORRIDOR, (0, 0), (2, 3)), Problem(CORRIDOR, (0, 0), (2, 3), moves="moore")]
    with pytest.raises(GridbenchError, match="different movement models"):
        GridNavEnv(mixed)
    assert GridNavEnv(mixed, moves="octile").action_space.n == 8
    # A scenario source made elsewhere says its model; another one is refused.
    moore_source = DistributionSource(size=5, moves="moore")
    assert GridNavEnv(moore_source).moves == "moore"
    with pytest.raises(GridbenchError, match="draws under movement model moore, not octile"):
        GridNavVectorEnv(2, moore_source, moves="octile")


def test_fixed_scenarios_are_taken_under_the_model() -> None:
    # (0, 0) and (1, 1) touch only diagonally: reachable under moore alone.
    grid = np.array([[0, 1], [1, 0]], dtype=bool)
    env = GridNavEnv(Problem(grid, (0, 0), (1, 1)), moves="moore")
    _, info = env.reset(seed=0)
    assert info["optimal"] == 1.0
    assert env.step(DOWN_RIGHT)[1:3] == (1.0, True)
    with pytest.raises(GridbenchError, match="cannot be reached"):
        GridNavEnv(Problem(grid, (0, 0), (1, 1)), moves="octile")
    with pytest.raises(GridbenchError, match="cannot be reached"):
        corridor_env(moves="octile").reset(options={"scenario": Problem(grid, (0, 0), (1, 1))})


def test_episodes_save_and_restore_exactly_under_octile() -> None:
    from gridbench.rl.mdp import Episodes

    source = DistributionSource.from_suite(load_suite(SUITE_5).with_moves("octile"))
    with pytest.raises(GridbenchError, match="draws under movement model octile; these episo"):
        Episodes(source, 4, moves="moore")
    with pytest.raises(GridbenchError, match="draws under movement model 4; these episodes"):
        Episodes(DistributionSource.from_suite(load_suite(SUITE_5)), 4, moves="octile")
    draws, actions = np.random.default_rng(1), np.random.default_rng(2)
    episodes = Episodes(source, 4, draws, batch_size=8, moves="octile")
    episodes.reset()
    assert episodes.optimal.dtype == np.float64
    for _ in range(10):
        episodes.reset(episodes.step(actions.integers(8, size=4)).done)
    saved, rngs = episodes.state(), (draws.bit_generator.state, actions.bit_generator.state)
    again_draws, again_actions = np.random.default_rng(), np.random.default_rng()
    again_draws.bit_generator.state, again_actions.bit_generator.state = rngs
    again = Episodes(source, 4, again_draws, batch_size=8, moves="octile")
    again.restore(saved)
    for _ in range(30):
        a = actions.integers(8, size=4)
        t, t2 = episodes.step(a), again.step(again_actions.integers(8, size=4))
        assert (t.next_agents == t2.next_agents).all() and (t.rewards == t2.rewards).all()
        np.testing.assert_array_equal(episodes.optimal, again.optimal)
        episodes.reset(t.done)
        again.reset(t2.done)


# -- observation dtype and flattening (for other RL libraries) --------------------------------


@pytest.mark.parametrize("observation", ["grid", "image"])
@pytest.mark.parametrize(
    ("dtype", "flatten"), [("uint8", False), ("float32", True), ("uint8", True)]
)
def test_uint8_and_flat_observations_are_the_same_planes(
    observation: str, dtype: str, flatten: bool
) -> None:
    plain = GridNavEnv(SUITE_8, observation=observation)
    other = GridNavEnv(SUITE_8, observation=observation, dtype=dtype, flatten=flatten)
    check_env(
        gymnasium.make(ENV_ID, observation=observation, dtype=dtype, flatten=flatten).unwrapped
    )
    space = other.observation_space
    assert space.dtype == np.dtype(dtype) and space.high.max() == (255 if dtype == "uint8" else 1)
    assert space.shape == (
        (int(np.prod(plain.observation_space.shape)),) if flatten else plain.observation_space.shape
    )

    def encoded(obs: np.ndarray) -> np.ndarray:
        obs = obs * 255 if dtype == "uint8" else obs
        return obs.astype(dtype).reshape(space.shape)

    a, _ = plain.reset(seed=3)
    b, _ = other.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(40):
        assert b in space
        np.testing.assert_array_equal(b, encoded(a))
        action = int(rng.integers(0, 4))
        a, _, term, trunc, _ = plain.step(action)
        b, *_ = other.step(action)
        if term or trunc:
            a, _ = plain.reset()
            b, _ = other.reset()


@pytest.mark.parametrize("observation", ["grid", "image"])
def test_vector_env_takes_dtype_and_flatten(observation: str) -> None:
    kwargs = {"max_steps": 3, "autoreset_mode": AutoresetMode.SAME_STEP}
    plain = GridNavVectorEnv(4, SUITE_8, observation=observation, **kwargs)
    other = GridNavVectorEnv(
        4, SUITE_8, observation=observation, dtype="uint8", flatten=True, **kwargs
    )
    made = gymnasium.make_vec(ENV_ID, num_envs=4, observation=observation, dtype="uint8")
    assert made.single_observation_space.dtype == np.uint8
    width = int(np.prod(plain.single_observation_space.shape))
    assert other.single_observation_space.shape == (width,)
    a, _ = plain.reset(seed=2)
    b, _ = other.reset(seed=2)
    for step in range(8):
        assert b in other.observation_space
        np.testing.assert_array_equal(b, (a * 255).astype(np.uint8).reshape(4, width))
        actions = np.full(4, step % 4)
        a, _, _, _, info_a = plain.step(actions)
        b, _, _, _, info_b = other.step(actions)
        if "final_obs" in info_b:
            assert info_b["final_obs"].dtype == np.uint8
            final = (info_a["final_obs"] * 255).astype(np.uint8).reshape(4, width)
            np.testing.assert_array_equal(info_b["final_obs"], final)
    first, _ = other.reset(seed=0)
    second, *_ = other.step(np.zeros(4, dtype=np.int64))
    assert not np.shares_memory(first, second)


def test_bad_dtype_or_flatten_is_a_clear_error() -> None:
    with pytest.raises(GridbenchError, match="dtype must be one of float32, uint8, got 'int8'"):
        GridNavEnv(dtype="int8")
    with pytest.raises(GridbenchError, match="dtype must be one of"):
        GridNavVectorEnv(2, dtype="bogus")
    with pytest.raises(GridbenchError, match="flatten must be True or False, got 'yes'"):
        GridNavEnv(flatten="yes")
