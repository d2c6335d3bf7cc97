"""Suites whose maps come from files: MovingAI maps (.scen or sampled), images, ROS map YAMLs."""

from __future__ import annotations

import os
import sqlite3
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import ROOT, SHARED_MOVINGAI, cli_env, run_cli, write_suite
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gridbench.errors import GridbenchError
from gridbench.maps.files import MAPS_ENV
from gridbench.maps.image import write_image, write_ros_map
from gridbench.maps.movingai import read_map, read_scen, write_map
from gridbench.oracle import shortest_path_length
from gridbench.scenarios import SKIP_BLOCKED, SKIP_DISTANCE, SKIP_UNREACHABLE, scenario_id
from gridbench.suite import SuiteError, find_suites, load_suite, parse_suite

needs_data = pytest.mark.skipif(
    not SHARED_MOVINGAI.is_dir(), reason=f"MovingAI test maps not found at {SHARED_MOVINGAI}"
)

SCEN_SUITE = """
name: mai
map:
  source: movingai
  files: [{files}]
  scen: "{{stem}}-even-10.scen"
{map_extra}
budget: {{time_s: 5.0}}
"""


@pytest.fixture(autouse=True)
def _no_env_maps(monkeypatch):
    monkeypatch.delenv(MAPS_ENV, raising=False)


def scen_suite(
    tmp_path: Path, files: str = "'*.map'", extra: str = "", map_extra: str = ""
) -> Path:
    text = SCEN_SUITE.format(files=files, map_extra=map_extra) + extra
    return write_suite(tmp_path / "mai.yaml", text)


# --- MovingAI with .scen files -------------------------------------------------------------------


@needs_data
def test_scen_suite_scenarios_are_the_scen_lines(tmp_path):
    suite = load_suite(scen_suite(tmp_path), maps_dirs=[SHARED_MOVINGAI])
    assert suite.source == "movingai" and suite.generator is None
    scenarios = suite.scenarios()
    assert suite.count == len(scenarios) == 2630
    report = suite.scenario_report()
    assert (report.maps, report.lines, report.used) == (10, 2630, 2630)
    assert sum(report.skipped.values()) == 0
    assert "2630 used, 0 skipped" in report.describe()
    assert [s.index for s in scenarios] == list(range(len(scenarios)))
    by_name = {m.path.name: m for m in suite.map_files()}
    berlin = read_scen(SHARED_MOVINGAI / "Berlin_1_256-even-10.scen")
    first = scenarios[0]  # "*.map" sorts Berlin_1_256.map first
    assert first.origin == "Berlin_1_256-even-10.scen:2"
    assert (first.start, first.goal) == (berlin[0].start, berlin[0].goal)
    assert first.octile_optimal == berlin[0].optimal
    for s in scenarios[::37]:
        assert s.id == scenario_id(s.grid, s.start, s.goal)
        assert s.optimal == shortest_path_length(s.grid, s.start, s.goal)
        assert s.optimal >= s.octile_optimal - 1e-9  # 4-connected is never shorter
    np.testing.assert_array_equal(
        by_name["den312d.map"].grid, read_map(SHARED_MOVINGAI / "den312d.map")
    )


@needs_data
def test_per_map_cap_and_distance_filter(tmp_path):
    capped = load_suite(scen_suite(tmp_path, map_extra="  per_map: 5"), [SHARED_MOVINGAI])
    assert capped.count == 50
    assert capped.scenario_report().lines == 50
    far = load_suite(
        scen_suite(tmp_path, "empty-16-16.map", "scenario: {min_distance: 10}\n"),
        [SHARED_MOVINGAI],
    )
    report = far.scenario_report()
    assert all(s.optimal >= 10 for s in far.scenarios())
    assert report.used + report.skipped[SKIP_DISTANCE] == report.lines == 128


