"""Suite loading: valid suites load, bad ones fail with one line naming the file and field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, run_cli, write_suite

from gridbench.errors import GridbenchError
from gridbench.maps.image import write_ros_map
from gridbench.oracle import shortest_cost
from gridbench.suite import SuiteError, find_suites, load_suite, shipped_suites

GOOD = """
name: t
seed: 1
count: 5
map:
  generator: random
  size: 8
  density: 0.2
budget:
  time_s: 0.5
  max_steps: 25
"""


def test_shipped_suites_load_and_draw_their_scenarios():
    paths = find_suites(ROOT / "suites")
    names = {p.stem for p in paths}
    assert {"random_5x5", "random_8x8"} <= names
    for path in paths:
        suite = load_suite(path)
        if suite.map.from_files:
            continue  # their maps are not in the repo: tests/test_suite_sources.py runs them
        scenarios = suite.scenarios()
        assert len(scenarios) == suite.count
        assert all(s.optimal >= suite.min_distance for s in scenarios)
        if suite.max_distance is not None:
            assert all(s.optimal <= suite.max_distance for s in scenarios)


def test_paper_settings():
    s8 = load_suite(ROOT / "suites" / "random_8x8.yaml")
    assert (s8.height, s8.width, s8.budget.max_steps) == (8, 8, 25)
    assert s8.params == {"density": [0.1, 0.3]}
    s5 = load_suite(ROOT / "suites" / "random_5x5.yaml")
    assert (s5.height, s5.width, s5.budget.max_steps) == (5, 5, 15)


def test_hash_depends_on_content_not_location(tmp_path: Path):
    a = load_suite(write_suite(tmp_path / "a.yaml", GOOD))
    b = load_suite(write_suite(tmp_path / "b.yaml", GOOD))
    c = load_suite(write_suite(tmp_path / "c.yaml", GOOD.replace("seed: 1", "seed: 2")))
    assert a.hash == b.hash != c.hash
    assert a.with_seed(2).hash == c.hash


BAD = [
    ("unknown top key", GOOD + "colour: red\n", "unknown key 'colour'"),
    ("unknown map key", GOOD.replace("density: 0.2", "densty: 0.2"), "unknown key 'densty'"),
    ("wrong type", GOOD.replace("count: 5", "count: five"), "count must be an integer"),
    ("density >= 1", GOOD.replace("density: 0.2", "density: 1.0"), "density"),
    ("size 0", GOOD.replace("size: 8", "size: 0"), "map.size"),
    ("bad range", GOOD.replace("density: 0.2", "density: [0.3, 0.1]"), "density"),
    ("negative time", GOOD.replace("time_s: 0.5", "time_s: -1"), "budget.time_s"),
    ("bool as int", GOOD.replace("max_steps: 25", "max_steps: true"), "budget.max_steps"),
    ("unknown generator", GOOD.replace("generator: random", "generator: randm"), "did you mean"),
    ("yaml syntax", "map: [unclosed\n", "YAML syntax error"),
    ("not a mapping", "- 1\n- 2\n", "must be a mapping"),
    ("empty file", "", "empty"),
    ("missing map", "count: 3\n", "missing key 'map'"),
    (
        "impossible distance",
        GOOD + "scenario: {min_distance: 10, max_distance: 5}\n",
        "max_distance",
    ),
    ("bad moves", GOOD + "moves: 6\n", "moves: 6 is not a movement model; use one of 4, octile"),
]


@pytest.mark.parametrize("label,text,needle", BAD, ids=[b[0] for b in BAD])
def test_bad_suite_raises_suite_error_naming_file_and_field(tmp_path, label, text, needle):
    path = write_suite(tmp_path / "bad.yaml", text)
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    message = str(info.value)
    assert message.startswith(str(path))
    assert needle in message
    assert "\n" not in message


@pytest.mark.parametrize(
    "label,text,needle",
    [b for b in BAD if b[0] in {"unknown top key", "wrong type", "density >= 1", "size 0"}],
    ids=["unknown key", "wrong type", "density>=1", "size 0"],
)
def test_bad_suite_on_the_command_line_is_one_line_exit_2(tmp_path, label, text, needle):
    path = write_suite(tmp_path / "bad.yaml", text)
    proc = run_cli("run", str(path), "--db", str(tmp_path / "r.sqlite"))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert str(path) in lines[0] and needle in lines[0]


def test_missing_suite_file(tmp_path):
    proc = run_cli("run", str(tmp_path / "nope.yaml"))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "nope.yaml: suite file not found" in proc.stderr


def test_unreachable_distance_constraint_is_reported(tmp_path):
    text = GOOD.replace("density: 0.2", "density: 0.2") + "scenario: {min_distance: 60}\n"
    suite = load_suite(write_suite(tmp_path / "far.yaml", text))
    with pytest.raises(SuiteError) as info:
        suite.scenarios()
    assert str(info.value).startswith(str(tmp_path / "far.yaml"))


def test_family_configuration_is_overlaid_by_the_members_own(tmp_path):
    text = GOOD + (
        "planners:\n"
        "  'ompl:*': {mode: first, simplify: false}\n"
        "  'ompl:RRT': {simplify: true, range: 2.0}\n"
    )
    suite = load_suite(write_suite(tmp_path / "fam.yaml", text))
    assert suite.config_for("ompl:RRT") == {"mode": "first", "simplify": True, "range": 2.0}
    assert suite.config_for("ompl:PRM") == {"mode": "first", "simplify": False}
    assert suite.config_for("astar") == {}


# --- the shipped suites, by name -----------------------------------------------------------------


def test_shipped_suites_are_named_by_their_path_under_suites():
    files = sorted((ROOT / "suites").rglob("*.yaml"))
    names = shipped_suites()
    assert set(names) == {p.relative_to(ROOT / "suites").with_suffix("").as_posix() for p in files}
    assert {"random_8x8", "movingai/sample10", "images/floorplan"} <= set(names)
    for name, path in names.items():  # the same files, wherever the package data lies
        assert path.read_bytes() == (ROOT / "suites" / f"{name}.yaml").read_bytes()


def test_load_suite_by_name_from_an_empty_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    suite = load_suite("random_5x5")
    assert suite.name == "random_5x5" and suite.hash == "9668680b58727fc9"
    assert load_suite("random_5x5.yaml").hash == suite.hash
    assert load_suite(ROOT / "suites" / "random_5x5.yaml").hash == suite.hash
    assert len(load_suite("images/floorplan").scenarios()) == 100  # its image lies beside it


def test_a_file_wins_over_a_shipped_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write_suite(tmp_path / "random_5x5", GOOD)
    assert load_suite("random_5x5").count == 5


def test_unknown_suite_name_suggests_shipped_names(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SuiteError, match=r"random_8x9: .*did you mean random_8x8"):
        load_suite("random_8x9")
    with pytest.raises(SuiteError, match=r"did you mean movingai/sample10"):
        load_suite("movingai/sampel10")


def test_gridbench_suites_lists_the_shipped_suites_from_any_folder(tmp_path):
    proc = run_cli("suites", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    rows = {line.split()[0]: line for line in proc.stdout.splitlines()[1:]}
    assert {"random_8x8", "random_5x5", "movingai/sample10", "images/floorplan"} <= set(rows)
    assert "2000" in rows["random_8x8"] and "mapf_sample10" in rows["movingai/sample10"]
    listed = run_cli("suites", "--dir", str(ROOT / "suites" / "movingai"), cwd=tmp_path)
    assert listed.returncode == 0 and "movingai/sample10.yaml" in listed.stdout
    assert "random_8x8" not in listed.stdout


def test_show_takes_a_suite_name(tmp_path):
    proc = run_cli("show", "maze_31x31", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "suite:       maze_31x31" in proc.stdout and "scenarios:   300" in proc.stdout


def test_unknown_suite_name_is_one_line_with_did_you_mean_exit_2(tmp_path):
    proc = run_cli("show", "random_8x9", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "random_8x9" in lines[0] and "did you mean random_8x8" in lines[0]


# --- movement models ------------------------------------------------------------------------------


@pytest.mark.parametrize("moves", ["octile", "moore"])
def test_a_suites_moves_reach_its_scenarios(tmp_path: Path, moves: str):
    four = load_suite(write_suite(tmp_path / "four.yaml", GOOD))
    suite = load_suite(write_suite(tmp_path / "m.yaml", f"moves: {moves}\n" + GOOD))
    assert suite.moves == moves and four.moves == "4"
    assert suite.hash != four.hash and four.with_moves(moves).hash == suite.hash
    assert suite.distribution()["moves"] == moves and "moves" not in four.distribution()
    scenarios = suite.scenarios()
    assert len(scenarios) == 5
    for s in scenarios:
        assert s.moves == moves and isinstance(s.optimal, float) and s.optimal >= 1
        assert s.optimal == shortest_cost(s.grid, s.start, s.goal, moves)
    assert all(isinstance(s.optimal, int) and s.moves == "4" for s in four.scenarios())


def test_with_moves_rejects_an_unknown_model(tmp_path: Path):
    suite = load_suite(write_suite(tmp_path / "s.yaml", GOOD))
    with pytest.raises(GridbenchError, match="--moves: 'hex' is not a movement model"):
        suite.with_moves("hex")


def test_sampled_file_suites_draw_under_the_suites_model():
    floorplan = load_suite("images/floorplan")
    octile = floorplan.with_moves("octile")
    four, eight = floorplan.scenarios()[:20], octile.scenarios()[:20]
    for s in eight:
        assert s.moves == "octile" and s.optimal >= floorplan.min_distance
        assert s.optimal == pytest.approx(shortest_cost(s.grid, s.start, s.goal, "octile"))
    assert all(isinstance(s.optimal, int) for s in four)
    assert [s.grid.shape for s in four] == [s.grid.shape for s in eight]


def test_show_prints_the_model_and_the_optimum_under_it(tmp_path):
    proc = run_cli("show", "random_5x5", "--moves", "octile", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "moves:       octile (8-connected, diagonals cost sqrt 2" in proc.stdout
    assert "optimum (octile) min 1, mean" in proc.stdout
    plain = run_cli("show", "random_5x5", "--scenario", "0", cwd=tmp_path)
    assert "moves:       4 (4-connected" in plain.stdout and "optimum (4) " in plain.stdout
    bad = run_cli("show", "random_5x5", "--moves", "6", cwd=tmp_path)
    assert bad.returncode == 2 and bad.stderr.strip() == (
        "gridbench: error: --moves: '6' is not a movement model; use one of 4, octile, moore"
    )


# --- map options that do nothing are errors -------------------------------------------------------

IMAGE_SUITE = "count: 3\nmap: {source: images, files: [m.png], %s}\n"
INERT_IMAGE_OPTIONS = [
    ("threshold", "threshold: 0.5, unknown: free", "one threshold (map.threshold 0.5)"),
    ("default threshold", "unknown: blocked", "one threshold (the default threshold 0.5)"),
    (
        "occupied only",
        "occupied_thresh: 0.6, unknown: free",
        "one threshold (map.occupied_thresh 0.6 and no map.free_thresh)",
    ),
    (
        "equal",
        "occupied_thresh: 0.4, free_thresh: 0.4, unknown: free",
        "one threshold (map.free_thresh = map.occupied_thresh = 0.4)",
    ),
    ("free at 0.5", "free_thresh: 0.5, unknown: free", "one threshold (map.free_thresh = map"),
]


@pytest.mark.parametrize(
    "label,options,needle", INERT_IMAGE_OPTIONS, ids=[o[0] for o in INERT_IMAGE_OPTIONS]
)
def test_unknown_with_one_image_threshold_is_an_error(tmp_path, label, options, needle):
    path = write_suite(tmp_path / "s.yaml", IMAGE_SUITE % options)
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    message = str(info.value)
    assert message.startswith(f"{path}: map.unknown does nothing with {needle}"), message
    assert "map.occupied_thresh and map.free_thresh" in message and "\n" not in message


def test_unknown_with_a_band_of_unknown_pixels_is_accepted(tmp_path):
    for options in ("occupied_thresh: 0.6, free_thresh: 0.2, unknown: free", "threshold: 0.4"):
        suite = load_suite(write_suite(tmp_path / "s.yaml", IMAGE_SUITE % options))
        assert suite.maps is not None and suite.maps.given <= {
            "unknown",
            "threshold",
            "occupied_thresh",
            "free_thresh",
        }
    # The options a suite set do not change its hash (a default spelled out is the default).
    spelled = load_suite(write_suite(tmp_path / "a.yaml", IMAGE_SUITE % "negate: false"))
    implied = load_suite(
        write_suite(tmp_path / "b.yaml", "count: 3\nmap: {source: images, files: [m.png]}\n")
    )
    assert spelled.maps == implied.maps


def test_unknown_on_a_ros_map_with_equal_thresholds_is_an_error(tmp_path):
    grid = np.zeros((4, 5), dtype=bool)
    grid[1, 2] = True
    yaml_path = tmp_path / "office.yaml"
    write_ros_map(yaml_path, grid)
    suite_text = "count: 2\nmap: {source: ros, files: [office.yaml], unknown: free}\n"
    assert len(load_suite(write_suite(tmp_path / "ok.yaml", suite_text)).scenarios()) == 2
    yaml_path.write_text(yaml_path.read_text().replace("0.196", "0.65"))  # free = occupied
    with pytest.raises(SuiteError) as info:
        load_suite(write_suite(tmp_path / "bad.yaml", suite_text)).scenarios()
    message = str(info.value)
    assert f"{yaml_path}: map.unknown does nothing for this map" in message
    assert "\n" not in message
    no_unknown = "count: 2\nmap: {source: ros, files: [office.yaml]}\n"
    assert len(load_suite(write_suite(tmp_path / "plain.yaml", no_unknown)).scenarios()) == 2
