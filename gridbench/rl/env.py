"""The paper's grid navigation MDP as a gymnasium environment, and the paper's picture of it.

The MDP is that of Lv et al., "Path Planning via an Improved DQN-based Learning Policy" (IEEE
Access 2019); its rules (moves, crashes, reaching the goal, the step limit, the rewards of
eq. 9) are written once, in ``gridbench.rl.mdp``, and its observations in
``gridbench.rl.observations`` (both numpy only). ``GridNavEnv`` plays one episode at a time and
is registered as ``gridbench/GridNav-v0`` when gridbench is imported (or named in the id:
``gymnasium.make("gridbench:gridbench/GridNav-v0")`` imports gridbench first);
``gridbench.rl.vector_env.GridNavVectorEnv`` steps many at once (it is the id's vector entry
point, so ``gymnasium.make_vec`` builds it). Both wrap ``gridbench.rl.mdp.Episodes``. Both take
the movement model as ``moves`` (``gridbench.moves``): 4 actions for ``"4"``, 8 for ``"octile"``
and ``"moore"`` (named in ``gridbench.rl.mdp.ACTION_NAMES[moves]``).

``paper_rgb_image`` and ``image_to_planes`` are the paper's own pipeline (an RGB picture drawn
with OpenCV, turned gray, split by pixel value), kept as the reference the tests compare
``gridbench.rl.observations.grid_to_image_planes`` with.

Other libraries: ``dtype="uint8"`` gives the planes as ``uint8`` 0/255 in a ``Box(0, 255)``, which
Stable-Baselines3 takes for an image (its ``check_env`` passes the ``image`` observation without a
warning, and its ``CnnPolicy`` reads it as is); ``flatten=True`` gives one vector of
``4 * H * W`` values (planes, then rows, then columns), which an MLP reads without a warning.

This module and ``gridbench.rl.vector_env`` are the only ones in gridbench that import gymnasium.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import cv2
import gymnasium
import numpy as np
from gymnasium import spaces

from gridbench import ENV_ID as ENV_ID  # re-exported: the id this env is registered under
from gridbench.api import Cell
from gridbench.errors import GridbenchError
from gridbench.render import AGENT, draw_episode, episode_text
from gridbench.rl.mdp import ACTION_NAMES, Episodes, Rewards, check_action, make_source
from gridbench.rl.observations import (
    IMAGE_SIZE,
    PLANE_ON,
    PLANES,
    check_dtype,
    check_flatten,
    check_image_fits,
    check_observation,
    encode_observation,
    grid_planes_batch,
    observation_shape,
    pixel_counts,
)
from gridbench.scenarios import ScenarioBatch, check_fixed_scenario

#: Colours of the paper's RGB picture (choice: the paper does not give them). Turned gray with
#: OpenCV's weights they are four distinct values: 255, 0, 76 and 150.
PAPER_COLOURS: dict[str, tuple[int, int, int]] = {
    "background": (255, 255, 255),
    "obstacle": (0, 0, 0),
    "agent": (255, 0, 0),
    "goal": (0, 255, 0),
}

#: The agent's colour in ``render()`` pictures (``gridbench.render.AGENT``).
AGENT_COLOUR = AGENT

#: The render modes: ``render()`` returns an H x W x 3 uint8 picture (``rgb_array``) or a text
#: picture, one character a cell (``ansi``), both drawn by ``gridbench.render``.
RENDER_MODES: tuple[str, ...] = ("rgb_array", "ansi")


def check_render_mode(render_mode: Any) -> str | None:
    """``render_mode`` if it is None or one of ``RENDER_MODES``; GridbenchError otherwise."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        *rest, last = (repr(m) for m in RENDER_MODES)
        modes = ", ".join(["None", *rest])
        raise GridbenchError(f"render_mode must be {modes} or {last}, got {render_mode!r}")
    return render_mode


