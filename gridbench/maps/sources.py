"""Map sources: a suite's ``map:`` section as one typed object per kind of source.

Every kind of source (``map.source`` in a suite) is one class behind one interface,
``MapSpec``; ``SOURCES`` maps the kind's name to its class:

- ``generator`` (``GeneratorSource``): maps drawn by a map generator
  (``gridbench.maps.generators``), one per scenario;
- ``movingai`` (``MovingAISource``): MovingAI ``.map`` files, with or without ``.scen`` files;
- ``images`` (``ImageSource``): occupancy images;
- ``ros`` (``RosSource``): ROS map_server maps (a YAML file and the image it names);
- ``planning-dataset`` (``PlanningDatasetSource``): one ``.npz`` file of a GPPN / Neural A*
  dataset, many maps.

A class owns its part of the suite's YAML schema (known keys, defaults), its validation (errors
name the suite file and the field, through the suite's reader), how its maps are read, how its
scenarios are drawn (by ``gridbench.scenarios``: seeded per index on generated maps or on map
files, ``.scen`` lines, or a planning dataset's draws), its part of the suite's canonical form
(the hash), of its ``distribution()``, and its one-line description. ``gridbench.suite.Suite``
holds one of them (``Suite.map``) and asks it; nothing else tells the kinds apart by name.

The four file sources share ``MapSource`` (file entries as written, ``.scen`` patterns, options;
nothing resolved or read until ``load_maps``); where their files are looked up is
``gridbench.maps.files``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from gridbench.errors import GridbenchError, close_matches
from gridbench.maps import files as _files
from gridbench.maps.mapfile import MapFile

if TYPE_CHECKING:
    from gridbench.scenarios import ScenarioReport

#: The largest side of a generated map.
MAX_SIDE = 4096
#: The most scenarios a suite may ask for.
MAX_COUNT = 10_000_000
#: The most memory the maps of a generator suite's scenarios may take (each scenario holds its
#: own ``height x width`` grid of one byte a cell): checked before any is generated.
MAX_SCENARIO_BYTES = 2 * 1024**3
#: What a scenario costs besides its map's cells, in bytes (measured 1.7 KB with tracemalloc
#: on 2x2 maps: the Scenario, its id and origin strings, its grid's array header, and the
#: lists that hold them): counted in that estimate, so that a huge ``count`` of tiny maps is
#: refused up front too.
SCENARIO_OVERHEAD_BYTES = 2048
#: The keys of a generator's ``map:`` section besides the generator's parameters.
MAP_KEYS = {"generator", "size"}
#: The keys every file source's ``map:`` section may have besides its options (``scen`` and
#: ``per_map`` only for MovingAI maps).
FILE_MAP_KEYS = {"source", "files", "scen", "per_map"}


class Reader(Protocol):
    """What a source reads its ``map:`` section with: ``gridbench.suite``'s reader, whose
    errors start with the suite file's name."""

    def fail(self, message: str) -> GridbenchError: ...

    def string(self, value: Any, where: str) -> str: ...

    def integer(self, value: Any, where: str, low: int, high: int) -> int: ...


#: Draws a suite's scenarios: ``(maps, count, seed, min_distance, max_distance, moves)``.
Scenarios = tuple[Sequence[Any], "ScenarioReport | None"]


