"""Pictures: colours in the right cells, sizes, tiling and PNG round trips."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from gridbench import render
from gridbench.errors import GridbenchError
from gridbench.render import draw_map, tile, write_png


def pixel(image: np.ndarray, cell: tuple[int, int], px: int) -> tuple[int, ...]:
    """Colour at the centre of ``cell``."""
    return tuple(int(v) for v in image[cell[0] * px + px // 2, cell[1] * px + px // 2])


def sample_grid() -> np.ndarray:
    grid = np.zeros((5, 6), dtype=np.bool_)
    grid[1, 1:5] = True
    return grid


def test_free_and_blocked_colours_and_shape() -> None:
    image = draw_map(sample_grid(), cell_px=10)
    assert image.shape == (50, 60, 3)
    assert image.dtype == np.uint8
    assert pixel(image, (0, 0), 10) == render.FREE
    assert pixel(image, (1, 2), 10) == render.BLOCKED


def test_start_goal_and_path_colours() -> None:
    grid = sample_grid()
    path = [(0, 0), (0, 1), (0, 2), (0, 3)]
    image = draw_map(grid, start=(0, 0), goal=(4, 5), path=path, cell_px=20)
    assert pixel(image, (0, 0), 20) == render.START
    assert pixel(image, (4, 5), 20) == render.GOAL
    # The path line runs through cell centres and is blue-dominant.
    r, g, b = pixel(image, (0, 2), 20)
    assert b > 150
    assert b > max(r, g)
    # Off the line, path cells are tinted, other free cells stay white.
    assert tuple(image[2, 2 * 20 + 2]) == render.PATH_CELL
    assert pixel(image, (3, 3), 20) == render.FREE


@pytest.mark.parametrize("size", [(5, 5), (8, 8), (64, 32), (128, 128), (300, 200)])
def test_default_cell_size_gives_400_to_800_px(size: tuple[int, int]) -> None:
    image = draw_map(np.zeros(size, dtype=np.bool_))
    assert 400 <= max(image.shape[:2]) <= 800
    assert image.shape[0] * size[1] == image.shape[1] * size[0]


def test_large_maps_get_one_pixel_per_cell() -> None:
    grid = np.random.default_rng(0).random((1000, 900)) < 0.3
    image = draw_map(grid, start=(0, 0), goal=(999, 899))
    assert image.shape == (1000, 900, 3)
    assert tuple(image[999, 899]) == render.GOAL


def test_bad_inputs_raise() -> None:
    grid = sample_grid()
    with pytest.raises(GridbenchError, match="start"):
        draw_map(grid, start=(5, 0))
    with pytest.raises(GridbenchError, match="path cell"):
        draw_map(grid, path=[(0, 0), (0, -1)])
    with pytest.raises(GridbenchError, match="cell_px"):
        draw_map(grid, cell_px=0)
    with pytest.raises(GridbenchError, match="2-D"):
        draw_map(np.zeros(5, dtype=np.bool_))


def test_tile_layout() -> None:
    a = np.full((10, 20, 3), 1, np.uint8)
    b = np.full((15, 5, 3), 2, np.uint8)
    c = np.full((4, 4, 3), 3, np.uint8)
    out = tile([a, b, c], columns=2, margin=3)
    # Slots 15 x 20; 2 rows, 2 columns, margins around and between.
    assert out.shape == (2 * 15 + 3 * 3, 2 * 20 + 3 * 3, 3)
    assert (out[3:13, 3:23] == 1).all()
    assert (out[3:18, 26:31] == 2).all()
    assert (out[21:25, 3:7] == 3).all()
    assert tuple(out[0, 0]) == render.BACKGROUND
    assert tile([a], columns=5, margin=0).shape == a.shape


def test_tile_bad_inputs() -> None:
    with pytest.raises(GridbenchError):
        tile([], columns=2)
    with pytest.raises(GridbenchError, match="columns"):
        tile([np.zeros((2, 2, 3), np.uint8)], columns=0)
    with pytest.raises(GridbenchError, match="uint8"):
        tile([np.zeros((2, 2), np.uint8)], columns=1)


def test_write_png_round_trip_keeps_rgb_order(tmp_path: Path) -> None:
    image = draw_map(sample_grid(), start=(0, 0), goal=(4, 5), cell_px=8)
    target = tmp_path / "map.png"
    write_png(target, image)
    back = cv2.cvtColor(cv2.imread(str(target), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(back, image)


def test_write_png_failure_names_the_path(tmp_path: Path) -> None:
    target = tmp_path / "missing" / "map.png"
    with pytest.raises(GridbenchError, match="missing") as info:
        write_png(target, np.zeros((4, 4, 3), np.uint8))
    assert "\n" not in str(info.value)
    with pytest.raises(GridbenchError, match="uint8"):
        write_png(tmp_path / "x.png", np.zeros((4, 4, 3), np.float32))


def test_diagonal_steps_are_drawn_between_cell_centres() -> None:
    """An 8-connected path: each diagonal step is a straight line from centre to centre, so the
    corner point the two cells share is on the line (also past a blocked cell, under moore)."""
    grid = np.zeros((4, 4), dtype=np.bool_)
    grid[0, 1] = True
    path = [(0, 0), (1, 1), (2, 2), (2, 3)]
    px = 20
    image = draw_map(grid, path=path, cell_px=px)
    for (r0, c0), (r1, c1) in zip(path, path[1:], strict=False):
        y = (r0 * px + px // 2 + r1 * px + px // 2) // 2
        x = (c0 * px + px // 2 + c1 * px + px // 2) // 2
        assert tuple(int(v) for v in image[y, x]) == render.PATH_LINE, ((r0, c0), (r1, c1))
    # Off the line, the blocked cell (0, 1) and the free cell (1, 0) keep their colours.
    assert pixel(image, (0, 1), px) == render.BLOCKED
    assert pixel(image, (1, 0), px) == render.FREE


def test_a_title_goes_above_a_panel_cut_to_its_width() -> None:
    image = draw_map(sample_grid(), start=(0, 0), goal=(4, 5), cell_px=20)
    out = render.titled(image, ["#3: (0, 0) to (4, 5)", "astar: 9 steps, cost 9 " + "x" * 200])
    strip = 2 * render.LINE_PX + 4
    assert out.shape == (strip + image.shape[0], image.shape[1], 3)
    np.testing.assert_array_equal(out[strip:], image)
    for line in range(2):  # each line has dark text, and stays inside the panel
        rows = out[line * render.LINE_PX : (line + 1) * render.LINE_PX]
        dark = (rows.max(axis=2) < 120).any(axis=0)
        assert dark.any() and not dark[-3:].any()
    # Only ASCII can be drawn: the rest is replaced, control characters escaped first.
    assert render._fit("\u202eévil", 1000) == "\\u202e?vil"


def test_the_legend_names_start_goal_path_and_blocked_cells() -> None:
    picture = np.full((40, 700, 3), 255, np.uint8)
    out = render.with_legend(picture)
    assert out.shape[1] == 700 and out.shape[0] > 40
    np.testing.assert_array_equal(out[:40], picture)
    strip = out[40:]
    colours = {tuple(int(v) for v in px) for px in strip.reshape(-1, 3)}
    for colour in (render.START, render.GOAL, render.PATH_LINE, render.BLOCKED):
        assert colour in colours, colour
    # Without a path there is no path entry; a narrow picture is padded to the legend's width.
    narrow = render.with_legend(np.zeros((10, 20, 3), np.uint8), path=False)
    assert narrow.shape[1] > 20 and tuple(narrow[0, -1]) == render.BACKGROUND
    strip = narrow[10:].reshape(-1, 3)
    assert not (strip == render.PATH_LINE).all(axis=1).any()
