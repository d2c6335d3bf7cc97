"""The process pool: isolated worker processes; planners run there, never in the driver.

Each worker is a separate process that builds planners by name from the registry and plans the
queries it is sent, streaming one result back per query. The driver (``WorkerPool``) enforces
what a planner cannot be trusted to respect:

- a hard per-query time limit (the suite's budget plus a grace): a worker that has not answered
  by then is killed and replaced, and the query is recorded as ``timeout``;
- a memory limit per worker (resident set size, polled): over it, the worker is killed and the
  query recorded as ``memory``; a ``MemoryError`` inside ``plan()`` is recorded the same way;
- a worker that dies (segfault, ``os.abort``, killed by the OS) is replaced and the query it was
  running recorded as ``crash`` with the signal or exit code;
- a worker plans for one planner (a family's members count as one, ``_owner``): what planner
  code did to its process (resource limits, a replaced clock, threads it left running) is never
  charged to the next planner, which gets new workers; and each worker is a process group of
  its own, so whatever planner code forked or started there ends with it.

A result the time or memory limit stopped records which limit did, with its value (``info``
key ``LIMIT_KEY``): those limits are settings of the run, not of the benchmark, and a rerun under
other values plans such queries again (see ``gridbench.runner``).

Each result carries its worker's node record (``worker.node_record``: host, CPU, a calibration
figure measured once per worker before its first query); the failures the driver records carry
this machine's, without a calibration.

The rest of a batch a dead worker held goes back to the queue, so nothing is lost or run twice.
Workers come from a ``forkserver`` whose server has imported gridbench once, so replacing one
is cheap and no worker inherits the driver's threads. Workers die with the driver, however it
ends (``kill -9`` included): on Linux the kernel kills the forkserver when the driver dies and
each worker when the forkserver dies (``PR_SET_PDEATHSIG``, see ``forkserver_init``); elsewhere
a thread in each worker watches the driver. A worker whose driver is gone ends without a
traceback.
"""

from __future__ import annotations

import codecs
import ctypes
import functools
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess

import gridbench.execution.worker as worker_side
from gridbench.api import Budget
from gridbench.execution.worker import (
    MAPS,
    PlanJob,
    Query,
    RawResult,
    build_planner,
    failed_batch,
    first_line,
    hardware,
    node_record,
    plan_prepared,
)
from gridbench.safe_text import printable_lines

#: Seconds a worker may take to import and build a planner before its first query.
BUILD_TIMEOUT_S = 300.0
#: How often the driver checks deadlines and memory while waiting for results.
POLL_S = 0.02

_READY = "ready"
#: A worker's messages around a ``prepare()``, whose time limit is the suite's
#: ``budget.prepare_s`` plus the grace.
_PREPARING = "preparing"
_PREPARED = "prepared"
#: The key of a result's ``info`` that names the limit that stopped it, with its value.
LIMIT_KEY = "stopped_by_limit"


@dataclass
class Limits:
    """What the pool enforces per query and per worker."""

    grace_s: float = 1.0
    memory_mb: float | None = 4096.0
    build_timeout_s: float = BUILD_TIMEOUT_S

    def deadline_s(self, budget: Budget) -> float:
        return budget.time_s + self.grace_s

    def applied(self) -> dict[str, float | None]:
        """The limits by the names ``WorkerPool`` records with a result they stopped."""
        return {
            "grace_s": self.grace_s,
            "memory_mb": self.memory_mb or None,
            "build_timeout_s": self.build_timeout_s,
        }


def _context() -> mp.context.ForkServerContext:
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(
        ["gridbench.execution.forkserver_init", "gridbench.execution.worker"]
    )
    return ctx


#: Linux prctl option: the signal this process gets when its parent dies.
_PR_SET_PDEATHSIG = 1
#: How often a worker without prctl checks that the driver is alive.
_PARENT_POLL_S = 0.5


