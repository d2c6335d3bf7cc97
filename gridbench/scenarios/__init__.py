"""Scenarios: the one place where start/goal queries are drawn, one at a time or in batches.

A *scenario* is a map, a connected start and goal, and the optimal cost between them under the
suite's moves, with a content-hash ``id``. This package draws them from what the maps come from:

- a **map source** says where a suite's maps come from: a map generator
  (``gridbench.maps.generators``, ``map.generator`` in a suite) or map files
  (``gridbench.maps.sources.MapSource``, ``map.source`` in a suite: MovingAI, images, ROS maps).
  ``gridbench.maps`` holds grids only; it draws no scenario.
- a **scenario source** (``ScenarioSource``) is what a training environment draws batches of
  scenarios from: ``DistributionSource`` (fresh maps from a suite's generator), ``FixedSource``
  (a given list); ``as_source`` makes one, ``ScenarioQueue`` hands them out.

Modules: ``scenario`` (``Scenario``, ``ScenarioBatch``, ids), ``sampling`` (the start/goal
sampler, scalar and batched, on one core), ``lists`` (a suite's evaluation scenarios: seeded per
index on generated maps or map files, or MovingAI ``.scen`` lines), ``sources`` (scenario sources
for training). Everything public is importable from ``gridbench.scenarios``.
"""

from gridbench.scenarios.lists import (
    MAX_MAP_TRIES,
    MAX_SAMPLE_ROUNDS,
    SCEN_TOLERANCE,
    SKIP_BLOCKED,
    SKIP_DISAGREES,
    SKIP_DISTANCE,
    SKIP_DUPLICATE,
    SKIP_UNREACHABLE,
    ScenarioReport,
    describe_generator,
    generate_scenarios,
    sampled_scenarios,
    scen_scenarios,
    skip_unreachable,
)
from gridbench.scenarios.sampling import (
    FIRST_PASS_TRIES,
    MAX_START_TRIES,
    check_distances,
    sample_start_goal,
    sample_start_goal_batch,
)
from gridbench.scenarios.scenario import Scenario, ScenarioBatch, scenario_id, scenarios_digest
from gridbench.scenarios.sources import (
    PAPER_MAX_STEPS,
    DistributionSource,
    FixedSource,
    ScenarioQueue,
    ScenarioSource,
    as_source,
    check_fixed_scenario,
    default_max_steps,
)

__all__ = [
    "FIRST_PASS_TRIES",
    "MAX_MAP_TRIES",
    "MAX_SAMPLE_ROUNDS",
    "MAX_START_TRIES",
    "PAPER_MAX_STEPS",
    "SCEN_TOLERANCE",
    "SKIP_BLOCKED",
    "SKIP_DISAGREES",
    "SKIP_DISTANCE",
    "SKIP_DUPLICATE",
    "SKIP_UNREACHABLE",
    "DistributionSource",
    "FixedSource",
    "Scenario",
    "ScenarioBatch",
    "ScenarioQueue",
    "ScenarioReport",
    "ScenarioSource",
    "as_source",
    "check_distances",
    "check_fixed_scenario",
    "default_max_steps",
    "describe_generator",
    "generate_scenarios",
    "sample_start_goal",
    "sample_start_goal_batch",
    "scen_scenarios",
    "skip_unreachable",
    "scenario_id",
    "scenarios_digest",
    "sampled_scenarios",
]
