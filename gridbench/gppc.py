"""GPPC competition entries (``gppc:<folder>``) run unmodified, as planners.

An entry of the Grid-Based Path Planning Competition is a folder in the competition's starter-kit
layout (``Entry.cpp``, ``Entry.h``, ``GPPC.h``, ``compile.sh`` or a ``Makefile``, the harness's
``main.cpp``; see ``../shared/GPPC.md``). This module makes each one a planner.

Finding entries
    ``$GRIDBENCH_GPPC`` holds folders separated by ``:`` (``gridbench run --gppc DIR`` and
    ``gridbench planners --gppc DIR`` put more before them). Each is an entry (it has
    ``Entry.cpp``) or holds entries as its subfolders (the archive's ``classic/2023``). Entry
    folder ``X`` is the planner ``gppc:X`` (member of the family ``gppc:*``); where two folders
    have one name the first wins, and a folder whose name is not a plain planner name (letters,
    digits, ``._+-``) is ignored. ``gridbench planners`` lists them: with the entry's
    ``GetName()`` once built, otherwise saying it is built on first use (or why its last build
    failed). Listing reads the folders and runs ``c++ --version``; it builds nothing.

Building, once
    ``gppc:X`` is built when it is made (in the factory, which the runner calls untimed), not when
    listed. The entry folder (which may be read-only) is copied, without ``.git``,
    ``index_data``, ``run`` and object files, to ``<cache>/builds/X-<key>``, where ``<cache>`` is
    ``$GRIDBENCH_CACHE/gppc`` or ``~/.cache/gridbench/gppc`` and ``<key>`` a digest of the
    entry's files, of gridbench's driver and of the compiler's version (``$CXX`` or ``c++
    --version``). There the harness's ``main.cpp`` is replaced by gridbench's driver
    (``gridbench/gppc_driver/main.cpp``) and the entry's own ``compile.sh`` (else ``make``) runs,
    so its flags, include paths and sources hold; it must leave the executable ``run``. A line on
    stderr says the build is running and another that it ended. A lock file keeps two processes
    (workers) from building one entry at once; a finished build is reused by every later process
    and run. A build that fails raises :class:`GppcBuildError` with the compiler's first error
    line (its log is kept beside the build): the run records every query of that planner as
    ``error`` with it and goes on, and ``gridbench planners`` shows it. Without a C++ compiler the
    message says so in one line. Failed builds are tried again next time (a missing library may
    have been installed since).

Running
    Each planner object owns one driver process per prepared map (the entry's ``run``), spoken to
    through a line protocol on two private pipes; the driver points the entry's stdout at its
    stderr (a file whose last line is quoted in failure reasons), so an entry's debug prints
    cannot corrupt the protocol, and every reply carries the command's sequence number and is
    parsed strictly. ``prepare(grid, moves)`` is PreprocessMap and PrepareForSearch, each in a
    fresh process as the harness runs them, with the process's working folder a per-map folder
    ``<cache>/index/X-<key>/<map digest>/`` (links to the build's files, and its own
    ``index_data/``); ``filename`` is ``index_data/<GetName()>-<map digest>.map``. A completed
    preprocessing is kept there and reused by any later process or run of the same build on the
    same map (a lock makes concurrent workers preprocess a map once); ``prepare()`` returns the
    size of the per-map folder's files (``index_bytes``). ``plan()`` sends start and goal (``x`` =
    column, ``y`` = row); the driver calls GetPath again while it returns false and times those
    calls (gridbench's C++ code, not the entry's timer): that is the stored planning time
    (``TIMED_BY_DRIVER``; the whole ``plan()`` call, pipe round trip included, is
    ``info["plan_call_s"]``). ``info`` holds ``index_cached`` (whether this
    map's preprocessing was reused from the cache), the driver's own GetPath figures
    (``getpath_ns``, ``getpath_calls``, ``first20_ns``: until the path is 20 long, ``max_step_ns``),
    and on each map's first query ``preprocess_s``, ``prepare_search_s`` and the driver's peak
    memory ``driver_peak_bytes`` (the worker's own memory figures do not include it).
    The waypoints are expanded to unit cells (consecutive waypoints on one axis or diagonal
    line); a path that is not waypoints is returned as given, for the runner's validator to grade
    (``invalid-path``). An empty path is ``no-path``.
    Only ``moves: octile`` applies (the classic track: 8 neighbours, diagonals sqrt(2), no corner
    cutting); under any other model the factory raises ``NotApplicable``.

Failures
    A crash of the driver, a C++ exception, ``std::bad_alloc`` (the driver's address space is
    limited to ``memory_mb``: a ``MemoryError``, recorded as ``memory``), an answer that is not
    the protocol's, or no answer within the query's time limit plus ``WAIT_S`` (the pool kills a
    hung worker before that; the driver dies with it, ``PR_SET_PDEATHSIG``) fails that query with
    the reason; the driver is then restarted on the map for the next query, and the run goes on.

Config (a suite's ``planners:`` section, under ``gppc:*`` or ``gppc:X``)
    ``memory_mb`` (default 4096; 0: no limit) bounds the driver's address space;
    ``build_timeout_s`` (default 1800) bounds the build.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from importlib import metadata, resources
from pathlib import Path
from typing import Any

import numpy as np

from gridbench.api import (
    Budget,
    Declaration,
    Declared,
    NotApplicable,
    PlanResult,
    Problem,
    SuiteInfo,
    parse_config,
)

#: Where the entries are: folders separated by ``:``.
ENTRIES_ENV = "GRIDBENCH_GPPC"
#: gridbench's cache folder (builds and preprocessing go under its ``gppc/``).
CACHE_ENV = "GRIDBENCH_CACHE"
#: Seconds beyond a query's time limit that ``plan()`` waits for the driver before killing it.
WAIT_S = 10.0
#: Seconds ``prepare()`` waits for PreprocessMap or PrepareForSearch (the runner's own bound,
#: ``budget.prepare_s``, stops a worker long before).
PREPARE_WAIT_S = 3600.0
#: Seconds a new driver may take to answer its first command.
START_WAIT_S = 60.0
#: Bytes of the driver's stderr log kept before it is emptied.
LOG_LIMIT = 1 << 20

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*\Z")
#: Not copied to a build and not part of its digest: version control, what a build or a run of
#: the harness leaves in an entry folder.
_SKIP_DIRS = {".git", ".hg", ".svn", "index_data", "__pycache__"}
_SKIP_FILES = {"run", "main.cpp", "result.csv", "run.stdout", "run.stderr", "run.info"}
_SKIP_SUFFIXES = (".o", ".a", ".so", ".gch", ".pyc")
_DONE = "gridbench-build.json"
_INDEX_DONE = ".gridbench-index.json"


class GppcBuildError(RuntimeError):
    """An entry that cannot be built: the message names it and the compiler's first error."""


