"""Planning datasets (GPPN / Neural A* .npz) as a map source: the reader, the start bands, the
distance check against the oracle, the shipped maze suite, and bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, run_cli, write_suite

from gridbench.maps.files import MAPS_ENV
from gridbench.maps.planning_dataset import (
    SPLITS,
    UNREACHABLE,
    PlanningDatasetError,
    dataset_splits,
    read_planning_dataset,
)
from gridbench.moves import reference_distances
from gridbench.oracle import distances
from gridbench.scenarios.planning import BANDS, draw_start
from gridbench.suite import SuiteError, load_suite

SHARED_PLANNING = ROOT.parent / "shared" / "data" / "planning-datasets"
MAZES = SHARED_PLANNING / "mazes_032_moore_c8.trainval.npz"

needs_data = pytest.mark.skipif(
    not MAZES.is_file(), reason=f"planning dataset not found at {MAZES}"
)


@pytest.fixture(autouse=True)
def _no_env_maps(monkeypatch):
    monkeypatch.delenv(MAPS_ENV, raising=False)


def write_dataset(
    path: Path, per_split: int = 3, splits: int = 3, moves: str = "moore", seed: int = 0
) -> list[tuple[np.ndarray, tuple[int, int]]]:
    """A small dataset in the GPPN layout (12x12 random maps, distances under ``moves``);
    returns the (grid, goal) pairs of every split in order."""
    rng = np.random.default_rng(seed)
    arrays, made = [], []
    for _ in range(splits):
        grids, goals = [], []
        while len(grids) < per_split:
            grid = rng.random((12, 12)) < 0.25
            goal = (int(rng.integers(12)), int(rng.integers(12)))
            if not grid[goal]:
                grids.append(grid)
                goals.append(goal)
        dist = np.stack(
            [reference_distances(g, x, moves) for g, x in zip(grids, goals, strict=True)]
        )
        goal_maps = np.zeros((per_split, 1, 12, 12))
        for i, (r, c) in enumerate(goals):
            goal_maps[i, 0, r, c] = 1.0
        negated = np.where(np.isinf(dist), UNREACHABLE, -dist)[:, None]
        arrays += [
            (~np.stack(grids)).astype(np.float32),
            goal_maps,
            np.zeros((per_split, 8, 1, 12, 12)),
            negated,
        ]
        made += list(zip(grids, goals, strict=True))
    np.savez(path, *arrays)
    return made


def dataset_suite(tmp_path: Path, extra: str = "", split: str = "valid", count: int = 6) -> Path:
    text = (
        f"count: {count}\nmoves: moore\n"
        f"map: {{source: planning-dataset, file: d.npz, split: {split}}}\n{extra}"
    )
    return write_suite(tmp_path / "s.yaml", text)


# --- the shared maze dataset -------------------------------------------------------------------


@needs_data
def test_the_shared_file_holds_train_and_valid():
    assert dataset_splits(MAZES) == ["train", "valid"]
    valid = read_planning_dataset(MAZES, "valid")
    assert len(valid) == 100 and valid.grids.shape == (100, 32, 32)
    assert valid.grids.dtype == np.bool_ and valid.distances.dtype == np.float64
    for i in range(len(valid)):
        goal = valid.goal(i)
        assert not valid.grids[i][goal] and valid.distances[i][goal] == 0.0
        assert np.isinf(valid.distances[i][valid.grids[i]]).all()


@needs_data
def test_moore_optimum_equals_the_dataset_distance_on_every_free_cell_of_every_valid_map():
    valid = read_planning_dataset(MAZES, "valid")
    free_cells = 0
    for i in range(len(valid)):
        ours = distances(valid.grids[i], valid.goal(i), "moore")
        theirs = valid.distances[i]
        free = ~valid.grids[i]
        assert (np.isinf(ours) == np.isinf(theirs)).all(), f"map {i}"
        reached = np.isfinite(ours)
        assert np.array_equal(ours[reached], theirs[reached]), f"map {i}"
        free_cells += int(free.sum())
    assert free_cells > 100 * 32 * 32 // 2


@needs_data
def test_maze_suite_loads_by_name_with_maps_dirs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    suite = load_suite("planning/mazes_032_moore", maps_dirs=[SHARED_PLANNING])
    assert suite.source == "planning-dataset" and suite.moves == "moore"
    assert suite.count == 500 and suite.budget.time_s == 1.0
    valid = read_planning_dataset(MAZES, "valid")
    scenarios = suite.scenarios()
    assert len(scenarios) == 500 and suite.scenario_report().maps == 100
    assert len({s.id for s in scenarios}) == 500  # distinct: results are stored per scenario
    for s in scenarios:
        i = s.index % 100
        assert s.grid.tolist() == valid.grids[i].tolist() and s.goal == valid.goal(i)
        assert s.optimal == valid.distances[i][s.start] and isinstance(s.optimal, float)
        assert s.start != s.goal and s.problem().moves == "moore"
        reached = valid.distances[i][np.isfinite(valid.distances[i])]
        assert s.optimal >= np.percentile(reached, BANDS[0][0])
    # The same through $GRIDBENCH_MAPS, and on the command line with --maps-dir.
    monkeypatch.setenv(MAPS_ENV, str(SHARED_PLANNING))
    by_env = load_suite("planning/mazes_032_moore")
    assert [s.id for s in by_env.scenarios()] == [s.id for s in scenarios]
    assert by_env.hash == suite.hash
    proc = run_cli("show", "planning/mazes_032_moore", "--maps-dir", str(SHARED_PLANNING))
    assert proc.returncode == 0, proc.stderr
    assert "100 maps, 500 scenarios" in proc.stdout and "planning-dataset" in proc.stdout


@needs_data
def test_absent_split_of_the_shared_file_is_one_line_naming_file_and_split(tmp_path):
    with pytest.raises(PlanningDatasetError) as info:
        read_planning_dataset(MAZES, "test")
    message = str(info.value)
    assert str(MAZES) in message and "'test'" in message and "train, valid" in message
    text = "count: 5\nmoves: moore\nmap: {source: planning-dataset, file: %s, split: test}\n"
    suite = write_suite(tmp_path / "s.yaml", text % MAZES)
    proc = run_cli("show", str(suite))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "mazes_032_moore_c8.trainval.npz" in lines[0] and "split 'test'" in lines[0]


@needs_data
def test_octile_suite_on_the_moore_mazes_names_the_map_index(tmp_path):
    suite = load_suite("planning/mazes_032_moore", maps_dirs=[SHARED_PLANNING])
    with pytest.raises(SuiteError, match=r"\(valid\) map 0: .*moves 'octile'"):
        suite.with_moves("octile").scenarios()
    text = "count: 5\nmoves: octile\nmap: {source: planning-dataset, file: %s, split: valid}\n"
    path = write_suite(tmp_path / "s.yaml", text % MAZES)
    proc = run_cli("run", str(path), "--db", str(tmp_path / "r.sqlite"), "--planners", "astar")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "map 0" in lines[0] and "octile" in lines[0]


# --- the start bands ---------------------------------------------------------------------------


def test_starts_come_from_the_three_percentile_bands_uniformly():
    dist = np.arange(101, dtype=np.float64)[None, :]  # distances 0..100 along a corridor
    rng = np.random.default_rng(0)
    picks = np.array([dist[draw_start(dist, (0, 0), rng)] for _ in range(6000)])
    assert picks.min() >= 55 and picks.max() <= 100
    # Each band (16 cells, the ends shared) is picked a third of the time.
    assert abs(np.mean(picks < 70) - 1 / 3 * 15 / 16) < 0.03
    assert abs(np.mean(picks > 85) - 1 / 3 * 15 / 16) < 0.03
    assert abs(np.mean(picks == 100) - 1 / 3 / 16) < 0.01


def test_empty_bands_are_left_out_and_the_goal_is_never_a_start():
    dist = np.array([[0.0, 10.0, np.inf]])  # percentiles 5.5, 7, 8.5, 10: two bands are empty
    rng = np.random.default_rng(1)
    assert {draw_start(dist, (0, 0), rng) for _ in range(50)} == {(0, 1)}
    assert draw_start(np.array([[0.0, np.inf]]), (0, 0), rng) is None


# --- suites on small written datasets ------------------------------------------------------------


def test_scenarios_are_seeded_per_index_and_hash_covers_the_bytes(tmp_path):
    made = write_dataset(tmp_path / "d.npz")
    suite = load_suite(dataset_suite(tmp_path, count=8))
    scenarios = suite.scenarios()
    valid = made[3:6]
    for s in scenarios:
        grid, goal = valid[s.index % 3]
        assert s.grid.tolist() == grid.tolist() and s.goal == goal
        assert s.optimal == reference_distances(grid, goal, "moore")[s.start]
        assert s.origin == f"d.npz valid map {s.index % 3} #{s.index}"
    again = load_suite(dataset_suite(tmp_path, count=8))
    assert [s.id for s in again.scenarios()] == [s.id for s in scenarios]
    assert again.hash == suite.hash
    fewer = load_suite(dataset_suite(tmp_path, count=3))
    assert [s.id for s in fewer.scenarios()] == [s.id for s in scenarios[:3]]
    reseeded = suite.with_seed(5)
    assert [s.id for s in reseeded.scenarios()] != [s.id for s in scenarios]
    assert reseeded.hash != suite.hash
    train = load_suite(dataset_suite(tmp_path, split="train", count=8))
    assert [s.goal for s in train.scenarios()[:3]] == [goal for _, goal in made[:3]]
    write_dataset(tmp_path / "d.npz", seed=1)
    changed = load_suite(dataset_suite(tmp_path, count=8))
    assert changed.hash != suite.hash


def test_a_start_taken_on_the_same_map_is_drawn_again_until_the_bands_run_out(tmp_path):
    write_dataset(tmp_path / "d.npz")
    scenarios = load_suite(dataset_suite(tmp_path, count=60)).scenarios()
    assert len({(s.index % 3, s.start) for s in scenarios}) == 60
    with pytest.raises(SuiteError, match=r"\(valid\) map \d: no new start for scenario \d+"):
        load_suite(dataset_suite(tmp_path, count=600)).scenarios()


def test_nothing_is_read_until_scenarios_or_hash(tmp_path):
    suite = load_suite(dataset_suite(tmp_path))  # d.npz does not exist
    assert suite.describe_maps().startswith("planning-dataset [d.npz]")
    with pytest.raises(SuiteError, match=r"map.file: 'd.npz' not found .*--maps-dir"):
        _ = suite.hash


def test_a_dataset_under_another_model_is_an_error_naming_the_map(tmp_path):
    write_dataset(tmp_path / "d.npz", moves="octile")
    with pytest.raises(SuiteError, match=r"d.npz \(valid\) map 0: .*under moves 'moore'"):
        load_suite(dataset_suite(tmp_path)).scenarios()
    octile = load_suite(dataset_suite(tmp_path)).with_moves("octile")
    assert all(isinstance(s.optimal, float) for s in octile.scenarios())


def test_moves_4_gives_integer_optima(tmp_path):
    write_dataset(tmp_path / "d.npz", moves="4")
    suite = load_suite(dataset_suite(tmp_path)).with_moves("4")
    assert all(type(s.optimal) is int and s.optimal > 0 for s in suite.scenarios())


def _bad_arrays(tmp_path: Path, change) -> Path:
    write_dataset(tmp_path / "d.npz", splits=2)
    with np.load(tmp_path / "d.npz") as data:
        arrays = [data[f"arr_{k}"] for k in range(8)]
    change(arrays)
    np.savez(tmp_path / "d.npz", *arrays)
    return tmp_path / "d.npz"


def _set(arrays, k, index, value):
    arrays[k] = arrays[k].copy()
    arrays[k][index] = value


BAD_ARRAYS = [
    ("map value", lambda a: _set(a, 4, (1, 0, 0), 0.5), "map 1 holds 0.5"),
    ("two goals", lambda a: _set(a, 5, (2, 0, slice(None), slice(None)), 1.0), "map 2 has 144"),
    ("no goal", lambda a: _set(a, 5, (0,), 0.0), "map 0 has 0 goal cells"),
    ("positive distance", lambda a: _set(a, 7, (1, 0, 0, 0), 3.0), "map 1 has distance 3.0"),
    ("goal shape", lambda a: a.__setitem__(5, a[5][:2]), "arr_5 (goal maps) has shape"),
    ("maps shape", lambda a: a.__setitem__(4, a[4][:, :, :, None]), "arr_4 (the valid maps)"),
    ("strings", lambda a: a.__setitem__(7, np.full(a[7].shape, "x")), "holds <U1, not numbers"),
    ("string maps", lambda a: a.__setitem__(4, np.full(a[4].shape, "x")), "arr_4 (the valid"),
]


@pytest.mark.parametrize("label,change,needle", BAD_ARRAYS, ids=[b[0] for b in BAD_ARRAYS])
def test_malformed_arrays_are_one_line_errors(tmp_path, label, change, needle):
    path = _bad_arrays(tmp_path, change)
    with pytest.raises(PlanningDatasetError) as info:
        read_planning_dataset(path, "valid")
    message = str(info.value)
    assert message.startswith(str(path)) and needle in message and "\n" not in message


def test_goal_on_a_blocked_cell_or_away_from_distance_0(tmp_path):
    def blocked_goal(arrays):
        goal = np.argwhere(arrays[5][0, 0] == 1)[0]
        _set(arrays, 4, (0, *goal), 0.0)

    with pytest.raises(PlanningDatasetError, match=r"\(valid\): map 0: the goal .* blocked"):
        read_planning_dataset(_bad_arrays(tmp_path, blocked_goal), "valid")


NOT_DATASETS = [
    ("text", lambda p: p.write_text("not a dataset\n"), "not an .npz (zip) archive"),
    ("npy", lambda p: np.save(p.with_suffix(".npy"), np.zeros(3)), "not an .npz (zip) archive"),
    ("other arrays", lambda p: np.savez(p, maps=np.zeros((2, 4, 4))), "it holds maps"),
    ("three arrays", lambda p: np.savez(p, np.zeros((2, 4, 4)), np.zeros(2), np.zeros(2)), ""),
    ("empty zip", lambda p: np.savez(p), "it holds no arrays"),
]


@pytest.mark.parametrize("label,make,needle", NOT_DATASETS, ids=[n[0] for n in NOT_DATASETS])
def test_a_file_that_is_not_a_dataset_is_one_line_exit_2(tmp_path, label, make, needle):
    path = tmp_path / "d.npz"
    make(path)
    if label == "npy":
        (tmp_path / "d.npy").rename(path)
    with pytest.raises(PlanningDatasetError, match="is not a planning dataset") as info:
        read_planning_dataset(path, "valid")
    assert needle in str(info.value)
    proc = run_cli("show", str(dataset_suite(tmp_path)))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "d.npz" in lines[0] and "is not a planning dataset" in lines[0]


def test_absent_split_and_missing_file(tmp_path):
    write_dataset(tmp_path / "d.npz", splits=2)
    assert dataset_splits(tmp_path / "d.npz") == ["train", "valid"]
    with pytest.raises(PlanningDatasetError, match=r"split 'test' is not in this file"):
        read_planning_dataset(tmp_path / "d.npz", "test")
    with pytest.raises(PlanningDatasetError, match=r"unknown split 'dev'"):
        read_planning_dataset(tmp_path / "d.npz", "dev")
    with pytest.raises(PlanningDatasetError, match=r"planning dataset file not found"):
        read_planning_dataset(tmp_path / "none.npz", "valid")
    assert SPLITS == ("train", "valid", "test")


BAD_SUITES = [
    ("no split", "map: {source: planning-dataset, file: d.npz}", "missing key 'map.split'"),
    ("no file", "map: {source: planning-dataset, split: valid}", "missing key 'map.file'"),
    (
        "bad split",
        "map: {source: planning-dataset, file: d.npz, split: dev}",
        "map.split must be one of train, valid, test, got 'dev'",
    ),
    (
        "files key",
        "map: {source: planning-dataset, files: [d.npz], split: valid}",
        "unknown key 'files' in map for source 'planning-dataset'; did you mean 'file'",
    ),
    (
        "distance limits",
        "map: {source: planning-dataset, file: d.npz, split: valid}\nscenario: {min_distance: 3}",
        "scenario.min_distance: a planning-dataset suite draws its starts",
    ),
    ("file type", "map: {source: planning-dataset, file: [d.npz], split: valid}", "map.file must"),
]


@pytest.mark.parametrize("label,text,needle", BAD_SUITES, ids=[b[0] for b in BAD_SUITES])
def test_bad_suite_sections(tmp_path, label, text, needle):
    with pytest.raises(SuiteError) as info:
        load_suite(write_suite(tmp_path / "s.yaml", text + "\n"))
    assert needle in str(info.value), str(info.value)


def test_a_folder_with_two_datasets_is_an_error(tmp_path):
    (tmp_path / "data").mkdir()
    write_dataset(tmp_path / "data" / "a.npz")
    write_dataset(tmp_path / "data" / "b.npz")
    text = "map: {source: planning-dataset, file: data/, split: valid}\n"
    with pytest.raises(SuiteError, match=r"map.file: 'data/' stands for 2 files"):
        _ = load_suite(write_suite(tmp_path / "s.yaml", text)).hash
