"""Checkpoints: where they live, what they are called, and how they are saved and loaded.

A checkpoint is found from what it was trained on, never from the evaluation seed or count:
``checkpoints/<model>-<observation>-<distribution hash>.pt`` in the current folder, or under
``$GRIDBENCH_CHECKPOINTS``; failing that, the same name under ``planners/dqn/shipped/`` (the
checkpoints shipped with the package). Other training seeds than 0 add ``-seed<N>``. The hash
covers ``Suite.distribution()`` (generator, parameters, map size, distance limits, step limit),
so one checkpoint serves every suite that draws from that distribution, however many scenarios
it evaluates and with whatever seed.

The file is a ``torch.save`` of tensors and strings only, loaded with
``torch.load(weights_only=True)``: loading never unpickles code. It holds the Q network's and
E's weights and ``meta`` (JSON): model, config, observation kind, the training distribution and
its hash, the training suite's name and hash, steps, seed, wall time, package versions and the
final metrics. The resumable training state (replay, optimiser, target network, environments,
generators) is a second file next to it, ``<name>.state``, and the training curves are
``<name>.csv``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from gridbench import training
from gridbench.errors import GridbenchError
from gridbench.training import (  # noqa: F401 (re-exported)
    CHECKPOINTS_ENV,
    SHIPPED_ENV_VAR,
    checkpoint_dir,
    curves_path,
    state_path,
)

FORMAT = "gridbench-dqn-v1"
ENV_VAR = CHECKPOINTS_ENV


def distribution_hash(distribution: dict[str, Any]) -> str:
    """12 hex digits of sha256 over the canonical JSON of a suite's ``distribution()``
    (``gridbench.training.distribution_digest``, a ``TrainingSpec``'s
    ``distribution_digest``)."""
    return training.distribution_digest(distribution)


def checkpoint_name(
    model: str, observation: str, distribution: dict[str, Any], seed: int = 0
) -> str:
    """``<model>-<observation>-<hash>.pt`` for seed 0 (the one ``gridbench run`` uses), with
    ``-seed<N>`` before ``.pt`` for other training seeds."""
    tail = "" if seed == 0 else f"-seed{seed}"
    return f"{model}-{observation}-{distribution_hash(distribution)}{tail}.pt"


def default_path(model: str, observation: str, distribution: dict[str, Any], seed: int = 0) -> Path:
    return checkpoint_dir() / checkpoint_name(model, observation, distribution, seed)


#: Checkpoints shipped with the package (``python research/lv2019/report.py ship``).
SHIPPED_DIR = Path(__file__).resolve().parent / "shipped"


def shipped_dir() -> Path | None:
    return training.shipped_dir(SHIPPED_DIR)


def find(model: str, observation: str, distribution: dict[str, Any]) -> Path | None:
    """The checkpoint ``gridbench run`` uses: the user's own (``default_path``) if there is one,
    else the one shipped in the package (``$GRIDBENCH_SHIPPED_CHECKPOINTS`` set to nothing
    turns those off), else None."""
    folders = [checkpoint_dir(), shipped_dir()]
    for folder in (f for f in folders if f is not None):
        path = folder / checkpoint_name(model, observation, distribution)
        if path.is_file():
            return path
    return None


def suite_for(distribution: dict[str, Any], folder: str | Path = "suites") -> Path | None:
    """A suite file under ``folder`` whose distribution is ``distribution`` (for messages)."""
    return training.find_suite(distribution, folder)


def missing_message(
    model: str,
    observation: str,
    distribution: dict[str, Any],
    suite_name: str | None = None,
) -> str:
    """One line: no checkpoint for the suite (named ``suite_name``, drawing ``distribution``),
    what its maps are, and the ``gridbench train`` command that makes one, or why none can."""
    path = default_path(model, observation, distribution)
    suite = f"suite {suite_name}" if suite_name else "this suite"
    generator = distribution.get("generator")
    if generator is None:
        # A suite of map files (MovingAI, images, ROS maps) has no distribution to train on.
        return (
            f"no {model} checkpoint for {suite}: its maps come from files, and {model} trains on "
            f"a generated map distribution (a suite with map.generator); train on such a suite "
            f"with maps of the same size (gridbench train {model} --suite SUITE) and run this one "
            f"with --checkpoint {model}=PATH"
        )
    limit = distribution.get("max_steps")
    maps = (
        f"{generator} {distribution.get('height')}x{distribution.get('width')} maps"
        f" {distribution.get('params') or {}}, "
        + (f"max_steps {limit}" if limit is not None else "the default step limit")
    )
    found = suite_for(distribution)
    target = str(found) if found is not None else suite_name or "SUITE"
    obs = "" if observation == "grid" else f" --set obs={observation}"
    return (
        f"no {model} checkpoint for {suite} ({maps}) at {path}; make one with: "
        f"gridbench train {model} --suite {target}{obs}"
    )


def save(path: str | Path, tensors: dict[str, dict], meta: dict[str, Any]) -> None:
    """Write a checkpoint atomically: ``tensors`` maps a network's name to its state dict."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {"format": FORMAT, "meta": json.dumps(meta, sort_keys=True, default=str), **tensors}
    tmp = path.with_name(path.name + ".tmp")
    torch.save(blob, tmp)
    os.replace(tmp, path)


def load(path: str | Path) -> tuple[dict[str, dict], dict[str, Any]]:
    """(state dicts by network name, meta) of a checkpoint, loaded without unpickling code."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise GridbenchError(f"{path}: checkpoint not found")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a damaged file, or one that needs unpickling: refuse it
        first = str(exc).splitlines()[0] if str(exc) else ""
        raise GridbenchError(
            f"{path}: not a loadable checkpoint ({type(exc).__name__}: {first})"
        ) from None
    found = blob.get("format") if isinstance(blob, dict) else None
    prefix = FORMAT.rsplit("v", 1)[0]
    if isinstance(found, str) and found.startswith(prefix) and found != FORMAT:
        raise GridbenchError(
            f"{path}: checkpoint format {found} was made by another gridbench version; "
            f"this one reads {FORMAT}"
        )
    if found != FORMAT:
        raise GridbenchError(f"{path}: not a gridbench DQN checkpoint (format {FORMAT})")
    try:
        meta = json.loads(blob.pop("meta"))
        if not isinstance(meta, dict):
            raise ValueError("meta is not a mapping")
    except (TypeError, ValueError) as exc:
        raise GridbenchError(f"{path}: checkpoint metadata is damaged ({exc})") from None
    blob.pop("format")
    return blob, meta
