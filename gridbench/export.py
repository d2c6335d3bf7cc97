"""Stored results in the formats of other tools: ``gridbench export --format ompl``.

``ompl``: one OMPL benchmark log per (suite, suite hash), the text format that OMPL's
``ompl_benchmark_statistics`` (``ompl.tools.readBenchmarkLog``, in the ``ompl`` wheel) reads
into the SQLite database Planner Arena shows::

    gridbench export --format ompl --db results.sqlite --out logs/
    ompl_benchmark_statistics logs/*.log -d arena.db

How gridbench's results map onto OMPL's benchmark:

- experiment: a suite and its hash (the experiment's name is the suite's name; several hashes
  of one suite are one Planner Arena problem, told apart by the ``suite_hash`` parameter). Its
  properties, which Planner Arena offers as problem parameters: ``suite_hash``, ``moves``,
  ``scenarios`` and, where the suite is known, the map parameters (``map_*``, or a file
  source's ``map_source`` and ``maps``), distance limits and budget; then the time limit is the
  experiment's "seconds per run" (else ``nan``, unknown; so is the memory limit, which the
  database does not record). The suite is known from the copy its runs stored
  (``runs.suite_content``, ``Suite.content_text``: no file is read, so an export works from any
  folder, after the suite file moved or changed) or, in a database from before that copy, from
  its file where that is still at the stored path (relative to the current folder, then to the
  database's) with the same hash. Its random seed is the suite's; its date the first run's
  start (UTC); its setup text says where the suite came from and lists the runs with their
  provenance, and the runs left out.
- planner: one gridbench run (a planner, its config, identity and attempt) that planned: a run
  whose every result is ``untrained`` or ``not-applicable`` (``gridbench.stats.IDLE``: its
  planner had no weights for the suite, or does not apply to it) is no planner whose runs all
  failed, so it is left out, with a line saying so (and an experiment with only such runs is
  not written). The name is the planner's, with ``(run N)`` added where a suite has several
  runs of one planner; its common properties (Planner Arena's planner configuration) are the
  config, the run id, attempt and identity, so each run is one ``plannerConfigs`` row.
- run: one stored result (one scenario), with the properties of ``RUN_PROPERTIES``: ``time``
  (planning time, s), ``solved``, ``status`` (an enum of ``STATUSES``), ``solution length``
  (the path's cost under ``moves``: its steps for ``4`` and ``moore``), ``solution steps``,
  ``optimal length``, ``accuracy``, ``expanded nodes``, ``graph states`` (OMPL's sampled
  states), ``rollout steps``; for OMPL planners also ``ompl solution length`` and ``simplified
  ompl solution length`` (the polyline before and after OMPL's simplifier, which Planner Arena
  shows as a before/after pair). Missing values are empty, which the parser stores as NULL.

What the parser needs (read in ``ompl/_benchmark_statistics.py`` of ompl 2.0.1, and checked by
the tests, which run it): the preamble lines in order (``<lib> version <v>``, ``Experiment
<name>`` of which only the last word is kept, ``N experiment properties`` and ``name TYPE =
value`` lines whose name becomes a column, ``Running on <host>``, ``Starting at <date>``, the
setup between ``<<<|`` and ``|>>>``, an optional cpuinfo block, ``<seed> is the random seed``,
``<s> seconds per run``, ``<mb> MB per run``, optionally ``<n> runs per planner``, ``<s> seconds
spent to collect the data``, ``1 enum type`` and ``status|...``, ``<k> planners``), then per
planner its name line, ``n common properties`` and ``key = value`` lines, ``m properties for
each run`` and ``name TYPE`` lines, ``r runs``, one line per run of values each followed by
``"; "``, and a ``.`` line. REAL values are written with 17 significant digits: SQLite's text
to float conversion then gives back the stored number exactly.

Parser details this module works around: an experiment property needs a value (None is left
out) and its name loses its spaces (names here use underscores); the enum is stored once per
name, by the first log read (every log carries the same ``status`` enum); planner configurations
are shared by equal (name, settings) (the run id in the settings keeps runs apart); and a
``simplification time`` column would be added to ``time`` in the script's views, while
gridbench's planning time already holds OMPL's simplification, so none is written.

Text from a suite or a plugin (a suite's name, path and description, a planner's name, a stored
config) is written through ``safe_text.printable``: a newline, carriage return or other control
character in it is a visible escape (``\\n``), so that no such text ends a line, the setup block
or a planner early (the parser reads the file in text mode, where ``\\r`` ends a line too).
``Log.suite`` is the suite's name in that printable form, for a terminal.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gridbench.errors import GridbenchError, close_matches
from gridbench.moves import path_cost
from gridbench.safe_text import printable
from gridbench.safe_yaml import loads_json
from gridbench.store import Store

if TYPE_CHECKING:
    from gridbench.suite import Suite

#: The formats ``gridbench export`` writes.
FORMATS: tuple[str, ...] = ("ompl",)

#: The statuses of stored results (``gridbench.runner.grade``), in the order of the ``status``
#: enum; a status found in a database but not listed here is added after them.
STATUSES: tuple[str, ...] = (
    "ok",
    "no-path",
    "invalid-path",
    "too-long",
    "timeout",
    "error",
    "crash",
    "memory",
    "untrained",
    "not-applicable",
)

#: The properties of every run (one stored result), with their OMPL types.
RUN_PROPERTIES: tuple[tuple[str, str], ...] = (
    ("time", "REAL"),
    ("solved", "BOOLEAN"),
    ("status", "ENUM"),
    ("solution length", "REAL"),
    ("solution steps", "INTEGER"),
    ("optimal length", "REAL"),
    ("accuracy", "REAL"),
    ("expanded nodes", "INTEGER"),
    ("graph states", "INTEGER"),
    ("rollout steps", "INTEGER"),
)

#: Properties of runs of planners that record them in a result's ``info`` (the OMPL adapter):
#: property, type, ``info`` key. "simplified X" is Planner Arena's name for X after
#: simplification.
INFO_PROPERTIES: tuple[tuple[str, str, str], ...] = (
    ("ompl solution length", "REAL", "length"),
    ("simplified ompl solution length", "REAL", "simplified_length"),
)

#: The result columns an export reads.
_RESULT_COLUMNS = (
    "scenario_index",
    "success",
    "status",
    "optimal",
    "path_length",
    "accuracy",
    "time_s",
    "expansions",
    "samples",
    "steps",
    "path",
    "info",
    "created",
    "reason",
)


@dataclass(frozen=True)
class Log:
    """One OMPL benchmark log: its file name and text, the suite (and hash) it holds, its runs
    and results, and whether the suite was known (its copy stored with the runs, or its file
    found): its map parameters and time limit are in the log only then. ``suite_from`` says
    where it came from (``SUITE_STORED``, ``SUITE_FILE`` or empty). ``left_out``: a line per run
    of the suite not written, with the reason (every result untrained or not applicable).
    ``suite`` and ``suite_hash`` are printable (``safe_text.printable``): safe to show on a
    terminal."""

    name: str
    text: str
    suite: str
    suite_hash: str
    runs: int
    results: int
    suite_found: bool
    suite_from: str = ""
    left_out: tuple[str, ...] = ()


#: ``Log.suite_from``: the suite came from the copy stored with its runs (``runs.suite_content``)
#: or from its file (a database from before the copy was stored).
SUITE_STORED, SUITE_FILE = "stored", "file"


def export(
    db: str | Path,
    out: str | Path,
    fmt: str = "ompl",
    note: Callable[[str], None] | None = None,
) -> list[Log]:
    """Write the results database ``db`` in format ``fmt`` into the folder ``out``, which must
    be empty or not exist yet (it is created); returns what was written there (``out / name``
    each). Bad input is a ``GridbenchError``, and so is a database whose every run is untrained
    or not applicable (nothing to export).

    Runs that did not plan (``idle``) are left out, each with one line given to ``note`` once
    the logs are written (default: ``gridbench: note: ...`` on stderr), and so is a suite with
    only such runs (one line). The suite of a log is its copy stored with the runs; in a
    database from before that copy was stored, its file at the stored path (a relative path
    resolved against the current folder, then the database's)."""
    if fmt not in FORMATS:
        raise GridbenchError(
            f"--format: unknown format {fmt!r} (known: {', '.join(FORMATS)})"
            + close_matches(fmt, FORMATS)
        )
    out = Path(out)
    _check_out(out)
    with Store(db, readonly=True) as store:
        store.check_values()  # a damaged value: one line naming table, column and row
        runs = store.runs()
        results = store.all_results(_RESULT_COLUMNS)
    if not runs:
        raise GridbenchError(f"{db}: the database holds no runs; nothing to export")
    notes: list[str] = []
    logs = ompl_logs(runs, results, base=Path(db).parent, notes=notes)
    if not logs:
        raise GridbenchError(
            f"{db}: every run is untrained or not applicable ({len(runs)} runs); nothing to export"
        )
    _check_out(out, {log.name for log in logs})
    _write(out, logs)
    for line in notes:
        if note is None:
            print(f"gridbench: note: {printable(line)}", file=sys.stderr)
        else:
            note(line)
    return logs


#: How every log gridbench writes begins (``_experiment``): what tells its own logs apart.
LOG_START = b"gridbench version "


def _write(out: Path, logs: Sequence[Log]) -> None:
    """Write ``logs`` into ``out`` atomically: into a hidden folder made beside it (``.NAME.
    export-PID-START-XXXX``, new, so nothing planted in it; ``gridbench.staging``, which also
    removes such folders of killed exports), renamed into place where ``out`` is new, else
    each log moved into ``out`` with ``os.replace`` (which replaces a link planted there, never
    writes through it). Interrupted (Ctrl-C, SIGTERM), a full disk: the hidden folder is
    removed and ``out`` is as it was, or holds whole logs only, which a rerun replaces."""
    import shutil

    from gridbench import staging

    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        stage = staging.make(out, "export")  # removes what a killed export left
    except OSError as exc:
        raise GridbenchError(f"--out {out}: cannot write there: {exc.strerror or exc}") from None
    try:
        for log in logs:
            flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
            with os.fdopen(os.open(stage / log.name, flags, 0o666), "wb") as handle:
                handle.write(log.text.encode("utf-8"))
                handle.flush()
                os.fsync(handle.fileno())
        if not out.exists() and not out.is_symlink():
            mask = os.umask(0)
            os.umask(mask)
            os.chmod(stage, 0o777 & ~mask)  # mkdtemp makes it 0700; a new folder follows umask
            os.rename(stage, out)
            return
        for log in logs:
            os.replace(stage / log.name, out / log.name)
    except OSError as exc:
        raise GridbenchError(f"--out {out}: cannot write there: {exc.strerror or exc}") from None
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)


