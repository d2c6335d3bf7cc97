"""What every trainer shares (the framework side of ``gridbench train``).

- What a trainer is told: :func:`spec_for` makes the ``api.TrainingSpec`` of a suite, with its
  training scenarios (:class:`DistributionSampler`, for suites with a map generator) or its
  planning dataset (:class:`PlanningData`); :func:`generators` gives the random streams to draw
  them with, never those of the suite's evaluation scenarios.
- Settings: :class:`SettingError` and the checks of ``--set`` (:func:`check_settings`,
  :func:`parse_settings`) and ``--steps`` (:func:`check_steps`).
- The loop: :func:`run` drives a :class:`Loop` (one step at a time, Ctrl-C and SIGTERM through
  :class:`StopFlag`: the step finishes, the state is saved, the training stops), with a
  :func:`progress_bar`; :class:`StateFile` saves and reloads the resumable state next to the
  checkpoint, :func:`write_curves` the training curves (CSV).
- Records: where checkpoints go (:func:`checkpoint_dir`, :func:`state_path`,
  :func:`curves_path`), :func:`file_digest`, :func:`distribution_digest`, :func:`provenance`,
  :func:`versions`, :func:`search_efficiency` (the metrics of Neural A*), :func:`find_suite`.
- :func:`train_one`: one training by trainer name (the task a sweep, ``gridbench train A,B
  --seeds ...``, sends to each worker process or Ray task of the execution layer).

Importing this module imports neither torch nor the scenario code: planners import it to find
their checkpoints.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import os
import signal
import sys
import threading
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import cached_property
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from gridbench.api import Cell, ConfigError, ScenarioArrays, TrainingSpec
from gridbench.api import _distribution_digest as api_distribution_digest
from gridbench.errors import GridbenchError, close_matches

#: Where trained checkpoints go and are looked for (default ``checkpoints`` in the current folder).
CHECKPOINTS_ENV = "GRIDBENCH_CHECKPOINTS"
#: Set to another folder, or to nothing to ignore the checkpoints shipped in the package.
SHIPPED_ENV_VAR = "GRIDBENCH_SHIPPED_CHECKPOINTS"
#: Spawn key of the training streams (:func:`generators`); a suite's evaluation scenario ``i``
#: is drawn from ``spawn_key=(i,)``, the training streams from ``(TRAIN_KEY, j)``.
TRAIN_KEY = 0x7D9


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


def distribution_digest(distribution: Mapping[str, Any]) -> str:
    """12 hex digits of sha256 over the canonical JSON of a suite's ``distribution()``
    (``TrainingSpec.distribution_digest``; it names the DQN checkpoints). Computed by the
    contract (``gridbench.api``), which compares a run's training distribution with it."""
    return api_distribution_digest(distribution)


# -- what a trainer is told: the spec, its sampler and its dataset -------------------------------


def generators(seed: int, names: Sequence[str]) -> dict[str, np.random.Generator]:
    """One generator per name for a training with ``seed``, spawned in order from
    ``SeedSequence(seed, spawn_key=(TRAIN_KEY,))``: the same streams for the same seed and
    names, and never one of a suite's evaluation streams (``api.ScenarioSampler``)."""
    seqs = np.random.SeedSequence(seed, spawn_key=(TRAIN_KEY,)).spawn(len(names))
    return {n: np.random.default_rng(s) for n, s in zip(names, seqs, strict=True)}


