"""The overview's row order (suites won first, issue 39 point 4) and section titles that name
the movement model and the other overrides a run stored (issue 39 point 5)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from test_leaderboard import Spec, _board, write_synthetic_db

from gridbench import leaderboard
from gridbench.leaderboard.html import render_html
from gridbench.leaderboard.model import overview_order
from gridbench.leaderboard.tables import OVERVIEW_NOTE, md_escape, render_markdown

SUITES = ("alpha", "beta", "gamma", "delta", "epsilon")


def _set_moves(db: Path, suite_hash: str, moves: str) -> None:
    """What ``gridbench run --moves`` stores: the run's movement model (``runs.moves``)."""
    with sqlite3.connect(db) as conn:
        conn.execute("UPDATE runs SET moves=? WHERE suite_hash=?", (moves, suite_hash))


def test_suites_won_come_before_mean_rank(tmp_path: Path):
    db = tmp_path / "r.sqlite"
    # astar first on all five suites, of two planners there; bfs ran on one suite only, first
    # of three: by mean rank position alone (rank / ranked) bfs (1/3) sat above astar (1/2).
    for k, suite in enumerate(SUITES):
        planners = {"astar": Spec(success=1.0, time_ms=0.1), "greedy": Spec(success=0.6)}
        write_synthetic_db(db, planners, suite=suite, suite_hash=f"{k:016x}", seed=k)
    write_synthetic_db(
        db,
        {
            "bfs": Spec(success=1.0, time_ms=0.2),
            "dijkstra": Spec(success=0.6, time_ms=0.2),
            "rrt": Spec(success=0.3, time_ms=1.0),
        },
        suite="zeta",
        suite_hash="f" * 16,
        seed=9,
    )
    board = _board(db)
    for s in board.sections:
        assert s.entries[0].planner in ("astar", "bfs") and s.entries[0].rank == 1
    order = overview_order(board)
    assert order == ["astar", "bfs", "dijkstra", "greedy", "rrt"]
    rows = [row[0].text for row in leaderboard.overview_table(board).rows]
    assert rows == order

    # The rule is said under the table, in both pages.
    assert "suites won" in OVERVIEW_NOTE and "mean rank" in OVERVIEW_NOTE
    markdown = render_markdown(board)
    overview = markdown.split("## Overview")[1].split("| planner |")[0]
    assert "Rows in order of suites won" in overview
    page = render_html(board)
    overview = page.split("<h2>Overview</h2>")[1].split("<table")[0]
    assert "Rows in order of suites won" in overview


def test_a_suite_run_under_another_movement_model_names_it(tmp_path: Path):
    db = tmp_path / "r.sqlite"
    planners = {"astar": Spec(success=1.0), "bfs": Spec(success=0.9)}
    write_synthetic_db(db, planners, suite="random_32x32", suite_hash="6159aaaabbbbcccc")
    write_synthetic_db(db, planners, suite="random_32x32", suite_hash="1234aaaabbbbcccc")
    _set_moves(db, "1234aaaabbbbcccc", "octile")
    # Another seed of the octile run, and a suite run only under octile.
    write_synthetic_db(
        db, planners, suite="random_32x32", suite_hash="9999aaaabbbbcccc", suite_seed=5
    )
    _set_moves(db, "9999aaaabbbbcccc", "octile")
    write_synthetic_db(db, planners, suite="maze", suite_hash="77770000")
    _set_moves(db, "77770000", "moore")
    board = _board(db)
    titles = {s.suite_hash: s.title for s in board.sections}
    assert titles == {
        "6159aaaabbbbcccc": "random_32x32 · moves 4 · seed 0",
        "1234aaaabbbbcccc": "random_32x32 · moves octile · seed 0",
        "9999aaaabbbbcccc": "random_32x32 · moves octile · seed 5",
        "77770000": "maze · moves moore",
    }
    headers = leaderboard.overview_table(board).headers[1:]
    assert sorted(headers) == sorted(titles.values())
    markdown, page = render_markdown(board), render_html(board)
    header = next(line for line in markdown.splitlines() if line.startswith("| planner |"))
    for title in titles.values():
        assert f"\n## {md_escape(title)}\n" in markdown
        assert f" {md_escape(title)} |" in header
        assert f"<h2><bdi>{title}</bdi></h2>" in page
    assert "hash 6159" not in markdown.split("suite file")[0]


def test_titles_stay_unique_where_only_the_hash_differs(tmp_path: Path):
    db = tmp_path / "r.sqlite"
    planners = {"astar": Spec(success=1.0)}
    # An edited suite file: same name, moves, seed and count, another hash.
    write_synthetic_db(db, planners, suite="s", suite_hash="aaaaaaaa11111111")
    write_synthetic_db(db, planners, suite="s", suite_hash="aaaaaaaa22222222")
    write_synthetic_db(db, planners, suite="s", suite_hash="bbbbbbbb33333333")
    _set_moves(db, "aaaaaaaa11111111", "octile")
    _set_moves(db, "aaaaaaaa22222222", "octile")
    _set_moves(db, "bbbbbbbb33333333", "octile")
    # A suite whose name is another's title.
    write_synthetic_db(db, planners, suite="s · moves octile · hash bbbbbbbb", suite_hash="c" * 8)
    board = _board(db)
    titles = [s.title for s in board.sections]
    assert len(set(titles)) == len(titles) == 4
    assert "s · moves octile · hash aaaaaaaa11111111" in titles
    assert "s · moves octile · hash aaaaaaaa22222222" in titles
    assert all("moves octile" in t for t in titles)
