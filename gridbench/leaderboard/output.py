"""The leaderboard's output folder: written whole or not at all, and never at the cost of a file
gridbench did not write.

``staged(out, force)`` hands out an empty staging folder beside ``out``
(``.<name>.leaderboard-<pid>-<start>-<random>`` in the same parent, so on the same file system:
``gridbench.staging``); the leaderboard's files are written there, a
marker file (``MARKER``) listing them is added, and only then does the staging folder take
``out``'s place:

- ``out`` missing: one ``rename``;
- ``out`` holding gridbench's files only (those its marker lists): on Linux one
  ``renameat2(RENAME_EXCHANGE)`` swaps the two folders at once, elsewhere two renames; the old
  files, now in the staging folder, are then removed one by one (only the listed ones);
- ``out`` holding other files too: refused (``GridbenchError``, one line naming a few of them)
  unless ``force``; with ``force`` each of gridbench's files replaces its namesake in ``out``
  (each file whole, ``os.replace``), gridbench's files that the new leaderboard no longer has go,
  and every other file stays. The marker lists old and new files while this happens.

So an interrupted write (an error, Ctrl-C, even ``kill -9``) leaves ``out`` as it was: at most a
hidden staging folder is left beside it (by ``kill -9``), which the next leaderboard written
there removes.

A folder without a marker whose README.md is a gridbench leaderboard's and that holds nothing but
names gridbench writes (``LEGACY_FILES``) may be a leaderboard from before the marker, but a
user's ``results/mine.csv`` has such a name too: it is written without ``--force``, as a merge
(each new file replaces its namesake, and nothing else is deleted); the old files it did not
replace then count as the user's (the next write asks for ``--force``).

Nothing is written or deleted through a symlink inside ``out``: a merge walks each folder with
``O_NOFOLLOW`` and refuses a subfolder that is a link (or a file where a folder should be),
before anything changes; a link where one of gridbench's files goes is replaced itself, never
written through. ``out`` itself (what the user named) may be a link to a folder. The folder
gets the mode the umask gives a new folder (not ``mkdtemp``'s 0700).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import re
import shutil
import stat
import sys
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from gridbench import staging as stage
from gridbench.errors import GridbenchError
from gridbench.safe_yaml import file_kind, file_mode, loads_json

#: The marker file in an output folder: the files gridbench wrote there (JSON).
MARKER = ".gridbench-leaderboard.json"
#: The largest marker read (bytes); a bigger one is not gridbench's.
MAX_MARKER_BYTES = 1 << 20
#: The files a gridbench from before the marker wrote (paths relative to the folder): a folder
#: without a marker that holds only these, its README.md a leaderboard's, is gridbench's.
LEGACY_FILES = re.compile(
    r"README\.md|index\.html|runs\.jsonl|failures\.csv|summary\.csv|comparisons\.csv"
    r"|plots/[^/]+-(intervals|time-ecdf|training)\.svg|results/[^/]+\.csv"
)
_LEGACY_README = "# gridbench leaderboard\n"
#: Foreign files named in the refusal, at most.
_SHOWN = 3


def _marker_files(folder: Path) -> set[str] | None:
    """The files ``folder``'s marker lists, or None without a (readable, well-formed) marker."""
    path = folder / MARKER
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode):
            return None
        with open(path, "rb") as fh:
            data = fh.read(MAX_MARKER_BYTES + 1)
        marker = loads_json(data.decode("utf-8"))  # nested too deeply: a ValueError
    except (OSError, ValueError):
        return None
    if len(data) > MAX_MARKER_BYTES or not isinstance(marker, dict):
        return None
    files = marker.get("files")
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return set(files)


def _contents(folder: Path) -> tuple[set[str], set[str]]:
    """(regular files, everything else: folders, links, FIFOs...) under ``folder``, as paths
    relative to it with ``/``; links are not followed."""
    files: set[str] = set()
    others: set[str] = set()
    for root, dirs, names in os.walk(folder, followlinks=False):
        rel = Path(root).relative_to(folder)
        for name in dirs:
            others.add((rel / name).as_posix())
        for name in names:
            path = (rel / name).as_posix()
            try:
                regular = stat.S_ISREG(os.lstat(Path(root) / name).st_mode)
            except OSError:
                regular = False
            (files if regular else others).add(path)
    return files, others