@needs_data
def test_run_with_astar_is_exact_on_every_scenario(tmp_path):
    """gridbench run on a MovingAI suite: A* completes with accuracy 1.0 against the BFS oracle."""
    db = tmp_path / "r.sqlite"
    suite = scen_suite(tmp_path)
    proc = run_cli(
        "run", str(suite), "--maps-dir", str(SHARED_MOVINGAI), "--planners", "astar",
        "--db", str(db), "--no-progress", "--workers", "2",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "2630 scenarios" in proc.stdout and "0 skipped" in proc.stdout
    with sqlite3.connect(db) as conn:
        rows = conn.execute("SELECT success, accuracy, optimal FROM results").fetchall()
    assert len(rows) == 2630
    assert all(success == 1 and accuracy == 1.0 for success, accuracy, _ in rows)


@needs_data
def test_show_draws_a_scenario_with_its_path(tmp_path):
    png = tmp_path / "berlin.png"
    suite = scen_suite(tmp_path, "Berlin_1_256.map")
    proc = run_cli(
        "show", str(suite), "--maps-dir", str(SHARED_MOVINGAI), "--png", str(png),
        "--planner", "astar", "--scenario", "3",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Berlin_1_256-even-10.scen:5" in proc.stdout and "octile" in proc.stdout
    image = cv2.imread(str(png))
    assert image is not None and min(image.shape[:2]) >= 500
    # The path line is drawn in blue (BGR: blue channel high, red low) somewhere.
    assert ((image[:, :, 0] > 180) & (image[:, :, 2] < 120)).any()
    bad = run_cli("show", str(suite), "--maps-dir", str(SHARED_MOVINGAI), "--scenario", "99999")
    assert bad.returncode == 2 and "--scenario" in bad.stderr


# --- where map files are found -------------------------------------------------------------------


def small_map(folder: Path, name: str = "m.map", water: bool = False) -> Path:
    grid = np.zeros((4, 6), dtype=bool)
    grid[:, 3] = True
    grid[0, 3] = False  # one gap in the wall at the top
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    write_map(path, grid)
    if water:
        text = path.read_text().splitlines()
        text[4] = text[4][:3] + "W" + text[4][4:]  # the gap becomes water
        path.write_text("\n".join(text) + "\n")
    return path


def test_relative_paths_suite_folder_then_maps_dirs_then_env(tmp_path, monkeypatch):
    small_map(tmp_path / "a")
    suite_path = write_suite(
        tmp_path / "s.yaml", "count: 4\nmap: {source: movingai, files: [m.map]}\n"
    )
    with pytest.raises(SuiteError) as info:
        load_suite(suite_path).scenarios()
    message = str(info.value)
    assert message.startswith(str(suite_path)) and "'m.map' not found" in message
    assert "--maps-dir" in message and "\n" not in message
    # --maps-dir
    assert load_suite(suite_path, maps_dirs=[tmp_path / "a"]).count == 4
    # $GRIDBENCH_MAPS (a list)
    monkeypatch.setenv(MAPS_ENV, os.pathsep.join([str(tmp_path / "none"), str(tmp_path / "a")]))
    env_suite = load_suite(suite_path)
    assert [m.path for m in env_suite.map_files()] == [tmp_path / "a" / "m.map"]
    # The suite's folder comes first, then --maps-dir, then the environment.
    small_map(tmp_path / "b")
    write_map(tmp_path / "m.map", np.zeros((2, 2), dtype=bool))
    first = load_suite(suite_path, maps_dirs=[tmp_path / "b"])
    assert first.map_files()[0].path == tmp_path / "m.map"
    (tmp_path / "m.map").unlink()
    assert load_suite(suite_path, [tmp_path / "b"]).map_files()[0].path == tmp_path / "b" / "m.map"


def test_globs_folders_and_duplicates(tmp_path):
    for name in ("x1.map", "x2.map", "y.map"):
        small_map(tmp_path / "maps", name)
    text = "count: 6\nmap: {source: movingai, files: [maps/x*.map, maps/, maps/x1.map]}\n"
    suite = load_suite(write_suite(tmp_path / "s.yaml", text))
    assert [m.path.name for m in suite.map_files()] == ["x1.map", "x2.map", "y.map"]
    # Sampled: scenario i on map i mod 3.
    assert [s.origin.split(" ")[0] for s in suite.scenarios()[:4]] == [
        "maps/x1.map", "maps/x2.map", "maps/y.map", "maps/x1.map",
    ]  # fmt: skip


def test_sampled_movingai_suite_is_deterministic_and_honours_distances(tmp_path):
    small_map(tmp_path)
    text = (
        "seed: 4\ncount: 30\nmap: {source: movingai, files: [m.map]}\nscenario: {min_distance: 5}\n"
    )
    path = write_suite(tmp_path / "s.yaml", text)
    a, b = load_suite(path).scenarios(), load_suite(path).scenarios()
    assert [s.id for s in a] == [s.id for s in b] and len(a) == 30
    assert all(s.optimal >= 5 and s.octile_optimal is None for s in a)
    assert all(s.optimal == shortest_path_length(s.grid, s.start, s.goal) for s in a)
    other = load_suite(path).with_seed(5)
    assert [s.id for s in other.scenarios()] != [s.id for s in a]
    assert other.hash != load_suite(path).hash


def test_water_pairs_are_skipped_and_counted(tmp_path):
    small_map(tmp_path, water=True)
    # Lines: across the water gap; onto the water cell; on one side; start == goal.
    (tmp_path / "m.scen").write_text(
        "version 1\n"
        "0\tm.map\t6\t4\t0\t3\t5\t3\t9\n"
        "0\tm.map\t6\t4\t0\t0\t3\t0\t3\n"
        "0\tm.map\t6\t4\t0\t0\t2\t3\t5\n"
        "0\tm.map\t6\t4\t1\t1\t1\t1\t0\n"
    )
    text = "map: {source: movingai, files: [m.map], scen: '{stem}.scen'}\n"
    suite = load_suite(write_suite(tmp_path / "s.yaml", text))
    report = suite.scenario_report()
    assert report.skipped == {SKIP_UNREACHABLE: 1, SKIP_BLOCKED: 1}
    assert [s.origin for s in suite.scenarios()] == ["m.scen:4", "m.scen:5"]
    assert suite.scenarios()[1].optimal == 0
    assert "2 skipped" in report.describe() and "not 4-connected reachable" in report.describe()
    wet_text = text.replace("files:", "water: free, files:")
    wet = load_suite(write_suite(tmp_path / "w.yaml", wet_text))
    assert wet.count == 4 and sum(wet.scenario_report().skipped.values()) == 0
    assert wet.scenarios()[0].optimal == 11  # through the water gap at the top


def test_scen_that_does_not_fit_its_map(tmp_path):
    small_map(tmp_path)
    (tmp_path / "m.scen").write_text("version 1\n0\tm.map\t5\t4\t0\t0\t1\t1\t2\n")
    text = "map: {source: movingai, files: [m.map], scen: '{stem}.scen'}\n"
    with pytest.raises(SuiteError, match=r"m.scen:2: map size 5x4 .* does not match m.map"):
        load_suite(write_suite(tmp_path / "s.yaml", text)).scenarios()
    (tmp_path / "m.scen").write_text("version 1\n0\tother.map\t6\t4\t0\t0\t1\t1\t2\n")
    with pytest.raises(SuiteError, match=r"m.scen:2: names map 'other.map'"):
        load_suite(write_suite(tmp_path / "s.yaml", text)).scenarios()
    (tmp_path / "m.scen").unlink()
    with pytest.raises(SuiteError, match=r"scenario file 'm.scen' for m.map not found"):
        load_suite(write_suite(tmp_path / "s.yaml", text)).scenarios()


# --- images and ROS maps -------------------------------------------------------------------------


def test_image_folder_suite(tmp_path):
    rng = np.random.default_rng(0)
    grids = [rng.random((20, 30)) < 0.2 for _ in range(3)]
    (tmp_path / "plans").mkdir()
    for i, grid in enumerate(grids):
        write_image(tmp_path / "plans" / f"p{i}.png", np.repeat(np.repeat(grid, 2, 0), 2, 1))
    (tmp_path / "plans" / "notes.txt").write_text("not an image")
    text = """
    count: 12
    map: {source: images, files: [plans/], downsample: 2, threshold: 0.5}
    scenario: {min_distance: 3}
    """
    suite = load_suite(write_suite(tmp_path / "s.yaml", text))
    assert suite.source == "images" and suite.count == 12
    maps = suite.map_files()
    assert [m.path.name for m in maps] == ["p0.png", "p1.png", "p2.png"]
    for m, grid in zip(maps, grids, strict=True):
        assert m.grid.tolist() == grid.tolist()
    assert all(s.optimal >= 3 for s in suite.scenarios())


def test_ros_suite(tmp_path):
    grid = np.zeros((10, 12), dtype=bool)
    grid[5, 1:] = True
    write_ros_map(tmp_path / "office.yaml", grid, resolution=0.1)
    text = "count: 5\nmap: {source: ros, files: [office.yaml], unknown: free}\n"
    suite = load_suite(write_suite(tmp_path / "s.yaml", text))
    assert suite.map_files()[0].grid.tolist() == grid.tolist()
    assert len(suite.scenarios()) == 5
    # The hash covers the image too: a changed PGM is a different suite.
    before = suite.hash
    grid[2, 2] = True
    write_ros_map(tmp_path / "office.yaml", grid, resolution=0.1)
    assert load_suite(tmp_path / "s.yaml").hash != before


def test_image_suite_show_png(tmp_path):
    write_image(tmp_path / "a.png", np.zeros((40, 60), dtype=bool))
    suite = write_suite(tmp_path / "s.yaml", "count: 3\nmap: {source: images, files: [a.png]}\n")
    png = tmp_path / "out.png"
    proc = run_cli("show", str(suite), "--png", str(png), "--planner", "bfs")
    assert proc.returncode == 0, proc.stderr
    assert "images [a.png]" in proc.stdout and png.exists()


def test_shipped_image_suite_reads_its_floor_plan():
    suite = load_suite(ROOT / "suites" / "images" / "floorplan.yaml")
    (floor,) = suite.map_files()
    assert floor.grid.shape == (48, 64)
    assert floor.grid[0].all() and floor.grid[:, 0].all()  # the gray (unknown) margin is blocked
    scenarios = suite.scenarios()
    assert len(scenarios) == suite.count == 100 and all(s.optimal >= 20 for s in scenarios)


# --- validation: one line naming file and field --------------------------------------------------

BAD = [
    ("unknown source", "map: {source: movingia, files: [a.map]}", "did you mean 'movingai'"),
    ("no files", "map: {source: movingai}", "missing key 'map.files'"),
    ("empty files", "map: {source: movingai, files: []}", "map.files must not be empty"),
    ("files type", "map: {source: movingai, files: [3]}", "map.files[0] must be a string"),
    ("unknown key", "map: {source: movingai, files: [a], wter: free}", "did you mean 'water'"),
    ("bad water", "map: {source: movingai, files: [a], water: wet}", "map.water must be one of"),
    ("scen on images", "map: {source: images, files: [a], scen: x}", "unknown key 'scen'"),
    (
        "count with scen",
        "count: 5\nmap: {source: movingai, files: [a], scen: x}",
        "count: a suite with .scen files",
    ),
    ("per_map alone", "map: {source: movingai, files: [a], per_map: 3}", "map.per_map only"),
    ("downsample", "map: {source: images, files: [a], downsample: 0}", "map.downsample"),
    (
        "threshold twice",
        "map: {source: images, files: [a], threshold: 0.5, free_thresh: 0.2}",
        "map.threshold",
    ),
    ("threshold range", "map: {source: images, files: [a], threshold: 2}", "map.threshold"),
    ("negate", "map: {source: images, files: [a], negate: 5}", "map.negate"),
    ("unknown policy", "map: {source: ros, files: [a], unknown: maybe}", "map.unknown"),
    ("generator mixed", "map: {source: movingai, files: [a], generator: random}", "'generator'"),
    ("no source", "map: {files: [a]}", "missing key 'map.generator'"),
]


@pytest.mark.parametrize("label,text,needle", BAD, ids=[b[0] for b in BAD])
def test_bad_file_source_is_one_line_naming_file_and_field(tmp_path, label, text, needle):
    path = write_suite(tmp_path / "bad.yaml", text + "\n")
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    message = str(info.value)
    assert message.startswith(str(path)) and needle in message and "\n" not in message


def test_generator_suites_keep_their_attributes_and_hashes():
    suite = load_suite(ROOT / "suites" / "random_8x8.yaml")
    assert suite.source == "generator" and suite.maps is None and suite.scenario_report() is None
    assert (suite.generator, suite.height, suite.width) == ("random", 8, 8)
    # Hashes from before file sources existed: results stored then still match.
    expected = {"random_8x8": "a26da7e3f2fa60a4", "random_5x5": "9668680b58727fc9"}
    for name, value in expected.items():
        assert load_suite(ROOT / "suites" / f"{name}.yaml").hash == value
    explicit = replace(suite)
    assert explicit.hash == suite.hash


# --- the shipped MovingAI suites -----------------------------------------------------------------

SHIPPED = sorted((ROOT / "suites" / "movingai").glob("*.yaml"))


def test_shipped_movingai_suites_parse_and_are_listed():
    assert {p.stem for p in SHIPPED} >= {
        "empty", "random", "maze", "room", "warehouse", "city", "game", "sample10",
    }  # fmt: skip
    names = 0
    for path in SHIPPED:
        suite = load_suite(path)
        assert suite.source == "movingai" and suite.maps.scen
        names += len(suite.maps.files)
    assert names >= 33 + 10  # the 33 MAPF maps and the sample
    assert set(find_suites(ROOT / "suites")) >= set(SHIPPED)
    proc = run_cli("suites", env=cli_env())
    assert proc.returncode == 0 and "mapf_city" in proc.stdout


def test_shipped_suite_without_maps_says_where_to_point(tmp_path):
    proc = run_cli("show", str(ROOT / "suites" / "movingai" / "city.yaml"))
    assert proc.returncode == 2
    assert "Berlin_1_256.map" in proc.stderr and "--maps-dir" in proc.stderr


@needs_data
def test_sample10_suite_runs_on_the_shared_maps():
    suite = load_suite(ROOT / "suites" / "movingai" / "sample10.yaml", [SHARED_MOVINGAI])
    assert suite.count == 2630 and len(suite.map_files()) == 10


@needs_data
def test_movingai_suite_by_name_finds_its_maps_in_a_maps_dir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    by_path = load_suite(ROOT / "suites" / "movingai" / "sample10.yaml", [SHARED_MOVINGAI])
    by_name = load_suite("movingai/sample10", maps_dirs=[SHARED_MOVINGAI])
    assert by_name.hash == by_path.hash and by_name.count == 2630
    monkeypatch.setenv(MAPS_ENV, str(SHARED_MOVINGAI))
    assert load_suite("movingai/sample10").hash == by_path.hash
    proc = run_cli("show", "movingai/sample10", "--maps-dir", str(SHARED_MOVINGAI), cwd=tmp_path)
    assert proc.returncode == 0 and "scenarios:   2630" in proc.stdout, proc.stderr


@needs_data
@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_suites_find_their_files_in_a_maps_dir(tmp_path, path):
    """Each shipped suite on the maps of the shared data it lists, with the even-10 .scen files
    standing in for its even-1 ones (the MAPF set has both; the shared copy only even-10)."""
    suite = load_suite(path)
    present = [f for f in suite.maps.files if (SHARED_MOVINGAI / f).exists()]
    if not present:
        pytest.skip(f"none of the maps of {path.name} are in {SHARED_MOVINGAI}")
    for name in present:
        stem = Path(name).stem
        (tmp_path / name).symlink_to(SHARED_MOVINGAI / name)
        link = tmp_path / suite.maps.scen[0].replace("{stem}", stem)
        if not link.exists():
            link.symlink_to(SHARED_MOVINGAI / f"{stem}-even-10.scen")
    local = replace(suite, map=replace(suite.map, files=tuple(present)))
    local = local.with_maps_dirs([tmp_path])
    scenarios = local.scenarios()
    cap = suite.maps.per_map
    assert 0 < len(scenarios) <= (cap or 10**9) * len(present)
    if local.moves == "4":
        assert all(s.optimal == shortest_path_length(s.grid, s.start, s.goal) for s in scenarios)
    else:  # octile: the published length, checked against gridbench's own search
        from gridbench.oracle import shortest_cost

        for s in scenarios:
            assert abs(s.optimal - shortest_cost(s.grid, s.start, s.goal, local.moves)) <= 1e-4


# --- fuzzing the file-source sections ------------------------------------------------------------

anything = st.none() | st.booleans() | st.integers(-3, 5) | st.floats() | st.text(max_size=8)
file_sections = st.fixed_dictionaries(
    {"source": st.sampled_from(["movingai", "images", "ros", "generator", "x"])},
    optional={
        "files": anything | st.lists(st.text(max_size=12) | anything, max_size=3),
        "scen": anything | st.lists(anything, max_size=2),
        "per_map": anything,
        "water": anything | st.sampled_from(["blocked", "free"]),
        "swamp": anything,
        "threshold": anything,
        "occupied_thresh": anything,
        "free_thresh": anything,
        "negate": anything,
        "unknown": anything | st.sampled_from(["blocked", "free"]),
        "downsample": anything,
    },
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    section=file_sections,
    count=st.none() | st.integers(-1, 5),
    scenario=st.none() | st.fixed_dictionaries({}, optional={"min_distance": anything}),
)
def test_fuzz_file_source_sections_raise_only_suite_errors(
    tmp_path_factory, section, count, scenario
):
    folder = tmp_path_factory.mktemp("fuzz")
    data = {"map": section}
    if count is not None:
        data["count"] = count
    if scenario is not None:
        data["scenario"] = scenario
    try:
        suite = parse_suite(data, folder / "fuzz.yaml")
    except GridbenchError as exc:
        assert str(exc).startswith(str(folder / "fuzz.yaml")) and "\n" not in str(exc)
        return
    try:
        suite.scenarios()
    except GridbenchError as exc:
        assert "\n" not in str(exc)
