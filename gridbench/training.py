"""One training, by trainer name: the task a sweep (``gridbench train A,B --seeds ...``) sends
to each worker process or Ray task of the execution layer."""

from __future__ import annotations

from typing import Any


def train_one(
    trainer: str,
    suite: str,
    seed: int,
    steps: int | None,
    settings: dict[str, Any],
    restart: bool,
) -> str:
    """Train ``trainer`` (a ``gridbench.trainers`` name) on ``suite`` (a path or name) with
    ``seed``; returns the trainer's one-line summary."""
    from gridbench import registry
    from gridbench.suite import load_suite

    return registry.trainer(trainer).train(
        load_suite(suite),
        seed=seed,
        steps=steps,
        settings=settings,
        restart=restart,
        progress=False,
    )
