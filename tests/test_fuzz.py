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
