"""The one hardened way gridbench reads a YAML input (suite files, ROS map YAMLs).

``load_yaml(path, what)`` reads a *regular* file only (a FIFO, a device such as ``/dev/zero`` or a
folder is refused before anything is read, and opening never blocks), at most ``MAX_BYTES``,
as UTF-8, and parses it with a ``SafeLoader`` that also

- rejects duplicate mapping keys (naming the key and both lines),
- bounds nesting (``MAX_DEPTH`` levels) while composing, before Python's recursion limit,
- bounds the document's size *as expanded*: every node counts once per use, an alias counting
  the whole node it refers to, so an "alias bomb" of a few hundred bytes fails at once instead
  of growing to gigabytes when printed or dumped (``MAX_NODES``); an alias to a node that
  contains it is refused too.

Every problem is a ``GridbenchError`` with one line that names the file (and line, where known).
``check_regular`` is the same file-kind check for readers of other formats; ``check_output``
and ``file_mode`` are the writers' side (what an output path holds, without following a link or
blocking; the mode a new file gets under the umask). ``loads_json`` is the hardened JSON
reader: nesting past ``MAX_JSON_DEPTH`` is ``JSONTooDeep`` (a ``ValueError``), never a
``RecursionError``.
"""

from __future__ import annotations

import errno
import json
import os
import re
import stat
from collections.abc import Generator, Hashable
from pathlib import Path
from typing import Any, Protocol

import yaml

from gridbench.errors import GridbenchError

#: The largest YAML input read, in bytes (1 MiB).
MAX_BYTES = 1 << 20
#: The deepest nesting of lists and mappings accepted.
MAX_DEPTH = 64
#: The most nodes a document may hold with every alias expanded.
MAX_NODES = 100_000

#: The deepest nesting of JSON lists and objects read (``loads_json``, ``json_depth``): well
#: below Python's recursion limit, so a value read may be parsed and written again anywhere.
MAX_JSON_DEPTH = 500

_MERGE_TAG = "tag:yaml.org,2002:merge"


class _Refused(Exception):
    """A limit or rule of the loader, with the 1-based line where it was found."""

    def __init__(self, message: str, line: int | None) -> None:
        super().__init__(message)
        self.message = message
        self.line = line


class _Mark(Protocol):
    """Where a YAML event or node starts (``yaml.Mark``, or the C loader's)."""

    @property
    def line(self) -> int: ...


def _line(mark: _Mark | None) -> int | None:
    return mark.line + 1 if mark is not None else None


def file_kind(mode: int) -> str:
    """What a file of ``stat`` mode ``mode`` is, in words ("a FIFO (named pipe)", ...)."""
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def check_regular(path: str | Path, what: str) -> None:
    """``GridbenchError`` when ``path`` exists and is not a regular file (a folder, FIFO,
    device, socket); a missing file is left to the caller's own message."""
    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return
    except OSError as exc:
        if exc.errno == errno.ELOOP:  # a symlink loop: as missing, like Path.is_file
            return
        raise GridbenchError(f"{path}: cannot read {what} file: {_reason(exc)}") from None
    except ValueError as exc:
        raise GridbenchError(f"{path}: cannot read {what} file: {_reason(exc)}") from None
    if not stat.S_ISREG(mode):
        raise GridbenchError(f"{path}: {what} file is {file_kind(mode)}, not a regular file")


#: The longest file name (one path component) and path most file systems take, in bytes.
NAME_MAX = 255
PATH_MAX = 4096


def check_name(path: str | Path, what: str) -> None:
    """``GridbenchError`` (one line naming ``what`` and the name) when the name ``path`` cannot
    be used: a byte that is not UTF-8 (a surrogate from ``os.fsdecode``: gridbench stores and
    shows file names as text), a NUL byte, or a component or whole path longer than the file
    system takes (ENAMETOOLONG). What the name points at is not checked here."""
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raw = os.fsencode(text[exc.start : exc.end])
        shown = text.encode("utf-8", "backslashreplace").decode("ascii", "backslashreplace")
        raise GridbenchError(
            f"{what} {shown}: the name is not UTF-8 text (byte 0x{raw[0]:02x}); gridbench "
            "stores and shows file names as text: rename it"
        ) from None
    if "\0" in text:
        raise GridbenchError(f"{what} {text!r}: the name holds a NUL byte")
    raw = os.fsencode(text)
    longest = max((len(part) for part in raw.split(b"/")), default=0)
    too_long = longest > NAME_MAX or len(raw) > PATH_MAX
    if not too_long:
        try:
            os.lstat(raw)
        except OSError as exc:
            too_long = exc.errno == errno.ENAMETOOLONG
    if too_long:
        raise GridbenchError(
            f"{what} {text}: file name too long ({len(raw)} bytes, the longest part "
            f"{longest}; at most {NAME_MAX} a part and {PATH_MAX} in all)"
        )


