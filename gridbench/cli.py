"""The ``gridbench`` command line: run | planners | suites | show | leaderboard | train | forget |
export.

Every user error ends with one line on stderr (``gridbench: error: ...``) and exit code 2;
``--debug`` shows the traceback instead.

What gridbench refuses, escapes and caps (each enforced where named):

- Planner output (``execution.worker``): cells must be pairs of integers (numpy integers too;
  else ``invalid-path``), counters counts in [0, 2**63) (else ``error``), ``info`` at most
  10 000 characters of JSON (integers beyond 64 bits kept as text, NaN and the infinities as
  the strings ``"NaN"``, ``"Infinity"``, ``"-Infinity"``: stored JSON is strict), a path at most
  ``max_steps + 1`` cells (else ``too-long``, its length kept, the path not stored) or, without
  a step limit, 16 cells per grid cell. What ``plan()`` prints in a worker reaches the
  terminal escaped; a ``KeyboardInterrupt`` or ``SystemExit`` it raises there is its
  query's ``error``. ``show --planner`` plans in isolated workers under ``run``'s limits.
- Output files: ``show --png`` writes a new file or replaces a PNG gridbench wrote, refusing
  anything else (a database, a suite, another file, a symlink, a FIFO), atomically; ``--count``
  is at most 100 maps. ``leaderboard --force`` keeps every file gridbench did not write and
  writes nothing through a symlink inside ``--out``; ``export`` stages its logs and moves them
  into place; ``run --db`` creates no database through a link. ``leaderboard`` never replaces
  the database it reads, any SQLite file or a non-regular file, even with ``--force``. A
  staging folder left by a killed ``export`` or ``leaderboard`` is removed by the next one
  (``staging``); over-long log and staging names are shortened with a hash.
- Names and text (``safe_text``, ``registry``): planner names with invisible or format
  characters, look-alikes (fullwidth letters) or mixed scripts are unavailable, listed escaped;
  text from suites, plugins and the database is escaped wherever it is shown; a CSV text cell
  starting with ``=``, ``+``, ``-``, ``@``, tab or CR gets a leading ``'``.
- Plugins (``registry``): an import that exits, raises, hangs (over
  ``$GRIDBENCH_IMPORT_TIMEOUT_S``, default 60 s) or changes the working directory, signal
  handlers or ``sys.stdout`` makes the planner unavailable and is undone; an import stuck
  beyond the timer's reach (C code) makes the command start again without it; a module a
  failed import left half-imported is not executed again. The same limit bounds third-party
  factories and families' ``make``/``names``/``describe`` (gridbench's own, such as a GPPC
  build, are not limited). What plugin code prints in the driver is shown escaped in a
  ``note:`` line; Ctrl-C and SIGTERM still stop gridbench. A third-party planner registered
  under a built-in's name is listed as ``NAME@DIST``, unavailable; the built-in keeps it.
- Values at the edges: file names that are not UTF-8 or too long; a ``planners:`` section or
  ``--checkpoint`` naming no registered planner (did you mean); integers beyond what a setting
  can use; a ``count`` whose scenarios would need more than 2 GiB.
- Faults (``store``): a full disk ends with one line, nothing stored lost (the leaderboard's
  old folder kept); ``forget`` during a run stops that run with one line; a database on a
  read-only file system is read; a stored value of the wrong type, or JSON nested over 500
  levels, is refused, naming table, column and row, and so is a missing table or column.
  Suite strings UTF-8 cannot encode (lone surrogates) are refused, naming the field.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import math
import os
import signal
import sys
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from gridbench.errors import GridbenchError
from gridbench.safe_text import install_warning_filter, printable, printable_lines

#: The most characters of an error line shown (a message quoting a value says enough by then).
ERROR_CHARS = 1000
#: The most maps ``show --png`` draws, and the most pixels its picture may have (192 MB as RGB;
#: 100 panels of maps drawn about 600 px a side fit). Panels are drawn and pasted one at a
#: time, so the picture (and its copy while encoded) is what is held.
MAX_SHOW_COUNT = 100
MAX_SHOW_PIXELS = 64_000_000


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own errors: one line, exit 2
        self.exit(2, f"gridbench: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gridbench", description="Benchmark path planners on grid maps.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run planners on a suite and store the results")
    run.add_argument("suite", help="a shipped suite's name (see `gridbench suites`) or a YAML file")
    run.add_argument(
        "--planners",
        default="all",
        help="'all', or comma-separated names; a family's members as one: 'ompl:*' "
        "(default: all; see `gridbench planners`)",
    )
    run.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes, or Ray tasks at a time (default: 1; with Ray, every CPU); at "
        "most 4 per CPU of this machine, unless the tasks go to a cluster (--ray-address)",
    )
    _add_executor(run)
    _add_gppc(run)
    run.add_argument(
        "--db", default=None, help="results database (default: results.sqlite, or $GRIDBENCH_DB)"
    )
    run.add_argument("--seed", type=int, default=None, help="override the suite's seed")
    _add_moves(run)
    _add_maps_dir(run)
    run.add_argument(
        "--checkpoint",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="use this checkpoint for learned planner NAME (repeatable)",
    )
    run.add_argument(
        "--config",
        action="append",
        default=[],
        metavar="PLANNER=JSON",
        help="settings of planner PLANNER as a JSON object, merged over the suite's "
        "`planners:` section for it: --config astar='{\"max_expansions\": 1000}' "
        "(repeatable). The config is part of a run's identity: two configs of one planner are "
        "two runs, told apart on the leaderboard. A copy of a suite file that differs only in "
        "its `planners:` section keeps the suite's hash (planner settings are not hashed)",
    )
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="PLANNER.KEY=VALUE",
        help="one setting of planner PLANNER, after --config: --set astar.max_expansions=1000; "
        "VALUE is read as JSON where it parses as JSON (1000, 1.5, true, null, [1, 2], "
        '"text"), else taken as a string (--set greedy.heuristic=octile) (repeatable)',
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument(
        "--rerun",
        action="store_true",
        help="plan every query again into a new run, even where results are stored",
    )
    run.add_argument(
        "--grace",
        type=float,
        default=1.0,
        help="seconds past the suite's time limit before a query is killed (default: 1)",
    )
    run.add_argument(
        "--memory-limit-mb",
        type=float,
        default=4096,
        help="resident memory per worker before it is killed; 0 = no limit (default: 4096)",
    )
    run.add_argument(
        "--in-process",
        action="store_true",
        help="run planners in this process, or with Ray in the Ray worker processes "
        "(debugging, or throughput: no time, memory or crash isolation)",
    )

    planners = sub.add_parser("planners", help="list planners and whether they are available")
    _add_gppc(planners)

    suites = sub.add_parser("suites", help="list the shipped suites, by the name to use")
    suites.add_argument("--dir", default=None, help="list the suite files in this folder instead")

    show = sub.add_parser(
        "show",
        help="describe a suite and optionally draw some of its maps",
        description="Describe a suite and optionally draw some of its maps. --png writes a new "
        "file or replaces a PNG gridbench wrote, nothing else: a results database or any "
        "SQLite file, a suite, another PNG or any other file, a symlink, a folder, FIFO or "
        "device is refused (one line, exit 2) and left as it was. The picture is written to a "
        "temporary file beside it, then renamed over it, so an interrupted write leaves the "
        "old file.",
    )
    show.add_argument("suite", help="a shipped suite's name (see `gridbench suites`) or YAML file")
    show.add_argument(
        "--png",
        default=None,
        help="write a PNG of the first maps here (a new file, or a PNG gridbench wrote)",
    )
    show.add_argument(
        "--count",
        type=int,
        default=6,
        help=f"maps in the PNG, 1 to {MAX_SHOW_COUNT} (default: 6); the picture may hold at "
        f"most {MAX_SHOW_PIXELS // 1_000_000} million pixels",
    )
    show.add_argument("--planner", default=None, help="draw this planner's paths too")
    show.add_argument(
        "--scenario",
        default=None,
        help="draw only this scenario: its index in the suite, or its id",
    )
    _add_moves(show)
    _add_maps_dir(show)

    board = sub.add_parser(
        "leaderboard", help="write the leaderboard (Markdown, HTML, plots, CSV) from a database"
    )
    board.add_argument(
        "--db", default=None, help="results database (default: results.sqlite, or $GRIDBENCH_DB)"
    )
    board.add_argument("--out", default="leaderboard", help="output folder (default: leaderboard)")
    board.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default: 0)")
    board.add_argument(
        "--force",
        action="store_true",
        help="write into an --out folder that holds files gridbench did not write: its own "
        "files replace those of the same name, the others stay; nothing is written through a "
        "symlink inside --out (a linked subfolder is refused)",
    )

    train = sub.add_parser("train", help="train a learned planner (see `gridbench train --list`)")
    train.add_argument(
        "model",
        nargs="?",
        help="a registered trainer (gridbench.trainers); several, comma-separated, make a sweep",
    )
    train.add_argument("--list", action="store_true", help="list the registered trainers")
    train.add_argument("--suite", help="suite (name or YAML file): its map distribution")
    _add_maps_dir(train)
    train.add_argument("--steps", type=int, default=None, help="environment steps in all")
    train.add_argument("--seed", type=int, default=0, help="training seed (default: 0)")
    train.add_argument(
        "--seeds",
        default=None,
        metavar="S,S,...",
        help="train each model once per seed (a sweep; seed 0 is the checkpoint run uses)",
    )
    train.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="trainings at once in a sweep (default: as many as the cores allow, at the "
        "trainer's threads each: --set threads=1 for one per core)",
    )
    _add_executor(train)
    train.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="a setting of the trainer, e.g. --set depth=false or --set obs=image (repeatable)",
    )
    train.add_argument("--out", default=None, help="checkpoint file (default: where run looks)")
    train.add_argument("--restart", action="store_true", help="ignore a saved training state")
    train.add_argument("--no-progress", action="store_true", help="no progress bar")

    forget = sub.add_parser(
        "forget", help="remove stored runs (by planner, suite or config) and their results"
    )
    forget.add_argument(
        "--db", default=None, help="results database (default: results.sqlite, or $GRIDBENCH_DB)"
    )
    forget.add_argument("--planner", default=None, help="planner name, or a glob: 'ompl:*'")
    forget.add_argument("--suite", default=None, help="suite name or suite hash")
    forget.add_argument(
        "--config", default=None, metavar="JSON", help="planner config, as JSON: '{\"w\": 2}'"
    )
    forget.add_argument(
        "--yes", action="store_true", help="remove without asking (needed without a terminal)"
    )

    export = sub.add_parser(
        "export", help="write stored results for other tools (OMPL benchmark logs: Planner Arena)"
    )
    export.add_argument(
        "--format",
        required=True,
        help="ompl: one OMPL benchmark log per suite, for `ompl_benchmark_statistics`",
    )
    export.add_argument(
        "--db", default=None, help="results database (default: results.sqlite, or $GRIDBENCH_DB)"
    )
    export.add_argument("--out", required=True, help="output folder, new or empty")
    return parser


def _add_executor(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--executor",
        choices=["local", "ray"],
        default="local",
        help="local worker processes (default), or Ray tasks (pip install 'gridbench[ray]')",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="a running Ray cluster (host:port from `ray start --head`, or 'auto'); "
        "default: a local Ray instance for this run",
    )


def _add_moves(parser: argparse.ArgumentParser) -> None:
    from gridbench.moves import MODELS

    parser.add_argument(
        "--moves",
        default=None,
        metavar="|".join(MODELS),
        help="movement model instead of the suite's `moves:` (4, octile or moore; "
        "see gridbench/moves.py): the same maps, optima under this model, a new suite hash",
    )


def _add_maps_dir(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--maps-dir",
        action="append",
        default=[],
        metavar="DIR",
        help="folder for the suite's map files (repeatable; after the suite's own folder, "
        "before $GRIDBENCH_MAPS)",
    )


#: The largest seed (and other integer flag) accepted: SQLite stores integers as signed
#: 64-bit, and numpy's SeedSequence takes any integer >= 0.
SEED_MAX = 2**63 - 1

#: Worker processes per CPU at most (``--workers``, ``--jobs``): each is a Python process of
#: some tens of MB, and more per CPU only wait for a core.
WORKERS_PER_CPU = 4


def _ignore_interrupts() -> None:
    """From now on the process is stopping: further Ctrl-C or SIGTERM must not interrupt its
    cleanup (closing workers, the database) with a second KeyboardInterrupt and a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _interrupt(signum: int, frame: object) -> None:
    """Ctrl-C or SIGTERM: the first one stops the command (KeyboardInterrupt); the cleanup
    that follows is bounded and runs to its end, later ones are ignored."""
    _ignore_interrupts()
    raise KeyboardInterrupt