class MapSpec(ABC):
    """Where a suite's maps come from (one subclass per ``map.source``)."""

    #: The name of the kind in a suite file (``map.source``).
    kind: ClassVar[str]
    #: Whether the maps are files (read once, part of the hash by content; the scenarios drawn
    #: on them are kept, and a ``ScenarioReport`` says what drawing them did).
    from_files: ClassVar[bool] = True

    @classmethod
    @abstractmethod
    def parse(cls, r: Reader, section: dict[str, Any], count: int) -> MapSpec:
        """The validated ``map:`` section (``count``: the suite's, for its memory estimate)."""

    def check_count(self, r: Reader, count: int, given: bool) -> int | None:
        """The suite's requested count (``given``: whether the file set ``count``); None where
        the source's scenarios are as many as its files hold."""
        return count

    @property
    def lowest_min_distance(self) -> int:
        """The smallest ``scenario.min_distance`` (and its default)."""
        return 1

    def check_scenario(self, r: Reader, scenario: Mapping[str, Any]) -> None:
        """Refuses ``scenario:`` keys that do not apply to this source."""
        return None

    def check_distances(self, r: Reader, min_distance: int, max_distance: int | None) -> None:
        """Refuses distance limits no map of this source can meet."""
        return None

    @abstractmethod
    def hash_part(self, content: Callable[[], str]) -> dict[str, Any]:
        """This source's part of the suite's canonical form. ``content``: the digest of the
        files read (reads them)."""

    def distribution(self) -> dict[str, Any]:
        """This source's part of the suite's ``distribution()`` (what a learner must match)."""
        return {"generator": None, "height": None, "width": None, "params": {}}

    @abstractmethod
    def describe(self) -> str:
        """One line saying where the maps come from (reads no file)."""

    @abstractmethod
    def load_maps(self, roots: Sequence[Path]) -> list[MapFile]:
        """Resolve and read the maps (``GridbenchError`` when they cannot be)."""

    @abstractmethod
    def scenarios(
        self,
        maps: Callable[[], Sequence[MapFile]],
        count: int | None,
        seed: int,
        min_distance: int,
        max_distance: int | None,
        moves: str,
    ) -> Scenarios:
        """The suite's scenarios and the report of drawing them (None for generated maps).
        ``maps``: the suite's loaded maps (read on the first call)."""

    @abstractmethod
    def listing(self, count: Callable[[], int], requested: int | None) -> tuple[str, str, str]:
        """``gridbench suites``' cells for this source: maps, size, scenarios (``count``: the
        suite's, which may read the files; ``requested``: the suite's ``count`` as given)."""

    #: A generator's setting (``GeneratorSource``); None (``params`` empty) for map files.
    generator: str | None
    height: int | None
    width: int | None
    params: Mapping[str, Any]


# --- generated maps ----------------------------------------------------------------------------


@dataclass(frozen=True)
class GeneratorSource(MapSpec):
    """Maps from a map generator: ``map.generator``, ``map.size`` and its parameters."""

    kind: ClassVar[str] = "generator"
    from_files: ClassVar[bool] = False

    generator: str
    height: int
    width: int
    params: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def parse(cls, r: Reader, section: dict[str, Any], count: int) -> GeneratorSource:
        section = {k: v for k, v in section.items() if k != "source"}
        if "generator" not in section:
            raise r.fail("missing key 'map.generator'")
        generator = r.string(section["generator"], "map.generator")
        if "size" not in section:
            raise r.fail("missing key 'map.size'")
        height, width = _size(r, section["size"])
        needed = count * (height * width + SCENARIO_OVERHEAD_BYTES)
        if needed > MAX_SCENARIO_BYTES:
            raise r.fail(
                f"count {count} x map.size {height}x{width}: the scenarios would take "
                f"{needed / 1024**3:.1f} GiB (their maps, and about {SCENARIO_OVERHEAD_BYTES} "
                f"bytes each besides; at most {MAX_SCENARIO_BYTES / 1024**3:.0f} GiB); "
                "lower count or map.size"
            )
        params = {k: v for k, v in section.items() if k not in MAP_KEYS}
        _check_generator(r, generator, params, height, width)
        return cls(generator=generator, height=height, width=width, params=params)

    def check_distances(self, r: Reader, min_distance: int, max_distance: int | None) -> None:
        if min_distance > self.height * self.width:
            raise r.fail(
                f"scenario.min_distance {min_distance} cannot fit on a "
                f"{self.height}x{self.width} map"
            )

    def hash_part(self, content: Callable[[], str]) -> dict[str, Any]:
        return self.distribution()

    def distribution(self) -> dict[str, Any]:
        return {
            "generator": self.generator,
            "height": self.height,
            "width": self.width,
            "params": self.params,
        }

    def describe(self) -> str:
        return f"{self.generator} {self.height}x{self.width} {self.params}"

    def load_maps(self, roots: Sequence[Path]) -> list[MapFile]:
        raise GridbenchError("a generator suite has no map files")

    def scenarios(
        self,
        maps: Callable[[], Sequence[MapFile]],
        count: int | None,
        seed: int,
        min_distance: int,
        max_distance: int | None,
        moves: str,
    ) -> Scenarios:
        from gridbench.scenarios import generate_scenarios

        assert count is not None
        drawn = generate_scenarios(
            self.generator,
            self.params,
            self.height,
            self.width,
            count,
            seed,
            min_distance=min_distance,
            max_distance=max_distance,
            moves=moves,
        )
        return drawn, None

    def listing(self, count: Callable[[], int], requested: int | None) -> tuple[str, str, str]:
        return str(self.generator), f"{self.height}x{self.width}", str(count())


