"""MovingAI grid benchmarks: ``.map`` files (read and write) and ``.scen`` files (read).

The formats are those of Sturtevant, "Benchmarks for Grid-Based Pathfinding" (2012;
movingai.com/benchmarks), as used by the grid-search and MAPF benchmark sets.

``.map``: four header lines ``type octile``, ``height H``, ``width W``, ``map``, then H rows of W
terrain characters, row 0 first; the final newline may be missing. Terrain:

======  ==========================================  ===========================
char    meaning (MovingAI)                          gridbench (4-connected)
======  ==========================================  ===========================
``.``   passable terrain                            free
``G``   passable terrain                            free
``@``   out of bounds                               blocked
``O``   out of bounds                               blocked
``T``   trees (unpassable)                          blocked
``S``   swamp: passable from regular terrain        free (``swamp="blocked"``)
``W``   water: traversable only from water          blocked (``water="free"``)
======  ==========================================  ===========================

A 4-connected ground planner cannot follow MovingAI's "only from water" rule, so water is
blocked by default; ``water="free"`` treats it as ordinary ground instead. Swamp is free by
default (it is entered from ground), ``swamp="blocked"`` removes it.

``.scen``: first line ``version 1``, then one line per query with nine tab-separated fields
``bucket map width height start_x start_y goal_x goal_y optimal_length``. ``x`` is the column
and ``y`` the row; ``read_scen`` returns cells as ``(row, col)`` like the rest of gridbench.
``optimal_length`` is the 8-connected optimum (diagonals cost sqrt 2, no corner cutting), not the
4-connected one; ``octile_distance`` recomputes it with gridbench's oracle, as a suite with
``moves: octile`` does for every line (``gridbench.scenarios.scen_scenarios``). ``map`` is a bare
file name or a relative path, kept as written.

Bad input raises ``MovingAIError`` (a ``GridbenchError``) with a one-line ``file:line: message``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gridbench.api import Cell
from gridbench.errors import GridbenchError
from gridbench.safe_text import EXCERPT_CHARS, excerpt
from gridbench.safe_yaml import read_regular

#: Terrain characters of the format, by category.
FREE_CHARS = b".G"
BLOCKED_CHARS = b"@OT"
SWAMP_CHARS = b"S"
WATER_CHARS = b"W"
TERRAIN_CHARS = FREE_CHARS + BLOCKED_CHARS + SWAMP_CHARS + WATER_CHARS

#: How water and swamp may be treated.
POLICIES = ("blocked", "free")

_HEADER = ("type", "height", "width", "map")
_SCEN_FIELDS = 9

# Byte value -> 1 when the byte is a terrain character; everything else is an error.
_KNOWN = np.zeros(256, dtype=np.bool_)
_KNOWN[np.frombuffer(TERRAIN_CHARS, dtype=np.uint8)] = True


class MovingAIError(GridbenchError):
    """A ``.map`` or ``.scen`` file that does not follow the format; ``file:line: message``."""


@dataclass(frozen=True, eq=False)
class MovingAIMap:
    """A ``.map`` file as written: its terrain characters and the details of its layout.

    ``terrain`` is an H x W uint8 array of the characters (ASCII codes); ``grid()`` turns it into
    a gridbench grid. ``newline`` and ``trailing_newlines`` (0 when the last row has no newline)
    let ``write_map`` reproduce the file byte for byte.
    """

    terrain: np.ndarray
    type: str = "octile"
    newline: str = "\n"
    trailing_newlines: int = 1

    @property
    def shape(self) -> tuple[int, int]:
        return self.terrain.shape

    def grid(self, water: str = "blocked", swamp: str = "free") -> np.ndarray:
        """Bool grid (True = blocked) with water and swamp treated as asked."""
        _check_policy("water", water)
        _check_policy("swamp", swamp)
        blocked = np.zeros(256, dtype=np.bool_)
        blocked[np.frombuffer(BLOCKED_CHARS, dtype=np.uint8)] = True
        blocked[ord("W")] = water == "blocked"
        blocked[ord("S")] = swamp == "blocked"
        return np.ascontiguousarray(blocked[self.terrain])


@dataclass(frozen=True)
class ScenEntry:
    """One ``.scen`` line. ``start`` and ``goal`` are ``(row, col)``; ``line`` is 1-based."""

    bucket: int
    map: str
    width: int
    height: int
    start: Cell
    goal: Cell
    optimal: float
    line: int


#: The most digits a number in a .map header or a .scen line may have (far beyond any real
#: map; keeps ``int()`` clear of Python's digit limit and of huge values).
_MAX_DIGITS = 9


def _check_policy(what: str, value: str) -> None:
    if value not in POLICIES:
        raise GridbenchError(f"{what} must be one of {', '.join(POLICIES)}, got {value!r}")


#: The largest .map or .scen file read (the largest MovingAI maps are some MB).
MAX_FILE_BYTES = 64 << 20


def _read_bytes(path: str | Path, kind: str) -> bytes:
    """The bytes of a regular file of at most ``MAX_FILE_BYTES``, or ``MovingAIError``."""
    try:
        return read_regular(path, kind, MAX_FILE_BYTES)
    except GridbenchError as exc:
        raise MovingAIError(str(exc)) from None


def _show(raw: bytes, limit: int = EXCERPT_CHARS) -> str:
    """A short, escaped excerpt of a bad line (``safe_text.excerpt``)."""
    return excerpt(raw[: limit + 1].decode("ascii", errors="backslashreplace"), limit)


def parse_map(data: bytes, name: str | Path = "<map>") -> MovingAIMap:
    """Parse the bytes of a ``.map`` file (``name`` is used in messages)."""
    newline = "\r\n" if b"\r\n" in data[:256] else "\n"
    lines = data.split(b"\n")
    if newline == "\r\n":
        lines = [line[:-1] if line.endswith(b"\r") else line for line in lines]
    # A file ending in "\n" splits into a last empty piece: count the newlines after the rows.
    trailing = 0
    while len(lines) > 1 and lines[-1] == b"":
        lines.pop()
        trailing += 1

    values: dict[str, str] = {}
    for number, key in enumerate(_HEADER, start=1):
        if number > len(lines):
            raise MovingAIError(f"{name}:{number}: truncated header, expected {key!r}")
        words = lines[number - 1].split()
        if not words or words[0] != key.encode():
            raise MovingAIError(
                f"{name}:{number}: bad header line {_show(lines[number - 1])}, expected {key!r}"
                + (" N" if key in ("height", "width") else "")
                + (" octile" if key == "type" else "")
            )
        if key == "map":
            if len(words) != 1:
                raise MovingAIError(f"{name}:{number}: bad header line, expected 'map' alone")
            continue
        if len(words) != 2:
            raise MovingAIError(
                f"{name}:{number}: bad header line {_show(lines[number - 1])}, "
                f"expected {key!r} and one value"
            )
        values[key] = words[1].decode("ascii", errors="backslashreplace")

    sizes = {}
    for key in ("height", "width"):
        text = values[key]
        if len(text) > _MAX_DIGITS:
            raise MovingAIError(
                f"{name}:{_HEADER.index(key) + 1}: {key} must be an integer >= 1 of at most "
                f"{_MAX_DIGITS} digits, got {_show(text.encode())} ({len(text)} characters)"
            )
        if not (text.isascii() and text.isdigit()) or int(text) < 1:
            raise MovingAIError(
                f"{name}:{_HEADER.index(key) + 1}: {key} must be an integer >= 1, got "
                f"{excerpt(text)}"
            )
        sizes[key] = int(text)
    height, width = sizes["height"], sizes["width"]

    rows = lines[4:]
    if len(rows) < height:
        raise MovingAIError(
            f"{name}:{4 + len(rows) + 1}: truncated map: {len(rows)} of {height} rows "
            f"(height {height})"
        )
    if len(rows) > height:
        raise MovingAIError(
            f"{name}:{4 + height + 1}: extra line after the {height} rows of the map "
            f"{_show(rows[height])}"
        )
    for r, row in enumerate(rows):
        if len(row) != width:
            raise MovingAIError(
                f"{name}:{5 + r}: row {r} has {len(row)} characters, expected width {width}"
            )
    terrain = np.frombuffer(b"".join(rows), dtype=np.uint8).reshape(height, width)
    bad = ~_KNOWN[terrain]
    if bad.any():
        r, c = (int(v) for v in np.argwhere(bad)[0])
        raise MovingAIError(
            f"{name}:{5 + r}: unknown terrain character {_show(bytes([terrain[r, c]]))} "
            f"at column {c} (known: {TERRAIN_CHARS.decode()})"
        )
    return MovingAIMap(
        terrain=terrain.copy(),
        type=values["type"],
        newline=newline,
        trailing_newlines=trailing,
    )


def read_terrain(path: str | Path) -> MovingAIMap:
    """Read a ``.map`` file keeping its terrain characters (``write_map`` round-trips it)."""
    return parse_map(_read_bytes(path, "map"), path)


def read_map(path: str | Path, water: str = "blocked", swamp: str = "free") -> np.ndarray:
    """Read a ``.map`` file as a bool grid (True = blocked); see the module doc for terrain."""
    _check_policy("water", water)
    _check_policy("swamp", swamp)
    return read_terrain(path).grid(water=water, swamp=swamp)


def format_map(grid_or_map: np.ndarray | MovingAIMap) -> bytes:
    """The bytes of a ``.map`` file: a ``MovingAIMap`` exactly as read, or a bool grid with
    ``@`` for blocked and ``.`` for free cells (with a final newline)."""
    if isinstance(grid_or_map, MovingAIMap):
        m = grid_or_map
        terrain = np.asarray(m.terrain, dtype=np.uint8)
    else:
        grid = np.asarray(grid_or_map)
        if grid.dtype != np.bool_:
            raise GridbenchError(f"write_map needs a bool grid or a MovingAIMap, got {grid.dtype}")
        m = MovingAIMap(terrain=np.where(grid, ord("@"), ord(".")).astype(np.uint8))
        terrain = m.terrain
    if terrain.ndim != 2 or terrain.size == 0:
        raise GridbenchError(f"write_map needs a non-empty 2-D map, got shape {terrain.shape}")
    if not _KNOWN[terrain].all():
        raise GridbenchError("write_map: the terrain holds characters that are not terrain")
    nl = m.newline.encode()
    height, width = terrain.shape
    header = nl.join([f"type {m.type}".encode(), b"height %d" % height, b"width %d" % width])
    rows = nl.join(terrain[r].tobytes() for r in range(height))
    return header + nl + b"map" + nl + rows + nl * m.trailing_newlines


def write_map(path: str | Path, grid_or_map: np.ndarray | MovingAIMap) -> None:
    """Write a ``.map`` file (see ``format_map``); errors name the path."""
    data = format_map(grid_or_map)
    try:
        Path(path).write_bytes(data)
    except OSError as exc:
        raise GridbenchError(f"cannot write {path}: {exc.strerror or exc}") from None


def _integer(text: str, name: str | Path, number: int, field: str) -> int:
    if len(text) > _MAX_DIGITS:
        raise MovingAIError(
            f"{name}:{number}: {field} must be an integer >= 0 of at most {_MAX_DIGITS} digits, "
            f"got {excerpt(text, 20)} ({len(text)} characters)"
        )
    if not (text.isascii() and text.isdigit()):
        raise MovingAIError(
            f"{name}:{number}: {field} must be an integer >= 0, got {excerpt(text)}"
        )
    return int(text)


def parse_scen(data: bytes, name: str | Path = "<scen>") -> list[ScenEntry]:
    """Parse the bytes of a ``.scen`` file (``name`` is used in messages)."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        bad_line = data[: exc.start].count(b"\n") + 1
        raise MovingAIError(f"{name}:{bad_line}: not UTF-8 text") from None
    lines = text.split("\n")
    first = lines[0].strip().split()
    if len(first) != 2 or first[0] != "version":
        raise MovingAIError(f"{name}:1: expected 'version 1', got {excerpt(lines[0])}")
    try:
        version = float(first[1])
    except ValueError:
        version = -1.0
    if version != 1.0:
        raise MovingAIError(
            f"{name}:1: unsupported version {excerpt(first[1])} (this reads version 1)"
        )
    entries = []
    for number, raw in enumerate(lines[1:], start=2):
        line = raw.rstrip("\r")
        if not line.strip():
            continue
        fields = line.split("\t")
        if len(fields) != _SCEN_FIELDS:
            # Some copies use spaces; a map name never contains white space in these sets.
            spaced = line.split()
            if len(spaced) != _SCEN_FIELDS:
                raise MovingAIError(
                    f"{name}:{number}: {len(fields)} fields, expected {_SCEN_FIELDS} "
                    "(bucket map width height start_x start_y goal_x goal_y optimal_length)"
                )
            fields = spaced
        fields = [f.strip() for f in fields]
        bucket = _integer(fields[0], name, number, "bucket")
        map_name = fields[1]
        if not map_name:
            raise MovingAIError(f"{name}:{number}: empty map name")
        width = _integer(fields[2], name, number, "width")
        height = _integer(fields[3], name, number, "height")
        if width < 1 or height < 1:
            raise MovingAIError(f"{name}:{number}: map size {width}x{height} must be >= 1x1")
        sx, sy, gx, gy = (
            _integer(fields[k], name, number, label)
            for k, label in enumerate(("start_x", "start_y", "goal_x", "goal_y"), start=4)
        )
        for label, x, y in (("start", sx, sy), ("goal", gx, gy)):
            if x >= width or y >= height:
                raise MovingAIError(
                    f"{name}:{number}: {label} (x={x}, y={y}) is outside the "
                    f"{width}x{height} (width x height) map"
                )
        try:
            optimal = float(fields[8])
        except ValueError:
            optimal = math.nan
        if not (math.isfinite(optimal) and optimal >= 0.0):
            raise MovingAIError(
                f"{name}:{number}: optimal_length must be a number >= 0, got {excerpt(fields[8])}"
            )
        entries.append(
            ScenEntry(
                bucket=bucket,
                map=map_name,
                width=width,
                height=height,
                start=(sy, sx),
                goal=(gy, gx),
                optimal=optimal,
                line=number,
            )
        )
    return entries


def read_scen(path: str | Path) -> list[ScenEntry]:
    """Read a ``.scen`` file: one ``ScenEntry`` per query, cells as ``(row, col)``."""
    return parse_scen(_read_bytes(path, "scenario"), path)


def octile_distance(grid: np.ndarray, start: Cell, goal: Cell) -> float | None:
    """Length of a shortest 8-connected path (diagonal sqrt 2, no corner cutting), or None.

    This is how MovingAI computes ``optimal_length``: gridbench's ``octile`` movement model,
    computed by the oracle (``gridbench.oracle.shortest_cost``). ``ValueError`` when a cell is
    outside the grid.
    """
    from gridbench.oracle import shortest_cost

    return shortest_cost(grid, start, goal, "octile")
