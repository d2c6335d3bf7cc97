"""``gridbench train neural-astar``: the trainer registered under ``gridbench.trainers``.

A thin layer over ``planners.neural_astar.train.train``: ``--set FIELD=VALUE`` settings become a
``TrainConfig`` (``epochs``, ``batch_size``, ``lr``, ``tmax``, ``g_ratio``, ``augment``,
``starts_per_map``, ``precision``, ``threads``, ``valid_starts``, ``demonstration``,
``lr_schedule``, ``holdout_maps``, ``select``, ``average``); ``--steps N`` stops after N
batches (state saved, resumable). Importing this module imports no torch.
"""

from __future__ import annotations

import typing
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

from gridbench.api import ConfigError
from gridbench.errors import GridbenchError, close_matches


class SettingError(ConfigError, GridbenchError):
    """A bad ``--set`` for neural-astar."""


def _parse(settings: Mapping[str, Any] | None):
    from planners.neural_astar.train import TrainConfig

    settings = dict(settings or {})
    hints = typing.get_type_hints(TrainConfig)
    known = [f.name for f in fields(TrainConfig)]
    values: dict[str, Any] = {}
    for key, raw in settings.items():
        if key not in known:
            raise SettingError(
                f"neural-astar: unknown setting {key!r}{close_matches(str(key), known)} "
                f"(settings: {', '.join(known)})"
            )
        hint = hints[key]
        try:
            if hint is int:
                value: Any = int(raw) if isinstance(raw, str) else raw
            elif hint is float:
                value = float(raw) if isinstance(raw, str) else raw
            else:
                allowed = typing.get_args(hint)
                if raw not in allowed:
                    raise ValueError(f"must be one of {', '.join(allowed)}")
                value = raw
        except ValueError as exc:
            reason = str(exc) if "must be" in str(exc) else f"must be {hint.__name__}"
            raise SettingError(f"neural-astar: setting {key}={raw!r}: {reason}") from None
        values[key] = value
    try:
        return TrainConfig(**values)
    except (TypeError, ValueError) as exc:
        raise SettingError(f"neural-astar: {exc}") from None


class NeuralAstarTrainer:
    """``gridbench train neural-astar --suite SUITE`` (a ``moves: moore`` planning-dataset
    suite): trains on its dataset's train split, validates each epoch on the valid split."""

    def threads(self, settings: Mapping[str, str] | None = None) -> int:
        return _parse(settings).threads

    def train(
        self,
        suite: Any,
        *,
        seed: int = 0,
        steps: int | None = None,
        settings: Mapping[str, str] | None = None,
        out: str | None = None,
        restart: bool = False,
        progress: bool | None = None,
    ) -> str:
        cfg = _parse(settings)
        if steps is not None and (isinstance(steps, bool) or steps < 1):
            raise SettingError(f"neural-astar: steps must be an integer >= 1, got {steps!r}")
        try:
            from planners.neural_astar.train import train
        except ImportError as exc:
            raise GridbenchError(f"training needs the learn extra (torch): {exc}") from None
        result = train(
            cfg, suite, seed=seed, out=out, restart=restart, progress=progress, max_steps=steps
        )
        m = result.metrics

        def fig(key: str) -> str:
            value = m.get(key)
            return f"{value:.3f}" if isinstance(value, int | float) else "n/a"

        scores = f"valid Opt {fig('opt')}, Exp {fig('exp')}, Hmean {fig('hmean')}"
        if result.already:
            return (
                f"neural-astar (seed {seed}) already trained {result.epochs} epochs on "
                f"{suite.name} with these settings: {scores} -> {result.path} (--restart trains "
                "it again)"
            )
        resumed = f" (resumed at batch {result.resumed_from})" if result.resumed_from else ""
        done = "trained" if result.epochs >= cfg.epochs else "stopped after"
        return (
            f"neural-astar (seed {seed}) {done} {result.steps} batches ({result.epochs} epochs, "
            f"{result.wall_s:.0f} s) on {suite.name}{resumed}: {scores} -> {result.path}"
        )


NEURAL_ASTAR_TRAINER = NeuralAstarTrainer()
