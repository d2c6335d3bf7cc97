"""``gridbench train neural-astar``: the trainer registered under ``gridbench.trainers``.

A thin layer over ``planners.neural_astar.train.train``: ``--set FIELD=VALUE`` settings become a
``TrainConfig`` (``epochs``, ``batch_size``, ``lr``, ``tmax``, ``g_ratio``, ``augment``,
``starts_per_map``, ``precision``, ``threads``, ``valid_starts``, ``demonstration``,
``lr_schedule``, ``holdout_maps``, ``select``, ``average``); ``--steps N`` stops after N
batches (state saved, resumable). Importing this module imports no torch.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from gridbench.api import TrainingSpec
from gridbench.errors import GridbenchError
from gridbench.training import SettingError, check_steps, parse_settings  # noqa: F401 (re-exported)

NAME = "neural-astar"


def _parse(settings: Mapping[str, Any] | None):
    from planners.neural_astar.train import TrainConfig

    return parse_settings(TrainConfig, settings, NAME)


class NeuralAstarTrainer:
    """``gridbench train neural-astar --suite SUITE`` (a ``moves: moore`` planning-dataset
    suite): trains on its dataset's train split, validates each epoch on the valid split."""

    def threads(self, settings: Mapping[str, str] | None = None) -> int:
        return _parse(settings).threads

    def train(
        self,
        spec: TrainingSpec,
        *,
        seed: int = 0,
        steps: int | None = None,
        settings: Mapping[str, str] | None = None,
        out: str | None = None,
        restart: bool = False,
        progress: bool | None = None,
    ) -> str:
        cfg = _parse(settings)
        check_steps(NAME, steps)
        try:
            from planners.neural_astar.train import train
        except ImportError as exc:
            raise GridbenchError(f"training needs the learn extra (torch): {exc}") from None
        result = train(
            cfg, spec, seed=seed, out=out, restart=restart, progress=progress, max_steps=steps
        )
        m = result.metrics

        def fig(key: str) -> str:
            value = m.get(key)
            return f"{value:.3f}" if isinstance(value, int | float) else "n/a"

        scores = f"valid Opt {fig('opt')}, Exp {fig('exp')}, Hmean {fig('hmean')}"
        if result.already:
            return (
                f"neural-astar (seed {seed}) already trained {result.epochs} epochs on "
                f"{spec.name} with these settings: {scores} -> {result.path} (--restart trains "
                "it again)"
            )
        resumed = f" (resumed at batch {result.resumed_from})" if result.resumed_from else ""
        done = "trained" if result.epochs >= cfg.epochs else "stopped after"
        return (
            f"neural-astar (seed {seed}) {done} {result.steps} batches ({result.epochs} epochs, "
            f"{result.wall_s:.0f} s) on {spec.name}{resumed}: {scores} -> {result.path}"
        )


NEURAL_ASTAR_TRAINER = NeuralAstarTrainer()
