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

Image files are read as regular files of at most ``MAX_FILE_BYTES``, and their header (PNG's
IHDR, JPEG's frame header, the PNM, BMP or TIFF header: ``image_header``) is checked for size
and bit depth before OpenCV decodes a pixel (``check_header``: at most ``MAX_PIXELS``), so a
small file that claims a huge image is refused at once. Other formats are refused.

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
from gridbench.safe_yaml import check_regular, load_yaml, read_regular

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
#: Largest image accepted, in pixels (e.g. 5792 x 5792; OpenCV's own default limit is 2**30),
#: checked from the file's header before any pixel is decoded: reading one takes some 30 bytes
#: a pixel at its peak (the pixels as floats, occupancies, masks), about 1 GB at this size.
MAX_PIXELS = 1 << 25
#: Largest image accepted once decoded, in bytes (pixels x channels x bytes per sample).
MAX_DECODED_BYTES = 1 << 28
#: Largest image file read, in bytes.
MAX_FILE_BYTES = 256 << 20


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


def _is_number(value: object) -> bool:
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


@dataclass(frozen=True)
class ImageHeader:
    """What an image file's header says, read before decoding: its format, size in pixels,
    channels and bits per sample."""

    format: str
    width: int
    height: int
    channels: int
    bits: int

    @property
    def decoded_bytes(self) -> int:
        return self.width * self.height * self.channels * max(1, -(-self.bits // 8))


class _BadHeader(Exception):
    """A header that cannot be read; the message says what is wrong."""


def _u16(data: bytes, at: int, big: bool = True) -> int:
    if at + 2 > len(data):
        raise _BadHeader("truncated header")
    return int.from_bytes(data[at : at + 2], "big" if big else "little")


def _u32(data: bytes, at: int, big: bool = True, signed: bool = False) -> int:
    if at + 4 > len(data):
        raise _BadHeader("truncated header")
    return int.from_bytes(data[at : at + 4], "big" if big else "little", signed=signed)


#: PNG colour types: their channels and the bit depths each allows.
_PNG_TYPES = {0: (1, (1, 2, 4, 8, 16)), 2: (3, (8, 16)), 3: (3, (1, 2, 4, 8)),
              4: (2, (8, 16)), 6: (4, (8, 16))}  # fmt: skip


def _png(data: bytes) -> ImageHeader:
    if data[12:16] != b"IHDR":
        raise _BadHeader("PNG without an IHDR chunk first")
    width, height = _u32(data, 16), _u32(data, 20)
    if len(data) < 26:
        raise _BadHeader("truncated header")
    bits, colour = data[24], data[25]
    if colour not in _PNG_TYPES or bits not in _PNG_TYPES[colour][1]:
        raise _BadHeader(f"PNG of colour type {colour} with bit depth {bits}")
    # Palette images decode to 3 channels of 8 bits.
    return ImageHeader("PNG", width, height, _PNG_TYPES[colour][0], 8 if colour == 3 else bits)


def _jpeg(data: bytes) -> ImageHeader:
    at = 2
    while at + 4 <= len(data):
        if data[at] != 0xFF:
            raise _BadHeader("JPEG marker expected")
        marker = data[at + 1]
        if marker == 0xFF:  # fill byte
            at += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # no length
            at += 2
            continue
        length = _u16(data, at + 2)
        if length < 2:
            raise _BadHeader("JPEG segment of length < 2")
        if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF):
            if at + 10 > len(data):
                raise _BadHeader("truncated header")
            bits, height, width, channels = (
                data[at + 4], _u16(data, at + 5), _u16(data, at + 7), data[at + 9]
            )  # fmt: skip
            return ImageHeader("JPEG", width, height, channels, bits)
        if marker == 0xDA:  # scan data before any frame header
            break
        at += 2 + length
    raise _BadHeader("JPEG without a frame header")


_PNM_CHANNELS = {b"P1": 1, b"P2": 1, b"P3": 3, b"P4": 1, b"P5": 1, b"P6": 3}


def _pnm(data: bytes) -> ImageHeader:
    kind = data[:2]
    wanted = 2 if kind in (b"P1", b"P4") else 3
    values: list[int] = []
    at = 2
    head = data[:4096]  # width, height and maxval come in the first few bytes
    while len(values) < wanted:
        while at < len(head) and head[at : at + 1].isspace():
            at += 1
        if head[at : at + 1] == b"#":
            end = head.find(b"\n", at)
            if end < 0:
                raise _BadHeader("truncated header")
            at = end + 1
            continue
        start = at
        while at < len(head) and head[at : at + 1].isdigit():
            at += 1
        if at == start or at - start > 9:
            raise _BadHeader("PNM header without its width, height and maximum value")
        values.append(int(head[start:at]))
    maxval = values[2] if wanted == 3 else 1
    if not 1 <= maxval <= 65535:
        raise _BadHeader(f"PNM maximum value {maxval}")
    bits = 1 if maxval == 1 else 8 if maxval < 256 else 16
    return ImageHeader("PNM", values[0], values[1], _PNM_CHANNELS[kind], bits)


def _bmp(data: bytes) -> ImageHeader:
    size = _u32(data, 14, big=False)
    if size == 12:  # BITMAPCOREHEADER
        width, height, bits = _u16(data, 18, False), _u16(data, 20, False), _u16(data, 24, False)
    elif size >= 40:
        width = _u32(data, 18, big=False, signed=True)
        height = abs(_u32(data, 22, big=False, signed=True))
        bits = _u16(data, 28, False)
    else:
        raise _BadHeader(f"BMP with a {size}-byte info header")
    if bits not in (1, 2, 4, 8, 16, 24, 32):
        raise _BadHeader(f"BMP of {bits} bits per pixel")
    return ImageHeader("BMP", width, height, 4 if bits == 32 else 3, 8)


def _tiff(data: bytes) -> ImageHeader:
    big = data[:2] == b"MM"
    if _u16(data, 2, big) != 42:
        raise _BadHeader("TIFF of an unsupported kind (BigTIFF?)")
    ifd = _u32(data, 4, big)
    count = _u16(data, ifd, big)
    tags: dict[int, tuple[int, int, int]] = {}
    for k in range(min(count, 512)):
        at = ifd + 2 + 12 * k
        kind = _u16(data, at + 2, big)
        value = _u16(data, at + 8, big) if kind == 3 else _u32(data, at + 8, big)
        tags[_u16(data, at, big)] = (kind, _u32(data, at + 4, big), value)
    if 256 not in tags or 257 not in tags:
        raise _BadHeader("TIFF without its width and height")
    channels = tags.get(277, (3, 1, 1))[2]
    bits_tag = tags.get(258, (3, 1, 1))
    # Several samples: the tag holds an offset to their bit counts; the first speaks for all.
    bits = bits_tag[2] if bits_tag[1] == 1 else _u16(data, bits_tag[2], big)
    return ImageHeader("TIFF", tags[256][2], tags[257][2], channels, bits)


def image_header(data: bytes) -> ImageHeader:
    """The header of an image file's bytes (PNG, JPEG, PBM/PGM/PPM, BMP or TIFF), read without
    decoding a pixel; ``ImageMapError`` without the file name (the caller adds it) for any
    other format or a header that cannot be read."""
    try:
        if data[:8] == b"\x89PNG\r\n\x1a\n":
            return _png(data)
        if data[:2] == b"\xff\xd8":
            return _jpeg(data)
        if data[:2] in _PNM_CHANNELS:
            return _pnm(data)
        if data[:2] == b"BM":
            return _bmp(data)
        if data[:4] in (b"II*\x00", b"MM\x00*"):
            return _tiff(data)
    except _BadHeader as exc:
        raise ImageMapError(f"damaged header ({exc})") from None
    raise ImageMapError("not an image format gridbench reads (PNG, JPEG, PBM/PGM/PPM, BMP, TIFF)")


def check_header(header: ImageHeader) -> None:
    """``ImageMapError`` (without the file name) for an image too big or of a kind that is not
    decoded: checked before decoding, so that a small file cannot claim gigabytes of pixels."""
    if header.width < 1 or header.height < 1:
        raise ImageMapError(f"empty image ({header.width}x{header.height} pixels)")
    if header.bits not in (1, 2, 4, 8, 12, 16) or header.channels not in (1, 2, 3, 4):
        raise ImageMapError(
            f"unsupported {header.format} of {header.channels} channels of {header.bits} bits"
        )
    pixels = header.width * header.height
    if pixels > MAX_PIXELS or header.decoded_bytes > MAX_DECODED_BYTES:
        raise ImageMapError(
            f"image of {header.width}x{header.height} pixels is too big (at most {MAX_PIXELS} "
            f"pixels, {MAX_DECODED_BYTES >> 20} MiB decoded)"
        )


def _decode(path: Path) -> np.ndarray:
    """The pixels of ``path`` as uint8 or uint16, H x W or H x W x C (C = 3 or 4), BGR(A); the
    file's header is checked (``image_header``, ``check_header``) before OpenCV decodes it."""
    try:
        raw = read_regular(path, "image", MAX_FILE_BYTES)
    except GridbenchError as exc:
        raise ImageMapError(str(exc)) from None
    if not raw:
        raise ImageMapError(f"{path}: cannot read image: the file is empty")
    try:
        check_header(image_header(raw))
    except ImageMapError as exc:
        raise ImageMapError(f"{path}: cannot read image: {exc}") from None
    data = np.frombuffer(raw, dtype=np.uint8)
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
