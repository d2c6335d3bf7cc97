"""Suites: YAML files that describe a distribution of maps and the budget of every query.

A suite file looks like this (every key but ``map.generator`` and ``map.size`` has a default)::

    name: random_8x8              # defaults to the file name
    description: the paper's 8x8 setting
    seed: 0                       # scenario i is drawn from SeedSequence(seed, spawn_key=(i,))
    count: 2000                   # number of scenarios
    map:
      generator: random           # random | empty | maze | rooms
      size: 8                     # N, or [height, width]
      density: [0.1, 0.3]         # every other key is a parameter of the generator
    scenario:
      min_distance: 1             # BFS distance between start and goal
      max_distance: 25
    budget:
      time_s: 1.0                 # per-query wall-clock limit
      max_steps: 25               # rollout step limit for learned planners (the paper's max_step)
      train_episodes: 2000        # per-query training episodes for learners that train on the map
    planners:                     # optional per-planner configuration
      astar: {}

Validation errors name the file and the field, in one line.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gridbench.api import Budget
from gridbench.errors import GridbenchError

TOP_KEYS = {"name", "description", "seed", "count", "map", "scenario", "budget", "planners"}
MAP_KEYS = {"generator", "size"}
SCENARIO_KEYS = {"min_distance", "max_distance"}
BUDGET_KEYS = {"time_s", "max_steps", "train_episodes"}
MAX_SIDE = 4096
MAX_COUNT = 10_000_000


class SuiteError(GridbenchError):
    """A suite file that cannot be used; the message starts with the file name."""


@dataclass(frozen=True)
class Suite:
    """A validated suite. ``scenarios()`` draws its scenarios (deterministic from ``seed``)."""

    path: Path
    name: str
    description: str
    seed: int
    count: int
    generator: str
    height: int
    width: int
    params: dict[str, Any]
    min_distance: int
    max_distance: int | None
    budget: Budget
    planner_config: dict[str, dict[str, Any]] = field(default_factory=dict)

    def canonical(self) -> dict[str, Any]:
        """Everything that determines the scenarios and budgets (not the file's location)."""
        return {
            "seed": self.seed,
            "count": self.count,
            "generator": self.generator,
            "height": self.height,
            "width": self.width,
            "params": self.params,
            "min_distance": self.min_distance,
            "max_distance": self.max_distance,
            "budget": {
                "time_s": self.budget.time_s,
                "max_steps": self.budget.max_steps,
                "train_episodes": self.budget.train_episodes,
            },
        }

    @cached_property
    def hash(self) -> str:
        blob = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def scenarios(self) -> list:
        """The suite's scenarios, in order; the same on every machine for the same seed."""
        from gridbench.scenarios import generate_scenarios

        try:
            return generate_scenarios(
                self.generator,
                self.params,
                self.height,
                self.width,
                self.count,
                self.seed,
                min_distance=self.min_distance,
                max_distance=self.max_distance,
            )
        except GridbenchError as exc:
            raise SuiteError(f"{self.path}: {exc}") from exc

    def distribution(self) -> dict[str, Any]:
        """What a learner trained for this suite must match: the map distribution and the step
        limit, not the evaluation seed, count or time limit (so a checkpoint serves a re-drawn or
        larger evaluation set)."""
        return {
            "generator": self.generator,
            "height": self.height,
            "width": self.width,
            "params": self.params,
            "min_distance": self.min_distance,
            "max_distance": self.max_distance,
            "max_steps": self.budget.max_steps,
        }

    def with_seed(self, seed: int) -> Suite:
        from dataclasses import replace

        return replace(self, seed=int(seed))

    def config_for(self, planner: str) -> dict[str, Any]:
        return dict(self.planner_config.get(planner, {}))


def _type_name(value: Any) -> str:
    return type(value).__name__


class _Reader:
    """Reads typed fields out of the parsed YAML with errors that name file and field."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, message: str) -> SuiteError:
        return SuiteError(f"{self.path}: {message}")

    def mapping(self, value: Any, where: str, known: set[str] | None) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise self.fail(f"{where} must be a mapping, got {_type_name(value)} {value!r}")
        for key in value:
            if not isinstance(key, str):
                raise self.fail(f"{where}: keys must be strings, got {key!r}")
        if known is not None:
            unknown = sorted(set(value) - known)
            if unknown:
                import difflib

                close = difflib.get_close_matches(unknown[0], sorted(known), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                listed = ", ".join(sorted(known))
                raise self.fail(f"unknown key {unknown[0]!r} in {where}{hint}; known: {listed}")
        return value

    def integer(self, value: Any, where: str, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(f"{where} must be an integer, got {_type_name(value)} {value!r}")
        if not low <= value <= high:
            raise self.fail(f"{where} must be between {low} and {high}, got {value}")
        return value

    def number(self, value: Any, where: str, low: float, high: float) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(f"{where} must be a number, got {_type_name(value)} {value!r}")
        value = float(value)
        if not (low < value <= high):
            raise self.fail(f"{where} must be > {low} and <= {high}, got {value}")
        return value

    def string(self, value: Any, where: str) -> str:
        if not isinstance(value, str):
            raise self.fail(f"{where} must be a string, got {_type_name(value)} {value!r}")
        return value


def load_suite(path: str | Path) -> Suite:
    """Read and validate a suite YAML file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SuiteError(f"{path}: suite file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SuiteError(f"{path}: cannot read suite file: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise SuiteError(f"{path}:{where} YAML syntax error: {problem}") from None
    except RecursionError:
        raise SuiteError(f"{path}: YAML nested too deeply to be a suite") from None
    return parse_suite(data, path)


def parse_suite(data: Any, path: Path) -> Suite:
    """Validate already-parsed suite data (``path`` is used for messages and the default name)."""
    r = _Reader(path)
    if data is None:
        raise r.fail("the suite file is empty")
    top = r.mapping(data, "the suite", TOP_KEYS)
    name = r.string(top.get("name", path.stem), "name")
    description = r.string(top.get("description", ""), "description")
    seed = r.integer(top.get("seed", 0), "seed", 0, 2**63 - 1)
    count = r.integer(top.get("count", 100), "count", 1, MAX_COUNT)

    if "map" not in top:
        raise r.fail("missing key 'map'")
    map_section = r.mapping(top["map"], "map", None)
    if "generator" not in map_section:
        raise r.fail("missing key 'map.generator'")
    generator = r.string(map_section["generator"], "map.generator")
    if "size" not in map_section:
        raise r.fail("missing key 'map.size'")
    height, width = _size(r, map_section["size"])
    params = {k: v for k, v in map_section.items() if k not in MAP_KEYS}
    _check_generator(r, generator, params, height, width)

    scen = r.mapping(top.get("scenario"), "scenario", SCENARIO_KEYS)
    min_distance = r.integer(scen.get("min_distance", 1), "scenario.min_distance", 1, 2**31)
    max_distance = scen.get("max_distance")
    if max_distance is not None:
        max_distance = r.integer(max_distance, "scenario.max_distance", 1, 2**31)
        if max_distance < min_distance:
            raise r.fail(
                f"scenario.max_distance ({max_distance}) is below "
                f"scenario.min_distance ({min_distance})"
            )
    if min_distance > height * width:
        raise r.fail(f"scenario.min_distance {min_distance} cannot fit on a {height}x{width} map")

    bud = r.mapping(top.get("budget"), "budget", BUDGET_KEYS)
    time_s = r.number(bud.get("time_s", 1.0), "budget.time_s", 0.0, 3600.0)
    max_steps = bud.get("max_steps")
    if max_steps is not None:
        max_steps = r.integer(max_steps, "budget.max_steps", 1, 10_000_000)
    train_episodes = bud.get("train_episodes")
    if train_episodes is not None:
        train_episodes = r.integer(train_episodes, "budget.train_episodes", 1, 100_000_000)

    planners_section = r.mapping(top.get("planners"), "planners", None)
    planner_config = {
        str(k): dict(r.mapping(v, f"planners.{k}", None)) for k, v in planners_section.items()
    }
    return Suite(
        path=path,
        name=name,
        description=description,
        seed=seed,
        count=count,
        generator=generator,
        height=height,
        width=width,
        params=params,
        min_distance=min_distance,
        max_distance=max_distance,
        budget=Budget(time_s=time_s, max_steps=max_steps, train_episodes=train_episodes),
        planner_config=planner_config,
    )


def _size(r: _Reader, value: Any) -> tuple[int, int]:
    if isinstance(value, list | tuple):
        if len(value) != 2:
            raise r.fail(f"map.size must be N or [height, width], got {value!r}")
        return (
            r.integer(value[0], "map.size[0] (height)", 1, MAX_SIDE),
            r.integer(value[1], "map.size[1] (width)", 1, MAX_SIDE),
        )
    side = r.integer(value, "map.size", 1, MAX_SIDE)
    return side, side


def _check_generator(
    r: _Reader, generator: str, params: dict[str, Any], height: int, width: int
) -> None:
    """Check the generator name and its parameters by drawing one map with a throwaway rng."""
    import difflib

    from gridbench.maps.generators import GENERATOR_PARAMS, GENERATORS

    if generator not in GENERATORS:
        close = difflib.get_close_matches(generator, sorted(GENERATORS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise r.fail(
            f"map.generator: unknown generator {generator!r}{hint}; "
            f"known: {', '.join(sorted(GENERATORS))}"
        )
    known = set(GENERATOR_PARAMS.get(generator, {}))
    unknown = sorted(set(params) - known)
    if unknown:
        listed = ", ".join(sorted(MAP_KEYS | known))
        raise r.fail(
            f"unknown key {unknown[0]!r} in map for generator {generator!r}; known: {listed}"
        )
    try:
        GENERATORS[generator](np.random.default_rng(0), height, width, **params)
    except GridbenchError as exc:
        raise r.fail(f"map: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise r.fail(f"map: invalid parameters for generator {generator!r}: {exc}") from None


def find_suites(directory: str | Path = "suites") -> list[Path]:
    """Suite files in ``directory`` (recursively), sorted."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    return sorted(p for p in directory.rglob("*.y*ml") if p.suffix in {".yaml", ".yml"})