def _looks_legacy(folder: Path, files: set[str]) -> bool:
    """Whether ``folder`` is a leaderboard written before the marker existed."""
    if not files or not all(LEGACY_FILES.fullmatch(f) for f in files) or "README.md" not in files:
        return False
    try:
        with open(folder / "README.md", encoding="utf-8") as fh:
            return fh.read(len(_LEGACY_README)) == _LEGACY_README
    except (OSError, UnicodeDecodeError):
        return False


def _parents(files: set[str]) -> set[str]:
    dirs = set()
    for f in files:
        parent = Path(f).parent
        while parent != Path("."):
            dirs.add(parent.as_posix())
            parent = parent.parent
    return dirs


def inspect(out: Path) -> tuple[set[str], list[str]]:
    """(gridbench's files in ``out``, everything else in it, sorted); both empty if ``out`` is
    missing. Raises ``GridbenchError`` if ``out`` is not a folder."""
    if not out.exists() and not out.is_symlink():
        return set(), []
    if not out.is_dir():
        raise GridbenchError(f"{out}: exists and is not a folder; choose another --out")
    files, others = _contents(out)
    listed = _marker_files(out)
    if listed is None:
        listed = files if _looks_legacy(out, files) else set()
    ours = files & listed
    foreign = (files - ours - {MARKER}) | (others - _parents(ours))
    return ours, sorted(foreign)


def check(out: str | Path, force: bool = False) -> None:
    """``GridbenchError`` (one line) unless ``out`` may be written: missing, empty, or holding
    gridbench's files only; with ``force``, any folder."""
    out = Path(out)
    _, foreign = inspect(out)
    if foreign and not force:
        shown = ", ".join(foreign[:_SHOWN]) + (", ..." if len(foreign) > _SHOWN else "")
        raise GridbenchError(
            f"{out}: holds {len(foreign)} file(s) gridbench did not write ({shown}); choose a "
            "new or empty folder for --out, or add --force to write beside them (gridbench's "
            "files replace those of the same name, the others stay)"
        )


class WriteError(GridbenchError, OSError):
    """Writing the leaderboard's files failed (a full disk, a file size limit, an I/O error):
    one line for the user (a ``GridbenchError``), an ``OSError`` (with its ``errno``) for
    callers of the API; ``out`` is as it was."""


#: How every SQLite database begins.
SQLITE_HEADER = b"SQLite format 3\x00"


def check_protected(out: str | Path, files: set[str], protect: Sequence[str | Path] = ()) -> None:
    """``GridbenchError`` (one line) where one of ``files`` (relative to ``out``), about to be
    replaced or removed, is a file gridbench never replaces: one of ``protect`` (the database
    the leaderboard reads, by ``os.path.samefile``), any SQLite database (by its header), or
    no regular file (a FIFO, device or socket). A link there is replaced itself, never
    followed, and a folder is ``_check_no_links``'s, so neither is looked into here."""
    out = Path(out)
    for f in sorted(files):
        path = out / f
        try:
            mode = os.lstat(path).st_mode
        except (FileNotFoundError, NotADirectoryError):
            continue
        except OSError as exc:
            raise GridbenchError(f"{path}: cannot check it: {_reason(exc)}") from None
        if stat.S_ISLNK(mode) or stat.S_ISDIR(mode):
            continue
        if not stat.S_ISREG(mode):
            raise GridbenchError(
                f"{path}: is {file_kind(mode)} where gridbench writes {f}; gridbench replaces "
                "regular files only: remove it or choose another --out"
            )
        for db in protect:
            with contextlib.suppress(OSError):
                if os.path.samefile(path, db):
                    raise GridbenchError(
                        f"{path}: is the results database this leaderboard reads; gridbench "
                        "never replaces it: move the database or choose another --out"
                    )
        try:
            fd = os.open(path, os.O_RDONLY | _NOFOLLOW | getattr(os, "O_NONBLOCK", 0))
            with os.fdopen(fd, "rb") as fh:
                head = fh.read(len(SQLITE_HEADER))
        except OSError:
            continue  # unreadable: not known to be a database
        if head == SQLITE_HEADER:
            raise GridbenchError(
                f"{path}: is a SQLite database where gridbench writes {f}; gridbench never "
                "replaces a database: move it or choose another --out"
            )


