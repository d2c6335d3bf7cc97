"""Map sources of a suite that come from files: MovingAI maps, folders of images, ROS map YAMLs.

A ``FileSource`` is what a suite's ``map:`` section says (file names as written, options); turning
it into scenarios takes *roots*, the folders relative paths are looked up in: the suite file's
folder, then every ``--maps-dir``, then every folder of ``$GRIDBENCH_MAPS`` (``os.pathsep``
separated). An entry of ``files`` is a file, a folder (every map file in it: ``*.map``, images,
``*.yaml``/``*.yml``) or a glob pattern; the first root where it exists (or matches) wins.

Scenarios come from one of two places:

- MovingAI ``.scen`` files (``scen`` patterns; ``{stem}`` is the map's file name without
  ``.map``, ``{name}`` with it): every line, in file order, up to ``per_map`` per map. A line
  whose start or goal is blocked under the suite's water/swamp rule, or whose cells are not
  4-connected reachable from each other, is *skipped* and counted in the ``SourceReport`` (a
  MovingAI pair is always reachable with 8-connected moves without corner cutting, which on the
  same cells means 4-connected reachable, so only water and swamp can cause this). ``optimal`` is
  the 4-connected BFS optimum; the ``.scen`` length stays in ``Scenario.octile_optimal``.
- our sampler (no ``scen``; the only way for images and ROS maps): scenario ``i`` lies on map
  ``i mod len(maps)`` and draws start and goal from ``SeedSequence(seed, spawn_key=(i,))`` exactly
  as ``gridbench.scenarios.sample_start_goal`` does for generated maps.
"""

from __future__ import annotations

import glob
import hashlib
import os
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import Any

import numpy as np

from gridbench.errors import GridbenchError
from gridbench.oracle import shortest_path_length
from gridbench.scenarios import Scenario, sample_start_goal, scenario_id

#: Where a suite's maps can come from ("generator" is gridbench.maps.generators).
SOURCE_KINDS = ("generator", "movingai", "images", "ros")
#: The options of every file source, with their defaults.
SOURCE_OPTIONS: dict[str, dict[str, Any]] = {
    "movingai": {"water": "blocked", "swamp": "free"},
    "images": {
        "threshold": None,
        "occupied_thresh": None,
        "free_thresh": None,
        "negate": False,
        "unknown": "blocked",
        "downsample": 1,
    },
    "ros": {"unknown": "blocked", "downsample": 1},
}
#: File name endings a folder entry picks up, per source.
FOLDER_SUFFIXES: dict[str, tuple[str, ...]] = {
    "movingai": (".map",),
    "ros": (".yaml", ".yml"),
}
#: Environment variable with extra map folders.
MAPS_ENV = "GRIDBENCH_MAPS"
#: Sampling rounds (each of ``scenarios.MAX_START_TRIES`` starts) before a map is given up.
MAX_SAMPLE_ROUNDS = 20

SKIP_BLOCKED = "start or goal on a blocked cell"
SKIP_UNREACHABLE = "not 4-connected reachable"
SKIP_DISTANCE = "BFS distance outside scenario.min_distance..max_distance"
SKIP_DUPLICATE = "duplicate of an earlier start/goal on the same map"


def env_maps_dirs() -> tuple[Path, ...]:
    """The folders listed in ``$GRIDBENCH_MAPS``."""
    value = os.environ.get(MAPS_ENV, "")
    return tuple(Path(p).expanduser() for p in value.split(os.pathsep) if p.strip())


@dataclass(frozen=True)
class FileSource:
    """A suite's file-based map source, as written in the suite (nothing resolved yet)."""

    kind: str
    files: tuple[str, ...]
    scen: tuple[str, ...] = ()
    per_map: int | None = None
    options: Mapping[str, Any] = field(default_factory=dict)

    @property
    def sampled(self) -> bool:
        """True when start and goal are drawn by our sampler (no .scen files)."""
        return not self.scen

    def canonical(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "files": list(self.files),
            "scen": list(self.scen),
            "per_map": self.per_map,
            "options": dict(sorted(self.options.items())),
        }

    def describe(self) -> str:
        files = ", ".join(self.files[:3]) + (", ..." if len(self.files) > 3 else "")
        how = f"scen {', '.join(self.scen)}" if self.scen else "start/goal sampled"
        cap = f", at most {self.per_map} per map" if self.per_map else ""
        opts = ", ".join(f"{k}={v}" for k, v in sorted(self.options.items()) if v is not None)
        return f"{self.kind} [{files}] ({how}{cap}{'; ' + opts if opts else ''})"


@dataclass(frozen=True, eq=False)
class MapFile:
    """One resolved map: where it is, its grid, and its .scen files (MovingAI with scen)."""

    name: str
    path: Path
    grid: np.ndarray
    scen: tuple[Path, ...] = ()
    files: tuple[Path, ...] = ()


