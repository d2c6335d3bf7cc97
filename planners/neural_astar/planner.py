"""The ``neural-astar`` planner: Neural A* (Yonetani et al., ICML 2021) on ``moves: moore`` grids.

Per query: the encoder (``planners.neural_astar.encoder``) predicts the guidance cost ``phi``
from the map and the start+goal map, then the compiled search (``planners.neural_astar.search``)
runs A* over it, expanding at most ``tmax`` of the cells. ``encoder: none`` is vanilla A* as the
paper defines it (``phi = 1`` everywhere, no network): the baseline its Opt and Exp metrics are
measured against; it is also registered as ``neural-astar-vanilla``.

Config (``planners: neural-astar: {...}``):

- ``encoder``: ``cnn`` (default) or ``none``;
- ``checkpoint``: weights to use (either format of ``planners.neural_astar.checkpoint``);
  default: the user's own trained weights, else the shipped ones;
- ``tmax``: the most nodes the search selects, as a share of the cells (default 1.0, the
  paper's planning-time setting);
- ``g_ratio``: the weight of ``g`` in ``f = g_ratio * g + (1 - g_ratio) * h`` (default 0.5);
- ``precision``: the encoder's arithmetic at planning time: ``float32`` (the paper's),
  ``bfloat16`` (batch norm folded into the convolutions, bfloat16 weights, channels-last
  layout: ~3x faster on CPUs with bfloat16 matrix units, and ``phi`` within ~1e-2), or ``auto``
  (default): ``bfloat16`` where oneDNN reports native bfloat16 support, else ``float32``. The
  precision used is part of the planner's identity, so runs in the two are never merged;
- ``threads``: torch threads (default 1: the runner runs one planner per worker process).

The planner plans on ``moves: moore`` only; on other suites it records ``untrained`` saying so.
It declares what its weights were trained on (:func:`trained_on`: the training suite and
dataset file its checkpoint records), which the leaderboard shows beside it.

``encoder: cnn`` needs torch (the ``learn`` extra): without it the factory raises
ModuleNotFoundError for 'torch' when the planner is built (the registry lists it as unavailable),
not inside ``plan()``. ``encoder: none`` (``neural-astar-vanilla``) needs numpy and numba only.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from gridbench.api import (
    Budget,
    Declaration,
    Declared,
    NotApplicable,
    PlanResult,
    Problem,
    SuiteInfo,
    Untrained,
    parse_config,
    suite_aware,
)
from gridbench.errors import GridbenchError
from gridbench.training import file_digest
from planners.neural_astar import checkpoint
from planners.neural_astar.search import search

MOVES = "moore"
PRECISIONS = ("auto", "float32", "bfloat16")


@dataclass(frozen=True)
class NeuralAstarConfig:
    """Settings of ``neural-astar`` (see the module doc)."""

    encoder: Literal["cnn", "none"] = "cnn"
    checkpoint: str | None = None
    tmax: float = 1.0
    g_ratio: float = 0.5
    precision: Literal["auto", "float32", "bfloat16"] = "auto"
    threads: int = 1

    def __post_init__(self) -> None:
        if not 0.0 < self.tmax <= 1.0:
            raise ValueError(f"config key 'tmax' must be in (0, 1], got {self.tmax}")
        if not 0.0 <= self.g_ratio <= 1.0:
            raise ValueError(f"config key 'g_ratio' must be in [0, 1], got {self.g_ratio}")
        if self.threads < 1:
            raise ValueError(f"config key 'threads' must be at least 1, got {self.threads}")
        if self.encoder == "none" and self.checkpoint is not None:
            raise ValueError("config key 'checkpoint' needs encoder: cnn (none has no weights)")


def resolve_precision(precision: str) -> str:
    """``auto`` -> ``bfloat16`` where oneDNN has native bfloat16 on this CPU, else ``float32``."""
    if precision != "auto":
        return precision
    import torch

    try:
        native = bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        native = False
    return "bfloat16" if native else "float32"


def inference_encoder(encoder, precision: str):
    """A function ``x (1, 2, H, W) float32 -> phi (H, W) float64`` for planning: the encoder
    as is (``float32``), or folded, cast and laid out channels-last (``bfloat16``)."""
    import torch
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    if precision == "float32":

        def run(x: torch.Tensor) -> np.ndarray:
            with torch.inference_mode():
                return encoder(x)[0, 0].double().numpy()

        return run
    layers = list(copy.deepcopy(encoder).model)
    fused: list[torch.nn.Module] = []
    i = 0
    while i < len(layers):
        if isinstance(layers[i], torch.nn.Conv2d) and isinstance(
            layers[i + 1], torch.nn.BatchNorm2d
        ):
            fused.append(fuse_conv_bn_eval(layers[i], layers[i + 1]))
            i += 2
        else:
            fused.append(layers[i])
            i += 1
    net = torch.nn.Sequential(*fused).eval().to(torch.bfloat16)
    net = net.to(memory_format=torch.channels_last)

    def run_bf16(x: torch.Tensor) -> np.ndarray:
        with torch.inference_mode():
            xb = x.to(torch.bfloat16).contiguous(memory_format=torch.channels_last)
            return torch.sigmoid(net(xb).float())[0, 0].double().numpy()

    return run_bf16


class NeuralAstar:
    """Neural A* (an encoder) or, with ``encoder=None``, the paper's vanilla A*."""

    def __init__(
        self,
        encoder=None,
        *,
        precision: str = "float32",
        tmax: float = 1.0,
        g_ratio: float = 0.5,
        threads: int = 1,
    ) -> None:
        self.tmax = float(tmax)
        self.g_ratio = float(g_ratio)
        self.precision = precision if encoder is not None else "none"
        self._phi = None
        if encoder is not None:
            import torch

            torch.set_num_threads(max(1, int(threads)))
            self._phi = inference_encoder(encoder, precision)
        # Warm up: compile the search, let torch pick its kernels.
        warm = np.zeros((8, 8), dtype=np.bool_)
        self.plan(Problem(warm, (0, 0), (7, 7), MOVES), Budget(), np.random.default_rng(0))

    def guidance(self, free: np.ndarray, start, goal) -> np.ndarray:
        """``phi`` for one problem (float64, H x W); 1 on every cell for vanilla A*."""
        if self._phi is None:
            return np.ones(free.shape, dtype=np.float64)
        from planners.neural_astar.encoder import inputs

        return self._phi(inputs(free, start, goal))

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        if problem.moves != MOVES:
            raise GridbenchError(f"neural-astar plans on moves: moore, not {problem.moves}")
        free = ~np.asarray(problem.grid, dtype=np.bool_)
        phi = self.guidance(free, problem.start, problem.goal)
        limit = max(1, int(self.tmax * free.size))
        path, expansions, _ = search(free, phi, problem.start, problem.goal, self.g_ratio, limit)
        info = {"precision": self.precision}
        if path is None:
            why = (
                f"the search selected tmax = {self.tmax:g} of the cells without the goal"
                if expansions >= limit
                else "the goal cannot be reached"
            )
            return PlanResult(path=None, expansions=expansions, info=info, failure=why)
        return PlanResult(path=path, expansions=expansions, info=info)


