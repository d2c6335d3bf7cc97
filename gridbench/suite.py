"""Suites: YAML files that describe a distribution of maps and the budget of every query.

``load_suite`` takes the path of a suite file, or the name of a suite that ships with gridbench:
its file's path under the shipped folder without ``.yaml`` (``random_8x8``, ``movingai/sample10``,
``images/floorplan``; ``gridbench suites`` lists them). A path to an existing file wins over a
name. The shipped suites are package data (``gridbench/suites``, a link to the repository's
``suites/`` folder), so names work from any folder and in an installed wheel.

A suite file looks like this (every key but ``map.generator`` and ``map.size`` has a default)::

    name: random_8x8              # defaults to the file name
    description: the paper's 8x8 setting
    seed: 0                       # scenario i is drawn from SeedSequence(seed, spawn_key=(i,))
    count: 2000                   # number of scenarios
    moves: "4"                    # movement model: "4" | octile | moore (gridbench/moves.py)
    map:
      generator: random           # random | empty | maze | rooms
      size: 8                     # N, or [height, width]
      density: [0.1, 0.3]         # every other key is a parameter of the generator
    scenario:
      min_distance: 1             # optimal cost between start and goal (under `moves`)
      max_distance: 25
    budget:
      time_s: 1.0                 # per-query wall-clock limit
      max_steps: 25               # rollout step limit for learned planners (the paper's max_step)
      train_episodes: 2000        # per-query training episodes for learners that train on the map
      prepare_s: 300              # limit on a planner's per-map prepare() (default 300 s); over
                                  # it, that map's queries fail with the reason
    planners:                     # optional per-planner configuration
      astar: {}

Maps can also come from files (``gridbench.maps.files``), with ``map.source``::

    map:                          # MovingAI maps with their .scen files
      source: movingai
      files: [Berlin_1_256.map, maps/den312d.map]   # files, folders or glob patterns
      scen: "{stem}-even-1.scen"  # or a list; {stem} = map name without .map, {name} = with it
      per_map: 100                # optional: at most this many scenarios per map
      water: blocked              # blocked (default) | free
      swamp: free                 # free (default) | blocked

    count: 200                    # MovingAI maps without scen, images or ROS maps: scenario i
    map:                          # lies on map i mod len(files), start/goal sampled as above
      source: images              # images | ros | movingai
      files: [floorplans/]        # a folder: every image in it
      threshold: 0.5              # images: or occupied_thresh / free_thresh; negate: false
      downsample: 4               # images and ros: 4x4 pixels per cell, any blocked pixel blocks
      unknown: blocked            # images and ros: cells between the thresholds (an error with
                                  # one threshold, where no pixel is between them)

    count: 500                    # a GPPN / Neural A* planning dataset (.npz): scenario i on
    map:                          # map i mod N of the split, the dataset's goal, a start drawn
      source: planning-dataset    # from its distance-percentile bands, the dataset's distance
      file: mazes_032_moore_c8.npz  # as the optimum (checked against the oracle for `moves`)
      split: test                 # train | valid | test

Relative paths resolve against the suite file's folder, then ``--maps-dir`` (``maps_dirs``), then
``$GRIDBENCH_MAPS``; nothing is read until ``scenarios()`` or ``hash`` is asked for. With .scen
files every line is a scenario (``count`` is how many there are) except those skipped and
counted in ``scenario_report()``; ``scenario.min_distance``/``max_distance`` filter them only
when given. ``suite.source`` tells the kinds of map source apart; ``generator``, ``height``,
``width`` and ``params`` are None/empty for file sources, whose hash covers the bytes of the
files read.

Validation errors name the file and the field, in one line.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from gridbench.api import Budget
from gridbench.errors import GridbenchError, close_matches
from gridbench.maps.files import MAP_SOURCE_OPTIONS, MAP_SOURCES, MapSource
from gridbench.moves import check as check_moves
from gridbench.safe_yaml import load_yaml

TOP_KEYS = {
    "name",
    "description",
    "seed",
    "count",
    "moves",
    "map",
    "scenario",
    "budget",
    "planners",
}
MAP_KEYS = {"generator", "size"}
FILE_MAP_KEYS = {"source", "files", "scen", "per_map"}
SCENARIO_KEYS = {"min_distance", "max_distance"}
BUDGET_KEYS = {"time_s", "max_steps", "train_episodes", "prepare_s"}
MAX_SIDE = 4096
MAX_COUNT = 10_000_000
#: The most memory the maps of a generator suite's scenarios may take (each scenario holds its
#: own ``height x width`` grid of one byte a cell): checked before any is generated.
MAX_SCENARIO_BYTES = 2 * 1024**3
#: What a scenario costs besides its map's cells, in bytes (measured 1.7 KB with tracemalloc
#: on 2x2 maps: the Scenario, its id and origin strings, its grid's array header, and the
#: lists that hold them): counted in that estimate, so that a huge ``count`` of tiny maps is
#: refused up front too.
SCENARIO_OVERHEAD_BYTES = 2048


class SuiteError(GridbenchError):
    """A suite file that cannot be used; the message starts with the file name."""


@dataclass(frozen=True)
class Suite:
    """A validated suite. ``scenarios()`` draws its scenarios (deterministic from ``seed``)."""

    path: Path
    name: str
    description: str
    seed: int
    #: The suite's ``count``; None for .scen suites, whose ``count`` is the scenarios they hold.
    requested_count: int | None
    generator: str | None
    height: int | None
    width: int | None
    params: dict[str, Any]
    min_distance: int
    max_distance: int | None
    budget: Budget
    planner_config: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: The kind of map source (``map.source``): "generator", "movingai", "images", "ros" or
    #: "planning-dataset".
    source: str = "generator"
    #: The map files (None for generator suites).
    maps: MapSource | None = None
    #: Extra folders relative map paths are looked up in (--maps-dir, then $GRIDBENCH_MAPS).
    maps_dirs: tuple[Path, ...] = ()
    #: The movement model (``gridbench.moves``): "4" (default), "octile" or "moore".
    moves: str = "4"

    @property
    def count(self) -> int:
        """Number of scenarios (for .scen suites this reads the files)."""
        if self.requested_count is not None:
            return self.requested_count
        return len(self._from_files[0])

    def canonical(self) -> dict[str, Any]:
        """Everything that determines the scenarios and budgets (not the file's location).

        For file sources this includes a digest of the files' bytes, so it reads them. The
        movement model is included when it is not the default ``4`` (so 4-connected suites keep
        the hashes they had before movement models existed).
        """
        out = self._canonical()
        if self.moves != "4":
            out["moves"] = self.moves
        return out

    def _canonical(self) -> dict[str, Any]:
        if self.maps is not None:
            return {
                "seed": self.seed,
                "count": self.requested_count,
                "source": self.maps.canonical(),
                "content": self._content_digest,
                "min_distance": self.min_distance,
                "max_distance": self.max_distance,
                "budget": self._budget_canonical(),
            }
        return {
            "seed": self.seed,
            "count": self.count,
            "generator": self.generator,
            "height": self.height,
            "width": self.width,
            "params": self.params,
            "min_distance": self.min_distance,
            "max_distance": self.max_distance,
            "budget": self._budget_canonical(),
        }

    def _budget_canonical(self) -> dict[str, Any]:
        """The budget in the hash; ``prepare_s`` only where it is not the default (so suites
        keep the hashes they had before per-map preparation existed)."""
        out: dict[str, Any] = {
            "time_s": self.budget.time_s,
            "max_steps": self.budget.max_steps,
            "train_episodes": self.budget.train_episodes,
        }
        if self.budget.prepare_s != Budget().prepare_s:
            out["prepare_s"] = self.budget.prepare_s
        return out

    @cached_property
    def hash(self) -> str:
        blob = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def scenarios(self) -> list:
        """The suite's scenarios, in order; the same on every machine for the same seed."""
        from gridbench.scenarios import generate_scenarios

        if self.maps is not None:
            return list(self._from_files[0])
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
                moves=self.moves,
            )
        except GridbenchError as exc:
            raise SuiteError(f"{self.path}: {exc}") from exc

    def distribution(self) -> dict[str, Any]:
        """What a learner trained for this suite must match: the map distribution and the step
        limit, not the evaluation seed, count or time limit (so a checkpoint serves a re-drawn or
        larger evaluation set). ``moves`` is there only when it is not the default ``4``, so
        the 4-connected distributions keep their hashes (and their shipped checkpoints)."""
        out = {
            "generator": self.generator,
            "height": self.height,
            "width": self.width,
            "params": self.params,
            "min_distance": self.min_distance,
            "max_distance": self.max_distance,
            "max_steps": self.budget.max_steps,
        }
        if self.moves != "4":
            out["moves"] = self.moves
        return out

    def with_seed(self, seed: int) -> Suite:
        from dataclasses import replace

        return replace(self, seed=int(seed))

    def with_moves(self, moves: str) -> Suite:
        """The same maps under another movement model (``gridbench run --moves``): a new hash,
        and scenarios whose optimum is taken under ``moves``."""
        from dataclasses import replace

        from gridbench.moves import check

        return replace(self, moves=check(moves, "--moves"))

    def with_maps_dirs(self, maps_dirs: Sequence[str | Path]) -> Suite:
        """The same suite with other extra map folders (``$GRIDBENCH_MAPS`` is kept last)."""
        from dataclasses import replace

        from gridbench.maps.files import env_maps_dirs

        dirs = tuple(Path(d).expanduser() for d in maps_dirs) + env_maps_dirs()
        return replace(self, maps_dirs=dirs)

    def roots(self) -> list[Path]:
        """The folders relative map paths are looked up in, in order."""
        return [self.path.parent, *self.maps_dirs]

    def map_files(self) -> list:
        """The resolved maps of a file source (``MapFile``: name, path, grid, .scen files)."""
        return list(self._maps)

    def scenario_report(self):
        """What building the scenarios from map files did (a
        ``gridbench.scenarios.ScenarioReport``); None for generator suites."""
        return self._from_files[1] if self.maps is not None else None

    def describe_maps(self) -> str:
        """One line saying where the maps come from (reads no file)."""
        if self.maps is None:
            return f"{self.generator} {self.height}x{self.width} {self.params}"
        return self.maps.describe()

    @cached_property
    def _maps(self) -> list:
        from gridbench.maps.files import load_maps

        if self.maps is None:
            raise SuiteError(f"{self.path}: a generator suite has no map files")
        try:
            return load_maps(self.maps, self.roots())
        except GridbenchError as exc:
            raise SuiteError(f"{self.path}: {exc}") from None

    @cached_property
    def _content_digest(self) -> str:
        from gridbench.maps.files import content_digest

        maps = self._maps
        try:
            return content_digest(maps)
        except GridbenchError as exc:
            raise SuiteError(f"{self.path}: {exc}") from None

    @cached_property
    def _from_files(self) -> tuple[tuple, Any]:
        from gridbench.scenarios import sampled_scenarios, scen_scenarios

        assert self.maps is not None
        maps = self._maps
        try:
            if self.maps.kind == "planning-dataset":
                from gridbench.scenarios.planning import planning_scenarios

                assert self.requested_count is not None
                scenarios, report = planning_scenarios(
                    maps, self.requested_count, self.seed, self.moves
                )
            elif self.maps.sampled:
                assert self.requested_count is not None
                scenarios, report = sampled_scenarios(
                    maps,
                    self.requested_count,
                    self.seed,
                    self.min_distance,
                    self.max_distance,
                    self.moves,
                )
            else:
                scenarios, report = scen_scenarios(
                    maps, self.maps.per_map, self.min_distance, self.max_distance, self.moves
                )
        except GridbenchError as exc:
            raise SuiteError(f"{self.path}: {exc}") from None
        if not scenarios:
            raise SuiteError(f"{self.path}: no usable scenarios: {report.describe()}")
        return tuple(scenarios), report

    def config_for(self, planner: str) -> dict[str, Any]:
        """The suite's configuration of ``planner``; for a family member (``ompl:RRT``) the
        family's section (``ompl:*``) overlaid by the member's own."""
        prefix, sep, _ = planner.partition(":")
        family = self.planner_config.get(f"{prefix}:*", {}) if sep else {}
        return {**family, **self.planner_config.get(planner, {})}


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
                hint = close_matches(unknown[0], sorted(known), quote=True)
                listed = ", ".join(sorted(known))
                raise self.fail(f"unknown key {unknown[0]!r} in {where}{hint} (known: {listed})")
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