def _own_log(path: Path, names: set[str] | None) -> bool:
    """Whether ``path`` is a log an earlier export wrote (a regular file, no link, beginning
    as gridbench's logs do) that this export writes again (one of ``names``; None: any)."""
    import stat

    try:
        info = path.lstat()
        if (names is not None and path.name not in names) or not stat.S_ISREG(info.st_mode):
            return False
        with open(path, "rb") as handle:
            return handle.read(len(LOG_START)) == LOG_START
    except OSError:
        return False


def _check_out(out: Path, names: set[str] | None = None) -> None:
    """``out`` must be a new or empty folder in a place this process may write, or one
    holding only gridbench's own logs (an earlier export, interrupted) of ``names`` (the logs
    about to be written; None before they are known): they are replaced."""
    if out.exists():
        if not out.is_dir():
            raise GridbenchError(f"--out {out}: not a folder")
        try:
            held = list(out.iterdir())
        except OSError as exc:
            raise GridbenchError(f"--out {out}: cannot read the folder: {exc.strerror}") from None
        if not all(_own_log(p, names) for p in held):
            raise GridbenchError(
                f"--out {out}: the folder already holds files; export into a new or empty one"
            )
        place = out
    else:
        place = out.parent
        while not place.exists() and place != place.parent:
            place = place.parent
        if not place.is_dir():
            raise GridbenchError(f"--out {out}: cannot create the folder: {place} is not a folder")
    if not os.access(place, os.W_OK | os.X_OK):
        raise GridbenchError(f"--out {out}: cannot write there: {place} is not writable")


