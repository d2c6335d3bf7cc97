"""Hidden staging folders beside an output, and what a killed writer left of them.

``export`` and ``leaderboard`` write into a new hidden folder beside their output and move the
finished files into place, so an interrupted command leaves the output as it was. Ctrl-C,
SIGTERM and errors remove that folder; ``kill -9`` (or a power cut) cannot. So the folder's
name says who made it: ``.NAME.KIND-PID-START-RANDOM``, where PID is the writer's process id
and START its start time (``/proc/PID/stat``'s field 22, so a pid reused by a later process is
not taken for the writer). :func:`make` first removes the folders of the same output and kind
whose writer is gone (:func:`sweep`); a folder of a writer still running, someone else's, or
not a plain folder is left alone. A NAME over ``MAX_NAME_BYTES`` bytes is shortened
(:func:`short_name`: a prefix and a hash of the whole name), so the staging folder's name stays
within the 255 bytes a file system allows even beside an output whose own name is near it.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path


def _start_time(pid: int) -> str:
    """The start time of process ``pid`` in clock ticks since boot, as text; "" where
    ``/proc`` does not say (another system, a process that is gone)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read()
    except OSError:
        return ""
    # The command name (field 2) is in parentheses and may hold spaces: count after its end.
    fields = stat[stat.rfind(b")") + 2 :].split()
    return fields[19].decode() if len(fields) > 19 else ""


def _alive(pid: int, start: str) -> bool:
    """Whether process ``pid`` started at ``start`` still runs (unknown: assumed to run)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process of that pid: not our writer's
        return not start
    now = _start_time(pid)
    return not (start and now and now != start)


#: The longest output name (UTF-8 bytes) put whole into a staging folder's name.
MAX_NAME_BYTES = 96


def short_name(name: str, limit: int = MAX_NAME_BYTES) -> str:
    """``name`` where it is at most ``limit`` bytes (UTF-8, as the file system stores it), else
    a readable prefix of it, ``~`` and 12 hex digits of its hash: the same name always gives
    the same short one."""
    data = os.fsencode(name)
    if len(data) <= limit:
        return name
    digest = hashlib.sha256(data).hexdigest()[:12]
    head = data[: limit - len(digest) - 1]
    return f"{head.decode('utf-8', 'ignore')}~{digest}"  # a character cut in two: left out


def _prefix(target: Path, kind: str) -> str:
    return f".{short_name(target.name)}.{kind}-"


def make(target: Path, kind: str) -> Path:
    """A new empty folder beside ``target`` to stage its files in (mode 0700, ``mkdtemp``),
    after removing the staging folders of writers of ``target`` that were killed."""
    sweep(target, kind)
    pid = os.getpid()
    prefix = f"{_prefix(target, kind)}{pid}-{_start_time(pid) or 0}-"
    return Path(tempfile.mkdtemp(prefix=prefix, dir=target.parent))


def sweep(target: Path, kind: str) -> list[Path]:
    """Remove the staging folders of ``target`` and ``kind`` whose writer no longer runs;
    returns them. Only plain folders of this user are touched; nothing here raises."""
    prefix = _prefix(target, kind)
    removed = []
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return []
    for entry in entries:
        if not entry.name.startswith(prefix):
            continue
        pid_text, _, rest = entry.name[len(prefix) :].partition("-")
        start, _, _ = rest.partition("-")
        if not (pid_text.isdigit() and start.isdigit()):
            continue
        try:
            info = entry.stat(follow_symlinks=False)
            if not entry.is_dir(follow_symlinks=False) or info.st_uid != os.getuid():
                continue
        except OSError:
            continue
        if _alive(int(pid_text), "" if start == "0" else start):
            continue
        shutil.rmtree(entry.path, ignore_errors=True)  # rmtree follows no link inside
        removed.append(Path(entry.path))
    return removed
