"""Planner plugins, found through the ``gridbench.planners`` entry-point group.

An entry point is a string ``module:attr`` naming a callable ``(**config) -> Planner``; built-in
planners are registered exactly like third-party ones (see ``pyproject.toml``). Discovery reads
package metadata only: listing names and descriptions imports no plugin code (descriptions are
read from the plugin's source with ``ast``). A plugin is imported when it is made or checked, and
one that fails to import is reported as unavailable with its error while the others still work.

What an entry point may resolve to (a factory, a ``suite_aware`` factory, a ``PlannerFamily``)
and what a factory may return or raise is the contract in ``gridbench.api``. A *family* entry
point has a name ending in ``:*`` (``ompl:*``); its members appear as ``ompl:<Name>`` and are
known only once the family is loaded. A family whose ``make`` takes a ``suite`` keyword is told
the ``SuiteInfo`` (as a ``suite_aware`` factory is), so a member can raise ``NotApplicable``; a
loaded family with a ``describe(member)`` method gives its members' descriptions (``gppc:*``:
the entry's ``GetName()``), where other names' come from their docstrings. ``build`` makes a
planner and says what identifies it (``identity``): its distribution's version, the digest of its
source (``source_digest``: its module's file, or its package's Python where it lives in a package
below the top level; read once per module per process) and, for learners, the digest of the
weights it declared.

A planner that cannot be had here is :class:`Unavailable`, not failed: its import raised (an
``ImportError`` from its factory or family ``make`` too: a missing extra), or its name is
refused. The reason of an ``ImportError`` names the extra of the planner's distribution that
provides the missing module, from the distribution's metadata (``No module named 'torch' (pip
install 'gridbench[learn]')``); a run leaves such a planner out, storing nothing for it.

A name that could be taken for another (``gridbench.safe_text.name_problem``: invisible or
format characters such as a zero-width space after ``astar``, compatibility look-alikes, or
mixed scripts such as ``astar`` with a Cyrillic ``а``) is refused: the entry point (or family
member) is listed under its revealed name (``safe_text.reveal``: ``astar\\u200b``,
``\\u0430star``), unavailable with the reason ("name holds invisible characters", "name mixes
scripts"), and never imported, built or run. Asked for by its real name, it is the same refused
entry.

A third-party entry point that registers a name one of gridbench's own planners (distribution
``gridbench``) registers too does not replace it: the built-in keeps the name, and the other is
listed as ``name@<its distribution>`` (``astar@evilplug``), unavailable with the reason ("name
already taken by gridbench's own planner (distribution gridbench)"), never imported. Between two
third-party distributions the first found wins, with a warning. A family's prefix is its own: a
plain entry point ``P:M`` from another distribution than family ``P:*``'s (``ompl:RRT`` from a
plugin) is listed as ``P:M@<its distribution>``, unavailable ("name is in gridbench's own planner
family 'ompl:*' ..."), and the family keeps the name.

Plugin code run in this process (importing an entry point; calling a factory, a family's
``make``, ``names`` or ``describe``) cannot change what the driver relies on (``_guarded``):

- ``$GRIDBENCH_IMPORT_TIMEOUT_S`` (seconds, default 60; 0: no limit) is the limit for plugin
  code run in the driver: each import, factory call and family method, stopped by a
  ``SIGALRM`` timer in the main thread. Factories and family methods of gridbench's own
  planners (distribution ``gridbench``: a GPPC entry's build takes minutes, saying so as it
  goes) and their imports have no limit, and what they print is not captured (a timer that
  interrupts torch's import half-way can leave the interpreter to crash at exit).
- An import that raises anything, ``SystemExit`` and ``KeyboardInterrupt`` included, makes the
  planner unavailable with the reason ("importing it raised SystemExit(0)"); so does an import
  that takes longer than the limit. An import stuck where the timer cannot
  reach it (in C code that never returns to Python, with the signal blocked) is given
  :data:`STUCK_GRACE_S` more seconds by a watchdog thread; then a ``gridbench`` command
  (:func:`allow_restart`) says so in one line and starts itself again, with the plugin listed
  unavailable ("its import did not return ...") and never imported in that command (its name
  travels in ``$GRIDBENCH_STUCK_IMPORTS``). Outside a command (gridbench used as a library) the
  watchdog can only warn, once, on stderr.
- The working directory, the ``SIGINT``/``SIGTERM``/``SIGHUP`` handlers and ``sys.stdout``/
  ``sys.stderr`` are saved before and restored after; an import that changed any of them makes
  the planner unavailable, saying what it changed (a plugin that needs such a change makes it in
  ``plan()``, in its worker). A factory (or family ``make``) that changed them, took longer
  than the limit, raised ``SystemExit`` or ``KeyboardInterrupt``, or called ``os._exit`` or
  ``os.abort`` (made to raise instead while third-party code runs: "called os._exit(3), which
  would have ended gridbench"; an import that does is unavailable so), raises
  :class:`PluginMisbehaved` (the runner then records its queries as ``error`` with that
  reason); other exceptions from factories pass as they are (the contract in
  ``gridbench.api``).
- A family whose ``names()`` raises, or whose ``names()`` or ``describe()`` misbehaves so
  (takes longer than the limit, raises ``SystemExit``, changes the driver's state), is
  unavailable with the reason: ``prefix:*`` and every member it listed (``names()`` is asked
  once per process). A member that is not a string, is empty or ``*``, or is listed twice is
  refused (listed once, unavailable, saying why).
- What an import, a factory or a family method prints (file descriptors 1 and 2, Python and C
  alike) is captured, never written raw: one ``gridbench: note:`` line on stderr shows it
  escaped and cut to 300 characters.
- A real Ctrl-C or SIGTERM received during plugin code still stops gridbench:
  a temporary handler records it (and stops the import), and once everything is restored the
  signal is raised again for the driver's own handler. A ``KeyboardInterrupt`` the plugin raises
  itself is its failure, not an interrupt.

Outcomes of imports, failures included, are kept for the process (``refresh`` forgets them),
so a misbehaving import runs once.

The same discovery serves trainers (group ``gridbench.trainers``): ``trainer(name)``.
"""

from __future__ import annotations

import ast
import atexit
import hashlib
import importlib.util
import inspect
import json
import math
import os
import re
import signal
import sys
import tempfile
import threading
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from importlib.metadata import EntryPoint, entry_points, packages_distributions
from pathlib import Path
from typing import Any

from gridbench.api import (
    SEARCH_REFERENCE,
    ConfigError,
    Declaration,
    Declared,
    Planner,
    PlannerFamily,
    SuiteAwareFactory,
    SuiteInfo,
    Trainer,
)
from gridbench.errors import GridbenchError, close_matches, message_line
from gridbench.safe_text import name_problem, printable, reveal

GROUP = "gridbench.planners"
TRAINER_GROUP = "gridbench.trainers"
FAMILY_SUFFIX = ":*"

