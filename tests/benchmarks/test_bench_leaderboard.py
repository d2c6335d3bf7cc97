"""`gridbench leaderboard` on a database of 10 planners x 10 000 results (the issue asks < 10 s).

The database is written once (not timed); each round reads it, computes every interval, ranking
and paired comparison (45 pairs x 3 metrics), draws the plots and writes every file.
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


@pytest.mark.benchmark(group="leaderboard")
def test_leaderboard_10_planners_x_10000_results(benchmark, big_db: Path, tmp_path: Path):
    board = benchmark.pedantic(
        leaderboard.generate, args=(big_db, tmp_path / "board"), rounds=3, iterations=1
    )
    (section,) = board.sections
    assert len(section.entries) == PLANNERS
    assert all(e.queries == RESULTS for e in section.entries)
    assert len(section.comparisons) == 3 * PLANNERS * (PLANNERS - 1) // 2
    assert [e.planner for e in section.entries][0] == f"planner-{PLANNERS - 1}"
    benchmark.extra_info["results"] = PLANNERS * RESULTS