class DistributionSampler:
    """``api.ScenarioSampler`` of a suite with a map generator: its distribution's scenarios
    (``gridbench.scenarios.DistributionSource``), and scenarios drawn as the suite draws them."""

    def __init__(self, suite: Any) -> None:
        from gridbench.scenarios import DistributionSource

        self._source = DistributionSource.from_suite(suite)
        self._suite = suite
        self.height, self.width = self._source.height, self._source.width
        self.max_steps = self._source.max_steps
        self.moves = self._source.moves

    def __repr__(self) -> str:
        return f"DistributionSampler({self._source!r})"

    def draw(self, count: int, rng: np.random.Generator) -> Any:
        """``count`` fresh scenarios (a ``gridbench.scenarios.ScenarioBatch``)."""
        return self._source.draw(count, rng)

    def scenarios(self, count: int, seed: int) -> ScenarioArrays:
        """``count`` scenarios of the distribution drawn with ``seed`` as a suite draws them
        (the suite's own seed gives its evaluation scenarios)."""
        from gridbench.scenarios import generate_scenarios

        suite = self._suite
        scen = generate_scenarios(
            suite.generator,
            suite.params,
            self.height,
            self.width,
            count,
            seed,
            min_distance=suite.min_distance,
            max_distance=suite.max_distance,
            moves=self.moves,
        )
        w = self.width
        return ScenarioArrays(
            np.stack([s.grid for s in scen]),
            np.array([s.start[0] * w + s.start[1] for s in scen]),
            np.array([s.goal[0] * w + s.goal[1] for s in scen]),
            np.array([s.optimal for s in scen]),
        )


class PlanningData:
    """``api.PlanningDataset`` of a planning-dataset suite: its ``.npz`` file, found as the
    suite finds it (its folder, ``--maps-dir``, ``$GRIDBENCH_MAPS``) when first asked."""

    #: The split a trainer learns from.
    TRAIN = "train"

    def __init__(self, suite: Any) -> None:
        self._suite = suite

    @cached_property
    def _first(self) -> Any:
        return self._suite.map_files()[0]

    @property
    def path(self) -> Path:
        """The dataset file."""
        return Path(self._first.path)

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def split(self) -> str:
        """The split the suite evaluates on."""
        return str(self._first.split)

    @property
    def direction_moves(self) -> tuple[Cell, ...]:
        from gridbench.maps.planning_dataset import DIRECTION_MOVES

        return DIRECTION_MOVES

    def _check_training(self) -> None:
        if self.split == self.TRAIN:
            raise GridbenchError(
                f"{self._suite.path}: the suite evaluates on the {self.TRAIN} split of "
                f"{self.name}, the split a trainer learns from; train for a suite with "
                "split: valid or test"
            )

    def training_split(self) -> Any:
        """The ``train`` split (``PlanningSplit``), refused where the suite evaluates on it."""
        from gridbench.maps.planning_dataset import read_planning_dataset

        self._check_training()
        return read_planning_dataset(self.path, self.TRAIN)

    def training_directions(self) -> np.ndarray:
        """The ``train`` split's optimal directions (``read_directions``)."""
        from gridbench.maps.planning_dataset import read_directions

        self._check_training()
        return read_directions(self.path, self.TRAIN)

    def scenarios(self, split: str, seed: int, per_map: int) -> list[Any]:
        """``per_map`` queries per map of ``split``, drawn as a suite with ``seed`` and
        ``count = per_map * maps`` draws them."""
        from gridbench.maps.planning_dataset import dataset_maps
        from gridbench.scenarios.planning import planning_scenarios

        maps = list(dataset_maps(self.path, split, self.name))
        scenarios, _ = planning_scenarios(maps, per_map * len(maps), seed, self._suite.moves)
        return scenarios

    def draw_start(
        self, distances: np.ndarray, goal: Cell, rng: np.random.Generator
    ) -> Cell | None:
        from gridbench.scenarios.planning import draw_start

        return draw_start(distances, goal, rng)


def spec_for(suite: Any) -> TrainingSpec:
    """The ``api.TrainingSpec`` of a ``gridbench.suite.Suite``; reads no map file."""
    from gridbench.maps.sources import PlanningDatasetSource
    from gridbench.runner import suite_ref

    sampler = None
    no_sampler = ""
    if suite.generator is not None:
        sampler = DistributionSampler(suite)
    else:
        no_sampler = (
            f"{suite.path}: its maps come from files ({suite.source}), so it has no map "
            "distribution to train on; use a suite with map.generator"
        )
    distribution = suite.distribution()
    return TrainingSpec(
        name=suite.name,
        ref=suite_ref(suite),
        path=str(suite.path),
        distribution=distribution,
        distribution_digest=distribution_digest(distribution),
        moves=suite.moves,
        budget=suite.budget,
        seed=suite.seed,
        count=suite.requested_count,
        maps=suite.source,
        height=suite.height if suite.generator is not None else None,
        width=suite.width if suite.generator is not None else None,
        sampler=sampler,
        dataset=PlanningData(suite) if isinstance(suite.map, PlanningDatasetSource) else None,
        no_sampler=no_sampler,
        hash_of=lambda: suite.hash,
    )