def _check_int(flag: str, value: int | None, low: int = 0, high: int = SEED_MAX) -> None:
    """``value`` of ``flag`` within [low, high], or one line naming the flag."""
    if value is not None and not low <= value <= high:
        upper = "2**63 - 1" if high == SEED_MAX else str(high)
        raise GridbenchError(f"{flag} must be in [{low}, {upper}], got {value}")


def _usable_cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _check_workers(flag: str, value: int | None) -> None:
    """``flag`` (``--workers``, ``--jobs``) at least 1 and at most ``WORKERS_PER_CPU`` per
    usable CPU of this machine, before any process starts."""
    if value is None:
        return
    if value < 1:
        raise GridbenchError(f"{flag} must be at least 1, got {value}")
    cpus = _usable_cpus()
    limit = WORKERS_PER_CPU * cpus
    if value > limit:
        raise GridbenchError(
            f"{flag} {value} is more than this machine can run: at most {limit} "
            f"({WORKERS_PER_CPU} per CPU, {cpus} CPUs)"
        )


class OutputError(GridbenchError):
    """Standard output refused what the command printed (a full disk, an I/O error)."""


class _Output:
    """The command's ``sys.stdout``: writes what it is given where the stream can take it
    (characters its encoding lacks as ``\\xe9``-style escapes), and turns an error of the
    stream itself (``/dev/full``, an I/O error) into :class:`OutputError`, one line; a closed
    pipe stays ``BrokenPipeError`` (output piped into ``head``)."""

    def __init__(self, stream: object) -> None:
        self._stream = stream

    def _guard(self, call: object, *args: object) -> object:
        try:
            return call(*args)  # type: ignore[operator]
        except (BrokenPipeError, ValueError):
            raise
        except OSError as exc:
            raise OutputError(f"cannot write to standard output: {exc.strerror or exc}") from None

    def write(self, text: str) -> object:
        return self._guard(self._stream.write, text)  # type: ignore[attr-defined]

    def flush(self) -> object:
        return self._guard(self._stream.flush)  # type: ignore[attr-defined]

    def __getattr__(self, name: str) -> object:
        return getattr(self._stream, name)