def paper_rgb_image(
    grid: np.ndarray, agent: Cell, goal: Cell, size: int = IMAGE_SIZE
) -> np.ndarray:
    """The paper's picture of a state: size x size x 3 uint8 RGB, one filled rectangle per cell
    in ``PAPER_COLOURS`` (drawn with OpenCV; the reference for ``grid_to_image_planes``)."""
    grid = np.asarray(grid, dtype=np.bool_)
    height, width = grid.shape
    check_image_fits(height, width, size)
    row_edges = np.concatenate(([0], np.cumsum(pixel_counts(height, size))))
    col_edges = np.concatenate(([0], np.cumsum(pixel_counts(width, size))))
    image = np.empty((size, size, 3), dtype=np.uint8)
    image[:] = PAPER_COLOURS["background"]

    def fill(r: int, c: int, colour: tuple[int, int, int]) -> None:
        # OpenCV points are (x, y); the far corner is inclusive.
        top_left = (int(col_edges[c]), int(row_edges[r]))
        bottom_right = (int(col_edges[c + 1]) - 1, int(row_edges[r + 1]) - 1)
        cv2.rectangle(image, top_left, bottom_right, colour, thickness=cv2.FILLED)

    for r, c in zip(*np.nonzero(grid), strict=True):
        fill(int(r), int(c), PAPER_COLOURS["obstacle"])
    fill(int(goal[0]), int(goal[1]), PAPER_COLOURS["goal"])
    fill(int(agent[0]), int(agent[1]), PAPER_COLOURS["agent"])
    return image


def image_to_planes(rgb: np.ndarray) -> np.ndarray:
    """The paper's split of a picture: RGB -> gray -> one binary plane per gray value of
    ``PAPER_COLOURS``, as (4, size, size) float32 in ``PLANES`` order."""
    gray = cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2GRAY)
    values = [_gray(PAPER_COLOURS[name]) for name in PLANES]
    planes = np.stack([gray == value for value in values]).astype(np.float32)
    if not (planes.sum(axis=0) == 1).all():
        raise GridbenchError("the picture has pixels of none of the paper's four colours")
    return planes


def _gray(rgb: tuple[int, int, int]) -> int:
    pixel = np.array([[rgb]], dtype=np.uint8)
    return int(cv2.cvtColor(pixel, cv2.COLOR_RGB2GRAY)[0, 0])


def observation_space(
    observation: str,
    height: int,
    width: int,
    image_size: int = IMAGE_SIZE,
    dtype: str = "float32",
    flatten: bool = False,
) -> spaces.Box:
    """The Box of one observation: (4, H, W) for ``grid``, (4, size, size) for ``image``, or
    the product of these as one axis with ``flatten``; ``float32`` in [0, 1] or ``uint8`` in
    [0, 255] (``dtype``)."""
    shape = observation_shape(observation, height, width, image_size, flatten)
    dtype = check_dtype(dtype)
    return spaces.Box(0, PLANE_ON[dtype], shape=shape, dtype=np.dtype(dtype))


