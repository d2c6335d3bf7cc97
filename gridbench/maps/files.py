"""Map files: where a suite's map files are, and their grids (MovingAI maps, images, ROS maps,
planning datasets: one ``.npz`` file of many maps, ``gridbench.maps.planning_dataset``).

A ``MapSource`` is a suite's ``map:`` section for maps from files (file names as written, and
options); ``load_maps`` resolves and reads it into ``MapFile`` objects (name, path, grid, and the
.scen files of a MovingAI map). Relative names are looked up in *roots*: the suite file's folder,
then every ``--maps-dir``, then every folder of ``$GRIDBENCH_MAPS`` (``os.pathsep`` separated).
An entry of ``files`` is a file, a folder (every map file in it: ``*.map``, images,
``*.yaml``/``*.yml``) or a glob pattern; the first root where it exists (or matches) wins. A
``.scen`` pattern (``{stem}`` is the map's file name without ``.map``, ``{name}`` with it) is
looked up beside its map, then in the roots.

Grids only: the scenarios on these maps (``.scen`` lines or sampled start/goal pairs) are drawn
by ``gridbench.scenarios``.
"""

from __future__ import annotations

import glob
import hashlib
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import Any

import numpy as np

from gridbench.errors import GridbenchError, close_matches
from gridbench.maps.mapfile import MapFile as MapFile  # re-exported
from gridbench.safe_yaml import check_regular, iter_regular

#: Where a suite's maps can come from: ``map.generator`` (gridbench.maps.generators), or
#: ``map.source`` files of one of the other kinds.
MAP_SOURCES = ("generator", "movingai", "images", "ros", "planning-dataset")
#: The options of every file source, with their defaults.
MAP_SOURCE_OPTIONS: dict[str, dict[str, Any]] = {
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
    "planning-dataset": {"split": None},
}
#: File name endings a folder entry picks up, per source.
FOLDER_SUFFIXES: dict[str, tuple[str, ...]] = {
    "movingai": (".map",),
    "ros": (".yaml", ".yml"),
    "planning-dataset": (".npz",),
}
#: Environment variable with extra map folders.
MAPS_ENV = "GRIDBENCH_MAPS"
#: The largest file the content digest reads again: the most any map reader takes (a planning
#: dataset's archive holds at most 2 GiB unpacked; images 256 MiB, MovingAI files 64 MiB).
DIGEST_MAX_BYTES = 2 * 1024**3


def env_maps_dirs() -> tuple[Path, ...]:
    """The folders listed in ``$GRIDBENCH_MAPS``."""
    value = os.environ.get(MAPS_ENV, "")
    return tuple(Path(p).expanduser() for p in value.split(os.pathsep) if p.strip())


@dataclass(frozen=True)
class MapSource:
    """Where a suite's maps come from when they are files: its ``map:`` section as written
    (kind, file entries, .scen patterns, options; nothing resolved or read yet)."""

    kind: str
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
        if self.kind == "planning-dataset":
            how = "the dataset's goals, starts sampled"
        cap = f", at most {self.per_map} per map" if self.per_map else ""
        opts = ", ".join(f"{k}={v}" for k, v in sorted(self.options.items()) if v is not None)
        return f"{self.kind} [{files}] ({how}{cap}{'; ' + opts if opts else ''})"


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


def _check_regular(path: Path, what: str, where: str) -> None:
    """``GridbenchError`` when ``path`` exists but is a FIFO, a device, a socket or a folder:
    reading one could block forever or never end (``/dev/zero``)."""
    try:
        check_regular(path, what)
    except GridbenchError as exc:
        raise GridbenchError(f"{where}: {exc}") from None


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
        _check_regular(candidate, "scenario", where)
        try:
            if candidate.is_file():
                return candidate
        except (OSError, ValueError) as exc:
            raise GridbenchError(f"{where}: cannot look up {str(name)!r}: {exc}") from None
    raise GridbenchError(
        f"{where}: scenario file {str(name)!r} for {map_path.name} not found beside the map or "
        f"in {_roots_text(roots)}; point --maps-dir (or ${MAPS_ENV}) at the folder that holds it"
    )


def resolve_files(source: MapSource, roots: Sequence[Path]) -> list[tuple[Path, tuple[Path, ...]]]:
    """Every map file of ``source`` (duplicates dropped, order kept) with its .scen files."""
    seen: set[Path] = set()
    out = []
    for i, entry in enumerate(source.files):
        where = f"map.files[{i}]"
        for path in resolve_entry(entry, roots, source.kind, where):
            _check_regular(path, f"{source.kind} map", where)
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


def _load_grid(
    kind: str, path: Path, options: Mapping[str, Any], given: frozenset[str] | None = None
) -> tuple[np.ndarray, list[Path]]:
    """The grid of one map file and every file it was read from (for the content digest).
    ``given``: the options the suite set itself; one that does nothing for this file is an
    error."""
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
        if given is not None and "unknown" in given and not ros.has_unknown_band:
            raise GridbenchError(
                f"{path}: map.unknown does nothing for this map: its free_thresh equals its "
                f"occupied_thresh ({ros.occupied_thresh}), so every pixel is free or blocked "
                "(transparent ones blocked); leave map.unknown out"
            )
        return ros.grid, [path, ros.image]
    known = MAP_SOURCES[1:]
    raise GridbenchError(
        f"unknown map source {kind!r}{close_matches(kind, known, quote=True)} "
        f"(known: {', '.join(known)})"
    )


def load_maps(source: MapSource, roots: Sequence[Path]) -> list[MapFile]:
    """Resolve and read every map of ``source``."""
    if source.kind == "planning-dataset":
        return _dataset_maps(source, roots)
    maps = []
    for path, scen in resolve_files(source, roots):
        grid, files = _load_grid(source.kind, path, source.options, source.given)
        maps.append(MapFile(_display_name(path, roots), path, grid, scen, (*files, *scen)))
    return maps


def _dataset_maps(source: MapSource, roots: Sequence[Path]) -> list[MapFile]:
    """The maps of a planning dataset's split: one ``.npz`` file (``map.file``), many maps."""
    from gridbench.maps.planning_dataset import dataset_maps

    (entry,) = source.files
    found = resolve_entry(entry, roots, source.kind, "map.file")
    for path in found:
        _check_regular(path, "planning dataset", "map.file")
    if len(found) != 1:
        raise GridbenchError(
            f"map.file: {entry!r} stands for {len(found)} files; a planning-dataset suite reads one"
        )
    return list(dataset_maps(found[0], source.options["split"], _display_name(found[0], roots)))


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
            # Read again since it was parsed: through the same checks (a regular file, opened
            # without blocking, at most DIGEST_MAX_BYTES), so a file swapped in between for a
            # FIFO or /dev/zero is refused instead of hanging or filling memory.
            one = hashlib.sha256()
            for chunk in iter_regular(path, "map or scenario", DIGEST_MAX_BYTES):
                one.update(chunk)
            digest.update(one.digest())
    return digest.hexdigest()
