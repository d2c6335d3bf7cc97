"""GPPC entries as planners (``gridbench.gppc``, issue 37), through ``gridbench run`` with
entries written for these tests (``tests/gppc_entries``, assembled read-only in a temporary
folder): found through ``$GRIDBENCH_GPPC``, built once into a cache with their own build and
gridbench's driver, prepared per map with the preprocessing cached, planned query by query with
crashes, C++ exceptions, memory exhaustion, hangs, garbage on the channel and debug prints each
confined to their query."""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import stat
from pathlib import Path

import numpy as np
import pytest
from conftest import cli_env, run_cli

from gridbench.gppc import expand
from gridbench.maps.movingai import write_map

ENTRIES = Path(__file__).parent / "gppc_entries"
NAMES = (
    "dijkstra",
    "incremental",
    "preprocess",
    "chatty",
    "invalid",
    "segfault",
    "hog",
    "hang",
    "scribble",
    "throws",
    "broken",
)
CORRECT = ("dijkstra", "incremental", "preprocess", "chatty")

needs_compiler = pytest.mark.skipif(
    shutil.which("c++") is None or shutil.which("make") is None,
    reason="needs a C++ compiler and make (.ci/run installs them)",
)


def _assemble(folder: Path) -> Path:
    """Every test entry as a GPPC entry folder (common files plus its own), made read-only."""
    for name in NAMES:
        entry = folder / name
        shutil.copytree(ENTRIES / "common", entry)
        for item in (ENTRIES / name).iterdir():
            shutil.copy(item, entry / item.name)
    for path in sorted(folder.rglob("*"), reverse=True):
        path.chmod(path.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    folder.chmod(folder.stat().st_mode & ~stat.S_IWUSR)
    return folder


def _suite(folder: Path, count: int = 12) -> Path:
    """An octile suite on three MovingAI maps written here (scenario i lies on map i mod 3)."""
    rng = np.random.default_rng(7)
    (folder / "maps").mkdir(parents=True)
    for i, (height, width) in enumerate([(14, 18), (16, 16), (12, 20)]):
        grid = rng.random((height, width)) < 0.2
        grid[height // 2, 2 : width - 3] = True  # a wall to go around
        write_map(folder / "maps" / f"m{i}.map", grid)
    path = folder / "gppc.yaml"
    path.write_text(
        f"name: gppc\nseed: 5\ncount: {count}\nmoves: octile\n"
        "map: {source: movingai, files: [maps/m0.map, maps/m1.map, maps/m2.map]}\n"
        "budget: {time_s: 1.0}\n"
        "planners:\n  gppc:hog: {memory_mb: 300}\n"
    )
    return path


def _env(entries: Path, cache: Path, log: Path | None = None, **extra: str) -> dict[str, str]:
    env = cli_env()
    env.update(GRIDBENCH_GPPC=f"{entries}:{entries / 'no-such-folder'}", GRIDBENCH_CACHE=str(cache))
    if log is not None:
        env["GPPC_TEST_LOG"] = str(log)
    env.update(extra)
    return env


def _results(db: Path, attempt: int = 0) -> dict[str, list[dict]]:
    with sqlite3.connect(db) as conn:
        conn.row_factory = sqlite3.Row
        rows = conn.execute(
            "SELECT r.planner, s.* FROM results s JOIN runs r ON s.run_id = r.id "
            "WHERE r.attempt = ? ORDER BY s.scenario_index",
            (attempt,),
        ).fetchall()
    out: dict[str, list[dict]] = {}
    for row in rows:
        item = dict(row)
        item["info"] = json.loads(item["info"])
        item["path"] = json.loads(item["path"]) if item["path"] else None
        out.setdefault(item["planner"].removeprefix("gppc:"), []).append(item)
    return out


def _drivers_alive(cache: Path) -> list[int]:
    """Processes running an executable built under ``cache``."""
    alive = []
    for proc in Path("/proc").iterdir():
        try:
            exe = os.readlink(proc / "exe")
        except OSError:
            continue
        if exe.startswith(str(cache)):
            alive.append(int(proc.name))
    return alive


# --- no build needed ---------------------------------------------------------------------------


def test_waypoints_expand_to_cells_and_others_pass_through():
    assert expand([]) == []
    assert expand([(2, 3)]) == [(2, 3)]
    assert expand([(0, 0), (0, 3), (3, 0), (3, 0), (1, 0)]) == [
        (0, 0), (0, 1), (0, 2), (0, 3), (1, 2), (2, 1), (3, 0), (2, 0), (1, 0),
    ]  # fmt: skip
    knight = [(0, 0), (1, 2), (1, 3)]  # (0, 0) -> (1, 2) lies on no line: left to the validator
    assert expand(knight) == knight


def test_listing_names_entries_and_builds_nothing(tmp_path):
    entries = _assemble(tmp_path / "entries")
    cache = tmp_path / "cache"
    proc = run_cli("planners", env=_env(entries, cache))
    assert proc.returncode == 0, proc.stderr
    lines = {line.split()[0]: line for line in proc.stdout.splitlines()}
    for name in NAMES:
        assert "built on first use" in lines[f"gppc:{name}"], lines[f"gppc:{name}"]
    assert "building" not in proc.stderr
    assert not (cache / "gppc" / "builds").exists()


def test_the_gppc_flag_finds_entries_too(tmp_path):
    entries = _assemble(tmp_path / "entries")
    env = cli_env()
    env.pop("GRIDBENCH_GPPC", None)
    env["GRIDBENCH_CACHE"] = str(tmp_path / "cache")
    proc = run_cli("planners", "--gppc", str(entries), env=env)
    assert proc.returncode == 0, proc.stderr
    assert all(f"gppc:{name} " in proc.stdout for name in NAMES)
    missing = run_cli("planners", "--gppc", str(tmp_path / "nowhere"), env=env)
    assert (
        missing.returncode == 2
        and "--gppc" in missing.stderr
        and "no such folder" in missing.stderr
    )


def test_not_applicable_off_octile_without_building(tmp_path):
    entries = _assemble(tmp_path / "entries")
    cache = tmp_path / "cache"
    suite = _suite(tmp_path, count=6)
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        *("run", str(suite), "--moves", "4", "--planners", "gppc:dijkstra,gppc:broken"),
        *("--db", str(db), "--no-progress"),
        env=_env(entries, cache),
    )
    assert proc.returncode == 0, proc.stderr
    assert "gppc:dijkstra: does not apply to this suite" in proc.stdout
    results = _results(db)
    for name in ("dijkstra", "broken"):
        assert {r["status"] for r in results[name]} == {"not-applicable"}
        assert "plans under moves 'octile' only" in results[name][0]["reason"]
    assert not (cache / "gppc" / "builds").exists()


def test_without_a_compiler_the_reason_says_so(tmp_path):
    entries = _assemble(tmp_path / "entries")
    suite = _suite(tmp_path, count=3)
    db = tmp_path / "r.sqlite"
    env = _env(entries, tmp_path / "cache", CXX=str(tmp_path / "no-compiler"))
    proc = run_cli(
        "run", str(suite), "--planners", "gppc:dijkstra", "--db", str(db), "--no-progress", env=env
    )
    assert proc.returncode == 0, proc.stderr
    (reason,) = {r["reason"] for r in _results(db)["dijkstra"]}
    assert "no C++ compiler found" in reason, reason


# --- the entries, built and run ----------------------------------------------------------------


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Every test entry through two ``gridbench run`` commands (the second with ``--rerun``)
    sharing one cache, two workers each; yields what they printed and stored."""
    if shutil.which("c++") is None or shutil.which("make") is None:
        pytest.skip("needs a C++ compiler and make (.ci/run installs them)")
    tmp = tmp_path_factory.mktemp("gppc")
    entries = _assemble(tmp / "entries")
    cache, log = tmp / "cache", tmp / "preprocess.log"
    suite = _suite(tmp)
    db = tmp / "r.sqlite"
    planners = ",".join(f"gppc:{n}" for n in NAMES)
    args = ("run", str(suite), "--planners", planners, "--db", str(db), "--no-progress")
    args += ("--workers", "2", "--grace", "0.5")
    env = _env(entries, cache, log)
    first = run_cli(*args, env=env)
    log_after_first = log.read_text() if log.exists() else ""
    second = run_cli(*args, "--rerun", env=env)
    yield {
        "first": first,
        "second": second,
        "db": db,
        "cache": cache,
        "log": (log_after_first, log.read_text() if log.exists() else ""),
        "env": env,
        "tmp": tmp,
    }


@pytest.mark.slow
@needs_compiler
def test_correct_entries_are_ok_and_optimal(runs):
    assert runs["first"].returncode == 0, runs["first"].stderr
    assert "Traceback" not in runs["first"].stderr
    results = _results(runs["db"])
    for name in CORRECT:
        rows = results[name]
        assert len(rows) == 12
        assert {r["status"] for r in rows} == {"ok"}, [r["reason"] for r in rows]
        assert all(abs(r["accuracy"] - 1) < 1e-9 for r in rows), name
        assert all(r["info"]["getpath_ns"] > 0 for r in rows)
        # The planning time is the driver's timing of GetPath, not the pipe round trip.
        assert all(r["time_s"] == r["info"]["getpath_ns"] / 1e9 for r in rows)
        assert all(r["info"]["plan_call_s"] >= r["time_s"] for r in rows)
    # GetPath was called again while it returned false (two waypoints a call).
    assert max(r["info"]["getpath_calls"] for r in results["incremental"]) > 2
    assert {r["info"]["getpath_calls"] for r in results["dijkstra"]} == {1}
    # Preprocessed in the first run (a second worker on a map may find it cached already).
    assert False in {r["info"]["index_cached"] for r in results["dijkstra"]}


@pytest.mark.slow
@needs_compiler
def test_failing_entries_fail_their_queries_and_the_run_goes_on(runs):
    results = _results(runs["db"])
    starts = {r["scenario_id"]: r["path"][0] for r in results["dijkstra"]}  # (row, col)
    even = {sid for sid, (_, col) in starts.items() if col % 2 == 0}
    assert 0 < len(even) < 12

    invalid = results["invalid"]
    assert {r["status"] for r in invalid} == {"invalid-path"}
    assert all("start" in r["reason"] for r in invalid), invalid[0]["reason"]

    for name, status, reason in (
        ("segfault", "error", "the entry's driver was killed by SIGSEGV during GetPath("),
        ("hog", "memory", "std::bad_alloc in GetPath (memory_mb: 300)"),
        ("hang", "timeout", "did not return within 1.5 s"),
        ("scribble", "error", "garbage on the driver's channel during GetPath("),
        ("throws", "error", "gppc:throws: GetPath threw no route table for this start"),
    ):
        for r in results[name]:
            if r["scenario_id"] in even:
                assert r["status"] == status and reason in r["reason"], (name, r["reason"])
            else:  # the next query restarted the driver on its map and went on
                assert r["status"] == "ok" and abs(r["accuracy"] - 1) < 1e-9, (name, r["reason"])

    broken = results["broken"]
    assert {r["status"] for r in broken} == {"error"}
    assert "gppc:broken: build failed: Entry.cpp:7:" in broken[0]["reason"]
    assert "error: expected primary-expression" in broken[0]["reason"]
    first = runs["first"]
    assert "building gppc:broken" in first.stderr
    assert "build failed: Entry.cpp:7:" in first.stderr
    # Every driver died with its query, its worker or its planner.
    assert _drivers_alive(runs["cache"]) == []


@pytest.mark.slow
@needs_compiler
def test_debug_prints_do_not_reach_the_protocol(runs):
    chatty = _results(runs["db"])["chatty"]
    assert {r["status"] for r in chatty} == {"ok"}
    assert "3 OK 1 1 1 1 1" not in runs["first"].stdout


@pytest.mark.slow
@needs_compiler
def test_preprocessing_is_stored_timed_and_cached(runs):
    with sqlite3.connect(runs["db"]) as conn:
        prepared = conn.execute(
            "SELECT r.attempt, p.map_id, p.prepare_s, p.index_bytes, p.status FROM preparations p "
            "JOIN runs r ON p.run_id = r.id WHERE r.planner = 'gppc:preprocess'"
        ).fetchall()
    first = [p for p in prepared if p[0] == 0]
    assert len({p[1] for p in first}) == 3 and {p[4] for p in first} == {""}
    # One int per cell: the component labels PreprocessMap wrote to `filename`.
    assert {p[3] for p in first} == {4 * 14 * 18, 4 * 16 * 16, 4 * 12 * 20}
    assert all(p[2] > 0 for p in prepared)
    log_first, log_second = runs["log"]
    assert len(log_first.splitlines()) == 3  # once per map, though two workers prepared them
    assert all("index_data/test-preprocess-" in line for line in log_first.splitlines())
    assert log_second == log_first  # the second run preprocessed nothing
    results = _results(runs["db"])
    assert sum("preprocess_s" in r["info"] for r in results["preprocess"]) == 3


@pytest.mark.slow
@needs_compiler
def test_second_run_reuses_the_builds_and_the_preprocessing(runs):
    second = runs["second"]
    assert second.returncode == 0, second.stderr
    assert "building gppc:dijkstra" in runs["first"].stderr
    assert "building gppc:dijkstra" not in second.stderr
    assert "building gppc:broken" in second.stderr  # a failed build is tried again
    results = _results(runs["db"], attempt=1)
    for name in CORRECT:
        assert {r["status"] for r in results[name]} == {"ok"}
        assert {r["info"]["index_cached"] for r in results[name]} == {True}


@pytest.mark.slow
@needs_compiler
def test_listing_shows_get_name_once_built(runs):
    proc = run_cli("planners", env=runs["env"])
    lines = {line.split()[0]: line for line in proc.stdout.splitlines()}
    assert "GPPC entry test-dijkstra (" in lines["gppc:dijkstra"]
    assert "build failed: Entry.cpp:7:" in lines["gppc:broken"]


@pytest.mark.slow
@needs_compiler
def test_leaderboard_shows_the_entries(runs):
    out = runs["tmp"] / "board"
    proc = run_cli("leaderboard", "--db", str(runs["db"]), "--out", str(out), env=runs["env"])
    assert proc.returncode == 0, proc.stderr
    board = (out / "README.md").read_text()
    for name in CORRECT:
        assert f"gppc:{name}" in board