def ompl_logs(
    runs: Sequence[dict[str, Any]],
    results: Iterable[dict[str, Any]],
    base: Path | None = None,
    notes: list[str] | None = None,
) -> list[Log]:
    """One OMPL benchmark log per (suite, suite hash) of ``runs`` (``Store.runs()`` rows) and
    ``results`` (``Store.all_results`` rows, with the columns of ``_RESULT_COLUMNS``), of the
    runs that planned: an ``idle`` run is left out, and so is a suite with only such runs; a
    line for each goes to ``notes``. ``base``: the database's folder, where a suite file stored
    with a relative path is looked for after the current folder."""
    by_run: dict[int, list[dict[str, Any]]] = {int(r["id"]): [] for r in runs}
    for row in results:
        by_run.setdefault(int(row["run_id"]), []).append(row)
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for run in runs:
        groups.setdefault((str(run["suite"]), str(run["suite_hash"])), []).append(run)
    statuses = list(STATUSES)
    statuses += sorted({r["status"] for rows in by_run.values() for r in rows} - set(STATUSES))
    logs: list[Log] = []
    names: set[str] = set()
    for (suite, suite_hash), every in groups.items():
        group = [run for run in every if not idle(by_run[int(run["id"])])]
        left_out = tuple(
            _left_out(run, by_run[int(run["id"])]) for run in every if run not in group
        )
        if notes is not None:
            notes += left_out
        if not group:
            if notes is not None:
                notes.append(
                    f"suite {suite} (hash {suite_hash}): not exported: none of its {len(every)} "
                    "runs planned (every result untrained or not applicable)"
                )
            continue
        name = _file_name(suite, suite_hash, names)
        text, source = _experiment(group, by_run, statuses, base, left_out)
        count = sum(len(by_run[int(r["id"])]) for r in group)
        logs.append(
            Log(
                name,
                text,
                printable(suite),
                printable(suite_hash),
                len(group),
                count,
                bool(source),
                source,
                left_out,
            )
        )
    return logs