class GppcDriverError(RuntimeError):
    """The entry's driver failed a command: it crashed, threw, hung, or answered garbage."""


# --- finding entries ---------------------------------------------------------------------------


def entry_candidates(folder: Path) -> list[Path]:
    """The entry folders ``folder`` holds: itself where it has an ``Entry.cpp``, else its
    subfolders that have one (sorted); [] where it cannot be read. Each is resolved; its name
    may still be one gridbench refuses (:func:`usable_name`)."""
    if (folder / "Entry.cpp").is_file():
        return [folder.resolve()]
    try:
        return sorted(p.resolve() for p in folder.iterdir() if (p / "Entry.cpp").is_file())
    except OSError:
        return []


def usable_name(name: str) -> bool:
    """Whether ``name`` (an entry folder's) is one gridbench takes as ``gppc:<name>``: a letter
    or digit, then letters, digits, ``.``, ``_``, ``+`` or ``-``."""
    return bool(_NAME.match(name))


def entry_folders() -> dict[str, Path]:
    """Entry name -> folder, from ``$GRIDBENCH_GPPC`` (see the module doc), in its order."""
    found: dict[str, Path] = {}
    for part in os.environ.get(ENTRIES_ENV, "").split(":"):
        if not part.strip():
            continue
        for entry in entry_candidates(Path(part).expanduser()):
            if usable_name(entry.name) and entry.name not in found:
                found[entry.name] = entry
    return found


