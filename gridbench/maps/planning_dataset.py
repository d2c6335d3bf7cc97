"""Planning datasets of GPPN and Neural A* (``.npz``): the maps, goals and distances of a split.

The layout is that of the planning-datasets generator of GPPN (Lee et al., "Gated Path Planning
Networks", 2018), used unchanged by Neural A* (Yonetani et al., ICML 2021), e.g. the Neural A*
repository's ``data/mazes_032_moore_c8.npz``. Twelve arrays ``arr_0`` ... ``arr_11``, four per
split, the splits in the order train, valid, test (``SPLITS``); for split ``k``:

======================  =====================  ================================================
array                   shape                  meaning
======================  =====================  ================================================
``arr_{4k}``            (N, H, W)              maps: 1 = free, 0 = blocked
``arr_{4k+1}``          (N, 1, H, W)           one-hot goal maps (one goal per map)
``arr_{4k+2}``          (N, A, 1, H, W)        optimal-direction maps, one-hot over the
                                               moves ``DIRECTION_MOVES`` (read only by
                                               ``read_directions``, for demonstrations:
                                               gridbench grades paths itself)
``arr_{4k+3}``          (N, 1, H, W)           negated shortest distances to the goal;
                                               ``-1024`` where blocked or unreachable
======================  =====================  ================================================

A file may hold fewer splits (the trainval copy in this project's shared data holds train and
valid); asking for a split it lacks is an error naming the file and the split. The distances are
those of the dataset's own movement model (``*_moore_*``: 8 neighbours, unit cost, corner
cutting allowed); this module only reads them, ``gridbench.scenarios.planning`` checks them
against gridbench's oracle.

Grids and arrays only: ``read_planning_dataset`` returns a ``PlanningSplit``, ``dataset_maps``
the same as ``DatasetMap`` objects (one per map, a ``MapFile`` with its goal and distances) for
``gridbench.maps.files.load_maps``. Files are read with ``allow_pickle=False``. Bad input raises
``PlanningDatasetError`` (a ``GridbenchError``) in one line that starts with the file name.
"""

from __future__ import annotations

import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gridbench.api import Cell
from gridbench.errors import GridbenchError
from gridbench.maps.mapfile import MapFile

#: The splits of a dataset file, in the order their arrays appear.
SPLITS: tuple[str, ...] = ("train", "valid", "test")
#: The (negated) distance the datasets store for blocked and unreachable cells.
UNREACHABLE = -1024.0
#: Arrays per split: maps, goal maps, optimal-direction maps, negated distances.
ARRAYS_PER_SPLIT = 4
#: The most a dataset file's arrays may take unpacked (a small .npz can hold a zip bomb).
MAX_UNPACKED_BYTES = 2 * 1024**3


#: The move of each direction channel of a moore dataset (8 channels): up, right, left, down,
#: up-right, up-left, down-right, down-left, as ``(d_row, d_col)`` (checked on the shared maze
#: dataset: following them descends the distances by one per step).
DIRECTION_MOVES: tuple[tuple[int, int], ...] = (
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 0),
    (-1, 1),
    (-1, -1),
    (1, 1),
    (1, -1),
)


class PlanningDatasetError(GridbenchError):
    """A file that is not a planning dataset, or lacks the split asked for."""


@dataclass(frozen=True, eq=False)
class PlanningSplit:
    """One split of a planning dataset.

    ``grids`` (N, H, W) bool, True = blocked; ``goals`` (N, 2) int64 ``(row, col)`` cells;
    ``distances`` (N, H, W) float64, the dataset's shortest distance to the goal, ``inf`` where
    blocked or unreachable.
    """

    path: Path
    split: str
    grids: np.ndarray
    goals: np.ndarray
    distances: np.ndarray

    def __len__(self) -> int:
        return int(self.grids.shape[0])

    def goal(self, index: int) -> Cell:
        return int(self.goals[index, 0]), int(self.goals[index, 1])


@dataclass(frozen=True, eq=False)
class DatasetMap(MapFile):
    """Map ``index`` of a dataset split, as a suite's map: its grid, the dataset's goal, and the
    dataset's distances to it (float64, ``inf`` where blocked or unreachable).

    Only the first map of a file lists the file in ``files``, so a suite's content digest reads
    its bytes once.
    """

    split: str = ""
    index: int = 0
    goal: Cell = (0, 0)
    distances: np.ndarray | None = None


def _array_names(split_index: int) -> list[str]:
    first = ARRAYS_PER_SPLIT * split_index
    return [f"arr_{first + k}" for k in range(ARRAYS_PER_SPLIT)]


def _held_splits(names: set[str]) -> list[str]:
    return [s for k, s in enumerate(SPLITS) if set(_array_names(k)) <= names]