def check_output(path: str | Path, what: str) -> bool:
    """Whether the output ``path`` holds a regular file (False: nothing there yet, and its
    folder exists); ``GridbenchError`` (one line) when it is a symlink (gridbench writes no file
    through a link), a folder, FIFO, device or socket, or its folder is missing. Nothing is
    opened: ``lstat`` only, so a FIFO never blocks."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        parent = Path(path).parent
        if not parent.is_dir():
            raise GridbenchError(f"{path}: {what}: folder {parent} does not exist") from None
        return False
    except (OSError, ValueError) as exc:
        raise GridbenchError(f"{path}: {what}: cannot check it: {_reason(exc)}") from None
    if stat.S_ISLNK(mode):
        raise GridbenchError(
            f"{path}: {what} is a symlink; gridbench writes no file through a link: "
            "choose another path"
        )
    if not stat.S_ISREG(mode):
        raise GridbenchError(
            f"{path}: {what} is {file_kind(mode)}, not a regular file; it is not "
            "replaced: choose another path"
        )
    return True


def file_mode(base: int = 0o666) -> int:
    """The mode a new file (``base`` 0o666) or folder (0o777) gets here: ``base`` less the
    umask, read without changing the umask where ``/proc`` says it."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return base & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return base & ~mask


def _reason(exc: BaseException) -> str:
    text = str(getattr(exc, "strerror", None) or exc)
    return text.splitlines()[0] if text else type(exc).__name__


def read_regular(path: str | Path, what: str, limit: int = MAX_BYTES) -> bytes:
    """The bytes of the regular file ``path`` (at most ``limit``); ``GridbenchError`` otherwise.
    Never blocks: a FIFO is refused before it is opened, and opened without blocking if it
    appears in between."""
    return b"".join(iter_regular(path, what, limit))


def iter_regular(
    path: str | Path, what: str, limit: int = MAX_BYTES
) -> Generator[bytes, None, None]:
    """``read_regular``'s bytes in chunks of at most 64 KiB, for readers that need not hold
    the whole file (a digest); the same checks, and the limit raised before the chunk that
    passes it is yielded."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise GridbenchError(f"{path}: {what} file not found") from None
    except (OSError, ValueError) as exc:
        raise GridbenchError(f"{path}: cannot read {what} file: {_reason(exc)}") from None
    if not stat.S_ISREG(mode):
        raise GridbenchError(f"{path}: {what} file is {file_kind(mode)}, not a regular file")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise GridbenchError(f"{path}: {what} file not found") from None
    except OSError as exc:
        raise GridbenchError(f"{path}: cannot read {what} file: {_reason(exc)}") from None
    try:
        try:
            mode = os.fstat(fd).st_mode
        except OSError as exc:
            raise GridbenchError(f"{path}: cannot read {what} file: {_reason(exc)}") from None
        if not stat.S_ISREG(mode):  # swapped for something else since the stat above
            raise GridbenchError(f"{path}: {what} file is {file_kind(mode)}, not a regular file")
        size = 0
        while True:
            try:
                chunk = os.read(fd, min(1 << 16, limit + 1 - size))
            except OSError as exc:
                raise GridbenchError(f"{path}: cannot read {what} file: {_reason(exc)}") from None
            if not chunk:
                break
            size += len(chunk)
            if size > limit:
                raise GridbenchError(
                    f"{path}: {what} file is larger than {_size_text(limit)}, the most "
                    "gridbench reads"
                )
            yield chunk
    finally:
        os.close(fd)


def _size_text(limit: int) -> str:
    if limit >= 1 << 20 and limit % (1 << 20) == 0:
        return f"{limit >> 20} MiB"
    return f"{limit} bytes"


class _Loader(yaml.SafeLoader):
    """SafeLoader with duplicate keys rejected and nesting and expanded size bounded."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._total = 0
        self._sizes: dict[int, int] = {}

    def compose_document(self) -> yaml.Node | None:
        self._depth, self._total, self._sizes = 0, 0, {}
        return super().compose_document()

    def _count(self, n: int, mark: _Mark | None) -> None:
        self._total += n
        if self._total > MAX_NODES:
            raise _Refused(
                f"YAML document too big: more than {MAX_NODES} values with its aliases "
                "expanded (an alias bomb?)",
                _line(mark),
            )

    def compose_node(self, parent: yaml.Node | None, index: int) -> yaml.Node | None:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            node = self.anchors.get(event.anchor)
            if node is not None:
                size = self._sizes.get(id(node))
                if size is None:
                    raise _Refused(
                        f"alias *{event.anchor} refers to a value that contains it",
                        _line(event.start_mark),
                    )
                self._count(size, event.start_mark)
            return super().compose_node(parent, index)
        event = self.peek_event()
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise _Refused(
                f"YAML nested more than {MAX_DEPTH} levels deep", _line(event.start_mark)
            )
        start = self._total
        self._count(1, event.start_mark)
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        self._sizes[id(node)] = self._total - start
        return node

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Hashable, Any]:
        if isinstance(node, yaml.MappingNode):
            seen: dict[tuple[str, object], int | None] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG:
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    marker = (type(key).__name__, key)
                    hash(marker)
                except TypeError:
                    continue  # the base class refuses unhashable keys
                line = _line(key_node.start_mark)
                if marker in seen:
                    first = seen[marker]
                    raise _Refused(
                        f"duplicate key {_show_key(key)}"
                        + (f" (first on line {first})" if first is not None else ""),
                        line,
                    )
                seen[marker] = line
        return super().construct_mapping(node, deep=deep)


