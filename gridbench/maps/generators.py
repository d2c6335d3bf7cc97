"""Map generators: random obstacles, empty, mazes and rooms.

Every generator is ``fn(rng, height, width, **params) -> grid`` with ``grid`` a C-contiguous 2-D
bool array (``True`` = blocked). All randomness comes from the ``numpy.random.Generator`` passed
in, so a map is a pure function of the generator state, the size and the parameters.

``GENERATOR_PARAMS`` lists every generator's parameters with their defaults; a suite validator
checks names against it, and ``validate_params`` checks names and values with one-line
``GridbenchError`` messages.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping
from typing import Any

import numba
import numpy as np

from gridbench.errors import GridbenchError, close_matches

MapGenerator = Callable[..., np.ndarray]

#: Parameters of every generator and their defaults. The default density of "random" is the
#: paper's map distribution: each cell blocked with probability p, p ~ U[0.1, 0.3] per map.
GENERATOR_PARAMS: dict[str, dict[str, Any]] = {
    "random": {"density": [0.1, 0.3]},
    "empty": {},
    "maze": {"loops": 0.0},
    "rooms": {"room_size": 8, "doors": 1},
}


def describe_params(name: str) -> dict[str, Any]:
    """The parameters of generator ``name`` with their defaults (a fresh copy)."""
    _check_name(name)
    return {
        key: (list(value) if isinstance(value, list) else value)
        for key, value in GENERATOR_PARAMS[name].items()
    }


def get_generator(name: str) -> MapGenerator:
    """The generator function called ``name``; an unknown name says what exists."""
    _check_name(name)
    return GENERATORS[name]


def validate_params(name: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """Check ``params`` of generator ``name`` and return them merged with the defaults.

    Raises ``GridbenchError`` naming the parameter and value at fault.
    """
    _check_name(name)
    known = GENERATOR_PARAMS[name]
    for key in params:
        if key not in known:
            raise GridbenchError(_unknown_param_message(name, str(key), list(known)))
    merged = describe_params(name)
    merged.update(params)
    for key, value in merged.items():
        _VALIDATORS[(name, key)](name, value)
    return merged


def _check_name(name: str) -> None:
    if name in GENERATOR_PARAMS:
        return
    known = sorted(GENERATOR_PARAMS)
    raise GridbenchError(
        f"unknown map generator {name!r}{close_matches(str(name), known, quote=True)} "
        f"(known generators: {', '.join(known)})"
    )


def _unknown_param_message(name: str, key: str, known: list[str]) -> str:
    hint = close_matches(key, known, quote=True)
    listed = ", ".join(known) if known else "none"
    return f"map generator {name!r} has no parameter {key!r}{hint} (its parameters: {listed})"


def _is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def _is_int(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)


def _check_density(name: str, value: Any) -> None:
    if _is_real(value) and 0.0 <= float(value) < 1.0:
        return
    if (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(_is_real(v) for v in value)
        and 0.0 <= float(value[0]) <= float(value[1]) < 1.0
    ):
        return
    raise GridbenchError(
        f"map generator {name!r}: density must be a number in [0, 1) or a pair [lo, hi] with "
        f"0 <= lo <= hi < 1, got {value!r}"
    )


def _check_loops(name: str, value: Any) -> None:
    if not (_is_real(value) and 0.0 <= float(value) <= 1.0):
        raise GridbenchError(
            f"map generator {name!r}: loops must be a number in [0, 1], got {value!r}"
        )


#: The largest integer parameter (``room_size``, ``doors``): the largest map side a suite takes
#: (``gridbench.suite.MAX_SIDE``); beyond it a value changes no map, and past 64 bits numpy
#: cannot index with it.
MAX_INT_PARAM = 4096


def _check_positive_int(param: str) -> Callable[[str, Any], None]:
    def check(name: str, value: Any) -> None:
        if not (_is_int(value) and 1 <= value <= MAX_INT_PARAM):
            raise GridbenchError(
                f"map generator {name!r}: {param} must be an integer in 1..{MAX_INT_PARAM}, "
                f"got {value!r}"[:300]
            )

    return check


_VALIDATORS: dict[tuple[str, str], Callable[[str, Any], None]] = {
    ("random", "density"): _check_density,
    ("maze", "loops"): _check_loops,
    ("rooms", "room_size"): _check_positive_int("room_size"),
    ("rooms", "doors"): _check_positive_int("doors"),
}


def _check_size(name: str, height: Any, width: Any) -> tuple[int, int]:
    for label, value in (("height", height), ("width", width)):
        if not (_is_int(value) and value >= 1):
            raise GridbenchError(
                f"map generator {name!r}: {label} must be an integer >= 1, got {value!r}"
            )
    return int(height), int(width)


def random_map(rng: np.random.Generator, height: int, width: int, **params: Any) -> np.ndarray:
    """Every cell blocked independently with probability ``density``.

    ``density`` is a number, or a pair ``[lo, hi]``: then p ~ U[lo, hi] is drawn once per map.
    """
    height, width = _check_size("random", height, width)
    density = validate_params("random", params)["density"]
    if isinstance(density, list | tuple):
        p = float(rng.uniform(float(density[0]), float(density[1])))
    else:
        p = float(density)
    return np.ascontiguousarray(rng.random((height, width)) < p)


def empty_map(rng: np.random.Generator, height: int, width: int, **params: Any) -> np.ndarray:
    """A grid with no obstacles (``rng`` is not used)."""
    height, width = _check_size("empty", height, width)
    validate_params("empty", params)
    return np.zeros((height, width), dtype=np.bool_)


@numba.njit(cache=True, nogil=True)
def _backtracker(rows: int, cols: int, first: int, choices: np.ndarray) -> np.ndarray:
    """Recursive-backtracker maze with rooms at even (row, col) of a (2*rows-1)x(2*cols-1) grid.

    Iterative with an explicit stack; ``choices`` holds one U[0, 1) draw per carved passage, so
    the maze is a function of the caller's numpy generator (numba's own RNG is never used).
    """
    height = 2 * rows - 1
    width = 2 * cols - 1
    blocked = np.ones((height, width), dtype=np.bool_)
    n = rows * cols
    visited = np.zeros(n, dtype=np.bool_)
    stack = np.empty(n, dtype=np.int64)
    options = np.empty(4, dtype=np.int64)
    stack[0] = first
    visited[first] = True
    blocked[2 * (first // cols), 2 * (first % cols)] = False
    top = 1
    used = 0
    while top > 0:
        room = stack[top - 1]
        r = room // cols
        c = room - r * cols
        count = 0
        if r > 0 and not visited[room - cols]:
            options[count] = room - cols
            count += 1
        if r < rows - 1 and not visited[room + cols]:
            options[count] = room + cols
            count += 1
        if c > 0 and not visited[room - 1]:
            options[count] = room - 1
            count += 1
        if c < cols - 1 and not visited[room + 1]:
            options[count] = room + 1
            count += 1
        if count == 0:
            top -= 1
            continue
        pick = min(int(choices[used] * count), count - 1)
        used += 1
        nxt = options[pick]
        nr = nxt // cols
        nc = nxt - nr * cols
        blocked[r + nr, c + nc] = False  # the wall cell between the two rooms
        blocked[2 * nr, 2 * nc] = False
        visited[nxt] = True
        stack[top] = nxt
        top += 1
    return blocked


def maze_map(rng: np.random.Generator, height: int, width: int, **params: Any) -> np.ndarray:
    """A perfect maze (recursive backtracker), optionally with ``loops``.

    Rooms are the cells with even row and column (0-based); walls lie between them, and the grid
    border is the outer wall. When a side is even its last row/column has no room beyond it and
    stays blocked. ``loops`` is the fraction of the remaining walls between two rooms that is
    removed afterwards; each removal adds one cycle. ``loops=0`` keeps the free cells a tree.
    """
    height, width = _check_size("maze", height, width)
    loops = float(validate_params("maze", params)["loops"])
    rows, cols = (height + 1) // 2, (width + 1) // 2
    first = int(rng.integers(rows * cols))
    carved = _backtracker(rows, cols, first, rng.random(rows * cols))
    if loops > 0.0:
        rr, cc = np.indices(carved.shape)
        # A wall between two rooms has exactly one odd coordinate; (odd, odd) cells are corners.
        walls = np.flatnonzero(carved & ((rr % 2) != (cc % 2)))
        remove = round(loops * walls.size)
        if remove:
            carved.ravel()[rng.permutation(walls)[:remove]] = False
    grid = np.ones((height, width), dtype=np.bool_)
    grid[: carved.shape[0], : carved.shape[1]] = carved
    return grid


def _bands(size: int, room_size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wall positions along one axis, and start and length of the room bands between them."""
    # No wall on the last line: it would have no room beyond it, so the last room grows instead.
    walls = np.arange(room_size, size - 1, room_size + 1)
    starts = np.concatenate(([0], walls + 1))
    ends = np.concatenate((walls, [size]))
    return walls, starts, ends - starts


