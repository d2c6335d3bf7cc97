"""Many grid navigation episodes at once, as a gymnasium vector environment.

``GridNavVectorEnv`` is a ``gymnasium.vector.VectorEnv`` around ``gridbench.rl.mdp.Episodes``: the
same MDP step as ``GridNavEnv`` (checked against it in the tests), for all environments
together with a handful of numpy operations. What it adds is gymnasium's interface:

- spaces, checked actions, infos, and autoreset (below);
- observations: the cell-resolution planes are kept up to date in place (only the two cells an
  agent moves between change), rendered for a whole batch of scenarios as it is drawn; an
  ``image`` observation is upscaled from them with ``np.repeat``.

Learners that need the cell-resolution state, reset apart from step, their own generator or
exact resumption can use ``gridbench.rl.mdp.Episodes`` directly (planners/dqn's trainer does).

Autoreset follows gymnasium 1.x: ``NEXT_STEP`` (default) resets an environment on the step after
it terminated or truncated (that step ignores its action and returns reward 0, not terminated,
not truncated); ``SAME_STEP`` resets it at once and puts the last observation and info in
``info["final_obs"]`` / ``info["final_info"]`` (dense arrays, rows valid where
``info["_final_obs"]``). Terminated and truncated are always reported separately.

Rendering follows gymnasium's vector convention (``SyncVectorEnv``): ``render_mode`` is one mode
for all environments (``"rgb_array"`` or ``"ansi"``, as ``GridNavEnv``), and ``render()`` returns
a tuple of frames, one per environment, each what ``GridNavEnv.render()`` would draw of that
state but without the trail (the vector env keeps no history: an agent, its start and goal).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from gridbench.errors import GridbenchError
from gridbench.render import draw_episode, episode_text
from gridbench.rl.env import RENDER_MODES, check_render_mode, observation_space
from gridbench.rl.mdp import ACTION_NAMES, Episodes, Rewards, make_source
from gridbench.rl.observations import (
    IMAGE_SIZE,
    PLANES,
    check_dtype,
    check_flatten,
    check_observation,
    encode_observation,
    grid_planes_batch,
)
from gridbench.scenarios import ScenarioBatch


class GridNavVectorEnv(VectorEnv):
    """``num_envs`` ``GridNavEnv`` episodes stepped together with numpy.

    Takes the arguments of ``GridNavEnv`` (``source``, ``moves``, ``observation``,
    ``max_steps``, ``rewards``, ``image_size``, ``dtype``, ``flatten``, the distribution
    keywords) and:

    - ``num_envs``: number of environments (256 is the training default of gridbench's
      learners);
    - ``autoreset_mode``: ``AutoresetMode.NEXT_STEP`` (default) or ``SAME_STEP``;
    - ``batch_size``: scenarios drawn at a time (default ``max(1024, 4 * num_envs)``).

    ``reset(seed=s)`` seeds the one generator all environments draw their scenarios from;
    ``reset(options={"reset_mask": mask})`` resets only the environments where ``mask`` is
    True. Infos hold ``optimal`` (int64 for ``moves="4"``, float64 costs otherwise), ``steps``
    and ``reached`` arrays (with gymnasium's ``_key`` masks). Observations are fresh arrays on
    every call. The action space is ``Discrete(4)``, or ``Discrete(8)`` for the 8-connected
    models, batched.

    ``render_mode`` (None, ``"rgb_array"`` or ``"ansi"``): ``render()`` returns one frame per
    environment, as a tuple (gymnasium's vector convention): ``GridNavEnv``'s picture of its
    map, start, goal and agent, with no trail (the vector env keeps no history).
    """

    metadata = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": list(RENDER_MODES),
        "render_fps": 4,
    }

    def __init__(
        self,
        num_envs: int = 256,
        source: Any = None,
        *,
        moves: str | None = None,
        observation: str = "grid",
        max_steps: int | None = None,
        rewards: Rewards | Mapping[str, float] | None = None,
        image_size: int = IMAGE_SIZE,
        dtype: str = "float32",
        flatten: bool = False,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        batch_size: int | None = None,
        render_mode: str | None = None,
        **distribution: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise GridbenchError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.render_mode = check_render_mode(render_mode)
        self.num_envs = int(num_envs)
        self.source, self.moves = make_source(source, max_steps, distribution, moves)
        self._action_names = ACTION_NAMES[self.moves]
        self.height, self.width = int(self.source.height), int(self.source.width)
        self.max_steps = int(self.source.max_steps)
        self.observation = check_observation(observation)
        self.image_size = image_size
        self.dtype = check_dtype(dtype)
        self.flatten = check_flatten(flatten)
        self.rewards = Rewards.of(rewards)
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise GridbenchError(
                f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {self.autoreset_mode}"
            )
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.batch_size = max(1024, 4 * self.num_envs) if batch_size is None else batch_size

        self.single_observation_space = observation_space(
            observation, self.height, self.width, image_size, self.dtype, self.flatten
        )
        self.single_action_space = spaces.Discrete(len(self._action_names))
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

        n, cells = self.num_envs, self.height * self.width
        self._cells = cells
        self._rows = np.arange(n)
        self._episodes = Episodes(
            self.source,
            n,
            max_steps=self.max_steps,
            rewards=self.rewards,
            batch_size=self.batch_size,
            prepare=self._prepare,
            moves=self.moves,
        )
        self._planes = np.zeros((n, len(PLANES), cells), dtype=np.float32)
        self._autoreset = np.zeros(n, dtype=np.bool_)
        self._starts = np.zeros(n, dtype=np.int64)  # for render(): where each episode began

    # -- gymnasium API --------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None and not isinstance(seed, int | np.integer):
            raise GridbenchError(
                f"seed must be one integer (all environments share one generator), got {seed!r}"
            )
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"reset_mask"})
        if unknown:
            raise GridbenchError(f"unknown reset option {unknown[0]!r}; known: reset_mask")
        if seed is not None or self._episodes.queue is None:
            self._episodes.seed(self.np_random)
        if "reset_mask" in options:
            mask = np.asarray(options["reset_mask"])
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise GridbenchError(
                    f"reset_mask must be a bool array of shape ({self.num_envs},), "
                    f"got {mask.dtype} {mask.shape}"
                )
            which = mask.nonzero()[0]
        else:
            which = self._rows
        self._reset_envs(which)
        self._autoreset[which] = False
        return self._observe(), self._info(np.zeros(self.num_envs, dtype=np.bool_))

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._episodes.queue is None:
            raise GridbenchError("call reset() before step()")
        t = self._episodes.step(self._check_actions(actions))
        moved = (~t.crashed).nonzero()[0]
        self._move(moved, t.agents[moved], t.next_agents[moved])
        reached, terminated, truncated, rewards = t.reached, t.terminated, t.truncated, t.rewards
        if reached.any():
            # The agent hides the goal it stands on.
            done = reached.nonzero()[0]
            self._planes[done, 3, self._episodes.goals[done]] = 0.0

        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            restart = self._autoreset.nonzero()[0]
            if restart.size:
                # These environments ended on the last step: this step only resets them.
                terminated[restart] = False
                truncated[restart] = False
                reached[restart] = False
                rewards[restart] = 0.0
                self._reset_envs(restart)
            self._autoreset = terminated | truncated
            return self._observe(), rewards, terminated, truncated, self._info(reached)

        ended = terminated | truncated
        if not ended.any():
            return self._observe(), rewards, terminated, truncated, self._info(reached)
        which = ended.nonzero()[0]
        space = self.single_observation_space
        assert space.shape is not None  # a Box: its shape is known
        final_obs = np.zeros((self.num_envs, *space.shape), space.dtype)
        final_obs[which] = self._observe(which)
        final_info = self._info(reached)
        self._reset_envs(which)
        info = self._info(reached & ~ended)
        info.update(
            final_obs=final_obs, _final_obs=ended, final_info=final_info, _final_info=ended.copy()
        )
        return self._observe(), rewards, terminated, truncated, info

    def render(self) -> tuple[np.ndarray | str, ...] | None:
        """One frame per environment (a tuple): an RGB picture (uint8, H x W x 3) of its map,
        start, goal and agent for ``render_mode="rgb_array"``, text for ``"ansi"`` (see
        ``GridNavEnv.render``; no trail); None (with a warning) without a render mode."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() without a render mode; make the env with render_mode='rgb_array'"
            )
            return None
        if self._episodes.queue is None:
            raise GridbenchError("call reset() before render()")
        draw = episode_text if self.render_mode == "ansi" else draw_episode
        w, episodes = self.width, self._episodes
        return tuple(
            draw(
                episodes.grids[i],
                divmod(int(self._starts[i]), w),
                divmod(int(episodes.goals[i]), w),
                divmod(int(episodes.agents[i]), w),
            )
            for i in range(self.num_envs)
        )

    # -- cell-resolution state, for learners ------------------------------------------------------

    def grid_observation(self) -> np.ndarray:
        """The current states as ``grid`` planes (num_envs, 4, H, W) float32, a fresh copy,
        whatever ``observation`` is: what a replay buffer of cell-resolution states stores."""
        return self._planes.reshape(self.num_envs, len(PLANES), self.height, self.width).copy()

    @property
    def agents(self) -> np.ndarray:
        """Agent cells as flat indices ``row * width + col`` (a copy)."""
        return self._episodes.agents.copy()

    @property
    def goals(self) -> np.ndarray:
        return self._episodes.goals.copy()

    @property
    def optimal(self) -> np.ndarray:
        """The optimum of every environment's scenario (a copy): the BFS shortest-path length
        for ``moves="4"``, the optimal cost under the model otherwise."""
        return self._episodes.optimal.copy()

    # -- helpers --------------------------------------------------------------------------------

    def _check_actions(self, actions: Any) -> np.ndarray:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or actions.dtype.kind not in "iu":
            raise ValueError(
                f"actions must be an integer array of shape ({self.num_envs},), "
                f"got {actions.dtype} {actions.shape}"
            )
        actions = actions.astype(np.int64, copy=False)
        # One comparison: negative actions are huge as unsigned.
        names = self._action_names
        bad = actions.view(np.uint64) >= len(names)
        if bad.any():
            i = int(bad.nonzero()[0][0])
            raise ValueError(
                f"actions must be in 0..{len(names) - 1} ({', '.join(names)}); environment {i} "
                f"got {int(actions[i])}"
            )
        return actions

    def _move(self, which: np.ndarray, old: np.ndarray, new: np.ndarray) -> None:
        """Move the agents of environments ``which`` from cells ``old`` to ``new`` in the
        observation planes (in place)."""
        planes = self._planes.reshape(-1)
        cells = self._cells
        base = which * (len(PLANES) * cells)
        planes[base + old] = 1.0  # the cell left behind is background again
        planes[base + 2 * cells + old] = 0.0
        planes[base + new] = 0.0
        planes[base + 2 * cells + new] = 1.0

    def _prepare(self, batch: ScenarioBatch) -> ScenarioBatch:
        """Render the first planes of a whole batch of scenarios at once, as it is drawn."""
        planes = grid_planes_batch(batch.grids, batch.starts, batch.goals)
        return replace(batch, planes=planes.reshape(len(batch), len(PLANES), self._cells))

    def _reset_envs(self, which: np.ndarray) -> None:
        """Give the environments ``which`` new scenarios from the queue."""
        batch = self._episodes.reset(which)
        if batch is not None:
            self._planes[which] = batch.planes
            self._starts[which] = batch.starts

    def _observe(self, which: np.ndarray | None = None) -> np.ndarray:
        planes = self._planes if which is None else self._planes[which]
        planes = planes.reshape(len(planes), len(PLANES), self.height, self.width)
        obs = encode_observation(
            planes, self.observation, self.image_size, self.dtype, self.flatten
        )
        # Fresh arrays on every call: never a view of the planes kept up to date in place.
        return obs.copy() if np.may_share_memory(obs, self._planes) else obs

    def _info(self, reached: np.ndarray) -> dict[str, Any]:
        every = np.ones(self.num_envs, dtype=np.bool_)  # one mask: every key is set everywhere
        return {
            "optimal": self._episodes.optimal.copy(),
            "steps": self._episodes.steps.copy(),
            "reached": reached.copy(),
            "_optimal": every,
            "_steps": every,
            "_reached": every,
        }
