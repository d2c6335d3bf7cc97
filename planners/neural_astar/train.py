"""Training Neural A*: imitation of optimal paths through the differentiable search.

The recipe is the paper's: per epoch, every map of the dataset's train split gets a start drawn
as the papers draw them (``gridbench.scenarios.planning.draw_start``) with the dataset's goal;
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
"""

from __future__ import annotations

import csv
import json
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numba
import numpy as np
import torch

from gridbench.errors import GridbenchError
from gridbench.training import StopFlag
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


CURVE_FIELDS = ("epoch", "step", "loss", "opt", "exp", "hmean", "ratio", "wall_s",
                "holdout_opt", "holdout_exp", "holdout_hmean",
                "select_opt", "select_exp", "select_hmean")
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
    directions: np.ndarray, dist: np.ndarray, starts: np.ndarray, dr: np.ndarray, dc: np.ndarray,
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
    distances: np.ndarray, starts: np.ndarray, directions: np.ndarray | None = None
) -> np.ndarray:
    """(N, H, W) float32 maps of an optimal path from each start (flat index) to the goal:
    along the dataset's optimal directions (``read_directions``) where given and sound, else
    descending the distances (``-1`` where blocked or unreachable) to the first neighbour in
    row-major order one step closer."""
    distances = np.ascontiguousarray(distances)
    starts = np.asarray(starts, dtype=np.int64)
    out = np.zeros(distances.shape, dtype=np.float32)
    todo = np.arange(len(starts))
    if directions is not None:
        from gridbench.maps.planning_dataset import DIRECTION_MOVES

        dr = np.array([m[0] for m in DIRECTION_MOVES], dtype=np.int64)
        dc = np.array([m[1] for m in DIRECTION_MOVES], dtype=np.int64)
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


def _dataset_path(suite: Any) -> Path:
    if suite.source != "planning-dataset" or suite.maps is None:
        raise GridbenchError(
            f"neural-astar trains on a planning-dataset suite (map.source: planning-dataset); "
            f"{suite.name} reads {suite.source} maps"
        )
    if suite.moves != "moore":
        raise GridbenchError(
            f"neural-astar trains on moves: moore (the paper's datasets); {suite.name} has "
            f"moves: {suite.moves}"
        )
    return Path(suite.map_files()[0].path)


@dataclass
class Problems:
    """A batch of problems as arrays: ``free`` (N, H, W) bool, flat ``starts`` and ``goals``."""

    free: np.ndarray
    starts: np.ndarray
    goals: np.ndarray

    def __len__(self) -> int:
        return int(self.free.shape[0])


def validation_problems(path: Path, seed: int, per_map: int) -> Problems:
    """The valid split with ``per_map`` starts per map, drawn as a suite with that seed and
    ``count = per_map * maps`` draws them."""
    from gridbench.maps.planning_dataset import dataset_maps
    from gridbench.scenarios.planning import planning_scenarios

    maps = list(dataset_maps(path, "valid", path.name))
    scenarios, _ = planning_scenarios(maps, per_map * len(maps), seed, "moore")
    width = maps[0].grid.shape[1]
    return Problems(
        free=np.stack([~s.grid for s in scenarios]),
        starts=np.array([s.start[0] * width + s.start[1] for s in scenarios]),
        goals=np.array([s.goal[0] * width + s.goal[1] for s in scenarios]),
    )


def holdout_problems(split: Any, maps: np.ndarray, seed: int, per_map: int) -> Problems:
    """Train maps held out of training (``holdout_maps``) as problems to select weights on:
    ``per_map`` starts per map, drawn as the papers draw them from a stream of ``seed`` no
    training epoch uses."""
    from gridbench.scenarios.planning import draw_start

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2**32 - 1,)))
    width = split.grids.shape[2]
    order = np.repeat(maps, per_map)
    starts = np.empty(order.size, dtype=np.int64)
    goals = np.empty(order.size, dtype=np.int64)
    for j, m in enumerate(order):
        goal = split.goal(m)
        cell = draw_start(split.distances[m], goal, rng)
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


def score(encoder: CNNEncoder, problems: Problems, reference: tuple[np.ndarray, np.ndarray],
          precision: str, g_ratio: float) -> dict[str, float]:
    """The paper's metrics of ``encoder``'s planning-time search on ``problems`` against the
    reference search's (path lengths, expansions) there."""
    phi = encode(encoder, problems, precision)
    lengths, expansions = path_lengths(problems.free, phi, problems.starts, problems.goals, g_ratio)
    return search_metrics(lengths, expansions, *reference)


