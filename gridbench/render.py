"""Pictures of maps and paths (OpenCV).

Free cells are white, obstacles dark gray, the path blue (its cells tinted, and a line from the
centre of each cell to the next, so the diagonal steps of ``octile`` and ``moore`` paths are
diagonal lines), the start green and the goal red.
Images are H x W x 3 uint8 RGB arrays; ``write_png`` converts to OpenCV's BGR order only when
writing.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from gridbench.api import Cell
from gridbench.errors import GridbenchError

FREE = (255, 255, 255)
BLOCKED = (64, 64, 64)
GRID_LINE = (215, 215, 215)
PATH_CELL = (190, 215, 255)
PATH_LINE = (30, 90, 230)
START = (30, 170, 60)
GOAL = (220, 40, 40)
BACKGROUND = (240, 240, 240)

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


def write_png(path: str | Path, rgb: np.ndarray) -> None:
    """Write an RGB (or gray) uint8 image to ``path`` as PNG.

    Raises GridbenchError naming the path when it cannot be written.
    """
    image = np.asarray(rgb)
    if image.dtype != np.uint8 or not (
        image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)
    ):
        raise GridbenchError(
            f"cannot write {path}: expected an HxWx3 or HxW uint8 image, "
            f"got {image.dtype} {image.shape}"
        )
    bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    # imencode + write_bytes instead of imwrite: imwrite only returns False on failure, this
    # way the OS reason (missing folder, permissions) reaches the message.
    ok, encoded = cv2.imencode(".png", bgr)
    if not ok:
        raise GridbenchError(f"cannot write {path}: PNG encoding failed")
    try:
        Path(path).write_bytes(encoded.tobytes())
    except OSError as exc:
        raise GridbenchError(f"cannot write {path}: {exc.strerror or exc}") from None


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
    if isinstance(columns, bool) or not isinstance(columns, int | np.integer) or columns < 1:
        raise GridbenchError(f"columns must be an integer >= 1, got {columns!r}")
    if margin < 0:
        raise GridbenchError(f"margin must be >= 0, got {margin!r}")
    arrays = [np.asarray(image) for image in images]
    for array in arrays:
        if array.dtype != np.uint8 or array.ndim != 3 or array.shape[2] != 3:
            raise GridbenchError(
                f"tile expects HxWx3 uint8 images, got {array.dtype} {array.shape}"
            )
    columns = min(int(columns), len(arrays))
    rows = -(-len(arrays) // columns)
    slot_h = max(a.shape[0] for a in arrays)
    slot_w = max(a.shape[1] for a in arrays)
    out = np.empty(
        (rows * slot_h + (rows + 1) * margin, columns * slot_w + (columns + 1) * margin, 3),
        dtype=np.uint8,
    )
    out[:] = background
    for k, array in enumerate(arrays):
        top = margin + (k // columns) * (slot_h + margin)
        left = margin + (k % columns) * (slot_w + margin)
        out[top : top + array.shape[0], left : left + array.shape[1]] = array
    return out
