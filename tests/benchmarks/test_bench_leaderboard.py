"""`gridbench leaderboard` on a database of 10 planners x 10 000 results (the issue asks < 10 s).

The database is written once (not timed); each round of ``test_leaderboard_generate`` reads it,
computes every interval, ranking and paired comparison (45 pairs x 3 metrics), draws the plots
and writes every file; ``test_leaderboard_compute_only`` beside it reads and computes, no plots
or files, so the difference is the plotting and writing.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from test_leaderboard import Spec, write_synthetic_db

from gridbench import leaderboard

PLANNERS = 10
RESULTS = 10_000  # per planner: one suite of 10 000 scenarios


@pytest.fixture(scope="module")
def big_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    specs = {
        f"planner-{k}": Spec(success=0.5 + 0.05 * k, detour=0.2 * k, time_ms=0.1 * (k + 1))
        for k in range(PLANNERS)
    }
    return write_synthetic_db(
        tmp_path_factory.mktemp("bench") / "big.sqlite", specs, scenarios=RESULTS
    )


GROUP = f"leaderboard-{PLANNERS}-planners-x-{RESULTS}-results"


def _check(board: leaderboard.Leaderboard) -> None:
    (section,) = board.sections
    assert len(section.entries) == PLANNERS
    assert all(e.queries == RESULTS for e in section.entries)
    assert len(section.comparisons) == 3 * PLANNERS * (PLANNERS - 1) // 2
    assert [e.planner for e in section.entries][0] == f"planner-{PLANNERS - 1}"


@pytest.mark.benchmark(group=GROUP)
def test_leaderboard_generate(benchmark, big_db: Path, tmp_path: Path):
    board = benchmark.pedantic(
        leaderboard.generate, args=(big_db, tmp_path / "board"), rounds=3, iterations=1
    )
    _check(board)
    assert (tmp_path / "board" / "README.md").is_file()
    benchmark.extra_info["results"] = PLANNERS * RESULTS


@pytest.mark.benchmark(group=GROUP)
def test_leaderboard_compute_only(benchmark, big_db: Path):
    """What ``generate`` does before it draws and writes: load the database and build."""

    def compute() -> leaderboard.Leaderboard:
        runs, results, training = leaderboard.load(big_db)
        return leaderboard.build(
            runs,
            results,
            training,
            db_name=big_db.name,
            preparations=leaderboard.load_preparations(big_db),
        )

    _check(benchmark.pedantic(compute, rounds=3, iterations=1))
    benchmark.extra_info["results"] = PLANNERS * RESULTS
