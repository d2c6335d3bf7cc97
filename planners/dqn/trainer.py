"""The trainers of the four models: what ``gridbench train dqn|p-dqn|n-dqn|pn-dqn`` runs.

Each is a ``gridbench.api.Trainer`` registered under the ``gridbench.trainers`` entry-point
group (``DQN_TRAINER``, ``P_DQN_TRAINER``, ``N_DQN_TRAINER``, ``PN_DQN_TRAINER``), a thin layer
over ``planners.dqn.train.train``: it turns ``--set FIELD=VALUE`` settings into the model's
``DQNConfig``, trains, and answers one line. Importing this module imports no torch.

Settings (all strings, as ``--set`` gives them):

- every field of the model's config (``planners.dqn.config``): ``depth``, ``lr``,
  ``num_envs``, ``threads`` (torch threads, also the CPUs a sweep reserves per training), ...;
- ``obs``: the observation, ``grid`` (default) or ``image`` (the paper's 80 x 80 input);
- ``paper``: ``true`` trains with the paper-exact loop (one environment, one gradient step of
  32 samples per step) instead of the faster default ``planners.dqn.config.FAST``;
- ``device``: ``cpu`` (the only one in this version).

The weights go where the model's planner looks for them (``checkpoint.default_path``), or to
``out``. A checkpoint there from the same settings and budget is kept and reported as already
trained; a saved training state from the same settings is resumed; ``restart`` ignores both.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from gridbench.api import TrainingSpec
from gridbench.errors import GridbenchError
from gridbench.training import SettingError, check_settings, check_steps
from planners.dqn.config import FAST, MODELS, DQNConfig, config_from, parse_value

#: Settings that are not config fields, with their defaults.
RUN_SETTINGS: dict[str, Any] = {"obs": "grid", "paper": False, "device": "cpu"}


@dataclass(frozen=True)
class DQNTrainer:
    """``gridbench train MODEL``: trains one of the four models (see the module docstring)."""

    model: str

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"no DQN model {self.model!r}; known: {', '.join(MODELS)}")

    def setting_names(self) -> list[str]:
        """The names ``--set`` accepts."""
        config_fields = [f.name for f in fields(MODELS[self.model]) if f.name != "model"]
        return [*config_fields, *RUN_SETTINGS]

    def parse(
        self, settings: Mapping[str, Any] | None = None, steps: int | None = None
    ) -> tuple[DQNConfig, dict[str, Any]]:
        """(the config, the run settings obs/paper/device) from ``--set`` settings and
        ``--steps``; raises ``SettingError`` naming the setting at fault."""
        settings = dict(settings or {})
        check_settings(self.model, settings, self.setting_names())
        run = dict(RUN_SETTINGS)
        for key in RUN_SETTINGS:
            if key in settings:
                run[key] = settings.pop(key)
        try:
            if isinstance(run["paper"], str):
                run["paper"] = parse_value(run["paper"], "bool")
        except ValueError as exc:
            raise SettingError(f"{self.model}: setting paper: {exc}") from None
        if not isinstance(run["paper"], bool):
            raise SettingError(f"{self.model}: setting paper must be true or false")
        if run["obs"] not in ("grid", "image"):
            raise SettingError(
                f"{self.model}: setting obs must be grid or image, got {run['obs']!r}"
            )
        if run["device"] != "cpu":
            raise SettingError(
                f"{self.model}: training runs on the CPU in this version (device=cpu), "
                f"got device={run['device']!r}"
            )
        overrides: dict[str, Any] = {} if run["paper"] else dict(FAST)
        overrides.update(settings)
        if check_steps(self.model, steps) is not None:
            overrides["total_steps"] = steps
        try:
            config = config_from(self.model, overrides)
        except GridbenchError as exc:
            message = str(exc)
            if not message.startswith(self.model):
                message = f"{self.model}: {message}"
            raise SettingError(message) from None
        return config, run

    def threads(self, settings: Mapping[str, Any] | None = None) -> int:
        """CPU threads one training with these settings uses (its ``threads`` setting)."""
        config, _ = self.parse(settings)
        return max(1, int(config.threads))

    def train(
        self,
        spec: TrainingSpec,
        *,
        seed: int = 0,
        steps: int | None = None,
        settings: Mapping[str, Any] | None = None,
        out: str | None = None,
        restart: bool = False,
        progress: bool | None = None,
    ) -> str:
        """Train on the map distribution of ``spec``'s suite; returns one line saying what was
        done. A suite whose movement model is not ``"4"`` is refused (GridbenchError): the
        models have the paper's 4 actions."""
        if spec.moves != "4":
            raise GridbenchError(
                f"{self.model} has 4 actions (the 2019 paper's MDP) and cannot train on "
                f"{spec.name}, whose movement model is {spec.moves}"
            )
        config, run = self.parse(settings, steps)
        try:
            from planners.dqn.train import train
        except ImportError as exc:
            raise GridbenchError(f"training needs the learn extra (torch): {exc}") from None
        result = train(
            config,
            spec,
            observation=run["obs"],
            seed=seed,
            device=run["device"],
            out=out,
            restart=restart,
            progress=progress,
        )
        what = f"{self.model} ({run['obs']}, seed {seed})"
        m = result.metrics
        scores = (
            f"held-out success {m.get('eval_success', float('nan')):.3f}, "
            f"accuracy {m.get('eval_accuracy', float('nan')):.3f}"
        )
        if result.already:
            return (
                f"{what} already trained {result.steps} steps on {spec.name} with these "
                f"settings: {scores} -> {result.path} (--restart trains it again)"
            )
        resumed = f" (resumed at step {result.resumed_from})" if result.resumed_from else ""
        return (
            f"{what} trained {result.steps} steps on {spec.name}{resumed}: {scores} -> "
            f"{result.path} (curves {result.curves})"
        )


DQN_TRAINER = DQNTrainer("dqn")
P_DQN_TRAINER = DQNTrainer("p-dqn")
N_DQN_TRAINER = DQNTrainer("n-dqn")
PN_DQN_TRAINER = DQNTrainer("pn-dqn")
