"""The Ray executor: the jobs of ``gridbench.execution.pool.WorkerPool``, sent to a Ray cluster.

``RayPool`` has the interface of ``WorkerPool`` (``run`` yields lists of ``RawResult`` as they
arrive, ``close``, a context manager), so ``run_suite`` drives either one and the driver alone
writes the database: resume and durability are those of the local executor.

A task (``plan_task``) is one batch of *scenarios* with every planner's queries for them
(``run_jobs``: batches keyed by scenario, not by planner): the task plans them planner after
planner in one Ray worker, so every planner's query for a scenario is timed on the same node
and the leaderboard's paired time comparisons compare planners, never nodes. (A resumed run plans
only what is missing: a scenario whose other planners were stored before may then be timed on
another node, which the leaderboard sees in the results' node records and leaves out of its
time comparisons.) ``run`` is ``run_jobs`` of one job. Inside the task the batch runs in that Ray
worker's own ``WorkerPool`` of one process, kept for the life of the Ray worker, so every query
gets exactly the local executor's hard limits and failure records: per-query time limit
(``timeout``), memory limit (``memory``), a planner that segfaults or aborts (``crash``). The
planners are built there by name from the registry, so plugins installed on the cluster's nodes
work.

With ``isolate=False`` (``--executor ray --in-process``) the batch runs in the Ray worker process
itself (``worker.plan_batch``): no relay through a second process, so throughput is that of the
process pool, but no per-query limits either: a planner that crashes takes its Ray worker and so
its whole batch with it (retried once, then recorded as ``crash``), and a hung one is stopped
only by the watchdog below (its batch recorded as ``timeout``).

What Ray itself can lose is handled here, in the driver:

- a Ray worker or node that dies mid-task (``WorkerCrashedError``, ``NodeDiedError``, lost
  objects, Ray's out-of-memory killer): the whole batch is submitted once more (every planner's
  part of it, so they stay together on one node); if that fails too, each planner's part is
  submitted once more on its own (so that a planner that kills its Ray worker loses only its own
  queries), and a part that fails again has its queries recorded as ``crash`` (``memory`` for
  Ray's OOM killer). A task returns its batch's results all at once, so a failed task has
  delivered nothing and a retried query is never stored twice;
- a task that outlives every limit the inner pool enforces (a stuck node): after ``WATCHDOG``
  times its worst case it is cancelled with ``ray.cancel(force=True)``, retried as a dead
  task is, then recorded as ``timeout``;
- an exception in the task itself (say gridbench cannot be imported on a node): its queries are
  recorded as ``error`` with the message, without retrying what would fail the same way.

Without an address a local Ray instance starts with the pool and stops with it
(``address="local"``: never an instance someone else started on this machine).
"""

from __future__ import annotations

import logging
import os
import time
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING

from gridbench.errors import GridbenchError
from gridbench.execution.pool import Limits, Work, WorkerPool
from gridbench.execution.worker import PlanJob, Query, RawResult, plan_batch

if TYPE_CHECKING:
    from ray import ObjectRef

#: How to get Ray, said wherever it is missing.
INSTALL_HINT = "pip install 'gridbench[ray]'"
#: A task may take this many times its worst case (build + every query at its hard limit)
#: before the driver cancels it: the inner pool's limits normally stop it long before.
WATCHDOG = 2.0
#: Failed attempts of a batch before its queries are recorded as failures (1 = one retry).
RETRIES = 1
#: Seconds between the driver's checks of its watchdog while waiting for results.
POLL_S = 0.5
#: Tasks in flight per worker slot: one running, the rest queued, so a slot never idles between
#: tasks (measured: 2 a slot costs isolated runs ~30% of their throughput on 2 cores, 4 nothing).
IN_FLIGHT = 4