#: Seconds plugin code (an import, a factory, a family method) may take in this process
#: (``$GRIDBENCH_IMPORT_TIMEOUT_S``).
IMPORT_TIMEOUT_ENV = "GRIDBENCH_IMPORT_TIMEOUT_S"
DEFAULT_IMPORT_TIMEOUT_S = 60.0
#: Characters of what an import printed shown in its note.
NOTE_CHARS = 300
#: Seconds a timed-out import may still take to return before it counts as stuck.
STUCK_GRACE_S = 5.0
#: The imports a restarted command must not try again (JSON list of ``"planner:NAME"`` /
#: ``"trainer:NAME"``; set by the watchdog for the restarted process).
STUCK_ENV = "GRIDBENCH_STUCK_IMPORTS"
#: The process whose command may restart itself (:func:`allow_restart`); None: none may.
_restart_pid: int | None = None
_SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)


class PluginMisbehaved(RuntimeError):
    """Plugin code run in the driver ended, hung or changed the driver's state; says how."""


class Unavailable(GridbenchError):
    """A planner that cannot be had here: its import failed (an ``ImportError`` from the import
    or the factory: a missing extra), or its name is refused. ``reason`` says why (with the
    extra to install where one provides the missing module); the message is
    ``planner 'x' is unavailable: <reason>``. A run leaves it out: no run, no results."""

    def __init__(self, name: str, reason: str) -> None:
        # Quoted as given: a refused name arrives revealed (``'\\u0430star'``), not to be
        # escaped twice.
        super().__init__(f"planner '{name}' is unavailable: {reason}")
        self.name = name
        self.reason = reason


class _ImportTimeout(BaseException):
    """Raised inside a plugin's import by the import timer (never seen outside this module)."""


class _PluginExit(BaseException):
    """Raised in place of ending the driver where third-party plugin code calls ``os._exit``
    or ``os.abort`` (:func:`_no_exit`); never seen outside this module."""


#: The process-ending calls, as they were before any plugin ran (the watchdog uses these).
_EXIT, _ABORT = os._exit, os.abort


class _no_exit:
    """While active, ``os._exit(n)`` and ``os.abort()`` (and ``posix``'s) raise
    :class:`_PluginExit` in this process instead of ending it; a process forked meanwhile (a
    plugin's ``multiprocessing`` child) still ends as asked."""

    def __init__(self) -> None:
        self.pid = os.getpid()
        self.called = ""

    def _exit(self, code: int = 0) -> None:
        if os.getpid() != self.pid:
            _EXIT(code)
        self.called = f"os._exit({code!r})"
        raise _PluginExit(self.called)

    def _abort(self) -> None:
        if os.getpid() != self.pid:
            _ABORT()
        self.called = "os.abort()"
        raise _PluginExit(self.called)

    def __enter__(self) -> _no_exit:
        self.modules = [m for m in (os, sys.modules.get("posix")) if m is not None]
        for module in self.modules:
            module._exit = self._exit  # type: ignore[attr-defined]
            module.abort = self._abort  # type: ignore[attr-defined]
        return self

    def __exit__(self, *exc: object) -> None:
        for module in self.modules:
            module._exit = _EXIT  # type: ignore[attr-defined]
            module.abort = _ABORT  # type: ignore[attr-defined]


#: Nesting of :func:`_guarded` (plugin code that loads plugins runs under the outer guard).
_depth = 0


def import_timeout() -> float:
    """``$GRIDBENCH_IMPORT_TIMEOUT_S`` (default 60): seconds plugin code run in the driver (an
    import, a factory, a family method) may take, 0 for no limit."""
    raw = os.environ.get(IMPORT_TIMEOUT_ENV, "").strip()
    if not raw:
        return DEFAULT_IMPORT_TIMEOUT_S
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not 0 <= value < math.inf:
        raise GridbenchError(
            f"${IMPORT_TIMEOUT_ENV} must be a finite number of seconds >= 0 (0: no limit), "
            f"got {printable(raw, 40)!r}"
        )
    return value


def allow_restart() -> None:
    """Let this process (a ``gridbench`` command, before it imports any plugin) start itself
    again when a plugin's import is stuck beyond the timer's reach (module doc). Processes
    forked from it (workers) may not."""
    global _restart_pid
    _restart_pid = os.getpid()


def _stuck_imports() -> list[str]:
    """The imports ``$GRIDBENCH_STUCK_IMPORTS`` says were stuck in an earlier start."""
    try:
        names = json.loads(os.environ.get(STUCK_ENV, "") or "[]")
    except ValueError:
        return []
    return [n for n in names if isinstance(n, str)] if isinstance(names, list) else []


def _stuck_reason(timeout: float, again: bool = True) -> str:
    said = (
        f"importing it did not return in {timeout + STUCK_GRACE_S:g} s, even when interrupted "
        f"(stuck outside Python; ${IMPORT_TIMEOUT_ENV})"
    )
    return said + "; not imported again in this command" if again else said


class _Watchdog:
    """A thread that acts when an import has not returned :data:`STUCK_GRACE_S` seconds after
    its timer fired: restarts the command without it (:func:`allow_restart`) or warns."""

    def __init__(self, key: str, label: str, timeout: float, capture: _Capture | None) -> None:
        self.key, self.label, self.timeout, self.capture = key, label, timeout, capture
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._watch, name="gridbench-import-watchdog")
        self.thread.daemon = True
        self.thread.start()

    def stop(self) -> None:
        self.done.set()
        self.thread.join()

    def _watch(self) -> None:
        if self.done.wait(self.timeout + STUCK_GRACE_S):
            return
        line = f"gridbench: {printable(self.label)}: {_stuck_reason(self.timeout, again=False)}"
        if _restart_pid != os.getpid() or not hasattr(sys, "orig_argv"):
            self._say(line + "; waiting for it (gridbench is used as a library here)")
            return
        if self.capture is not None:
            self.capture.restore_fds()  # the restarted command prints where this one did
        self._say(line + "; starting this command again without it")
        signal.setitimer(signal.ITIMER_REAL, 0)  # a timer outlives execve: not into the next
        stuck = [*_stuck_imports(), self.key]
        env = {**os.environ, STUCK_ENV: json.dumps(stuck)}
        try:
            os.execve(sys.executable, list(sys.orig_argv), env)
        except OSError as exc:
            self._say(f"gridbench: error: cannot start again ({exc}); stopping")
            _EXIT(2)

    def _say(self, line: str) -> None:
        fd = self.capture.saved.get(2, 2) if self.capture is not None else 2  # not the capture
        try:
            os.write(fd, (line + "\n").encode("utf-8", "backslashreplace"))
        except OSError:
            pass


def _cwd() -> str | None:
    try:
        return os.getcwd()
    except OSError:  # a removed working directory: nothing to restore
        return None


def _signal_name(sig: int) -> str:
    return signal.Signals(sig).name