def find_suite(distribution: Mapping[str, Any], folder: str | Path = "suites") -> Path | None:
    """A suite file under ``folder`` whose distribution is ``distribution`` (for messages)."""
    from gridbench.suite import find_suites, load_suite

    wanted = distribution_digest(distribution)
    for path in find_suites(folder):
        try:
            if distribution_digest(load_suite(path).distribution()) == wanted:
                return path
        except GridbenchError:
            continue
    return None


# -- records ------------------------------------------------------------------------------------


def provenance() -> dict[str, Any]:
    """Package versions, git commit and machine: what ``gridbench run`` stores with a run."""
    from gridbench.runner import provenance as run_provenance

    return run_provenance()


def versions() -> dict[str, str]:
    """The package versions of :func:`provenance`."""
    return provenance()["versions"]


def search_efficiency(
    cost: np.ndarray,
    expansions: np.ndarray,
    ref_cost: np.ndarray,
    ref_expansions: np.ndarray,
    success: np.ndarray | None = None,
    ref_success: np.ndarray | None = None,
) -> dict[str, float]:
    """The metrics of Neural A* against a reference search on the same queries (``opt``,
    ``exp``, ``hmean``, ``ratio``, ``n``): ``gridbench.stats.search_efficiency``, which the
    leaderboard reports."""
    from gridbench.stats import search_efficiency as efficiency

    return efficiency(cost, expansions, ref_cost, ref_expansions, success, ref_success)


# -- settings -----------------------------------------------------------------------------------


class SettingError(ConfigError):
    """A bad ``--set`` or ``--steps``: a ``ConfigError`` (the trainer contract), so also the
    ``GridbenchError`` every command reports in one line. Messages start with the trainer."""


def check_settings(trainer: str, settings: Mapping[str, Any], known: Sequence[str]) -> None:
    """A ``SettingError`` for the first setting not in ``known`` (with "did you mean")."""
    for key in settings:
        if key not in known:
            raise SettingError(
                f"{trainer}: unknown setting {key!r}{close_matches(str(key), known)} "
                f"(settings: {', '.join(known)})"
            )


def check_steps(trainer: str, steps: Any) -> int | None:
    """``--steps``: None or an integer >= 1 (``SettingError`` otherwise)."""
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        raise SettingError(f"{trainer}: steps must be an integer >= 1, got {steps!r}")
    return steps


C = TypeVar("C")


def parse_settings(cls: type[C], settings: Mapping[str, Any] | None, trainer: str) -> C:
    """``cls(**settings)`` for a dataclass of ``int``, ``float`` and ``Literal`` fields, values
    given as strings (``--set``) or already typed: an unknown name, a value that is not of its
    field's type and the dataclass's own ``ValueError`` are each a one-line ``SettingError``."""
    settings = dict(settings or {})
    hints = typing.get_type_hints(cls)
    known = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    check_settings(trainer, settings, known)
    values: dict[str, Any] = {}
    for key, raw in settings.items():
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
            raise SettingError(f"{trainer}: setting {key}={raw!r}: {reason}") from None
        values[key] = value
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise SettingError(f"{trainer}: {exc}") from None


# -- the loop, its state, its curves, its progress ----------------------------------------------


class Loop(Protocol):
    """One training, as :func:`run` drives it: ``step`` of ``total`` steps done; ``start``
    (the clock and the progress bar), ``advance`` (one step), ``pause`` (stopped early: the
    state saved) and ``finish`` (the budget spent: the checkpoint written)."""

    step: int
    total: int

    def start(self, progress: bool | None) -> None: ...

    def advance(self) -> None: ...

    def pause(self) -> Any: ...

    def finish(self) -> Any: ...


