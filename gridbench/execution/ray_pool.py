"""The Ray executor: the jobs of ``gridbench.execution.pool.WorkerPool``, sent to a Ray cluster.

``RayPool`` has the interface of ``WorkerPool`` (``run`` yields lists of ``RawResult`` as they
arrive, ``close``, a context manager), so ``run_suite`` drives either one and the driver alone
writes the database: resume and durability are those of the local executor.

A job is one batch of (planner, scenarios), sent as one Ray task (``plan_task``). Inside the task
the batch runs in that Ray worker's own ``WorkerPool`` of one process, kept for the life of the
Ray worker, so every query gets exactly the local executor's hard limits and failure records:
per-query time limit (``timeout``), memory limit (``memory``), a planner that segfaults or aborts
(``crash``). The planner is built there by name from the registry, so plugins installed on the
cluster's nodes work.

With ``isolate=False`` (``--executor ray --in-process``) the batch runs in the Ray worker process
itself (``worker.plan_batch``): no relay through a second process, so throughput is that of the
process pool, but no per-query limits either: a planner that crashes takes its Ray worker and so
its whole batch with it (retried once, then recorded as ``crash``), and a hung one is stopped
only by the watchdog below (its batch recorded as ``timeout``).

What Ray itself can lose is handled here, in the driver:

- a Ray worker or node that dies mid-task (``WorkerCrashedError``, ``NodeDiedError``, lost
  objects, Ray's out-of-memory killer): the whole batch is submitted once more; if that fails
  too, its queries are recorded as ``crash`` (``memory`` for Ray's OOM killer). A task returns
  its batch's results all at once, so a failed task has delivered nothing and a retried query
  is never stored twice;
- a task that outlives every limit the inner pool enforces (a stuck node): after ``WATCHDOG``
  times its worst case it is cancelled with ``ray.cancel(force=True)``, retried once, then
  recorded as ``timeout``;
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
from typing import Any

from gridbench.errors import GridbenchError
from gridbench.execution.pool import Limits, WorkerPool
from gridbench.execution.worker import PlanJob, Query, RawResult, plan_batch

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


def import_ray() -> Any:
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
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except (OSError, ValueError, OverflowError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        raise GridbenchError(
            f"cannot reach Ray at {address}: {reason} (is a cluster started there with "
            "`ray start --head`?)"
        ) from None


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
_INNER: dict[str, Any] = {}


def plan_task(job: PlanJob, queries: Sequence[Query], limits: Limits) -> list[RawResult]:
    """The body of one Ray task: plan ``queries`` under ``limits``; one RawResult per query."""
    pool = _INNER.get("pool")
    if pool is None or _INNER.get("limits") != limits:
        if pool is not None:
            pool.close()
        pool = _INNER["pool"] = WorkerPool(1, limits)
        _INNER["limits"] = limits
    results: list[Any] = []
    for raws in pool.run(job, queries, len(queries)):
        results.extend(raws)
    return results


def plan_batch_task(job: PlanJob, queries: Sequence[Query]) -> list[RawResult]:
    """The body of one Ray task without isolation: ``worker.plan_batch`` in the Ray worker."""
    return plan_batch(job, queries)


@dataclass
class _Batch:
    queries: list[Any]
    attempts: int = 0
    since: float = 0.0
    failures: list[str] = field(default_factory=list)


class RayPool:
    """Ray tasks that plan batches of queries, ``workers`` of them running at a time.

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
        self._inflight: dict[Any, _Batch] = {}

    def __enter__(self) -> RayPool:
        return self

    def __exit__(self, *exc: Any) -> None:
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
        ray = self._ray
        budget = job.budget
        todo: deque[_Batch] = deque(
            _Batch(list(queries[i : i + batch_size])) for i in range(0, len(queries), batch_size)
        )
        rest = (self.limits,) if self.isolate else ()

        def allowance(batch: _Batch) -> float:
            worst = self.limits.build_timeout_s + len(batch.queries) * self.limits.deadline_s(
                budget
            )
            return WATCHDOG * IN_FLIGHT * worst

        try:
            while todo or self._inflight:
                while todo and len(self._inflight) < IN_FLIGHT * self.size:
                    batch = todo.popleft()
                    batch.attempts += 1
                    batch.since = time.monotonic()
                    self._inflight[self._task.remote(job, batch.queries, *rest)] = batch
                ready, _ = ray.wait(list(self._inflight), num_returns=1, timeout=POLL_S)
                arrived: list[Any] = []
                for ref in ready:
                    batch = self._inflight.pop(ref)
                    try:
                        arrived.extend(ray.get(ref))
                    except ray.exceptions.RayTaskError as exc:
                        arrived.extend(self._failed(batch, "error", _task_error(exc), retry=False))
                    except ray.exceptions.OutOfMemoryError as exc:
                        arrived.extend(self._failed(batch, "memory", ray_error(exc), todo=todo))
                    except ray.exceptions.RayError as exc:
                        arrived.extend(self._failed(batch, "crash", ray_error(exc), todo=todo))
                now = time.monotonic()
                for ref, batch in list(self._inflight.items()):
                    if now - batch.since > allowance(batch):
                        ray.cancel(ref, force=True)
                        del self._inflight[ref]
                        reason = f"the Ray task did not finish within {allowance(batch):.0f} s"
                        arrived.extend(self._failed(batch, "timeout", reason, todo=todo))
                if arrived:
                    yield arrived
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
    ) -> list[Any]:
        """Requeue ``batch`` if it may be retried (returns nothing), else its failed results."""
        batch.failures.append(reason)
        if retry and todo is not None and batch.attempts <= RETRIES:
            todo.appendleft(batch)
            return []
        if len(batch.failures) > 1:
            reason = f"{reason} (attempt {len(batch.failures)}; first: {batch.failures[0]})"
        return [
            RawResult(q.index, q.scenario_id, status=status, reason=reason[:500])
            for q in batch.queries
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
