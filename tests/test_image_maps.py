"""Occupancy images and ROS map_server maps: thresholds, negate, unknown, down-sampling, errors."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from conftest import run_cli, write_suite
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gridbench.errors import GridbenchError
from gridbench.maps.image import (
    ImageMapError,
    read_image,
    read_ros_map,
    write_image,
    write_ros_map,
)

# Occupancy p = (255 - v) / 255 of these pixel values:
#   0 -> 1.0, 80 -> 0.686, 128 -> 0.498, 200 -> 0.216, 210 -> 0.176, 254 -> 0.004
VALUES = np.array([[0, 80, 128], [200, 210, 254]], dtype=np.uint8)


def save(path: Path, image: np.ndarray) -> Path:
    ok, data = cv2.imencode(path.suffix, image)
    assert ok
    path.write_bytes(data.tobytes())
    return path


def ros_yaml(folder: Path, image_name: str, **fields) -> Path:
    meta = {
        "image": image_name,
        "resolution": 0.05,
        "origin": [-1.0, 2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        **fields,
    }
    path = folder / "map.yaml"
    path.write_text(yaml.safe_dump(meta))
    return path


def test_plain_image_default_threshold_is_mid_gray(tmp_path):
    path = save(tmp_path / "a.png", VALUES)
    expected = [[True, True, False], [False, False, False]]
    assert read_image(path).tolist() == expected


def test_plain_image_threshold_and_negate(tmp_path):
    path = save(tmp_path / "a.png", VALUES)
    assert read_image(path, threshold=0.2).tolist() == [[True, True, True], [True, False, False]]
    # negate: p = v / 255, white is occupied.
    assert read_image(path, negate=True).tolist() == [[False, False, True], [True, True, True]]


def test_two_thresholds_and_unknown(tmp_path):
    path = save(tmp_path / "a.pgm", VALUES)
    both = dict(occupied_thresh=0.65, free_thresh=0.196)
    # 128 (0.498) and 200 (0.216) lie between the thresholds: unknown.
    assert read_image(path, **both).tolist() == [[True, True, True], [True, False, False]]
    free = read_image(path, **both, unknown="free")
    assert free.tolist() == [[True, True, False], [False, False, False]]
    with pytest.raises(ImageMapError, match="not both"):
        read_image(path, threshold=0.5, occupied_thresh=0.6)


def test_ros_map_yaml_with_negate_and_thresholds(tmp_path):
    save(tmp_path / "map.pgm", VALUES)
    ros = read_ros_map(ros_yaml(tmp_path, "map.pgm"))
    assert ros.grid.tolist() == [[True, True, True], [True, False, False]]
    assert ros.resolution == 0.05 and ros.origin == (-1.0, 2.0, 0.0)
    assert ros.image == tmp_path / "map.pgm" and ros.mode == "trinary"
    unknown_free = read_ros_map(ros_yaml(tmp_path, "map.pgm"), unknown="free")
    assert unknown_free.grid.tolist() == [[True, True, False], [False, False, False]]
    # negate: p = v / 255, so 254 (0.996) and 210 (0.824) are occupied, 0 and 80 (0.314) not.
    negated = read_ros_map(ros_yaml(tmp_path, "map.pgm", negate=1), unknown="free")
    assert negated.grid.tolist() == [[False, False, False], [True, True, True]]
    # Other thresholds move the boundaries.
    wide = read_ros_map(ros_yaml(tmp_path, "map.pgm", occupied_thresh=0.9, free_thresh=0.1))
    assert wide.grid.tolist() == [[True, True, True], [True, True, False]]


def test_ros_raw_mode_reads_percent(tmp_path):
    save(tmp_path / "raw.png", np.array([[0, 50, 100, 255]], dtype=np.uint8))
    ros = read_ros_map(ros_yaml(tmp_path, "raw.png", mode="raw"), unknown="free")
    assert ros.grid.tolist() == [[False, False, True, False]]
    # 50 % lies between the thresholds and 255 is "unknown": both blocked by default.
    assert read_ros_map(ros_yaml(tmp_path, "raw.png", mode="raw")).grid.tolist() == [
        [False, True, True, True]
    ]


def test_ros_image_path_absolute_or_relative(tmp_path):
    sub = tmp_path / "img"
    sub.mkdir()
    save(sub / "m.png", VALUES)
    assert read_ros_map(ros_yaml(tmp_path, "img/m.png")).grid.shape == (2, 3)
    assert read_ros_map(ros_yaml(tmp_path, str(sub / "m.png"))).grid.shape == (2, 3)


def test_colour_alpha_and_16_bit_images(tmp_path):
    bgra = np.zeros((1, 3, 4), dtype=np.uint8)
    bgra[0, 0] = (255, 255, 255, 255)  # white, opaque: free
    bgra[0, 1] = (0, 0, 0, 255)  # black: blocked
    bgra[0, 2] = (255, 255, 255, 0)  # transparent: unknown
    path = save(tmp_path / "c.png", bgra)
    assert read_image(path).tolist() == [[False, True, True]]
    assert read_image(path, unknown="free").tolist() == [[False, True, False]]
    # Colour: the mean of the channels (here 170 -> p = 0.33, free at 0.5).
    colour = save(tmp_path / "rgb.png", np.array([[[255, 255, 0], [0, 0, 255]]], np.uint8))
    assert read_image(colour).tolist() == [[False, True]]
    deep = save(tmp_path / "d.png", np.array([[0, 65535, 30000]], dtype=np.uint16))
    assert read_image(deep).tolist() == [[True, False, True]]


def test_downsampling_any_blocked_pixel_blocks_the_cell(tmp_path):
    image = np.full((5, 7), 255, dtype=np.uint8)
    image[0, 0] = 0  # cell (0, 0)
    image[4, 6] = 0  # the partial corner cell (1, 2)
    image[2, 3] = 0  # cell (0, 1)
    path = save(tmp_path / "d.png", image)
    grid = read_image(path, downsample=3)
    assert grid.shape == (2, 3)
    assert grid.tolist() == [[True, True, False], [False, False, True]]
    ros = read_ros_map(ros_yaml(tmp_path, "d.png"), downsample=3)
    assert ros.grid.tolist() == grid.tolist()
    assert ros.resolution == pytest.approx(0.15)


def test_write_image_and_ros_map_round_trip(tmp_path):
    grid = np.random.default_rng(3).random((9, 14)) < 0.4
    write_image(tmp_path / "g.png", grid)
    assert read_image(tmp_path / "g.png").tolist() == grid.tolist()
    image = cv2.imread(str(tmp_path / "g.png"), cv2.IMREAD_UNCHANGED)
    assert image.dtype == np.uint8 and set(np.unique(image)) <= {0, 255}
    pgm = write_ros_map(tmp_path / "office.yaml", grid, resolution=0.1, origin=(1.0, 2.0, 0.5))
    assert pgm == tmp_path / "office.pgm"
    ros = read_ros_map(tmp_path / "office.yaml")
    assert ros.grid.tolist() == grid.tolist()
    assert ros.resolution == 0.1 and ros.origin == (1.0, 2.0, 0.5)


# --- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "label,data",
    [("garbage", b"this is not a PNG"), ("empty", b""), ("truncated", None)],
)
def test_unreadable_image_is_one_line_naming_the_file(tmp_path, label, data):
    path = tmp_path / "bad.png"
    if data is None:
        ok, enc = cv2.imencode(".png", VALUES)
        data = enc.tobytes()[:20]
    path.write_bytes(data)
    with pytest.raises(ImageMapError) as info:
        read_image(path)
    message = str(info.value)
    assert message.startswith(f"{path}: cannot read image") and "\n" not in message


def test_missing_image_and_folder(tmp_path):
    with pytest.raises(ImageMapError, match="image file not found"):
        read_image(tmp_path / "none.png")
    with pytest.raises(ImageMapError, match="folder"):
        read_image(tmp_path)


BAD_YAML = [
    ("missing image", {"image": None}, "image must be a file name"),
    ("unknown key", {"occupied_tresh": 0.6}, "did you mean 'occupied_thresh'"),
    ("bad resolution", {"resolution": 0}, "resolution must be a number > 0"),
    ("bad origin", {"origin": [0, 0]}, "origin must be [x, y, yaw]"),
    ("thresholds crossed", {"free_thresh": 0.9}, "must not exceed occupied_thresh"),
    ("threshold range", {"occupied_thresh": 1.5}, "occupied_thresh must be a number in [0, 1]"),
    ("negate", {"negate": 3}, "negate must be"),
    ("mode", {"mode": "fancy"}, "mode must be one of"),
    ("image missing", {"image": "nope.pgm"}, "image file not found"),
]


@pytest.mark.parametrize("label,fields,needle", BAD_YAML, ids=[b[0] for b in BAD_YAML])
def test_bad_ros_yaml(tmp_path, label, fields, needle):
    save(tmp_path / "map.pgm", VALUES)
    path = ros_yaml(tmp_path, "map.pgm", **fields)
    with pytest.raises(ImageMapError) as info:
        read_ros_map(path)
    message = str(info.value)
    assert needle in message and "\n" not in message
    assert str(tmp_path) in message


def test_ros_yaml_syntax_and_missing_resolution(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("image: [unclosed\n")
    with pytest.raises(ImageMapError, match=r"m.yaml:\d+: YAML syntax error"):
        read_ros_map(path)
    path.write_text("image: m.pgm\n")
    with pytest.raises(ImageMapError, match="missing key 'resolution'"):
        read_ros_map(path)
    path.write_text("- 1\n")
    with pytest.raises(ImageMapError, match="must be a mapping"):
        read_ros_map(path)


def test_unreadable_image_in_a_suite_is_one_line_exit_2(tmp_path):
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    suite = write_suite(tmp_path / "s.yaml", "count: 2\nmap: {source: images, files: [maps/]}\n")
    proc = run_cli("show", str(suite))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "broken.png: cannot read image" in lines[0]


# --- fuzzing ------------------------------------------------------------------------------------

FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
PNG_HEAD = b"\x89PNG\r\n\x1a\n"


@FUZZ
@given(
    data=st.binary(max_size=300) | st.binary(max_size=200).map(lambda b: PNG_HEAD + b),
    suffix=st.sampled_from([".png", ".pgm", ".jpg", ".bmp"]),
)
def test_fuzz_read_image_on_arbitrary_bytes(tmp_path_factory, data, suffix):
    path = tmp_path_factory.mktemp("fuzz") / f"x{suffix}"
    path.write_bytes(data)
    try:
        grid = read_image(path)
    except GridbenchError as exc:
        assert "\n" not in str(exc)
        return
    assert grid.dtype == np.bool_ and grid.ndim == 2


@FUZZ
@given(
    image=arrays(np.uint8, st.tuples(st.integers(1, 9), st.integers(1, 9))),
    occupied=st.floats(-0.5, 1.5) | st.none(),
    free=st.floats(-0.5, 1.5) | st.none(),
    negate=st.sampled_from([False, True, 0, 1, 2]),
    unknown=st.sampled_from(["blocked", "free", "maybe"]),
    downsample=st.integers(-1, 12),
)
def test_fuzz_read_image_options(
    tmp_path_factory, image, occupied, free, negate, unknown, downsample
):
    path = save(tmp_path_factory.mktemp("fuzz") / "x.png", image)
    try:
        grid = read_image(
            path,
            occupied_thresh=occupied,
            free_thresh=free,
            negate=negate,
            unknown=unknown,
            downsample=downsample,
        )
    except GridbenchError:
        return
    k = downsample
    assert grid.shape == (-(-image.shape[0] // k), -(-image.shape[1] // k))


@FUZZ
@given(
    meta=st.dictionaries(
        st.sampled_from(
            ["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"]
        ),
        st.none()
        | st.booleans()
        | st.integers(-3, 3)
        | st.floats(allow_nan=True)
        | st.text(max_size=5)
        | st.lists(st.floats(-2, 2), max_size=4),
    ),
    text=st.text(max_size=40),
)
def test_fuzz_read_ros_map(tmp_path_factory, meta, text):
    folder = tmp_path_factory.mktemp("fuzz")
    save(folder / "m.png", VALUES)
    path = folder / "m.yaml"
    path.write_text(yaml.safe_dump(meta))
    for content in (None, text):
        if content is not None:
            path.write_text(content)
        try:
            read_ros_map(path)
        except GridbenchError as exc:
            assert "\n" not in str(exc)
