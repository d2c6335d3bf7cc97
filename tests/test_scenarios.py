"""Scenarios: start/goal sampling, ids, reproducibility within and across processes."""

from __future__ import annotations

import hashlib
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gridbench.api import Problem
from gridbench.errors import GridbenchError
from gridbench.maps.generators import GENERATORS
from gridbench.oracle import bfs_distances, distances, shortest_cost, shortest_path_length
from gridbench.scenarios import (
    MAX_START_TRIES,
    DistributionSource,
    FixedSource,
    Scenario,
    check_fixed_scenario,
    generate_scenarios,
    sample_start_goal,
    sample_start_goal_batch,
    scenario_id,
    scenarios_digest,
)
from gridbench.suite import load_suite

ROOT = Path(__file__).resolve().parents[1]


def small_grid() -> np.ndarray:
    grid = np.zeros((3, 4), dtype=np.bool_)
    grid[1, 2] = True
    return grid


def test_scenario_id_is_pinned() -> None:
    # A pure function of shape, bits and cells: it must never change between machines or releases.
    assert scenario_id(small_grid(), (0, 0), (2, 3)) == "bff0e75c2a930f92"


def test_scenario_id_ignores_dtype_layout_and_int_types() -> None:
    grid = small_grid()
    expected = scenario_id(grid, (0, 0), (2, 3))
    assert scenario_id(np.asfortranarray(grid.astype(np.uint8)), (0, 0), (2, 3)) == expected
    assert scenario_id(grid, (np.int64(0), np.int32(0)), (2, 3)) == expected


def test_scenario_id_depends_on_every_part() -> None:
    grid = small_grid()
    base = scenario_id(grid, (0, 0), (2, 3))
    assert scenario_id(grid, (0, 0), (2, 1)) != base
    assert scenario_id(grid, (2, 3), (0, 0)) != base
    other = grid.copy()
    other[0, 3] = True
    assert scenario_id(other, (0, 0), (2, 3)) != base
    # The same 12 bits in another shape.
    assert scenario_id(grid.reshape(2, 6), (0, 0), (1, 1)) != scenario_id(grid, (0, 0), (1, 1))


def test_digest_depends_on_order() -> None:
    scenarios = generate_scenarios("random", {}, 8, 8, 3, seed=0)
    assert len(scenarios_digest(scenarios)) == 64
    assert scenarios_digest(scenarios) != scenarios_digest(scenarios[::-1])
    assert scenarios_digest([]) != scenarios_digest(scenarios[:1])


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    size=st.integers(2, 12),
    density=st.floats(0.0, 0.6),
    min_distance=st.integers(1, 6),
    span=st.none() | st.integers(0, 6),
)
def test_sample_start_goal_respects_distances(
    seed: int, size: int, density: float, min_distance: int, span: int | None
) -> None:
    rng = np.random.default_rng(seed)
    grid = GENERATORS["random"](rng, size, size, density=density)
    max_distance = None if span is None else min_distance + span
    pair = sample_start_goal(grid, rng, min_distance, max_distance)
    if pair is None:
        return
    start, goal, optimal = pair
    assert start != goal
    assert not grid[start]
    assert not grid[goal]
    assert optimal == shortest_path_length(grid, start, goal)
    assert optimal >= min_distance
    assert max_distance is None or optimal <= max_distance


def test_sample_start_goal_none_when_impossible() -> None:
    rng = np.random.default_rng(0)
    assert sample_start_goal(np.ones((4, 4), bool), rng) is None
    single = np.ones((4, 4), bool)
    single[1, 1] = False
    assert sample_start_goal(single, rng) is None
    assert sample_start_goal(np.zeros((3, 3), bool), rng, min_distance=5) is None


def test_sample_start_goal_finds_the_only_pair() -> None:
    # Free cells: an isolated cell at (0, 0) and a 2-cell corridor; only the corridor works.
    grid = np.ones((3, 3), bool)
    grid[0, 0] = grid[2, 1] = grid[2, 2] = False
    pairs = {sample_start_goal(grid, np.random.default_rng(s))[:2] for s in range(20)}
    assert pairs == {((2, 1), (2, 2)), ((2, 2), (2, 1))}


def test_sample_start_goal_is_uniform_over_goals() -> None:
    grid = np.zeros((1, 5), bool)
    counts = np.zeros(5, int)
    rng = np.random.default_rng(1)
    for _ in range(4000):
        _, goal, _ = sample_start_goal(grid, rng)
        counts[goal[1]] += 1
    # Each goal has probability 1/5 overall (start uniform, goal uniform among the 4 others).
    assert np.all(np.abs(counts / 4000 - 0.2) < 0.03)