def idle(rows: Sequence[dict[str, Any]]) -> bool:
    """Whether a run's results (``rows``) say it did not plan: it has some, and every one is
    untrained or not applicable (``gridbench.stats.IDLE``). Such a run is no planner's runs that
    all failed, and is not exported."""
    from gridbench.stats import IDLE

    return bool(rows) and all(row["status"] in IDLE for row in rows)


def _left_out(run: dict[str, Any], rows: Sequence[dict[str, Any]]) -> str:
    """The line saying why the idle run ``run`` is not exported."""
    statuses = sorted({str(row["status"]) for row in rows})
    reasons = sorted({str(row.get("reason") or "").strip() for row in rows} - {""})
    why = f": {' '.join(reasons[0].split())}" if reasons else ""
    return (
        f"run {run['id']} ({run['planner']} {run['planner_config']} on suite {run['suite']}, "
        f"hash {run['suite_hash']}) left out: all {len(rows)} results {' or '.join(statuses)}"
        f"{why}"
    )


#: The longest log name stem (ASCII) kept whole; a longer one is shortened (``_file_name``).
MAX_STEM = 160


def _file_name(suite: str, suite_hash: str, taken: set[str]) -> str:
    """The log's file name: the suite's name and hash in safe characters, ``.log`` (``-2.log``
    and on where taken; ``suite`` before a stem that would start with ``-``, so that no log
    reads as an option); a stem over ``MAX_STEM`` characters (a long suite name) becomes a
    readable prefix, ``-`` and 12 hex digits of the whole stem's hash, so the name stays well
    within the 255 bytes a file system allows."""
    stem = re.sub(r"[^0-9A-Za-z._-]+", "_", f"{suite}-{suite_hash}").strip("._") or "suite"
    if stem.startswith("-"):  # a name with no safe character of its own: never an option
        stem = f"suite{stem}"
    if len(stem) > MAX_STEM:
        digest = hashlib.sha256(stem.encode()).hexdigest()[:12]
        stem = f"{stem[: MAX_STEM - len(digest) - 1]}-{digest}"
    name, n = f"{stem}.log", 1
    while name in taken:
        n += 1
        name = f"{stem}-{n}.log"
    taken.add(name)
    return name


