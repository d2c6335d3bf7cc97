"""Loading a MovingAI suite: Berlin_1_256 (256x256) and its .scen file, with every BFS optimum.

Timed from a fresh ``load_suite`` to the list of scenarios (map and .scen parsing, one BFS per
line, scenario ids, the suite hash over the files' bytes). The issue's bound is 2 s. Beside it,
``test_parse_berlin_files`` times reading the map and the .scen file alone (no BFS, no suite):
the rest of the full load is the optima, ids and hash. A round is the whole suite (950 queries).
``extra_info`` carries scenarios/s.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from conftest import SHARED_MOVINGAI

from gridbench.maps.movingai import read_map, read_scen
from gridbench.oracle import shortest_path_length
from gridbench.suite import load_suite

pytestmark = pytest.mark.skipif(
    not SHARED_MOVINGAI.is_dir(), reason=f"MovingAI test maps not found at {SHARED_MOVINGAI}"
)

SUITE = """
name: berlin
map:
  source: movingai
  files: [Berlin_1_256.map]
  scen: "{stem}-even-10.scen"
"""


@pytest.fixture(scope="module")
def berlin_suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("berlin") / "berlin.yaml"
    path.write_text(SUITE)
    return path


def _load(path: Path) -> tuple[list, str]:
    suite = load_suite(path, maps_dirs=[SHARED_MOVINGAI])
    return suite.scenarios(), suite.hash


GROUP = "movingai-load-berlin-all-950-queries"


def test_load_berlin_suite(benchmark: Any, berlin_suite: Path) -> None:
    benchmark.group = GROUP
    _load(berlin_suite)  # numba's cache and the OS file cache, as for any later run
    scenarios, _ = benchmark.pedantic(_load, args=(berlin_suite,), rounds=5, warmup_rounds=1)
    entries = read_scen(SHARED_MOVINGAI / "Berlin_1_256-even-10.scen")
    grid = read_map(SHARED_MOVINGAI / "Berlin_1_256.map")
    assert len(scenarios) == len(entries) == 950
    for s in scenarios[::50]:
        assert s.optimal == shortest_path_length(grid, s.start, s.goal)
    benchmark.extra_info.update(scenarios=len(scenarios), map="Berlin_1_256 256x256")
    if benchmark.stats:
        benchmark.extra_info["scenarios_per_s"] = len(scenarios) / benchmark.stats.stats.mean


def test_parse_berlin_files(benchmark: Any) -> None:
    def parse() -> tuple[Any, list]:
        return read_map(SHARED_MOVINGAI / "Berlin_1_256.map"), read_scen(
            SHARED_MOVINGAI / "Berlin_1_256-even-10.scen"
        )

    benchmark.group = GROUP
    parse()  # the OS file cache, as for the full load
    grid, entries = benchmark.pedantic(parse, rounds=5, warmup_rounds=1)
    assert grid.shape == (256, 256) and len(entries) == 950
    benchmark.extra_info.update(scenarios=len(entries), map="Berlin_1_256 256x256")
    if benchmark.stats:
        benchmark.extra_info["scenarios_per_s"] = len(entries) / benchmark.stats.stats.mean