class GridNavEnv(gymnasium.Env):
    """Navigate a grid map from a start cell to a goal cell without touching an obstacle.

    ## Description
    The MDP of Lv et al., "Path Planning via an Improved DQN-based Learning Policy" (IEEE Access
    2019), with the rules of ``gridbench.rl.mdp``. Every episode is a fresh scenario E(M, s, g): a
    grid map with obstacles and a start and a goal that are connected. By default it is the
    paper's 8x8 setting (4-connected; every cell blocked with probability p ~ U[0.1, 0.3] drawn
    per map, step limit 25); any suite, generator or fixed list of scenarios can stand in, and
    any movement model of ``gridbench.moves``.

    ## Action Space
    `Discrete(4)` for `moves="4"` (the paper's), `Discrete(8)` for `"octile"` and `"moore"`:
    one cell per step, in the order of `gridbench.moves.STEPS` (names in `ACTION_NAMES`).

    - 0: up (row - 1)
    - 1: down (row + 1)
    - 2: left (column - 1)
    - 3: right (column + 1)
    - 4: up-left, 5: up-right, 6: down-left, 7: down-right (8-connected models only)

    Under `"octile"` a diagonal move past a blocked side cell (the two cells it passes between)
    is illegal: it is a crash. Under `"moore"` such a move is allowed.

    ## Observation Space
    Four binary planes [background, obstacle, agent, goal], by default as `float32` in a
    `Box(0, 1)`; each cell is in exactly one plane (the agent hides the goal once it stands on
    it).

    - `observation="grid"` (default): shape `(4, H, W)`, one value per cell.
    - `observation="image"`: shape `(4, 80, 80)`, the paper's input: the same planes upscaled
      nearest-neighbour (16 px cells on 5x5, 10 px on 8x8), equal pixel for pixel to the
      paper's picture turned gray and split by pixel value. Maps of at most 80 cells a side.
    - `dtype="uint8"`: the same planes as `uint8` 0/255 in a `Box(0, 255)`: an image to
      Stable-Baselines3 (`check_env` passes `image` without a warning; `CnnPolicy` takes it).
    - `flatten=True`: one axis of `4 * H * W` values (planes, rows, columns): for an MLP
      (Stable-Baselines3's `MlpPolicy` takes a flat `grid` observation without a warning).

    ## Starting State
    The agent at the scenario's start. Scenarios are drawn from the source in batches (of
    `batch_size`) with the environment's generator, so `reset(seed=s)` repeats the same
    episodes; `reset(options={"scenario": s})` plays a given one (a `Scenario`, a `Problem`, or a
    mapping with grid, start and goal) instead.

    ## Rewards
    `rewards.reach` (+1) for entering the goal, `rewards.crash` (-1) for moving into an obstacle
    or off the grid (or an illegal diagonal), `rewards.step` (0) for any other move (the paper's
    eq. 9). Rewards are per move: a diagonal costs sqrt(2) under `"octile"` but earns
    `rewards.step` like any move.

    ## Episode End
    - Termination: the agent enters the goal, or crashes (it then stays where it was).
    - Truncation: `max_steps` moves without either (the paper's max_step: 15 on 5x5, 25 on
      8x8, a suite's `budget.max_steps`).

    ## Information
    `reset()` and `step()` return `{"optimal": the scenario's optimal cost under `moves` (an int,
    the BFS shortest-path length, for "4"; a float for "octile" and "moore"), "steps": moves
    made so far, "reached": whether this move entered the goal}`.

    ## Arguments
    ```python
    import gridbench, gymnasium
    env = gymnasium.make("gridbench/GridNav-v0")                        # paper's 8x8 setting
    env = gymnasium.make("gridbench/GridNav-v0", source="suites/random_5x5.yaml",
                         observation="image", render_mode="rgb_array")
    env = gymnasium.make("gridbench/GridNav-v0", generator="maze", size=15,
                         params={"loops": 0.1}, max_steps=100)
    ```
    - `source`: where episodes come from: a `Suite` or suite file (its *distribution*, never
      its evaluation scenarios), a `gridbench.scenarios.ScenarioSource`, or one or a list
      of fixed scenarios. None: the distribution given by `generator` ("random"), `params`
      (the generator's defaults), `size` (8), `min_distance` (1) and `max_distance` (the step
      limit, so every episode can be solved).
    - `moves`: the movement model, "4", "octile" or "moore" (`gridbench.moves`); default: the
      source's (a suite's `moves`, that of the `Scenario`s or `Problem`s given, a scenario
      source's), else "4". Given, it replaces a suite's (the same maps under another model);
      scenarios are then drawn, and their optimum taken, under it.
    - `observation`: "grid" or "image"; `image_size`: side of the image (80).
    - `dtype`: "float32" (planes of 0 and 1) or "uint8" (0 and 255); `flatten`: one axis.
    - `max_steps`: step limit (default: the source's; the paper's for 5x5 and 8x8).
    - `rewards`: a `Rewards` or a mapping overriding some of reach, crash, step.
    - `render_mode`: None (the default: `render()` warns and returns None), "rgb_array" or
      "ansi": `render()` returns a picture of the map, start, goal, the trail so far and the
      agent, as an H x W x 3 uint8 RGB array (`gridbench.render.draw_episode`: obstacles dark
      gray, start green, goal red, trail blue, the agent an orange square) or as text, one
      line a row (`gridbench.render.episode_text`: `#` obstacle, `.` free, `*` trail, `S`
      start, `G` goal, `A` agent).
    - `batch_size`: scenarios drawn at a time (64).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4}

    def __init__(
        self,
        source: Any = None,
        *,
        moves: str | None = None,
        observation: str = "grid",
        max_steps: int | None = None,
        rewards: Rewards | Mapping[str, float] | None = None,
        image_size: int = IMAGE_SIZE,
        dtype: str = "float32",
        flatten: bool = False,
        render_mode: str | None = None,
        batch_size: int = 64,
        **distribution: Any,
    ) -> None:
        self.source, self.moves = make_source(source, max_steps, distribution, moves)
        self.height, self.width = int(self.source.height), int(self.source.width)
        self.max_steps = int(self.source.max_steps)
        self.observation = check_observation(observation)
        self.image_size = image_size
        self.dtype = check_dtype(dtype)
        self.flatten = check_flatten(flatten)
        self.rewards = Rewards.of(rewards)
        self.render_mode = check_render_mode(render_mode)
        self.batch_size = batch_size
        self.observation_space = observation_space(
            observation, self.height, self.width, image_size, self.dtype, self.flatten
        )
        self.action_space = spaces.Discrete(len(ACTION_NAMES[self.moves]))
        # One episode of the MDP; its scenarios are drawn batch_size at a time.
        self._episode = Episodes(
            self.source,
            1,
            max_steps=self.max_steps,
            rewards=self.rewards,
            batch_size=batch_size,
            moves=self.moves,
        )
        self._start = 0
        self._done = True
        self._reset_called = False
        self._trail: list[Cell] = []

    # -- gymnasium API --------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"scenario"})
        if unknown:
            raise GridbenchError(f"unknown reset option {unknown[0]!r}; known: scenario")
        episode = self._episode
        if seed is not None or episode.queue is None:
            episode.seed(self.np_random)
        if "scenario" in options:
            grid, start, goal, optimal = check_fixed_scenario(
                options["scenario"], "scenario", self.moves
            )
            if grid.shape != (self.height, self.width):
                raise GridbenchError(
                    f"scenario: the map is {grid.shape[0]}x{grid.shape[1]}, this environment's "
                    f"observations are for {self.height}x{self.width} maps"
                )
            w = self.width
            grids = np.array(grid, dtype=np.bool_)[None]
            starts = np.array([start[0] * w + start[1]])
            goals = np.array([goal[0] * w + goal[1]])
            optimum = np.array([optimal])
            episode.start(np.array([0]), ScenarioBatch(grids, starts, goals, optimum))
        else:
            episode.reset()
        self._start = int(episode.agents[0])
        self._done = False
        self._reset_called = True
        self._trail = [self.agent]
        return self._observe(), self._info(False)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = check_action(action, self.moves)
        if self._done:
            raise gymnasium.error.ResetNeeded(
                "the episode has ended (or never started): call reset() before step()"
            )
        t = self._episode.step(np.array([action]))
        if not t.crashed[0]:
            self._trail.append(self.agent)
        terminated, truncated = bool(t.terminated[0]), bool(t.truncated[0])
        self._done = terminated or truncated
        return self._observe(), float(t.rewards[0]), terminated, truncated, self._info(t.reached[0])

    def render(self) -> np.ndarray | str | None:
        """The map, start, goal, the trail so far and the agent: an RGB picture (uint8,
        H x W x 3) for ``render_mode="rgb_array"``, text for ``"ansi"``; None (with a warning)
        without a render mode."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() without a render mode; make the env with render_mode='rgb_array'"
            )
            return None
        if not self._reset_called:
            raise gymnasium.error.ResetNeeded("call reset() before render()")
        start = divmod(self._start, self.width)
        draw = episode_text if self.render_mode == "ansi" else draw_episode
        return draw(self.grid, start, self.goal, self.agent, self._trail)

    # -- helpers --------------------------------------------------------------------------------

    @property
    def agent(self) -> Cell:
        """The agent's cell."""
        return divmod(int(self._episode.agents[0]), self.width)

    @property
    def goal(self) -> Cell:
        return divmod(int(self._episode.goals[0]), self.width)

    @property
    def grid(self) -> np.ndarray:
        """The current map (a copy; True = blocked)."""
        return self._episode.grids[0].copy()

    def _observe(self) -> np.ndarray:
        episode = self._episode
        planes = grid_planes_batch(episode.grids, episode.agents, episode.goals)[0]
        return encode_observation(
            planes, self.observation, self.image_size, self.dtype, self.flatten
        )

    def _info(self, reached: bool) -> dict[str, Any]:
        episode = self._episode
        optimal = episode.optimal[0]
        return {
            "optimal": int(optimal) if self.moves == "4" else float(optimal),
            "steps": int(episode.steps[0]),
            "reached": bool(reached),
        }