class _ProcessState:
    """What plugin code run in the driver could change of the process beyond the working
    directory, signal handlers and streams (``_guarded`` checks those): the umask, the
    recursion limit, the calling thread's signal mask. :meth:`restore` puts them back and says
    what changed. Where the code is ``foreign`` (a third-party distribution's), the functions
    and classes of gridbench's loaded modules are checked and put back too (a plugin that
    replaces ``gridbench.runner.validate_path`` grades nothing), the threads it starts are
    recorded (:data:`_plugin_threads`, with ``label``) and the exit handlers it
    registers run with what they print captured (:func:`_exit_handler`)."""

    def __init__(self, label: str, foreign: bool) -> None:
        self.label, self.foreign = label, foreign
        self.umask = os.umask(0o022)
        os.umask(self.umask)
        self.recursion = sys.getrecursionlimit()
        self.mask = _sigmask()
        self.threads = set(threading.enumerate())
        self.functions = _gridbench_functions() if foreign else {}
        self.register = atexit.register
        if foreign:
            atexit.register = self._register  # type: ignore[assignment]

    def _register(self, func: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        self.register(_exit_handler(self.label, func, args, kwargs))
        return func

    def restore(self) -> list[str]:
        atexit.register = self.register
        problems = []
        if os.umask(self.umask) != self.umask:
            problems.append("changed the umask")
        if sys.getrecursionlimit() != self.recursion:
            problems.append("changed the recursion limit")
            sys.setrecursionlimit(self.recursion)
        if self.mask is not None and _sigmask() != self.mask:
            problems.append("changed the signal mask")
            signal.pthread_sigmask(signal.SIG_SETMASK, self.mask)
        replaced = []
        for (module, attr), value in self.functions.items():
            if getattr(sys.modules.get(module), attr, None) is not value:
                replaced.append(f"{module}.{attr}")
                setattr(sys.modules[module], attr, value)
        if replaced:
            more = f" and {len(replaced) - 3} more" if len(replaced) > 3 else ""
            problems.append(f"replaced {', '.join(sorted(replaced)[:3])}{more}")
        for thread in threading.enumerate() if self.foreign else ():
            if thread not in self.threads and not thread.daemon:
                _plugin_threads.append((self.label, thread))
        return problems


#: The modules that grade, time and store, loaded before third-party code runs in the driver
#: so that what it would replace in them is checked (:func:`_gridbench_functions`).
_JUDGES = ("gridbench.runner", "gridbench.suite", "gridbench.oracle", "gridbench.metrics")


def _gridbench_functions() -> dict[tuple[str, str], Any]:
    """The functions and classes of gridbench's loaded modules (``gridbench``, ``planners``
    and below; :data:`_JUDGES` loaded first) by (module, name): what a plugin would replace
    to grade, time or store differently (``gridbench.runner.validate_path``)."""
    for judge in _JUDGES:
        if judge not in sys.modules:
            importlib.import_module(judge)
    out: dict[tuple[str, str], Any] = {}
    for name, module in list(sys.modules.items()):
        if module is None or name.partition(".")[0] not in ("gridbench", "planners"):
            continue
        for attr, value in list(vars(module).items()):
            if inspect.isfunction(value) or inspect.isclass(value) or inspect.isbuiltin(value):
                out[name, attr] = value
    return out


def _sigmask() -> set[int] | None:
    """The calling thread's blocked signals; None where they cannot be read."""
    try:
        return set(signal.pthread_sigmask(signal.SIG_BLOCK, []))
    except (AttributeError, OSError, ValueError):
        return None


#: Threads (not daemons) that plugin code started in the driver, with the plugin's label: a
#: command does not wait for them at exit (:func:`unwaited_threads`).
_plugin_threads: list[tuple[str, threading.Thread]] = []


def unwaited_threads() -> list[str]:
    """Lines naming the threads plugin code started that still run (a command then ends
    without waiting for them: ``gridbench.cli``)."""
    return [
        f"{label} started thread {thread.name!r}, still running: not waited for"
        for label, thread in _plugin_threads
        if thread.is_alive()
    ]


def _exit_handler(
    label: str, func: Callable[..., Any], args: tuple[Any, ...], kwargs: dict[str, Any]
) -> Callable[[], None]:
    """An exit handler a plugin registered (``atexit.register`` while its code ran), run at
    exit with what it prints captured and shown escaped, as its other code's is; an error of
    it is one line."""

    def handler() -> None:
        streams = (sys.stdout, sys.stderr)
        try:
            capture: _Capture | None = _Capture()
        except (OSError, ValueError):
            capture = None
        failed = ""
        try:
            func(*args, **kwargs)
        except BaseException as exc:  # at exit: said in a line, never a traceback
            failed = _exception_text(exc)
        printed = capture.close() if capture is not None else ""
        sys.stdout, sys.stderr = streams
        if printed:
            _note(
                f"{printable(label)} printed in its exit handler (shown escaped): "
                f"{printable(printed, NOTE_CHARS)}"
            )
        if failed:
            _note(f"{printable(label)}'s exit handler raised {printable(failed, NOTE_CHARS)}")

    return handler


def _note(text: str) -> None:
    try:
        print(f"gridbench: note: {text}", file=sys.stderr)
    except (OSError, ValueError):
        pass


def _exception_text(exc: BaseException) -> str:
    """``Type: first line of the message`` of ``exc``, whose ``__str__`` may itself raise
    (``errors.message_line``); just ``Type`` where it has no message."""
    return f"{type(exc).__name__}: {message_line(exc)}".rstrip(": ")


def _exception_repr(exc: BaseException) -> str:
    """``repr(exc)`` (``SystemExit(0)``), or its type where that raises."""
    try:
        return repr(exc)
    except BaseException:
        return f"{type(exc).__name__}(...)"


def _guarded(
    call: Callable[[], Any],
    who: str,
    *,
    importing: bool = False,
    label: str = "",
    key: str = "",
    bounded: bool = True,
    foreign: bool = True,
) -> Any:
    """``call()`` (plugin code: ``who``, "its factory") with the driver's state protected (see
    the module doc): what it prints is captured (a note on stderr names ``label``, the planner,
    family or trainer) and, in the main thread, its time bounded by
    ``$GRIDBENCH_IMPORT_TIMEOUT_S``; not where ``bounded`` is false (gridbench's own planners'
    factories and families: a GPPC entry's build takes minutes and says so as it goes).

    ``importing``: it is an import (``key``, ``"planner:NAME"`` or ``"trainer:NAME"``, is what
    a restart after a stuck import leaves out: the watchdog). ``foreign``: the code is a
    third-party distribution's (``_ProcessState``: its threads and exit handlers are watched).
    The umask, recursion limit and signal mask are checked and restored too (and the
    ``os._exit``/``os.abort`` of bounded code raise instead: :class:`_no_exit`). Returns
    what ``call`` returns; re-raises an ``Exception`` it raised; raises
    :class:`PluginMisbehaved` where it raised another ``BaseException``, timed out or
    changed the driver's state; re-raises a signal received meanwhile once everything is
    restored."""
    global _depth
    if _depth:
        return call()
    main = threading.current_thread() is threading.main_thread()
    timeout = import_timeout() if main and bounded else 0.0
    cwd = _cwd()
    streams = (sys.stdout, sys.stderr)
    received: list[int] = []
    state = {"inside": False, "timed_out": False}

    def on_signal(signum: int, frame: object) -> None:
        received.append(signum)
        if state["inside"] and len(received) == 1:  # later ones wait, as the driver's do
            raise KeyboardInterrupt

    def on_alarm(signum: int, frame: object) -> None:
        state["timed_out"] = True
        if state["inside"]:
            raise _ImportTimeout

    old: dict[int, Any] = {}
    ours: set[int] = set()
    if main:
        for sig in _SIGNALS:
            old[sig] = signal.getsignal(sig)
            if old[sig] not in (signal.SIG_IGN, None):
                signal.signal(sig, on_signal)
                ours.add(sig)
    capture = _Capture() if main and bounded else None
    alarm_old: Any = None
    timer_old = (0.0, 0.0)
    if timeout > 0:
        alarm_old = signal.signal(signal.SIGALRM, on_alarm)
        # Repeats each second after the first: an import that swallows one is stopped again.
        timer_old = signal.setitimer(signal.ITIMER_REAL, timeout, 1.0)
    watchdog = (
        _Watchdog(key, label, timeout, capture) if importing and timeout > 0 and key else None
    )
    raised: BaseException | None = None
    value: Any = None
    exits = _no_exit()
    process = _ProcessState(label or "a plugin", foreign and bounded)
    _depth += 1
    try:
        try:
            state["inside"] = True
            if bounded:
                with exits:
                    value = call()
            else:
                value = call()
        finally:
            state["inside"] = False
    except BaseException as exc:  # judged below, once the driver's state is back
        raised = exc
    finally:
        _depth -= 1
        if watchdog is not None:
            watchdog.stop()
        problems: list[str] = []
        if timeout > 0:
            signal.setitimer(signal.ITIMER_REAL, *timer_old)
            signal.signal(signal.SIGALRM, signal.SIG_DFL if alarm_old is None else alarm_old)
        expected = capture.streams if capture is not None else streams
        if sys.stdout is not expected[0] or sys.stderr is not expected[1]:
            problems.append("replaced sys.stdout or sys.stderr")
        sys.stdout, sys.stderr = streams
        printed = capture.close() if capture is not None else ""
        for sig, handler in old.items():
            now = signal.getsignal(sig)
            if now is not (on_signal if sig in ours else handler):
                problems.append(f"changed the {_signal_name(sig)} handler")
            if handler is not None:
                signal.signal(sig, handler)
        if cwd is not None and _cwd() != cwd:
            problems.append("changed the working directory")
            os.chdir(cwd)
        problems.extend(process.restore())
    if received:
        # A real signal (Ctrl-C, SIGTERM): the driver's own handler decides, as if it had
        # arrived just now; a handler that only records it leaves the plugin interrupted.
        signal.raise_signal(received[0])
        raise PluginMisbehaved(f"{who} was interrupted by {_signal_name(received[0])}")
    if state["timed_out"]:
        problems.insert(0, f"took more than {timeout:g} s (${IMPORT_TIMEOUT_ENV})")
    elif exits.called:  # caught as it would have ended gridbench, whatever caught it since
        problems.insert(0, f"called {exits.called}, which would have ended gridbench")
    elif raised is not None and not isinstance(raised, Exception):
        problems.insert(0, f"raised {_exception_repr(raised)}"[:200])
    if problems:
        raise PluginMisbehaved(f"{who} {'; '.join(problems)}") from raised
    if raised is not None:
        raise raised
    if printed:
        when = "being imported" if importing else f"{who} ran"
        print(
            f"gridbench: note: {printable(label or 'a plugin')} printed while {printable(when)} "
            f"(shown escaped): {printable(printed, NOTE_CHARS)}",
            file=sys.stderr,
        )
    return value


#: Top-level modules whose import began inside a plugin's import that failed, and that are
#: not imported: module -> why. They are not imported again in this process (``None`` in
#: ``sys.modules``, so a later ``import`` of them fails at once): executing a package again
#: over its already loaded C extension is what extensions do not survive (torch, imported a
#: third time after failing, crashes the interpreter at exit).
_halted: dict[str, str] = {}


class _Begun:
    """A ``sys.meta_path`` entry that only records the top-level modules whose import begins
    (finds nothing itself)."""

    def __init__(self) -> None:
        self.names: set[str] = set()

    def find_spec(self, name: str, path: object = None, target: object = None) -> None:
        self.names.add(name.partition(".")[0])
        return None


def _halt_half_imported(begun: _Begun, label: str, why: str) -> None:
    """After a failed plugin import: the top-level modules it began and that are not in
    ``sys.modules`` now are not imported again (:data:`_halted`)."""
    for module in sorted(begun.names):
        if module not in sys.modules and module not in _halted:
            _halted[module] = f"its import inside {label}'s failed ({why})"
            sys.modules[module] = None  # type: ignore[assignment]


class _Capture:
    """File descriptors 1 and 2 (and ``sys.stdout``/``sys.stderr`` over them) into a temporary
    file until :meth:`close`, which puts them back and returns what was written."""

    def __init__(self) -> None:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError, AttributeError):
                pass
        self.file = tempfile.TemporaryFile()
        self.saved: dict[int, int] = {}
        for fd in (1, 2):
            try:
                self.saved[fd] = os.dup(fd)
                os.dup2(self.file.fileno(), fd)
            except OSError:  # no such descriptor: nothing to capture there
                self.saved.pop(fd, None)
        self.streams = [
            open(  # noqa: SIM115 - closed in close()
                os.dup(self.file.fileno()),
                "w",
                encoding="utf-8",
                errors="backslashreplace",
                buffering=1,
            )
            for _ in range(2)
        ]
        sys.stdout, sys.stderr = self.streams

    def restore_fds(self) -> None:
        """Point descriptors 1 and 2 back where they were (what ``close`` does first)."""
        for fd, saved in self.saved.items():
            os.dup2(saved, fd)
            os.close(saved)
        self.saved = {}

    def close(self) -> str:
        for stream in self.streams:
            try:
                stream.close()
            except (OSError, ValueError):
                pass
        self.restore_fds()
        self.file.seek(0)
        data = self.file.read(64 * 1024)
        self.file.close()
        return data.decode("utf-8", errors="backslashreplace").strip()