def run(loop: Loop, progress: bool | None = None, stop_at: int | None = None) -> Any:
    """Advance ``loop`` until its budget is spent, then ``finish``; or until Ctrl-C / SIGTERM
    (the step in hand finishes, ``pause`` saves the state, and ``KeyboardInterrupt`` is
    raised) or ``stop_at`` steps are done (``pause``, whose result is returned)."""

    def stopping() -> bool:
        return stop_at is not None and stop_at <= loop.step < loop.total

    interrupted = stopping()
    with StopFlag() as stop:
        loop.start(progress)
        while loop.step < loop.total and not interrupted:
            loop.advance()
            interrupted = stop.requested or stopping()
    if interrupted:
        result = loop.pause()
        if stop.requested:
            raise KeyboardInterrupt
        return result
    return loop.finish()


def progress_bar(
    total: int, initial: int, unit: str, desc: str, progress: bool | None, **options: Any
) -> Any:
    """A tqdm bar on stderr: shown where ``progress`` is True, never where False, and where
    None only on a terminal."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        unit=unit,
        desc=desc,
        disable=(not progress) if progress is not None else None,
        file=sys.stderr,
        dynamic_ncols=True,
        **options,
    )


class StateFile:
    """The resumable state of a training next to its checkpoint (``state_path``): tensors and
    a JSON ``meta`` with the training's ``identity``, in one ``torch.save`` file written
    atomically and loaded with ``weights_only=True``."""

    def __init__(self, checkpoint: str | Path) -> None:
        self.path = state_path(checkpoint)

    def save(self, tensors: Mapping[str, Any], meta: Mapping[str, Any]) -> None:
        import torch

        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        torch.save({**tensors, "meta": json.dumps(meta, default=int)}, tmp)
        tmp.replace(self.path)

    def load(self, same: Callable[[Any], bool]) -> tuple[dict[str, Any], dict[str, Any]] | None:
        """(the tensors, the meta) of the saved state, None where there is none. A state whose
        identity ``same`` refuses (another training's) and a damaged one are each a
        ``GridbenchError`` that says to ``--restart``."""
        import torch

        if not self.path.is_file():
            return None
        try:
            saved = torch.load(self.path, map_location="cpu", weights_only=True)
            meta = json.loads(saved["meta"])
            agrees = same(meta["identity"])
        except Exception as exc:  # damaged, truncated or not ours: say so in one line
            raise self.damaged(exc) from None
        if not agrees:
            raise GridbenchError(
                f"{self.path}: a training state with other settings is there; rerun with "
                "--restart to start over, or --out to train elsewhere"
            )
        return saved, meta

    def damaged(self, exc: BaseException) -> GridbenchError:
        """The one-line error of a state that cannot be restored (``exc`` says why)."""
        text = str(exc).splitlines()[0][:200] if str(exc) else ""
        return GridbenchError(
            f"{self.path}: damaged training state ({type(exc).__name__}: {text}); rerun "
            "with --restart to start over"
        )

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def write_curves(
    path: str | Path, fields: Sequence[str], rows: Iterable[Mapping[str, Any]]
) -> Path:
    """The training curves: one CSV row per row (its ``fields``, empty where missing), written
    atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(fields))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k) for k in fields})
    tmp.replace(path)
    return path


# -- one training by name ------------------------------------------------------------------------


def train_one(
    trainer: str,
    suite: str,
    seed: int,
    steps: int | None,
    settings: dict[str, Any],
    restart: bool,
    maps_dirs: Sequence[str] = (),
) -> str:
    """Train ``trainer`` (a ``gridbench.trainers`` name) for ``suite`` (a path or name, its
    relative map paths also looked up in ``maps_dirs``) with ``seed``; returns the trainer's
    one-line summary."""
    from gridbench import registry
    from gridbench.suite import load_suite

    return registry.trainer(trainer).train(
        spec_for(load_suite(suite, maps_dirs=list(maps_dirs))),
        seed=seed,
        steps=steps,
        settings=settings,
        restart=restart,
        progress=False,
    )
