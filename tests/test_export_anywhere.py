"""``gridbench export`` from any folder: the suite as run is stored with its runs
(``runs.suite_content``), so an export made from another folder, after the suite file moved,
changed or was deleted, still has the suite's map parameters and time limit; runs that did not
plan (every result untrained or not applicable) are left out, each with a line. Read back with
the ompl wheel's own ``ompl_benchmark_statistics``."""

from __future__ import annotations

import importlib.util
import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import one_line_error, run_cli, write_suite

from gridbench.export import SUITE_FILE, SUITE_STORED, export
from gridbench.store import RunKey, Store
from gridbench.suite import Suite, load_suite

needs_ompl = pytest.mark.skipif(
    importlib.util.find_spec("ompl") is None,
    reason="ompl is not installed: its ompl_benchmark_statistics reads the logs",
)

SUITE = """
name: small
seed: 3
count: 6
map: {generator: random, size: 9, density: 0.2}
scenario: {max_distance: 30}
budget: {time_s: 0.7, max_steps: 25}
"""


def _statistics() -> list[str]:
    """OMPL's ``ompl_benchmark_statistics``: the script the wheel installs beside this Python,
    else its module."""
    script = Path(sys.executable).parent / "ompl_benchmark_statistics"
    return (
        [str(script)]
        if script.is_file()
        else [sys.executable, "-m", "ompl.ompl_benchmark_statistics"]
    )