def test_sample_start_goal_validates_distances() -> None:
    rng = np.random.default_rng(0)
    grid = np.zeros((3, 3), bool)
    with pytest.raises(GridbenchError, match="min_distance"):
        sample_start_goal(grid, rng, min_distance=0)
    with pytest.raises(GridbenchError, match="max_distance"):
        sample_start_goal(grid, rng, min_distance=3, max_distance=2)
    assert MAX_START_TRIES >= 1


def test_scalar_sampler_is_the_batched_one_with_integer_picks() -> None:
    # One core: a batched draw whose uniforms pick the same cells as the scalar draw's integers
    # gives the same start, goal and optimum.
    grid = GENERATORS["random"](np.random.default_rng(3), 12, 12, density=0.3)
    start, goal, optimal = sample_start_goal(grid, np.random.default_rng(4), 2, 9)
    free = np.flatnonzero(~grid.ravel())
    dist = bfs_distances(grid, start).ravel()
    matches = np.flatnonzero((dist >= 2) & (dist <= 9))
    s_pick = int(np.searchsorted(free, start[0] * 12 + start[1]))
    g_pick = int(np.searchsorted(matches, goal[0] * 12 + goal[1]))
    uniforms = np.array([(s_pick + 0.5) / free.size, (g_pick + 0.5) / matches.size])

    class Picks:  # the generator the batched sampler reads its uniforms from
        def random(self, shape):
            return np.resize(uniforms, shape)

    batch = sample_start_goal_batch(grid[None], Picks(), 2, 9)  # type: ignore[arg-type]
    assert batch.cells(0)[1:] == (start, goal, optimal)


def test_shipped_draws_are_pinned() -> None:
    """Suite scenarios and training draws never change: results and checkpoints key on them."""
    expected = {
        "random_8x8": "2eab8ff84b4447552774a3ec077ea0365a1921c625f5b700462647883f488641",
        "random_5x5": "fecf17d68b00ab7ad58edef0b75256df1a93c6fc79b0b8f54ad7cf39b0bf78e6",
        "maze_31x31": "1767bd6eb67191abc002d4567bd8482d95be6a931e9db326e0e7e119798faf1c",
        "images/floorplan": "2392b9f27f974813b7e64db0f8d360e7ecb48884ea3d6e3d517813c608692fd4",
    }
    for name, digest in expected.items():
        assert scenarios_digest(load_suite(name).scenarios()) == digest, name
    # The batched sampler: the bit-parallel kernel (8x8) and the general one (32x32).
    for name, digest in (("random_8x8", "f2867180b9f459ec"), ("random_32x32", "9659044849099999")):
        batch = DistributionSource.from_suite(load_suite(name)).draw(300, np.random.default_rng(0))
        h = hashlib.sha256()
        for array in (batch.grids, batch.starts, batch.goals, batch.optimal):
            h.update(np.ascontiguousarray(array).tobytes())
        assert h.hexdigest()[:16] == digest, name


@pytest.mark.parametrize(
    ("generator", "params", "size"),
    [
        ("random", {"density": [0.1, 0.3]}, 8),
        ("empty", {}, 5),
        ("maze", {"loops": 0.1}, 15),
        ("rooms", {"room_size": 4, "doors": 1}, 14),
    ],
)
def test_generated_scenarios_are_valid(generator: str, params: dict, size: int) -> None:
    scenarios = generate_scenarios(generator, params, size, size, 25, seed=11, min_distance=2)
    assert [s.index for s in scenarios] == list(range(25))
    for s in scenarios:
        assert s.grid.shape == (size, size)
        assert s.grid.dtype == np.bool_
        assert s.optimal >= 2
        assert bfs_distances(s.grid, s.goal)[s.start] == s.optimal
        assert s.id == scenario_id(s.grid, s.start, s.goal)
        assert generator in s.origin
        problem = s.problem()
        assert isinstance(problem, Problem)
        assert (problem.start, problem.goal) == (s.start, s.goal)


def test_generation_is_deterministic_and_independent_of_count() -> None:
    a = generate_scenarios("random", {}, 8, 8, 40, seed=5)
    b = generate_scenarios("random", {}, 8, 8, 40, seed=5)
    assert [s.id for s in a] == [s.id for s in b]
    assert a == b
    assert [s.id for s in generate_scenarios("random", {}, 8, 8, 10, seed=5)] == [
        s.id for s in a[:10]
    ]
    other = generate_scenarios("random", {}, 8, 8, 40, seed=6)
    assert scenarios_digest(other) != scenarios_digest(a)


def test_scenario_equality_and_hash_use_the_id() -> None:
    s = generate_scenarios("maze", {}, 9, 9, 1, seed=0)[0]
    twin = Scenario(s.id, s.index, s.grid.copy(), s.start, s.goal, s.optimal, s.origin)
    assert s == twin
    assert hash(s) == hash(twin)
    assert len({s, twin}) == 1
    assert isinstance(s.start[0], int)