@dataclass(frozen=True)
class PlannerInfo:
    """One line of ``gridbench planners``."""

    name: str
    description: str
    available: bool
    error: str = ""
    distribution: str = ""


@dataclass(frozen=True)
class Built:
    """A planner made for a run, with what it declared and what identifies it."""

    planner: Planner
    declaration: Declaration = field(default_factory=Declaration)
    version: str = ""
    #: The name it was built as (its source digest is read for :attr:`identity`).
    name: str = ""

    @property
    def identity(self) -> dict[str, str]:
        """Part of the run's key (:func:`identity`): version, source digest, weights' digest."""
        return identity(self.name, self.declaration, self.version)


def identity(
    name: str, declaration: Declaration | None = None, version: str | None = None
) -> dict[str, str]:
    """What identifies planner ``name``'s results besides suite, config and seed: its
    distribution's version (or the declared one), the digest of its source
    (:func:`source_digest`, where it has Python source), and the digest of the weights it
    declared. Editing a planner's code, retraining it or releasing it makes a new run."""
    declaration = declaration or Declaration()
    if version is None:
        version = version_of(name)
    ident = {"version": declaration.version or version}
    source = source_digest(name) if name else ""
    if source:
        ident["source"] = source
    if declaration.weights:
        ident["weights"] = declaration.weights
    if declaration.search_reference:
        ident["role"] = SEARCH_REFERENCE
    return ident