def _size(r: Reader, value: Any) -> tuple[int, int]:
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
    r: Reader, generator: str, params: dict[str, Any], height: int, width: int
) -> None:
    """Check the generator name and its parameters by drawing one map with a throwaway rng."""
    from gridbench.maps.generators import GENERATOR_PARAMS, GENERATORS

    if generator not in GENERATORS:
        names = sorted(GENERATORS)
        raise r.fail(
            f"map.generator: unknown generator {generator!r}"
            f"{close_matches(generator, names, quote=True)} (known: {', '.join(names)})"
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


# --- map files ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class MapSource(MapSpec):
    """Maps from files: the ``map:`` section as written (file entries, .scen patterns,
    options; nothing resolved or read yet). One subclass per kind of file."""

    #: The options of this kind of file, with their defaults (all part of the hash).
    OPTIONS: ClassVar[dict[str, Any]] = {}
    #: File name endings a folder entry of ``files`` picks up.
    SUFFIXES: ClassVar[tuple[str, ...]] = ()
    #: Whether ``map.scen`` and ``map.per_map`` are keys of this source.
    HAS_SCEN: ClassVar[bool] = False
    # No generator setting: maps from files (class attributes, not dataclass fields).
    generator = None
    height = None
    width = None
    params = MappingProxyType({})

    files: tuple[str, ...]
    scen: tuple[str, ...] = ()
    per_map: int | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    #: The options the suite file set itself (the others are defaults); not part of the
    #: hash, only for telling an option that does nothing apart from a default.
    given: frozenset[str] = field(default=frozenset(), compare=False)

    @property
    def sampled(self) -> bool:
        """True when start and goal are drawn by gridbench.scenarios (no .scen files)."""
        return not self.scen

    @property
    def suffixes(self) -> tuple[str, ...]:
        """File name endings a folder entry of ``files`` picks up."""
        return self.SUFFIXES

    @classmethod
    def parse(cls, r: Reader, section: dict[str, Any], count: int) -> MapSource:
        kind = cls.kind
        defaults = cls.OPTIONS
        known = FILE_MAP_KEYS | set(defaults)
        if not cls.HAS_SCEN:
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
        cls.check_options(r, options, section)
        return cls(
            files=files,
            scen=scen,
            per_map=per_map,
            options=options,
            given=frozenset(k for k in defaults if k in section),
        )

    @classmethod
    def check_options(cls, r: Reader, options: dict[str, Any], section: dict[str, Any]) -> None:
        """Refuses option values this kind of file cannot use (``section``: as written)."""
        return None

    def check_count(self, r: Reader, count: int, given: bool) -> int | None:
        needed = count * SCENARIO_OVERHEAD_BYTES  # the maps' size is known once they are read
        if self.sampled and needed > MAX_SCENARIO_BYTES:
            raise r.fail(
                f"count {count}: the scenarios would take {needed / 1024**3:.1f} GiB (about "
                f"{SCENARIO_OVERHEAD_BYTES} bytes each besides their maps; at most "
                f"{MAX_SCENARIO_BYTES / 1024**3:.0f} GiB); lower count"
            )
        if self.sampled:
            return count
        if given:
            raise r.fail(
                "count: a suite with .scen files has one scenario per usable line; "
                "cap them per map with map.per_map instead"
            )
        return None

    @property
    def lowest_min_distance(self) -> int:
        # .scen lines are filtered by distance only when asked (0 keeps start == goal lines).
        return 1 if self.sampled else 0

    def canonical(self) -> dict[str, Any]:
        """The section as it enters the suite's hash."""
        return {
            "kind": self.kind,
            "files": list(self.files),
            "scen": list(self.scen),
            "per_map": self.per_map,
            "options": dict(sorted(self.options.items())),
        }

    def hash_part(self, content: Callable[[], str]) -> dict[str, Any]:
        return {"source": self.canonical(), "content": content()}

    def _how(self) -> str:
        """How the scenarios are drawn, for ``describe``."""
        return f"scen {', '.join(self.scen)}" if self.scen else "start/goal sampled"

    def describe(self) -> str:
        files = ", ".join(self.files[:3]) + (", ..." if len(self.files) > 3 else "")
        cap = f", at most {self.per_map} per map" if self.per_map else ""
        opts = ", ".join(f"{k}={v}" for k, v in sorted(self.options.items()) if v is not None)
        return f"{self.kind} [{files}] ({self._how()}{cap}{'; ' + opts if opts else ''})"

    def listing(self, count: Callable[[], int], requested: int | None) -> tuple[str, str, str]:
        n = len(self.files)  # entries: a folder or glob may stand for several maps
        size = f"{n} map{'' if n == 1 else 's'}"
        return self.kind, size, ".scen" if requested is None else str(count())

    def read(self, path: Path) -> tuple[np.ndarray, list[Path]]:
        """The grid of one map file and every file it was read from (for the content digest).
        An option the suite set itself (``given``) that does nothing for this file is an
        error."""
        raise NotImplementedError

    def load_maps(self, roots: Sequence[Path]) -> list[MapFile]:
        maps = []
        for path, scen in _files.resolve_files(self, roots):
            grid, read = self.read(path)
            maps.append(MapFile(_files.display_name(path, roots), path, grid, scen, (*read, *scen)))
        return maps

    def scenarios(
        self,
        maps: Callable[[], Sequence[MapFile]],
        count: int | None,
        seed: int,
        min_distance: int,
        max_distance: int | None,
        moves: str,
    ) -> Scenarios:
        from gridbench.scenarios import sampled_scenarios, scen_scenarios

        if self.sampled:
            assert count is not None
            return sampled_scenarios(maps(), count, seed, min_distance, max_distance, moves)
        return scen_scenarios(maps(), self.per_map, min_distance, max_distance, moves)


def _strings(r: Reader, value: Any, where: str) -> tuple[str, ...]:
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


@dataclass(frozen=True)
class MovingAISource(MapSource):
    """MovingAI ``.map`` files, with their ``.scen`` files (``map.scen``) or sampled pairs."""

    kind: ClassVar[str] = "movingai"
    OPTIONS: ClassVar[dict[str, Any]] = {"water": "blocked", "swamp": "free"}
    SUFFIXES: ClassVar[tuple[str, ...]] = (".map",)
    HAS_SCEN: ClassVar[bool] = True

    @classmethod
    def check_options(cls, r: Reader, options: dict[str, Any], section: dict[str, Any]) -> None:
        from gridbench.maps.movingai import POLICIES

        for key in ("water", "swamp"):
            if options[key] not in POLICIES:
                raise r.fail(
                    f"map.{key} must be one of {', '.join(POLICIES)}, got {options[key]!r}"
                )

    def read(self, path: Path) -> tuple[np.ndarray, list[Path]]:
        from gridbench.maps.movingai import read_map

        options = self.options
        return read_map(path, water=options["water"], swamp=options["swamp"]), [path]


def _check_raster_options(r: Reader, options: dict[str, Any]) -> None:
    """``unknown`` and ``downsample``, the options images and ROS maps share."""
    from gridbench.maps.image import UNKNOWN_POLICIES

    if options["unknown"] not in UNKNOWN_POLICIES:
        raise r.fail(
            f"map.unknown must be one of {', '.join(UNKNOWN_POLICIES)}, got {options['unknown']!r}"
        )
    downsample = options["downsample"]
    if isinstance(downsample, bool) or not isinstance(downsample, int) or downsample < 1:
        raise r.fail(f"map.downsample must be an integer >= 1, got {downsample!r}")


@dataclass(frozen=True)
class ImageSource(MapSource):
    """Occupancy images (``gridbench.maps.image``): thresholds, ``negate``, ``unknown``,
    ``downsample``."""

    kind: ClassVar[str] = "images"
    OPTIONS: ClassVar[dict[str, Any]] = {
        "threshold": None,
        "occupied_thresh": None,
        "free_thresh": None,
        "negate": False,
        "unknown": "blocked",
        "downsample": 1,
    }

    @property
    def suffixes(self) -> tuple[str, ...]:
        from gridbench.maps.image import IMAGE_SUFFIXES

        return tuple(IMAGE_SUFFIXES)

    @classmethod
    def check_options(cls, r: Reader, options: dict[str, Any], section: dict[str, Any]) -> None:
        from gridbench.maps.image import check_options

        _check_raster_options(r, options)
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

    def read(self, path: Path) -> tuple[np.ndarray, list[Path]]:
        from gridbench.maps.image import read_image

        options = self.options
        grid = read_image(
            path,
            options.get("threshold"),
            occupied_thresh=options.get("occupied_thresh"),
            free_thresh=options.get("free_thresh"),
            negate=bool(options.get("negate", False)),
            unknown=options.get("unknown", "blocked"),
            downsample=int(options.get("downsample", 1)),
        )
        return grid, [path]


@dataclass(frozen=True)
class RosSource(MapSource):
    """ROS map_server maps: a YAML file each and the image it names; ``unknown``,
    ``downsample``."""

    kind: ClassVar[str] = "ros"
    OPTIONS: ClassVar[dict[str, Any]] = {"unknown": "blocked", "downsample": 1}
    SUFFIXES: ClassVar[tuple[str, ...]] = (".yaml", ".yml")

    @classmethod
    def check_options(cls, r: Reader, options: dict[str, Any], section: dict[str, Any]) -> None:
        _check_raster_options(r, options)

    def read(self, path: Path) -> tuple[np.ndarray, list[Path]]:
        from gridbench.maps.image import read_ros_map

        options = self.options
        ros = read_ros_map(
            path, unknown=options.get("unknown", "blocked"), downsample=options.get("downsample", 1)
        )
        if "unknown" in self.given and not ros.has_unknown_band:
            raise GridbenchError(
                f"{path}: map.unknown does nothing for this map: its free_thresh equals its "
                f"occupied_thresh ({ros.occupied_thresh}), so every pixel is free or blocked "
                "(transparent ones blocked); leave map.unknown out"
            )
        return ros.grid, [path, ros.image]


@dataclass(frozen=True)
class PlanningDatasetSource(MapSource):
    """A GPPN / Neural A* planning dataset: one ``.npz`` file (``map.file``) and a ``split``;
    the dataset's goals, starts drawn from its distance bands (``gridbench.scenarios.planning``).
    """

    kind: ClassVar[str] = "planning-dataset"
    OPTIONS: ClassVar[dict[str, Any]] = {"split": None}
    SUFFIXES: ClassVar[tuple[str, ...]] = (".npz",)

    @classmethod
    def parse(cls, r: Reader, section: dict[str, Any], count: int) -> PlanningDatasetSource:
        from gridbench.maps.planning_dataset import SPLITS

        known = {"source", "file", "split"}
        unknown = sorted(set(section) - known)
        if unknown:
            hint = close_matches(unknown[0], sorted(known), quote=True)
            raise r.fail(
                f"unknown key {unknown[0]!r} in map for source {cls.kind!r}{hint} "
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
        return cls(files=(file,), options={"split": split})

    @property
    def file(self) -> str:
        """The dataset's ``.npz`` file as written (``map.file``)."""
        return self.files[0]

    @property
    def split(self) -> str:
        return str(self.options["split"])

    def check_scenario(self, r: Reader, scenario: Mapping[str, Any]) -> None:
        if scenario:
            raise r.fail(
                f"scenario.{sorted(scenario)[0]}: a planning-dataset suite draws its starts from "
                "the dataset's distance bands (55-70, 70-85, 85-100th percentile); distance "
                "limits do not apply"
            )

    def _how(self) -> str:
        return "the dataset's goals, starts sampled"

    def load_maps(self, roots: Sequence[Path]) -> list[MapFile]:
        """The maps of the dataset's split: one ``.npz`` file, many maps."""
        from gridbench.maps.planning_dataset import dataset_maps

        found = _files.resolve_entry(self.file, roots, self, "map.file")
        for path in found:
            _files.check_regular_file(path, "planning dataset", "map.file")
        if len(found) != 1:
            raise GridbenchError(
                f"map.file: {self.file!r} stands for {len(found)} files; a planning-dataset "
                "suite reads one"
            )
        return list(dataset_maps(found[0], self.split, _files.display_name(found[0], roots)))

    def scenarios(
        self,
        maps: Callable[[], Sequence[MapFile]],
        count: int | None,
        seed: int,
        min_distance: int,
        max_distance: int | None,
        moves: str,
    ) -> Scenarios:
        from gridbench.scenarios.planning import planning_scenarios

        assert count is not None
        return planning_scenarios(maps(), count, seed, moves)  # type: ignore[arg-type]


#: Every kind of map source by its name in a suite file (``map.source``), in the order
#: messages list them.
SOURCES: dict[str, type[MapSpec]] = {
    cls.kind: cls
    for cls in (GeneratorSource, MovingAISource, ImageSource, RosSource, PlanningDatasetSource)
}
#: Where a suite's maps can come from: ``map.generator`` (gridbench.maps.generators), or
#: ``map.source`` files of one of the other kinds.
MAP_SOURCES = tuple(SOURCES)
#: The options of every file source, with their defaults.
MAP_SOURCE_OPTIONS: dict[str, dict[str, Any]] = {
    kind: dict(cls.OPTIONS) for kind, cls in SOURCES.items() if issubclass(cls, MapSource)
}


def source_kind(r: Reader, section: Mapping[str, Any]) -> type[MapSpec]:
    """The class of the source a ``map:`` section names: ``map.source``, or a generator's
    where the section names ``map.generator`` and no source."""
    default = GeneratorSource.kind if "generator" in section else None
    kind = section.get("source", default)
    if kind is None:
        raise r.fail("missing key 'map.generator' (or 'map.source' for maps from files)")
    kind = r.string(kind, "map.source")
    if kind not in SOURCES:
        raise r.fail(
            f"map.source: unknown source {kind!r}{close_matches(kind, MAP_SOURCES, quote=True)}"
            f" (known: {', '.join(MAP_SOURCES)})"
        )
    return SOURCES[kind]