def _experiment(
    group: list[dict[str, Any]],
    by_run: dict[int, list[dict[str, Any]]],
    statuses: list[str],
    base: Path | None = None,
    left_out: Sequence[str] = (),
) -> tuple[str, str]:
    """The log of one suite's runs, and where its suite came from (``Log.suite_from``)."""
    first = group[0]
    moves = str(first.get("moves") or "4")
    suite, source, how = _suite_of(group, moves, base)
    versions = _json(first.get("versions"))
    machine = _json(first.get("machine"))
    rows = [r for run in group for r in by_run[int(run["id"])]]
    started = min(float(run["started"]) for run in group)
    ends = [float(run["finished"]) for run in group if run.get("finished") is not None]
    ends += [float(r["created"]) for r in rows if r.get("created") is not None]
    counts = {len(by_run[int(run["id"])]) for run in group}

    lines = [
        f"gridbench version {_word(versions.get('gridbench', '0.0.0'))}",
        f"Experiment {_word(first['suite'])}",
    ]
    props = _experiment_properties(first, moves, suite)
    lines.append(f"{len(props)} experiment properties")
    lines += [f"{name} {kind} = {value}" for name, kind, value in props]
    lines += [
        f"Running on {_word(machine.get('node') or 'unknown')}",
        "Starting at " + time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(started)),
        "<<<|",
        *_block(_setup(group, by_run, suite, how, left_out)),
        "|>>>",
        "<<<|",
        *_block([json.dumps(machine, sort_keys=True)]),
        "|>>>",
        f"{int(first['seed'])} is the random seed",
        f"{_real(suite.budget.time_s) if suite else 'nan'} seconds per run",
        "nan MB per run",
    ]
    if len(counts) == 1:
        lines.append(f"{counts.pop()} runs per planner")
    lines += [
        f"{_real(max([started, *ends]) - started)} seconds spent to collect the data",
        "1 enum type",
        # A status from the database is one line here, without the enum's separator.
        "|".join(["status", *(_line(status).replace("|", "/") or "?" for status in statuses)]),
        f"{len(group)} planners",
    ]
    labels = _labels(group)
    for run in group:
        lines += _planner(run, labels[int(run["id"])], by_run[int(run["id"])], moves, statuses)
    return "\n".join(lines) + "\n", source


def _suite_of(
    group: Sequence[dict[str, Any]], moves: str, base: Path | None = None
) -> tuple[Suite | None, str, str]:
    """The suite the runs of ``group`` (one suite and hash) were made from, where it came from
    (``Log.suite_from``; empty where unknown) and how, for the setup text: the copy a run stored
    (``runs.suite_content``) that gives the stored hash; else, in a database from before that
    copy, the file at the stored path (a relative one in the current folder, then in the
    database's folder ``base``) where it gives the stored hash with the run's seed and moves."""
    from gridbench.suite import Suite

    first = group[0]
    wanted = (first["suite_hash"], int(first["seed"]), moves)
    damaged = ""
    for run in group:  # runs of one suite and hash: any one's stored copy describes it
        content = run.get("suite_content")
        if not isinstance(content, str) or not content:
            continue
        try:
            stored = Suite.from_content(content)
        except GridbenchError as exc:
            damaged = f"run {run['id']}'s stored copy is unusable ({exc})"
            continue
        if (stored.hash, stored.seed, stored.moves) == wanted:
            return stored, SUITE_STORED, "the copy stored with the runs"
        damaged = f"run {run['id']}'s stored copy is of hash {stored.hash}, not the run's"
    from_file, found = _suite_file(first, moves, base)
    if from_file is not None:
        how = f"read from the file at {found}; the database holds no copy of the suite"
        return from_file, SUITE_FILE, f"{how} ({damaged})" if damaged else how
    how = "not found or changed: map parameters left out"
    return None, "", f"{damaged}; file {how}" if damaged else how