def moves_refusal(moves: str) -> str:
    return (
        f"neural-astar plans on 8-connected unit-cost grids with corner cutting (moves: moore), "
        f"as the paper's datasets; this suite's movement model is {moves}"
    )


def _make(suite: SuiteInfo | None, config: dict, default_encoder: str, name: str) -> Declared:
    cfg = parse_config(NeuralAstarConfig, {"encoder": default_encoder, **config}, name)
    if suite is not None and suite.moves != MOVES:
        raise NotApplicable(moves_refusal(suite.moves))
    if cfg.encoder == "none":
        planner = NeuralAstar(None, tmax=cfg.tmax, g_ratio=cfg.g_ratio)
        return Declared(planner, Declaration(version="vanilla", search_reference=True))
    # The encoder needs torch: without it this raises ModuleNotFoundError('torch') here, when
    # the planner is built, before any weights are looked for.
    import torch  # noqa: F401

    if cfg.checkpoint is not None:
        path = Path(cfg.checkpoint)
        if not path.is_file():
            raise GridbenchError(f"{name}: checkpoint {path} not found")
    else:
        found = checkpoint.find()
        if found is None:
            raise Untrained(
                f"no neural-astar weights (none at {checkpoint.default_path()} or shipped); "
                f"train them with: gridbench train neural-astar --suite planning/mazes_032_moore"
            )
        path = found
    encoder, meta = checkpoint.build_encoder(path)
    precision = resolve_precision(cfg.precision)
    planner = NeuralAstar(
        encoder, precision=precision, tmax=cfg.tmax, g_ratio=cfg.g_ratio, threads=cfg.threads
    )
    steps = meta.get("steps", meta.get("global_step"))
    wall = meta.get("wall_s")
    declaration = Declaration(
        version=f"cnn-{precision}",
        weights=file_digest(path),
        weights_path=str(path),
        train_steps=int(steps) if isinstance(steps, int) else None,
        train_time_s=float(wall) if isinstance(wall, int | float) else None,
        trained_on=trained_on(meta),
    )
    return Declared(planner, declaration)


def trained_on(meta: dict) -> dict[str, str]:
    """What a checkpoint's ``meta`` says it was trained on (``Declaration.trained_on``):
    gridbench's own weights name their training ``suite`` and the ``dataset`` file (its train
    split); the original implementation's checkpoints record neither (empty: unknown). No
    ``distribution`` digest: the training maps come from a file, which the distribution of a
    planning-dataset suite does not name."""
    out: dict[str, str] = {}
    if isinstance(meta.get("suite"), str) and meta["suite"]:
        out["suite"] = meta["suite"]
    dataset = meta.get("dataset")
    if isinstance(dataset, dict) and isinstance(dataset.get("file"), str) and dataset["file"]:
        out["dataset"] = dataset["file"]
    return out


@suite_aware
def make(suite: SuiteInfo | None, **config: object) -> Declared:
    """Neural A* (Yonetani et al. 2021): a CNN's guidance cost map, then A*; moves: moore."""
    return _make(suite, config, "cnn", "neural-astar")


@suite_aware
def make_vanilla(suite: SuiteInfo | None, **config: object) -> Declared:
    """Vanilla A* as Neural A* defines it (neural-astar with encoder: none); moves: moore."""
    return _make(suite, config, "none", "neural-astar-vanilla")