def cache_root() -> Path:
    """``$GRIDBENCH_CACHE/gppc``, else ``~/.cache/gridbench/gppc``."""
    base = os.environ.get(CACHE_ENV)
    return Path(base).expanduser() / "gppc" if base else Path.home() / ".cache/gridbench/gppc"


@cache
def compiler() -> tuple[str, str] | None:
    """The C++ compiler a build uses (``$CXX``, else ``c++``, ``g++`` or ``clang++``) and its
    ``--version`` text, or None where there is none."""
    wanted = [os.environ["CXX"]] if os.environ.get("CXX") else ["c++", "g++", "clang++"]
    for name in wanted:
        path = shutil.which(name)
        if path is None:
            continue
        try:
            out = subprocess.run(
                [path, "--version"], capture_output=True, text=True, timeout=30, check=False
            )
        except (OSError, subprocess.SubprocessError):
            continue
        return path, out.stdout.strip()
    return None


def _no_compiler() -> GppcBuildError:
    return GppcBuildError(
        "no C++ compiler found ($CXX, c++, g++ or clang++ on PATH): GPPC entries need one "
        "(e.g. apt-get install g++ make)"
    )


def _driver_source() -> bytes:
    return resources.files("gridbench.gppc_driver").joinpath("main.cpp").read_bytes()


def _source_files(folder: Path) -> Iterator[Path]:
    """The entry's files that a build copies, relative to ``folder``, sorted."""
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if d not in _SKIP_DIRS)
        for name in sorted(files):
            if name in _SKIP_FILES or name.endswith(_SKIP_SUFFIXES):
                continue
            path = Path(root, name)
            if path.is_file():
                yield path.relative_to(folder)


def build_key(folder: Path) -> str:
    """The digest that names an entry's build: its files, gridbench's driver, the compiler."""
    found = compiler()
    if found is None:
        raise _no_compiler()
    h = hashlib.sha256()
    h.update(_driver_source())
    h.update(found[1].encode())
    for rel in _source_files(folder):
        h.update(str(rel).encode() + b"\0")
        h.update(hashlib.sha256((folder / rel).read_bytes()).digest())
    return h.hexdigest()[:16]


# --- building ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Build:
    """A finished build of an entry: where its ``run`` is, and what the entry calls itself."""

    name: str
    key: str
    folder: Path
    entry_name: str

    @property
    def executable(self) -> Path:
        return self.folder / "run"


def _build_dir(name: str, key: str) -> Path:
    return cache_root() / "builds" / f"{name}-{key}"


def _failure_file(name: str, key: str) -> Path:
    return cache_root() / "builds" / f"{name}-{key}.failed"


def _read_build(name: str, key: str) -> Build | None:
    folder = _build_dir(name, key)
    try:
        meta = json.loads((folder / _DONE).read_text())
    except (OSError, ValueError):
        return None
    return Build(name, key, folder, str(meta.get("entry_name", name)))


@dataclass(frozen=True)
class BuildState:
    """What ``gridbench planners`` says of an entry: built (with ``GetName()``), failed (with
    the error), or not built yet."""

    state: str  # "built", "failed" or "new"
    text: str = ""


def build_state(name: str, folder: Path) -> BuildState:
    """Whether ``folder``'s current sources are built, without building anything."""
    try:
        key = build_key(folder)
    except (GppcBuildError, OSError) as exc:
        return BuildState("failed", str(exc))
    built = _read_build(name, key)
    if built is not None:
        return BuildState("built", built.entry_name)
    try:
        return BuildState("failed", _failure_file(name, key).read_text().strip())
    except OSError:
        return BuildState("new")


