"""Pictures of maps and paths (OpenCV).

Free cells are white, obstacles dark gray, the path blue (its cells tinted, and a line from the
centre of each cell to the next, so the diagonal steps of ``octile`` and ``moore`` paths are
diagonal lines), the start green and the goal red. ``draw_episode`` adds an agent (an orange
square) to such a picture, and ``episode_text`` is the same state as text, one character a cell
(what the gymnasium env's ``render_mode="ansi"`` returns).
Images are H x W x 3 uint8 RGB arrays; ``write_png`` converts to OpenCV's BGR order only when
writing. ``titled`` puts a title over a panel and ``with_legend`` a legend under a picture
(OpenCV's fonts draw ASCII only: other characters become ``?``).

``write_png`` never costs a file gridbench did not write: every PNG it writes carries a
``tEXt`` chunk ``Software: gridbench``, and an existing path is replaced only when it holds
such a PNG (or is an empty file); anything else there (a results database or any SQLite file,
a suite, another PNG, any other file, a symlink, a folder, FIFO or device) is refused with one
line, untouched, and a FIFO never blocks. The new picture goes to a temporary file in the same
folder, then ``os.replace``: an interrupted write leaves the old file. ``tile_lazy`` pastes
panels into the tiled picture one at a time, so only one panel is held besides the picture.
"""

from __future__ import annotations

import contextlib
import os
import stat
import struct
import tempfile
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from gridbench.api import Cell
from gridbench.errors import GridbenchError
from gridbench.safe_text import printable
from gridbench.safe_yaml import check_output, file_mode

FREE = (255, 255, 255)
BLOCKED = (64, 64, 64)
GRID_LINE = (215, 215, 215)
PATH_CELL = (190, 215, 255)
PATH_LINE = (30, 90, 230)
START = (30, 170, 60)
GOAL = (220, 40, 40)
BACKGROUND = (240, 240, 240)
TEXT = (34, 34, 34)
#: The agent of :func:`draw_episode`: a filled square inside its cell.
AGENT = (255, 150, 0)

#: The characters of :func:`episode_text`, one per cell (where several apply, the first of
#: agent, goal, start, trail wins).
EPISODE_CHARS: dict[str, str] = {
    "free": ".",
    "blocked": "#",
    "trail": "*",
    "start": "S",
    "goal": "G",
    "agent": "A",
}

FONT = cv2.FONT_HERSHEY_SIMPLEX
FONT_SCALE = 0.5
#: Pixels per line of a title or a legend.
LINE_PX = 22

#: The longer side of a picture is about this many pixels when ``cell_px`` is not given.
TARGET_PX = 600


def _cell(grid: np.ndarray, cell: Sequence[int], what: str) -> Cell:
    r, c = int(cell[0]), int(cell[1])
    if not (0 <= r < grid.shape[0] and 0 <= c < grid.shape[1]):
        raise GridbenchError(f"{what} {(r, c)} is outside the {grid.shape[0]}x{grid.shape[1]} map")
    return r, c


