"""Generic tasks on the execution layer's backends: one training per task in a sweep
(``gridbench train A,B --seeds 0,1``), or any other picklable, module-level function.

- ``local``: ``workers`` spawned processes on this machine (spawned, so each has its own torch
  threads and nothing inherited from the driver);
- ``ray``: Ray tasks of ``cpus`` CPUs each, on a local instance that starts and stops with the
  sweep or a running cluster (``address``). A task whose worker or node dies runs once more
  (``max_retries=1``): a trainer that saves resumable state then resumes instead of starting over.

A task that raises is reported with its reason and the others go on; outcomes come back as they
finish, each with the index of its arguments.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from gridbench.errors import GridbenchError

#: What a task's function returns.
T = TypeVar("T")


@dataclass
class TaskOutcome(Generic[T]):
    """What one task did: its value, or why it failed (``error``)."""

    index: int
    value: T | None = None
    error: str = ""
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.error


def call(index: int, fn: Callable[..., T], kwargs: dict[str, Any]) -> TaskOutcome[T]:
    """Run ``fn(**kwargs)`` here; never raises for the task's own failures."""
    start = time.perf_counter()
    try:
        value = fn(**kwargs)
    except GridbenchError as exc:
        return TaskOutcome(index, error=str(exc), wall_s=time.perf_counter() - start)
    except Exception as exc:  # a bug or a resource problem in one task: report it, go on
        last = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return TaskOutcome(index, error=last, wall_s=time.perf_counter() - start)
    return TaskOutcome(index, value, wall_s=time.perf_counter() - start)


def _local(
    fn: Callable[..., T], items: Sequence[dict[str, Any]], workers: int
) -> Iterator[TaskOutcome[T]]:
    if workers <= 1 or len(items) == 1:
        for i, kwargs in enumerate(items):
            yield call(i, fn, kwargs)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {pool.submit(call, i, fn, kwargs): i for i, kwargs in enumerate(items)}
        for future in as_completed(futures):
            try:
                yield future.result()
            except BrokenProcessPool as exc:
                yield TaskOutcome(futures[future], error=f"worker process died ({exc})")


def _ray(
    fn: Callable[..., T], items: Sequence[dict[str, Any]], cpus: int, address: str | None
) -> Iterator[TaskOutcome[T]]:
    from gridbench.execution.ray_pool import import_ray, ray_error, start_ray

    ray = import_ray()
    owns = start_ray(address)
    task = ray.remote(num_cpus=cpus, max_retries=1)(call)
    pending = {task.remote(i, fn, kwargs): i for i, kwargs in enumerate(items)}
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                index = pending.pop(ref)
                try:
                    yield ray.get(ref)
                except ray.exceptions.RayError as exc:
                    yield TaskOutcome(index, error=ray_error(exc))
    finally:
        for ref in pending:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # finished meanwhile, or the cluster is gone
                pass
        if owns and ray.is_initialized():
            ray.shutdown()


def run_tasks(
    fn: Callable[..., T],
    items: Sequence[dict[str, Any]],
    executor: str = "local",
    workers: int = 1,
    cpus: int = 1,
    address: str | None = None,
) -> Iterator[TaskOutcome[T]]:
    """``fn(**kwargs)`` for each ``kwargs`` in ``items``, ``workers`` at a time locally or as
    Ray tasks of ``cpus`` CPUs; yields outcomes as they finish."""
    if executor == "ray":
        return _ray(fn, items, max(1, cpus), address)
    if executor != "local":
        raise ValueError(f"executor must be 'local' or 'ray', not {executor!r}")
    return _local(fn, items, max(1, workers))