def _arena(logs: list[Path], db: Path, cwd: Path) -> sqlite3.Connection:
    proc = subprocess.run(
        [*_statistics(), *map(str, logs), "-d", str(db)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )
    assert proc.returncode == 0, proc.stderr
    conn = sqlite3.connect(cwd / db)
    conn.row_factory = sqlite3.Row
    return conn


def _run_in(folder: Path, *args: str) -> subprocess.CompletedProcess:
    """``gridbench run`` started in ``folder``, with paths relative to it."""
    proc = run_cli("run", *args, "--no-progress", "--in-process", cwd=folder, timeout=240)
    assert proc.returncode == 0, proc.stderr
    return proc


def _export_from(folder: Path, db: str, out: str) -> subprocess.CompletedProcess:
    proc = run_cli("export", "--format", "ompl", "--db", db, "--out", out, cwd=folder)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return proc


@pytest.fixture
def made_elsewhere(tmp_path: Path) -> tuple[Path, Path]:
    """A results database made in ``tmp_path/made`` from a relative suite path, with the
    override ``--seed 5``: astar planned, dqn (no weights for these maps)
    untrained, neural-astar (moore only) not applicable. Returns (that folder, another one)."""
    made, other = tmp_path / "made", tmp_path / "elsewhere"
    made.mkdir()
    other.mkdir()
    write_suite(made / "s.yaml", SUITE)
    proc = _run_in(
        made, "s.yaml", "--planners", "astar,dqn,neural-astar", "--db", "r.sqlite",
        "--seed", "5",
    )  # fmt: skip
    assert "dqn: not trained for this suite" in proc.stdout
    assert "neural-astar: does not apply to this suite" in proc.stdout
    return made, other


@needs_ompl
def test_export_from_another_folder_read_by_ompls_script(made_elsewhere):
    made, other = made_elsewhere
    as_run = load_suite(made / "s.yaml", seed=5)
    with Store(made / "r.sqlite", readonly=True) as store:
        runs = store.runs()
    assert {r["suite_path"] for r in runs} == {str((made / "s.yaml").resolve())}
    assert {r["suite_hash"] for r in runs} == {as_run.hash}

    # The suite file edited after the run (another time limit), then deleted: the stored copy
    # is the suite as run either way.
    (made / "s.yaml").write_text(SUITE.replace("time_s: 0.7", "time_s: 2.5"))
    edited = _export_from(other, "../made/r.sqlite", "edited")
    (made / "s.yaml").unlink()
    proc = _export_from(other, "../made/r.sqlite", "logs")
    for done in (edited, proc):
        assert "suite file not found" not in done.stdout
        assert "small-" in done.stdout and ", 1 runs, 6 results" in done.stdout
        notes = done.stderr.splitlines()
        assert len(notes) == 2, done.stderr
        (dqn,) = [n for n in notes if "(dqn {}" in n]
        (neural,) = [n for n in notes if "(neural-astar {}" in n]
        assert (
            dqn.startswith("gridbench: note: run ") and "left out: all 6 results untrained" in dqn
        )
        assert "no dqn weights" in dqn
        assert "left out: all 6 results not-applicable" in neural and "moore" in neural
    assert [p.read_text() for p in sorted((other / "edited").glob("*.log"))] == [
        p.read_text() for p in sorted((other / "logs").glob("*.log"))
    ]

    logs = sorted((other / "logs").glob("*.log"))
    assert len(logs) == 1
    conn = _arena(logs, Path("arena.db"), other)
    (experiment,) = conn.execute("SELECT * FROM experiments").fetchall()
    assert experiment["timelimit"] == 0.7 == as_run.budget.time_s  # not NULL (nan), not 2.5
    assert experiment["seed"] == "5" and experiment["moves"] == "4"
    assert experiment["suite_hash"] == as_run.hash
    assert experiment["map_generator"] == "random"
    assert (experiment["map_height"], experiment["map_width"]) == (9, 9)
    assert experiment["map_density"] == 0.2
    assert experiment["max_distance"] == 30 and experiment["max_steps"] == 25
    setup = experiment["setup"]
    assert f"suite file: {(made / 's.yaml').resolve()} (suite: the copy stored" in setup
    assert "dqn {} on suite small" in setup and "neural-astar {} on suite small" in setup
    planners = {r[0] for r in conn.execute("SELECT name FROM plannerConfigs")}
    assert planners == {"astar"}  # the runs that did not plan are no planners
    assert conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 6


@needs_ompl
def test_an_old_database_exports_through_the_suite_file(made_elsewhere):
    """A database from before the suite's copy was stored (``suite_content`` empty, the path
    relative to where the run started): the file at the stored path, where it still gives the
    stored hash, relative to the current folder, then to the database's folder."""
    made, other = made_elsewhere
    with sqlite3.connect(made / "r.sqlite") as conn:
        conn.execute("UPDATE runs SET suite_content = '', suite_path = 's.yaml'")
    here = _export_from(made, "r.sqlite", "logs")
    there = _export_from(other, "../made/r.sqlite", "logs")
    for done in (here, there):
        assert "suite file not found" not in done.stdout
    for folder in (made, other):
        conn = _arena(sorted((folder / "logs").glob("*.log")), Path("arena.db"), folder)
        (experiment,) = conn.execute("SELECT * FROM experiments").fetchall()
        assert experiment["timelimit"] == 0.7 and experiment["map_generator"] == "random"
        resolved = (made / "s.yaml").resolve()
        assert (
            f"read from the file at {resolved}; the database holds no copy" in experiment["setup"]
        )
        assert {r[0] for r in conn.execute("SELECT name FROM plannerConfigs")} == {"astar"}

    # The file gone: no map parameters, no time limit (NULL), still the same runs.
    (made / "s.yaml").unlink()
    gone = _export_from(other, "../made/r.sqlite", "gone")
    assert "(suite file not found: no map parameters, time limit)" in gone.stdout
    conn = _arena(sorted((other / "gone").glob("*.log")), Path("gone.db"), other)
    (experiment,) = conn.execute("SELECT * FROM experiments").fetchall()
    assert experiment["timelimit"] is None
    assert "map_generator" not in experiment.keys()
    assert "(suite: not found or changed: map parameters left out)" in experiment["setup"]
    assert {r[0] for r in conn.execute("SELECT name FROM plannerConfigs")} == {"astar"}


def test_a_damaged_stored_copy_is_set_aside_with_a_line(made_elsewhere):
    made, other = made_elsewhere
    with sqlite3.connect(made / "r.sqlite") as conn:
        conn.execute('UPDATE runs SET suite_content = \'{"format": 1, "suite": [not json\'')
    (log,) = export(made / "r.sqlite", other / "logs", note=lambda line: None)
    assert log.suite_found and log.suite_from == SUITE_FILE  # the file is still there
    assert "stored copy is unusable (stored suite content is not JSON" in log.text
    assert "0.69999999999999996 seconds per run" in log.text

    # JSON, but of another suite (its hash is not the run's): set aside too.
    other_suite = load_suite(made / "s.yaml", seed=9)
    with sqlite3.connect(made / "r.sqlite") as conn:
        conn.execute("UPDATE runs SET suite_content = ?", (other_suite.content_text(),))
    (made / "s.yaml").unlink()
    (log,) = export(made / "r.sqlite", other / "gone", note=lambda line: None)
    assert not log.suite_found and log.suite_from == ""
    assert f"stored copy is of hash {other_suite.hash}, not the run's" in log.text
    assert "\nnan seconds per run\n" in log.text

    # Through the command line: the export still succeeds, no traceback.
    proc = _export_from(other, "../made/r.sqlite", "cli")
    assert "(suite file not found: no map parameters, time limit)" in proc.stdout


def _result(index: int, status: str) -> dict:
    return {
        "scenario_id": f"s{index}",
        "scenario_index": index,
        "success": status == "ok",
        "status": status,
        "reason": "no weights for this suite" if status == "untrained" else "",
        "optimal": 4,
        "path_length": 4 if status == "ok" else None,
        "accuracy": 1.0 if status == "ok" else None,
        "time_s": 0.01,
        "expansions": 0,
        "samples": 0,
        "steps": 0,
        "path": None,
        "info": {},
    }


def _store(db: Path, runs: list[tuple[RunKey, list[dict]]]) -> None:
    provenance = {"versions": {"gridbench": "0.1.0"}, "git_commit": "", "machine": {}}
    with Store(db) as store:
        for key, rows in runs:
            run_id = store.open_run(key, provenance, started=1000.0)
            store.add_results(run_id, rows)
            store.finish_run(run_id, at=1010.0)


def test_a_suite_with_only_runs_that_did_not_plan_is_not_exported(tmp_path: Path):
    suite = load_suite(write_suite(tmp_path / "s.yaml", SUITE))
    content = suite.content_text()

    def key(name: str, planner: str, suite_hash: str) -> RunKey:
        return RunKey(name, "s.yaml", suite_hash, planner, {}, 3, 2, suite_content=content)

    db = tmp_path / "r.sqlite"
    _store(
        db,
        [
            (key("small", "astar", suite.hash), [_result(0, "ok"), _result(1, "untrained")]),
            (key("small", "dqn", suite.hash), [_result(0, "untrained"), _result(1, "untrained")]),
            (key("idle", "dqn", "00ff"), [_result(0, "untrained")]),
            (key("idle", "neural-astar", "00ff"), [_result(0, "not-applicable")]),
            (key("small", "bfs", suite.hash), []),  # no results yet: kept, as before
        ],
    )
    notes: list[str] = []
    (log,) = export(db, tmp_path / "logs", note=notes.append)
    assert log.suite == "small" and log.runs == 2 and log.results == 2
    assert log.suite_from == SUITE_STORED
    assert "\n2 planners\n" in log.text and "\nastar\n" in log.text and "\nbfs\n" in log.text
    assert "\ndqn\n" not in log.text
    assert notes == [
        f"run 2 (dqn {{}} on suite small, hash {suite.hash}) left out: all 2 results untrained: "
        "no weights for this suite",
        "run 3 (dqn {} on suite idle, hash 00ff) left out: all 1 results untrained: no weights "
        "for this suite",
        "run 4 (neural-astar {} on suite idle, hash 00ff) left out: all 1 results not-applicable",
        "suite idle (hash 00ff): not exported: none of its 2 runs planned (every result "
        "untrained or not applicable)",
    ]
    assert log.left_out == tuple(notes[:1])

    # Only such runs: nothing to export, one line, no folder made.
    only = tmp_path / "only.sqlite"
    _store(only, [(key("idle", "dqn", "00ff"), [_result(0, "untrained")])])
    proc = run_cli("export", "--format", "ompl", "--db", str(only), "--out", str(tmp_path / "x"))
    one_line_error(proc, str(only), "every run is untrained or not applicable", "nothing to export")
    assert not (tmp_path / "x").exists()


def test_the_stored_copy_is_the_suite_as_run(tmp_path: Path):
    """``content_text`` holds the overrides; ``from_content`` rebuilds the suite without its
    file, with the same hash, budget and planner settings; hashes are unchanged."""
    path = write_suite(tmp_path / "s.yaml", SUITE + "planners: {astar: {w: 1}}\n")
    plain = load_suite(path)
    run = load_suite(path, seed=5, moves="moore").with_planner_config("astar", {"tie": "h"})
    text = run.content_text()
    path.unlink()
    back = Suite.from_content(text)
    assert back.hash == run.hash != plain.hash
    assert (back.seed, back.moves, back.budget, back.name) == (5, "moore", run.budget, "small")
    assert back.planner_config == {"astar": {"w": 1, "tie": "h"}}
    assert back.path == path.resolve()
    assert back.content_text() == text
    assert json.loads(text)["path"] == str(path.resolve())


def test_a_file_source_is_described_not_read(tmp_path: Path):
    """A suite of map files: its copy names the files; rebuilt, its hash is the stored one
    (nothing is read), and an export has the source's properties after the files are gone."""
    (tmp_path / "m.map").write_text(
        "type octile\nheight 4\nwidth 5\nmap\n.....\n.@...\n.....\n...@.\n"
    )
    path = write_suite(
        tmp_path / "files.yaml",
        """
        name: files
        count: 3
        map: {source: movingai, files: [m.map]}
        budget: {time_s: 0.25}
        """,
    )
    suite = load_suite(path)
    text = suite.content_text()
    assert json.loads(text)["hash"] == suite.hash
    (tmp_path / "m.map").unlink()
    path.unlink()
    back = Suite.from_content(text)
    assert back.hash == suite.hash and back.source == "movingai"
    assert back.describe_maps() == suite.describe_maps()

    db = tmp_path / "r.sqlite"
    key = RunKey("files", str(path), suite.hash, "astar", {}, 0, 3, suite_content=text)
    _store(db, [(key, [_result(0, "ok")])])
    (log,) = export(db, tmp_path / "logs")
    assert log.suite_from == SUITE_STORED
    assert "\nmap_source TEXT = movingai\n" in log.text
    # (a TEXT value holds no "; ", which would end a value of a run)
    assert f"\nmaps TEXT = {suite.describe_maps().replace('; ', ';')}\n" in log.text
    assert "\n0.25 seconds per run\n" in log.text


def test_bad_stored_content_is_one_line():
    from gridbench.suite import SuiteError

    for text, needle in (
        ("{", "not JSON"),
        ("[]", "not of format 1"),
        ('{"format": 1}', "no path or hash"),
        ('{"format": 1, "path": "x.yaml", "hash": "h", "suite": null}', "x.yaml: the suite file"),
        (
            '{"format": 1, "path": "x.yaml", "hash": "h", "suite": {"map": {"generator": '
            '"random", "size": 8}}}',
            "gives hash",
        ),
    ):
        with pytest.raises(SuiteError, match=needle) as info:
            Suite.from_content(text)
        assert "\n" not in str(info.value)


def test_the_leaderboard_renders_from_another_folder(made_elsewhere):
    made, other = made_elsewhere
    (made / "s.yaml").unlink()
    proc = run_cli("leaderboard", "--db", "../made/r.sqlite", "--out", "board", cwd=other)
    assert proc.returncode == 0, proc.stderr
    from gridbench.leaderboard.tables import md_escape

    readme = (other / "board" / "README.md").read_text()
    assert f"suite file {md_escape((made / 's.yaml').resolve())} · hash" in readme