def draw_map(
    grid: np.ndarray,
    start: Cell | None = None,
    goal: Cell | None = None,
    path: Sequence[Cell] | None = None,
    cell_px: int | None = None,
) -> np.ndarray:
    """Picture of ``grid`` with an optional path, start and goal, as an RGB uint8 array.

    Each cell is a ``cell_px`` square; by default the longer side comes out near 600 px
    (400-800 px for maps of up to 400 cells a side; larger maps get 1 px per cell).
    """
    grid = np.asarray(grid, dtype=np.bool_)
    if grid.ndim != 2 or grid.size == 0:
        raise GridbenchError(f"a map to draw must be a non-empty 2-D grid, got shape {grid.shape}")
    if cell_px is None:
        cell_px = max(1, round(TARGET_PX / max(grid.shape)))
    if isinstance(cell_px, bool) or not isinstance(cell_px, int | np.integer) or cell_px < 1:
        raise GridbenchError(f"cell_px must be an integer >= 1, got {cell_px!r}")
    px = int(cell_px)
    cells = [_cell(grid, p, "path cell") for p in path] if path else []

    palette = np.array([FREE, BLOCKED, PATH_CELL], dtype=np.uint8)
    index = grid.astype(np.uint8)
    for r, c in cells:
        if not grid[r, c]:
            index[r, c] = 2
    image = np.ascontiguousarray(np.repeat(np.repeat(palette[index], px, axis=0), px, axis=1))
    if px >= 6:
        # Grid lines only where cells are big enough for them not to swamp the map.
        image[::px, :][~np.repeat(grid, px, axis=1)] = GRID_LINE
        image[:, ::px][~np.repeat(grid, px, axis=0)] = GRID_LINE

    def centre(cell: Cell) -> tuple[int, int]:
        # OpenCV points are (x, y) = (col, row) in pixels.
        return cell[1] * px + px // 2, cell[0] * px + px // 2

    if len(cells) >= 2:
        points = np.array([centre(p) for p in cells], dtype=np.int32).reshape(-1, 1, 2)
        thickness = max(1, px // 5)
        cv2.polylines(image, [points], False, PATH_LINE, thickness, cv2.LINE_AA)
    for cell, colour, what in ((start, START, "start"), (goal, GOAL, "goal")):
        if cell is None:
            continue
        r, c = _cell(grid, cell, what)
        if px >= 4:
            cv2.circle(image, centre((r, c)), max(1, int(px * 0.38)), colour, -1, cv2.LINE_AA)
        else:
            image[r * px : (r + 1) * px, c * px : (c + 1) * px] = colour
    return image


def scenario_px(shape: tuple[int, int]) -> int:
    """Pixels per cell of a scenario's picture (``draw_scenario``): the longer side near
    ``TARGET_PX``, at least 1."""
    return max(1, round(TARGET_PX / max(shape)))


def scenario_panel_shape(shape: tuple[int, int], lines: int) -> tuple[int, int]:
    """(height, width) of ``draw_scenario``'s picture of a map of ``shape`` under a title of
    ``lines`` lines (``titled``), computed without drawing it."""
    h, w = shape
    px = scenario_px(shape)
    return h * px + LINE_PX * lines + 4, w * px


def draw_scenario(scenario: Any, path: Sequence[Cell] | None = None) -> np.ndarray:
    """``draw_map`` of one scenario (its grid, start and goal; ``path`` on it), at
    ``scenario_px`` per cell; on big maps (cells under 4 px) start and goal get rings large
    enough to be seen."""
    grid = scenario.grid
    px = scenario_px(grid.shape)
    image = draw_map(grid, scenario.start, scenario.goal, path, cell_px=px)
    if px < 4:
        radius = max(5, 3 * px)
        for (r, c), colour in ((scenario.start, START), (scenario.goal, GOAL)):
            centre = (c * px + px // 2, r * px + px // 2)
            cv2.circle(image, centre, radius, colour, 2, cv2.LINE_AA)
    return image


def draw_episode(
    grid: np.ndarray,
    start: Cell,
    goal: Cell,
    agent: Cell,
    trail: Sequence[Cell] | None = None,
    cell_px: int | None = None,
) -> np.ndarray:
    """:func:`draw_map` of ``grid`` with ``start``, ``goal`` and the cells visited so far
    (``trail``, drawn as a path), and the agent: a square of :data:`AGENT` inset by a quarter
    of a cell (the whole cell where cells are under 4 px). RGB uint8, H x W x 3."""
    image = draw_map(grid, start, goal, path=trail, cell_px=cell_px)
    r, c = _cell(np.asarray(grid), agent, "agent")
    px = image.shape[0] // np.asarray(grid).shape[0]
    inset = px // 4
    # OpenCV points are (x, y); the far corner is inclusive.
    cv2.rectangle(
        image,
        (c * px + inset, r * px + inset),
        ((c + 1) * px - 1 - inset, (r + 1) * px - 1 - inset),
        AGENT,
        thickness=cv2.FILLED,
    )
    return image


def episode_text(
    grid: np.ndarray,
    start: Cell,
    goal: Cell,
    agent: Cell,
    trail: Sequence[Cell] | None = None,
) -> str:
    """The state as text: one line per row, one character per cell (:data:`EPISODE_CHARS`:
    ``#`` blocked, ``.`` free, ``*`` visited, ``S`` start, ``G`` goal, ``A`` the agent, which
    hides the goal once it stands on it), each line ending in a newline."""
    grid = np.asarray(grid, dtype=np.bool_)
    if grid.ndim != 2 or grid.size == 0:
        raise GridbenchError(f"a map to draw must be a non-empty 2-D grid, got shape {grid.shape}")
    chars = np.where(grid, EPISODE_CHARS["blocked"], EPISODE_CHARS["free"])
    for cell in trail or ():
        r, c = _cell(grid, cell, "trail cell")
        if not grid[r, c]:
            chars[r, c] = EPISODE_CHARS["trail"]
    for cell, what in ((start, "start"), (goal, "goal"), (agent, "agent")):
        chars[_cell(grid, cell, what)] = EPISODE_CHARS[what]
    return "".join("".join(row) + "\n" for row in chars)


#: Every PNG file begins so.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: The ``tEXt`` chunk (keyword NUL text) that marks a PNG as written by gridbench.
PNG_MARK = b"Software\x00gridbench"
_SQLITE_MAGIC = b"SQLite format 3\x00"
#: How much of an existing file is read to tell what it is (the mark sits before the pixels).
_HEAD_BYTES = 1 << 16


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(kind + data) & 0xFFFFFFFF
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def encode_png(rgb: np.ndarray, what: str = "the picture") -> bytes:
    """``rgb`` (HxWx3 RGB or HxW gray uint8) as PNG bytes, marked as gridbench's
    (:data:`PNG_MARK`, right after the header chunk)."""
    image = np.asarray(rgb)
    if image.dtype != np.uint8 or not (
        image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)
    ):
        raise GridbenchError(
            f"cannot write {what}: expected an HxWx3 or HxW uint8 image, "
            f"got {image.dtype} {image.shape}"
        )
    bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    ok, encoded = cv2.imencode(".png", bgr)
    if not ok:
        raise GridbenchError(f"cannot write {what}: PNG encoding failed")
    data = encoded.tobytes()
    ihdr_end = len(PNG_SIGNATURE) + 8 + 13 + 4  # length, type, 13 bytes of header, CRC
    return data[:ihdr_end] + _chunk(b"tEXt", PNG_MARK) + data[ihdr_end:]


def is_gridbench_png(head: bytes) -> bool:
    """Whether ``head`` (a file's first bytes) is a PNG with gridbench's mark before its
    pixels."""
    if not head.startswith(PNG_SIGNATURE):
        return False
    at = len(PNG_SIGNATURE)
    while at + 8 <= len(head):
        length, kind = struct.unpack(">I4s", head[at : at + 8])
        if kind in (b"IDAT", b"IEND"):
            return False
        if kind == b"tEXt" and head[at + 8 : at + 8 + length] == PNG_MARK:
            return True
        at += 12 + length
    return False


def check_png_out(path: str | Path, what: str = "--png") -> None:
    """``GridbenchError`` (one line, the file untouched) unless ``path`` may take a PNG: nothing
    there yet (in a folder that exists), or a regular file holding a PNG gridbench wrote."""
    if not check_output(path, what):
        return
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise GridbenchError(
            f"{path}: {what}: cannot read the file there: {exc.strerror or exc}"
        ) from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):  # swapped since the lstat
            raise GridbenchError(f"{path}: {what} is not a regular file; it is not replaced")
        head = os.read(fd, _HEAD_BYTES)
    except OSError as exc:
        raise GridbenchError(
            f"{path}: {what}: cannot read the file there: {exc.strerror or exc}"
        ) from None
    finally:
        os.close(fd)
    if not head or is_gridbench_png(head):  # an empty file holds nothing to lose
        return
    if head.startswith(_SQLITE_MAGIC):
        kind = "a SQLite database (a results database?)"
    elif head.startswith(PNG_SIGNATURE):
        kind = "a PNG gridbench did not write"
    else:
        kind = "a file that is not a PNG gridbench wrote"
    raise GridbenchError(
        f"{path}: {what} names {kind}; it is not replaced: choose another path "
        "(gridbench replaces only its own pictures)"
    )