_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


@contextlib.contextmanager
def staged(
    out: str | Path, force: bool = False, protect: Sequence[str | Path] = ()
) -> Iterator[Path]:
    """An empty folder to write the leaderboard into; on leaving the ``with`` block without an
    error its files replace ``out``'s (see the module docstring), unless one of the files they
    replace or remove is one gridbench never replaces (``check_protected``: ``protect``, the
    database read, or any SQLite database). On an error (a full disk among them: one line)
    nothing in ``out`` changes and the staging folder is removed."""
    shown = Path(out)
    check(shown, force)
    target = Path(os.path.realpath(shown))
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        staging = stage.make(target, "leaderboard")  # and removes what a killed one left
        os.chmod(staging, file_mode(0o777))  # the folder becomes out: the umask's mode
    except OSError as exc:
        raise GridbenchError(f"{shown}: cannot create the output folder: {_reason(exc)}") from None
    try:
        yield staging
        files, _ = _contents(staging)
        _write_marker(staging, files)
        check(shown, force)  # again: the folder may have changed while the files were written
        ours, foreign = inspect(target)
        legacy = bool(ours) and _marker_files(target) is None
        mixed = bool(foreign) or legacy
        if mixed:
            _check_no_links(target, files | ours)
        check_protected(target, files | ours, protect)
    except BaseException as exc:
        shutil.rmtree(staging, ignore_errors=True)  # only what was written here
        if isinstance(exc, OSError):  # a full disk, a file size limit, an I/O error
            error = WriteError(
                f"{shown}: cannot write the leaderboard: {_reason(exc)}; {shown} is left as it was"
            )
            error.errno = exc.errno
            raise error from None
        raise
    try:
        _publish(staging, target, files, set() if legacy else ours, mixed)
    finally:
        _tidy(staging)


def _tidy(staging: Path) -> None:
    """Remove what is left of ``staging`` after publishing (the old output's remainder, or the
    merged files' emptied folders and staged marker): its marker and empty folders; a file
    anyone else put there keeps it (and its folders)."""
    with contextlib.suppress(OSError):
        (staging / MARKER).unlink()
    for root, _, _ in sorted(os.walk(staging), key=lambda w: -len(w[0])):  # deepest first
        with contextlib.suppress(OSError):
            os.rmdir(root)


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def _write_marker(folder: Path, files: set[str]) -> None:
    """The marker in ``folder``, written atomically (a temporary file, then ``os.replace``)."""
    text = json.dumps(
        {"written_by": "gridbench leaderboard", "files": sorted(files - {MARKER})}, indent=1
    )
    # mkstemp creates its file anew (O_EXCL): a link planted at a temporary name is not
    # followed; os.replace then replaces the marker's name itself.
    fd, tmp = tempfile.mkstemp(prefix=f"{MARKER}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            os.fchmod(fh.fileno(), file_mode())
            fh.write(text + "\n")
        os.replace(tmp, folder / MARKER)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def _publish(staging: Path, target: Path, files: set[str], ours: set[str], mixed: bool) -> None:
    """Put the staged leaderboard (``files``) in ``target``'s place, where ``ours`` are
    gridbench's files and ``mixed`` says whether others are there too (see the module
    docstring)."""
    try:
        if not target.exists():
            os.rename(staging, target)
        elif not mixed:
            if not _exchange(staging, target):
                old = Path(
                    tempfile.mkdtemp(
                        prefix=f".{stage.short_name(target.name)}.",
                        suffix=".old",
                        dir=target.parent,
                    )
                )
                os.rename(target, old / target.name)
                os.rename(staging, target)
                os.rename(old / target.name, staging)
                old.rmdir()
            _remove(staging, ours)  # the old output, now in the staging folder
        else:
            _merge(staging, target, files, ours)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.ENOTDIR):
            raise _link_error(target, exc.filename) from None
        raise GridbenchError(f"{target}: cannot write the output folder: {_reason(exc)}") from None