def test_distance_bounds_are_honoured() -> None:
    scenarios = generate_scenarios(
        "random", {"density": 0.2}, 16, 16, 30, seed=3, min_distance=8, max_distance=10
    )
    assert all(8 <= s.optimal <= 10 for s in scenarios)


def test_impossible_setting_raises() -> None:
    with pytest.raises(GridbenchError, match=r"empty\(\) on 3x3 cannot produce.*5 <= distance"):
        generate_scenarios("empty", {}, 3, 3, 1, seed=0, min_distance=5, max_map_tries=3)


def test_unknown_generator_and_bad_arguments() -> None:
    with pytest.raises(GridbenchError, match=r"did you mean 'random'.*empty, maze, random, rooms"):
        generate_scenarios("randon", {}, 8, 8, 1, seed=0)
    with pytest.raises(GridbenchError, match="loops"):
        generate_scenarios("maze", {"loops": 2}, 8, 8, 1, seed=0)
    with pytest.raises(GridbenchError, match="seed"):
        generate_scenarios("random", {}, 8, 8, 1, seed=-1)
    with pytest.raises(GridbenchError, match="count"):
        generate_scenarios("random", {}, 8, 8, -1, seed=0)
    assert generate_scenarios("random", {}, 8, 8, 0, seed=0) == []


_SUITE = """
from gridbench.scenarios import generate_scenarios, scenarios_digest
parts = [
    generate_scenarios("random", {"density": [0.1, 0.3]}, 8, 8, 200, seed=2024),
    generate_scenarios("maze", {"loops": 0.1}, 21, 20, 20, seed=7),
    generate_scenarios("rooms", {"room_size": 5, "doors": 2}, 30, 30, 20, seed=7),
]
digest = scenarios_digest([s for part in parts for s in part])
"""


def test_same_seed_gives_byte_identical_scenarios_in_two_processes() -> None:
    outputs = [
        subprocess.run(
            [sys.executable, "-c", _SUITE + "print(digest)"],
            cwd=ROOT,
            capture_output=True,
            check=True,
            timeout=120,
        ).stdout
        for _ in range(2)
    ]
    assert outputs[0] == outputs[1]
    here: dict = {}
    exec(_SUITE, here)
    assert outputs[0].decode().strip() == here["digest"]


# --- movement models ------------------------------------------------------------------------------


@pytest.mark.parametrize("moves", ["octile", "moore"])
def test_scenarios_under_8_connected_models(moves: str) -> None:
    """``optimal`` is the model's optimum (a float), the distance limits are in its cost, the
    problem carries the model; the draws are made as under ``4`` (the same random numbers)."""
    scenarios = generate_scenarios(
        "random",
        {"density": 0.25},
        16,
        16,
        40,
        seed=3,
        min_distance=6,
        max_distance=12,
        moves=moves,
    )
    for s in scenarios:
        assert s.moves == moves and isinstance(s.optimal, float)
        assert s.optimal == pytest.approx(shortest_cost(s.grid, s.start, s.goal, moves))
        assert 6 <= s.optimal <= 12
        assert s.problem().moves == moves
    four = generate_scenarios(
        "random", {"density": 0.25}, 16, 16, 40, seed=3, min_distance=6, max_distance=12
    )
    assert all(s.moves == "4" and isinstance(s.optimal, int) for s in four)
    # The same maps: each scenario's map comes from its own stream, before any pair is drawn.
    assert all((a.grid == b.grid).all() for a, b in zip(scenarios, four, strict=True))
    assert scenarios_digest(scenarios) != scenarios_digest(four)


def test_the_sampler_under_a_model_filters_on_the_models_distances() -> None:
    """The scalar draw under ``moves`` is the ``4`` draw's rule on the model's distances: the
    same start for the same stream, the goal the same pick among the matching cells."""
    grid = GENERATORS["random"](np.random.default_rng(8), 12, 12, density=0.3)
    for moves in ("octile", "moore"):
        start, goal, optimal = sample_start_goal(grid, np.random.default_rng(4), 2, 9, moves)
        rng = np.random.default_rng(4)
        free = np.flatnonzero(~grid.ravel())
        assert start == divmod(int(free[rng.integers(free.size)]), 12)
        dist = distances(grid, start, moves).ravel()
        matches = np.flatnonzero((dist >= 2) & (dist <= 9))
        assert goal == divmod(int(matches[rng.integers(matches.size)]), 12)
        assert optimal == dist[goal[0] * 12 + goal[1]]


