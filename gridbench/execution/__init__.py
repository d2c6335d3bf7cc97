"""The execution layer: where planners run, and where training sweeps run.

One interface, ``Executor``: ``run(job, queries, batch_size)`` yields lists of ``RawResult`` as
they arrive (completion order), ``size`` is how many batches run at once, ``close()`` stops
everything. Three implementations, chosen by ``make_executor``:

- ``InProcess`` (``--in-process``): in the driver, one batch at a time; no isolation;
- ``WorkerPool`` (``pool.py``, the default): isolated worker processes under hard time and
  memory limits, crashes recorded;
- ``RayPool`` (``ray_pool.py``, ``--executor ray``): Ray tasks on a local instance or a cluster,
  each isolated as the pool is (or not, with ``--in-process``).

Worker-side code (building planners, timing ``plan()``) lives in ``worker.py`` and never imports
the driver. Generic tasks (one training per task in a sweep) go through ``tasks.run_tasks`` on
the same two backends. Nothing here grades or stores results: that is ``gridbench.runner``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Protocol

from gridbench.execution.pool import Limits, WorkerPool
from gridbench.execution.worker import PlanJob, Query, RawResult, plan_batch

__all__ = [
    "EXECUTORS",
    "Executor",
    "InProcess",
    "Limits",
    "PlanJob",
    "Query",
    "RawResult",
    "WorkerPool",
    "make_executor",
]

#: The names ``--executor`` takes.
EXECUTORS = ("local", "ray")


class Executor(Protocol):
    """Plans batches of queries somewhere and streams the raw results back."""

    size: int

    def run(
        self, job: PlanJob, queries: Sequence[Query], batch_size: int
    ) -> Iterator[list[RawResult]]: ...

    def close(self) -> None: ...


class InProcess:
    """Plans in this process, one batch at a time: no time, memory or crash isolation."""

    size = 1

    def run(
        self, job: PlanJob, queries: Sequence[Query], batch_size: int
    ) -> Iterator[list[RawResult]]:
        for i in range(0, len(queries), batch_size):
            yield plan_batch(job, queries[i : i + batch_size])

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
