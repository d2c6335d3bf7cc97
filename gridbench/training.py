"""What every trainer shares: where checkpoints go, how their files are digested, and one
training by trainer name (the task a sweep, ``gridbench train A,B --seeds ...``, sends to each
worker process or Ray task of the execution layer)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

#: Where trained checkpoints go and are looked for (default ``checkpoints`` in the current folder).
CHECKPOINTS_ENV = "GRIDBENCH_CHECKPOINTS"


def checkpoint_dir() -> Path:
    """``$GRIDBENCH_CHECKPOINTS``, or ``checkpoints`` in the current folder."""
    return Path(os.environ.get(CHECKPOINTS_ENV) or "checkpoints")


def file_digest(path: str | Path) -> str:
    """The first 16 hex digits of a file's SHA-256 (a planner's weights digest)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()[:16]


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