def _setup_streams() -> None:
    """The command's standard streams: characters their encoding lacks escaped (an ASCII
    terminal, ``PYTHONIOENCODING=ascii``), never a ``UnicodeEncodeError``; stdout's own
    errors one line (:class:`_Output`)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.reconfigure(errors="backslashreplace")  # type: ignore[union-attr]
        except (AttributeError, ValueError, OSError):  # not a text file of io's: as it is
            pass
    if sys.stdout is not None and not isinstance(sys.stdout, _Output):
        sys.stdout = _Output(sys.stdout)


def _drop_output() -> None:
    """After stdout failed: what is still buffered for it is discarded (written to
    ``/dev/null``), so that the exit's flush does not fail a second time."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.close(null)
    except OSError:
        pass


def _end_without_plugin_threads(code: int) -> None:
    """Where threads that plugin code started (not daemons) still run, end the command now,
    with ``code``, rather than wait for them at exit: a note names each, the exit handlers
    run, the streams are flushed (``registry.unwaited_threads``)."""
    registry = sys.modules.get("gridbench.registry")
    lines = registry.unwaited_threads() if registry is not None else []
    if not lines:
        return
    for line in lines:
        print(f"gridbench: note: {printable(line, ERROR_CHARS)}", file=sys.stderr)
    import atexit

    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def main(argv: Sequence[str] | None = None) -> int:
    """``gridbench`` with ``argv`` (the command line where None); returns the exit code."""
    code = _main(argv)
    if argv is None:
        _end_without_plugin_threads(code)
    return code