class _Lock:
    """An exclusive ``flock`` on a file (created), held inside a ``with`` block."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd = -1

    def __enter__(self) -> bool:
        """Takes the lock; True if it had to wait for another process."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return False
        except BlockingIOError:
            fcntl.flock(self.fd, fcntl.LOCK_EX)
            return True

    def __exit__(self, *exc: object) -> None:
        os.close(self.fd)  # releases the lock


def _first_error(log: str, code: int) -> str:
    lines = [line.strip() for line in log.splitlines() if line.strip()]
    for line in lines:
        if re.search(r"\berror\b", line, re.IGNORECASE):
            return line[:300]
    return (lines[-1][:300] if lines else "") or f"the build exited with code {code}"


def build(name: str, folder: Path, timeout_s: float = 1800.0) -> Build:
    """The build of entry ``name`` (in ``folder``) for its current sources, made here if no
    process made it before (see the module doc). Raises GppcBuildError."""
    key = build_key(folder)
    done = _read_build(name, key)
    if done is not None:
        return done
    with _Lock(cache_root() / "builds" / f"{name}-{key}.lock"):
        done = _read_build(name, key)  # another process may have built it while we waited
        if done is not None:
            return done
        return _build_locked(name, folder, key, timeout_s)


def _build_locked(name: str, folder: Path, key: str, timeout_s: float) -> Build:
    final = _build_dir(name, key)
    work = final.with_name(final.name + ".tmp")
    shutil.rmtree(work, ignore_errors=True)
    shutil.rmtree(final, ignore_errors=True)
    work.mkdir(parents=True)
    for rel in _source_files(folder):  # fresh mtimes, so make rebuilds everything
        (work / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(folder / rel, work / rel)
        shutil.copymode(folder / rel, work / rel)
    (work / "main.cpp").write_bytes(_driver_source())
    (work / "index_data").mkdir(exist_ok=True)
    if (work / "compile.sh").is_file():
        command = ["bash", "compile.sh"]
    elif any((work / m).is_file() for m in ("Makefile", "makefile", "GNUmakefile")):
        command = ["make"]
    else:
        raise _failed(name, key, f"gppc:{name}: {folder} has neither compile.sh nor a Makefile")
    log_path = final.with_name(final.name + ".log")
    print(f"gridbench: building gppc:{name} from {folder} (log: {log_path}) ...", file=sys.stderr)
    t0 = time.monotonic()
    try:
        with open(log_path, "wb") as log:
            proc = subprocess.run(
                command,
                cwd=work,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                timeout=timeout_s,
                check=False,
            )
        code = proc.returncode
    except subprocess.TimeoutExpired:
        raise _failed(name, key, f"gppc:{name}: the build took over {timeout_s:.0f} s") from None
    except OSError as exc:
        raise _failed(name, key, f"gppc:{name}: cannot run {command[0]}: {exc}") from None
    text = log_path.read_text(errors="replace")
    if code != 0:
        raise _failed(name, key, f"gppc:{name}: build failed: {_first_error(text, code)}")
    if not os.access(work / "run", os.X_OK):
        raise _failed(name, key, f"gppc:{name}: the build made no executable 'run'")
    try:
        with _Driver(work / "run", work, 0, f"gppc:{name}") as driver:
            entry_name = driver.request("NAME", START_WAIT_S, "GetName()")[0]
    except GppcDriverError as exc:
        raise _failed(name, key, f"gppc:{name}: the built entry fails: {exc}") from None
    meta = {"entry": str(folder), "entry_name": entry_name, "build_s": time.monotonic() - t0}
    (work / _DONE).write_text(json.dumps(meta))
    work.rename(final)
    _failure_file(name, key).unlink(missing_ok=True)
    print(
        f"gridbench: built gppc:{name} ({entry_name}) in {time.monotonic() - t0:.1f} s",
        file=sys.stderr,
    )
    return Build(name, key, final, entry_name)


def _failed(name: str, key: str, message: str) -> GppcBuildError:
    """Record why the build failed (for ``gridbench planners``) and return the error."""
    path = _failure_file(name, key)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(message + "\n")
    print(f"gridbench: {message}", file=sys.stderr)
    return GppcBuildError(message)


# --- the driver --------------------------------------------------------------------------------


class _Driver:
    """One driver process of a built entry and its protocol (see ``gppc_driver/main.cpp``)."""

    def __init__(self, exe: Path, cwd: Path, memory_mb: int, label: str) -> None:
        self.label = label
        self.memory_mb = memory_mb
        fd, log_name = tempfile.mkstemp(prefix="gridbench-gppc-", suffix=".log")
        os.close(fd)
        self._log_w = os.open(log_name, os.O_WRONLY | os.O_APPEND)
        self._log_r = os.open(log_name, os.O_RDONLY)
        os.unlink(log_name)  # an anonymous file: gone with its last descriptor
        cmd_r, self._cmd_w = os.pipe()
        self._rep_r, rep_w = os.pipe()
        try:
            self.proc = subprocess.Popen(
                [str(exe), "--gridbench-driver", str(cmd_r), str(rep_w), str(memory_mb)]
                + [str(os.getpid())],
                cwd=cwd,
                stdin=subprocess.DEVNULL,
                stdout=self._log_w,
                stderr=self._log_w,
                pass_fds=(cmd_r, rep_w),
            )
        except OSError as exc:
            self._close_fds()
            raise GppcDriverError(f"{label}: cannot start {exe}: {exc}") from None
        finally:
            os.close(cmd_r)
            os.close(rep_w)
        self._buf = bytearray()
        self._seq = 0
        self.dead = False

    def __enter__(self) -> _Driver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _close_fds(self) -> None:
        for fd in (self._cmd_w, self._rep_r, self._log_w, self._log_r):
            try:
                os.close(fd)
            except OSError:
                pass

    def close(self) -> None:
        if getattr(self, "proc", None) is None:
            return
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self._close_fds()
        self.proc = None  # type: ignore[assignment]

    def peak_bytes(self) -> int | None:
        """The driver's peak resident memory (``VmHWM``, Linux), or None."""
        try:
            with open(f"/proc/{self.proc.pid}/status", encoding="ascii") as fh:
                for line in fh:
                    if line.startswith("VmHWM:"):
                        return int(line.split()[1]) * 1024
        except (OSError, ValueError, IndexError):
            pass
        return None

    def trim_log(self) -> None:
        if os.fstat(self._log_w).st_size > LOG_LIMIT:
            os.ftruncate(self._log_w, 0)

    def _log_tail(self) -> str:
        size = os.fstat(self._log_r).st_size
        start = max(0, size - 2000)
        lines = os.pread(self._log_r, size - start, start).decode(errors="replace").splitlines()
        lines = [line.strip() for line in lines if line.strip()]
        if not lines:
            return ""
        tail = "".join(ch if ch.isprintable() else "?" for ch in lines[-1])[:200]
        return f"; its last line on stderr: {tail}"

    def _death(self, what: str) -> GppcDriverError:
        self.dead = True
        try:
            code = self.proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait()
        if code < 0:
            try:
                how = f"was killed by {signal.Signals(-code).name}"
            except ValueError:
                how = f"was killed by signal {-code}"
            if -code == signal.SIGKILL:
                how += " (possibly out of memory)"
        else:
            how = f"exited with code {code}"
        return GppcDriverError(
            f"{self.label}: the entry's driver {how} during {what}" + (self._log_tail())
        )

    def _garbage(self, what: str, line: bytes) -> GppcDriverError:
        self.dead = True
        shown = line[:80].decode(errors="replace")
        shown = "".join(ch if ch.isprintable() else "?" for ch in shown)
        return GppcDriverError(
            f"{self.label}: garbage on the driver's channel during {what}: {shown!r}"
        )

    def send(self, line: str, payload: bytes = b"") -> int:
        """Write a command (and its payload lines); returns its sequence number."""
        self._seq += 1
        data = memoryview(f"{self._seq} {line}\n".encode() + payload)
        while data:
            try:
                n = os.write(self._cmd_w, data)
            except BrokenPipeError:
                raise self._death(line.split()[0]) from None
            data = data[n:]
        return self._seq

    def _read_line(self, timeout_s: float, what: str) -> bytes:
        deadline = time.monotonic() + timeout_s
        while True:
            nl = self._buf.find(b"\n")
            if nl >= 0:
                line = bytes(self._buf[:nl])
                del self._buf[: nl + 1]
                return line
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._rep_r], [], [], left)[0]:
                self.dead = True
                self.proc.kill()
                self.proc.wait()
                raise GppcDriverError(
                    f"{self.label}: {what} did not return within {timeout_s:.1f} s; "
                    "the driver was killed"
                )
            chunk = os.read(self._rep_r, 1 << 20)
            if not chunk:
                raise self._death(what)
            self._buf += chunk

    def reply(self, seq: int, timeout_s: float, what: str) -> list[str]:
        """The fields of the reply to command ``seq``; raises GppcDriverError (MemoryError for
        the driver's ``std::bad_alloc``)."""
        line = self._read_line(timeout_s, what)
        fields = line.split(b" ")
        if len(fields) < 2 or fields[0] != str(seq).encode():
            raise self._garbage(what, line)
        if fields[1] == b"OK":
            try:
                return [f.decode() for f in fields[2:]]
            except UnicodeDecodeError:
                return [f.decode(errors="replace") for f in fields[2:]]
        if fields[1] == b"ERR" and len(fields) >= 3:
            self.dead = True
            message = b" ".join(fields[3:]).decode(errors="replace")
            if fields[2] == b"memory":
                limit = f" (memory_mb: {self.memory_mb})" if self.memory_mb else ""
                raise MemoryError(f"{self.label}: {message}{limit}")
            raise GppcDriverError(f"{self.label}: {message}")
        raise self._garbage(what, line)

    def request(self, line: str, timeout_s: float, what: str, payload: bytes = b"") -> list[str]:
        return self.reply(self.send(line, payload), timeout_s, what)