def _check_json(r: _Reader, value: Any, where: str) -> None:
    """``value`` (a planner's config) holds JSON values only: mappings with string keys, lists,
    strings, finite numbers, booleans and null. A config is part of a run's identity as its
    canonical JSON, so a YAML set, date or binary (which JSON has not, and whose text may differ
    from one run to the next) is refused instead of being turned into text."""
    if value is None or isinstance(value, bool | int | str):
        return
    if isinstance(value, float):
        if not math.isfinite(value):
            raise r.fail(f"{where} must be a finite number (JSON has no {value}), got {value}")
        return
    if isinstance(value, list):
        for i, item in enumerate(value):
            _check_json(r, item, f"{where}[{i}]")
        return
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                raise r.fail(f"{where}: keys must be strings, got {_type_name(key)} {key!r}")
            _check_json(r, item, f"{where}.{key}")
        return
    raise r.fail(
        f"{where}: a {_type_name(value)} is not a JSON value (planner settings are mappings, "
        "lists, strings, numbers, booleans or null); write it as a list or a quoted string"
    )


def shipped_dir() -> Path:
    """The folder of the suites that ship with gridbench (package data ``gridbench/suites``)."""
    return (Path(__file__).resolve().parent / "suites").resolve()


def shipped_suites() -> dict[str, Path]:
    """The shipped suites by name (``random_8x8``, ``movingai/sample10``), sorted by name."""
    root = shipped_dir()
    return {p.relative_to(root).with_suffix("").as_posix(): p for p in find_suites(root)}


