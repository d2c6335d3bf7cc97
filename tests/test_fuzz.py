"""Fuzzing: whatever a user or a planner hands us, only our own error type comes out."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gridbench.api import Budget
from gridbench.errors import GridbenchError
from gridbench.metrics import validate_path
from gridbench.runner import RawResult, grade
from gridbench.scenarios import Scenario
from gridbench.suite import load_suite, parse_suite

FUZZ = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["random", "maze", "rooms", "empty", "density", "size", "generator"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.one_of(st.text(max_size=10), st.integers()), inner, max_size=4),
    ),
    max_leaves=12,
)
map_sections = st.fixed_dictionaries(
    {
        "generator": st.sampled_from(["random", "maze", "rooms", "empty", "nope"]),
        "size": st.one_of(st.integers(-3, 40), st.lists(st.integers(-2, 40), max_size=3), values),
    },
    optional={
        "density": st.one_of(st.floats(-1, 2), st.lists(st.floats(-1, 2), max_size=3), values),
        "loops": st.one_of(st.floats(-1, 2), values),
        "room_size": st.one_of(st.integers(-2, 20), values),
        "doors": st.one_of(st.integers(-2, 5), values),
    },
)
suites = st.fixed_dictionaries(
    {"map": st.one_of(map_sections, values)},
    optional={
        "seed": st.one_of(st.integers(-5, 2**64), values),
        "count": st.one_of(st.integers(-5, 50), values),
        "scenario": st.one_of(
            st.fixed_dictionaries(
                {}, optional={"min_distance": st.integers(-2, 80), "max_distance": values}
            ),
            values,
        ),
        "budget": st.one_of(
            st.fixed_dictionaries(
                {}, optional={"time_s": values, "max_steps": values, "train_episodes": values}
            ),
            values,
        ),
        "planners": values,
        "name": values,
        "extra": values,
    },
)


@FUZZ
@given(data=st.one_of(suites, values))
def test_suite_parser_raises_only_gridbench_errors(data):
    try:
        suite = parse_suite(data, Path("fuzz.yaml"))
    except GridbenchError as exc:
        assert str(exc).startswith("fuzz.yaml")
        assert "\n" not in str(exc)
        return
    assert suite.count >= 1 and suite.height >= 1 and suite.width >= 1
    if suite.count <= 50:
        try:
            scenarios = suite.scenarios()
        except GridbenchError:
            return
        assert len(scenarios) == suite.count


@FUZZ
@given(text=st.text(max_size=300))
def test_suite_files_raise_only_gridbench_errors(tmp_path, text):
    path = tmp_path / "fuzz.yaml"
    path.write_text(text, encoding="utf-8")
    try:
        load_suite(path)
    except GridbenchError as exc:
        assert "\n" not in str(exc)


def test_deeply_nested_yaml_is_a_clear_error(tmp_path):
    path = tmp_path / "deep.yaml"
    path.write_text("[" * 20000 + "]" * 20000)
    try:
        load_suite(path)
    except GridbenchError as exc:
        assert str(path) in str(exc)


anything = st.recursive(
    st.one_of(scalars, st.tuples(st.integers(-3, 6), st.integers(-3, 6))),
    lambda inner: st.one_of(st.lists(inner, max_size=8), st.tuples(inner, inner)),
    max_leaves=20,
)
GRID = np.array([[False, False, True], [True, False, False], [False, False, False]], dtype=bool)


@FUZZ
@given(path=anything, max_steps=st.one_of(st.none(), st.integers(0, 10)))
def test_path_validator_never_raises(path, max_steps):
    cells, reason = validate_path(GRID, (0, 0), (2, 2), path, max_steps)
    assert (cells is None) == bool(reason)
    if cells is not None:
        assert cells[0] == (0, 0) and cells[-1] == (2, 2)
        assert all(not GRID[c] for c in cells)


@FUZZ
@given(path=anything, time_s=st.one_of(st.none(), st.floats(allow_nan=True)))
def test_grading_never_raises(path, time_s):
    scenario = Scenario(id="f", index=0, grid=GRID, start=(0, 0), goal=(2, 2), optimal=4)
    row = grade(RawResult(0, "f", path=path, time_s=time_s), scenario, Budget(time_s=1.0))
    assert row["success"] in (True, False)
    if row["success"]:
        assert 0 < row["accuracy"] <= 1.0


# --- file-based suites and the MovingAI parsers (issue 23) ---------------------------------------

file_map_sections = st.fixed_dictionaries(
    {
        "source": st.sampled_from(["movingai", "images", "ros", "planning-dataset", "nope"]),
        "files": st.one_of(st.lists(st.text(max_size=8), max_size=3), values),
    },
    optional={
        "scen": st.one_of(st.text(max_size=12), values),
        "per_map": st.one_of(st.integers(-2, 200), values),
        "water": st.one_of(st.sampled_from(["blocked", "free", "wet"]), values),
        "swamp": values,
        "threshold": st.one_of(st.floats(-1, 2), values),
        "occupied_thresh": values,
        "unknown": st.one_of(st.sampled_from(["blocked", "free", "maybe"]), values),
        "downsample": st.one_of(st.integers(-1, 5), values),
        "file": values,
        "split": st.one_of(st.sampled_from(["train", "valid", "test", "x"]), values),
    },
)
file_suites = st.fixed_dictionaries(
    {"map": file_map_sections},
    optional={
        "count": st.one_of(st.integers(-2, 20), values),
        "moves": st.one_of(st.sampled_from(["4", "octile", "moore", "6"]), values),
        "planners": st.dictionaries(st.text(max_size=6), values, max_size=2),
    },
)


@FUZZ
@given(data=file_suites)
def test_file_suite_schema_raises_only_gridbench_errors(data):
    try:
        parse_suite(data, Path("fuzz.yaml"))
    except GridbenchError as exc:
        assert str(exc).startswith("fuzz.yaml") and "\n" not in str(exc)


def _map_text(header: list[bytes], rows: list[bytes]) -> bytes:
    return b"\n".join([*header, *rows]) + b"\n"


map_headers = st.lists(
    st.one_of(
        st.sampled_from([b"type octile", b"height 3", b"width 4", b"map", b"height 99999999999"]),
        st.binary(max_size=20),
    ),
    min_size=0,
    max_size=5,
)
map_rows = st.lists(
    st.one_of(st.text(".@TSWGO", max_size=6).map(str.encode), st.binary(max_size=8)),
    max_size=5,
)


@FUZZ
@given(header=map_headers, rows=map_rows, tail=st.binary(max_size=40))
def test_map_parser_raises_only_gridbench_errors(header, rows, tail):
    from gridbench.maps.movingai import parse_map

    data = _map_text(header, rows) + tail
    try:
        parsed = parse_map(data, "fuzz.map")
    except GridbenchError as exc:
        message = str(exc)
        assert message.startswith("fuzz.map") and "\n" not in message and len(message) < 400
        return
    assert parsed.terrain.ndim == 2 and parsed.terrain.size >= 1


scen_fields = st.one_of(
    st.integers(-3, 12).map(str),
    st.sampled_from(["m.map", "", "1e3", "nan", "inf", "-0", "9" * 30]),
    st.text(max_size=6),
)
scen_lines = st.lists(st.lists(scen_fields, min_size=0, max_size=10), max_size=4)


@FUZZ
@given(
    first=st.sampled_from(["version 1", "version 1.0", "version 2", "", "versio 1"]),
    lines=scen_lines,
    sep=st.sampled_from(["\t", " "]),
    tail=st.binary(max_size=30),
)
def test_scen_parser_raises_only_gridbench_errors(first, lines, sep, tail):
    from gridbench.maps.movingai import parse_scen

    data = "\n".join([first, *(sep.join(fields) for fields in lines)]).encode() + tail
    try:
        entries = parse_scen(data, "fuzz.scen")
    except GridbenchError as exc:
        message = str(exc)
        assert message.startswith("fuzz.scen") and "\n" not in message and len(message) < 400
        return
    for e in entries:
        assert e.width >= 1 and e.height >= 1 and e.optimal >= 0


@FUZZ
@given(
    data=st.one_of(
        st.binary(max_size=64),
        st.sampled_from(
            [b"\x89PNG\r\n\x1a\n", b"\xff\xd8", b"P5", b"P1", b"BM", b"II*\x00", b"MM\x00*"]
        ).flatmap(lambda head: st.binary(max_size=64).map(lambda rest: head + rest)),
    )
)
def test_image_header_reader_raises_only_gridbench_errors(data):
    from gridbench.maps.image import check_header, image_header

    try:
        header = image_header(data)
        check_header(header)
    except GridbenchError as exc:
        assert "\n" not in str(exc)
        return
    assert header.width >= 1 and header.height >= 1