def import_ray() -> ModuleType:
    """``ray``, or a one-line error that says how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise GridbenchError(
            f"--executor ray needs Ray ({exc}); install it with: {INSTALL_HINT}"
        ) from None
    return ray


#: Seconds to wait for a cluster's address to accept a connection before giving up on it.
CONNECT_TIMEOUT_S = 3.0


def check_address(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """``GridbenchError`` (one line) unless ``host:port`` (or ``ray://host:port``) accepts a TCP
    connection within ``timeout_s``: Ray itself retries an address that does not answer for
    minutes. ``auto`` and addresses without a port are left to Ray."""
    import socket

    where = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = where.rpartition(":")
    if not sep or not host or not port.isdigit():
        return
    host = host.strip("[]")  # [::1]:6379
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s) as conn:
            answer = b""
            if not os.environ.get("RAY_USE_TLS"):
                # Ray's GCS and client server speak gRPC, i.e. HTTP/2: a server answers the
                # connection preface with a SETTINGS frame (type 4). Something else listening
                # there (a proxy, another service) does not, and Ray would retry it for minutes.
                conn.settimeout(timeout_s)
                conn.sendall(_HTTP2_PREFACE)
                while len(answer) < 9:
                    chunk = conn.recv(9 - len(answer))
                    if not chunk:
                        break
                    answer += chunk
    except TimeoutError:
        answer = b""
    except (OSError, ValueError, OverflowError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        raise GridbenchError(
            f"cannot reach Ray at {address}: {reason} (is a cluster started there with "
            "`ray start --head`?)"
        ) from None
    if not os.environ.get("RAY_USE_TLS") and (len(answer) < 9 or answer[3] != 0x04):
        raise GridbenchError(
            f"{address} accepts connections but does not answer as a Ray cluster (no gRPC "
            f"reply within {timeout_s:g} s); is that the head node's address and port?"
        )


#: The HTTP/2 client connection preface and an empty SETTINGS frame (RFC 9113, 3.4 and 6.5).
_HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def start_ray(address: str | None, cpus: int | None = None) -> bool:
    """Connect to the cluster at ``address`` (which must answer within ``CONNECT_TIMEOUT_S``:
    ``check_address``), or start a local instance of ``cpus`` CPUs (default: all); quietly.
    True if this call started it (the caller then shuts it down); False if Ray was already
    initialised in this process."""
    ray = import_ray()
    if ray.is_initialized():
        return False
    if address:
        check_address(address)
    quiet = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.ERROR}
    try:
        if address:
            ray.init(address=address, **quiet)
        else:
            ray.init(address="local", num_cpus=cpus or os.cpu_count() or 1, **quiet)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        where = f"at {address}" if address else "locally"
        raise GridbenchError(f"cannot start Ray {where}: {exc}") from None
    return True


# In a Ray worker process: its one isolated planner process, reused by every task it runs.
@dataclass
class _Inner:
    pool: WorkerPool | None = None
    limits: Limits | None = None


_INNER = _Inner()

#: What a task plans: per job, the job and its queries for the task's scenarios.
Parts = Sequence[tuple[PlanJob, Sequence[Query]]]


def plan_task(parts: Parts, limits: Limits) -> list[list[RawResult]]:
    """The body of one Ray task: plan each part's queries under ``limits``, one part (planner)
    after another in this Ray worker's isolated process; one list of RawResult per part."""
    pool = _INNER.pool
    if pool is None or _INNER.limits != limits:
        if pool is not None:
            pool.close()
        pool = _INNER.pool = WorkerPool(1, limits)
        _INNER.limits = limits
    out = []
    for job, queries in parts:
        results: list[RawResult] = []
        for raws in pool.run(job, queries, len(queries)):
            results.extend(raws)
        out.append(results)
    return out


def plan_batch_task(parts: Parts) -> list[list[RawResult]]:
    """The body of one Ray task without isolation: ``worker.plan_batch`` of each part in the
    Ray worker."""
    return [plan_batch(job, queries) for job, queries in parts]


@dataclass
class _Batch:
    """One task's work: ``(job index, queries)`` per job, all for the same scenarios."""

    parts: list[tuple[int, list[Query]]]
    attempts: int = 0
    since: float = 0.0
    failures: list[str] = field(default_factory=list)


def scenario_batches(work: Work, batch_size: int) -> list[_Batch]:
    """``work`` cut into batches of whole scenarios (every job's query for a scenario in the
    same batch), each of about ``batch_size`` queries (at least one scenario), map by map (a
    map's scenarios together, so a Ray worker prepares each map once: the runner's order), in
    scenario order within a map."""
    by_scenario: dict[int, list[tuple[int, Query]]] = {}
    map_order: dict[str, int] = {}
    for k, (_, job_queries) in enumerate(work):
        for q in job_queries:
            by_scenario.setdefault(q.index, []).append((k, q))
    for index in sorted(by_scenario):
        map_order.setdefault(by_scenario[index][0][1].map_id, index)

    def order(item: tuple[int, list[tuple[int, Query]]]) -> tuple[int, int]:
        return map_order[item[1][0][1].map_id], item[0]

    batches: list[_Batch] = []
    current: dict[int, list[Query]] = {}
    size = 0
    for _, queries in sorted(by_scenario.items(), key=order):
        if current and size + len(queries) > batch_size:
            batches.append(_Batch(sorted(current.items())))
            current, size = {}, 0
        for k, q in queries:
            current.setdefault(k, []).append(q)
        size += len(queries)
    if current:
        batches.append(_Batch(sorted(current.items())))
    return batches


class RayPool:
    """Ray tasks that plan batches of scenarios (every job's queries for them: ``run_jobs``),
    ``workers`` of them running at a time.

    ``address`` is a running cluster's (``ray start --head`` prints it; ``"auto"`` finds one
    started on this machine); without it a local instance with ``workers`` CPUs (default: all)
    starts here and stops on ``close``. ``workers`` defaults to the cluster's CPUs. Without
    ``isolate``, planners run in the Ray worker processes themselves (see the module docstring).
    """

    def __init__(
        self,
        workers: int | None = None,
        limits: Limits | None = None,
        address: str | None = None,
        isolate: bool = True,
    ) -> None:
        ray = self._ray = import_ray()
        self.limits = limits or Limits()
        self._owns_ray = start_ray(address, max(1, int(workers)) if workers else None)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.size = max(1, int(workers)) if workers else max(1, cpus)
        self.isolate = isolate
        self._task = ray.remote(num_cpus=1, max_retries=0)(
            plan_task if isolate else plan_batch_task
        )
        self._inflight: dict[ObjectRef[list[list[RawResult]]], _Batch] = {}

    def __enter__(self) -> RayPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._cancel_all()
        if self._owns_ray and self._ray.is_initialized():
            self._ray.shutdown()
        self._owns_ray = False

    def _cancel_all(self) -> None:
        for ref in list(self._inflight):
            try:
                self._ray.cancel(ref, force=True)
            except Exception:  # already finished, or the cluster is gone: nothing to stop
                pass
        self._inflight.clear()

    def run(
        self, job: PlanJob, queries: Sequence[Query], batch_size: int
    ) -> Iterator[list[RawResult]]:
        """Plan every query; yields lists of RawResult as tasks finish (completion order)."""
        for _, raws in self.run_jobs([(job, queries)], batch_size):
            yield raws

    def run_jobs(self, work: Work, batch_size: int) -> Iterator[tuple[int, list[RawResult]]]:
        """Plan every job's queries in tasks of whole scenarios (:func:`scenario_batches`, about
        ``batch_size`` queries each), so that every job's query for one scenario is timed on
        the same node; yields ``(job index, results)`` as tasks finish (completion order)."""
        ray = self._ray
        jobs = [job for job, _ in work]
        todo: deque[_Batch] = deque(scenario_batches(work, batch_size))
        rest = (self.limits,) if self.isolate else ()

        def allowance(batch: _Batch) -> float:
            worst = sum(
                self.limits.build_timeout_s
                + len(queries) * self.limits.deadline_s(jobs[k].budget)
                + len({q.map_id for q in queries})
                * (jobs[k].budget.prepare_s + self.limits.grace_s)
                for k, queries in batch.parts
            )
            return WATCHDOG * IN_FLIGHT * worst

        try:
            while todo or self._inflight:
                while todo and len(self._inflight) < IN_FLIGHT * self.size:
                    batch = todo.popleft()
                    batch.attempts += 1
                    batch.since = time.monotonic()
                    parts = [(jobs[k], queries) for k, queries in batch.parts]
                    self._inflight[self._task.remote(parts, *rest)] = batch
                ready, _ = ray.wait(list(self._inflight), num_returns=1, timeout=POLL_S)
                arrived: list[tuple[int, list[RawResult]]] = []
                for ref in ready:
                    batch = self._inflight.pop(ref)
                    try:
                        results = ray.get(ref)
                        jobs_of = [k for k, _ in batch.parts]
                        arrived += list(zip(jobs_of, results, strict=True))
                    except ray.exceptions.RayTaskError as exc:
                        arrived += self._failed(batch, "error", _task_error(exc), retry=False)
                    except ray.exceptions.OutOfMemoryError as exc:
                        arrived += self._failed(batch, "memory", ray_error(exc), todo=todo)
                    except ray.exceptions.RayError as exc:
                        arrived += self._failed(batch, "crash", ray_error(exc), todo=todo)
                now = time.monotonic()
                for ref, batch in list(self._inflight.items()):
                    if now - batch.since > allowance(batch):
                        ray.cancel(ref, force=True)
                        del self._inflight[ref]
                        reason = f"the Ray task did not finish within {allowance(batch):.0f} s"
                        arrived += self._failed(batch, "timeout", reason, todo=todo)
                yield from arrived
        finally:
            # Stopped early (Ctrl-C, an error in the driver): nothing may keep running.
            self._cancel_all()

    def _failed(
        self,
        batch: _Batch,
        status: str,
        reason: str,
        todo: deque[_Batch] | None = None,
        retry: bool = True,
    ) -> list[tuple[int, list[RawResult]]]:
        """Requeue ``batch`` if it may be retried (returns nothing), else its failed results,
        per job. A batch of several jobs that failed on every attempt is split instead, each
        job's part planned once more alone: a planner that takes its Ray worker down then loses
        only its own queries, not the other planners' of the same scenarios."""
        batch.failures.append(reason)
        if retry and todo is not None and batch.attempts <= RETRIES:
            todo.appendleft(batch)
            return []
        if retry and todo is not None and len(batch.parts) > 1:
            for part in reversed(batch.parts):
                todo.appendleft(_Batch([part], attempts=RETRIES, failures=list(batch.failures)))
            return []
        if len(batch.failures) > 1:
            reason = f"{reason} (attempt {len(batch.failures)}; first: {batch.failures[0]})"
        return [
            (k, [RawResult(q.index, q.scenario_id, status=status, reason=reason[:500]) for q in qs])
            for k, qs in batch.parts
        ]


def ray_error(exc: BaseException) -> str:
    """One line for a Ray system error: its class and the first line that says something."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return f"Ray: {type(exc).__name__}: {lines[0] if lines else ''}"[:300]


def _task_error(exc: BaseException) -> str:
    """One line for an exception raised inside a task: the original exception, not Ray's."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, BaseException):
        text = str(cause).splitlines()
        return f"in the Ray task: {type(cause).__name__}: {text[0] if text else ''}"[:300]
    return ray_error(exc)
