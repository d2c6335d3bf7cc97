"""Neural A* weights: where they are found, and the two file formats that are read.

The encoder is fully convolutional, so one checkpoint serves every ``moves: moore`` suite, of
any map size. ``neural-astar`` takes, in this order: ``checkpoint=PATH`` in the suite's planner
config (``gridbench run --checkpoint neural-astar=PATH``); the user's own trained weights,
``checkpoints/neural-astar-cnn.pt`` (under ``$GRIDBENCH_CHECKPOINTS`` if set; what
``gridbench train neural-astar`` writes); the weights shipped in the package
(``planners/neural_astar/shipped/``).

Formats, both loaded with ``torch.load(weights_only=True)`` (no code is unpickled):

- gridbench's own (``FORMAT``): ``{"format", "encoder": state dict, "meta": JSON text}``; the
  meta holds the training settings, seed, steps, wall time, dataset, validation figures and
  package versions.
- the PyTorch-Lightning checkpoint of the original implementation (Yonetani et al.), whose
  ``state_dict`` holds the encoder under ``planner.encoder.model.<i>.*``: the same layer
  indices as ``planners.neural_astar.encoder.CNNEncoder``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from gridbench.errors import GridbenchError
from gridbench.training import (  # noqa: F401 (state_path, curves_path re-exported)
    checkpoint_dir,
    curves_path,
    shipped_dir,
    state_path,
)

FORMAT = "gridbench-neural-astar-v1"
#: The file name of the user's own weights (seed 0) in ``checkpoint_dir()``.
NAME = "neural-astar-cnn.pt"
SHIPPED_DIR = Path(__file__).resolve().parent / "shipped"
#: The key prefix of the encoder in the original implementation's Lightning checkpoints.
ORIGINAL_PREFIX = "planner.encoder."


def default_path(seed: int = 0) -> Path:
    """Where ``gridbench train neural-astar`` writes (``-seed<N>`` for seeds other than 0)."""
    name = NAME if seed == 0 else NAME.replace(".pt", f"-seed{seed}.pt")
    return checkpoint_dir() / name


def shipped_path() -> Path | None:
    folder = shipped_dir(SHIPPED_DIR)
    return None if folder is None else folder / NAME


def find() -> Path | None:
    """The user's own weights, else the shipped ones, else None."""
    for path in (default_path(), shipped_path()):
        if path is not None and path.is_file():
            return path
    return None


def save(path: str | Path, encoder: dict, meta: dict[str, Any]) -> None:
    """Write a checkpoint atomically."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {"format": FORMAT, "encoder": encoder, "meta": json.dumps(meta, sort_keys=True)}
    tmp = path.with_name(path.name + ".tmp")
    torch.save(blob, tmp)
    os.replace(tmp, path)


def load(path: str | Path) -> tuple[dict, dict[str, Any]]:
    """(the encoder's state dict, meta) from either format; ``GridbenchError`` otherwise.
    An original checkpoint's meta says ``{"source": "original", "epoch", "global_step"}``."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise GridbenchError(f"{path}: checkpoint not found")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # damaged, or needs unpickling code: refuse it
        first = str(exc).splitlines()[0][:200] if str(exc) else ""
        raise GridbenchError(
            f"{path}: not a loadable checkpoint ({type(exc).__name__}: {first})"
        ) from None
    if not isinstance(blob, dict):
        raise GridbenchError(f"{path}: not a Neural A* checkpoint")
    if blob.get("format") == FORMAT:
        try:
            meta = json.loads(blob["meta"])
            encoder = blob["encoder"]
            if not isinstance(meta, dict) or not isinstance(encoder, dict):
                raise ValueError("meta or encoder is not a mapping")
        except (KeyError, TypeError, ValueError) as exc:
            raise GridbenchError(f"{path}: checkpoint is damaged ({exc})") from None
        return encoder, meta
    state = blob.get("state_dict")
    if isinstance(state, dict) and any(str(k).startswith(ORIGINAL_PREFIX) for k in state):
        encoder = {
            k[len(ORIGINAL_PREFIX):]: v for k, v in state.items() if k.startswith(ORIGINAL_PREFIX)
        }
        meta = {
            "source": "original",
            "epoch": _plain(blob.get("epoch")),
            "global_step": _plain(blob.get("global_step")),
        }
        return encoder, meta
    if isinstance(blob.get("format"), str):
        raise GridbenchError(f"{path}: a {blob['format'][:60]!r} checkpoint, not Neural A*")
    raise GridbenchError(
        f"{path}: not a Neural A* checkpoint (neither gridbench's {FORMAT} nor the original "
        f"implementation's, with {ORIGINAL_PREFIX}model.* weights)"
    )


def _plain(value: Any) -> int | None:
    return int(value) if isinstance(value, int) and not isinstance(value, bool) else None


def build_encoder(path: str | Path):  # -> (CNNEncoder, meta)
    """The encoder of checkpoint ``path`` in evaluation mode, and its meta."""
    from planners.neural_astar.encoder import CNNEncoder

    state, meta = load(path)
    encoder = CNNEncoder()
    try:
        encoder.model.load_state_dict(
            {k[len("model."):]: v for k, v in state.items() if k.startswith("model.")}
        )
    except (RuntimeError, KeyError) as exc:
        first = str(exc).splitlines()[0][:200]
        raise GridbenchError(f"{path}: weights do not fit the paper's CNN ({first})") from None
    encoder.eval()
    return encoder, meta