def _show_key(key: object) -> str:
    text = repr(key)
    return text if len(text) <= 60 else text[:57] + "..."


def load_yaml(path: str | Path, what: str = "suite") -> Any:
    """The YAML document in the file ``path`` (``what`` names the kind of file in messages:
    ``"suite"``, ``"map YAML"``); ``GridbenchError`` with one line naming the file otherwise."""
    data = read_regular(path, what)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise GridbenchError(f"{path}:{line}: {what} file is not UTF-8 text") from None
    try:
        loader = _Loader(text)
    except yaml.reader.ReaderError as exc:  # a control character the YAML reader refuses
        line = text[: exc.position].count("\n") + 1
        raise GridbenchError(
            f"{path}:{line}: YAML syntax error: unacceptable character #x{exc.character:04x}"
        ) from None
    try:
        return loader.get_single_data()
    except _Refused as exc:
        where = f"{exc.line}:" if exc.line is not None else ""
        raise GridbenchError(f"{path}:{where} {exc.message}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{mark.line + 1}:" if mark is not None else ""
        problem = getattr(exc, "problem", None) or (str(exc).splitlines() or ["invalid"])[0]
        raise GridbenchError(f"{path}:{where} YAML syntax error: {problem}") from None
    except RecursionError:  # not expected with MAX_DEPTH; kept as a last guard
        raise GridbenchError(f"{path}: YAML nested too deeply") from None
    finally:
        loader.dispose()


class JSONTooDeep(ValueError):
    """JSON text nested more than ``MAX_JSON_DEPTH`` levels deep."""


#: A JSON string (its escapes included); every byte that is no bracket; braces as brackets.
_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"?', re.DOTALL)
_NO_BRACKET = bytes(b for b in range(256) if b not in b"[]{}")
_ONE_KIND = bytes.maketrans(b"{}", b"[]")


def json_depth(text: str, limit: int | None = None) -> int:
    """How deeply the lists and objects of the JSON text ``text`` nest (0 for a scalar), by its
    brackets outside strings; for text that is no JSON, how deeply its open brackets go. With
    ``limit``, counting may stop once past it (the result is then over ``limit``)."""
    if text.count("[") + text.count("{") == 0:
        return 0
    if '"' in text:
        text = _JSON_STRING.sub("", text)
    # Only the brackets, as bytes (UTF-8 continuation bytes are never ASCII): C speed.
    brackets = text.encode("utf-8", "surrogatepass").translate(_ONE_KIND, _NO_BRACKET)
    # Each pass removes every innermost pair (a leaf), so the height drops by one a pass.
    passes = 0
    while brackets and (limit is None or passes <= limit):
        shorter = brackets.replace(b"[]", b"")
        if len(shorter) == len(brackets):
            break
        brackets, passes = shorter, passes + 1
    return passes + brackets.count(b"[")  # what is left opens brackets it never closes


def too_deep(text: str, limit: int = MAX_JSON_DEPTH) -> bool:
    """Whether the JSON text ``text`` nests more than ``limit`` levels deep (cheap unless
    it holds more than ``limit`` opening brackets)."""
    return text.count("[") + text.count("{") > limit and json_depth(text, limit) > limit


def loads_json(text: str | bytes, **kwargs: Any) -> Any:
    """``json.loads(text, **kwargs)``, with text nested more than ``MAX_JSON_DEPTH`` levels
    deep refused (``JSONTooDeep``, a ``ValueError``) instead of a ``RecursionError``."""
    if isinstance(text, bytes | bytearray):
        text = text.decode("utf-8")
    if isinstance(text, str) and too_deep(text):
        raise JSONTooDeep(f"nested more than {MAX_JSON_DEPTH} levels deep")
    try:
        return json.loads(text, **kwargs)
    except RecursionError:  # not expected below MAX_JSON_DEPTH; kept as a last guard
        raise JSONTooDeep(f"nested more than {MAX_JSON_DEPTH} levels deep") from None