def die_with_parent() -> bool:
    """Ask Linux to SIGKILL this process when its parent dies (``PR_SET_PDEATHSIG``); ends it
    at once if the parent is already gone. False where the system has no such request."""
    if not sys.platform.startswith("linux"):
        return False
    parent = os.getppid()
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
        armed = prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False
    if armed and os.getppid() != parent:  # the parent died before the request was made
        os._exit(1)
    return armed


def _die_with_driver(driver: int) -> None:
    """End this worker when the driver (pid ``driver``) ends. On Linux the kernel sends
    SIGKILL when the forkserver, the worker's parent, dies, and the forkserver dies with the
    driver (``forkserver_init``), so a planner busy in ``plan()``, even in compiled code, stops
    too; elsewhere a thread checks every ``_PARENT_POLL_S`` that the driver is alive."""
    if die_with_parent():
        return

    def watch() -> None:
        while True:
            time.sleep(_PARENT_POLL_S)
            try:
                os.kill(driver, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # alive (as another user's pid, after reuse: rare)
                continue

    threading.Thread(target=watch, name="gridbench-driver-watch", daemon=True).start()


#: Bytes a worker's output relay reads at a time.
_RELAY_BYTES = 65536


def _relay(read_end: int, target: int) -> None:
    """Copy what arrives on ``read_end`` to ``target`` escaped (``safe_text.printable``, line
    by line: newlines kept, every other control character shown as ``\\x1b`` and the like)
    until the pipe closes or ``target`` refuses it."""
    decoder = codecs.getincrementaldecoder("utf-8")("replace")
    while True:
        try:
            chunk = os.read(read_end, _RELAY_BYTES)
        except OSError:
            return
        text = decoder.decode(chunk, final=not chunk)
        data = printable_lines(text).encode("utf-8")
        try:
            while data:
                data = data[os.write(target, data) :]
        except OSError:  # the terminal or pipe it went to is gone: drop the rest
            pass
        if not chunk:
            os.close(read_end)
            return


def _escape_output() -> Callable[[], None]:
    """Route this worker's file descriptors 1 and 2 (what ``plan()``, its libraries and its
    child processes print) through pipes whose contents reach the driver's stdout and stderr
    escaped (:func:`_relay`), so that no planner writes terminal escapes to the terminal.
    Returns what puts them back, once everything written so far is passed on."""
    relays: list[tuple[int, int, threading.Thread]] = []
    for fd in (1, 2):
        try:
            original = os.dup(fd)
        except OSError:  # closed: nothing to protect
            continue
        read_end, write_end = os.pipe()
        os.dup2(write_end, fd)
        os.close(write_end)
        thread = threading.Thread(
            target=_relay, args=(read_end, original), name=f"gridbench-relay-{fd}", daemon=True
        )
        thread.start()
        relays.append((fd, original, thread))

    def restore() -> None:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError, AttributeError):
                pass
        for fd, original, thread in relays:
            os.dup2(original, fd)  # closes this end of the pipe: the relay sees its end
            thread.join(timeout=1.0)  # a child process may hold the pipe open: not for long
            os.close(original)

    return restore


def _worker_main(conn: Connection, driver: int) -> None:
    """A worker's loop: receive (job, queries), stream one result per query. A driver that is
    gone ends the worker (``_die_with_driver``), quietly, without a traceback. What planner
    code prints reaches the driver's terminal escaped (:func:`_escape_output`); a
    ``KeyboardInterrupt`` or ``SystemExit`` it raises is its query's ``error``
    (``worker.ISOLATED``)."""
    _die_with_driver(driver)
    # Its own process group, so that the driver ends whatever planner code started here with
    # it (``WorkerPool._retire``): a forked child would otherwise outlive the run, holding the
    # driver's stdout open.
    try:
        os.setpgid(0, 0)
    except OSError:
        pass
    # The driver decides how a run stops; Ctrl-C in the terminal must not kill a worker
    # halfway through sending a result.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    worker_side.ISOLATED = True
    restore = _escape_output()
    try:
        _serve(conn)
    except (EOFError, OSError):  # BrokenPipeError, ConnectionResetError: the driver is gone
        return
    finally:
        restore()