@dataclass
class SourceReport:
    """What building the scenarios did: lines read, used, and skipped (by reason)."""

    maps: int = 0
    lines: int = 0
    used: int = 0
    skipped: Counter = field(default_factory=Counter)

    def describe(self) -> str:
        maps = f"{self.maps} map{'' if self.maps == 1 else 's'}"
        if not self.lines:
            return f"{maps}, {self.used} scenarios sampled"
        total = sum(self.skipped.values())
        text = f"{maps}, {self.lines} .scen lines, {self.used} used, {total} skipped"
        if total:
            reasons = "; ".join(f"{n} {why}" for why, n in sorted(self.skipped.items()))
            text += f" ({reasons})"
        return text


def _has_magic(text: str) -> bool:
    return any(ch in text for ch in "*?[")


def _expand(candidate: Path, kind: str) -> list[Path]:
    """A folder becomes the map files in it (sorted); a file stays itself."""
    if not candidate.is_dir():
        return [candidate]
    if kind == "images":
        from gridbench.maps.image import IMAGE_SUFFIXES

        suffixes: tuple[str, ...] = IMAGE_SUFFIXES
    else:
        suffixes = FOLDER_SUFFIXES[kind]
    return sorted(p for p in candidate.iterdir() if p.is_file() and p.suffix.lower() in suffixes)


def _roots_text(roots: Sequence[Path]) -> str:
    return ", ".join(str(r) for r in roots) or "(no folders)"


def resolve_entry(entry: str, roots: Sequence[Path], kind: str, where: str) -> list[Path]:
    """The files one ``files`` entry stands for; ``GridbenchError`` when there are none."""
    try:
        return _resolve_entry(entry, roots, kind, where)
    except (OSError, ValueError) as exc:  # e.g. a name too long, or with a NUL byte
        raise GridbenchError(f"{where}: cannot look up {entry!r}: {exc}") from None


def _resolve_entry(entry: str, roots: Sequence[Path], kind: str, where: str) -> list[Path]:
    path = Path(entry).expanduser()
    bases = [None] if path.is_absolute() else list(roots)
    for base in bases:
        candidate = path if base is None else base / path
        if _has_magic(entry):
            matches = sorted(Path(p) for p in glob.glob(str(candidate)))
            found = [f for m in matches for f in _expand(m, kind)]
        elif candidate.exists():
            found = _expand(candidate, kind)
            if not found:
                raise GridbenchError(f"{where}: folder {candidate} holds no {kind} map files")
        else:
            continue
        if found:
            return found
    raise GridbenchError(
        f"{where}: {entry!r} not found in {_roots_text(roots if bases != [None] else [])}; "
        f"point --maps-dir (or ${MAPS_ENV}) at the folder that holds it"
    )


def _scen_name(pattern: str, map_path: Path) -> str:
    return pattern.replace("{stem}", map_path.stem).replace("{name}", map_path.name)


def resolve_scen(pattern: str, map_path: Path, roots: Sequence[Path], where: str) -> Path:
    """The .scen file of ``map_path`` for ``pattern``: beside the map, else in the roots."""
    name = Path(_scen_name(pattern, map_path)).expanduser()
    if name.is_absolute():
        candidates = [name]
    else:
        candidates = [map_path.parent / name, *(root / name for root in roots)]
    for candidate in candidates:
        try:
            if candidate.is_file():
                return candidate
        except (OSError, ValueError) as exc:
            raise GridbenchError(f"{where}: cannot look up {str(name)!r}: {exc}") from None
    raise GridbenchError(
        f"{where}: scenario file {str(name)!r} for {map_path.name} not found beside the map or "
        f"in {_roots_text(roots)}; point --maps-dir (or ${MAPS_ENV}) at the folder that holds it"
    )


def resolve_files(source: FileSource, roots: Sequence[Path]) -> list[tuple[Path, tuple[Path, ...]]]:
    """Every map file of ``source`` (duplicates dropped, order kept) with its .scen files."""
    seen: set[Path] = set()
    out = []
    for i, entry in enumerate(source.files):
        for path in resolve_entry(entry, roots, source.kind, f"map.files[{i}]"):
            key = path.resolve()
            if key in seen:
                continue
            seen.add(key)
            scen = tuple(
                resolve_scen(pattern, path, roots, f"map.scen[{j}]")
                for j, pattern in enumerate(source.scen)
            )
            out.append((path, scen))
    return out


def _load_grid(kind: str, path: Path, options: Mapping[str, Any]) -> tuple[np.ndarray, list[Path]]:
    """The grid of one map file and every file it was read from (for the content digest)."""
    if kind == "movingai":
        from gridbench.maps.movingai import read_map

        return read_map(path, water=options["water"], swamp=options["swamp"]), [path]
    if kind == "images":
        from gridbench.maps.image import read_image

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
    if kind == "ros":
        from gridbench.maps.image import read_ros_map

        ros = read_ros_map(
            path, unknown=options.get("unknown", "blocked"), downsample=options.get("downsample", 1)
        )
        return ros.grid, [path, ros.image]
    raise GridbenchError(f"unknown map source {kind!r}; known: {', '.join(SOURCE_KINDS[1:])}")


