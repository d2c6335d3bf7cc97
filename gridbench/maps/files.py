"""Map files: where a suite's map files are (MovingAI maps, images, ROS maps, planning datasets:
one ``.npz`` file of many maps, ``gridbench.maps.planning_dataset``).

A ``gridbench.maps.sources.MapSource`` is a suite's ``map:`` section for maps from files (file
names as written, and options; one class per kind of file); ``load_maps`` resolves and reads it
into ``MapFile`` objects (name, path, grid, and the .scen files of a MovingAI map), each kind
reading its own files, found by ``resolve_files`` here. Relative names are looked up in
*roots*: the suite file's folder, then every ``--maps-dir``, then every folder of
``$GRIDBENCH_MAPS`` (``os.pathsep`` separated).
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
from collections.abc import Sequence
from pathlib import Path, PurePath
from typing import Protocol

from gridbench.errors import GridbenchError
from gridbench.maps.mapfile import MapFile as MapFile  # re-exported
from gridbench.safe_yaml import check_regular, iter_regular


class FileSpec(Protocol):
    """What finding a source's files needs of it (``gridbench.maps.sources.MapSource``)."""

    @property
    def kind(self) -> str: ...
    @property
    def suffixes(self) -> tuple[str, ...]: ...
    @property
    def files(self) -> tuple[str, ...]: ...
    @property
    def scen(self) -> tuple[str, ...]: ...


class LoadsMaps(Protocol):
    """A map source that reads its own files (``gridbench.maps.sources.MapSpec``)."""

    def load_maps(self, roots: Sequence[Path]) -> list[MapFile]: ...


#: Environment variable with extra map folders.
MAPS_ENV = "GRIDBENCH_MAPS"
#: The largest file the content digest reads again: the most any map reader takes (a planning
#: dataset's archive holds at most 2 GiB unpacked; images 256 MiB, MovingAI files 64 MiB).
DIGEST_MAX_BYTES = 2 * 1024**3


def env_maps_dirs() -> tuple[Path, ...]:
    """The folders listed in ``$GRIDBENCH_MAPS``."""
    value = os.environ.get(MAPS_ENV, "")
    return tuple(Path(p).expanduser() for p in value.split(os.pathsep) if p.strip())


def _has_magic(text: str) -> bool:
    return any(ch in text for ch in "*?[")


def _expand(candidate: Path, suffixes: tuple[str, ...]) -> list[Path]:
    """A folder becomes the map files in it (sorted); a file stays itself."""
    if not candidate.is_dir():
        return [candidate]
    return sorted(p for p in candidate.iterdir() if p.is_file() and p.suffix.lower() in suffixes)


def _roots_text(roots: Sequence[Path]) -> str:
    return ", ".join(str(r) for r in roots) or "(no folders)"


def resolve_entry(entry: str, roots: Sequence[Path], source: FileSpec, where: str) -> list[Path]:
    """The files one ``files`` entry of ``source`` stands for (a folder: the files in it with
    one of ``source.suffixes``); ``GridbenchError`` when there are none."""
    try:
        return _resolve_entry(entry, roots, source.kind, source.suffixes, where)
    except (OSError, ValueError) as exc:  # e.g. a name too long, or with a NUL byte
        raise GridbenchError(f"{where}: cannot look up {entry!r}: {exc}") from None


def _resolve_entry(
    entry: str, roots: Sequence[Path], kind: str, suffixes: tuple[str, ...], where: str
) -> list[Path]:
    path = Path(entry).expanduser()
    bases = [None] if path.is_absolute() else list(roots)
    for base in bases:
        candidate = path if base is None else base / path
        if _has_magic(entry):
            matches = sorted(Path(p) for p in glob.glob(str(candidate)))
            found = [f for m in matches for f in _expand(m, suffixes)]
        elif candidate.exists():
            found = _expand(candidate, suffixes)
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


def check_regular_file(path: Path, what: str, where: str) -> None:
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
        check_regular_file(candidate, "scenario", where)
        try:
            if candidate.is_file():
                return candidate
        except (OSError, ValueError) as exc:
            raise GridbenchError(f"{where}: cannot look up {str(name)!r}: {exc}") from None
    raise GridbenchError(
        f"{where}: scenario file {str(name)!r} for {map_path.name} not found beside the map or "
        f"in {_roots_text(roots)}; point --maps-dir (or ${MAPS_ENV}) at the folder that holds it"
    )


def resolve_files(source: FileSpec, roots: Sequence[Path]) -> list[tuple[Path, tuple[Path, ...]]]:
    """Every map file of ``source`` (duplicates dropped, order kept) with its .scen files."""
    seen: set[Path] = set()
    out = []
    for i, entry in enumerate(source.files):
        where = f"map.files[{i}]"
        for path in resolve_entry(entry, roots, source, where):
            check_regular_file(path, f"{source.kind} map", where)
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


def load_maps(source: LoadsMaps, roots: Sequence[Path]) -> list[MapFile]:
    """Resolve and read every map of ``source`` (``source.load_maps``: each kind reads its
    own files)."""
    return source.load_maps(roots)


def display_name(path: Path, roots: Sequence[Path]) -> str:
    """``path`` relative to the first root that holds it, else its file name."""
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
