"""A Stable-Baselines3 model as a planner: ``sb3`` rolls out a model trained on the gymnasium
env (``gridbench/GridNav-v0``) greedily on the query map, up to the suite's step limit.

Config (the suite's ``planners: sb3: {...}``, or ``gridbench run --checkpoint sb3=model.zip``):

- ``checkpoint`` (required): the ``.zip`` that ``model.save(...)`` wrote (without it the
  planner is ``Untrained`` on a suite, so ``--planners all`` lists it apart; a path that is not
  a file is a ConfigError naming the key);
- ``algorithm``: ``PPO``, ``A2C`` or ``DQN`` (stable_baselines3's names; its other algorithms,
  SAC, TD3 and DDPG, act in continuous spaces and cannot drive the env's discrete actions).
  Default: read from the zip: a DQN policy is DQN's; an actor-critic policy is PPO's where the
  zip holds PPO's settings (``clip_range``), else A2C's. SB3 itself records no algorithm name;
  given, it must agree with the zip;
- what the env was made with, to build the observation the model was trained on:
  ``observation`` (``grid``, the default, or ``image``), ``image_size`` (80), ``dtype``
  (``float32`` or ``uint8``) and ``flatten``; ``dtype`` and ``flatten`` default to the model's
  observation space (its dtype; whether it is one axis);
- ``threads``: torch threads for inference (1: the runner runs one planner per worker).

The rollout is the env's episode: from the start, one greedy action (``deterministic=True``)
per step, moved by the MDP's own step (``gridbench.rl.mdp.GridMDP``) under ``problem.moves``,
observed as the env observes (``gridbench.rl.observations``). It stops on entering the goal
(the path is the cells visited), on a crash (a move into an obstacle or off the map, or an
illegal diagonal: the env ends the episode there) or after ``budget.max_steps`` moves; the last
two give no path, with ``failure`` (and ``info["outcome"]``) saying which. The runner grades the
path as every planner's.

The factory declares a rollout, the zip's digest (``gridbench.training.file_digest``: part of
the run's identity, so a retrained model is a new run) and the model's training steps
(``num_timesteps``); its training time is None: SB3 does not save it, and neither does it
save what the model was trained on (the maps or suite), so ``Declaration.trained_on`` stays
empty and the leaderboard says "unknown" beside it. A model whose actions or
observation do not fit the suite (another movement model, another map size) is ``Untrained``
for it, with the reason.

The zip is loaded safely: its ``data`` is read as JSON and none of its pickled entries is
unpickled (SB3's ``custom_objects`` stand in for every one): the policy class (one of SB3's
own, named in the JSON), the spaces and the ``policy_kwargs`` are rebuilt from their readable
parts, and the weights are read by SB3 with ``torch.load(weights_only=True)``. Only the policy
is built (no replay or rollout buffer).

torch and stable_baselines3 (the ``learn`` extra) are needed: without either this module fails
to import with ModuleNotFoundError, so the registry lists ``sb3`` as unavailable with the extra
to install. stable_baselines3 itself is imported by the factory (it imports gymnasium).
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch  # the learn extra: without it this module does not import (sb3 is unavailable)

from gridbench.api import (
    Budget,
    ConfigError,
    Declaration,
    Declared,
    PlanResult,
    Problem,
    SuiteInfo,
    Untrained,
    parse_config,
    suite_aware,
)
from gridbench.errors import GridbenchError, close_matches
from gridbench.rl.mdp import ACTION_NAMES, GridMDP, blocked_cells
from gridbench.rl.observations import (
    DTYPES,
    IMAGE_SIZE,
    OBSERVATIONS,
    PLANE_ON,
    encode_observation,
    grid_planes_batch,
    observation_shape,
)
from gridbench.training import file_digest

# stable_baselines3 (the learn extra) is imported by the factory, as it imports gymnasium, which
# no planner module imports when it is loaded; without it this module fails to import all the
# same, so the registry lists sb3 as unavailable ("pip install 'gridbench[learn]'").
if importlib.util.find_spec("stable_baselines3") is None:
    raise ModuleNotFoundError("No module named 'stable_baselines3'", name="stable_baselines3")

NAME = "sb3"

#: The algorithms whose models can act in the env, by the kind of policy they save.
ALGORITHMS: dict[str, str] = {"PPO": "actor-critic", "A2C": "actor-critic", "DQN": "q"}

#: stable_baselines3's algorithms for continuous action spaces.
CONTINUOUS = ("SAC", "TD3", "DDPG")

#: The policy classes a zip may name (module, class) and the kind of each.
POLICIES: dict[tuple[str, str], str] = {
    ("stable_baselines3.common.policies", "ActorCriticPolicy"): "actor-critic",
    ("stable_baselines3.common.policies", "ActorCriticCnnPolicy"): "actor-critic",
    ("stable_baselines3.dqn.policies", "DQNPolicy"): "q",
    ("stable_baselines3.dqn.policies", "CnnPolicy"): "q",
}

#: Where a class named in ``policy_kwargs`` may come from (activations, optimisers, extractors).
KWARG_CLASS_MODULES = ("torch.nn.", "torch.optim.", "stable_baselines3.")

#: Why a rollout returned no path (``info["outcome"]`` -> ``PlanResult.failure``).
FAILURES = {
    "crash": "the rollout moved into an obstacle or off the map",
    "step-limit": "the rollout reached the step limit before the goal",
}


@dataclass(frozen=True)
class SB3Config:
    """Settings of ``sb3`` (the suite's ``planners: sb3: {...}``)."""

    checkpoint: str | None = None
    """The model's .zip (``model.save(path)``); required."""
    algorithm: str | None = None
    """PPO, A2C or DQN; default: read from the zip."""
    observation: str = "grid"
    """The env's ``observation``: ``grid`` or ``image``."""
    image_size: int = IMAGE_SIZE
    """The env's ``image_size`` (for ``observation: image``)."""
    dtype: str | None = None
    """The env's ``dtype``: ``float32`` or ``uint8``; default: the model's."""
    flatten: bool | None = None
    """The env's ``flatten``; default: whether the model's observation space is one axis."""
    threads: int = 1
    """Torch threads for inference."""

    def __post_init__(self) -> None:
        if self.observation not in OBSERVATIONS:
            raise ValueError(
                f"config key 'observation' must be {' or '.join(OBSERVATIONS)}, "
                f"got {self.observation!r}"
            )
        if self.dtype is not None and self.dtype not in DTYPES:
            raise ValueError(
                f"config key 'dtype' must be {' or '.join(DTYPES)}, got {self.dtype!r}"
            )
        if self.image_size < 1:
            raise ValueError(f"config key 'image_size' must be >= 1, got {self.image_size}")
        if not 1 <= self.threads <= 256:
            raise ValueError(f"config key 'threads' must be in 1..256, got {self.threads}")


@dataclass(frozen=True)
class Model:
    """What the zip holds, read without unpickling anything."""

    algorithm: str
    policy_class: type
    shape: tuple[int, ...]
    dtype: str
    actions: int
    policy_kwargs: dict[str, Any]
    use_sde: bool
    num_timesteps: int | None


def _error(message: str) -> ConfigError:
    return ConfigError(f"planner {NAME!r}: {message}"[:300])


#: How to give ``sb3`` its model (the end of every "no checkpoint" message).
HOW = (
    "train a Stable-Baselines3 model on gridbench/GridNav-v0, model.save('model.zip'), and "
    "pass it: --checkpoint sb3=model.zip (or planners: sb3: {checkpoint: model.zip})"
)


def _checkpoint(cfg: SB3Config, suite: SuiteInfo | None) -> Path:
    """The config's checkpoint file. Without one the planner has no model: ``Untrained`` on a
    suite (``--planners all`` lists it apart, as learners without weights), ConfigError outside
    one; a checkpoint that is not a file is a ConfigError."""
    if cfg.checkpoint is None:
        if suite is not None:
            raise Untrained(f"sb3 has no model (config key 'checkpoint'): {HOW}")
        raise _error(f"config key 'checkpoint' is required: {HOW}")
    path = Path(cfg.checkpoint)
    if not path.is_file():
        raise _error(f"config key 'checkpoint': {cfg.checkpoint} not found")
    return path


def _read_data(path: Path) -> dict[str, Any]:
    """The zip's ``data`` entry as JSON (nothing unpickled)."""
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if "data" not in names or "policy.pth" not in names:
                raise _error(
                    f"checkpoint {path} is not a Stable-Baselines3 model (no data or policy.pth "
                    "in the zip; save it with model.save)"
                )
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _error(f"checkpoint {path} is not a Stable-Baselines3 model zip: {exc}") from None
    if not isinstance(data, dict):
        raise _error(f"checkpoint {path}: its data is not a JSON object")
    return data


def _readable(data: dict[str, Any], key: str, path: Path) -> dict[str, Any]:
    entry = data.get(key)
    if not isinstance(entry, dict):
        raise _error(f"checkpoint {path}: no {key} in the model's data")
    return entry


def _policy_class(data: dict[str, Any], path: Path) -> tuple[type, str]:
    """The policy class the zip names (one of ``POLICIES``), and its kind."""
    entry = _readable(data, "policy_class", path)
    module = entry.get("__module__")
    found = re.match(r"<function (\w+)\.__init__ ", str(entry.get("__init__", "")))
    name = found.group(1) if found else "?"
    kind = POLICIES.get((module, name))
    if kind is None:
        known = ", ".join(n for _, n in POLICIES)
        raise _error(
            f"checkpoint {path}: its policy class {module}.{name} is none of {known} "
            "(the policies of PPO, A2C and DQN that act on the env's observations)"
        )
    return getattr(importlib.import_module(str(module)), name), kind


def _numbers(text: Any) -> list[float]:
    return [float(n) for n in re.findall(r"-?\d+(?:\.\d*)?(?:e[-+]?\d+)?", str(text))]


def _observation(data: dict[str, Any], path: Path) -> tuple[tuple[int, ...], str]:
    """The model's observation space (shape, dtype): a Box of the env's (0 to 1 as float32,
    0 to 255 as uint8)."""
    entry = _readable(data, "observation_space", path)
    dtype = str(entry.get("dtype"))
    shape = entry.get("_shape")
    if (
        "Box" not in str(entry.get(":type:"))
        or dtype not in DTYPES
        or not isinstance(shape, list)
        or not all(isinstance(n, int) and n > 0 for n in shape)
    ):
        raise _error(
            f"checkpoint {path}: the model observes {entry.get(':type:')} of {dtype} "
            f"{shape}, not the env's planes (a Box of {' or '.join(DTYPES)})"
        )
    for bound, value in (("low", 0.0), ("high", float(PLANE_ON[dtype]))):
        if any(n != value for n in _numbers(entry.get(bound, ""))):
            raise _error(
                f"checkpoint {path}: the model's observations have {bound} bounds other than "
                f"{value:g}; the env's {dtype} planes are 0 to {PLANE_ON[dtype]}"
            )
    return tuple(shape), dtype


def _actions(data: dict[str, Any], path: Path) -> int:
    entry = _readable(data, "action_space", path)
    kind = str(entry.get(":type:"))
    try:
        n, start = int(str(entry.get("n"))), int(str(entry.get("start", "0")))
    except ValueError:
        n, start = 0, -1
    if "Discrete" not in kind or "MultiDiscrete" in kind or n < 1 or start != 0:
        raise _error(
            f"checkpoint {path}: the model acts in {kind}, not the env's Discrete(4) or "
            "Discrete(8) actions"
        )
    return n


def _kwarg(value: Any, key: str, path: Path) -> Any:
    """A ``policy_kwargs`` value as the JSON kept it; a class, kept as its repr, imported from
    ``KWARG_CLASS_MODULES`` only."""
    if not isinstance(value, str) or not value.startswith("<"):
        return value
    found = re.fullmatch(r"<class '([\w.]+)\.(\w+)'>", value)
    if found and found.group(1).startswith(KWARG_CLASS_MODULES):
        try:
            return getattr(importlib.import_module(found.group(1)), found.group(2))
        except (ImportError, AttributeError):
            pass
    raise _error(f"checkpoint {path}: policy_kwargs {key!r} is {value[:80]}, which is not rebuilt")


def _policy_kwargs(data: dict[str, Any], path: Path) -> dict[str, Any]:
    entry = data.get("policy_kwargs") or {}
    if not isinstance(entry, dict):
        raise _error(f"checkpoint {path}: its policy_kwargs are not a mapping")
    kwargs = {k: _kwarg(v, k, path) for k, v in entry.items() if not k.startswith(":")}
    kwargs.pop("device", None)
    net_arch = kwargs.get("net_arch")
    if isinstance(net_arch, list) and net_arch and isinstance(net_arch[0], dict):
        kwargs["net_arch"] = net_arch[0]  # the format of SB3 < 1.8, as SB3's own load reads it
    return kwargs


def read_model(path: Path, data: dict[str, Any], algorithm: str | None) -> Model:
    """What ``path`` holds (``data``: its JSON), with the algorithm checked (or inferred: see
    the module's doc)."""
    policy_class, kind = _policy_class(data, path)
    inferred = "DQN" if kind == "q" else "PPO" if "clip_range" in data else "A2C"
    if algorithm is not None:
        if algorithm in CONTINUOUS:
            raise _error(
                f"config key 'algorithm': {algorithm} acts in continuous action spaces; the "
                f"env's actions are discrete: {', '.join(ALGORITHMS)}"
            )
        if algorithm not in ALGORITHMS:
            hint = (
                f"; did you mean {algorithm.upper()!r}?"
                if algorithm.upper() in ALGORITHMS
                else close_matches(algorithm, ALGORITHMS, quote=True)
            )
            raise _error(
                f"config key 'algorithm': {algorithm!r} is none of {', '.join(ALGORITHMS)}{hint}"
            )
        if algorithm != inferred:
            raise _error(
                f"config key 'algorithm': checkpoint {path} holds a {inferred} model (policy "
                f"{policy_class.__name__}), not {algorithm}"
            )
    shape, dtype = _observation(data, path)
    steps = data.get("num_timesteps")
    return Model(
        algorithm=inferred,
        policy_class=policy_class,
        shape=shape,
        dtype=dtype,
        actions=_actions(data, path),
        policy_kwargs=_policy_kwargs(data, path),
        use_sde=bool(data.get("use_sde", False)),
        num_timesteps=steps if isinstance(steps, int) and not isinstance(steps, bool) else None,
    )


def load_policy(path: Path, data: dict[str, Any], model: Model) -> Any:
    """The model's policy with its weights, on the CPU, in evaluation mode."""
    from gymnasium import spaces
    from stable_baselines3.common.save_util import load_from_zip_file

    box = spaces.Box(0, PLANE_ON[model.dtype], shape=model.shape, dtype=np.dtype(model.dtype))
    discrete = spaces.Discrete(model.actions)
    # Every pickled entry is replaced, so SB3 unpickles none of them.
    custom: dict[str, Any] = {
        key: None
        for key, value in data.items()
        if isinstance(value, dict) and ":serialized:" in value
    }
    custom.update(policy_class=model.policy_class, observation_space=box, action_space=discrete)
    custom.update(policy_kwargs=model.policy_kwargs)
    _, params, _ = load_from_zip_file(path, custom_objects=custom, device="cpu")
    if not isinstance(params, dict) or "policy" not in params:
        raise _error(f"checkpoint {path}: no policy weights in the zip")
    extra = {"use_sde": model.use_sde} if model.algorithm != "DQN" else {}
    try:
        policy = model.policy_class(box, discrete, lambda _: 0.0, **extra, **model.policy_kwargs)
        policy.load_state_dict(params["policy"])
    except (TypeError, ValueError, RuntimeError, KeyError) as exc:
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise _error(f"checkpoint {path}: its policy cannot be rebuilt: {text}") from None
    policy.set_training_mode(False)
    # Warm up (torch's first call is slow): the factory's time, not the first query's.
    policy.predict(np.zeros(model.shape, dtype=model.dtype), deterministic=True)
    return policy


class SB3Planner:
    """A Stable-Baselines3 policy rolled out greedily on the query map."""

    def __init__(self, path: Path, model: Model, policy: Any, cfg: SB3Config) -> None:
        self.path = path
        self.model = model
        self.policy = policy
        self.observation = cfg.observation
        self.image_size = cfg.image_size
        self.dtype = cfg.dtype or model.dtype
        self.flatten = len(model.shape) == 1 if cfg.flatten is None else cfg.flatten
        self._mdps: dict[tuple[int, int, int, str], GridMDP] = {}

    def fit(self, height: int, width: int, moves: str) -> str:
        """Why this model cannot plan on ``height`` x ``width`` maps under ``moves`` ("" where
        it can); a ConfigError where the config's ``observation`` is not the model's."""
        actions = len(ACTION_NAMES[moves])
        if self.model.actions != actions:
            return (
                f"{self.path.name} has {self.model.actions} actions; movement model {moves!r} "
                f"has {actions}: train a model on an env made with moves={moves!r}"
            )
        shape = self._shape(self.observation, height, width)
        if shape == self.model.shape:
            return ""
        other = [o for o in OBSERVATIONS if self._shape(o, height, width) == self.model.shape]
        if other:
            raise _error(
                f"config key 'observation' is {self.observation!r}, but {self.path} observes "
                f"{list(self.model.shape)}, the env's observation={other[0]!r} on "
                f"{height}x{width} maps: set observation: {other[0]}"
            )
        got = f"{list(shape)}" if shape else "no observation"
        return (
            f"{self.path.name} observes {list(self.model.shape)}; {height}x{width} maps give "
            f"{got} with observation={self.observation!r}: train a model on this suite's maps"
        )

    def _shape(self, observation: str, height: int, width: int) -> tuple[int, ...] | None:
        try:
            return observation_shape(observation, height, width, self.image_size, self.flatten)
        except GridbenchError:  # an image too small for the map
            return None

    def _mdp(self, height: int, width: int, limit: int, moves: str) -> GridMDP:
        key = (height, width, limit, moves)
        if key not in self._mdps:
            self._mdps = {key: GridMDP(height, width, limit, moves=moves)}
        return self._mdps[key]

    def _act(self, grid: np.ndarray, agents: np.ndarray, goals: np.ndarray) -> np.ndarray:
        planes = grid_planes_batch(grid, agents, goals)
        obs = encode_observation(
            planes, self.observation, self.image_size, self.dtype, self.flatten
        )
        actions, _ = self.policy.predict(obs, deterministic=True)
        return np.asarray(actions, dtype=np.int64).reshape(1)

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        grid = np.asarray(problem.grid, dtype=np.bool_)
        height, width = grid.shape
        why = self.fit(height, width, problem.moves)
        if why:
            raise GridbenchError(why)
        limit = budget.max_steps if budget.max_steps is not None else height * width
        info: dict[str, Any] = {"algorithm": self.model.algorithm, "observation": self.observation}
        if problem.start == problem.goal:
            return PlanResult(path=[problem.start], steps=0, info={"outcome": "reach", **info})
        mdp = self._mdp(height, width, int(limit), problem.moves)
        grids = grid[None]
        blocked = blocked_cells(grids)
        agents = np.array([problem.start[0] * width + problem.start[1]], dtype=np.int64)
        goals = np.array([problem.goal[0] * width + problem.goal[1]], dtype=np.int64)
        steps = np.zeros(1, dtype=np.int64)
        path = [problem.start]
        outcome = "step-limit"
        while True:
            t = mdp.step(blocked, agents, goals, steps, self._act(grids, agents, goals))
            agents, steps = t.next_agents, t.steps
            if t.crashed[0]:
                outcome = "crash"
                break
            path.append(divmod(int(agents[0]), width))
            if t.reached[0]:
                outcome = "reach"
                break
            if t.truncated[0]:
                break
        n = int(steps[0])
        info["outcome"] = outcome
        if outcome != "reach":
            return PlanResult(path=None, steps=n, info=info, failure=FAILURES[outcome])
        return PlanResult(path=path, steps=n, info=info)


@suite_aware
def make(suite: SuiteInfo | None, **config: Any) -> Declared:
    """Stable-Baselines3 model (PPO, A2C, DQN) rolled out greedily; needs checkpoint: model.zip."""
    import stable_baselines3  # noqa: F401 (looked up above; loaded only for a planner)

    cfg = parse_config(SB3Config, config, NAME)
    path = _checkpoint(cfg, suite)
    data = _read_data(path)
    model = read_model(path, data, cfg.algorithm)
    if cfg.dtype is not None and cfg.dtype != model.dtype:
        raise _error(f"config key 'dtype': {path} observes {model.dtype}, not {cfg.dtype}")
    if cfg.flatten is not None and cfg.flatten != (len(model.shape) == 1):
        raise _error(
            f"config key 'flatten' is {cfg.flatten}, but {path} observes {list(model.shape)}, "
            f"{'not ' if cfg.flatten else ''}one axis"
        )
    torch.set_num_threads(cfg.threads)
    planner = SB3Planner(path, model, load_policy(path, data, model), cfg)
    if suite is not None:
        height, width = suite.distribution.get("height"), suite.distribution.get("width")
        why = planner.fit(height, width, suite.moves) if height and width else ""
        if why:
            raise Untrained(why)
    declaration = Declaration(
        rollout=True,
        weights=file_digest(path),
        weights_path=str(path.resolve()),
        train_steps=model.num_timesteps,
        train_time_s=None,  # SB3 saves no training time in the zip
        trained_on={},  # nor what it was trained on: unknown
    )
    return Declared(planner, declaration)
