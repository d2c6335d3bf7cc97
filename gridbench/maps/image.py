"""Occupancy images as grids: PNG/PGM/JPEG/BMP/TIFF files, and ROS map_server maps.

A pixel's occupancy is ROS map_server's ``p = (255 - v) / 255`` for a pixel value ``v`` (colour
pixels use the mean of their colour channels; 16-bit images are scaled to 0..255): dark is
occupied. ``negate`` flips it to ``p = v / 255``. Then

- ``p > occupied_thresh``: blocked;
- ``p < free_thresh``: free;
- otherwise the cell is *unknown*, and so is a fully transparent pixel (alpha 0): blocked by
  default, ``unknown="free"`` makes it free.

A plain image is usually read with one ``threshold`` (both thresholds equal; the default 0.5 blocks
pixels darker than mid-gray). With one threshold no opaque pixel is unknown, so ``unknown`` only
decides transparent pixels; a suite that sets ``map.unknown`` with one threshold is an error (an
option that does nothing), as is one whose ROS map has equal thresholds.

A ROS map YAML gives ``image`` (relative to the YAML file), ``resolution`` (metres per pixel),
``origin`` ([x, y, yaw] of the lower-left pixel), ``negate``, ``occupied_thresh``,
``free_thresh`` and optionally ``mode``: ``trinary`` and ``scale`` both read as above (the partly
occupied values of ``scale`` count as unknown), and ``raw`` reads the pixel value as the
occupancy in percent (``p = v / 100``, values above 100 unknown).

Grid rows follow the image: row 0 is the top row of pixels (ROS's map frame has its y axis
pointing up, so grid row ``r`` lies at ``y = origin_y + (H - 1 - r + 0.5) * resolution``).

``downsample=k`` makes each cell a k x k block of pixels, blocked when any of its pixels is
blocked; the blocks of the last row and column may be smaller.

Bad input raises ``ImageMapError`` (a ``GridbenchError``), one line naming the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from gridbench.errors import GridbenchError, close_matches
from gridbench.safe_yaml import check_regular, load_yaml

#: File name endings read as images when a suite names a folder.
IMAGE_SUFFIXES = (".png", ".pgm", ".ppm", ".pbm", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
#: How pixels that are neither free nor occupied may be treated.
UNKNOWN_POLICIES = ("blocked", "free")
ROS_MODES = ("trinary", "scale", "raw")
ROS_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")
#: ROS map_server's usual values, used when a map YAML leaves them out.
ROS_DEFAULTS: dict[str, Any] = {
    "origin": [0.0, 0.0, 0.0],
    "negate": 0,
    "occupied_thresh": 0.65,
    "free_thresh": 0.196,
    "mode": "trinary",
}
#: Largest image accepted, in pixels (OpenCV's own default limit is 2**30).
MAX_PIXELS = 1 << 28


class ImageMapError(GridbenchError):
    """An image or map YAML that cannot be used as a map; the message starts with the file."""


@dataclass(frozen=True, eq=False)
class RosMap:
    """A ROS map_server map: the grid and the YAML's metadata (``resolution`` per cell, after
    any down-sampling)."""

    grid: np.ndarray
    image: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str

    @property
    def has_unknown_band(self) -> bool:
        """Whether opaque pixels can be unknown (so that ``unknown`` decides them): values
        above 100 in ``raw`` mode, else pixels between distinct thresholds."""
        return self.mode == "raw" or self.free_thresh < self.occupied_thresh


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def check_options(
    occupied_thresh: Any, free_thresh: Any, negate: Any, unknown: Any, downsample: Any
) -> None:
    """Raise ``GridbenchError`` (no file name) when an option is out of range."""
    for label, value in (("occupied_thresh", occupied_thresh), ("free_thresh", free_thresh)):
        if not (_is_number(value) and 0.0 <= float(value) <= 1.0):
            raise GridbenchError(f"{label} must be a number in [0, 1], got {value!r}")
    if float(free_thresh) > float(occupied_thresh):
        raise GridbenchError(
            f"free_thresh ({free_thresh}) must not exceed occupied_thresh ({occupied_thresh})"
        )
    if not isinstance(negate, bool | int) or negate not in (0, 1):
        raise GridbenchError(f"negate must be true/false (or 0/1), got {negate!r}")
    if unknown not in UNKNOWN_POLICIES:
        raise GridbenchError(
            f"unknown must be one of {', '.join(UNKNOWN_POLICIES)}, got {unknown!r}"
        )
    if isinstance(downsample, bool) or not isinstance(downsample, int) or downsample < 1:
        raise GridbenchError(f"downsample must be an integer >= 1, got {downsample!r}")


def _decode(path: Path) -> np.ndarray:
    """The pixels of ``path`` as uint8 or uint16, H x W or H x W x C (C = 3 or 4), BGR(A)."""
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except FileNotFoundError:
        raise ImageMapError(f"{path}: image file not found") from None
    except IsADirectoryError:
        raise ImageMapError(f"{path}: is a folder, not an image file") from None
    except OSError as exc:
        raise ImageMapError(f"{path}: cannot read image: {exc.strerror or exc}") from None
    if data.size == 0:
        raise ImageMapError(f"{path}: cannot read image: the file is empty")
    # OpenCV logs decoder complaints to stderr; the error below says it in one line instead.
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        first = str(exc).strip().splitlines()[-1] if str(exc).strip() else "OpenCV error"
        raise ImageMapError(f"{path}: cannot read image: {first}") from None
    finally:
        cv2.utils.logging.setLogLevel(level)
    if image is None:
        raise ImageMapError(f"{path}: cannot read image: not an image format OpenCV can decode")
    if image.size == 0 or image.ndim not in (2, 3) or min(image.shape[:2]) < 1:
        raise ImageMapError(f"{path}: cannot read image: empty image {image.shape}")
    if image.ndim == 3 and image.shape[2] not in (1, 3, 4):
        raise ImageMapError(f"{path}: unsupported image with {image.shape[2]} channels")
    if image.dtype not in (np.uint8, np.uint16):
        raise ImageMapError(
            f"{path}: unsupported pixel type {image.dtype} (8- or 16-bit images only)"
        )
    if image.shape[0] * image.shape[1] > MAX_PIXELS:
        raise ImageMapError(f"{path}: image of {image.shape[1]}x{image.shape[0]} pixels is too big")
    return image


def _values(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean colour value (0..255 float) and the fully-transparent mask of decoded pixels."""
    scale = 1.0 / 257.0 if image.dtype == np.uint16 else 1.0
    if image.ndim == 2:
        return image.astype(np.float64) * scale, np.zeros(image.shape, dtype=np.bool_)
    channels = image.shape[2]
    if channels == 4:
        transparent = image[:, :, 3] == 0
        colour = image[:, :, :3]
    else:
        transparent = np.zeros(image.shape[:2], dtype=np.bool_)
        colour = image
    return colour.astype(np.float64).mean(axis=2) * scale, transparent