def _suite_file(
    run: dict[str, Any], moves: str, base: Path | None
) -> tuple[Suite | None, Path | None]:
    """The suite in the file at ``run``'s stored path (see ``_suite_of``) and that file's
    resolved path, where it gives the run's hash; else (None, None)."""
    from gridbench.suite import load_suite

    stored = str(run["suite_path"])
    places = [stored]
    try:
        if base is not None and not Path(stored).is_absolute():
            places.append(str(base / stored))
    except ValueError:  # a NUL byte: no path
        return None, None
    for place in places:
        try:
            suite = load_suite(place).with_seed(int(run["seed"]))
            if suite.moves != moves:
                suite = suite.with_moves(moves)
            if suite.hash == run["suite_hash"]:
                return suite, Path(suite.path).resolve()
        except (GridbenchError, OSError, ValueError):
            continue
    return None, None


def _experiment_properties(
    run: dict[str, Any], moves: str, suite: Suite | None
) -> list[tuple[str, str, int | str]]:
    """``(name, SQL type, value)`` of the experiment: names are column names, so words of
    letters, digits and underscores; None values are left out (the parser needs a value)."""
    props: list[tuple[str, Any]] = [
        ("suite_hash", str(run["suite_hash"])),
        ("moves", moves),
        ("scenarios", int(run["scenarios"])),
    ]
    if suite is not None:
        if suite.maps is None:
            props += [
                ("map_generator", suite.generator),
                ("map_height", suite.height),
                ("map_width", suite.width),
            ]
            props += [(f"map_{key}", value) for key, value in sorted(suite.params.items())]
        else:
            props += [("map_source", suite.source), ("maps", suite.describe_maps())]
        props += [
            ("min_distance", suite.min_distance),
            ("max_distance", suite.max_distance),
            ("max_steps", suite.budget.max_steps),
            ("train_episodes", suite.budget.train_episodes),
        ]
    out: list[tuple[str, str, int | str]] = []
    for name, value in props:
        if value is None:
            continue
        name = re.sub(r"\W", "_", name)
        if isinstance(value, bool):
            out.append((name, "BOOLEAN", int(value)))
        elif isinstance(value, int):
            out.append((name, "INTEGER", value))
        elif isinstance(value, float):
            out.append((name, "REAL", _real(value)))
        else:
            text = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
            out.append((name, "TEXT", _line(text).replace(" = ", "=")))
    return out


def _setup(
    group: list[dict[str, Any]],
    by_run: dict[int, list[dict[str, Any]]],
    suite: Suite | None,
    how: str = "",
    left_out: Sequence[str] = (),
) -> list[str]:
    """The experiment's setup text: where the results come from, one line per run, and one per
    run left out (``left_out``)."""
    first = group[0]
    how = how or ("found" if suite is not None else "not found or changed")
    lines = [
        f"gridbench results of suite {first['suite']} (hash {first['suite_hash']}, seed "
        f"{first['seed']}, moves {first.get('moves') or '4'}, {first['scenarios']} scenarios)",
        f"suite file: {first['suite_path']} (suite: {how})",
    ]
    if suite is not None and suite.description:
        lines.append(f"description: {_line(suite.description)}")
    for run in group:
        lines.append(
            f"run {run['id']}: {run['planner']} {run['planner_config']}, identity "
            f"{run.get('planner_identity') or '{}'}, attempt {run.get('attempt') or 0}, "
            f"{len(by_run[int(run['id'])])} results, git commit {run['git_commit'] or '?'}, "
            f"versions {run['versions']}"
        )
    lines += list(left_out)
    return [printable(line) for line in lines]


def _labels(group: list[dict[str, Any]]) -> dict[int, str]:
    """Planner names, unique in the experiment: Planner Arena groups runs by name."""
    counts: dict[str, int] = {}
    for run in group:
        counts[run["planner"]] = counts.get(run["planner"], 0) + 1
    return {
        int(run["id"]): _name(run["planner"])
        + (f" (run {run['id']})" if counts[run["planner"]] > 1 else "")
        for run in group
    }


