"""The paper's grid navigation MDP as a gymnasium environment, and its observations.

The MDP is that of Lv et al., "Path Planning via an Improved DQN-based Learning Policy" (IEEE
Access 2019); its rules (moves, crashes, reaching the goal, the step limit, the rewards of
eq. 9) are written once, in ``gridbench.mdp``. ``GridNavEnv`` plays one episode at a time and is
registered as ``gridbench/GridNav-v0`` when gridbench is imported;
``gridbench.vector_env.GridNavVectorEnv`` steps many at once (it is the id's vector entry point,
so ``gymnasium.make_vec`` builds it). Both wrap ``gridbench.mdp.Episodes``. Both take the
movement model as ``moves`` (``gridbench.moves``): 4 actions for ``"4"``, 8 for ``"octile"`` and
``"moore"`` (named in ``ACTION_NAMES[moves]``).

Observations are four binary planes [background, obstacle, agent, goal]: ``grid`` at cell
resolution (4 x H x W), ``image`` the paper's 80 x 80 version. Each cell belongs to exactly one
plane (the agent is drawn over the goal, as in a picture), so the planes are exactly what the
paper gets from an RGB picture turned gray and split by pixel value. ``grid_to_image_planes``
makes the image from the grid planes (numpy or torch, any batch shape); ``paper_rgb_image`` and
``image_to_planes`` are the paper's own pipeline, kept as the reference the tests compare with.

Other libraries: ``dtype="uint8"`` gives the planes as ``uint8`` 0/255 in a ``Box(0, 255)``, which
Stable-Baselines3 takes for an image (its ``check_env`` passes the ``image`` observation without a
warning, and its ``CnnPolicy`` reads it as is); ``flatten=True`` gives one vector of
``4 * H * W`` values (planes, then rows, then columns), which an MLP reads without a warning.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import cv2
import gymnasium
import numpy as np
from gymnasium import spaces

from gridbench import moves as movement
from gridbench.api import Cell, Problem
from gridbench.errors import GridbenchError
from gridbench.mdp import Episodes
from gridbench.mdp import Rewards as Rewards  # re-exported: the env's public names
from gridbench.mdp import neighbour_table as neighbour_table
from gridbench.mdp import transition_table as transition_table
from gridbench.render import draw_map
from gridbench.scenarios import ScenarioBatch, as_source, check_fixed_scenario

ENV_ID = "gridbench/GridNav-v0"

#: The names of the actions of the 4-connected MDP: action ``a`` moves by
#: ``gridbench.api.MOVES[a]``.
ACTIONS: tuple[str, ...] = ("up", "down", "left", "right")

#: The names of each movement model's actions: action ``a`` moves by
#: ``gridbench.moves.STEPS[moves][a]``.
ACTION_NAMES: dict[str, tuple[str, ...]] = {
    "4": ACTIONS,
    "octile": (*ACTIONS, "up-left", "up-right", "down-left", "down-right"),
    "moore": (*ACTIONS, "up-left", "up-right", "down-left", "down-right"),
}

#: The observation planes, in order.
PLANES: tuple[str, ...] = ("background", "obstacle", "agent", "goal")

#: Observation kinds.
OBSERVATIONS: tuple[str, ...] = ("grid", "image")

#: Observation dtypes: ``float32`` planes of 0 and 1 (the default, what gridbench's learners
#: use), or ``uint8`` planes of 0 and 255 (what Stable-Baselines3 takes for an image).
DTYPES: tuple[str, ...] = ("float32", "uint8")

#: The value of a set plane cell, per observation dtype.
PLANE_ON: dict[str, int] = {"float32": 1, "uint8": 255}

#: Side of the paper's image observation, in pixels.
IMAGE_SIZE = 80

#: Colours of the paper's RGB picture (choice: the paper does not give them). Turned gray with
#: OpenCV's weights they are four distinct values: 255, 0, 76 and 150.
PAPER_COLOURS: dict[str, tuple[int, int, int]] = {
    "background": (255, 255, 255),
    "obstacle": (0, 0, 0),
    "agent": (255, 0, 0),
    "goal": (0, 255, 0),
}

#: Marker of the agent in ``render()`` pictures (the map, start and goal come from
#: ``gridbench.render.draw_map``).
AGENT_COLOUR = (255, 150, 0)


def grid_planes(grid: np.ndarray, agent: Cell, goal: Cell) -> np.ndarray:
    """The ``grid`` observation of one state: (4, H, W) float32 planes, see ``PLANES``."""
    grid = np.asarray(grid, dtype=np.bool_)
    width = grid.shape[1]
    return grid_planes_batch(
        grid[None],
        np.array([agent[0] * width + agent[1]]),
        np.array([goal[0] * width + goal[1]]),
    )[0]


def grid_planes_batch(
    grids: np.ndarray, agents: np.ndarray, goals: np.ndarray, dtype: Any = np.float32
) -> np.ndarray:
    """(B, 4, H, W) planes of B states; ``agents`` and ``goals`` are flat cells (B,)."""
    count, height, width = grids.shape
    n = height * width
    planes = np.zeros((count, 4, n), dtype=dtype)
    flat = grids.reshape(count, n)
    planes[:, 0] = ~flat
    planes[:, 1] = flat
    rows = np.arange(count)
    planes[rows, 0, goals] = 0
    planes[rows, 3, goals] = 1
    # The agent is drawn last: on the goal (after reaching it) it hides the goal.
    planes[rows, 0, agents] = 0
    planes[rows, 3, agents] = 0
    planes[rows, 2, agents] = 1
    return planes.reshape(count, 4, height, width)


def pixel_counts(cells: int, size: int = IMAGE_SIZE) -> np.ndarray:
    """How many of ``size`` pixels each of ``cells`` cells gets along one axis.

    Pixel p shows cell ``p * cells // size`` (nearest-neighbour upscaling): for 5 or 8 cells on
    80 px every cell gets 16 or 10 px; otherwise some cells get one pixel more than others.
    """
    check_image_fits(cells, cells, size)
    edges = -((-np.arange(cells + 1) * size) // cells)  # ceil(c * size / cells)
    return np.diff(edges)


def check_image_fits(height: int, width: int, size: int = IMAGE_SIZE) -> None:
    """Raise ``GridbenchError`` when a height x width map cannot be drawn on size x size px."""
    if isinstance(size, bool) or not isinstance(size, int | np.integer) or size < 1:
        raise GridbenchError(f"image_size must be an integer >= 1, got {size!r}")
    if height > size or width > size:
        raise GridbenchError(
            f"a {height}x{width} map cannot be drawn as a {size}x{size} image observation "
            f"(at most {size} cells a side, one pixel each); use observation='grid' or a "
            f"larger image_size"
        )


def grid_to_image_planes(planes: Any, size: int = IMAGE_SIZE) -> Any:
    """Upscale grid planes (..., 4, H, W) to image planes (..., 4, size, size).

    Nearest-neighbour (see ``pixel_counts``), equal pixel for pixel to the paper's RGB -> gray ->
    planes pipeline. Takes a numpy array or a torch tensor (on any device) with any leading batch
    dimensions and any dtype, and returns the same kind; this is how learners that store
    cell-resolution states make the 80 x 80 input only when they sample a batch.
    """
    height, width = int(planes.shape[-2]), int(planes.shape[-1])
    check_image_fits(height, width, size)
    rows, cols = pixel_counts(height, size), pixel_counts(width, size)
    if type(planes).__module__.startswith("torch"):
        import torch

        def repeats(counts: np.ndarray) -> Any:
            if (counts == counts[0]).all():
                return int(counts[0])
            return torch.as_tensor(counts, device=planes.device)

        # output_size spares a device synchronisation when the repeats are a tensor.
        wide = planes.repeat_interleave(repeats(cols), dim=-1, output_size=size)
        return wide.repeat_interleave(repeats(rows), dim=-2, output_size=size)
    planes = np.asarray(planes)
    row_counts = int(rows[0]) if (rows == rows[0]).all() else rows
    col_counts = int(cols[0]) if (cols == cols[0]).all() else cols
    # Columns first, on the small array: repeating rows afterwards copies whole pixel rows,
    # which is three times faster than the other order (measured, 256 x 8x8 -> 80x80).
    return np.repeat(np.repeat(planes, col_counts, axis=-1), row_counts, axis=-2)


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


def check_observation(observation: str) -> str:
    if observation not in OBSERVATIONS:
        raise GridbenchError(
            f"observation must be one of {', '.join(OBSERVATIONS)}, got {observation!r}"
        )
    return observation


def check_dtype(dtype: Any) -> str:
    """``dtype`` (a name or a numpy dtype) as one of ``DTYPES``; GridbenchError otherwise."""
    try:
        name = np.dtype(dtype).name
    except TypeError:
        name = None
    if name not in DTYPES:
        raise GridbenchError(f"dtype must be one of {', '.join(DTYPES)}, got {dtype!r}")
    return name


def check_flatten(flatten: Any) -> bool:
    if not isinstance(flatten, bool | np.bool_):
        raise GridbenchError(f"flatten must be True or False, got {flatten!r}")
    return bool(flatten)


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
    if check_observation(observation) == "image":
        check_image_fits(height, width, image_size)
        shape: tuple[int, ...] = (len(PLANES), image_size, image_size)
    else:
        shape = (len(PLANES), height, width)
    if check_flatten(flatten):
        shape = (int(np.prod(shape)),)
    dtype = check_dtype(dtype)
    return spaces.Box(0, PLANE_ON[dtype], shape=shape, dtype=np.dtype(dtype))


def encode_observation(
    planes: np.ndarray,
    observation: str,
    image_size: int = IMAGE_SIZE,
    dtype: str = "float32",
    flatten: bool = False,
) -> np.ndarray:
    """The observation (of ``observation_space``) of grid planes (..., 4, H, W) of 0 and 1:
    upscaled for ``image``, 0/255 for ``uint8``, one axis for the planes with ``flatten``.
    A float32 ``grid`` observation may be ``planes`` itself (or a view of it)."""
    if dtype == "uint8":  # on the cells, before upscaling: 4 x H x W values, not 4 x 80 x 80
        planes = planes.astype(np.uint8)
        planes *= PLANE_ON["uint8"]
    if observation == "image":
        planes = grid_to_image_planes(planes, image_size)
    if flatten:
        planes = planes.reshape(*planes.shape[:-3], -1)
    return planes


def check_action(action: Any, moves: str = "4") -> int:
    """``action`` as an int in 0..3 (0..7 for the 8-connected models); ValueError otherwise."""
    names = ACTION_NAMES[moves]
    last = len(names) - 1
    if isinstance(action, np.ndarray) and action.shape == ():
        action = action.item()
    if isinstance(action, bool | np.bool_) or not isinstance(action, int | np.integer):
        raise ValueError(
            f"action must be an integer in 0..{last} ({', '.join(names)}), "
            f"got {type(action).__name__} {action!r}"
        )
    if not 0 <= action < len(names):
        raise ValueError(f"action must be in 0..{last} ({', '.join(names)}), got {action}")
    return int(action)


class GridNavEnv(gymnasium.Env):
    """Navigate a grid map from a start cell to a goal cell without touching an obstacle.

    ## Description
    The MDP of Lv et al., "Path Planning via an Improved DQN-based Learning Policy" (IEEE Access
    2019), with the rules of ``gridbench.mdp``. Every episode is a fresh scenario E(M, s, g): a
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
    - `render_mode`: None or "rgb_array": `render()` draws the map, start, goal, the trail so
      far and the agent with OpenCV.
    - `batch_size`: scenarios drawn at a time (64).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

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
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise GridbenchError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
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

    def render(self) -> np.ndarray | None:
        """RGB picture (uint8) of the map, start, goal, the trail so far and the agent."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() without a render mode; make the env with render_mode='rgb_array'"
            )
            return None
        if not self._reset_called:
            raise gymnasium.error.ResetNeeded("call reset() before render()")
        start = divmod(self._start, self.width)
        image = draw_map(self.grid, start, self.goal, path=self._trail)
        px = image.shape[0] // self.height
        r, c = self.agent
        inset = max(1, px // 4)
        cv2.rectangle(
            image,
            (c * px + inset, r * px + inset),
            ((c + 1) * px - 1 - inset, (r + 1) * px - 1 - inset),
            AGENT_COLOUR,
            thickness=cv2.FILLED,
        )
        return image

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


def make_source(
    source: Any,
    max_steps: int | None,
    distribution: Mapping[str, Any],
    moves: str | None = None,
) -> tuple[Any, str]:
    """The scenario source of an environment (see ``GridNavEnv``'s ``source`` argument) and its
    movement model: ``moves`` if given, else the source's (a suite's ``moves``, that of the
    ``Scenario`` or ``Problem`` objects given when they agree, a scenario source's ``moves``),
    else ``"4"``. Sources made here draw under that model (distance limits, optimum); a
    ``ScenarioSource`` handed in must already draw under it."""
    known = {"generator", "params", "size", "min_distance", "max_distance"}
    unknown = sorted(set(distribution) - known)
    if unknown:
        raise GridbenchError(
            f"unknown environment argument {unknown[0]!r}; the scenario distribution takes "
            f"{', '.join(sorted(known))}"
        )
    from pathlib import Path

    from gridbench.scenarios import DistributionSource, FixedSource, Scenario
    from gridbench.suite import Suite, load_suite

    if isinstance(source, str | Path):
        source = load_suite(source)
    given = None if moves is None else movement.check(moves, "moves")
    if isinstance(source, Suite):
        if distribution:
            raise GridbenchError(
                f"{', '.join(sorted(distribution))} cannot be given together with a source "
                "(a suite): the source already says where scenarios come from"
            )
        moves = given or source.moves
        if source.moves != moves:
            source = source.with_moves(moves)
        source = DistributionSource.from_suite(source)
    elif isinstance(source, Scenario | Problem | Mapping | list | tuple):
        items = source if isinstance(source, list | tuple) else [source]
        models = {item.moves for item in items if isinstance(item, Scenario | Problem)}
        if given is None and len(models) > 1:
            raise GridbenchError(
                f"the scenarios have different movement models ({', '.join(sorted(models))}); "
                "pass moves= to say which one the environment uses"
            )
        moves = given or (models.pop() if models else movement.DEFAULT)
        source = FixedSource(source, moves=moves)
    elif source is not None:
        declared = source.moves
        moves = given or declared
        if declared != moves:
            raise GridbenchError(
                f"the scenario source draws under movement model {declared}, not {moves}: "
                "make it with that model, or leave moves= out"
            )
    else:
        moves = given or movement.DEFAULT
    distribution = dict(distribution)
    if source is None:
        distribution["moves"] = moves
        if "max_distance" not in distribution:
            # Every episode of the default distribution can be solved within the step limit.
            distribution["max_distance"] = as_source(None, max_steps, **distribution).max_steps
    return as_source(source, max_steps=max_steps, **distribution), moves