def load_maps(source: FileSource, roots: Sequence[Path]) -> list[MapFile]:
    """Resolve and read every map of ``source``."""
    maps = []
    for path, scen in resolve_files(source, roots):
        grid, files = _load_grid(source.kind, path, source.options)
        maps.append(MapFile(_display_name(path, roots), path, grid, scen, (*files, *scen)))
    return maps


def _display_name(path: Path, roots: Sequence[Path]) -> str:
    for root in roots:
        try:
            return str(PurePath(path).relative_to(root))
        except ValueError:
            continue
    return path.name


def content_digest(maps: Sequence[MapFile]) -> str:
    """sha256 over the bytes of every file the maps were read from, in order."""
    digest = hashlib.sha256()
    for m in maps:
        for path in m.files:
            try:
                data = path.read_bytes()
            except OSError as exc:
                raise GridbenchError(f"{path}: cannot read: {exc.strerror or exc}") from None
            digest.update(hashlib.sha256(data).digest())
    return digest.hexdigest()


def scen_scenarios(
    maps: Sequence[MapFile],
    per_map: int | None = None,
    min_distance: int = 0,
    max_distance: int | None = None,
) -> tuple[list[Scenario], SourceReport]:
    """The scenarios of every map's .scen files (see the module doc for what is skipped)."""
    from gridbench.maps.movingai import MovingAIError, read_scen

    report = SourceReport(maps=len(maps))
    scenarios: list[Scenario] = []
    upper = max_distance if max_distance is not None else np.iinfo(np.int64).max
    for m in maps:
        height, width = m.grid.shape
        used = 0
        seen: set[str] = set()
        for scen_path in m.scen:
            for entry in read_scen(scen_path):
                if per_map is not None and used >= per_map:
                    break
                report.lines += 1
                if (entry.width, entry.height) != (width, height):
                    raise MovingAIError(
                        f"{scen_path}:{entry.line}: map size {entry.width}x{entry.height} "
                        f"(width x height) does not match {m.path.name} ({width}x{height})"
                    )
                if PurePath(entry.map.replace("\\", "/")).name != m.path.name:
                    raise MovingAIError(
                        f"{scen_path}:{entry.line}: names map {entry.map!r}, but the suite pairs "
                        f"it with {m.path.name}"
                    )
                if m.grid[entry.start] or m.grid[entry.goal]:
                    report.skipped[SKIP_BLOCKED] += 1
                    continue
                optimal = shortest_path_length(m.grid, entry.start, entry.goal)
                if optimal is None:
                    report.skipped[SKIP_UNREACHABLE] += 1
                    continue
                if not min_distance <= optimal <= upper:
                    report.skipped[SKIP_DISTANCE] += 1
                    continue
                sid = scenario_id(m.grid, entry.start, entry.goal)
                if sid in seen:
                    report.skipped[SKIP_DUPLICATE] += 1
                    continue
                seen.add(sid)
                scenarios.append(
                    Scenario(
                        id=sid,
                        index=len(scenarios),
                        grid=m.grid,
                        start=entry.start,
                        goal=entry.goal,
                        optimal=optimal,
                        source=f"{scen_path.name}:{entry.line}",
                        octile_optimal=entry.optimal,
                    )
                )
                used += 1
    report.used = len(scenarios)
    return scenarios, report


def sampled_scenarios(
    maps: Sequence[MapFile],
    count: int,
    seed: int,
    min_distance: int = 1,
    max_distance: int | None = None,
) -> tuple[list[Scenario], SourceReport]:
    """``count`` scenarios, scenario ``i`` on map ``i mod len(maps)`` (module doc)."""
    if not maps:
        raise GridbenchError("no maps to draw scenarios on")
    scenarios = []
    for index in range(count):
        m = maps[index % len(maps)]
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
        for _ in range(MAX_SAMPLE_ROUNDS):
            pair = sample_start_goal(m.grid, rng, min_distance, max_distance)
            if pair is not None:
                break
        else:
            upper = "inf" if max_distance is None else str(max_distance)
            raise GridbenchError(
                f"{m.path}: no connected start/goal with {min_distance} <= distance <= {upper} "
                f"found (scenario {index})"
            )
        start, goal, optimal = pair
        scenarios.append(
            Scenario(
                id=scenario_id(m.grid, start, goal),
                index=index,
                grid=m.grid,
                start=start,
                goal=goal,
                optimal=optimal,
                source=f"{m.name} #{index}",
            )
        )
    return scenarios, SourceReport(maps=len(maps), used=len(scenarios))
