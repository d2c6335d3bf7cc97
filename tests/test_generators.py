"""Map generators: shapes, determinism, densities, perfect mazes, connected rooms, bad params."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gridbench.errors import GridbenchError
from gridbench.maps.generators import (
    GENERATOR_PARAMS,
    GENERATORS,
    describe_params,
    get_generator,
    validate_params,
)
from gridbench.oracle import bfs_distances


def free_edges(grid: np.ndarray) -> int:
    """Number of 4-neighbour pairs of free cells."""
    free = ~grid
    return int((free[1:, :] & free[:-1, :]).sum() + (free[:, 1:] & free[:, :-1]).sum())


def is_connected(grid: np.ndarray) -> bool:
    """True when every free cell reaches every other (vacuously for < 2 free cells)."""
    free = np.argwhere(~grid)
    if len(free) < 2:
        return True
    dist = bfs_distances(grid, tuple(free[0]))
    return bool((dist[~grid] >= 0).all())


def make(name: str, seed: int, height: int, width: int, **params: object) -> np.ndarray:
    return GENERATORS[name](np.random.default_rng(seed), height, width, **params)


@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_shape_dtype_and_determinism(name: str) -> None:
    a = make(name, 7, 13, 20)
    b = make(name, 7, 13, 20)
    assert a.shape == (13, 20)
    assert a.dtype == np.bool_
    assert a.flags.c_contiguous
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", ["random", "maze", "rooms"])
def test_different_seeds_give_different_maps(name: str) -> None:
    assert not np.array_equal(make(name, 1, 32, 32), make(name, 2, 32, 32))


def test_registry_and_params_agree() -> None:
    assert set(GENERATORS) == set(GENERATOR_PARAMS) == {"random", "empty", "maze", "rooms"}
    for name in GENERATORS:
        assert validate_params(name, {}) == describe_params(name)


def test_describe_params_returns_a_copy() -> None:
    describe_params("random")["density"].append(0.9)
    assert GENERATOR_PARAMS["random"]["density"] == [0.1, 0.3]


def test_empty_has_no_obstacles() -> None:
    assert not make("empty", 0, 5, 9).any()


def test_fixed_density_is_respected() -> None:
    grid = make("random", 0, 200, 200, density=0.25)
    # 40 000 Bernoulli(0.25) cells: the standard deviation of the fraction is ~0.002.
    assert abs(grid.mean() - 0.25) < 0.01
    assert not make("random", 0, 50, 50, density=0.0).any()


def test_density_range_draws_p_per_map() -> None:
    rng = np.random.default_rng(3)
    fractions = np.array(
        [GENERATORS["random"](rng, 64, 64, density=[0.1, 0.3]).mean() for _ in range(300)]
    )
    # Each map's fraction lies near its own p in [0.1, 0.3] (4096 cells: sd < 0.008).
    assert fractions.min() > 0.1 - 0.03
    assert fractions.max() < 0.3 + 0.03
    # p ~ U[0.1, 0.3]: mean 0.2, and the spread of a uniform (sd 0.058), not of one p.
    assert abs(fractions.mean() - 0.2) < 0.01
    assert 0.045 < fractions.std() < 0.07
    # Both halves of the range occur.
    assert (fractions < 0.15).any()
    assert (fractions > 0.25).any()


def test_default_density_is_the_papers() -> None:
    fractions = [make("random", s, 32, 32).mean() for s in range(100)]
    assert 0.17 < float(np.mean(fractions)) < 0.23


@settings(max_examples=40, deadline=None)
@given(
    height=st.integers(1, 24),
    width=st.integers(1, 24),
    seed=st.integers(0, 2**32 - 1),
)
def test_maze_without_loops_is_a_tree(height: int, width: int, seed: int) -> None:
    grid = make("maze", seed, height, width)
    cells = int((~grid).sum())
    assert cells >= 1
    assert not grid[0, 0]
    assert free_edges(grid) == cells - 1
    assert is_connected(grid)


def test_maze_odd_size_uses_every_room_and_even_size_blocks_last_line() -> None:
    odd = make("maze", 0, 9, 11)
    assert not odd[::2, ::2].any()
    assert odd[1::2, 1::2].all()
    even = make("maze", 0, 10, 12)
    assert even[-1, :].all()
    assert even[:, -1].all()
    assert not even[:-1:2, :-1:2].any()


@pytest.mark.parametrize("loops", [0.1, 0.5, 1.0])
def test_maze_loops_add_cycles(loops: float) -> None:
    grid = make("maze", 4, 31, 31, loops=loops)
    cells = int((~grid).sum())
    tree = make("maze", 4, 31, 31)
    # Each removed wall between two rooms frees one cell and adds two edges: one more cycle.
    remaining_walls = int(tree[0::2, 1::2].sum() + tree[1::2, 0::2].sum())
    cycles = free_edges(grid) - (cells - 1)
    assert cycles == round(loops * remaining_walls) > 0
    assert is_connected(grid)
    # Wall corners stay blocked, so no 2x2 open squares appear.
    assert grid[1::2, 1::2].all()


@settings(max_examples=40, deadline=None)
@given(
    height=st.integers(1, 40),
    width=st.integers(1, 40),
    room_size=st.integers(1, 10),
    doors=st.integers(1, 3),
    seed=st.integers(0, 2**32 - 1),
)
def test_rooms_are_connected(
    height: int, width: int, room_size: int, doors: int, seed: int
) -> None:
    grid = make("rooms", seed, height, width, room_size=room_size, doors=doors)
    assert (~grid).any()
    assert is_connected(grid)


def test_rooms_layout_and_door_count() -> None:
    grid = make("rooms", 5, 26, 26, room_size=8, doors=2)
    # Walls at lines 8 and 17; three bands of 8 (the last one is 26 - 18 = 8).
    for line in (8, 17):
        assert grid[line, :].sum() == 26 - 3 * 2
        assert grid[:, line].sum() == 26 - 3 * 2
    assert not grid[:8, :8].any()
    # 2 doors in each of the 12 wall segments.
    assert int((~grid[[8, 17], :]).sum() + (~grid[:, [8, 17]]).sum()) == 12 * 2


def test_rooms_doors_clamped_to_short_segments() -> None:
    grid = make("rooms", 0, 5, 5, room_size=2, doors=5)
    assert is_connected(grid)
    assert grid[2, 2]


def test_rooms_larger_than_map_is_one_room() -> None:
    assert not make("rooms", 0, 6, 7, room_size=8).any()


@pytest.mark.parametrize(
    ("name", "params", "fragment"),
    [
        ("random", {"density": 1.0}, "density"),
        ("random", {"density": -0.1}, "density"),
        ("random", {"density": [0.3, 0.1]}, "density"),
        ("random", {"density": [0.1, 0.2, 0.3]}, "density"),
        ("random", {"density": "0.2"}, "density"),
        ("random", {"density": True}, "density"),
        ("random", {"densty": 0.2}, "did you mean 'density'"),
        ("empty", {"density": 0.2}, "'density'"),
        ("maze", {"loops": 1.5}, "loops"),
        ("maze", {"loops": None}, "loops"),
        ("rooms", {"room_size": 0}, "room_size"),
        ("rooms", {"room_size": 2.5}, "room_size"),
        ("rooms", {"doors": 0}, "doors"),
    ],
)
def test_bad_params_raise_one_line_errors(name: str, params: dict, fragment: str) -> None:
    with pytest.raises(GridbenchError) as info:
        GENERATORS[name](np.random.default_rng(0), 8, 8, **params)
    message = str(info.value)
    assert fragment in message
    assert "\n" not in message
    with pytest.raises(GridbenchError):
        validate_params(name, params)


@pytest.mark.parametrize("size", [(0, 5), (5, 0), (2.5, 5)])
def test_bad_size_raises(size: tuple) -> None:
    with pytest.raises(GridbenchError, match=r"height|width"):
        GENERATORS["random"](np.random.default_rng(0), *size)


def test_unknown_generator_suggests_a_name() -> None:
    with pytest.raises(GridbenchError, match=r"did you mean 'maze'.*empty, maze, random, rooms"):
        get_generator("mazes")
    with pytest.raises(GridbenchError, match="did you mean"):
        describe_params("room")