def _exists(path: Path, test: Any) -> bool:
    try:
        return bool(test(path))
    except (OSError, ValueError):  # a name too long, or with a NUL byte: not a file
        return False


def suite_file(suite: str | Path) -> Path:
    """The file of ``suite``: a path to an existing file, else the name of a shipped suite
    (with or without ``.yaml``); ``SuiteError`` with the closest names when it is neither."""
    path = Path(suite).expanduser()
    if _exists(path, Path.is_file):
        return path
    key = str(suite).replace("\\", "/")
    shipped = shipped_suites()
    for name in (key, key.removesuffix(".yaml"), key.removesuffix(".yml")):
        if name in shipped:
            return shipped[name]
    if _exists(path, Path.exists):  # a folder: reading it gives the informative error
        return path
    stem = key.removesuffix(".yaml").removesuffix(".yml")
    hint = close_matches(stem, shipped) or close_matches(stem.rsplit("/", 1)[-1], shipped)
    raise SuiteError(
        f"{suite}: suite file not found, and no shipped suite has that name{hint} "
        "(`gridbench suites` lists them)"
    )


def load_suite(suite: str | Path, maps_dirs: Sequence[str | Path] | str | Path = ()) -> Suite:
    """Read and validate a suite: a YAML file's path, or a shipped suite's name (module doc).

    ``maps_dirs``: extra folders for relative map paths (after the suite's own folder, before
    ``$GRIDBENCH_MAPS``).
    """
    from gridbench.safe_yaml import check_name

    check_name(suite, "suite")
    if isinstance(maps_dirs, str | Path):
        maps_dirs = [maps_dirs]
    for folder in maps_dirs:
        check_name(folder, "--maps-dir")
    path = suite_file(suite)
    check_name(path, "suite")  # a shipped name resolves to a file under gridbench's folder
    try:
        data = load_yaml(path, "suite")
    except GridbenchError as exc:
        raise SuiteError(str(exc)) from None
    return parse_suite(data, path).with_maps_dirs(maps_dirs)


