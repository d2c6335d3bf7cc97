"""What a learner sees of a state of the grid navigation MDP (``gridbench.rl.mdp``): numpy only.

Observations are four binary planes [background, obstacle, agent, goal]: ``grid`` at cell
resolution (4 x H x W), ``image`` the paper's 80 x 80 version. Each cell belongs to exactly one
plane (the agent is drawn over the goal, as in a picture), so the planes are exactly what the
paper gets from an RGB picture turned gray and split by pixel value.
``grid_to_image_planes`` makes the image from the grid planes (numpy or torch, any batch shape)
by nearest-neighbour upscaling with ``np.repeat``; the tests compare it pixel for pixel with
the paper's own OpenCV pipeline (``gridbench.rl.env.paper_rgb_image`` and ``image_to_planes``).

``dtype="uint8"`` gives the planes as ``uint8`` 0/255 (what Stable-Baselines3 takes for an
image); ``flatten=True`` gives one vector of ``4 * H * W`` values (planes, then rows, then
columns). ``encode_observation`` applies these choices; ``observation_shape`` is the shape it
returns for one state (``gridbench.rl.env.observation_space`` wraps it in a gymnasium ``Box``).

This module imports neither gymnasium nor OpenCV: a planner may import it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import DTypeLike

from gridbench.api import Cell
from gridbench.errors import GridbenchError

#: The observation planes, in order.
PLANES: tuple[str, ...] = ("background", "obstacle", "agent", "goal")

#: Observation kinds.
OBSERVATIONS: tuple[str, ...] = ("grid", "image")

#: Observation dtypes: ``float32`` planes of 0 and 1 (the default, what gridbench's learners
#: use), or ``uint8`` planes of 0 and 255 (what Stable-Baselines3 takes for an image).
DTYPES: tuple[str, ...] = ("float32", "uint8")

#: The value of a set plane cell, per observation dtype.
PLANE_ON: dict[str, int] = {"float32": 1, "uint8": 255}

#: Side of the paper's image observation, in pixels.
IMAGE_SIZE = 80


def grid_planes(grid: np.ndarray, agent: Cell, goal: Cell) -> np.ndarray:
    """The ``grid`` observation of one state: (4, H, W) float32 planes, see ``PLANES``."""
    grid = np.asarray(grid, dtype=np.bool_)
    width = grid.shape[1]
    return grid_planes_batch(
        grid[None],
        np.array([agent[0] * width + agent[1]]),
        np.array([goal[0] * width + goal[1]]),
    )[0]


def grid_planes_batch(
    grids: np.ndarray, agents: np.ndarray, goals: np.ndarray, dtype: DTypeLike = np.float32
) -> np.ndarray:
    """(B, 4, H, W) planes of B states; ``agents`` and ``goals`` are flat cells (B,)."""
    count, height, width = grids.shape
    n = height * width
    planes = np.zeros((count, 4, n), dtype=dtype)
    flat = grids.reshape(count, n)
    planes[:, 0] = ~flat
    planes[:, 1] = flat
    rows = np.arange(count)
    planes[rows, 0, goals] = 0
    planes[rows, 3, goals] = 1
    # The agent is drawn last: on the goal (after reaching it) it hides the goal.
    planes[rows, 0, agents] = 0
    planes[rows, 3, agents] = 0
    planes[rows, 2, agents] = 1
    return planes.reshape(count, 4, height, width)


def pixel_counts(cells: int, size: int = IMAGE_SIZE) -> np.ndarray:
    """How many of ``size`` pixels each of ``cells`` cells gets along one axis.

    Pixel p shows cell ``p * cells // size`` (nearest-neighbour upscaling): for 5 or 8 cells on
    80 px every cell gets 16 or 10 px; otherwise some cells get one pixel more than others.
    """
    check_image_fits(cells, cells, size)
    edges = -((-np.arange(cells + 1) * size) // cells)  # ceil(c * size / cells)
    return np.diff(edges)


def check_image_fits(height: int, width: int, size: int = IMAGE_SIZE) -> None:
    """Raise ``GridbenchError`` when a height x width map cannot be drawn on size x size px."""
    if isinstance(size, bool) or not isinstance(size, int | np.integer) or size < 1:
        raise GridbenchError(f"image_size must be an integer >= 1, got {size!r}")
    if height > size or width > size:
        raise GridbenchError(
            f"a {height}x{width} map cannot be drawn as a {size}x{size} image observation "
            f"(at most {size} cells a side, one pixel each); use observation='grid' or a "
            f"larger image_size"
        )


def grid_to_image_planes(planes: Any, size: int = IMAGE_SIZE) -> Any:
    """Upscale grid planes (..., 4, H, W) to image planes (..., 4, size, size).

    Nearest-neighbour (see ``pixel_counts``), equal pixel for pixel to the paper's RGB -> gray ->
    planes pipeline. Takes a numpy array or a torch tensor (on any device) with any leading batch
    dimensions and any dtype, and returns the same kind; this is how learners that store
    cell-resolution states make the 80 x 80 input only when they sample a batch.
    """
    height, width = int(planes.shape[-2]), int(planes.shape[-1])
    check_image_fits(height, width, size)
    rows, cols = pixel_counts(height, size), pixel_counts(width, size)
    if type(planes).__module__.startswith("torch"):
        import torch

        def repeats(counts: np.ndarray) -> Any:
            if (counts == counts[0]).all():
                return int(counts[0])
            return torch.as_tensor(counts, device=planes.device)

        # output_size spares a device synchronisation when the repeats are a tensor.
        wide = planes.repeat_interleave(repeats(cols), dim=-1, output_size=size)
        return wide.repeat_interleave(repeats(rows), dim=-2, output_size=size)
    planes = np.asarray(planes)
    row_counts = int(rows[0]) if (rows == rows[0]).all() else rows
    col_counts = int(cols[0]) if (cols == cols[0]).all() else cols
    # Columns first, on the small array: repeating rows afterwards copies whole pixel rows,
    # which is three times faster than the other order (measured, 256 x 8x8 -> 80x80).
    return np.repeat(np.repeat(planes, col_counts, axis=-1), row_counts, axis=-2)


def check_observation(observation: str) -> str:
    if observation not in OBSERVATIONS:
        raise GridbenchError(
            f"observation must be one of {', '.join(OBSERVATIONS)}, got {observation!r}"
        )
    return observation


def check_dtype(dtype: DTypeLike) -> str:
    """``dtype`` (a name or a numpy dtype) as one of ``DTYPES``; GridbenchError otherwise."""
    try:
        name = np.dtype(dtype).name
    except TypeError:
        name = None
    if name not in DTYPES:
        raise GridbenchError(f"dtype must be one of {', '.join(DTYPES)}, got {dtype!r}")
    return name


def check_flatten(flatten: object) -> bool:
    if not isinstance(flatten, bool | np.bool_):
        raise GridbenchError(f"flatten must be True or False, got {flatten!r}")
    return bool(flatten)


def observation_shape(
    observation: str,
    height: int,
    width: int,
    image_size: int = IMAGE_SIZE,
    flatten: bool = False,
) -> tuple[int, ...]:
    """The shape of one observation: (4, H, W) for ``grid``, (4, size, size) for ``image``, or
    the product of these as one axis with ``flatten``."""
    if check_observation(observation) == "image":
        check_image_fits(height, width, image_size)
        shape: tuple[int, ...] = (len(PLANES), image_size, image_size)
    else:
        shape = (len(PLANES), height, width)
    if check_flatten(flatten):
        shape = (int(np.prod(shape)),)
    return shape


def encode_observation(
    planes: np.ndarray,
    observation: str,
    image_size: int = IMAGE_SIZE,
    dtype: str = "float32",
    flatten: bool = False,
) -> np.ndarray:
    """The observation (of ``observation_shape``) of grid planes (..., 4, H, W) of 0 and 1:
    upscaled for ``image``, 0/255 for ``uint8``, one axis for the planes with ``flatten``.
    A float32 ``grid`` observation may be ``planes`` itself (or a view of it)."""
    if dtype == "uint8":  # on the cells, before upscaling: 4 x H x W values, not 4 x 80 x 80
        planes = planes.astype(np.uint8)
        planes *= PLANE_ON["uint8"]
    if observation == "image":
        planes = grid_to_image_planes(planes, image_size)
    if flatten:
        planes = planes.reshape(*planes.shape[:-3], -1)
    return planes
