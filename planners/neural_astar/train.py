"""Training Neural A*: imitation of optimal paths through the differentiable search.

The recipe is the paper's: per epoch, every map of the dataset's train split gets a start drawn
as the papers draw them (the ``api.PlanningDataset``'s ``draw_start``) with the dataset's goal;
the demonstration is the optimal path from it along the dataset's own optimal-direction maps
(``demonstration: dataset``, as the original implementation; start and goal included) or
descending the dataset's distances to the first neighbour in row-major order one step closer
(``descend``: another optimal path where several are, and the loss then favours other searches:
the guidance learnt from such demonstrations was measured worse, see research/neural_astar);
the loss is the
mean absolute error between the search history (nodes selected by the differentiable search,
at most ``tmax`` of the cells) and the demonstration map; RMSprop, lr 1e-3, batch 100, 50 epochs.
After every epoch the weights are validated on the valid split (5 starts per map, drawn from the
training suite's seed as a suite draws them) with the paper's metrics against vanilla A*:
Opt, Exp, Hmean, and the unfloored mean of E / E_A*. The weights written are those after the
last epoch (no selection on the validation split), or, with ``holdout_maps: K`` and
``select: holdout``, those of the epoch with the best Hmean on the last K train maps, which are
then held out of training (5 starts each, from a stream no epoch draws from); the valid split
is never used to choose. ``select: valid`` is the original implementation's protocol: the
epoch with the best Hmean on the valid split, here on another draw of its starts (the suite's
seed + ``SELECT_SEED_OFFSET``, 5 per map) than the one validated and reported; its maps are the
evaluation's maps, so that choice is not independent of the figures reported on them (as the
original checkpoint's was not). ``average: K`` writes instead the mean of the weights after
each of the last K epochs (batch norm's running statistics averaged too), validated once more
at the end.

What differs from a literal transcription, and why:

- ``augment: dihedral``: each map of an epoch is seen under one of its 8 rotations and
  reflections, drawn per map and epoch (the moore model is invariant under them; the dataset's
  demonstration paths are transformed with the map). ``none`` (default) is the paper's.
- The differentiable search runs compiled (``planners.neural_astar.search``): its forward pass
  is the planning-time search, its backward the exact gradient of the straight-through
  selection (softmax over the open list at every step), computed by replaying the search. It
  equals autograd through the batched torch search (``planners.neural_astar.differentiable``)
  to rounding, which a test checks, including what the original's batched loop adds: a problem
  solved before the batch's last keeps selecting its goal, and those selections add gradient
  (``search.post_solve_steps``); left out, training was measured worse (research/neural_astar).
  It is ~1000x faster than the torch search on these CPUs.
- ``precision: bfloat16`` runs the encoder under bfloat16 autocast (batch norm in float32);
  ``float32`` is the paper's arithmetic; ``auto`` (default) is ``bfloat16`` where oneDNN has
  native bfloat16 on this CPU and ``float32`` elsewhere (emulated bfloat16 was measured ~50x
  slower than float32 on an AMD EPYC without AVX-512). The checkpoint records which ran.
- ``lr_schedule: cosine`` decays the learning rate from ``lr`` to 0 over the run (a half
  cosine); ``constant`` (default) is the paper's.

Everything a run draws comes from ``SeedSequence(seed, spawn_key=(epoch,))``, so an interrupted
training (Ctrl-C, SIGTERM) saves its state after the current batch and resumes exactly there.
``train`` is the named steps of a ``_Training`` (setup, then per batch ``epoch_plan``,
``learn_batch`` and ``end_epoch``, and ``pause`` or ``finish``) on the loop, state, curves and
progress bar that every trainer shares (``gridbench.training``); what it trains for is an
``api.TrainingSpec`` whose ``dataset`` is the suite's planning dataset.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numba
import numpy as np
import torch

from gridbench import training
from gridbench.api import PlanningDataset, TrainingSpec
from gridbench.errors import GridbenchError
from planners.neural_astar import checkpoint
from planners.neural_astar.encoder import CNNEncoder, batch_inputs
from planners.neural_astar.search import post_solve_steps, search_batch


@dataclass(frozen=True)
class TrainConfig:
    """``gridbench train neural-astar --set FIELD=VALUE``."""

    epochs: int = 50
    batch_size: int = 100
    lr: float = 1e-3
    tmax: float = 0.25
    g_ratio: float = 0.5
    augment: Literal["none", "dihedral"] = "none"
    starts_per_map: int = 1
    precision: Literal["auto", "float32", "bfloat16"] = "auto"
    threads: int = 2
    valid_starts: int = 5
    demonstration: Literal["dataset", "descend"] = "dataset"
    lr_schedule: Literal["constant", "cosine"] = "constant"
    holdout_maps: int = 0
    select: Literal["last", "holdout", "valid"] = "last"
    average: int = 0

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "starts_per_map", "threads", "valid_starts"):
            if getattr(self, name) < 1:
                raise ValueError(f"setting {name} must be at least 1, got {getattr(self, name)}")
        if not (self.lr > 0 and np.isfinite(self.lr)):
            raise ValueError(f"setting lr must be a positive number, got {self.lr}")
        if not 0.0 < self.tmax <= 1.0:
            raise ValueError(f"setting tmax must be in (0, 1], got {self.tmax}")
        if not 0.0 <= self.g_ratio <= 1.0:
            raise ValueError(f"setting g_ratio must be in [0, 1], got {self.g_ratio}")
        if not 0 <= self.average <= self.epochs:
            raise ValueError(f"setting average must be in [0, epochs], got {self.average}")
        if self.average and self.select != "last":
            raise ValueError("setting average needs select=last")
        if self.holdout_maps < 0:
            raise ValueError(f"setting holdout_maps must be at least 0, got {self.holdout_maps}")
        if self.select == "holdout" and self.holdout_maps == 0:
            raise ValueError("setting select=holdout needs holdout_maps of at least 1")


CURVE_FIELDS = (
    "epoch",
    "step",
    "loss",
    "opt",
    "exp",
    "hmean",
    "ratio",
    "wall_s",
    "holdout_opt",
    "holdout_exp",
    "holdout_hmean",
    "select_opt",
    "select_exp",
    "select_hmean",
)
#: ``select: valid`` draws the valid split's starts with the suite's seed plus this.
SELECT_SEED_OFFSET = 1


class CompiledSearch(torch.autograd.Function):
    """The differentiable search with the compiled forward and backward (module doc)."""

    @staticmethod
    def forward(ctx, phi, free, starts, goals, g_ratio, limit):  # type: ignore[override]
        phi64 = phi.detach().double().numpy()
        histories, counts, _ = search_batch(free, phi64, starts, goals, g_ratio, limit)
        extra = post_solve_steps(counts, limit)
        ctx.saved = (phi64, free, starts, goals, g_ratio, limit, extra)
        ctx.shape = phi.shape
        ctx.dtype = phi.dtype
        out = torch.from_numpy(histories.astype(np.float32)).to(phi.dtype)
        expansions = torch.from_numpy(np.abs(counts))
        ctx.mark_non_differentiable(expansions)
        return out, expansions

    @staticmethod
    def backward(ctx, grad_histories, _grad_counts):  # type: ignore[override]
        phi64, free, starts, goals, g_ratio, limit, extra = ctx.saved
        grad = grad_histories.detach().double().numpy()
        _, _, dphi = search_batch(
            free, phi64, starts, goals, g_ratio, limit, grad_history=grad, extra=extra
        )
        assert dphi is not None
        out = torch.from_numpy(dphi).to(ctx.dtype).reshape(ctx.shape)
        return out, None, None, None, None, None


@numba.njit(cache=True)
def _descend(dist: np.ndarray, starts: np.ndarray, out: np.ndarray) -> None:
    """Optimal path maps: from each start, step to the first neighbour (row-major) one closer
    to the goal under moore, until distance 0."""
    n, height, width = dist.shape
    for i in range(n):
        r = starts[i] // width
        c = starts[i] % width
        out[i, r, c] = 1.0
        d = dist[i, r, c]
        while d > 0.5:
            moved = False
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if moved or (dr == 0 and dc == 0):
                        continue
                    rr = r + dr
                    cc = c + dc
                    if 0 <= rr < height and 0 <= cc < width and dist[i, rr, cc] == d - 1.0:
                        r, c, d = rr, cc, d - 1.0
                        moved = True
            if not moved:
                return
            out[i, r, c] = 1.0


@numba.njit(cache=True)
def _follow(
    directions: np.ndarray,
    dist: np.ndarray,
    starts: np.ndarray,
    dr: np.ndarray,
    dc: np.ndarray,
    out: np.ndarray,
) -> None:
    """Optimal path maps along the dataset's optimal directions; a problem where a step does not
    descend the distance by one is left empty (the caller descends it instead)."""
    n, height, width = dist.shape
    for i in range(n):
        r = starts[i] // width
        c = starts[i] % width
        d = dist[i, r, c]
        out[i, r, c] = 1.0
        while d > 0.5:
            a = directions[i, r, c]
            rr = r + dr[a] if a >= 0 else -1
            cc = c + dc[a] if a >= 0 else -1
            if not (0 <= rr < height and 0 <= cc < width) or dist[i, rr, cc] != d - 1.0:
                out[i, :, :] = 0.0
                break
            r, c, d = rr, cc, d - 1.0
            out[i, r, c] = 1.0


def demonstrations(
    distances: np.ndarray,
    starts: np.ndarray,
    directions: np.ndarray | None = None,
    direction_moves: Sequence[tuple[int, int]] = (),
) -> np.ndarray:
    """(N, H, W) float32 maps of an optimal path from each start (flat index) to the goal:
    along the dataset's optimal directions (indices into ``direction_moves``, the dataset's
    ``PlanningDataset.direction_moves``) where given and sound, else descending the distances
    (``-1`` where blocked or unreachable) to the first neighbour in row-major order one step
    closer."""
    distances = np.ascontiguousarray(distances)
    starts = np.asarray(starts, dtype=np.int64)
    out = np.zeros(distances.shape, dtype=np.float32)
    todo = np.arange(len(starts))
    if directions is not None:
        if not direction_moves:
            raise ValueError("demonstrations along directions need their direction_moves")
        dr = np.array([m[0] for m in direction_moves], dtype=np.int64)
        dc = np.array([m[1] for m in direction_moves], dtype=np.int64)
        _follow(np.ascontiguousarray(directions), distances, starts, dr, dc, out)
        todo = np.flatnonzero(out.reshape(len(starts), -1).sum(axis=1) == 0)
    if todo.size:
        part = np.zeros((todo.size, *distances.shape[1:]), dtype=np.float32)
        _descend(np.ascontiguousarray(distances[todo]), starts[todo], part)
        out[todo] = part
    return out


def learning_rate(cfg: TrainConfig, step: int, total: int) -> float:
    """The learning rate of batch ``step`` (0-based) of ``total``: ``cfg.lr`` throughout
    (``constant``, the paper's), or decayed from it to 0 along a half cosine (``cosine``)."""
    if cfg.lr_schedule == "constant":
        return cfg.lr
    return 0.5 * cfg.lr * (1.0 + np.cos(np.pi * step / max(1, total)))


def dihedral(a: np.ndarray, k: int) -> np.ndarray:
    """Transform ``k`` (0..7) of the dihedral group on the last two axes of ``a``."""
    a = np.rot90(a, k % 4, axes=(-2, -1))
    return np.flip(a, axis=-1) if k >= 4 else a


def training_dataset(spec: TrainingSpec) -> PlanningDataset:
    """The planning dataset of ``spec``'s suite; a suite of other maps, or of another movement
    model than the paper's ``moore``, is refused (GridbenchError)."""
    if spec.dataset is None:  # only a planning-dataset suite's spec gives dataset access
        raise GridbenchError(
            f"neural-astar trains on a planning-dataset suite (map.source: planning-dataset); "
            f"{spec.name} reads {spec.maps} maps"
        )
    if spec.moves != "moore":
        raise GridbenchError(
            f"neural-astar trains on moves: moore (the paper's datasets); {spec.name} has "
            f"moves: {spec.moves}"
        )
    return spec.dataset


@dataclass
class Problems:
    """A batch of problems as arrays: ``free`` (N, H, W) bool, flat ``starts`` and ``goals``."""

    free: np.ndarray
    starts: np.ndarray
    goals: np.ndarray

    def __len__(self) -> int:
        return int(self.free.shape[0])


def validation_problems(dataset: PlanningDataset, seed: int, per_map: int) -> Problems:
    """The valid split with ``per_map`` starts per map, drawn as a suite with that seed and
    ``count = per_map * maps`` draws them."""
    scenarios = dataset.scenarios("valid", seed, per_map)
    width = scenarios[0].grid.shape[1]
    return Problems(
        free=np.stack([~s.grid for s in scenarios]),
        starts=np.array([s.start[0] * width + s.start[1] for s in scenarios]),
        goals=np.array([s.goal[0] * width + s.goal[1] for s in scenarios]),
    )


def holdout_problems(
    dataset: PlanningDataset, split: Any, maps: np.ndarray, seed: int, per_map: int
) -> Problems:
    """Train maps held out of training (``holdout_maps``) as problems to select weights on:
    ``per_map`` starts per map, drawn as the papers draw them from a stream of ``seed`` no
    training epoch uses."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2**32 - 1,)))
    width = split.grids.shape[2]
    order = np.repeat(maps, per_map)
    starts = np.empty(order.size, dtype=np.int64)
    goals = np.empty(order.size, dtype=np.int64)
    for j, m in enumerate(order):
        goal = split.goal(m)
        cell = dataset.draw_start(split.distances[m], goal, rng)
        assert cell is not None
        starts[j] = cell[0] * width + cell[1]
        goals[j] = goal[0] * width + goal[1]
    return Problems(free=np.ascontiguousarray(~split.grids[order]), starts=starts, goals=goals)


def path_lengths(
    free: np.ndarray, phi: np.ndarray, starts: np.ndarray, goals: np.ndarray, g_ratio: float
) -> tuple[np.ndarray, np.ndarray]:
    """(path length in cells, expansions) of the planning-time search on each problem."""
    from planners.neural_astar.search import search

    lengths = np.zeros(len(starts), dtype=np.int64)
    expansions = np.zeros(len(starts), dtype=np.int64)
    width = free.shape[2]
    for i in range(len(starts)):
        s = divmod(int(starts[i]), width)
        t = divmod(int(goals[i]), width)
        path, e, _ = search(free[i], phi[i], s, t, g_ratio)
        lengths[i] = len(path) if path is not None else 0
        expansions[i] = e
    return lengths, expansions


def score(
    encoder: CNNEncoder,
    problems: Problems,
    reference: tuple[np.ndarray, np.ndarray],
    precision: str,
    g_ratio: float,
) -> dict[str, float]:
    """The paper's metrics of ``encoder``'s planning-time search on ``problems`` against the
    reference search's (path lengths, expansions) there."""
    phi = encode(encoder, problems, precision)
    lengths, expansions = path_lengths(problems.free, phi, problems.starts, problems.goals, g_ratio)
    return search_metrics(lengths, expansions, *reference)


def search_metrics(
    lengths: np.ndarray, expansions: np.ndarray, ref_lengths: np.ndarray, ref_expansions: np.ndarray
) -> dict[str, float]:
    """The paper's metrics against the reference search (module doc;
    ``gridbench.training.search_efficiency``, as the leaderboard reports them)."""
    return training.search_efficiency(
        lengths,
        expansions,
        ref_lengths,
        ref_expansions,
        success=lengths > 0,
        ref_success=ref_lengths > 0,
    )


def encode(encoder: CNNEncoder, problems: Problems, precision: str, batch: int = 100) -> np.ndarray:
    """``phi`` (N, H, W) float64 of the encoder in evaluation mode."""
    encoder.eval()
    out = []
    with torch.no_grad(), torch.autocast("cpu", torch.bfloat16, enabled=precision == "bfloat16"):
        for a in range(0, len(problems), batch):
            free = torch.from_numpy(problems.free[a : a + batch].astype(np.float32))
            x = batch_inputs(
                free,
                torch.from_numpy(problems.starts[a : a + batch]),
                torch.from_numpy(problems.goals[a : a + batch]),
            )
            out.append(encoder(x)[:, 0].float().double().numpy())
    return np.concatenate(out)


@dataclass
class TrainResult:
    path: Path
    steps: int
    epochs: int
    metrics: dict[str, float]
    wall_s: float
    already: bool = False
    resumed_from: int = 0


def _versions() -> dict[str, str]:
    from importlib import metadata

    out = {"python": sys.version.split()[0], "torch": torch.__version__, "numpy": np.__version__}
    try:
        out["gridbench"] = metadata.version("gridbench")
    except metadata.PackageNotFoundError:
        pass
    return out


def train(
    cfg: TrainConfig,
    spec: TrainingSpec,
    *,
    seed: int = 0,
    out: str | Path | None = None,
    restart: bool = False,
    progress: bool | None = None,
    max_steps: int | None = None,
) -> TrainResult:
    """Train on the dataset of ``spec``'s suite (its train split; a ``TrainingSpec``, or a
    ``Suite``), validate on its valid split; write the checkpoint (default
    ``checkpoint.default_path(seed)``), its curves and resumable state. ``max_steps`` stops (as
    an interruption does, state saved) after that many batches."""
    run = _Training(cfg, spec, seed, out)
    if not restart:
        done = run.finished_checkpoint()
        if done is not None:
            return done
    run.setup()
    if not restart:
        run.resume()
    return training.run(run, progress, max_steps)


@dataclass
class _Epoch:
    """What an epoch draws up front: the maps in their order (``starts_per_map`` passes), a
    start for each, and their dihedral transforms (``augment``)."""

    epoch: int
    order: np.ndarray
    starts: np.ndarray
    transforms: np.ndarray | None


class _Training:
    """One training and its named steps, a ``gridbench.training.Loop`` whose ``advance`` is
    one batch: ``__init__`` (settings, target, identity), ``finished_checkpoint``, ``setup``
    (data, validation problems and their reference search, encoder, optimiser, held-out and
    selection problems), ``resume``; then per batch ``epoch_plan`` (once an epoch),
    ``learn_batch`` and, after an epoch's last, ``end_epoch`` (scores, curves, state); at the
    end ``pause`` or ``finish``."""

    def __init__(
        self, cfg: TrainConfig, spec: TrainingSpec, seed: int, out: str | Path | None
    ) -> None:
        from planners.neural_astar.planner import resolve_precision

        self.cfg = cfg = replace(cfg, precision=resolve_precision(cfg.precision))
        self.spec, self.seed = spec, seed
        self.dataset = training_dataset(spec)
        self.path = Path(out) if out is not None else checkpoint.default_path(seed)
        self.state = training.StateFile(self.path)
        self.identity = {"config": asdict(cfg), "seed": seed, "dataset": self.dataset.name}

    def finished_checkpoint(self) -> TrainResult | None:
        """The checkpoint at the target path if it finished with these settings, else None."""
        if not self.path.is_file():
            return None
        try:
            _, meta = checkpoint.load(self.path)
        except GridbenchError:
            meta = {}
        if meta.get("identity") == self.identity and meta.get("finished"):
            return TrainResult(
                self.path,
                int(meta["steps"]),
                int(meta["epochs"]),
                dict(meta.get("metrics", {})),
                float(meta["wall_s"]),
                already=True,
            )
        return None

    def setup(self) -> None:
        """Threads and seed; the train split (and its directions), the validation problems
        and the reference search there; the encoder and optimiser; the train maps used, the
        held-out ones (``holdout_maps``) and the selection problems (``select: valid``)."""
        cfg, dataset, seed = self.cfg, self.dataset, self.seed
        torch.set_num_threads(cfg.threads)
        numba.set_num_threads(min(cfg.threads, numba.config.NUMBA_NUM_THREADS))
        torch.manual_seed(seed)
        self.split = split = dataset.training_split()
        self.directions = dataset.training_directions() if cfg.demonstration == "dataset" else None
        self.valid = validation_problems(dataset, self.spec.seed, cfg.valid_starts)
        self.valid_ref = _reference(self.valid, cfg.g_ratio)
        self.encoder = CNNEncoder()
        self.opt = torch.optim.RMSprop(self.encoder.parameters(), lr=cfg.lr)
        _, height, width = split.grids.shape
        self.width = width
        # Maps where no cell but the goal reaches the goal have no start to draw: left out.
        usable = np.flatnonzero(
            np.isfinite(split.distances).reshape(len(split), -1).sum(axis=1) > 1
        )
        if usable.size == 0:
            raise GridbenchError(f"{dataset.path}: no train map has a cell that reaches its goal")
        self.holdout: Problems | None = None
        if cfg.holdout_maps:
            if cfg.holdout_maps >= usable.size:
                raise GridbenchError(
                    f"setting holdout_maps={cfg.holdout_maps} leaves no train map to learn from "
                    f"({usable.size} usable)"
                )
            usable, held = usable[: -cfg.holdout_maps], usable[-cfg.holdout_maps :]
            self.holdout = holdout_problems(dataset, split, held, seed, cfg.valid_starts)
            self.hold_ref = _reference(self.holdout, cfg.g_ratio)
        self.chooser: Problems | None = None
        if cfg.select == "valid":
            self.chooser = validation_problems(
                dataset, self.spec.seed + SELECT_SEED_OFFSET, cfg.valid_starts
            )
            self.choose_ref = _reference(self.chooser, cfg.g_ratio)
        self.usable = usable
        self.n_maps = int(usable.size)
        self.per_epoch = -(-self.n_maps * cfg.starts_per_map // cfg.batch_size)
        self.total = self.per_epoch * cfg.epochs
        self.limit = max(1, int(cfg.tmax * height * width))
        self.step, self.rows, self.wall_before, self.resumed_from = 0, [], 0.0, 0
        self.best: dict[str, Any] = {"hmean": -1.0, "epoch": 0, "state": None}
        # Sum of the weights after each of the last `average` epochs (float64; counters kept).
        self.averaged: dict[str, torch.Tensor] | None = None
        self.losses: list[float] = []
        self.plan: _Epoch | None = None

    def resume(self) -> None:
        """The saved training state of these settings, if there is one (``StateFile``)."""
        loaded = self.state.load(lambda saved: saved == self.identity)
        if loaded is None:
            return
        saved, meta = loaded
        try:
            self.encoder.load_state_dict(saved["encoder"])
            self.opt.load_state_dict(saved["opt"])
            if "averaged" in saved:
                self.averaged = saved["averaged"]
            if "best" in saved:
                self.best = {
                    "hmean": float(meta["best_hmean"]),
                    "epoch": int(meta["best_epoch"]),
                    "state": saved["best"],
                }
            self.step, self.rows = int(meta["step"]), list(meta["rows"])
            self.wall_before = float(meta["wall_s"])
            self.losses = [float(x) for x in meta.get("losses", [])]  # none in older states
        except Exception as exc:  # parts missing or of the wrong shape
            raise self.state.damaged(exc) from None
        self.resumed_from = self.step

    def start(self, progress: bool | None) -> None:
        self.bar = training.progress_bar(self.total, self.step, "batch", "neural-astar", progress)
        self.t0 = time.perf_counter()

    def wall(self) -> float:
        return self.wall_before + time.perf_counter() - self.t0

    # -- one batch ----------------------------------------------------------------------------

    def advance(self) -> None:
        """One batch (the epoch's draws first, at its first batch or where a run resumed)."""
        epoch, batch = divmod(self.step, self.per_epoch)
        if self.plan is None or self.plan.epoch != epoch:
            self.plan = self.epoch_plan(epoch)
        self.learn_batch(self.plan, batch)
        self.step += 1
        self.bar.update(1)
        if self.step % self.per_epoch == 0:
            self.end_epoch()

    def epoch_plan(self, epoch: int) -> _Epoch:
        """The maps of ``epoch`` in order, a start for each and their transforms, all drawn
        from ``SeedSequence(seed, spawn_key=(epoch,))``."""
        cfg, split, usable = self.cfg, self.split, self.usable
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(epoch,)))
        order = np.concatenate(
            [usable[rng.permutation(self.n_maps)] for _ in range(cfg.starts_per_map)]
        )
        transforms = rng.integers(8, size=order.size) if cfg.augment == "dihedral" else None
        starts = np.empty(order.size, dtype=np.int64)
        for j, m in enumerate(order):
            cell = self.dataset.draw_start(split.distances[m], split.goal(m), rng)
            assert cell is not None
            starts[j] = cell[0] * self.width + cell[1]
        return _Epoch(epoch, order, starts, transforms)

    def learn_batch(self, plan: _Epoch, b: int) -> None:
        """Batch ``b`` of the epoch: its demonstrations, the differentiable search of the
        encoder's guidance, the loss against the demonstrations and one optimiser step."""
        cfg, split = self.cfg, self.split
        pick = slice(b * cfg.batch_size, (b + 1) * cfg.batch_size)
        maps = plan.order[pick]
        free = ~split.grids[maps]
        dist = np.where(np.isinf(split.distances[maps]), -1.0, split.distances[maps])
        target_maps = demonstrations(
            dist,
            plan.starts[pick],
            None if self.directions is None else self.directions[maps],
            self.dataset.direction_moves,
        )
        start_maps = np.zeros(free.shape, dtype=np.float32)
        start_maps.reshape(len(maps), -1)[np.arange(len(maps)), plan.starts[pick]] = 1.0
        goal_maps = np.zeros(free.shape, dtype=np.float32)
        for j, m in enumerate(maps):
            goal_maps[j][split.goal(m)] = 1.0
        if plan.transforms is not None:
            ks = plan.transforms[pick]
            free = np.stack([dihedral(a, k) for a, k in zip(free, ks, strict=True)])
            target_maps = np.stack([dihedral(a, k) for a, k in zip(target_maps, ks, strict=True)])
            start_maps = np.stack([dihedral(a, k) for a, k in zip(start_maps, ks, strict=True)])
            goal_maps = np.stack([dihedral(a, k) for a, k in zip(goal_maps, ks, strict=True)])
        free = np.ascontiguousarray(free)
        s_flat = start_maps.reshape(len(maps), -1).argmax(1)
        g_flat = goal_maps.reshape(len(maps), -1).argmax(1)
        target = torch.from_numpy(np.ascontiguousarray(target_maps))
        self.encoder.train()
        with torch.autocast("cpu", torch.bfloat16, enabled=cfg.precision == "bfloat16"):
            x = batch_inputs(
                torch.from_numpy(free.astype(np.float32)),
                torch.from_numpy(s_flat),
                torch.from_numpy(g_flat),
            )
            phi = self.encoder(x)[:, 0]
        histories, _ = CompiledSearch.apply(
            phi.float(), free, s_flat, g_flat, cfg.g_ratio, self.limit
        )
        loss = (histories - target.reshape(len(maps), -1)).abs().mean()
        self.opt.zero_grad()
        loss.backward()
        for group in self.opt.param_groups:
            group["lr"] = learning_rate(cfg, self.step, self.total)
        self.opt.step()
        self.losses.append(float(loss.detach()))

    def end_epoch(self) -> None:
        """After an epoch's last batch: validation scores (and held-out and selection scores,
        keeping the best epoch), a row of curves, the averaged weights, the state, the curves."""
        cfg, encoder = self.cfg, self.encoder
        m = score(encoder, self.valid, self.valid_ref, cfg.precision, cfg.g_ratio)
        row = {
            "epoch": self.step // self.per_epoch,
            "step": self.step,
            "loss": float(np.mean(self.losses)) if self.losses else float("nan"),
            **{k: m[k] for k in ("opt", "exp", "hmean", "ratio")},
            "wall_s": round(self.wall(), 2),
        }
        if self.holdout is not None:
            h = score(encoder, self.holdout, self.hold_ref, cfg.precision, cfg.g_ratio)
            row.update({f"holdout_{k}": h[k] for k in ("opt", "exp", "hmean")})
            if cfg.select == "holdout" and h["hmean"] > self.best["hmean"]:
                self.best = _best(h, row, encoder)
        if self.chooser is not None:
            h = score(encoder, self.chooser, self.choose_ref, cfg.precision, cfg.g_ratio)
            row.update({f"select_{k}": h[k] for k in ("opt", "exp", "hmean")})
            if h["hmean"] > self.best["hmean"]:
                self.best = _best(h, row, encoder)
        self.rows.append(row)
        if cfg.average and row["epoch"] > cfg.epochs - cfg.average:
            self.averaged = _accumulate(self.averaged, encoder.state_dict())
        self.losses = []
        self.bar.set_postfix(
            opt=f"{m['opt']:.3f}", exp=f"{m['exp']:.3f}", hmean=f"{m['hmean']:.3f}"
        )
        self.save_state()
        self.write_curves()

    def save_state(self) -> None:
        meta = {
            "identity": self.identity,
            "step": self.step,
            "rows": self.rows,
            "wall_s": self.wall(),
            "best_hmean": self.best["hmean"],
            "best_epoch": self.best["epoch"],
            # the epoch's losses so far: a run resumed mid-epoch logs the loss of the whole epoch
            "losses": self.losses,
        }
        tensors = {"encoder": self.encoder.state_dict(), "opt": self.opt.state_dict()}
        if self.best["state"] is not None:
            tensors["best"] = self.best["state"]
        if self.averaged is not None:
            tensors["averaged"] = self.averaged
        self.state.save(tensors, meta)

    def write_curves(self) -> None:
        training.write_curves(checkpoint.curves_path(self.path), CURVE_FIELDS, self.rows)

    # -- the end: an interruption or the checkpoint ------------------------------------------

    def pause(self) -> TrainResult:
        """Stopped early: the state saved, no checkpoint."""
        self.bar.close()
        self.save_state()
        last = self.rows[-1] if self.rows else {}
        return TrainResult(
            self.path,
            self.step,
            self.step // self.per_epoch,
            dict(last),
            self.wall(),
            resumed_from=self.resumed_from,
        )

    def finish(self) -> TrainResult:
        """Every epoch done: the weights chosen (the last epoch's, the best selected one's or
        the average), the checkpoint and its meta, the curves; the state removed."""
        self.bar.close()
        cfg, rows, best = self.cfg, self.rows, self.best
        final = rows[-1] if rows else {}
        weights = self.encoder.state_dict()
        if best["state"] is not None:
            weights = best["state"]
            final = next(r for r in rows if r["epoch"] == best["epoch"])
        if self.averaged is not None:
            weights = {
                k: (v / cfg.average).to(weights[k].dtype) if v.is_floating_point() else v
                for k, v in self.averaged.items()
            }
            self.encoder.load_state_dict(weights)
            m = score(self.encoder, self.valid, self.valid_ref, cfg.precision, cfg.g_ratio)
            final = {"epoch": cfg.epochs, **{k: m[k] for k in ("opt", "exp", "hmean", "ratio")}}
        meta = {
            "model": "neural-astar",
            "encoder": "cnn",
            "identity": self.identity,
            "finished": True,
            "config": asdict(cfg),
            "seed": self.seed,
            "steps": self.step,
            "epochs": cfg.epochs,
            "wall_s": round(self.wall(), 2),
            "dataset": {
                "file": self.dataset.name,
                "train": self.n_maps,
                "valid_problems": len(self.valid),
            },
            "suite": self.spec.name,
            "metrics": {k: final.get(k) for k in ("opt", "exp", "hmean", "ratio")},
            "selected_epoch": final.get("epoch"),
            "averaged_epochs": cfg.average,
            "versions": _versions(),
        }
        if self.holdout is not None:
            meta["dataset"]["holdout_maps"] = cfg.holdout_maps
        if self.chooser is not None:
            meta["dataset"]["select_seed"] = self.spec.seed + SELECT_SEED_OFFSET
        checkpoint.save(self.path, weights, meta)
        self.write_curves()
        self.state.remove()
        return TrainResult(
            self.path,
            self.step,
            cfg.epochs,
            dict(meta["metrics"]),
            meta["wall_s"],
            resumed_from=self.resumed_from,
        )


def _reference(problems: Problems, g_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """(path lengths, expansions) of the reference search (vanilla A*: guidance all ones)."""
    return path_lengths(
        problems.free, problems.free.astype(np.float64), problems.starts, problems.goals, g_ratio
    )


def _best(scores: dict[str, Any], row: dict[str, Any], encoder: torch.nn.Module) -> dict[str, Any]:
    """The epoch of ``row`` as the best so far: its selection Hmean and a copy of the weights."""
    return {
        "hmean": float(scores["hmean"]),
        "epoch": row["epoch"],
        "state": {k: v.clone() for k, v in encoder.state_dict().items()},
    }


def _accumulate(
    total: dict[str, torch.Tensor] | None, state: dict[str, torch.Tensor]
) -> dict[str, torch.Tensor]:
    """``total`` + ``state``, floating tensors summed in float64; others (batch norm's batch
    counters) are the latest."""
    out = {}
    for k, v in state.items():
        if v.is_floating_point():
            v = v.detach().double()
            out[k] = v.clone() if total is None else total[k] + v
        else:
            out[k] = v.clone()
    return out
