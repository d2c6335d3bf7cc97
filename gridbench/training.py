"""What every trainer shares: where checkpoints go, how their files are digested, and one
training by trainer name (the task a sweep, ``gridbench train A,B --seeds ...``, sends to each
worker process or Ray task of the execution layer)."""

from __future__ import annotations

import hashlib
import os
import signal
import threading
from pathlib import Path
from typing import Any

#: Where trained checkpoints go and are looked for (default ``checkpoints`` in the current folder).
CHECKPOINTS_ENV = "GRIDBENCH_CHECKPOINTS"
#: Set to another folder, or to nothing to ignore the checkpoints shipped in the package.
SHIPPED_ENV_VAR = "GRIDBENCH_SHIPPED_CHECKPOINTS"


def checkpoint_dir() -> Path:
    """``$GRIDBENCH_CHECKPOINTS``, or ``checkpoints`` in the current folder."""
    return Path(os.environ.get(CHECKPOINTS_ENV) or "checkpoints")


class StopFlag:
    """Ctrl-C / SIGTERM during a training: set ``requested`` (the trainer finishes its step,
    saves its state and stops) instead of raising in the middle of a step. A context manager;
    outside the main thread it installs nothing."""

    def __init__(self) -> None:
        self.requested = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> StopFlag:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.requested = True

    def __exit__(self, *exc: Any) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)


def shipped_dir(default: Path) -> Path | None:
    """Where a planner's shipped checkpoints are: ``default`` (its package folder), or
    ``$GRIDBENCH_SHIPPED_CHECKPOINTS`` where set (None where set to nothing)."""
    value = os.environ.get(SHIPPED_ENV_VAR)
    if value is None:
        return default
    return Path(value) if value else None


def state_path(path: str | Path) -> Path:
    """The resumable training state that goes with checkpoint ``path``."""
    path = Path(path)
    return path.with_name(path.stem + ".state")


def curves_path(path: str | Path) -> Path:
    """The training curves (CSV) that go with checkpoint ``path``."""
    return Path(path).with_suffix(".csv")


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