def parse_suite(data: Any, path: Path) -> Suite:
    """Validate already-parsed suite data (``path`` is used for messages and the default name)."""
    r = _Reader(path)
    if data is None:
        raise r.fail("the suite file is empty")
    top = r.mapping(data, "the suite", TOP_KEYS)
    name = r.string(top.get("name", path.stem), "name")
    description = r.string(top.get("description", ""), "description")
    seed = r.integer(top.get("seed", 0), "seed", 0, 2**63 - 1)
    count: int | None = r.integer(top.get("count", 100), "count", 1, MAX_COUNT)

    if "map" not in top:
        raise r.fail("missing key 'map'")
    map_section = r.mapping(top["map"], "map", None)
    source = map_section.get("source", "generator" if "generator" in map_section else None)
    if source is None:
        raise r.fail("missing key 'map.generator' (or 'map.source' for maps from files)")
    source = r.string(source, "map.source")
    if source not in MAP_SOURCES:
        raise r.fail(
            f"map.source: unknown source {source!r}{close_matches(source, MAP_SOURCES, quote=True)}"
            f" (known: {', '.join(MAP_SOURCES)})"
        )
    file_source = None
    generator: str | None = None
    height: int | None = None
    width: int | None = None
    params: dict[str, Any] = {}
    if source == "generator":
        map_section = {k: v for k, v in map_section.items() if k != "source"}
        if "generator" not in map_section:
            raise r.fail("missing key 'map.generator'")
        generator = r.string(map_section["generator"], "map.generator")
        if "size" not in map_section:
            raise r.fail("missing key 'map.size'")
        height, width = _size(r, map_section["size"])
        needed = count * (height * width + SCENARIO_OVERHEAD_BYTES)
        if needed > MAX_SCENARIO_BYTES:
            raise r.fail(
                f"count {count} x map.size {height}x{width}: the scenarios would take "
                f"{needed / 1024**3:.1f} GiB (their maps, and about {SCENARIO_OVERHEAD_BYTES} "
                f"bytes each besides; at most {MAX_SCENARIO_BYTES / 1024**3:.0f} GiB); "
                "lower count or map.size"
            )
        params = {k: v for k, v in map_section.items() if k not in MAP_KEYS}
        _check_generator(r, generator, params, height, width)
    else:
        file_source = _file_source(r, source, map_section)
        needed = count * SCENARIO_OVERHEAD_BYTES  # the maps' size is known once they are read
        if file_source.sampled and needed > MAX_SCENARIO_BYTES:
            raise r.fail(
                f"count {count}: the scenarios would take {needed / 1024**3:.1f} GiB (about "
                f"{SCENARIO_OVERHEAD_BYTES} bytes each besides their maps; at most "
                f"{MAX_SCENARIO_BYTES / 1024**3:.0f} GiB); lower count"
            )
        if not file_source.sampled:
            if "count" in top:
                raise r.fail(
                    "count: a suite with .scen files has one scenario per usable line; "
                    "cap them per map with map.per_map instead"
                )
            count = None

    scen = r.mapping(top.get("scenario"), "scenario", SCENARIO_KEYS)
    if scen and source == "planning-dataset":
        raise r.fail(
            f"scenario.{sorted(scen)[0]}: a planning-dataset suite draws its starts from the "
            "dataset's distance bands (55-70, 70-85, 85-100th percentile); distance limits "
            "do not apply"
        )
    # .scen lines are filtered by distance only when asked (0 keeps start == goal lines).
    lowest = 0 if file_source is not None and not file_source.sampled else 1
    min_distance = r.integer(
        scen.get("min_distance", lowest), "scenario.min_distance", lowest, 2**31
    )
    max_distance = scen.get("max_distance")
    if max_distance is not None:
        max_distance = r.integer(max_distance, "scenario.max_distance", 1, 2**31)
        if max_distance < min_distance:
            raise r.fail(
                f"scenario.max_distance ({max_distance}) is below "
                f"scenario.min_distance ({min_distance})"
            )
    if height is not None and width is not None and min_distance > height * width:
        raise r.fail(f"scenario.min_distance {min_distance} cannot fit on a {height}x{width} map")

    bud = r.mapping(top.get("budget"), "budget", BUDGET_KEYS)
    time_s = r.number(bud.get("time_s", 1.0), "budget.time_s", 0.0, 3600.0)
    max_steps = bud.get("max_steps")
    if max_steps is not None:
        max_steps = r.integer(max_steps, "budget.max_steps", 1, 10_000_000)
    train_episodes = bud.get("train_episodes")
    if train_episodes is not None:
        train_episodes = r.integer(train_episodes, "budget.train_episodes", 1, 100_000_000)
    prepare_s = r.number(bud.get("prepare_s", Budget().prepare_s), "budget.prepare_s", 0.0, 86400.0)

    try:
        moves = check_moves(top.get("moves", "4"), "moves")
    except GridbenchError as exc:
        raise r.fail(str(exc)) from None

    planners_section = r.mapping(top.get("planners"), "planners", None)
    planner_config = {
        str(k): dict(r.mapping(v, f"planners.{k}", None)) for k, v in planners_section.items()
    }
    for k, v in planner_config.items():
        _check_json(r, v, f"planners.{k}")
    return Suite(
        path=path,
        name=name,
        description=description,
        seed=seed,
        requested_count=count,
        generator=generator,
        height=height,
        width=width,
        params=params,
        min_distance=min_distance,
        max_distance=max_distance,
        budget=Budget(
            time_s=time_s,
            max_steps=max_steps,
            train_episodes=train_episodes,
            prepare_s=prepare_s,
        ),
        planner_config=planner_config,
        source=source,
        maps=file_source,
        moves=moves,
    )