def _door_offsets(
    rng: np.random.Generator, segments: int, lengths: np.ndarray, doors: int
) -> np.ndarray:
    """``doors`` distinct offsets per segment (fewer where a segment is shorter), -1 = none."""
    longest = int(lengths.max())
    keys = rng.random((segments, lengths.size, longest))
    keys[:, np.arange(longest)[None, :] >= lengths[:, None]] = 2.0
    offsets = np.argsort(keys, axis=-1, kind="stable")[..., :doors]
    return np.where(offsets < lengths[None, :, None], offsets, -1)


def rooms_map(rng: np.random.Generator, height: int, width: int, **params: Any) -> np.ndarray:
    """Rectangular rooms of ``room_size`` x ``room_size`` free cells in a lattice of 1-cell walls.

    Every wall segment between two neighbouring rooms gets ``doors`` door cells at random places
    (all of it when the segment is shorter), so every room reaches every other. Wall crossings
    stay blocked. Rooms on the far edges may be smaller, or one line larger, than ``room_size``.
    """
    height, width = _check_size("rooms", height, width)
    merged = validate_params("rooms", params)
    room_size, doors = int(merged["room_size"]), int(merged["doors"])
    wall_rows, row_starts, row_lengths = _bands(height, room_size)
    wall_cols, col_starts, col_lengths = _bands(width, room_size)
    grid = np.zeros((height, width), dtype=np.bool_)
    grid[wall_rows, :] = True
    grid[:, wall_cols] = True
    if wall_cols.size:
        # Vertical wall segments: wall column j, room band i.
        offsets = _door_offsets(rng, wall_cols.size, row_lengths, doors)
        j, i, _ = np.nonzero(offsets >= 0)
        grid[row_starts[i] + offsets[offsets >= 0], wall_cols[j]] = False
    if wall_rows.size:
        offsets = _door_offsets(rng, wall_rows.size, col_lengths, doors)
        j, i, _ = np.nonzero(offsets >= 0)
        grid[wall_rows[j], col_starts[i] + offsets[offsets >= 0]] = False
    return grid


#: Generator name -> function, the names suites use.
GENERATORS: dict[str, MapGenerator] = {
    "random": random_map,
    "empty": empty_map,
    "maze": maze_map,
    "rooms": rooms_map,
}