_NOT_A_DATASET = (
    "is not a planning dataset (a GPPN / Neural A* .npz with arrays arr_0 ... arr_11: maps, goal "
    "maps, optimal directions, negated distances per split)"
)


def dataset_splits(path: str | Path) -> list[str]:
    """The splits ``path`` holds, in file order (``PlanningDatasetError`` if it is no dataset)."""
    with _open(Path(path)) as data:
        return _held_splits(set(data.files))


def _open(path: Path) -> np.lib.npyio.NpzFile:
    from gridbench.safe_yaml import iter_regular

    # The first bytes through the checked reader: a regular file, opened without blocking (a
    # FIFO or device swapped in since the suite's check is refused, not waited on).
    chunks = iter_regular(path, "planning dataset", MAX_UNPACKED_BYTES)
    try:
        magic = next(chunks, b"")[:4]
    except GridbenchError as exc:
        raise PlanningDatasetError(str(exc)) from None
    finally:
        chunks.close()
    if magic not in (b"PK\x03\x04", b"PK\x05\x06"):  # a zip file, or an empty one
        raise PlanningDatasetError(f"{path} {_NOT_A_DATASET}: not an .npz (zip) archive")
    try:
        with zipfile.ZipFile(path) as archive:
            unpacked = sum(info.file_size for info in archive.infolist())
    except (OSError, zipfile.BadZipFile, ValueError) as exc:
        reason = str(exc).splitlines()[0][:80] if str(exc) else type(exc).__name__
        raise PlanningDatasetError(f"{path} {_NOT_A_DATASET}: {reason}") from None
    if unpacked > MAX_UNPACKED_BYTES:
        raise PlanningDatasetError(
            f"{path}: its arrays would take {unpacked / 1024**3:.1f} GiB unpacked (at most "
            f"{MAX_UNPACKED_BYTES / 1024**3:.0f} GiB); not read"
        )
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, pickle.UnpicklingError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise PlanningDatasetError(f"{path} {_NOT_A_DATASET}: {reason}") from None
    names = set(data.files)
    if not _held_splits(names):
        data.close()
        listed = ", ".join(sorted(names)[:4]) + (", ..." if len(names) > 4 else "")
        raise PlanningDatasetError(
            f"{path} {_NOT_A_DATASET}: it holds {listed or 'no arrays'}, not arr_0 ... arr_3"
        )
    return data


def _load(data: np.lib.npyio.NpzFile, name: str, path: Path) -> np.ndarray:
    try:
        return np.asarray(data[name])
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise PlanningDatasetError(f"{path}: cannot read array {name}: {reason}") from None


def _planes(
    array: np.ndarray, name: str, what: str, count: int, shape: tuple[int, int], path: Path
) -> np.ndarray:
    """``array`` as (count, H, W), accepting a singleton channel axis (N, 1, H, W)."""
    if array.ndim == 4 and array.shape[1] == 1:
        array = array[:, 0]
    if array.shape != (count, *shape):
        raise PlanningDatasetError(
            f"{path}: {name} ({what}) has shape {array.shape}, expected "
            f"({count}, 1, {shape[0]}, {shape[1]}) to match the maps"
        )
    if not np.issubdtype(array.dtype, np.number) or np.issubdtype(array.dtype, np.complexfloating):
        raise PlanningDatasetError(f"{path}: {name} ({what}) holds {array.dtype}, not numbers")
    return array


def read_planning_dataset(path: str | Path, split: str) -> PlanningSplit:
    """Read split ``split`` (train, valid or test) of the dataset file ``path``, checked."""
    path = Path(path)
    if split not in SPLITS:
        raise PlanningDatasetError(
            f"{path}: unknown split {split!r} (use one of {', '.join(SPLITS)})"
        )
    with _open(path) as data:
        held = _held_splits(set(data.files))
        if split not in held:
            raise PlanningDatasetError(
                f"{path}: split {split!r} is not in this file (it holds {', '.join(held)})"
            )
        maps_name, goals_name, _, dist_name = _array_names(SPLITS.index(split))
        maps = _load(data, maps_name, path)
        if maps.ndim != 3 or 0 in maps.shape:
            raise PlanningDatasetError(
                f"{path}: {maps_name} (the {split} maps) has shape {maps.shape}, expected "
                "(N, H, W) with N, H, W >= 1"
            )
        if not (np.issubdtype(maps.dtype, np.number) or maps.dtype == np.bool_):
            raise PlanningDatasetError(
                f"{path}: {maps_name} (the {split} maps) holds {maps.dtype}, not numbers"
            )
        count, shape = maps.shape[0], maps.shape[1:]
        goal_maps = _planes(
            _load(data, goals_name, path), goals_name, "goal maps", count, shape, path
        )
        negated = _planes(_load(data, dist_name, path), dist_name, "distances", count, shape, path)
    return _checked(path, split, maps, goal_maps, negated, (maps_name, goals_name, dist_name))