def _strings(r: _Reader, value: Any, where: str) -> tuple[str, ...]:
    """A string or a non-empty list of strings."""
    items = value if isinstance(value, list) else [value]
    if not items:
        raise r.fail(f"{where} must not be empty")
    out = []
    for i, item in enumerate(items):
        label = f"{where}[{i}]" if isinstance(value, list) else where
        text = r.string(item, label)
        if not text.strip():
            raise r.fail(f"{label} must not be empty")
        out.append(text)
    return tuple(out)


def _file_source(r: _Reader, kind: str, section: dict[str, Any]) -> MapSource:
    """The ``map:`` section of a MovingAI, image or ROS suite (no file is read here)."""
    from gridbench.maps.image import UNKNOWN_POLICIES, check_options
    from gridbench.maps.movingai import POLICIES

    if kind == "planning-dataset":
        return _planning_source(r, section)
    defaults = MAP_SOURCE_OPTIONS[kind]
    known = FILE_MAP_KEYS | set(defaults)
    if kind != "movingai":
        known -= {"scen", "per_map"}
    unknown = sorted(set(section) - known)
    if unknown:
        hint = close_matches(unknown[0], sorted(known), quote=True)
        raise r.fail(
            f"unknown key {unknown[0]!r} in map for source {kind!r}{hint} "
            f"(known: {', '.join(sorted(known))})"
        )
    if "files" not in section:
        raise r.fail(f"missing key 'map.files' (the {kind} maps)")
    files = _strings(r, section["files"], "map.files")
    scen = _strings(r, section["scen"], "map.scen") if section.get("scen") is not None else ()
    per_map = section.get("per_map")
    if per_map is not None:
        if not scen:
            raise r.fail("map.per_map only applies with map.scen; sampled suites use count")
        per_map = r.integer(per_map, "map.per_map", 1, MAX_COUNT)
    options = {k: section.get(k, v) for k, v in defaults.items()}
    if kind == "movingai":
        for key in ("water", "swamp"):
            if options[key] not in POLICIES:
                raise r.fail(
                    f"map.{key} must be one of {', '.join(POLICIES)}, got {options[key]!r}"
                )
    else:
        if options["unknown"] not in UNKNOWN_POLICIES:
            raise r.fail(
                f"map.unknown must be one of {', '.join(UNKNOWN_POLICIES)}, "
                f"got {options['unknown']!r}"
            )
        downsample = options["downsample"]
        if isinstance(downsample, bool) or not isinstance(downsample, int) or downsample < 1:
            raise r.fail(f"map.downsample must be an integer >= 1, got {downsample!r}")
    if kind == "images":
        threshold = options["threshold"]
        split = options["occupied_thresh"] is not None or options["free_thresh"] is not None
        if threshold is not None and split:
            raise r.fail("map.threshold: give threshold, or occupied_thresh/free_thresh, not both")
        if threshold is not None:
            occupied = free = threshold
        else:
            occupied = 0.5 if options["occupied_thresh"] is None else options["occupied_thresh"]
            free = occupied if options["free_thresh"] is None else options["free_thresh"]
        try:
            check_options(occupied, free, options["negate"], options["unknown"], 1)
        except GridbenchError as exc:
            field_name = str(exc).split(" ", 1)[0]
            if field_name in ("occupied_thresh", "free_thresh") and threshold is not None:
                field_name = "threshold"
            raise r.fail(f"map.{field_name}: {exc}") from None
        if "unknown" in section and float(free) == float(occupied):
            # One threshold splits every opaque pixel into free or blocked: nothing is unknown.
            if threshold is not None:
                how = f"map.threshold {threshold}"
            elif options["occupied_thresh"] is None and options["free_thresh"] is None:
                how = "the default threshold 0.5"
            elif options["free_thresh"] is None:
                how = f"map.occupied_thresh {occupied} and no map.free_thresh"
            else:
                how = f"map.free_thresh = map.occupied_thresh = {occupied}"
            raise r.fail(
                f"map.unknown does nothing with one threshold ({how}): every pixel is free or "
                "blocked by it (transparent ones blocked); give map.occupied_thresh and "
                "map.free_thresh (free_thresh < occupied_thresh) for a band of unknown pixels, "
                "or leave map.unknown out"
            )
    return MapSource(
        kind=kind,
        files=files,
        scen=scen,
        per_map=per_map,
        options=options,
        given=frozenset(k for k in defaults if k in section),
    )


