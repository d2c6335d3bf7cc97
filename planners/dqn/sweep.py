"""Several trainings at once: ``gridbench train MODEL[,MODEL...] --seeds 0,1,2``.

A sweep is a list of ``TrainJob`` (model, suite, observation, seed, settings, checkpoint path).
Each job is one ``train.train`` call; they run

- ``local``: in ``jobs`` worker processes on this machine (spawned, so each has its own torch
  threads: ``threads`` each, both cores used by default with two jobs of one thread);
- ``ray``: as Ray tasks of ``threads`` CPUs each, on a local Ray instance that starts and stops
  with the sweep, or on a running cluster (``--ray-address``). Every task writes its checkpoint,
  curves and resumable state where the job says (a path every node must see: a shared folder on a
  cluster). A task whose worker or node dies is retried once by Ray; the retry resumes from the
  job's last saved training state, so it does not start over.

A job that fails (bad settings, a dead worker twice) is reported with its reason and the sweep
goes on; the command exits non-zero if any job failed. Finished jobs are not trained again: a
job whose checkpoint exists with the same settings is reported as done (``--restart`` retrains).
"""

from __future__ import annotations

import os
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gridbench.errors import GridbenchError


@dataclass
class TrainJob:
    model: str
    suite: str
    observation: str = "grid"
    seed: int = 0
    overrides: dict[str, Any] = field(default_factory=dict)
    out: str | None = None
    restart: bool = False
    index: int = 0
    """Position in the sweep (outcomes come back in this order)."""

    @property
    def label(self) -> str:
        return f"{self.model} seed {self.seed} ({self.observation}, {Path(self.suite).name})"


@dataclass
class JobOutcome:
    job: TrainJob
    ok: bool
    path: str | None = None
    steps: int = 0
    metrics: dict[str, Any] = field(default_factory=dict)
    reason: str = ""
    wall_s: float = 0.0

    def line(self) -> str:
        if not self.ok:
            return f"FAILED {self.job.label}: {self.reason}"
        m = self.metrics
        return (
            f"{self.job.label}: {self.steps} steps in {self.wall_s:.0f} s, held-out success "
            f"{m.get('eval_success', float('nan')):.3f}, accuracy "
            f"{m.get('eval_accuracy', float('nan')):.3f} -> {self.path}"
        )


def job_path(job: TrainJob, suite: Any) -> Path:
    """Where ``job`` writes its checkpoint: ``job.out``, or the default for its seed."""
    from planners.dqn import checkpoint

    if job.out:
        return Path(job.out)
    return checkpoint.default_path(job.model, job.observation, suite.distribution(), job.seed)


def run_job(job: TrainJob, threads: int | None = None) -> JobOutcome:
    """Train one job in this process; never raises for the job's own failures."""
    import time

    from gridbench.suite import load_suite
    from planners.dqn.config import config_from
    from planners.dqn.train import train

    start = time.perf_counter()
    try:
        overrides = dict(job.overrides)
        if threads is not None:
            overrides["threads"] = threads
        config = config_from(job.model, overrides)
        suite = load_suite(job.suite)
        result = train(
            config,
            suite,
            observation=job.observation,
            seed=job.seed,
            out=job_path(job, suite),
            restart=job.restart,
            progress=False,
        )
    except GridbenchError as exc:
        return JobOutcome(job, False, reason=str(exc), wall_s=time.perf_counter() - start)
    except Exception as exc:  # a bug or a resource problem in one job: report it, go on
        last = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return JobOutcome(job, False, reason=last, wall_s=time.perf_counter() - start)
    return JobOutcome(
        job,
        True,
        str(result.path),
        result.steps,
        dict(result.metrics),
        wall_s=time.perf_counter() - start,
    )


def run_local(jobs: list[TrainJob], workers: int, threads: int) -> Iterator[JobOutcome]:
    """``jobs`` in ``workers`` spawned processes; yields outcomes as jobs finish."""
    if workers <= 1 or len(jobs) == 1:
        for job in jobs:
            yield run_job(job, threads)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {pool.submit(run_job, job, threads): job for job in jobs}
        for future in as_completed(futures):
            try:
                yield future.result()
            except BrokenProcessPool as exc:
                yield JobOutcome(futures[future], False, reason=f"worker process died ({exc})")


def run_ray(jobs: list[TrainJob], threads: int, address: str | None = None) -> Iterator[JobOutcome]:
    """``jobs`` as Ray tasks of ``threads`` CPUs; yields outcomes as tasks finish."""
    from gridbench.ray_executor import _ray_error, import_ray, start_ray

    ray = import_ray()
    owns = start_ray(address)
    # max_retries=1: a task whose worker or node died runs once more and resumes from the
    # job's saved training state.
    task = ray.remote(num_cpus=threads, max_retries=1)(run_job)
    pending = {task.remote(job, threads): job for job in jobs}
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                job = pending.pop(ref)
                try:
                    yield ray.get(ref)
                except ray.exceptions.RayError as exc:
                    yield JobOutcome(job, False, reason=_ray_error(exc))
    finally:
        for ref in pending:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # finished meanwhile, or the cluster is gone
                pass
        if owns and ray.is_initialized():
            ray.shutdown()


def run_sweep(
    jobs: list[TrainJob],
    executor: str = "local",
    workers: int | None = None,
    threads: int | None = None,
    address: str | None = None,
    report: Callable[[JobOutcome], None] | None = None,
) -> list[JobOutcome]:
    """Run every job; ``report`` sees each outcome as it arrives. Outcomes in job order."""
    cores = os.cpu_count() or 1
    workers = max(1, workers or min(len(jobs), cores))
    threads = max(1, threads or cores // workers)
    stream = (
        run_ray(jobs, threads, address) if executor == "ray" else run_local(jobs, workers, threads)
    )
    outcomes: dict[int, JobOutcome] = {}
    for outcome in stream:
        outcomes[outcome.job.index] = outcome
        if report is not None:
            report(outcome)
    return [outcomes[job.index] for job in jobs]