def _serve(conn: Connection) -> None:
    while True:
        msg = conn.recv()
        if msg is None:
            return
        job, queries = msg
        try:
            planner = build_planner(job)
        except BaseException as exc:  # noqa: BLE001 - a planner that cannot be built fails its queries
            conn.send(_READY)
            for raw in failed_batch(queries, exc):
                conn.send(raw)
            continue
        node = node_record()  # measured once per worker, before its first timed query
        conn.send(_READY)
        for q in queries:
            if MAPS.needs(planner, q):
                # The driver holds prepare() to the suite's budget.prepare_s, not the query's.
                conn.send(_PREPARING)
                MAPS.prepare(planner, q, job.moves, job.budget)
                conn.send(_PREPARED)
            try:
                raw = plan_prepared(planner, job, q, node)
            except BaseException as exc:  # noqa: BLE001 - planner code the worker did not contain
                reason = f"the planner failed: {first_line(exc)}"
                raw = RawResult(q.index, q.scenario_id, status="error", reason=reason, node=node)
            conn.send(raw)


@dataclass
class _Worker:
    process: BaseProcess
    conn: Connection
    batch: deque[Query] = field(default_factory=deque)
    job: tuple | None = None
    ready: bool = False
    #: Inside ``prepare()`` (between ``_PREPARING`` and ``_PREPARED``).
    preparing: bool = False
    since: float = 0.0
    #: Whose planner code this process has run (:func:`_owner`): it plans for no one else.
    owner: str | None = None

    @property
    def busy(self) -> bool:
        return bool(self.batch)


def _end_group(pid: int | None) -> None:
    """SIGKILL what is left of the process group of the worker that was ``pid``
    (``_worker_main`` made it one): the processes planner code forked or started there.

    Only processes of this session are killed (Linux: read from ``/proc``), never a group of
    another: the worker is gone, and its pid may be another process's by now."""
    if pid is None or not os.path.isdir("/proc/self"):
        return
    session = os.getsid(0)
    for _ in range(2):  # one more pass for what forked while the first was under way
        left = [p for p, group, sid in _processes() if group == pid and sid == session]
        for p in left:
            try:
                os.kill(p, signal.SIGKILL)
            except OSError:  # gone meanwhile
                pass
        if not left:
            return


def _processes() -> Iterator[tuple[int, int, int]]:
    """``(pid, process group, session)`` of each process ``/proc`` shows."""
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat", encoding="ascii", errors="replace") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            yield int(entry.name), int(fields[2]), int(fields[3])
        except (OSError, ValueError, IndexError):  # gone, or unreadable
            continue


def _rss_mb(pid: int | None) -> float:
    try:
        with open(f"/proc/{pid}/statm", encoding="ascii") as fh:
            pages = int(fh.read().split()[1])
    except (OSError, ValueError, IndexError):
        return 0.0
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _death(process: BaseProcess) -> str:
    process.join(timeout=1.0)
    code = process.exitcode
    if code is None:
        return "the worker stopped answering"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        hint = " (possibly out of memory)" if -code == signal.SIGKILL else ""
        return f"the worker died from {name}{hint}"
    return f"the worker exited with code {code}"


def _owner(planner: str) -> str:
    """Whose code a planner is, as far as sharing a worker goes: a family's members
    (``ompl:RRT``, ``ompl:PRM``) are one, every other planner is its own. A worker keeps what
    planner code did to its process (resource limits, a replaced clock, threads still running,
    patched modules), so it plans for one owner only and the next planner gets new workers."""
    return planner.split(":", 1)[0]