def _planning_source(r: _Reader, section: dict[str, Any]) -> MapSource:
    """The ``map:`` section of a planning-dataset suite: ``file`` and ``split``."""
    from gridbench.maps.planning_dataset import SPLITS

    known = {"source", "file", "split"}
    unknown = sorted(set(section) - known)
    if unknown:
        hint = close_matches(unknown[0], sorted(known), quote=True)
        raise r.fail(
            f"unknown key {unknown[0]!r} in map for source 'planning-dataset'{hint} "
            f"(known: {', '.join(sorted(known))})"
        )
    for key, what in (("file", "the dataset's .npz file"), ("split", ", ".join(SPLITS))):
        if key not in section:
            raise r.fail(f"missing key 'map.{key}' ({what})")
    file = r.string(section["file"], "map.file")
    if not file.strip():
        raise r.fail("map.file must not be empty")
    split = section["split"]
    if split not in SPLITS:
        raise r.fail(f"map.split must be one of {', '.join(SPLITS)}, got {split!r}")
    return MapSource(kind="planning-dataset", files=(file,), options={"split": split})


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
    from gridbench.maps.generators import GENERATOR_PARAMS, GENERATORS

    if generator not in GENERATORS:
        known = sorted(GENERATORS)
        raise r.fail(
            f"map.generator: unknown generator {generator!r}"
            f"{close_matches(generator, known, quote=True)} (known: {', '.join(known)})"
        )
    known = set(GENERATOR_PARAMS.get(generator, {}))
    unknown = sorted(set(params) - known)
    if unknown:
        listed = sorted(MAP_KEYS | known)
        raise r.fail(
            f"unknown key {unknown[0]!r} in map for generator {generator!r}"
            f"{close_matches(unknown[0], listed, quote=True)} (known: {', '.join(listed)})"
        )
    try:
        GENERATORS[generator](np.random.default_rng(0), height, width, **params)
    except GridbenchError as exc:
        raise r.fail(f"map: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise r.fail(f"map: invalid parameters for generator {generator!r}: {exc}") from None


def find_suites(directory: str | Path | None = None) -> list[Path]:
    """Suite files in ``directory`` (recursively; default: the shipped suites), sorted."""
    directory = shipped_dir() if directory is None else Path(directory)
    if not _exists(directory, Path.is_dir):
        return []
    found = []
    # os.walk skips a folder that cannot be listed or vanished after its parent was listed
    # (its errors go to ``onerror``); symlinked folders are not followed (no loops).
    for folder, subfolders, files in os.walk(directory, onerror=lambda exc: None):
        subfolders.sort()
        base = Path(folder)
        found += [base / f for f in files if Path(f).suffix in {".yaml", ".yml"}]
    return sorted(found)