def search_metrics(
    lengths: np.ndarray, expansions: np.ndarray, ref_lengths: np.ndarray, ref_expansions: np.ndarray
) -> dict[str, float]:
    """The paper's metrics against the reference search (module doc)."""
    from gridbench.stats import search_efficiency

    return search_efficiency(
        lengths, expansions, ref_lengths, ref_expansions,
        success=lengths > 0, ref_success=ref_lengths > 0,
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
    suite: Any,
    *,
    seed: int = 0,
    out: str | Path | None = None,
    restart: bool = False,
    progress: bool | None = None,
    max_steps: int | None = None,
) -> TrainResult:
    """Train on ``suite``'s dataset (its train split), validate on its valid split; write the
    checkpoint (default ``checkpoint.default_path(seed)``), its curves and resumable state.
    ``max_steps`` stops (as an interruption does, state saved) after that many batches."""
    from tqdm import tqdm

    from gridbench.maps.planning_dataset import read_planning_dataset
    from gridbench.scenarios.planning import draw_start
    from planners.neural_astar.planner import resolve_precision

    cfg = replace(cfg, precision=resolve_precision(cfg.precision))
    data_path = _dataset_path(suite)
    path = Path(out) if out is not None else checkpoint.default_path(seed)
    state_file = checkpoint.state_path(path)
    identity = {"config": asdict(cfg), "seed": seed, "dataset": data_path.name}
    if not restart and path.is_file():
        try:
            _, meta = checkpoint.load(path)
        except GridbenchError:
            meta = {}
        if meta.get("identity") == identity and meta.get("finished"):
            return TrainResult(path, int(meta["steps"]), int(meta["epochs"]),
                               dict(meta.get("metrics", {})), float(meta["wall_s"]), already=True)
    torch.set_num_threads(cfg.threads)
    numba.set_num_threads(min(cfg.threads, numba.config.NUMBA_NUM_THREADS))
    torch.manual_seed(seed)
    train_split = read_planning_dataset(data_path, "train")
    directions = None
    if cfg.demonstration == "dataset":
        from gridbench.maps.planning_dataset import read_directions

        directions = read_directions(data_path, "train")
    valid = validation_problems(data_path, suite.seed, cfg.valid_starts)
    ones = valid.free.astype(np.float64)
    valid_ref = path_lengths(valid.free, ones, valid.starts, valid.goals, cfg.g_ratio)
    encoder = CNNEncoder()
    opt = torch.optim.RMSprop(encoder.parameters(), lr=cfg.lr)
    _, height, width = train_split.grids.shape
    # Maps where no cell but the goal reaches the goal have no start to draw: left out.
    usable = np.flatnonzero(np.isfinite(train_split.distances).reshape(len(train_split), -1)
                            .sum(axis=1) > 1)
    if usable.size == 0:
        raise GridbenchError(f"{data_path}: no train map has a cell that reaches its goal")
    holdout = None
    if cfg.holdout_maps:
        if cfg.holdout_maps >= usable.size:
            raise GridbenchError(
                f"setting holdout_maps={cfg.holdout_maps} leaves no train map to learn from "
                f"({usable.size} usable)"
            )
        usable, held = usable[: -cfg.holdout_maps], usable[-cfg.holdout_maps :]
        holdout = holdout_problems(train_split, held, seed, cfg.valid_starts)
        hold_ref = path_lengths(holdout.free, holdout.free.astype(np.float64), holdout.starts,
                                holdout.goals, cfg.g_ratio)
    chooser = None
    if cfg.select == "valid":
        chooser = validation_problems(data_path, suite.seed + SELECT_SEED_OFFSET, cfg.valid_starts)
        choose_ref = path_lengths(chooser.free, chooser.free.astype(np.float64), chooser.starts,
                                  chooser.goals, cfg.g_ratio)
    n_maps = int(usable.size)
    per_epoch = -(-n_maps * cfg.starts_per_map // cfg.batch_size)
    total = per_epoch * cfg.epochs
    step, rows, wall_before = 0, [], 0.0
    resumed_from = 0
    best: dict[str, Any] = {"hmean": -1.0, "epoch": 0, "state": None}
    # Sum of the weights after each of the last `average` epochs (float64; counters kept).
    averaged: dict[str, torch.Tensor] | None = None
    if not restart and state_file.is_file():
        try:
            saved = torch.load(state_file, map_location="cpu", weights_only=True)
            meta = json.loads(saved["meta"])
            if meta.get("identity") != identity:
                raise GridbenchError(
                    f"{state_file}: a training state with other settings is there; rerun with "
                    "--restart to start over"
                )
            encoder.load_state_dict(saved["encoder"])
            opt.load_state_dict(saved["opt"])
            if "averaged" in saved:
                averaged = saved["averaged"]
            if "best" in saved:
                best = {"hmean": float(meta["best_hmean"]), "epoch": int(meta["best_epoch"]),
                        "state": saved["best"]}
        except GridbenchError:
            raise
        except Exception as exc:
            raise GridbenchError(
                f"{state_file}: damaged training state ({type(exc).__name__}); rerun with "
                "--restart"
            ) from None
        step, rows, wall_before = int(meta["step"]), list(meta["rows"]), float(meta["wall_s"])
        resumed_from = step
    limit = max(1, int(cfg.tmax * height * width))
    bar = tqdm(total=total, initial=step, unit="batch", desc="neural-astar", file=sys.stderr,
               disable=(not progress) if progress is not None else None, dynamic_ncols=True)
    t0 = time.perf_counter()

    def wall() -> float:
        return wall_before + time.perf_counter() - t0

    def save_state() -> None:
        meta = {"identity": identity, "step": step, "rows": rows, "wall_s": wall(),
                "best_hmean": best["hmean"], "best_epoch": best["epoch"]}
        state_file.parent.mkdir(parents=True, exist_ok=True)
        tmp = state_file.with_name(state_file.name + ".tmp")
        saved = {"encoder": encoder.state_dict(), "opt": opt.state_dict(),
                 "meta": json.dumps(meta)}
        if best["state"] is not None:
            saved["best"] = best["state"]
        if averaged is not None:
            saved["averaged"] = averaged
        torch.save(saved, tmp)
        tmp.replace(state_file)

    losses: list[float] = []
    interrupted = max_steps is not None and step >= max_steps and step < total
    with StopFlag() as stop:
        while step < total and not interrupted:
            epoch, batch_index = divmod(step, per_epoch)
            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(epoch,)))
            order = np.concatenate(
                [usable[rng.permutation(n_maps)] for _ in range(cfg.starts_per_map)]
            )
            transforms = rng.integers(8, size=order.size) if cfg.augment == "dihedral" else None
            starts = np.empty(order.size, dtype=np.int64)
            for j, m in enumerate(order):
                cell = draw_start(train_split.distances[m], train_split.goal(m), rng)
                assert cell is not None
                starts[j] = cell[0] * width + cell[1]
            for b in range(batch_index, per_epoch):
                pick = slice(b * cfg.batch_size, (b + 1) * cfg.batch_size)
                maps = order[pick]
                free = ~train_split.grids[maps]
                dist = np.where(np.isinf(train_split.distances[maps]), -1.0,
                                train_split.distances[maps])
                target_maps = demonstrations(
                    dist, starts[pick], None if directions is None else directions[maps]
                )
                start_maps = np.zeros(free.shape, dtype=np.float32)
                start_maps.reshape(len(maps), -1)[np.arange(len(maps)), starts[pick]] = 1.0
                goal_maps = np.zeros(free.shape, dtype=np.float32)
                for j, m in enumerate(maps):
                    goal_maps[j][train_split.goal(m)] = 1.0
                if transforms is not None:
                    ks = transforms[pick]
                    free = np.stack([dihedral(a, k) for a, k in zip(free, ks, strict=True)])
                    target_maps = np.stack(
                        [dihedral(a, k) for a, k in zip(target_maps, ks, strict=True)]
                    )
                    start_maps = np.stack([dihedral(a, k) for a, k in zip(start_maps, ks,
                                                                          strict=True)])
                    goal_maps = np.stack([dihedral(a, k) for a, k in zip(goal_maps, ks,
                                                                         strict=True)])
                free = np.ascontiguousarray(free)
                s_flat = start_maps.reshape(len(maps), -1).argmax(1)
                g_flat = goal_maps.reshape(len(maps), -1).argmax(1)
                target = torch.from_numpy(np.ascontiguousarray(target_maps))
                encoder.train()
                with torch.autocast("cpu", torch.bfloat16, enabled=cfg.precision == "bfloat16"):
                    x = batch_inputs(torch.from_numpy(free.astype(np.float32)),
                                     torch.from_numpy(s_flat), torch.from_numpy(g_flat))
                    phi = encoder(x)[:, 0]
                histories, _ = CompiledSearch.apply(phi.float(), free, s_flat, g_flat,
                                                    cfg.g_ratio, limit)
                loss = (histories - target.reshape(len(maps), -1)).abs().mean()
                opt.zero_grad()
                loss.backward()
                for group in opt.param_groups:
                    group["lr"] = learning_rate(cfg, step, total)
                opt.step()
                losses.append(float(loss.detach()))
                step += 1
                bar.update(1)
                if step % per_epoch == 0:
                    m = score(encoder, valid, valid_ref, cfg.precision, cfg.g_ratio)
                    row = {"epoch": step // per_epoch, "step": step,
                           "loss": float(np.mean(losses)) if losses else float("nan"),
                           **{k: m[k] for k in ("opt", "exp", "hmean", "ratio")},
                           "wall_s": round(wall(), 2)}
                    if holdout is not None:
                        h = score(encoder, holdout, hold_ref, cfg.precision, cfg.g_ratio)
                        row.update({f"holdout_{k}": h[k] for k in ("opt", "exp", "hmean")})
                        if cfg.select == "holdout" and h["hmean"] > best["hmean"]:
                            best = _best(h, row, encoder)
                    if chooser is not None:
                        h = score(encoder, chooser, choose_ref, cfg.precision, cfg.g_ratio)
                        row.update({f"select_{k}": h[k] for k in ("opt", "exp", "hmean")})
                        if h["hmean"] > best["hmean"]:
                            best = _best(h, row, encoder)
                    rows.append(row)
                    if cfg.average and row["epoch"] > cfg.epochs - cfg.average:
                        averaged = _accumulate(averaged, encoder.state_dict())
                    losses = []
                    bar.set_postfix(opt=f"{m['opt']:.3f}", exp=f"{m['exp']:.3f}",
                                    hmean=f"{m['hmean']:.3f}")
                    save_state()
                    _write_curves(checkpoint.curves_path(path), rows)
                if stop.requested or (max_steps is not None and step >= max_steps
                                      and step < total):
                    interrupted = True
                    break
            if interrupted:
                break
    bar.close()
    if interrupted:
        save_state()
        if stop.requested:
            raise KeyboardInterrupt
        last = rows[-1] if rows else {}
        return TrainResult(path, step, step // per_epoch, dict(last), wall(),
                           resumed_from=resumed_from)
    final = rows[-1] if rows else {}
    weights = encoder.state_dict()
    if best["state"] is not None:
        weights = best["state"]
        final = next(r for r in rows if r["epoch"] == best["epoch"])
    if averaged is not None:
        weights = {k: (v / cfg.average).to(weights[k].dtype) if v.is_floating_point() else v
                   for k, v in averaged.items()}
        encoder.load_state_dict(weights)
        m = score(encoder, valid, valid_ref, cfg.precision, cfg.g_ratio)
        final = {"epoch": cfg.epochs, **{k: m[k] for k in ("opt", "exp", "hmean", "ratio")}}
    meta = {
        "model": "neural-astar",
        "encoder": "cnn",
        "identity": identity,
        "finished": True,
        "config": asdict(cfg),
        "seed": seed,
        "steps": step,
        "epochs": cfg.epochs,
        "wall_s": round(wall(), 2),
        "dataset": {"file": data_path.name, "train": n_maps, "valid_problems": len(valid)},
        "suite": suite.name,
        "metrics": {k: final.get(k) for k in ("opt", "exp", "hmean", "ratio")},
        "selected_epoch": final.get("epoch"),
        "averaged_epochs": cfg.average,
        "versions": _versions(),
    }
    if holdout is not None:
        meta["dataset"]["holdout_maps"] = cfg.holdout_maps
    if chooser is not None:
        meta["dataset"]["select_seed"] = suite.seed + SELECT_SEED_OFFSET
    checkpoint.save(path, weights, meta)
    _write_curves(checkpoint.curves_path(path), rows)
    state_file.unlink(missing_ok=True)
    return TrainResult(path, step, cfg.epochs, dict(meta["metrics"]), meta["wall_s"],
                       resumed_from=resumed_from)


def _best(scores: dict[str, Any], row: dict[str, Any], encoder: torch.nn.Module) -> dict[str, Any]:
    """The epoch of ``row`` as the best so far: its selection Hmean and a copy of the weights."""
    return {"hmean": float(scores["hmean"]), "epoch": row["epoch"],
            "state": {k: v.clone() for k, v in encoder.state_dict().items()}}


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


def _write_curves(path: Path, rows: list[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(CURVE_FIELDS))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k) for k in CURVE_FIELDS})
    tmp.replace(path)