def _main(argv: Sequence[str] | None) -> int:
    if argv is None:  # the command itself (not a caller's main([...])): it may start again
        _setup_streams()
    parser = build_parser()
    args = parser.parse_args(argv)
    if argv is None:
        from gridbench import registry

        registry.allow_restart()
    # SIGTERM stops a run the way Ctrl-C does: what is stored stays, the rerun resumes. Where
    # Ctrl-C has its default meaning (not ignored, as in a background job), the same handler
    # makes the first one stop the command and later ones wait for the cleanup.
    signal.signal(signal.SIGTERM, _interrupt)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _interrupt)
    # Warnings from libraries (torch, numba, ...) can carry text from inputs and their own
    # terminal escapes: shown escaped, like every other line this command prints.
    install_warning_filter()
    try:
        code = _dispatch(args)
        sys.stdout.flush()  # here, where an error of stdout is one line, not at exit
        return code
    except GridbenchError as exc:
        if args.debug:
            raise
        if isinstance(exc, OutputError):
            _drop_output()
        print(f"gridbench: error: {printable(exc, ERROR_CHARS)}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0
    except OSError as exc:
        # A name made from inputs (a log named after a suite, a file found in a folder) that
        # the file system refuses: one line, like every bad input. Other OS errors are bugs
        # or faults and keep their traceback.
        if args.debug or exc.errno != errno.ENAMETOOLONG:
            raise
        name = exc.filename if exc.filename is not None else ""
        print(
            f"gridbench: error: {printable(name, ERROR_CHARS // 2)}: file name too long",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        _ignore_interrupts()  # also after a KeyboardInterrupt raised by code (training)
        print(f"gridbench: interrupted{_INTERRUPTED.get(args.command, '')}", file=sys.stderr)
        return 130


def _add_gppc(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--gppc",
        action="append",
        default=[],
        metavar="DIR",
        help="a GPPC entry folder, or a folder of entries, as planners gppc:<folder> (before "
        "those of $GRIDBENCH_GPPC; repeatable)",
    )


def _use_gppc(folders: Sequence[str]) -> None:
    """``--gppc DIR``: put the folders before ``$GRIDBENCH_GPPC``'s, for this process and the
    workers it starts (``gridbench.gppc`` reads the variable)."""
    if not folders:
        return
    from gridbench import gppc

    for folder in folders:
        shown = printable(folder, 200)
        if not os.path.isdir(folder):
            raise GridbenchError(f"--gppc {shown}: no such folder")
        if os.pathsep in folder:
            raise GridbenchError(
                f"--gppc {shown}: a folder whose path holds {os.pathsep!r} cannot be used "
                f"(${gppc.ENTRIES_ENV} separates folders with it); move or link it"
            )
        entries = gppc.entry_candidates(Path(folder))
        for entry in entries:
            if not gppc.usable_name(entry.name):
                raise GridbenchError(
                    f"--gppc {shown}: entry folder {printable(entry.name, 80)!r} has a name "
                    "gridbench does not take as gppc:<name> (a letter or digit, then letters, "
                    "digits, '.', '_', '+' or '-'): rename it"
                )
        if not entries:
            raise GridbenchError(
                f"--gppc {shown}: no GPPC entry there (a folder with Entry.cpp, or a folder "
                "of such folders)"
            )
    rest = [p for p in os.environ.get("GRIDBENCH_GPPC", "").split(os.pathsep) if p]
    os.environ["GRIDBENCH_GPPC"] = os.pathsep.join([*map(os.path.abspath, folders), *rest])


#: The file and folder arguments of the commands, by attribute: each name is checked first
#: (``safe_yaml.check_name``: UTF-8, not too long) so that no command meets it half-way.
_PATH_ARGS = {
    "suite": "suite",
    "db": "--db",
    "out": "--out",
    "dir": "--dir",
    "png": "--png",
    "maps_dir": "--maps-dir",
    "gppc": "--gppc",
}


def _check_path_args(args: argparse.Namespace) -> None:
    """Every file name the command line gives (``_PATH_ARGS``, ``--checkpoint``'s paths and
    ``$GRIDBENCH_DB`` where no ``--db`` is given), before anything is read or written."""
    from gridbench.safe_yaml import check_name

    for attr, flag in _PATH_ARGS.items():
        value = getattr(args, attr, None)
        for item in value if isinstance(value, list) else [value]:
            if item is not None:
                check_name(item, flag)
    for value in getattr(args, "checkpoint", []):
        name, sep, path = value.partition("=")
        if sep:
            check_name(path.strip(), f"--checkpoint {name.strip()}=")
    if getattr(args, "db", "") is None and os.environ.get("GRIDBENCH_DB"):
        check_name(os.environ["GRIDBENCH_DB"], "$GRIDBENCH_DB")


#: What an interrupted command says after "interrupted", by command: the commands that
#: resume where they stopped say so; the others changed nothing.
_INTERRUPTED = {
    "run": "; results so far are saved, rerun to resume",
    "train": "; rerun to resume from the saved state (gridbench's trainers keep one)",
    "export": "; rerun to resume",
    "leaderboard": "; the output folder is left as it was",
}


def _dispatch(args: argparse.Namespace) -> int:
    _check_path_args(args)
    _use_gppc(getattr(args, "gppc", []))
    if args.command == "run":
        return cmd_run(args)
    if args.command == "planners":
        return cmd_planners()
    if args.command == "suites":
        return cmd_suites(args)
    if args.command == "show":
        return cmd_show(args)
    if args.command == "leaderboard":
        return cmd_leaderboard(args)
    if args.command == "train":
        return cmd_train(args)
    if args.command == "forget":
        return cmd_forget(args)
    if args.command == "export":
        return cmd_export(args)
    raise GridbenchError(f"unknown command {args.command!r}")


def cmd_run(args: argparse.Namespace) -> int:
    from gridbench import registry
    from gridbench.execution import Limits
    from gridbench.runner import run_suite
    from gridbench.stats import summarize
    from gridbench.store import Store, default_db
    from gridbench.suite import load_suite

    if args.executor == "ray" and args.ray_address:
        _check_int("--workers", args.workers, low=1)  # a cluster: its size is not known here
    else:
        _check_workers("--workers", args.workers)
    _check_int("--seed", args.seed)
    if args.executor == "ray":
        from gridbench.execution.ray_pool import check_address, import_ray

        import_ray()  # without Ray: one line that says how to install it
        if args.ray_address:
            check_address(args.ray_address)  # a cluster that does not answer: before the db
    elif args.ray_address:
        raise GridbenchError("--ray-address needs --executor ray")
    # A finite limit: inf would never stop a hung planner, nan compares false with anything.
    if not 0 <= args.grace < math.inf:
        raise GridbenchError(f"--grace must be a finite number of seconds >= 0, got {args.grace}")
    if not 0 <= args.memory_limit_mb < math.inf:
        raise GridbenchError(
            f"--memory-limit-mb must be a finite number >= 0 (0: no limit), got "
            f"{args.memory_limit_mb}"
        )
    suite = load_suite(
        args.suite,
        maps_dirs=args.maps_dir,
        seed=args.seed,
        moves=args.moves,
        checkpoints=args.checkpoint,
    )
    suite = _with_planner_settings(suite, args.config, args.set)
    names = registry.resolve(args.planners)
    _check_planner_sections(suite, names)
    runnable = []
    for name in names:
        info = registry.check(name)
        if info.available:
            runnable.append(name)
        else:
            print(f"gridbench: {printable(_skipping(name, info.error))}", file=sys.stderr)
    if not runnable:
        raise GridbenchError(f"no available planner among: {', '.join(names)}")

    db = args.db or default_db()
    _check_db_links(db)
    limits = Limits(grace_s=args.grace, memory_mb=args.memory_limit_mb or None)
    with Store(db) as store:
        outcomes = run_suite(
            suite,
            runnable,
            store,
            workers=args.workers if args.executor == "ray" else args.workers or 1,
            progress=False if args.no_progress else None,
            isolate=not args.in_process,
            limits=limits,
            executor=args.executor,
            ray_address=args.ray_address,
            rerun=args.rerun,
        )
        results = {o.planner: store.results(o.run_id) for o in outcomes if not o.untrained}
    # The leaderboard's default bootstrap seed (0), so that both print the same intervals.
    summaries = [summarize(name, rows) for name, rows in results.items()]
    print(
        printable(
            f"suite {suite.name} ({suite.path}, hash {suite.hash}, seed {suite.seed}, "
            f"moves {suite.moves}, {suite.count} scenarios) -> {db}"
        )
    )
    if suite.scenario_report() is not None:
        print(f"  maps: {printable(suite.scenario_report().describe())}")
    for o in outcomes:
        if o.untrained and o.idle_status == "not-applicable":
            print(printable(f"  {o.planner}: does not apply to this suite: {o.untrained}"))
        elif o.untrained:
            print(printable(f"  {o.planner}: not trained for this suite; {o.untrained}"))
        elif o.skipped:
            print(
                f"  {printable(o.planner)}: {o.skipped} results already in the database, "
                f"{o.new} new "
                "(--rerun plans them again)"
            )
        if o.retried:
            print(
                f"  {printable(o.planner)}: {o.retried} queries stopped by a limit (--grace, "
                "--memory-limit-mb) under another value were planned again"
            )
    ranked, ranks, headline = _ranked(suite, summaries)
    print(format_summary(ranked, ranks))
    for summary in ranked:
        line = failure_text(results[summary.planner])
        if line:
            print(printable(f"  {summary.planner}: {line}"))
    if headline:
        print(printable(headline))
    return 0


def _skipping(name: str, error: str) -> str:
    """The line of a planner left out of a run: ``skipping planner 'x': unavailable: why``."""
    if error.startswith("planner") and " is unavailable: " in error:
        return "skipping " + error.replace(" is unavailable: ", ": unavailable: ", 1)
    return f"skipping planner {name!r}: {error}"


def _ranked(suite, summaries: Sequence) -> tuple[list, list[int] | None, str | None]:
    """``summaries`` in the leaderboard's rank order (``gridbench.leaderboard.model.rank``),
    their ranks and the leaderboard's one-line headline of the suite; without pandas (the
    ``leaderboard`` extra) the summaries as given, no ranks and no headline."""
    try:
        from gridbench.leaderboard.model import Entry, Section, rank
        from gridbench.leaderboard.tables import headline
    except ImportError:
        return list(summaries), None, None
    if not summaries:
        return [], [], None
    by_id = dict(enumerate(summaries))
    entries = [
        Entry(
            run_id=k,
            planner=s.planner,
            config="",
            label=s.planner,
            queries=s.queries,
            expected=s.queries,
            finished=True,
            success=s.success,
            accuracy=s.accuracy,
            time_median=s.time_median,
            time_p95=s.time_p95,
            counters={},
            failures=s.failures,
            provenance={},
        )
        for k, s in by_id.items()
    ]
    ranked = rank(entries)
    section = Section(
        suite=suite.name,
        suite_hash=suite.hash,
        suite_path=str(suite.path),
        seed=suite.seed,
        scenarios=suite.count,
        distinct=suite.count,
        title=suite.name,
        slug=suite.name,
        entries=ranked,
        comparisons=[],
        counters=[],
        times={},
        moves=suite.moves,
    )
    return [by_id[e.run_id] for e in ranked], [e.rank for e in ranked], headline(section, str)


def failure_text(rows: Sequence) -> str:
    """A run's most common failure, by status first (the runner's own, ``too-long``,
    ``timeout``, ``invalid-path``, ..., as much as the planner's ``no-path``), then by reason
    within it: ``most common failure: too-long 21 of 23 failures (path has 40 steps ...)``.
    The reason is shown alone where every failure of the status gives it, with its count where
    it covers at least half of them, and as an example beside the number of distinct reasons
    where most differ; "" for a run without failures."""
    failed = [r for r in rows if not r["success"]]
    if not failed:
        return ""
    statuses = Counter(str(r["status"]) for r in failed)
    status, n = min(statuses.items(), key=lambda item: (-item[1], item[0]))
    reasons = Counter(str(r["reason"] or "") for r in failed if str(r["status"]) == status)
    reasons.pop("", None)
    text = f"most common failure: {status} {n} of {len(failed)} failures"
    if not reasons:
        return text
    reason, k = reasons.most_common(1)[0]
    if k == n:
        return f"{text} ({reason})"
    if 2 * k >= n:
        return f"{text} ({k} of {n}: {reason})"
    return f"{text} ({len(reasons)} distinct reasons, e.g. {reason})"


def _check_db_links(db: str | Path) -> None:
    """``run --db``: no new database (or its journal, WAL or shared-memory file) is created
    through a symlink: SQLite would create it wherever the link points. A link to an existing
    database is the user's way to name it and is opened as the database (the store checks it
    is one)."""
    path = Path(db)
    for side in (path, *(Path(f"{db}{s}") for s in ("-journal", "-wal", "-shm"))):
        if side.is_symlink() and (side != path or not path.exists()):
            raise GridbenchError(
                f"{side}: is a symlink to {'nothing' if not side.exists() else 'another file'}; "
                "gridbench creates no database file through a link: choose another --db"
            )


def format_summary(summaries: Sequence, ranks: Sequence[int] | None = None) -> str:
    """The summary table: success, accuracy, time median and p95, each with a 95% CI, to the
    leaderboard's significant figures (``gridbench.leaderboard.tables``: ``rate``, ``figures``);
    with ``ranks`` (the leaderboard's) a rank column first. Without pandas the figures are
    printed to fixed decimals."""
    header = [
        "planner",
        "queries",
        "success [95% CI]",
        "accuracy [95% CI]",
        "time median ms [95% CI]",
        "time p95 ms [95% CI]",
        "failures",
    ]
    if ranks is not None:
        header.insert(0, "rank")
    try:
        from gridbench.leaderboard.tables import figures, rate
    except ImportError:  # no pandas: the leaderboard extra is not installed

        def rate(x: float | None) -> str:
            return "n/a" if x is None or not math.isfinite(x) else f"{x:.4f}"

        def figures(x: float | None, digits: int = 3) -> str:
            return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"

    rows = []
    for i, s in enumerate(summaries):
        row = [
            printable(s.planner),
            str(s.queries),
            _interval_text(s.success, rate),
            _interval_text(s.accuracy, rate),
            _interval_text(_scaled(s.time_median, 1e3), figures),
            _interval_text(_scaled(s.time_p95, 1e3), figures),
            ", ".join(f"{k}: {v}" for k, v in sorted(s.failures.items())) or "-",
        ]
        rows.append(row if ranks is None else [str(ranks[i]), *row])
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = [" | ".join(c.ljust(w) for c, w in zip(header, widths, strict=True))]
    lines.append("-+-".join("-" * w for w in widths))
    lines += [" | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def _interval_text(est, fmt) -> str:
    """``value [low, high]``, each through ``fmt``; ``n/a`` where there is no data."""
    if est.n == 0 or math.isnan(est.value):
        return "n/a"
    return f"{fmt(est.value)} [{fmt(est.low)}, {fmt(est.high)}]"


def _scaled(est, factor: float):
    from gridbench.stats import Estimate

    return Estimate(est.value * factor, est.low * factor, est.high * factor, est.n)


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from gridbench.store import default_db

    _check_int("--seed", args.seed)
    try:  # pandas and matplotlib come with the `leaderboard` extra
        import matplotlib  # noqa: F401

        from gridbench.leaderboard import generate
    except ImportError as exc:
        raise GridbenchError(
            f"gridbench leaderboard needs pandas and matplotlib ({exc}); "
            "install them with: pip install 'gridbench[leaderboard]'"
        ) from None
    db = args.db or default_db()
    board = generate(db, args.out, seed=args.seed, force=args.force)
    runs = sum(len(s.entries) for s in board.sections)
    print(
        printable(f"wrote {args.out}/ from {db}: {len(board.sections)} suites, {runs} planner runs")
    )
    return 0


def cmd_planners() -> int:
    from gridbench import registry

    names = registry.names()
    if not names:
        print("no planners registered (is gridbench installed? try `pip install -e .`)")
        return 1
    width = max(len(n) for n in names)
    # Every plugin imported before the first line: a command started again after a stuck
    # import (registry's watchdog) prints its list once.
    infos = [registry.check(name) for name in names]
    for name, info in zip(names, infos, strict=True):
        # "unavailable: No module named 'torch' (pip install 'gridbench[learn]')"
        reason = info.error.partition(" is unavailable: ")[2] or info.error
        state = "available" if info.available else f"unavailable: {reason}"
        print(printable(f"{name.ljust(width)}  {state}  {info.description}"))
    return 0


def cmd_suites(args: argparse.Namespace) -> int:
    """The shipped suites by the name ``run``, ``show`` and ``train`` take (or the files of
    ``--dir``), with the name results are stored under, maps, scenarios and description."""
    from gridbench.suite import find_suites, load_suite, shipped_suites

    if args.dir is None:
        suites = shipped_suites()
    else:
        suites = {str(path): path for path in find_suites(args.dir)}
        if not suites:
            raise GridbenchError(f"{args.dir}: no suite files (*.yaml) found")
    # Every column as wide as its longest cell: names of suites and of map kinds vary.
    rows, invalid = [], {}
    for label, path in suites.items():
        try:
            s = load_suite(path)
        except GridbenchError as exc:
            invalid[label] = str(exc)
            rows.append([label])
            continue
        kind, size, count = s.listing()  # reads no map file: they may not be here (--maps-dir)
        rows.append([label, s.name, kind, size, count, s.description])
    header = ["SUITE", "STORED AS", "MAPS", "SIZE", "SCENARIOS"]
    rows = [[printable(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in [header, *rows] if len(r) > i) for i in range(len(header))]
    align = ["<", "<", "<", ">", ">"]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(f"{c:{a}{w}}" for c, a, w in zip(cells, align, widths, strict=False))

    print(line(header))
    for label, r in zip(suites, rows, strict=True):
        if label in invalid:
            print(printable(f"{r[0]:{widths[0]}}  invalid: {invalid[label]}"))
        else:
            print(f"{line(r[:5])}  {r[5]}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from gridbench.suite import load_suite

    if not 1 <= args.count <= MAX_SHOW_COUNT:
        raise GridbenchError(f"--count must be 1 to {MAX_SHOW_COUNT}, got {args.count}")
    if args.png:
        from gridbench.render import check_png_out

        check_png_out(args.png)  # before anything is drawn; again before the file is replaced
    suite = load_suite(args.suite, maps_dirs=args.maps_dir, moves=args.moves)
    scenarios = suite.scenarios()
    optima = [s.optimal for s in scenarios]
    blocked = [float(s.grid.mean()) for s in scenarios]
    print(printable(f"suite:       {suite.name} ({suite.path})"))
    print(printable(f"description: {suite.description}"))
    print(f"hash:        {suite.hash}   seed: {suite.seed}")
    print(f"moves:       {suite.moves} ({_moves_text(suite.moves)})")
    print(printable(f"maps:        {suite.describe_maps()}"))
    if suite.scenario_report() is not None:
        print(printable(f"             {suite.scenario_report().describe()}"))
        shapes = sorted({m.grid.shape for m in suite.map_files()})
        sizes = ", ".join(f"{h}x{w}" for h, w in shapes[:6]) + (", ..." if len(shapes) > 6 else "")
        print(f"             sizes {sizes}")
    print(
        f"scenarios:   {len(scenarios)}; optimum ({suite.moves}) min {_number(min(optima))}, "
        f"mean {sum(optima) / len(optima):.2f}, max {_number(max(optima))}"
    )
    print(f"obstacles:   mean fraction {sum(blocked) / len(blocked):.3f}")
    b = suite.budget
    print(
        f"budget:      time {b.time_s} s, max_steps {b.max_steps}, "
        f"train_episodes {b.train_episodes}"
    )
    if args.scenario is not None:
        chosen = [_pick_scenario(scenarios, args.scenario)]
        s = chosen[0]
        octile = "" if s.octile_optimal is None else f", .scen octile length {s.octile_optimal}"
        print(
            f"scenario:    #{s.index} id {s.id} ({s.origin}): start {s.start}, goal {s.goal}, "
            f"optimum ({suite.moves}) {_number(s.optimal)}{octile}"
        )
    else:
        chosen = scenarios[: args.count]
    if args.png:
        _write_png(suite, chosen, args.png, args.planner)
        print(f"wrote {args.png}")
    return 0


def _moves_text(moves: str) -> str:
    return {
        "4": "4-connected, every step costs 1",
        "octile": "8-connected, diagonals cost sqrt 2, no corner cutting",
        "moore": "8-connected, every step costs 1, corners may be cut",
    }[moves]


def _number(value: float) -> str:
    """An optimum as shown: whole numbers without a fraction, others to 4 decimals."""
    return str(int(value)) if float(value).is_integer() else f"{value:.4f}"


def _pick_scenario(scenarios: Sequence, wanted: str):
    """The scenario with index ``wanted`` (digits) or id ``wanted``."""
    if wanted.isdigit():
        index = int(wanted)
        for s in scenarios:
            if s.index == index:
                return s
        raise GridbenchError(f"--scenario: no scenario #{index} (the suite has {len(scenarios)})")
    for s in scenarios:
        if s.id == wanted:
            return s
    raise GridbenchError(f"--scenario: no scenario with id {wanted!r} in this suite")


def _write_png(suite, scenarios, out: str, planner_name: str | None) -> None:
    """The PNG of ``scenarios`` (with ``planner_name``'s paths): its size checked first
    (``MAX_SHOW_PIXELS``), then each panel drawn (and planned) and pasted in turn."""
    from gridbench import render

    lines = 2 if planner_name else 1
    shapes = [render.scenario_panel_shape(s.grid.shape, lines) for s in scenarios]
    columns = min(3, len(shapes))
    height, width = render.tiled_shape(shapes, columns)
    if height * width > MAX_SHOW_PIXELS:
        raise GridbenchError(
            f"--png {out}: {len(shapes)} maps make a {width}x{height} picture, more than "
            f"{MAX_SHOW_PIXELS // 1_000_000} million pixels; draw fewer (--count)"
        )
    raws: dict = {}
    if planner_name:
        _check_show_planner(suite, planner_name)
        raws = _planned_isolated(suite, scenarios, planner_name)

    def panel(k: int):
        s = scenarios[k]
        path, title = None, [_scenario_title(suite, s)]
        if planner_name:
            row, path = _graded(suite, s, raws[s.index])
            title.append(_result_title(suite, planner_name, row))
        return render.titled(render.draw_scenario(s, path), title)

    picture = render.with_legend(
        render.tile_lazy(shapes, panel, columns=columns), path=bool(planner_name)
    )
    render.write_png(out, picture)


def _check_show_planner(suite, planner_name: str) -> None:
    """``--planner``: built here once, as ``run`` builds it before its queries, so that one
    that cannot plan this suite is one line: a bad config, no weights for the suite (with the
    command that trains them), not applicable to it (why), a factory that fails or misbehaves
    (exits, is interrupted by its own code)."""
    from gridbench import registry
    from gridbench.api import NotApplicable, Untrained
    from gridbench.execution.worker import first_line
    from gridbench.runner import suite_info

    info = registry.check(planner_name)  # as run checks it: one run leaves out, show refuses
    if not info.available:
        raise GridbenchError(f"--planner: {info.error}")
    try:
        registry.build(planner_name, suite.config_for(planner_name), suite_info(suite))
    except Untrained as exc:
        raise GridbenchError(
            f"--planner {planner_name}: not trained for this suite; {exc}"
        ) from None
    except NotApplicable as exc:
        why = str(exc) or "its factory gave no reason"
        raise GridbenchError(
            f"--planner {planner_name}: does not apply to this suite: {why}"
        ) from None
    except GridbenchError:  # a bad config, an unknown or unavailable planner: its own line
        raise
    except registry.PluginMisbehaved as exc:
        raise GridbenchError(f"--planner {planner_name}: cannot build it: {exc}") from exc
    except Exception as exc:  # a factory that raises: what run records for each query
        raise GridbenchError(
            f"--planner {planner_name}: cannot build planner: {first_line(exc)}"
        ) from exc


def _planned_isolated(suite, scenarios: Sequence, planner_name: str) -> dict:
    """Each of ``scenarios`` planned as ``run`` plans it, by default: in isolated worker
    processes (``execution.WorkerPool``, one per scenario up to this machine's CPUs) under
    ``run``'s default limits (the suite's ``budget.time_s`` plus 1 s of grace, 4096 MB), so a
    planner that hangs, crashes, exits or is killed is that panel's ``timeout``, ``crash`` or
    ``error`` with its reason; the raw results by scenario index."""
    from gridbench.execution import Limits, PlanJob, Query, WorkerPool
    from gridbench.runner import suite_info

    config = suite.config_for(planner_name)
    job = PlanJob(planner_name, config, suite.budget, suite.seed, suite_info(suite), suite.moves)
    queries = [Query(s.index, s.id, s.grid, s.start, s.goal) for s in scenarios]
    raws: dict = {}
    with WorkerPool(min(len(queries), _usable_cpus()), Limits()) as pool:
        for arrived in pool.run(job, queries, 1):
            raws.update((raw.index, raw) for raw in arrived)
    return raws


def _planned(suite, scenario, planner, planner_name: str) -> tuple[dict, list | None]:
    """``scenario`` planned by ``planner`` in this process and graded as ``run`` plans and
    grades it (the worker's ``plan_prepared``: the map prepared first where the planner
    prepares maps, the query's rng and the suite's budget; :func:`_graded`)."""
    from gridbench.execution.worker import PlanJob, Query, plan_prepared
    from gridbench.runner import suite_info

    config = suite.config_for(planner_name)
    job = PlanJob(planner_name, config, suite.budget, suite.seed, suite_info(suite), suite.moves)
    query = Query(scenario.index, scenario.id, scenario.grid, scenario.start, scenario.goal)
    return _graded(suite, scenario, plan_prepared(planner, job, query, {}))


def _graded(suite, scenario, raw) -> tuple[dict, list | None]:
    """``raw``, the result of ``scenario``'s query, graded as ``run`` grades it (the runner's
    ``grade``): the stored row, and the path to draw (the graded path; for an
    ``invalid-path`` the planner's cells where all lie on the map)."""
    from gridbench.runner import grade

    row = grade(raw, scenario, suite.budget, suite.moves)
    path = row["path"]
    if row["status"] == "invalid-path":
        h, w = scenario.grid.shape
        cells = raw.path if isinstance(raw.path, list) else []
        on_map = all(0 <= c[0] < h and 0 <= c[1] < w for c in cells)
        path = cells if cells and on_map else None
    return row, path


def _scenario_title(suite, scenario) -> str:
    """A panel's first title line: which scenario, from where to where, its optimum."""
    return (
        f"#{scenario.index}: {scenario.start} to {scenario.goal}, "
        f"optimum ({suite.moves}) {_number(scenario.optimal)}"
    )


def _result_title(suite, planner_name: str, row: dict) -> str:
    """A panel's second title line: the status ``run`` would store for the query (the
    runner's ``grade``), the path's steps and cost under the suite's moves where there is a
    graded path, and the reason of a failure: ``astar: ok, 12 steps, cost 12``,
    ``random-walk: too-long, 40 steps, cost 40 (path has 40 steps, over ...)``."""
    from gridbench.metrics import path_cost

    parts = [f"{planner_name}: {row['status']}"]
    if row["path_length"] is not None:
        steps = row["path_length"]
        parts.append(f"{steps} step{'s' * (steps != 1)}")
    if row["path"] is not None and row["status"] != "invalid-path":
        cells = [tuple(c) for c in row["path"]]
        parts.append(f"cost {_number(path_cost(cells, suite.moves))}")
    text = ", ".join(parts)
    return f"{text} ({row['reason']})" if row["reason"] else text


def _pairs(values: Sequence[str], option: str) -> dict[str, str]:
    out = {}
    for value in values:
        key, sep, rest = value.partition("=")
        if not sep or not key.strip() or not rest.strip():
            raise GridbenchError(f"{option} wants NAME=VALUE, got {value!r}")
        out[key.strip()] = rest.strip()
    return out


def _json_value(text: str):
    """``text`` as JSON, refusing NaN and infinities (a config is stored as canonical JSON);
    ValueError where it is not JSON."""

    def refuse(constant: str):
        raise ValueError(f"{constant} is not a JSON number")

    def finite(number: str) -> float:
        value = float(number)
        if not math.isfinite(value):  # 1e999: infinity, which JSON cannot store
            raise ValueError(f"{number} is too large for a number")
        return value

    from gridbench.safe_yaml import loads_json  # nested too deeply: JSONTooDeep, a ValueError

    return loads_json(text, parse_constant=refuse, parse_float=finite, object_pairs_hook=_once_each)


def _once_each(pairs: list[tuple[str, object]]) -> dict[str, object]:
    """A JSON object's pairs as a dict, refusing a key given twice (``json`` would keep the
    last silently; a suite file refuses it too): ValueError naming the key."""
    out: dict[str, object] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"key {printable(key, 60)!r} is given twice")
        out[key] = value
    return out


def _settings_planner(name: str, known: set[str], flag: str):
    """``name`` of ``--config``/``--set`` is a registered planner, family or family member,
    or the error naming ``flag`` (the option and its value)."""
    from gridbench.suite import planner_registered, unregistered_planner

    if not name:
        raise GridbenchError(f"{flag}: names no planner")
    if not planner_registered(name, known):
        raise unregistered_planner(name, known, flag)


def _with_planner_settings(suite, configs: Sequence[str], sets: Sequence[str]):
    """``run --config PLANNER=JSON`` then ``--set PLANNER.KEY=VALUE``, each merged over the
    suite's ``planners:`` section for PLANNER (``Suite.with_planner_config``), in the order
    given; a value that is not ``NAME=...``, not JSON (``--config``) or not an object, or a
    PLANNER that is not registered: one line naming the option and the value."""
    if not configs and not sets:
        return suite
    from gridbench import registry
    from gridbench.safe_yaml import JSONTooDeep

    known = set(registry.names(expand_families=False))
    for value in configs:
        flag = f"--config {value}"
        name, sep, text = value.partition("=")
        name = name.strip()
        if not sep or not text.strip():
            raise GridbenchError(f"{flag}: wants PLANNER=JSON, e.g. astar='{{\"w\": 2}}'")
        _settings_planner(name, known, flag)
        try:
            settings = _json_value(text)
        except JSONTooDeep as exc:  # the value itself is too long to show
            raise GridbenchError(f"--config {name}={text.strip()[:20]}...: JSON {exc}") from None
        except ValueError as exc:
            raise GridbenchError(f"{flag}: not JSON: {exc}") from None
        if not isinstance(settings, dict):
            raise GridbenchError(
                f"{flag}: must be a JSON object, e.g. {name}='{{\"key\": 1}}', "
                f"got a {type(settings).__name__}"
            )
        suite = suite.with_planner_config(name, settings)
    for value in sets:
        flag = f"--set {value}"
        target, sep, text = value.partition("=")
        name, dot, key = target.strip().rpartition(".")
        if not sep or not dot or not key.strip():
            raise GridbenchError(f"{flag}: wants PLANNER.KEY=VALUE, e.g. astar.max_expansions=100")
        _settings_planner(name, known, flag)
        try:
            setting = _json_value(text)
        except JSONTooDeep as exc:  # the value itself is too long to show
            raise GridbenchError(
                f"--set {target.strip()}={text.strip()[:20]}...: JSON {exc}"
            ) from None
        except ValueError:
            setting = text  # not JSON: the text itself
        suite = suite.with_planner_config(name, {key.strip(): setting})
    return suite


def _check_planner_sections(suite, running: Sequence[str]) -> None:
    """A suite's ``planners:`` section names planners: one that is neither run now nor
    registered (nor a family or a family's member) is a typo (``astr:``), refused with the
    closest names. Sections of registered planners that this run does not select stay valid
    (the same suite serves several runs)."""
    from gridbench import registry
    from gridbench.suite import planner_registered, unregistered_planner

    if not suite.planner_config:
        return
    known = set(registry.names(expand_families=False))
    for name in suite.planner_config:
        if name not in running and not planner_registered(name, known):
            raise unregistered_planner(name, known, f"{suite.path}: planners.{name}")


def cmd_train(args: argparse.Namespace) -> int:
    from gridbench import registry
    from gridbench.suite import load_suite
    from gridbench.training import spec_for

    if args.list:
        for name in registry.trainer_names():
            refused = registry.trainer_refusal(name)
            print(printable(f"{name}  unavailable: {refused}" if refused else name))
        return 0
    if not args.model:
        raise GridbenchError("train: name a trainer (gridbench train --list shows them)")
    names = [m.strip() for m in args.model.split(",") if m.strip()]
    if not names:
        raise GridbenchError(
            f"train: no trainer named in {args.model!r} (gridbench train --list shows them)"
        )
    if not args.suite:
        raise GridbenchError("train: --suite is required")
    _check_int("--steps", args.steps, low=1)
    _check_int("--seed", args.seed)
    if args.ray_address and args.executor != "ray":
        raise GridbenchError("--ray-address needs --executor ray")
    if args.executor == "ray" and args.ray_address:
        _check_int("--jobs", args.jobs, low=1)
    else:
        _check_workers("--jobs", args.jobs)
    if args.out:
        _check_checkpoint_out(args.out)
    suite = load_suite(args.suite, maps_dirs=args.maps_dir)
    settings = _pairs(args.set, "--set")
    trainers = {name: registry.trainer(name) for name in names}
    seeds = [args.seed] if args.seeds is None else _seeds(args.seeds)
    if len(names) * len(seeds) == 1 and args.executor == "local":
        with _escaped_output(registry.trainer_foreign(names[0])):
            line = trainers[names[0]].train(
                spec_for(suite),
                seed=seeds[0],
                steps=args.steps,
                settings=settings,
                out=args.out,
                restart=args.restart,
                progress=False if args.no_progress else None,
            )
        print(printable(line))
        return 0
    if args.out:
        raise GridbenchError("--out names one checkpoint; a sweep writes each to its default path")
    return _train_sweep(args, suite, trainers, seeds, settings)


#: How every SQLite database file begins.
_SQLITE_MAGIC = b"SQLite format 3\x00"


def _check_checkpoint_out(out: str) -> None:
    """``train --out FILE``, checked before any training: an existing FILE must be a regular
    file and not a SQLite database (a results database is never replaced by a checkpoint; the
    trainer refuses other files that are not its checkpoints), and its folder, or the nearest
    folder above it that exists, must take new files."""
    import tempfile

    from gridbench.safe_yaml import check_regular

    path = Path(out)
    if path.is_symlink():  # replaced or written through: either costs what it points at
        raise GridbenchError(
            f"--out {out}: is a symlink; gridbench writes no checkpoint through a link: "
            "choose another --out"
        )
    check_regular(path, "--out checkpoint")
    if path.is_file():
        try:
            with open(path, "rb") as fh:
                head = fh.read(len(_SQLITE_MAGIC))
        except OSError as exc:
            raise GridbenchError(f"--out {out}: cannot read it: {exc.strerror}") from None
        if head == _SQLITE_MAGIC:
            raise GridbenchError(
                f"--out {out}: is a SQLite database (a results database?), not a checkpoint; "
                "it is not replaced: choose another --out"
            )
    folder = path.resolve().parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise GridbenchError(f"--out {out}: {folder} is not a folder")
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise GridbenchError(f"--out {out}: cannot write in {folder}: {exc.strerror}") from None


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise GridbenchError(
            f"--seeds must be integers separated by commas, got {text!r}"
        ) from None
    if not seeds or len(set(seeds)) != len(seeds):
        raise GridbenchError(f"--seeds must be distinct integers >= 0, got {text!r}")
    for seed in seeds:
        _check_int("--seeds", seed)
    return seeds


class _EscapingWriter:
    """A text stream's stand-in that writes what it is given with controls, bidi and
    invisible characters escaped (``safe_text.printable``), line breaks kept."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        self._stream.write(printable_lines(str(text)))
        return len(text)

    def __getattr__(self, name: str) -> object:
        return getattr(self._stream, name)


@contextlib.contextmanager
def _escaped_output(foreign: bool) -> Iterator[None]:
    """While a third-party trainer (``foreign``) trains here: what it prints through Python
    is shown escaped (an ESC sequence in it never reaches the terminal); gridbench's own
    trainers print their progress as they do."""
    if not foreign:
        yield
        return
    streams = (sys.stdout, sys.stderr)
    sys.stdout = _EscapingWriter(sys.stdout)
    sys.stderr = _EscapingWriter(sys.stderr)
    try:
        yield
    finally:
        sys.stdout, sys.stderr = streams


def _trainer_threads(name: str, trainer, settings: dict) -> int:
    """``trainer.threads(settings)``, the cores one of its jobs uses: a whole number >= 1, or
    one line naming the trainer."""
    try:
        value = trainer.threads(settings)
    except GridbenchError:
        raise
    except Exception as exc:
        raise GridbenchError(
            printable(f"trainer {name!r}: threads() raised {type(exc).__name__}", ERROR_CHARS)
        ) from None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise GridbenchError(
            f"trainer {name!r}: threads() returned {printable(repr(value), 60)}, not a whole "
            "number of cores >= 1"
        )
    return value


def _train_sweep(args, suite, trainers: dict, seeds: list[int], settings: dict) -> int:
    """Each (trainer, seed) as one task of the execution layer (local processes or Ray)."""
    import os

    from gridbench.execution.tasks import run_tasks
    from gridbench.training import train_one

    if args.executor == "ray":
        from gridbench.execution.ray_pool import import_ray

        import_ray()
    jobs = [(name, seed) for name in trainers for seed in seeds]
    items = [
        {
            "trainer": name,
            "suite": str(suite.path),
            "seed": seed,
            "steps": args.steps,
            "settings": settings,
            "restart": args.restart,
            "maps_dirs": [str(d) for d in args.maps_dir or ()],
        }
        for name, seed in jobs
    ]
    cores = os.cpu_count() or 1
    cpus = max(_trainer_threads(name, trainers[name], settings) for name in trainers)
    workers = args.jobs or max(1, min(len(items), cores // cpus))
    print(
        f"training {len(items)} jobs ({', '.join(trainers)} x seeds {seeds}) on {args.executor}",
        flush=True,
    )
    failed = 0
    for outcome in run_tasks(
        train_one, items, args.executor, workers=workers, cpus=cpus, address=args.ray_address
    ):
        name, seed = jobs[outcome.index]
        if outcome.ok:
            print(
                printable(f"{name} seed {seed}: {outcome.value} ({outcome.wall_s:.0f} s)"),
                flush=True,
            )
        else:
            failed += 1
            print(printable(f"FAILED {name} seed {seed}: {outcome.error}"), flush=True)
    print(f"{len(items) - failed} of {len(items)} trainings finished")
    return 1 if failed else 0


def _utf8(text: str) -> bool:
    """Whether ``text`` (an argument, bytes the terminal gave decoded with surrogates) is
    text UTF-8 can encode."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def cmd_forget(args: argparse.Namespace) -> int:
    from gridbench.safe_yaml import loads_json
    from gridbench.store import Store, default_db, require_database

    if args.planner is None and args.suite is None and args.config is None:
        raise GridbenchError("forget: say which runs: --planner, --suite and/or --config")
    for flag, value in (("--planner", args.planner), ("--suite", args.suite)):
        if value is not None and not _utf8(value):
            raise GridbenchError(f"{flag} {printable(value)}: not valid UTF-8")
    config = None
    if args.config is not None:
        try:
            config = loads_json(args.config, object_pairs_hook=_once_each)  # too deep: too
        except ValueError as exc:
            raise GridbenchError(f"--config is not JSON: {exc}") from None
        if not isinstance(config, dict):
            raise GridbenchError("--config must be a JSON object, e.g. '{}'")
    db = args.db or default_db()
    require_database(db)
    with Store(db) as store:
        runs = store.matching_runs(args.planner, args.suite, config)
        if not runs:
            print(f"no stored run matches in {db}")
            return 0
        print(f"{len(runs)} run(s) in {db} will be removed:")
        for r in runs:
            print(
                printable(
                    f"  run {r['id']}: {r['planner']} {r['planner_config']} on {r['suite']} "
                    f"(hash {r['suite_hash']}, seed {r['seed']}), {r['results']} results"
                )
            )
        if not args.yes:
            if not sys.stdin.isatty():
                raise GridbenchError("forget: nothing removed; add --yes to remove these runs")
            answer = input("remove them? [y/N] ").strip().lower()
            if answer not in ("y", "yes"):
                print("nothing removed")
                return 0
        removed = store.forget(r["id"] for r in runs)
    print(f"removed {removed} run(s)")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from gridbench.export import export
    from gridbench.store import default_db

    db = args.db or default_db()
    logs = export(db, args.out, args.format)
    results = sum(log.results for log in logs)
    print(
        printable(
            f"wrote {len(logs)} {args.format} logs to {args.out}/ from {db}: {results} results"
        )
    )
    for log in logs:
        note = "" if log.suite_found else " (suite file not found: no map parameters, time limit)"
        print(f"  {log.name}: {log.suite}, {log.runs} runs, {log.results} results{note}")
    if args.format == "ompl":
        print(
            printable(
                f"next: ompl_benchmark_statistics {args.out}/*.log -d arena.db (for Planner Arena)"
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
