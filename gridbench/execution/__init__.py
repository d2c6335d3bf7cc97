"""The execution layer: where planners run, and where training sweeps run.

One interface, ``Executor``: ``run(job, queries, batch_size)`` yields lists of ``RawResult`` as
they arrive (completion order); ``run_jobs(work, batch_size)`` does the same for several jobs
(one per planner) and says whose results each list holds; ``size`` is how many batches run at
once, ``close()`` stops everything. Three implementations, chosen by ``make_executor``:

- ``InProcess`` (``--in-process``): in the driver, one batch at a time; no isolation;
- ``WorkerPool`` (``pool.py``, the default): isolated worker processes under hard time and
  memory limits, crashes recorded;
- ``RayPool`` (``ray_pool.py``, ``--executor ray``): Ray tasks on a local instance or a cluster,
  each isolated as the pool is (or not, with ``--in-process``).

Where planning times may come from several machines (``PAIRED``: Ray), ``run_jobs`` pairs them by
construction: each task takes a batch of *scenarios* and plans every job's queries for them, so
every planner's query for one scenario is timed on the same node (see ``ray_pool``). The local
executors plan the jobs one after another, as ``run`` would, all on this machine.

Worker-side code (building planners, timing ``plan()``) lives in ``worker.py`` and never imports
the driver. Generic tasks (one training per task in a sweep) go through ``tasks.run_tasks`` on
the same two backends. Nothing here grades or stores results: that is ``gridbench.runner``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Protocol

from gridbench.execution.pool import Limits, Work, WorkerPool, one_job_at_a_time
from gridbench.execution.worker import PlanJob, Query, RawResult, plan_batch

__all__ = [
    "EXECUTORS",
    "PAIRED",
    "Executor",
    "InProcess",
    "Limits",
    "PlanJob",
    "Query",
    "RawResult",
    "Work",
    "WorkerPool",
    "make_executor",
]

#: The names ``--executor`` takes.
EXECUTORS = ("local", "ray")
#: The executors whose ``run_jobs`` keys batches by scenario, so that every planner's query for
#: a scenario runs on one node: ``run_suite`` hands them all its planners at once.
PAIRED = frozenset({"ray"})


class Executor(Protocol):
    """Plans batches of queries somewhere and streams the raw results back."""

    size: int

    def run(
        self, job: PlanJob, queries: Sequence[Query], batch_size: int
    ) -> Iterator[list[RawResult]]: ...

    def run_jobs(self, work: Work, batch_size: int) -> Iterator[tuple[int, list[RawResult]]]: ...

    def close(self) -> None: ...


class InProcess:
    """Plans in this process, one batch at a time: no time, memory or crash isolation."""

    size = 1

    def run(
        self, job: PlanJob, queries: Sequence[Query], batch_size: int
    ) -> Iterator[list[RawResult]]:
        for i in range(0, len(queries), batch_size):
            yield plan_batch(job, queries[i : i + batch_size])

    def run_jobs(self, work: Work, batch_size: int) -> Iterator[tuple[int, list[RawResult]]]:
        return one_job_at_a_time(self.run, work, batch_size)

    def close(self) -> None:
        pass


def make_executor(
    kind: str = "local",
    workers: int | None = 1,
    limits: Limits | None = None,
    address: str | None = None,
    isolate: bool = True,
) -> Executor:
    """The executor ``--executor kind`` names, ``workers`` batches at a time."""
    if kind not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, not {kind!r}")
    if kind == "ray":
        from gridbench.execution.ray_pool import RayPool

        return RayPool(workers, limits, address=address, isolate=isolate)
    if not isolate:
        return InProcess()
    return WorkerPool(workers or 1, limits)