def write_png(path: str | Path, rgb: np.ndarray, what: str = "--png") -> None:
    """Write an RGB (or gray) uint8 image to ``path`` as PNG, atomically (a temporary file in
    the same folder, then ``os.replace``), where :func:`check_png_out` allows it.

    Raises GridbenchError naming the path when it cannot or may not be written.
    """
    data = encode_png(rgb, str(path))
    check_png_out(path, what)
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise GridbenchError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        try:
            os.fchmod(fd, file_mode())
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
            os.fsync(fd)
        finally:
            os.close(fd)
        check_png_out(path, what)  # again: the path may have changed while this was written
        os.replace(tmp, path)
    except OSError as exc:
        raise GridbenchError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def tile(
    images: Sequence[np.ndarray],
    columns: int,
    margin: int = 8,
    background: tuple[int, int, int] = BACKGROUND,
) -> np.ndarray:
    """Several RGB images in one, ``columns`` to a row, ``margin`` px around and between them.

    Each image sits at the top left of a slot as large as the largest image.
    """
    if not images:
        raise GridbenchError("tile needs at least one image")
    arrays = [np.asarray(image) for image in images]
    for array in arrays:
        _check_panel(array)
    shapes = [(a.shape[0], a.shape[1]) for a in arrays]
    return tile_lazy(shapes, arrays.__getitem__, columns, margin, background)