def _checked(
    path: Path,
    split: str,
    maps: np.ndarray,
    goal_maps: np.ndarray,
    negated: np.ndarray,
    names: tuple[str, str, str],
) -> PlanningSplit:
    maps_name, goals_name, dist_name = names
    where = f"{path} ({split})"
    bad = ~np.isin(maps, (0, 1))
    if bad.any():
        i, r, c = (int(v) for v in np.argwhere(bad)[0])
        raise PlanningDatasetError(
            f"{where}: map {i} holds {maps[i, r, c].item()!r} at {(r, c)} in {maps_name}; "
            "maps hold 1 (free) and 0 (blocked)"
        )
    grids = np.ascontiguousarray(maps == 0)
    ones = goal_maps == 1
    per_map = ones.reshape(len(grids), -1).sum(axis=1)
    stray = (goal_maps != 0) & ~ones
    for i in range(len(grids)):
        if per_map[i] != 1 or stray[i].any():
            raise PlanningDatasetError(
                f"{where}: map {i} has {int(per_map[i])} goal cells in {goals_name}, expected a "
                "one-hot goal map"
            )
    goals = np.argwhere(ones)[:, 1:].astype(np.int64)
    # Negated distances lie in (UNREACHABLE, 0], or are UNREACHABLE exactly.
    bad = ~((negated == UNREACHABLE) | ((negated <= 0) & (negated > UNREACHABLE)))
    if bad.any():
        i, r, c = (int(v) for v in np.argwhere(bad)[0])
        raise PlanningDatasetError(
            f"{where}: map {i} has distance {negated[i, r, c].item()!r} at {(r, c)} in "
            f"{dist_name}; expected negated distances <= 0, or {UNREACHABLE:g} where unreachable"
        )
    distances = np.where(negated == UNREACHABLE, np.inf, -negated.astype(np.float64))
    distances[distances == 0.0] = 0.0  # -0.0 from negating 0
    for i in range(len(grids)):
        g = (int(goals[i, 0]), int(goals[i, 1]))
        if grids[i][g] or distances[i][g] != 0.0:
            raise PlanningDatasetError(
                f"{where}: map {i}: the goal {g} is "
                + ("a blocked cell" if grids[i][g] else f"at distance {distances[i][g]:g}, not 0")
            )
        reached_blocked = grids[i] & np.isfinite(distances[i])
        if reached_blocked.any():
            r, c = (int(v) for v in np.argwhere(reached_blocked)[0])
            raise PlanningDatasetError(
                f"{where}: map {i}: blocked cell {(r, c)} has distance {distances[i, r, c]:g}, "
                f"expected {UNREACHABLE:g}"
            )
    return PlanningSplit(path, split, grids, goals, np.ascontiguousarray(distances))


def dataset_maps(path: Path, split: str, name: str) -> list[DatasetMap]:
    """The maps of ``split`` in ``path`` as suite maps named ``{name} {split} map {index}``."""
    data = read_planning_dataset(path, split)
    return [
        DatasetMap(
            name=f"{name} {split} map {i}",
            path=path,
            grid=data.grids[i],
            files=(path,) if i == 0 else (),
            split=split,
            index=i,
            goal=data.goal(i),
            distances=data.distances[i],
        )
        for i in range(len(data))
    ]


def read_directions(path: str | Path, split: str) -> np.ndarray:
    """The optimal-direction maps of ``split`` as (N, H, W) int8: the index into
    ``DIRECTION_MOVES`` of each cell's one-hot channel (the first, where several are set;
    -1 where none is). ``PlanningDatasetError`` if the array is not (N, 8, [1,] H, W)."""
    path = Path(path)
    with _open(path) as data:
        held = _held_splits(set(data.files))
        if split not in held:
            raise PlanningDatasetError(
                f"{path}: split {split!r} is not in this file (it holds {', '.join(held)})"
            )
        maps_name, _, dir_name, _ = _array_names(SPLITS.index(split))
        shape = _load(data, maps_name, path).shape
        directions = _load(data, dir_name, path)
    if directions.ndim == 5 and directions.shape[2] == 1:
        directions = directions[:, :, 0]
    expected = (shape[0], len(DIRECTION_MOVES), *shape[1:])
    if directions.shape != expected or not np.issubdtype(directions.dtype, np.number):
        raise PlanningDatasetError(
            f"{path}: {dir_name} (the {split} optimal directions) has shape "
            f"{directions.shape}, expected {expected} one-hot moore directions"
        )
    on = directions > 0.5
    index = on.argmax(axis=1).astype(np.int8)
    index[~on.any(axis=1)] = -1
    return index