def occupancy_grid(
    values: np.ndarray,
    transparent: np.ndarray | None = None,
    occupied_thresh: float = 0.5,
    free_thresh: float = 0.5,
    negate: bool = False,
    unknown: str = "blocked",
    downsample: int = 1,
    raw: bool = False,
) -> np.ndarray:
    """The blocked grid of an array of pixel values (0..255) under the rules of the module doc."""
    check_options(occupied_thresh, free_thresh, negate, unknown, downsample)
    values = np.asarray(values, dtype=np.float64)
    if negate:
        values = 255.0 - values
    if raw:
        # ROS "raw": the value is the occupancy in percent; above 100 means unknown.
        p = values / 100.0
        unknown_mask = values > 100.0
    else:
        p = (255.0 - values) / 255.0
        unknown_mask = np.zeros(values.shape, dtype=np.bool_)
    blocked = p > occupied_thresh
    free = p < free_thresh
    unknown_mask |= ~(blocked | free)
    if transparent is not None:
        unknown_mask |= transparent
    grid = np.where(unknown_mask, unknown == "blocked", blocked)
    return _downsample(grid, downsample)


def _downsample(grid: np.ndarray, k: int) -> np.ndarray:
    if k == 1:
        return np.ascontiguousarray(grid, dtype=np.bool_)
    height, width = grid.shape
    rows, cols = -(-height // k), -(-width // k)
    padded = np.zeros((rows * k, cols * k), dtype=np.bool_)
    padded[:height, :width] = grid
    return np.ascontiguousarray(padded.reshape(rows, k, cols, k).any(axis=(1, 3)))


def read_image(
    path: str | Path,
    threshold: float | None = None,
    *,
    occupied_thresh: float | None = None,
    free_thresh: float | None = None,
    negate: bool = False,
    unknown: str = "blocked",
    downsample: int = 1,
) -> np.ndarray:
    """Read an occupancy image as a bool grid (True = blocked).

    ``threshold`` sets both thresholds (default 0.5: pixels darker than mid-gray are blocked);
    ``occupied_thresh`` / ``free_thresh`` set them separately (ROS semantics, module doc).
    """
    path = Path(path)
    occupied, free = _thresholds(threshold, occupied_thresh, free_thresh, path)
    try:
        check_options(occupied, free, negate, unknown, downsample)
    except GridbenchError as exc:
        raise ImageMapError(f"{path}: {exc}") from None
    values, transparent = _values(_decode(path))
    return occupancy_grid(values, transparent, occupied, free, bool(negate), unknown, downsample)


def _thresholds(
    threshold: Any, occupied_thresh: Any, free_thresh: Any, path: Path
) -> tuple[float, float]:
    if threshold is not None and (occupied_thresh is not None or free_thresh is not None):
        raise ImageMapError(f"{path}: give threshold, or occupied_thresh and free_thresh, not both")
    if threshold is not None:
        if not (_is_number(threshold) and 0.0 <= float(threshold) <= 1.0):
            raise ImageMapError(f"{path}: threshold must be a number in [0, 1], got {threshold!r}")
        return float(threshold), float(threshold)
    occupied = 0.5 if occupied_thresh is None else occupied_thresh
    free = occupied if free_thresh is None else free_thresh
    return occupied, free


def read_ros_map(path: str | Path, unknown: str = "blocked", downsample: int = 1) -> RosMap:
    """Read a ROS map_server map: the YAML at ``path`` and the image it names."""
    path = Path(path)
    try:
        data = load_yaml(path, "map YAML")
    except GridbenchError as exc:
        raise ImageMapError(str(exc)) from None
    if not isinstance(data, dict):
        raise ImageMapError(f"{path}: a ROS map YAML must be a mapping, got {type(data).__name__}")
    for key in data:
        if key not in ROS_KEYS:
            hint = close_matches(str(key), ROS_KEYS, quote=True)
            raise ImageMapError(f"{path}: unknown key {key!r}{hint} (known: {', '.join(ROS_KEYS)})")
    for key in ("image", "resolution"):
        if key not in data:
            raise ImageMapError(f"{path}: missing key {key!r}")
    fields = {**ROS_DEFAULTS, **data}
    image = fields["image"]
    if not isinstance(image, str) or not image:
        raise ImageMapError(f"{path}: image must be a file name, got {image!r}")
    resolution = fields["resolution"]
    if not (_is_number(resolution) and math.isfinite(resolution) and resolution > 0):
        raise ImageMapError(f"{path}: resolution must be a number > 0, got {resolution!r}")
    origin = fields["origin"]
    if not (
        isinstance(origin, list)
        and len(origin) == 3
        and all(_is_number(v) and math.isfinite(v) for v in origin)
    ):
        raise ImageMapError(f"{path}: origin must be [x, y, yaw] (three numbers), got {origin!r}")
    mode = fields["mode"]
    if mode not in ROS_MODES:
        raise ImageMapError(f"{path}: mode must be one of {', '.join(ROS_MODES)}, got {mode!r}")
    negate, occupied, free = fields["negate"], fields["occupied_thresh"], fields["free_thresh"]
    try:
        check_options(occupied, free, negate, unknown, downsample)
    except GridbenchError as exc:
        raise ImageMapError(f"{path}: {exc}") from None
    image_path = Path(image).expanduser()
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    try:
        check_regular(image_path, "image")
    except GridbenchError as exc:
        raise ImageMapError(str(exc)) from None
    values, transparent = _values(_decode(image_path))
    grid = occupancy_grid(
        values,
        transparent,
        float(occupied),
        float(free),
        bool(negate),
        unknown,
        downsample,
        raw=mode == "raw",
    )
    return RosMap(
        grid=grid,
        image=image_path,
        resolution=float(resolution) * downsample,
        origin=(float(origin[0]), float(origin[1]), float(origin[2])),
        negate=bool(negate),
        occupied_thresh=float(occupied),
        free_thresh=float(free),
        mode=mode,
    )


def grid_to_image(grid: np.ndarray) -> np.ndarray:
    """A gray uint8 picture of ``grid``, one pixel per cell: blocked 0 (black), free 255."""
    grid = np.asarray(grid)
    if grid.dtype != np.bool_ or grid.ndim != 2 or grid.size == 0:
        raise GridbenchError(f"expected a non-empty 2-D bool grid, got {grid.dtype} {grid.shape}")
    return np.where(grid, 0, 255).astype(np.uint8)


def write_image(path: str | Path, grid: np.ndarray) -> None:
    """Write ``grid`` as an image (format from the suffix, PNG when unsure); ``read_image`` of
    the result gives ``grid`` back (lossy formats like JPEG aside)."""
    path = Path(path)
    suffix = path.suffix.lower() if path.suffix.lower() in IMAGE_SUFFIXES else ".png"
    try:
        ok, encoded = cv2.imencode(suffix, grid_to_image(grid))
    except cv2.error:
        ok = False
    if not ok:
        raise GridbenchError(f"cannot write {path}: {suffix} encoding failed")
    try:
        path.write_bytes(encoded.tobytes())
    except OSError as exc:
        raise GridbenchError(f"cannot write {path}: {exc.strerror or exc}") from None


def write_ros_map(
    path: str | Path,
    grid: np.ndarray,
    resolution: float = 0.05,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Path:
    """Write a ROS map_server map: ``path`` (YAML) and a PGM image beside it; returns the image.

    Blocked cells are black (occupancy 1), free cells white (0).
    """
    path = Path(path)
    image = path.with_suffix(".pgm")
    write_image(image, grid)
    meta = {
        "image": image.name,
        "resolution": float(resolution),
        "origin": [float(v) for v in origin],
        "negate": 0,
        "occupied_thresh": ROS_DEFAULTS["occupied_thresh"],
        "free_thresh": ROS_DEFAULTS["free_thresh"],
        "mode": "trinary",
    }
    try:
        path.write_text(yaml.safe_dump(meta, sort_keys=False), encoding="utf-8")
    except OSError as exc:
        raise GridbenchError(f"cannot write {path}: {exc.strerror or exc}") from None
    return image