# --- the planner -------------------------------------------------------------------------------


@dataclass(frozen=True)
class GppcConfig:
    """A GPPC entry's settings (see the module doc)."""

    memory_mb: int = 4096
    build_timeout_s: float = 1800.0

    def __post_init__(self) -> None:
        if self.memory_mb < 0:
            raise ValueError(f"memory_mb must be >= 0 (0: no limit), got {self.memory_mb}")
        if not self.build_timeout_s > 0:
            raise ValueError(f"build_timeout_s must be > 0, got {self.build_timeout_s}")


def _map_digest(grid: np.ndarray) -> str:
    h = hashlib.sha256(f"{grid.shape[0]}x{grid.shape[1]}:".encode())
    h.update(np.packbits(grid).tobytes())
    return h.hexdigest()[:16]


def _folder_bytes(folder: Path) -> int:
    """Bytes of the regular files under ``folder`` (links not followed), bar gridbench's marker."""
    total = 0
    for root, _dirs, files in os.walk(folder):
        for name in files:
            path = os.path.join(root, name)
            if name != _INDEX_DONE and not os.path.islink(path):
                total += os.lstat(path).st_size
    return total


def expand(waypoints: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Waypoints ``(row, col)`` as unit cells: each pair of consecutive waypoints on one row,
    column or diagonal becomes the cells between them (a repeated waypoint adds none). Where a
    pair is on no such line the waypoints are returned as given, for the validator to grade."""
    if not waypoints:
        return []
    cells = [waypoints[0]]
    for (r0, c0), (r1, c1) in zip(waypoints, waypoints[1:], strict=False):
        dr, dc = r1 - r0, c1 - c0
        if dr and dc and abs(dr) != abs(dc):
            return list(waypoints)
        sr, sc = (dr > 0) - (dr < 0), (dc > 0) - (dc < 0)
        cells.extend((r0 + sr * i, c0 + sc * i) for i in range(1, max(abs(dr), abs(dc)) + 1))
    return cells


class GppcPlanner:
    """A built GPPC entry behind gridbench's contract (see the module doc)."""

    #: Its planning time is the driver's timing of the GetPath calls (gridbench's C++ code, not
    #: the entry's timer), not the pipe round trip: ``gridbench.execution.worker`` reads
    #: ``info["getpath_ns"]`` and keeps the whole call as ``info["plan_call_s"]``.
    TIMED_BY_DRIVER = True

    def __init__(self, built: Build, config: GppcConfig) -> None:
        self.built = built
        self.config = config
        self.label = f"gppc:{built.name}"
        self._driver: _Driver | None = None
        self._grid: np.ndarray | None = None
        self._map: tuple[Path, str, bytes] | None = None  # folder, filename, MAP payload
        self._cached = False
        self._pending: dict[str, Any] = {}

    # The map ---------------------------------------------------------------------------------

    def _start(self, what: str) -> _Driver:
        assert self._map is not None and self._grid is not None
        folder, filename, payload = self._map
        driver = _Driver(self.built.executable, folder, self.config.memory_mb, self.label)
        try:
            height, width = self._grid.shape
            driver.request(f"MAP {width} {height}", START_WAIT_S, what, payload)
        except BaseException:
            driver.close()
            raise
        return driver

    def _link_build(self, folder: Path) -> None:
        """Make the map's working folder: links to the build's files (under the map's lock),
        and its own ``index_data``."""
        folder.mkdir(parents=True, exist_ok=True)
        for item in self.built.folder.iterdir():
            link = folder / item.name
            if item.name != "index_data" and not link.is_symlink():
                link.symlink_to(item)

    def prepare(self, grid: np.ndarray, moves: str) -> int:
        """PreprocessMap (unless a completed one of this build on this map is cached), then
        PrepareForSearch in the driver kept for the map's queries; returns the bytes of the
        map's index files."""
        if moves != "octile":
            raise ValueError(f"{self.label} plans under moves 'octile' only, not {moves!r}")
        height, width = grid.shape
        if max(height, width) > 32767:
            raise ValueError(
                f"{self.label}: GPPC's xyLoc holds 16-bit coordinates; the map is {height}x{width}"
            )
        self.close()
        self._grid = None
        digest = _map_digest(grid)
        folder = cache_root() / "index" / f"{self.built.name}-{self.built.key}" / digest
        safe = re.sub(r"[^A-Za-z0-9._+-]", "_", self.built.entry_name)[:60] or "entry"
        filename = f"index_data/{safe}-{digest}.map"
        cells = np.where(grid, ord("0"), ord("1")).astype(np.uint8).tobytes()
        payload = filename.encode() + b"\n" + cells + b"\n"
        self._map = (folder, filename, payload)
        self._grid = grid
        pending: dict[str, Any] = {}
        marker = folder / _INDEX_DONE
        with _Lock(folder.with_name(digest + ".lock")):
            self._link_build(folder)
            self._cached = marker.is_file()
            if not self._cached:
                shutil.rmtree(folder / "index_data", ignore_errors=True)
                (folder / "index_data").mkdir()
                with self._start("PreprocessMap") as driver:
                    ns = driver.request("PRE", PREPARE_WAIT_S, "PreprocessMap")
                pending["preprocess_s"] = int(ns[0]) / 1e9
                marker.write_text(json.dumps({"preprocess_s": pending["preprocess_s"]}))
        self._driver = self._load("PrepareForSearch", pending)
        pending["driver_peak_bytes"] = self._driver.peak_bytes()
        self._pending = pending
        return _folder_bytes(folder)

    def _load(self, what: str, record: dict[str, Any]) -> _Driver:
        driver = self._start(what)
        try:
            ns = driver.request("LOAD", PREPARE_WAIT_S, "PrepareForSearch")
        except BaseException:
            driver.close()
            raise
        record["prepare_search_s"] = int(ns[0]) / 1e9
        return driver

    # Queries ---------------------------------------------------------------------------------

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        info: dict[str, Any] = {}
        if problem.grid is not self._grid:  # used outside the runner: prepare lazily
            self.prepare(problem.grid, problem.moves)
        elif problem.moves != "octile":
            raise ValueError(f"{self.label} plans under moves 'octile' only, not {problem.moves!r}")
        if self._driver is None:  # the last query killed it
            self._driver = self._load("PrepareForSearch", info)
            info["driver_restarted"] = True
        info.update(self._pending)
        self._pending = {}
        info["index_cached"] = self._cached
        (r0, c0), (r1, c1) = problem.start, problem.goal
        driver = self._driver
        what = f"GetPath({c0},{r0} -> {c1},{r1})"
        try:
            driver.trim_log()
            fields = driver.request(f"PATH {c0} {r0} {c1} {r1}", budget.time_s + WAIT_S, what)
            calls, ns, first20, longest, n = (int(f) for f in fields[:5])
            coords = [int(f) for f in fields[5:]]
            if len(coords) != 2 * n:
                raise driver._garbage(what, " ".join(fields[:6]).encode())
        except ValueError:
            self._restart()
            raise GppcDriverError(
                f"{self.label}: garbage on the driver's channel during {what}"
            ) from None
        except (GppcDriverError, MemoryError):
            self._restart()
            raise
        info.update(getpath_ns=ns, getpath_calls=calls, first20_ns=first20, max_step_ns=longest)
        if n == 0:
            return PlanResult(None, info=info, failure="the entry returned no path")
        waypoints = list(zip(coords[1::2], coords[0::2], strict=True))  # (y, x) = (row, col)
        return PlanResult(expand(waypoints), info=info)

    def _restart(self) -> None:
        """After a failed query: a new driver on the map, so the next query finds it ready
        (where that fails too, the next query tries again)."""
        self.close()
        try:
            self._driver = self._load("PrepareForSearch", {})
        except (GppcDriverError, MemoryError, OSError):
            self._driver = None

    def close(self) -> None:
        """Stop the driver (also done when the planner is garbage-collected or its process
        ends: the driver dies with its parent)."""
        if self._driver is not None:
            self._driver.close()
        self._driver = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # at interpreter exit, anything may be gone
            pass


# --- the family --------------------------------------------------------------------------------


def _version() -> str:
    try:
        return metadata.version("gridbench")
    except metadata.PackageNotFoundError:
        return "0"


class _Family:
    """The ``gppc:*`` family: every entry found through ``$GRIDBENCH_GPPC``."""

    def names(self) -> list[str]:
        return list(entry_folders())

    def describe(self, name: str) -> str:
        """One line for ``gridbench planners`` (builds nothing)."""
        folder = entry_folders().get(name)
        if folder is None:
            return ""
        state = build_state(name, folder)
        if state.state == "built":
            return f"GPPC entry {state.text} ({folder})"
        if state.state == "failed":
            return f"GPPC entry at {folder}; {state.text.removeprefix(f'gppc:{name}: ')}"
        return f"GPPC entry at {folder}; built on first use"

    def make(self, name: str, suite: SuiteInfo | None = None, **config: Any) -> Declared:
        """Build entry ``name`` (once; see the module doc) and return its planner."""
        label = f"gppc:{name}"
        if suite is not None and suite.moves != "octile":
            raise NotApplicable(
                f"{label} plans under moves 'octile' only (the GPPC classic track: 8 "
                f"neighbours, diagonals sqrt(2), no corner cutting), not {suite.moves!r}"
            )
        parsed = parse_config(GppcConfig, config, label)
        folder = entry_folders().get(name)
        if folder is None:
            raise GppcBuildError(f"{label}: no such entry in ${ENTRIES_ENV}")
        built = build(name, folder, parsed.build_timeout_s)
        declaration = Declaration(version=f"{_version()}+gppc.{built.key}")
        return Declared(GppcPlanner(built, parsed), declaration)


#: The registry's family entry point (``gppc:* = gridbench.gppc:family``).
family = _Family()