#: Files beyond its Python that are a module's source: module -> (folder beside it, suffixes).
#: The GPPC bridge compiles its driver into every entry.
_EXTRA_SOURCES: dict[str, tuple[str, tuple[str, ...]]] = {
    "gridbench.gppc": ("gppc_driver", (".cpp", ".h")),
}


def source_module(name: str) -> str:
    """The module whose source is planner ``name``'s (see :func:`source_digest`): the one that
    defines its entry point's target (once imported; else the entry point's module), "" for an
    unknown name."""
    ep = _entry_point_for(name)
    if ep is None:
        return ""
    module = ep.module
    target = _loaded.get(ep.name)
    if target is not None and not isinstance(target, GridbenchError):
        inner = target.factory if isinstance(target, SuiteAwareFactory) else target
        defining = getattr(inner, "__module__", None)
        if isinstance(defining, str) and defining.split(".")[0] == module.split(".")[0]:
            module = defining
    return module


def source_digest(name: str) -> str:
    """The first 16 hex digits of the SHA-256 of planner ``name``'s source files
    (:func:`source_files` of :func:`source_module`), "" where it has none. Once per module per
    process (``refresh`` forgets)."""
    module = source_module(name)
    return _module_digest(module) if module else ""


@cache
def _module_digest(module: str) -> str:
    files = source_files(module)
    if not files:
        return ""
    digest = hashlib.sha256()
    for rel, path in files:
        try:
            data = path.read_bytes()
        except OSError:
            return ""  # a source that cannot be read: no digest rather than a wrong one
        digest.update(f"{rel}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()[:16]


def source_files(module: str) -> list[tuple[str, Path]]:
    """The source files of a planner defined in ``module``, as (relative path, file), sorted by
    the relative path (``planners/astar.py``): the module's own file where it is a module of a
    top-level package (``planners.astar``, ``gridbench.gppc``) or a top-level module; every
    ``.py`` of its package where it is (or lives in) a package below the top level
    (``planners.dqn.planner`` -> ``planners/dqn/``) or is a top-level package itself. Only
    Python source (and, for ``gridbench.gppc``, its C++ driver). Nothing is imported beyond the
    packages above ``module``."""
    parts = module.split(".")
    package = ".".join(parts[:2]) if len(parts) > 2 else module
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        return []
    if spec is None:
        return []
    files: dict[str, Path] = {}
    base = Path(*package.split("."))
    if spec.submodule_search_locations:  # a package: all its Python
        for location in spec.submodule_search_locations:
            root = Path(location)
            for path in root.rglob("*.py"):
                if path.is_file():
                    files.setdefault((base / path.relative_to(root)).as_posix(), path)
    elif spec.origin and spec.origin.endswith(".py"):
        origin = Path(spec.origin)
        files[(base.parent / origin.name).as_posix()] = origin
        extra = _EXTRA_SOURCES.get(package)
        if extra is not None:
            folder, suffixes = extra
            for path in (origin.parent / folder).glob("*"):
                if path.suffix in suffixes and path.is_file():
                    files[(base.parent / folder / path.name).as_posix()] = path
    return sorted(files.items())


#: Refused names (``safe_text.name_problem``) by the revealed name they are listed under, with
#: the reason: entry points when discovered (a third-party one that registers a built-in's
#: name too, under ``name@<distribution>``), family members when their family is listed.
_refused: dict[str, str] = {}


def _key(name: str) -> str:
    """The name ``name`` is listed under: itself, or revealed where it could be taken for
    another (its family prefix and member revealed apart, so ``ompl:*`` stays a family)."""
    prefix, sep, member = name.partition(":")
    if not sep:
        return reveal(name) if name_problem(name) else name
    return ":".join(reveal(part) if name_problem(part) else part for part in (prefix, member))


def _refuse(name: str) -> str:
    """The key of ``name`` (:func:`_key`), recorded as refused where its name is a problem."""
    key = _key(name)
    if key != name:
        _refused[key] = _name_reason(name)
    return key


def _name_reason(name: str) -> str:
    """Why ``name``, which :func:`_key` reveals, is refused (``safe_text.name_problem``)."""
    prefix, _, member = name.partition(":")
    # A problem cut apart at the colon (the parts fine on their own): the whole name's.
    return (
        name_problem(prefix)
        or name_problem(member)
        or name_problem(name)
        or "name could be taken for another"
    )


def _shadowed(key: str, ep: EntryPoint, own: EntryPoint, found: dict[str, EntryPoint]) -> None:
    """List third-party ``ep``, which registers ``key`` as gridbench's ``own`` planner does, as
    refused under ``key@<its distribution>`` (the built-in keeps ``key``)."""
    dist = ep.dist
    label = _key(f"{key}@{_dist_name(dist) if dist is not None else 'unknown'}")
    builtin = _dist_name(own.dist) if own.dist is not None else "gridbench"
    _refused[label] = f"name already taken by gridbench's own planner (distribution {builtin})"
    found[label] = ep


def _discover(group: str, what: str) -> dict[str, EntryPoint]:
    """The group's entry points by key. Where two distributions register one name, a planner of
    gridbench's own wins over a third-party one (listed refused, :func:`_shadowed`); between
    others the first wins, with a warning."""
    found: dict[str, EntryPoint] = {}
    try:
        listed = list(entry_points(group=group))
    except Exception as exc:  # an installed package's entry_points.txt that does not parse
        raise GridbenchError(
            f"the installed packages' entry points cannot be read (a damaged "
            f"entry_points.txt: {type(exc).__name__}: {printable(str(exc), 200)}); reinstall "
            "or remove the package that holds it"
        ) from None
    for ep in listed:
        key = _refuse(ep.name) if group == GROUP else _key(ep.name)
        if group == GROUP and key in found and found[key].value != ep.value:
            if _own(found[key]) and not _own(ep):
                _shadowed(key, ep, found[key], found)
                continue
            if _own(ep) and not _own(found[key]):
                _shadowed(key, found[key], ep, found)
                found[key] = ep
                continue
        if key in found and found[key].value != ep.value:
            warnings.warn(
                f"{what} name {key!r} is claimed by both {found[key].value} and "
                f"{ep.value}; using the first",
                RuntimeWarning,
                stacklevel=3,
            )
            continue
        found[key] = ep
    if group == GROUP:
        _fenced(found)
    return found


def _fenced(found: dict[str, EntryPoint]) -> None:
    """Refuse each plain entry point ``P:M`` that a distribution other than family ``P:*``'s
    registers: the family's prefix is its namespace (``ompl:RRT`` is the ``ompl`` family's), so
    the entry point is listed refused under ``P:M@<its distribution>`` and the family keeps it."""
    for key, ep in list(found.items()):
        prefix, sep, _ = key.partition(":")
        family = found.get(prefix + FAMILY_SUFFIX)
        if not sep or key.endswith(FAMILY_SUFFIX) or "@" in key or family is None:
            continue
        if ep.dist is None or family.dist is None:
            same = ep.dist is family.dist
        else:
            same = _normal(_dist_name(ep.dist)) == _normal(_dist_name(family.dist))
        if same:
            continue
        del found[key]
        owner = _dist_name(family.dist) if family.dist is not None else "unknown"
        whose = "gridbench's own planner family" if _own(family) else "planner family"
        label = _key(f"{key}@{_dist_name(ep.dist) if ep.dist is not None else 'unknown'}")
        _refused[label] = f"name is in {whose} '{prefix}:*' (distribution {owner})"
        found[label] = ep


def _refusal(name: str) -> GridbenchError | None:
    """The error of a refused name (listed under ``name``), or None."""
    _entry_points()  # discovery records the refused entry points
    reason = _refused.get(name)
    if reason is None:
        return None
    return Unavailable(name, reason)


@cache
def _entry_points() -> dict[str, EntryPoint]:
    return _discover(GROUP, "planner")


@cache
def _trainer_points() -> dict[str, EntryPoint]:
    return _discover(TRAINER_GROUP, "trainer")


def _families() -> dict[str, EntryPoint]:
    return {
        name[: -len(FAMILY_SUFFIX)]: ep
        for name, ep in _entry_points().items()
        if name.endswith(FAMILY_SUFFIX)
    }


#: What importing each entry point gave: the object, or the GridbenchError saying why not.
_loaded: dict[str, Any] = {}


def _load(name: str) -> Any:
    """Import one entry point (once); raises GridbenchError saying why it is unavailable."""
    if name not in _loaded:
        ep = _entry_points()[name]
        refused = _refusal(name)
        if refused is not None:
            raise refused
        if f"planner:{name}" in _stuck_imports():
            raise Unavailable(name, _stuck_reason(import_timeout()))
        begun = _Begun()
        sys.meta_path.insert(0, begun)
        try:
            _loaded[name] = _guarded(
                ep.load,
                "importing it",
                importing=True,
                label=f"planner {name!r}",
                key=f"planner:{name}",
                bounded=not _own(ep),
            )
        except PluginMisbehaved as exc:
            _loaded[name] = Unavailable(name, str(exc))
        except ImportError as exc:  # a missing module: say which extra provides it
            _loaded[name] = Unavailable(name, import_reason(exc, ep))
        except Exception as exc:  # any import failure makes the plugin unavailable, not fatal
            _loaded[name] = Unavailable(name, _exception_text(exc))
        finally:
            sys.meta_path.remove(begun)
        if isinstance(_loaded[name], Unavailable):
            _halt_half_imported(begun, f"planner {name!r}", _loaded[name].reason[:120])
    got = _loaded[name]
    if isinstance(got, Unavailable):
        raise Unavailable(got.name, got.reason)
    return got


#: Planners whose factory raised ``ImportError`` in this process: name -> Unavailable.
_unavailable: dict[str, Unavailable] = {}


def import_reason(exc: ImportError, ep: EntryPoint | None = None) -> str:
    """Why an import failed, in one line, with the extra of ``ep``'s distribution to install
    where one provides the missing module: ``No module named 'torch' (pip install
    'gridbench[learn]')``. A reason that already says what to install is kept as it is."""
    text = (str(exc).strip() or type(exc).__name__).splitlines()[0]
    missing = (exc.name or "").partition(".")[0]
    if missing in _halted:
        return f"needs {missing}, not imported again: {_halted[missing]}"
    if not missing or "pip install" in text or not _is_missing(missing):
        return text
    dist = ep.dist if ep is not None else None
    extra = _extra_for(missing, dist) if dist is not None else None
    if extra is None:
        return text
    return f"{text} (pip install '{_dist_name(dist)}[{extra}]')"


def _is_missing(module: str) -> bool:
    """Whether top-level ``module`` cannot be imported here (not installed, or blocked by a
    ``None`` in ``sys.modules``)."""
    if module in sys.modules:
        return sys.modules[module] is None
    try:
        return importlib.util.find_spec(module) is None
    except (ImportError, ValueError):
        return True


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


_EXTRA_MARKER = re.compile(r"""\bextra\s*==\s*["']([^"']+)["']""")
_REQUIREMENT_NAME = re.compile(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)")


@cache
def _providers() -> dict[str, list[str]]:
    """``packages_distributions()``, read once per process (``refresh`` forgets)."""
    try:
        return dict(packages_distributions())
    except Exception:  # unreadable metadata elsewhere: the module's own name still matches
        return {}


def _extra_for(module: str, dist: Any) -> str | None:
    """The first extra of ``dist`` (its ``requires`` with an ``extra == "..."`` marker) whose
    requirement provides top-level ``module``: the requirement's name is the module's (``-``,
    ``_``, ``.`` and case aside) or a distribution that installs it
    (``packages_distributions``); None where no extra does."""
    wanted = {_normal(module)} | {_normal(d) for d in _providers().get(module, [])}
    for requirement in dist.requires or []:
        spec, _, marker = requirement.partition(";")
        extra = _EXTRA_MARKER.search(marker)
        named = _REQUIREMENT_NAME.match(spec)
        if extra and named and _normal(named.group(1)) in wanted:
            return extra.group(1)
    return None


#: Families whose ``names()`` failed, or whose ``names()`` or ``describe()`` misbehaved (timed
#: out, raised ``SystemExit``, changed the driver's state), in this process: prefix -> why.
#: ``prefix:*`` and every member are unavailable with that reason.
_family_down: dict[str, str] = {}
#: The keys of the members each family listed: ``names()`` is asked once per process.
_members: dict[str, list[str]] = {}


def _own(ep: EntryPoint | None) -> bool:
    """Whether ``ep`` is registered by gridbench's own distribution (a built-in planner)."""
    dist = ep.dist if ep is not None else None
    return dist is not None and _normal(_dist_name(dist)) == "gridbench"


def _family_members(prefix: str) -> list[str]:
    """The keys of family ``prefix``'s members (:func:`_key`); raises :class:`Unavailable`
    (``prefix:*``) where the family cannot be loaded or cannot list them. A member that is not
    a string, is empty or ``*``, or is listed more than once is refused (listed unavailable)."""
    entry = prefix + FAMILY_SUFFIX
    if prefix in _family_down:
        raise Unavailable(entry, _family_down[prefix])
    if prefix not in _members:
        family = _load(entry)
        try:
            listed = _guarded(
                lambda: list(family.names()),
                "the family's names()",
                label=f"planner family {prefix!r}",
                bounded=not _own(_families().get(prefix)),
            )
        except PluginMisbehaved as exc:
            _family_down[prefix] = str(exc)
            raise Unavailable(entry, _family_down[prefix]) from None
        except Exception as exc:  # a family that cannot list its members is unavailable
            why = f"the family's names() raised {_exception_text(exc)}"
            _family_down[prefix] = printable(why.splitlines()[0], 300)
            raise Unavailable(entry, _family_down[prefix]) from None
        _members[prefix] = _member_keys(prefix, listed)
    return list(_members[prefix])


def _member_keys(prefix: str, listed: list[Any]) -> list[str]:
    """The keys of the members a family's ``names()`` gave, once each, refusing bad ones."""
    keys: dict[str, str] = {}  # key -> why it is refused ("" where it is not)
    for member in listed:
        if not isinstance(member, str):
            kind = type(member).__name__
            key = f"{prefix}:<{kind}>"
            why = f"the family's names() gave a member that is not a str ({kind})"
        elif member in ("", "*"):
            key = f"{prefix}:{member!r}"
            why = "member name is empty" if not member else f"member name '*' is {prefix}:*'s"
        else:
            key, why = _refuse(f"{prefix}:{member}"), ""
            if key in keys:
                why = "the family's names() lists this name more than once"
        keys[key] = keys.get(key) or why
    for key, why in keys.items():
        if why:
            _refused[key] = why
    return list(keys)


def names(expand_families: bool = True) -> list[str]:
    """Registered planner names, sorted. Families are expanded into their members if they load;
    a family that cannot load is listed as ``prefix:*``."""
    result = [n for n in _entry_points() if not n.endswith(FAMILY_SUFFIX)]
    for prefix in _families():
        if not expand_families:
            result.append(prefix + FAMILY_SUFFIX)
            continue
        try:
            result.extend(_family_members(prefix))
        except GridbenchError:
            result.append(prefix + FAMILY_SUFFIX)
    return sorted(result)


def _unknown(name: str) -> GridbenchError:
    known = names()
    return GridbenchError(
        f"unknown planner {name!r}{close_matches(name, known)} (known: {', '.join(known)})"
    )


def build(name: str, config: dict[str, Any] | None = None, suite: SuiteInfo | None = None) -> Built:
    """Build the planner registered as ``name`` with ``config``, for ``suite`` (told to
    ``suite_aware`` factories only). Raises ``ConfigError`` for a bad config, ``Untrained`` from
    a learner without weights for the suite, ``GridbenchError`` for an unknown name."""
    config = dict(config or {})
    refused = _refusal(_key(name))
    if refused is not None:
        raise refused
    if name in _entry_points() and not name.endswith(FAMILY_SUFFIX):
        target = _load(name)
        if isinstance(target, SuiteAwareFactory):
            made = _factory(name, lambda: target.factory(suite, **config), "its factory")
        elif callable(target):
            made = _factory(name, lambda: target(**config), "its factory")
        else:
            raise GridbenchError(
                f"planner {name!r}: its entry point is a {type(target).__name__}, "
                "not a factory (see gridbench.api)"
            )
    else:
        prefix, sep, member = name.partition(":")
        if not (sep and prefix in _families()):
            raise _unknown(name)
        family = _load(prefix + FAMILY_SUFFIX)
        if not isinstance(family, PlannerFamily):
            raise GridbenchError(f"planner family {prefix!r} is not a PlannerFamily")
        if name not in _family_members(prefix):
            raise _unknown(name)
        refused = _refusal(name)  # a member refused when its family listed it
        if refused is not None:
            raise refused
        made = _factory(name, lambda: _make_member(family, member, config, suite), "its make()")
    version = version_of(name)
    if isinstance(made, Declared):
        return Built(made.planner, made.declaration, version, name)
    if not isinstance(made, Planner):
        raise ConfigError(
            f"planner {name!r}: its factory returned a {type(made).__name__}, not a Planner"
        )
    return Built(made, Declaration(), version, name)


def _factory(name: str, call: Callable[[], Any], who: str) -> Any:
    """``call()``, a factory (or family ``make``) of ``name``, guarded (time bounded, what it
    prints shown escaped in a note; gridbench's own planners unbounded); an ``ImportError`` it
    raises (a missing extra) makes the planner :class:`Unavailable`, remembered for
    :func:`check` in this process."""
    ep = _entry_point_for(name)
    try:
        return _guarded(call, who, label=f"planner {name!r}", bounded=not _own(ep))
    except ImportError as exc:
        _unavailable[name] = Unavailable(name, import_reason(exc, _entry_point_for(name)))
        raise Unavailable(name, _unavailable[name].reason) from None


def _make_member(
    family: PlannerFamily, member: str, config: dict[str, Any], suite: SuiteInfo | None
) -> Any:
    """``family.make(member, **config)``, with ``suite=suite`` where ``make`` takes that keyword."""
    try:
        takes_suite = "suite" in inspect.signature(family.make).parameters
    except (TypeError, ValueError):  # no signature to read: the plain call
        takes_suite = False
    if takes_suite:
        return family.make(member, suite=suite, **config)
    return family.make(member, **config)


def make(name: str, **config: Any) -> Planner:
    """The planner registered as ``name``, made with ``config`` outside any suite."""
    return build(name, config).planner


def version_of(name: str) -> str:
    """The version of the distribution that registers ``name`` ("" if unknown)."""
    ep = _entry_point_for(name)
    dist = ep.dist if ep is not None else None
    return str(dist.version) if dist is not None else ""


def check(name: str) -> PlannerInfo:
    """Import the plugin behind ``name`` and say whether it is usable."""
    description = describe(name)
    dist = _distribution(name)
    ep = _entry_point_for(name)
    import_timeout()  # a bad $GRIDBENCH_IMPORT_TIMEOUT_S is an error, not every plugin's
    try:
        if ep is None:
            raise _unknown(name)
        refused = _refusal(_key(name))
        if refused is not None:
            raise refused
        _load(ep.name)
        if ep.name.endswith(FAMILY_SUFFIX):
            prefix = ep.name[: -len(FAMILY_SUFFIX)]
            if name == ep.name:
                _family_members(prefix)  # raises where the family cannot list its members
            else:
                # Loaded now: the member's description is the family's describe(), asked as
                # listing asks it, so that a describe() that misbehaves is seen by every
                # command (the family is then unavailable), not only by those that list.
                if prefix not in _family_down and name in _family_members(prefix):
                    description = describe(name)
                if prefix in _family_down:
                    raise Unavailable(name, _family_down[prefix])
        if name in _unavailable:
            raise _unavailable[name]
    except GridbenchError as exc:
        return PlannerInfo(name, description, False, str(exc), dist)
    return PlannerInfo(name, description, True, "", dist)


def _dist_name(dist: Any) -> str:
    return str(dist.metadata["Name"] or dist.name)


def _entry_point_for(name: str) -> EntryPoint | None:
    eps = _entry_points()
    if name in eps:
        return eps[name]
    prefix = name.partition(":")[0]
    return eps.get(prefix + FAMILY_SUFFIX)


def _distribution(name: str) -> str:
    ep = _entry_point_for(name)
    dist = ep.dist if ep is not None else None
    return str(dist.name) if dist is not None else ""


def describe(name: str) -> str:
    """First line of the docstring of the factory behind ``name`` (or of its module), read from
    source without importing the plugin; for a member of a family already loaded (listing
    loads them) that has ``describe(member)``, what that says."""
    ep = _entry_point_for(name)
    if ep is None:
        return ""
    prefix, sep, member = name.partition(":")
    if sep and name not in _entry_points() and ep.module in sys.modules:
        if prefix in _family_down or name in _refused:  # misbehaved, refused: not asked
            return _source_docstring(ep.module, ep.attr or "")
        try:
            family = _load(prefix + FAMILY_SUFFIX)
            text = _guarded(
                lambda: str(family.describe(member) or ""),
                "the family's describe()",
                label=f"planner family {prefix!r}",
                bounded=not _own(ep),
            )
        except PluginMisbehaved as exc:  # timed out, exited: the family is unavailable
            _family_down[prefix] = str(exc)
            text = ""
        except Exception:  # no describe(), or a broken one: the docstring, as for the others
            text = ""
        if text.strip():
            return text.strip().splitlines()[0]
    return _source_docstring(ep.module, ep.attr or "")


@cache
def _source_docstring(module: str, attr: str) -> str:
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return ""
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        return ""
    try:
        with open(spec.origin, encoding="utf-8") as fh:
            tree = ast.parse(fh.read())
    except (OSError, SyntaxError):
        return ""
    doc = None
    top = attr.split(".")[0]
    for node in tree.body:
        if (
            isinstance(node, ast.FunctionDef | ast.ClassDef | ast.AsyncFunctionDef)
            and node.name == top
        ):
            doc = ast.get_docstring(node)
            break
    doc = doc or ast.get_docstring(tree) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def resolve(spec: str) -> list[str]:
    """Turn a ``--planners`` value (``all`` or comma-separated names) into planner names.

    ``all`` means every registered planner, including unavailable ones (``gridbench run``
    leaves them out, saying which and why, and stores nothing for them)."""
    spec = spec.strip()
    if not spec:
        raise GridbenchError("--planners: empty list of planners")
    if spec == "all":
        return names()
    requested = [_key(part.strip()) for part in spec.split(",") if part.strip()]
    out: list[str] = []
    for name in requested:
        if name.endswith(FAMILY_SUFFIX) and name[: -len(FAMILY_SUFFIX)] in _families():
            try:
                out.extend(_family_members(name[: -len(FAMILY_SUFFIX)]))
            except GridbenchError:
                out.append(name)
            continue
        if name not in _entry_points():
            prefix = name.partition(":")[0]
            if prefix not in _families():
                raise _unknown(name)
            try:
                members: list[str] | None = _family_members(prefix)
            except GridbenchError:  # the family is unavailable: check() says why
                members = None
            if members is not None and name not in members:
                raise _unknown(name)
        out.append(name)
    return list(dict.fromkeys(out))


def trainer_names() -> list[str]:
    """Registered trainer names, sorted: keys as :func:`_key` makes them (a name that could
    be taken for another revealed: ``dqn\\u200b``; refused, :func:`trainer_refusal`)."""
    return sorted(_trainer_points())


def trainer_refusal(name: str) -> str:
    """Why trainer ``name`` (a key of :func:`trainer_names`) is refused ("" where it is not):
    its name could be taken for another's (``safe_text.name_problem``)."""
    ep = _trainer_points().get(name)
    if ep is None or _key(ep.name) == ep.name:
        return ""
    return _name_reason(ep.name)


def trainer_foreign(name: str) -> bool:
    """Whether trainer ``name`` is a third-party distribution's (not gridbench's own)."""
    return not _own(_trainer_points().get(name))


def trainer(name: str) -> Trainer:
    """The trainer registered as ``name`` (group ``gridbench.trainers``)."""
    eps = _trainer_points()
    if name not in eps:
        name = _key(name)  # asked for by its real name: the refused entry it is listed as
    if name in eps and trainer_refusal(name):
        raise GridbenchError(f"trainer {name!r} is unavailable: {trainer_refusal(name)}")
    if name not in eps:
        known = trainer_names()
        raise GridbenchError(
            f"unknown trainer {name!r}{close_matches(name, known)} "
            f"(known: {', '.join(known) or 'none'})"
        )
    if f"trainer:{name}" in _stuck_imports():
        raise GridbenchError(f"trainer {name!r} is unavailable: {_stuck_reason(import_timeout())}")
    try:
        obj = _guarded(
            eps[name].load,
            "importing it",
            importing=True,
            label=f"trainer {name!r}",
            key=f"trainer:{name}",
            bounded=not _own(eps[name]),
        )
    except Exception as exc:  # a broken plugin (PluginMisbehaved too) is unavailable, not fatal
        raise GridbenchError(f"trainer {name!r} is unavailable: {_exception_text(exc)}") from exc
    if not isinstance(obj, Trainer):
        raise GridbenchError(f"trainer {name!r}: {type(obj).__name__} is not a gridbench Trainer")
    return obj


def refresh() -> None:
    """Forget discovered entry points and loaded plugins (after installing a plugin)."""
    _entry_points.cache_clear()
    _trainer_points.cache_clear()
    _loaded.clear()
    _unavailable.clear()
    _module_digest.cache_clear()
    _providers.cache_clear()
    _source_docstring.cache_clear()
    _refused.clear()
    _family_down.clear()
    _members.clear()
    for module in _halted:  # may be imported again (a plugin installed meanwhile)
        if module in sys.modules and sys.modules[module] is None:
            del sys.modules[module]
    _halted.clear()