def _check_panel(array: np.ndarray) -> None:
    if array.dtype != np.uint8 or array.ndim != 3 or array.shape[2] != 3:
        raise GridbenchError(f"tile expects HxWx3 uint8 images, got {array.dtype} {array.shape}")


def tiled_shape(
    shapes: Sequence[tuple[int, int]], columns: int, margin: int = 8
) -> tuple[int, int]:
    """(height, width) of :func:`tile_lazy`'s picture of panels of these ``shapes``."""
    columns = min(int(columns), len(shapes))
    rows = -(-len(shapes) // columns)
    slot_h = max(h for h, _ in shapes)
    slot_w = max(w for _, w in shapes)
    return rows * slot_h + (rows + 1) * margin, columns * slot_w + (columns + 1) * margin


def tile_lazy(
    shapes: Sequence[tuple[int, int]],
    panel: Callable[[int], np.ndarray],
    columns: int,
    margin: int = 8,
    background: tuple[int, int, int] = BACKGROUND,
) -> np.ndarray:
    """:func:`tile` of panels made one at a time: ``panel(k)`` must return an HxWx3 uint8 image
    of ``shapes[k]`` (height, width); each is pasted and dropped before the next is made."""
    if not shapes:
        raise GridbenchError("tile needs at least one image")
    if isinstance(columns, bool) or not isinstance(columns, int | np.integer) or columns < 1:
        raise GridbenchError(f"columns must be an integer >= 1, got {columns!r}")
    if margin < 0:
        raise GridbenchError(f"margin must be >= 0, got {margin!r}")
    columns = min(int(columns), len(shapes))
    slot_h = max(h for h, _ in shapes)
    slot_w = max(w for _, w in shapes)
    out = np.empty((*tiled_shape(shapes, columns, margin), 3), dtype=np.uint8)
    out[:] = background
    for k, shape in enumerate(shapes):
        array = np.asarray(panel(k))
        _check_panel(array)
        if array.shape[:2] != tuple(shape):
            raise GridbenchError(f"panel {k} is {array.shape[:2]}, expected {tuple(shape)}")
        top = margin + (k // columns) * (slot_h + margin)
        left = margin + (k % columns) * (slot_w + margin)
        out[top : top + array.shape[0], left : left + array.shape[1]] = array
        del array
    return out


def _ascii(text: str) -> str:
    return printable(text).encode("ascii", "replace").decode("ascii")


def _text_width(text: str) -> int:
    return cv2.getTextSize(text, FONT, FONT_SCALE, 1)[0][0]


def _fit(text: str, width: int) -> str:
    """``text`` in ASCII, cut (ending in ``...``) to at most ``width`` pixels."""
    text = _ascii(text)
    if _text_width(text) <= width:
        return text
    while text and _text_width(text + "...") > width:
        text = text[:-1]
    return text + "..."


def _put(image: np.ndarray, text: str, x: int, row: int) -> None:
    """``text`` on line ``row`` of a strip, from ``x`` pixels."""
    cv2.putText(image, text, (x, row * LINE_PX + 16), FONT, FONT_SCALE, TEXT, 1, cv2.LINE_AA)


def titled(
    image: np.ndarray, lines: Sequence[str], background: tuple[int, int, int] = BACKGROUND
) -> np.ndarray:
    """``image`` with a title above it: one line of text per entry of ``lines``, each cut to
    the image's width."""
    image = np.asarray(image)
    width = image.shape[1]
    strip = np.empty((LINE_PX * len(lines) + 4, width, 3), dtype=np.uint8)
    strip[:] = background
    for row, line in enumerate(lines):
        _put(strip, _fit(line, width - 8), 4, row)
    return np.vstack([strip, image])


def legend(
    path: bool = True, width: int = 0, background: tuple[int, int, int] = BACKGROUND
) -> np.ndarray:
    """A one-line strip naming what the colours mean: start, goal, path (where ``path``) and
    blocked cells; at least ``width`` pixels wide."""
    items = [("start", "start"), ("goal", "goal")]
    items += [("path", "path")] * path + [("blocked", "blocked cell")]
    swatch, gap = 16, 18
    natural = 8 + sum(swatch + 6 + _text_width(label) + gap for _, label in items)
    strip = np.empty((LINE_PX + 6, max(width, natural), 3), dtype=np.uint8)
    strip[:] = background
    x, top = 8, 6
    for kind, label in items:
        box = (slice(top, top + swatch), slice(x, x + swatch))
        centre = (x + swatch // 2, top + swatch // 2)
        if kind in ("start", "goal"):
            colour = START if kind == "start" else GOAL
            cv2.circle(strip, centre, swatch // 2 - 1, colour, -1, cv2.LINE_AA)
        elif kind == "path":
            strip[box] = PATH_CELL
            cv2.line(strip, (x, centre[1]), (x + swatch - 1, centre[1]), PATH_LINE, 3)
        else:
            strip[box] = BLOCKED
        x += swatch + 6
        _put(strip, label, x, 0)
        x += _text_width(label) + gap
    return strip


def with_legend(
    image: np.ndarray, path: bool = True, background: tuple[int, int, int] = BACKGROUND
) -> np.ndarray:
    """``image`` with :func:`legend` under it (the narrower of the two padded on the right)."""
    image = np.asarray(image)
    strip = legend(path, image.shape[1], background)
    if strip.shape[1] > image.shape[1]:
        padded = np.empty((image.shape[0], strip.shape[1], 3), dtype=np.uint8)
        padded[:] = background
        padded[:, : image.shape[1]] = image
        image = padded
    return np.vstack([image, strip])