def _planner(
    run: dict[str, Any], label: str, rows: list[dict[str, Any]], moves: str, statuses: list[str]
) -> list[str]:
    """The lines of one run: name, common properties, run properties, one line per result."""
    common = [
        f"{_line(key)} = {_setting(value)}"
        for key, value in sorted(_json(run["planner_config"]).items())
    ]
    common += [f"gridbench.run = {run['id']}", f"gridbench.attempt = {run.get('attempt') or 0}"]
    identity = _json(run.get("planner_identity"))
    common += [
        f"gridbench.{_line(key)} = {_setting(value)}" for key, value in sorted(identity.items())
    ]
    for key in ("train_steps", "train_time_s", "weights_path"):
        if run.get(key) not in (None, ""):
            common.append(f"gridbench.{key} = {_setting(run[key])}")
    infos = [_json(r["info"]) for r in rows]
    extra = [p for p in INFO_PROPERTIES if any(p[2] in info for info in infos)]
    properties = [*RUN_PROPERTIES, *((name, kind) for name, kind, _ in extra)]
    lines = [label, f"{len(common)} common properties", *common]
    lines.append(f"{len(properties)} properties for each run")
    lines += [f"{name} {kind}" for name, kind in properties]
    lines.append(f"{len(rows)} runs")
    for row, info in zip(rows, infos, strict=True):
        values = [
            _real(row["time_s"]),
            "1" if row["success"] else "0",
            str(statuses.index(row["status"])),
            _real(_solution_length(row, moves)),
            _int(row["path_length"]),
            _real(row["optimal"]),
            _real(row["accuracy"]),
            _int(row["expansions"]),
            _int(row["samples"]),
            _int(row["steps"]),
            *(_real(info.get(key)) for _, _, key in extra),
        ]
        lines.append("".join(f"{value}; " for value in values))
    lines.append(".")
    return lines


def _solution_length(row: dict[str, Any], moves: str) -> float | None:
    """The path's cost under ``moves``: its steps, except under ``octile``."""
    if row["path_length"] is None:
        return None
    if moves != "octile":
        return float(row["path_length"])
    try:
        path = loads_json(row["path"]) if isinstance(row["path"], str) else row["path"]
        return path_cost(path, moves) if path else None
    except (TypeError, ValueError, IndexError, KeyError):
        return None  # a stored path that is not a list of cells: no length


def _real(value: float | None) -> str:
    """A REAL value: 17 significant digits (exact through SQLite), empty for None (NULL)."""
    if value is None:
        return ""
    number = float(value)
    return "nan" if math.isnan(number) else f"{number:.17g}"


def _int(value: int | None) -> str:
    return "" if value is None else str(int(value))


def _setting(value: object) -> str:
    return _line(value if isinstance(value, str) else json.dumps(value, sort_keys=True))


def _json(text: object) -> dict[str, Any]:
    if isinstance(text, dict):
        return text
    try:
        value = loads_json(text) if isinstance(text, str) else {}
    except ValueError:
        return {}
    return value if isinstance(value, dict) else {}


def _line(text: object) -> str:
    """``text`` on one line, without the ``"; "`` that separates a run's values: runs of
    white space (line breaks included) one space, other controls (ESC) visible escapes."""
    return printable(re.sub(r"\s+", " ", str(text))).replace("; ", ";").strip()


def _name(text: object) -> str:
    """A name on one line: its controls (newlines included) visible escapes."""
    return printable(text).replace("; ", ";")


def _word(text: object) -> str:
    """``text`` as one word: the parser keeps only the last word of a name; controls are
    visible escapes."""
    return re.sub(r"\s+", "_", printable(str(text).strip())) or "unknown"


def _block(lines: list[str]) -> list[str]:
    """Lines of a ``<<<| ... |>>>`` block: none may start with the end marker."""
    return [" " + line if line.startswith("|>>>") else line for line in lines]
