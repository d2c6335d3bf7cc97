"""``gridbench run --config PLANNER=JSON`` and ``--set PLANNER.KEY=VALUE`` (``gridbench/cli.py``):
a planner's settings from the command line, merged over the suite's ``planners:`` section, so
two configs of one planner compare without editing YAML; bad values are one line naming the
option and the value, exit 2."""

from __future__ import annotations

import sqlite3
import subprocess

import pytest
from conftest import one_line_error, write_suite

from gridbench import cli
from gridbench.suite import load_suite

SUITE = """
name: cfg
seed: 2
count: 30
map: {generator: random, size: 8, density: [0.1, 0.3]}
scenario: {max_distance: 25}
budget: {time_s: 1.0, max_steps: 25}
"""


@pytest.fixture
def suite_path(tmp_path):
    return write_suite(tmp_path / "cfg.yaml", SUITE)


def _main(capsys, *args: str) -> tuple[int, str, str]:
    capsys.readouterr()
    try:
        code = cli.main(list(args))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    "option, needles",
    [
        (["--config", "astar={bad"], ["--config astar={bad", "not JSON"]),
        (["--config", "astar=[1, 2]"], ["--config astar=[1, 2]", "JSON object", "list"]),
        (["--config", "astar=3"], ["--config astar=3", "JSON object", "int"]),
        (["--config", 'astar={"w": NaN}'], ['--config astar={"w": NaN}', "NaN"]),
        (["--config", "astr={}"], ["--config astr={}", "'astr'", "did you mean", "'astar'"]),
        (["--config", "astar"], ["--config astar", "PLANNER=JSON"]),
        (["--set", "astar=1"], ["--set astar=1", "PLANNER.KEY=VALUE"]),
        (["--set", "astr.max_expansions=1"], ["--set astr.max_expansions=1", "'astr'"]),
        (["--set", ".max_expansions=1"], ["--set .max_expansions=1", "no planner"]),
    ],
)
def test_bad_config_options_are_one_line_naming_option_and_value(
    capsys, tmp_path, suite_path, option, needles
):
    db = tmp_path / "r.sqlite"
    code, _, err = _main(
        capsys, "run", str(suite_path), "--planners", "astar", "--db", str(db), *option
    )
    one_line_error(subprocess.CompletedProcess([], code, "", err), *needles)
    assert not db.exists()  # refused before the database is opened


def test_config_and_set_merge_over_the_planners_section_in_order(tmp_path):
    path = write_suite(
        tmp_path / "s.yaml", SUITE + "planners:\n  astar: {max_expansions: 7}\n  bfs: {}\n"
    )
    suite = load_suite(path)
    merged = cli._with_planner_settings(
        suite,
        ['astar={"max_expansions": 9, "extra": [1, 2]}', "ompl:*={}"],
        [
            "astar.max_expansions=11",  # after --config: wins
            "astar.flag=true",  # JSON
            "astar.name=octile",  # not JSON: the text
            'astar.quoted="12"',  # a JSON string
            "bfs.none=null",
        ],
    )
    assert merged.config_for("astar") == {
        "max_expansions": 11,
        "extra": [1, 2],
        "flag": True,
        "name": "octile",
        "quoted": "12",
    }
    assert merged.config_for("bfs") == {"none": None}
    assert merged.config_for("ompl:RRT") == {}
    assert suite.config_for("astar") == {"max_expansions": 7}  # the suite itself unchanged
    assert merged.hash == suite.hash


def test_a_copied_suite_with_only_a_planners_section_keeps_its_hash(tmp_path, suite_path):
    """What ``run --help`` says: planner settings are not part of the suite's hash."""
    copy = write_suite(tmp_path / "copy.yaml", SUITE + "planners:\n  astar: {max_expansions: 3}\n")
    assert load_suite(copy).hash == load_suite(suite_path).hash
    other = write_suite(tmp_path / "other.yaml", SUITE.replace("seed: 2", "seed: 4"))
    assert load_suite(other).hash != load_suite(suite_path).hash
    text = cli.build_parser()._subparsers._group_actions[0].choices["run"].format_help()
    flat = " ".join(text.split())
    assert "--config PLANNER=JSON" in flat and "--set PLANNER.KEY=VALUE" in flat
    assert "keeps the suite's hash" in flat
    assert "else taken as a string" in flat


def test_two_configs_of_one_planner_are_two_runs_told_apart(capsys, tmp_path, suite_path):
    db = tmp_path / "r.sqlite"
    base = ["run", str(suite_path), "--planners", "astar", "--db", str(db), "--no-progress"]
    code, out, err = _main(capsys, *base, "--set", "astar.max_expansions=3", "--in-process")
    assert code == 0, err
    assert "no-path" in out  # 3 expansions are too few for some queries
    code, out, err = _main(
        capsys, *base, "--config", 'astar={"max_expansions": 100000}', "--in-process"
    )
    assert code == 0, err
    assert "already in the database" not in out  # a new run, planned
    with sqlite3.connect(db) as conn:
        runs = conn.execute("SELECT planner, planner_config FROM runs ORDER BY id").fetchall()
        results = conn.execute(
            "SELECT run_id, SUM(success) FROM results GROUP BY run_id ORDER BY run_id"
        ).fetchall()
    assert [r[0] for r in runs] == ["astar", "astar"]
    assert [r[1].replace(" ", "") for r in runs] == [
        '{"max_expansions":3}',
        '{"max_expansions":100000}',
    ]
    assert results[0][1] < results[1][1] == 30

    # The same config again: its run is found, nothing planned.
    code, out, err = _main(capsys, *base, "--set", "astar.max_expansions=3", "--in-process")
    assert code == 0, err
    assert "astar: 30 results already in the database, 0 new" in out

    pytest.importorskip("pandas")
    board = tmp_path / "board"
    code, out, err = _main(capsys, "leaderboard", "--db", str(db), "--out", str(board))
    assert code == 0, err
    text = (board / "README.md").read_text()
    assert 'astar {"max\\_expansions": 3}' in text
    assert 'astar {"max\\_expansions": 100000}' in text


def test_run_applies_the_overrides_as_load_suite_does(capsys, tmp_path, suite_path):
    """``run --seed --moves --maps-dir``: the suite stored is ``load_suite``'s with the same
    overrides (one place applies them), and ``suites --dir`` shows ``Suite.listing()``."""
    db = tmp_path / "r.sqlite"
    code, out, err = _main(
        capsys, "run", str(suite_path), "--planners", "bfs", "--db", str(db), "--no-progress",
        "--seed", "9", "--moves", "octile", "--maps-dir", str(tmp_path), "--in-process",
    )  # fmt: skip
    assert code == 0, err
    want = load_suite(suite_path, [str(tmp_path)], seed=9, moves="octile")
    with sqlite3.connect(db) as conn:
        stored = conn.execute("SELECT suite_hash, seed, moves FROM runs").fetchall()
    assert stored == [(want.hash, 9, "octile")]
    assert f"hash {want.hash}, seed 9, moves octile" in out

    code, out, err = _main(capsys, "suites", "--dir", str(tmp_path))
    assert code == 0, err
    row = next(line for line in out.splitlines() if line.startswith(str(suite_path)))
    assert row.split()[1:5] == ["cfg", *want.listing()]
