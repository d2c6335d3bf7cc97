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
when given. The hash of a file source covers the bytes of the files read.

``suite.map`` is the ``map:`` section as one object per kind of source
(``gridbench.maps.sources``: ``GeneratorSource``, ``MovingAISource``, ``ImageSource``,
``RosSource``, ``PlanningDatasetSource``), which validates it, reads the maps, draws the
scenarios and gives its part of the hash; ``suite.source`` is its kind's name, ``suite.maps``
the file source (None for a generator), and ``generator``, ``height``, ``width`` and ``params``
a generator's setting (None/empty for file sources).

Overrides (``gridbench run --maps-dir/--seed/--moves/--checkpoint``) are ``Suite.with_*``
methods, all at once ``Suite.with_overrides`` or ``load_suite(path, maps_dirs, seed=..., moves=...,
checkpoints=...)``; each is validated with one line naming the flag.

The suite as run (its file's data with the overrides applied, its resolved path and hash) is
``Suite.content_text()``, JSON text the runner stores with every run; ``Suite.from_content``
rebuilds the suite from it without its file (``gridbench export`` does, from any folder).

Validation errors name the file and the field, in one line.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from gridbench.api import Budget
from gridbench.errors import GridbenchError, close_matches

# FILE_MAP_KEYS, MAP_KEYS, MAX_*, SCENARIO_OVERHEAD_BYTES: re-exported (they were defined here).
from gridbench.maps.sources import FILE_MAP_KEYS as FILE_MAP_KEYS
from gridbench.maps.sources import MAP_KEYS as MAP_KEYS
from gridbench.maps.sources import MAX_COUNT, MapSource, MapSpec, source_kind
from gridbench.maps.sources import MAX_SCENARIO_BYTES as MAX_SCENARIO_BYTES
from gridbench.maps.sources import MAX_SIDE as MAX_SIDE
from gridbench.maps.sources import SCENARIO_OVERHEAD_BYTES as SCENARIO_OVERHEAD_BYTES
from gridbench.moves import check as check_moves
from gridbench.safe_yaml import check_regular, load_yaml, loads_json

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
SCENARIO_KEYS = {"min_distance", "max_distance"}
BUDGET_KEYS = {"time_s", "max_steps", "train_episodes", "prepare_s"}
#: The largest seed (``seed:``, ``--seed``): SQLite stores integers as signed 64-bit.
SEED_MAX = 2**63 - 1
#: The format of ``Suite.content_text`` (the suite as run, stored with its runs).
CONTENT_FORMAT = 1
#: Checkpoint overrides: planner name to checkpoint file, or ``NAME=PATH`` texts.
Checkpoints = Mapping[str, "str | Path"] | Sequence[str]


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
    #: Where the maps come from: the ``map:`` section, one ``gridbench.maps.sources.MapSpec``
    #: per kind of source (a generator, MovingAI maps, images, ROS maps, a planning dataset).
    map: MapSpec
    min_distance: int
    max_distance: int | None
    budget: Budget
    planner_config: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: Extra folders relative map paths are looked up in (--maps-dir, then $GRIDBENCH_MAPS).
    maps_dirs: tuple[Path, ...] = ()
    #: The movement model (``gridbench.moves``): "4" (default), "octile" or "moore".
    moves: str = "4"
    #: The suite's data as parsed from its file (``parse_suite``), as JSON text: what
    #: ``content_text`` starts from. Not part of the hash, equality or repr.
    as_written: str = field(default="", compare=False, repr=False)

    @property
    def source(self) -> str:
        """The kind of map source (``map.source``): "generator", "movingai", "images", "ros"
        or "planning-dataset"."""
        return self.map.kind

    @property
    def maps(self) -> MapSource | None:
        """The map files' section (a ``MapSource``); None for generator suites."""
        return self.map if isinstance(self.map, MapSource) else None

    @property
    def generator(self) -> str | None:
        """The map generator's name; None for maps from files."""
        return self.map.generator

    @property
    def height(self) -> int | None:
        return self.map.height

    @property
    def width(self) -> int | None:
        return self.map.width

    @property
    def params(self) -> dict[str, Any]:
        """The generator's parameters (empty for maps from files)."""
        params = self.map.params
        return params if isinstance(params, dict) else dict(params)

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
        out = {
            "seed": self.seed,
            "count": self.requested_count,
            **self.map.hash_part(lambda: self._content_digest),
            "min_distance": self.min_distance,
            "max_distance": self.max_distance,
            "budget": self._budget_canonical(),
        }
        if self.moves != "4":
            out["moves"] = self.moves
        return out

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
        if self.map.from_files:
            return list(self._from_files[0])
        try:
            return list(self._draw()[0])  # generated maps: drawn again on every call
        except GridbenchError as exc:
            raise SuiteError(f"{self.path}: {exc}") from exc

    def _draw(self) -> tuple[Sequence[Any], Any]:
        return self.map.scenarios(
            lambda: self._maps,
            self.requested_count,
            self.seed,
            self.min_distance,
            self.max_distance,
            self.moves,
        )

    def distribution(self) -> dict[str, Any]:
        """What a learner trained for this suite must match: the map distribution and the step
        limit, not the evaluation seed, count or time limit (so a checkpoint serves a re-drawn or
        larger evaluation set). ``moves`` is there only when it is not the default ``4``, so
        the 4-connected distributions keep their hashes (and their shipped checkpoints)."""
        out = {
            **self.map.distribution(),
            "min_distance": self.min_distance,
            "max_distance": self.max_distance,
            "max_steps": self.budget.max_steps,
        }
        if self.moves != "4":
            out["moves"] = self.moves
        return out

    # --- the suite as run, stored with its runs (``runs.suite_content``) ----------------------

    def content_text(self) -> str:
        """The suite as run, as JSON text: enough to rebuild it without its file
        (``Suite.from_content``), which is what ``gridbench export`` does. It holds the file's
        data with the overrides applied (name, seed, movement model and planner settings as run,
        ``--checkpoint``, ``--config`` and ``--set`` included), the file's resolved path (map
        files are relative to its folder), the extra map folders (resolved) and the hash. Map
        files are not copied: a file source is described, not stored. Empty where the suite was
        not read from data (``as_written`` empty)."""
        if not self.as_written:
            return ""
        data = json.loads(self.as_written)
        data.update(name=self.name, seed=self.seed, moves=self.moves, planners=self.planner_config)
        content = {
            "format": CONTENT_FORMAT,
            "path": str(Path(self.path).resolve()),
            "hash": self.hash,
            "maps_dirs": [str(Path(folder).resolve()) for folder in self.maps_dirs],
            "suite": data,
        }
        return json.dumps(content, sort_keys=True, separators=(",", ":"), default=str)

    @classmethod
    def from_content(cls, text: str) -> Suite:
        """The suite ``content_text`` gave ``text``, validated as a suite file is (errors name
        the stored path). Nothing is read from disk: its hash is the stored one, checked for
        generated maps (drawn from the data alone); a file source's maps are read only where
        asked for (``scenarios()``). ``SuiteError`` with one line where ``text`` is no such
        content."""
        try:
            content = loads_json(text)
        except (TypeError, ValueError) as exc:
            raise SuiteError(f"stored suite content is not JSON: {exc}") from None
        if not isinstance(content, dict) or content.get("format") != CONTENT_FORMAT:
            raise SuiteError(f"stored suite content is not of format {CONTENT_FORMAT}")
        path, stored_hash = content.get("path"), content.get("hash")
        maps_dirs = content.get("maps_dirs", [])
        if not isinstance(path, str) or not path or not isinstance(stored_hash, str):
            raise SuiteError("stored suite content has no path or hash")
        if not isinstance(maps_dirs, list) or not all(isinstance(d, str) for d in maps_dirs):
            raise SuiteError(f"{path}: stored suite content: maps_dirs must be a list of paths")
        suite = replace(
            parse_suite(content.get("suite"), Path(path)),
            maps_dirs=tuple(Path(d) for d in maps_dirs),
        )
        if suite.maps is None:
            if suite.hash != stored_hash:
                raise SuiteError(
                    f"{path}: stored suite content gives hash {suite.hash}, not its stored "
                    f"{stored_hash}"
                )
        else:
            suite.__dict__["hash"] = stored_hash  # the cached_property's value: no file read
        return suite

    # --- overrides (``gridbench run --seed/--moves/--maps-dir/--checkpoint``) -----------------

    def with_seed(self, seed: int) -> Suite:
        """The same suite drawn from another seed (``--seed``): an integer in [0, 2**63 - 1]."""
        _check_seed(seed)
        return replace(self, seed=int(seed))

    def with_moves(self, moves: str) -> Suite:
        """The same maps under another movement model (``gridbench run --moves``): a new hash,
        and scenarios whose optimum is taken under ``moves``."""
        return replace(self, moves=check_moves(moves, "--moves"))

    def with_maps_dirs(self, maps_dirs: Sequence[str | Path] | str | Path) -> Suite:
        """The same suite with other extra map folders (``--maps-dir``; ``$GRIDBENCH_MAPS`` is
        kept last)."""
        from gridbench.maps.files import env_maps_dirs
        from gridbench.safe_yaml import check_name

        if isinstance(maps_dirs, str | Path):  # one folder
            maps_dirs = [maps_dirs]
        for folder in maps_dirs:
            check_name(folder, "--maps-dir")
        dirs = tuple(Path(d).expanduser() for d in maps_dirs) + env_maps_dirs()
        return replace(self, maps_dirs=dirs)

    def with_planner_config(self, planner: str, settings: Mapping[str, Any]) -> Suite:
        """``settings`` merged into planner ``planner``'s section (over the suite's)."""
        config = {name: dict(cfg) for name, cfg in self.planner_config.items()}
        config.setdefault(planner, {}).update(settings)
        return replace(self, planner_config=config)

    def with_checkpoints(self, checkpoints: Checkpoints) -> Suite:
        """``--checkpoint NAME=PATH``: each merged into planner NAME's config as its
        ``checkpoint`` (an absolute path); NAME must be a registered planner, not a family (a
        typo would silently run the shipped weights), and PATH a file. ``checkpoints``: planner
        names to files, or the ``NAME=PATH`` texts of the flags (a later NAME wins)."""
        from gridbench import registry

        pairs = _checkpoint_pairs(checkpoints)
        if not pairs:
            return self
        known = set(registry.names(expand_families=False))
        suite = self
        for name, path in pairs.items():
            if name.endswith(registry.FAMILY_SUFFIX):
                raise GridbenchError(
                    f"--checkpoint {name}={path}: names a family of planners; name one planner"
                )
            if not planner_registered(name, known):
                raise unregistered_planner(name, known, f"--checkpoint {name}={path}")
            try:
                check_regular(path, "checkpoint")  # a folder, a device: said so
            except GridbenchError as exc:
                raise GridbenchError(f"--checkpoint {name}={exc}") from None
            if not Path(path).is_file():
                raise GridbenchError(f"--checkpoint {name}={path}: file not found")
            suite = suite.with_planner_config(name, {"checkpoint": str(Path(path).resolve())})
        return suite

    def with_overrides(
        self,
        *,
        maps_dirs: Sequence[str | Path] | str | Path | None = None,
        seed: int | None = None,
        moves: str | None = None,
        checkpoints: Checkpoints | None = None,
    ) -> Suite:
        """Every override at once, each left as the suite has it where None: the extra map
        folders (``--maps-dir``), the seed (``--seed``), the movement model (``--moves``) and
        learned planners' checkpoints (``--checkpoint NAME=PATH``), validated in that order
        with the messages of the ``with_*`` methods."""
        suite = self
        if maps_dirs is not None:
            suite = suite.with_maps_dirs(maps_dirs)
        if seed is not None:
            suite = suite.with_seed(seed)
        if moves is not None:
            suite = suite.with_moves(moves)
        if checkpoints:
            suite = suite.with_checkpoints(checkpoints)
        return suite

    # --- maps and scenarios -------------------------------------------------------------------

    def roots(self) -> list[Path]:
        """The folders relative map paths are looked up in, in order."""
        return [self.path.parent, *self.maps_dirs]

    def map_files(self) -> list:
        """The resolved maps of a file source (``MapFile``: name, path, grid, .scen files)."""
        return list(self._maps)

    def scenario_report(self):
        """What building the scenarios from map files did (a
        ``gridbench.scenarios.ScenarioReport``); None for generator suites."""
        return self._from_files[1] if self.map.from_files else None

    def describe_maps(self) -> str:
        """One line saying where the maps come from (reads no file)."""
        return self.map.describe()

    def listing(self) -> tuple[str, str, str]:
        """``gridbench suites``' cells for this suite: the maps (a generator's name or the kind
        of files), their size (or how many file entries), the scenarios (``.scen`` where
        they are as many as the files hold). Reads no map file."""
        return self.map.listing(lambda: self.count, self.requested_count)

    @cached_property
    def _maps(self) -> list:
        from gridbench.maps import files

        try:
            return files.load_maps(self.map, self.roots())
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
        assert self.map.from_files
        self._maps  # noqa: B018  read first: an error reading them names the suite file once
        try:
            scenarios, report = self._draw()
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


def planner_registered(name: str, known: set[str]) -> bool:
    """Whether ``name`` is a registered planner, a registered family (``ompl:*``) or may be a
    member of one (``ompl:RRT``: members are known only once a family is loaded, which is not
    done for this check). ``known``: ``registry.names(expand_families=False)``."""
    from gridbench.registry import FAMILY_SUFFIX

    if name in known:
        return True
    prefix, sep, _ = name.partition(":")
    return bool(sep) and prefix + FAMILY_SUFFIX in known


def unregistered_planner(name: str, known: set[str], what: str) -> GridbenchError:
    """The error for ``name``, no registered planner, with the closest names."""
    plain = sorted(known)
    return GridbenchError(
        f"{what}: no planner {name!r} is registered{close_matches(name, plain, quote=True)} "
        "(`gridbench planners` lists them)"
    )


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
            self.encodable(key, f"{where}: key")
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
        self.encodable(value, where)
        return value

    def encodable(self, value: str, where: str) -> None:
        """``value`` must be text UTF-8 can hold (stored, hashed and printed as UTF-8): a lone
        surrogate (``"\\ud800"`` in YAML) is refused, naming ``where``."""
        try:
            value.encode("utf-8")
        except UnicodeEncodeError as exc:
            bad = value[exc.start : exc.end]
            raise self.fail(
                f"{where} must be text UTF-8 can encode, got {_shown(value)!r} (the lone "
                f"surrogate {bad!r})"
            ) from None


def _check_texts(r: _Reader, value: Any, where: str) -> None:
    """Every string in ``value`` (keys too) is text UTF-8 can hold (``_Reader.encodable``),
    else the error names its field (``map.generator``, ``planners.astar.names[0]``)."""
    if isinstance(value, str):
        r.encodable(value, where or "the suite")
    elif isinstance(value, list):
        for i, item in enumerate(value):
            _check_texts(r, item, f"{where}[{i}]")
    elif isinstance(value, dict):
        for key, item in value.items():
            if isinstance(key, str):
                r.encodable(key, f"{where}: key" if where else "the suite: key")
            field = f"{where}.{key}" if where else str(key)
            _check_texts(r, item, field)


def _shown(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _check_json(r: _Reader, value: Any, where: str) -> None:
    """``value`` (a planner's config) holds JSON values only: mappings with string keys, lists,
    strings, finite numbers, booleans and null. A config is part of a run's identity as its
    canonical JSON, so a YAML set, date or binary (which JSON has not, and whose text may differ
    from one run to the next) is refused instead of being turned into text."""
    if isinstance(value, str):
        r.encodable(value, where)
        return
    if value is None or isinstance(value, bool | int):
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
            r.encodable(key, f"{where}: key")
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


def load_suite(
    suite: str | Path,
    maps_dirs: Sequence[str | Path] | str | Path = (),
    *,
    seed: int | None = None,
    moves: str | None = None,
    checkpoints: Checkpoints | None = None,
) -> Suite:
    """Read and validate a suite: a YAML file's path, or a shipped suite's name (module doc).

    ``maps_dirs``: extra folders for relative map paths (after the suite's own folder, before
    ``$GRIDBENCH_MAPS``). The other overrides are ``Suite.with_overrides``' (None: the
    suite's own): ``seed``, ``moves``, ``checkpoints`` (planner name to checkpoint file). The
    override values that need no suite (the seed, the map folders' names) are checked before
    the file is read.
    """
    from gridbench.safe_yaml import check_name

    check_name(suite, "suite")
    if isinstance(maps_dirs, str | Path):
        maps_dirs = [maps_dirs]
    for folder in maps_dirs:
        check_name(folder, "--maps-dir")
    if seed is not None:
        _check_seed(seed)
    path = suite_file(suite)
    check_name(path, "suite")  # a shipped name resolves to a file under gridbench's folder
    try:
        data = load_yaml(path, "suite")
    except GridbenchError as exc:
        raise SuiteError(str(exc)) from None
    return parse_suite(data, path).with_overrides(
        maps_dirs=maps_dirs, seed=seed, moves=moves, checkpoints=checkpoints
    )


def _checkpoint_pairs(checkpoints: Checkpoints) -> dict[str, str | Path]:
    """``checkpoints`` as planner name to file; ``NAME=PATH`` texts are split (one line naming
    the flag when one is not)."""
    if isinstance(checkpoints, Mapping):
        return dict(checkpoints)
    if isinstance(checkpoints, str):
        checkpoints = [checkpoints]
    out: dict[str, str | Path] = {}
    for value in checkpoints:
        key, sep, rest = value.partition("=")
        if not sep or not key.strip() or not rest.strip():
            raise GridbenchError(f"--checkpoint wants NAME=VALUE, got {value!r}")
        out[key.strip()] = rest.strip()
    return out


def _check_seed(seed: Any) -> None:
    """``seed`` (``--seed``) is an integer in [0, 2**63 - 1], or one line naming the flag."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise GridbenchError(f"--seed must be an integer, got {seed!r}")
    if not 0 <= seed <= SEED_MAX:
        raise GridbenchError(f"--seed must be in [0, 2**63 - 1], got {seed}")


def parse_suite(data: Any, path: Path) -> Suite:
    """Validate already-parsed suite data (``path`` is used for messages and the default name)."""
    r = _Reader(path)
    if data is None:
        raise r.fail("the suite file is empty")
    top = r.mapping(data, "the suite", TOP_KEYS)
    name = r.string(top.get("name", path.stem), "name")
    _check_texts(r, top, "")
    description = r.string(top.get("description", ""), "description")
    seed = r.integer(top.get("seed", 0), "seed", 0, SEED_MAX)
    count = r.integer(top.get("count", 100), "count", 1, MAX_COUNT)

    if "map" not in top:
        raise r.fail("missing key 'map'")
    map_section = r.mapping(top["map"], "map", None)
    spec = source_kind(r, map_section).parse(r, map_section, count)
    requested_count = spec.check_count(r, count, "count" in top)

    scen = r.mapping(top.get("scenario"), "scenario", SCENARIO_KEYS)
    spec.check_scenario(r, scen)
    lowest = spec.lowest_min_distance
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
    spec.check_distances(r, min_distance, max_distance)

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
        requested_count=requested_count,
        map=spec,
        min_distance=min_distance,
        max_distance=max_distance,
        budget=Budget(
            time_s=time_s,
            max_steps=max_steps,
            train_episodes=train_episodes,
            prepare_s=prepare_s,
        ),
        planner_config=planner_config,
        moves=moves,
        as_written=_as_json(top),
    )


def _as_json(data: dict[str, Any]) -> str:
    """Parsed suite data as JSON text (``Suite.as_written``); empty where it has a value JSON
    cannot hold (a key that is no string, a number JSON has not), where the text would not give
    the same data back."""
    try:
        text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError, RecursionError):
        return ""
    return text if json.loads(text) == data else ""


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