def _link_error(target: Path, where: object) -> GridbenchError:
    return GridbenchError(
        f"{target}: {where or 'a subfolder'} is a symlink or not a folder; gridbench writes "
        "nothing through a link: remove it or choose another --out"
    )


def _check_no_links(target: Path, files: set[str]) -> None:
    """``GridbenchError`` before anything changes if a folder on the way to one of ``files``
    (relative to ``target``) is a symlink or not a folder, or a file's place is a folder."""
    for f in sorted(files):
        parts = Path(f).parts
        for depth in range(1, len(parts) + 1):
            rel = Path(*parts[:depth])
            try:
                mode = os.lstat(target / rel).st_mode
            except FileNotFoundError:
                break
            except OSError as exc:
                raise GridbenchError(f"{target / rel}: cannot check it: {_reason(exc)}") from None
            last = depth == len(parts)
            if not last and not stat.S_ISDIR(mode):
                raise _link_error(target, rel.as_posix())
            if last and stat.S_ISDIR(mode):
                raise GridbenchError(
                    f"{target}: {rel.as_posix()} is a folder where gridbench writes a file; "
                    "choose another --out"
                )


_DIR_FLAGS = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_NOFOLLOW", 0)


@contextlib.contextmanager
def _folder_fd(target: Path, rel: str, create: bool) -> Iterator[int | None]:
    """A descriptor of ``target / rel``'s folder, reached without following a link (ELOOP or
    ENOTDIR where one is on the way); None where it is missing and ``create`` is False."""
    fds = [os.open(target, _DIR_FLAGS | getattr(os, "O_CLOEXEC", 0))]
    try:
        for part in Path(rel).parent.parts:
            try:
                fd = os.open(part, _DIR_FLAGS, dir_fd=fds[-1])
            except FileNotFoundError:
                if not create:
                    yield None
                    return
                os.mkdir(part, file_mode(0o777), dir_fd=fds[-1])
                fd = os.open(part, _DIR_FLAGS, dir_fd=fds[-1])
            fds.append(fd)
        yield fds[-1]
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.ENOTDIR):
            raise OSError(exc.errno, exc.strerror, rel) from None
        raise
    finally:
        for fd in fds:
            os.close(fd)


def _replace_into(staging: Path, target: Path, f: str) -> None:
    """``staging / f`` in the place of ``target / f`` (a link there is replaced, not followed)."""
    with _folder_fd(target, f, create=True) as fd:
        os.replace(staging / f, Path(f).name, dst_dir_fd=fd)


def _unlink_in(target: Path, f: str) -> None:
    """``target / f`` removed, reached without following a link; missing is fine."""
    with _folder_fd(target, f, create=False) as fd:
        if fd is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(Path(f).name, dir_fd=fd)


#: renameat2's "relative to the current folder" and its flag that swaps two paths.
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap the folders ``a`` and ``b`` in one step (Linux ``renameat2``); False where the
    system or file system cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_uint,
    ]
    renameat2.restype = ctypes.c_int
    result = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if result == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _remove(folder: Path, files: set[str]) -> None:
    """Remove ``files`` (gridbench's, relative to ``folder``), then the folders they leave
    empty; anything else stays."""
    for f in files | {MARKER}:
        _unlink_in(folder, f)
    for d in sorted(_parents(files), key=lambda p: -p.count("/")):
        with contextlib.suppress(OSError):
            (folder / d).rmdir()


def _merge(staging: Path, target: Path, files: set[str], ours: set[str]) -> None:
    """``--force`` into a folder with other files: gridbench's files in place one by one."""
    _write_marker(target, ours | files)  # every file that may be ours while this runs
    for f in sorted(files - {MARKER}):
        _replace_into(staging, target, f)
    for f in sorted(ours - files):
        _unlink_in(target, f)
    for d in sorted(_parents(ours - files) - _parents(files), key=lambda p: -p.count("/")):
        with contextlib.suppress(OSError):
            (target / d).rmdir()
    _write_marker(target, files)
