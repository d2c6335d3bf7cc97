"""Suite loading: valid suites load, bad ones fail with one line naming the file and field."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import ROOT, run_cli, write_suite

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
        if suite.source != "generator":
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