#: Several planners' parts of a run: (job, its queries) each (``Executor.run_jobs``).
Work = Sequence[tuple[PlanJob, Sequence[Query]]]


def one_job_at_a_time(
    run: Callable[[PlanJob, Sequence[Query], int], Iterator[list[RawResult]]],
    work: Work,
    batch_size: int,
) -> Iterator[tuple[int, list[RawResult]]]:
    """``run`` on each job of ``work`` in turn: ``(job index, results)`` as they arrive. How the
    local executors plan several jobs: every query on this machine, so there is nothing to
    pair."""
    for k, (job, queries) in enumerate(work):
        for raws in run(job, queries, batch_size):
            yield k, raws


class WorkerPool:
    """``workers`` isolated processes that plan batches of queries under hard limits."""

    def __init__(self, workers: int, limits: Limits | None = None) -> None:
        self.size = max(1, int(workers))
        self.limits = limits or Limits()
        self._ctx = _context()
        self._workers: list[_Worker] = []

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(target=_worker_main, args=(child, os.getpid()), daemon=True)
        process.start()
        child.close()
        worker = _Worker(process, parent)
        self._workers.append(worker)
        return worker

    def _retire(self, worker: _Worker, kill: bool) -> None:
        if kill and worker.process.is_alive():
            worker.process.kill()
        worker.process.join(timeout=5.0)
        worker.conn.close()
        self._workers.remove(worker)
        _end_group(worker.process.pid)

    def _dismiss(self, workers: list[_Worker]) -> None:
        """Ask ``workers`` to end, wait a little, then end them and what they started."""
        for worker in workers:
            try:
                worker.conn.send(None)
            except (OSError, BrokenPipeError):
                pass
        deadline = time.monotonic() + 2.0
        for worker in workers:
            worker.process.join(timeout=max(0.0, deadline - time.monotonic()))
            self._retire(worker, kill=True)

    def close(self) -> None:
        self._dismiss(list(self._workers))

    def run_jobs(self, work: Work, batch_size: int) -> Iterator[tuple[int, list[RawResult]]]:
        """Plan several jobs one after another (:func:`one_job_at_a_time`)."""
        return one_job_at_a_time(self.run, work, batch_size)

    def run(
        self, job: PlanJob, queries: Sequence[Query], batch_size: int
    ) -> Iterator[list[RawResult]]:
        """Plan every query; yields lists of RawResult as they arrive (completion order)."""
        budget = job.budget
        todo: deque[list[Query]] = deque(
            list(queries[i : i + batch_size]) for i in range(0, len(queries), batch_size)
        )
        owner = _owner(job.planner)
        self._dismiss([w for w in self._workers if w.owner not in (None, owner)])
        while len(self._workers) < self.size:
            self._spawn()
        deadline_s = self.limits.deadline_s(budget)
        outstanding = len(queries)
        while outstanding:
            for worker in list(self._workers):
                if not worker.busy and todo:
                    batch = todo.popleft()
                    worker.batch = deque(batch)
                    worker.ready = False
                    worker.preparing = False
                    worker.since = time.monotonic()
                    worker.owner = owner
                    try:
                        worker.conn.send((job, batch))
                    except (OSError, BrokenPipeError):
                        todo.appendleft(batch)
                        worker.batch.clear()
                        self._retire(worker, kill=True)
                        self._spawn()
            busy = [w for w in self._workers if w.busy]
            ready_conns = wait([w.conn for w in busy], timeout=POLL_S) if busy else []
            arrived: list[RawResult] = []
            for worker in busy:
                if worker.conn in ready_conns:
                    try:
                        while worker.conn.poll():
                            msg = worker.conn.recv()
                            worker.since = time.monotonic()
                            if msg == _READY:
                                worker.ready = True
                                continue
                            if msg in (_PREPARING, _PREPARED):
                                worker.preparing = msg == _PREPARING
                                continue
                            worker.batch.popleft()
                            arrived.append(msg)
                    except (EOFError, OSError):
                        arrived.extend(self._fail(worker, todo, "crash", _death(worker.process)))
                        continue
                if not worker.busy:
                    continue
                elapsed = time.monotonic() - worker.since
                preparing = worker.ready and worker.preparing
                if not worker.ready:
                    limit = self.limits.build_timeout_s
                elif preparing:
                    limit = budget.prepare_s + self.limits.grace_s
                else:
                    limit = deadline_s
                # A failed prepare() fails every query of its map, not only the one waiting.
                during = " in prepare()" if preparing else ""
                fail = functools.partial(self._fail, worker, todo, whole_map=preparing)
                if not worker.process.is_alive() and not worker.conn.poll():
                    arrived.extend(fail("crash", f"{_death(worker.process)}{during}"))
                elif self.limits.memory_mb and _rss_mb(worker.process.pid) > self.limits.memory_mb:
                    reason = (
                        f"the worker exceeded {self.limits.memory_mb:.0f} MB{during} and was killed"
                    )
                    cause = {"memory_mb": self.limits.memory_mb}
                    arrived.extend(fail("memory", reason, elapsed, kill=True, limit=cause))
                elif elapsed > limit:
                    what = (
                        "prepare()"
                        if preparing
                        else "plan()"
                        if worker.ready
                        else "building the planner"
                    )
                    reason = f"{what} did not return within {limit:.1f} s; the worker was killed"
                    cause = (
                        {"grace_s": self.limits.grace_s}
                        if worker.ready
                        else {"build_timeout_s": self.limits.build_timeout_s}
                    )
                    arrived.extend(fail("timeout", reason, elapsed, kill=True, limit=cause))
            if arrived:
                outstanding -= len(arrived)
                yield arrived

    def _fail(
        self,
        worker: _Worker,
        todo: deque[list[Query]],
        status: str,
        reason: str,
        elapsed: float | None = None,
        kill: bool = False,
        limit: dict[str, float] | None = None,
        whole_map: bool = False,
    ) -> list[RawResult]:
        """Record the query ``worker`` was running as failed, requeue the rest, replace it.
        ``limit`` names the limit that stopped it, with its value (``{"memory_mb": 1.0}``):
        kept in the result's ``info`` under ``LIMIT_KEY``, so that a rerun under another
        value of that limit plans the query again (``gridbench.runner``). ``whole_map``: it
        failed in its map's ``prepare()``, so every query of that map still to plan fails with
        it (the first carries the failed preparation's record)."""
        query = worker.batch.popleft()
        failed = [query]
        if worker.batch and not worker.ready:
            # It died while building the planner: the rest of the batch would fail the same way.
            failed += list(worker.batch)
            worker.batch.clear()
        if whole_map:
            same = query.map_id or query.scenario_id
            for queue in (worker.batch, *todo):
                failed += [q for q in queue if (q.map_id or q.scenario_id) == same]
                kept = [q for q in queue if (q.map_id or q.scenario_id) != same]
                queue.clear()
                queue.extend(kept)
            while [] in todo:
                todo.remove([])
        if worker.batch:
            todo.appendleft(list(worker.batch))
        worker.batch.clear()
        self._retire(worker, kill=kill or worker.process.is_alive())
        self._spawn()
        info = {LIMIT_KEY: limit} if limit else {}
        node = hardware()  # the worker's machine: this one (its calibration died with it)
        out = [
            RawResult(
                q.index,
                q.scenario_id,
                time_s=None if whole_map else elapsed,
                status=status,
                reason=reason,
                info=info,
                node=node,
            )
            for q in failed
        ]
        if whole_map:
            out[0].prepared = {
                "map_id": query.map_id or query.scenario_id,
                "prepare_s": elapsed,
                "index_bytes": None,
                "peak_bytes": None,
                "status": status,
                "reason": reason,
            }
        return out