@pytest.mark.parametrize("moves", ["4", "octile", "moore"])
@pytest.mark.parametrize("size", [7, 12])  # 7x7 = 49 cells: the bit-parallel kernel for 4
def test_batched_sampler_under_every_model(moves: str, size: int) -> None:
    grids = np.stack(
        [GENERATORS["random"](np.random.default_rng(i), size, size, density=0.3) for i in range(40)]
    )
    batch = sample_start_goal_batch(grids, np.random.default_rng(1), 2, 3 * size, moves)
    assert len(batch) > 30
    assert batch.optimal.dtype == (np.int64 if moves == "4" else np.float64)
    for i in range(len(batch)):
        grid, start, goal, optimal = batch.cells(i)
        assert isinstance(optimal, int if moves == "4" else float)
        assert optimal == pytest.approx(shortest_cost(grid, start, goal, moves))
        assert 2 <= optimal <= 3 * size


def test_distribution_source_of_a_suite_draws_under_its_model(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("moves: moore\nmap: {generator: random, size: 10}\ncount: 3\n")
    source = DistributionSource.from_suite(load_suite(path))
    assert source.moves == "moore" and "moves=moore" in repr(source)
    batch = source.draw(20, np.random.default_rng(0))
    assert batch.optimal.dtype == np.float64
    for i in range(len(batch)):
        grid, start, goal, optimal = batch.cells(i)
        assert optimal == shortest_cost(grid, start, goal, "moore")
    with pytest.raises(GridbenchError, match="not a movement model"):
        DistributionSource(moves="hex")


def test_fixed_sources_take_the_optimum_under_their_model() -> None:
    grid = np.zeros((3, 3), dtype=bool)
    grid[0, 1] = True
    problem = Problem(grid, (0, 0), (2, 2))
    assert check_fixed_scenario(problem)[3] == 4
    assert check_fixed_scenario(problem, moves="moore")[3] == 2.0
    assert check_fixed_scenario(problem, moves="octile")[3] == pytest.approx(2 + math.sqrt(2))
    source = FixedSource([problem], moves="octile")
    assert source.moves == "octile"
    assert source.draw(2, np.random.default_rng(0)).cells(1)[3] == pytest.approx(2 + math.sqrt(2))


def test_scenario_equality_includes_the_model() -> None:
    s = generate_scenarios("maze", {}, 9, 9, 1, seed=0)[0]
    other = Scenario(s.id, s.index, s.grid, s.start, s.goal, s.optimal, s.origin, moves="moore")
    assert s != other and s.problem().moves == "4" and other.problem().moves == "moore"


_CACHED_KERNELS = """
import json
import numpy as np
from gridbench import oracle
from gridbench.scenarios import sampling

rng = np.random.default_rng(0)
flat = rng.random((3, 100)) < 0.2
uniforms = rng.random((3, 4))
for kernel, extra, dtype in (
    (sampling._sample_pairs, (), np.int64),
    (sampling._sample_pairs_model, (2,), np.float64),
):
    out = (np.full(3, -1), np.full(3, -1), np.zeros(3, dtype=dtype))
    kernel(flat, 10, uniforms, 1, sampling._NO_LIMIT, *out, *extra)
oracle._bfs_padded_4(flat[0].reshape(10, 10), 5, -1)
oracle._bfs_padded_moore(flat[0].reshape(10, 10), 5, -1)
kernels = (
    sampling._sample_pairs,
    sampling._sample_pairs_model,
    oracle._bfs_padded_4,
    oracle._bfs_padded_moore,
)
print(json.dumps({
    k.__name__: [sum(k.stats.cache_hits.values()), sum(k.stats.cache_misses.values())]
    for k in kernels
}))
"""


@pytest.mark.slow
def test_the_generated_kernels_load_from_numba_s_cache(tmp_path: Path) -> None:
    """The kernels made from one template (the sampler's, the oracle's padded BFS) keep numba's
    on-disk cache working: compiled in one process, loaded in the next (a template closing over
    a compiled function would miss the cache in every process). Named like module-level
    kernels."""
    import json
    import os

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    runs = [
        json.loads(
            subprocess.run(
                [sys.executable, "-c", _CACHED_KERNELS],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            ).stdout
        )
        for _ in range(2)
    ]
    names = ["_sample_pairs", "_sample_pairs_model", "_bfs_padded_4", "_bfs_padded_moore"]
    assert sorted(runs[0]) == sorted(names)
    # [cache hits, cache misses] of each: compiled (for one signature or more), then loaded.
    assert all(runs[0][name][0] == 0 and runs[0][name][1] >= 1 for name in names), runs[0]
    assert all(runs[1][name][0] >= 1 and runs[1][name][1] == 0 for name in names), runs[1]
