"""Path validation and the metrics of a benchmark: success, accuracy, planning time.

- success: a valid path (4-connected moves, in bounds, no blocked cell, starts at the start,
  ends at the goal) within the time limit and, where the suite sets one, the step limit;
- accuracy: BFS optimum / path length, over successful queries only (the paper's definition);
- planning time: wall time of ``plan()`` measured by the runner.

Aggregates carry 95% percentile-bootstrap confidence intervals from a seeded generator, so the
same results always print the same intervals.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gridbench.api import Cell


def validate_path(
    grid: np.ndarray, start: Cell, goal: Cell, path: Any, max_steps: int | None = None
) -> tuple[list[Cell] | None, str]:
    """Check a planner's path. Returns ``(cells, "")`` if valid, else ``(None, reason)``.

    Never raises, whatever ``path`` is: it comes from a planner and is not trusted.
    """
    try:
        cells = [_cell(step) for step in path]
    except (TypeError, ValueError) as exc:
        return None, f"path is not a sequence of (row, col) cells: {exc}"[:200]
    if not cells:
        return None, "path is empty"
    height, width = grid.shape
    if cells[0] != tuple(start):
        return None, f"path starts at {cells[0]}, not at the start {tuple(start)}"
    if cells[-1] != tuple(goal):
        return None, f"path ends at {cells[-1]}, not at the goal {tuple(goal)}"
    prev: Cell | None = None
    for i, (r, c) in enumerate(cells):
        if not (0 <= r < height and 0 <= c < width):
            return None, f"step {i} {(r, c)} is outside the {height}x{width} grid"
        if grid[r, c]:
            return None, f"step {i} {(r, c)} is a blocked cell"
        if prev is not None and abs(r - prev[0]) + abs(c - prev[1]) != 1:
            return None, f"step {i} {(r, c)} is not 4-adjacent to step {i - 1} {prev}"
        prev = (r, c)
    if max_steps is not None and len(cells) - 1 > max_steps:
        return None, f"path has {len(cells) - 1} moves, over the step limit {max_steps}"
    return cells, ""


def _cell(step: Any) -> Cell:
    if isinstance(step, str | bytes) or len(step) != 2:
        raise ValueError(f"{step!r} is not a (row, col) pair")
    r, c = step
    for v in (r, c):
        if isinstance(v, bool) or not isinstance(v, int | np.integer):
            raise ValueError(f"{step!r} has a non-integer coordinate")
    return int(r), int(c)


@dataclass(frozen=True)
class Estimate:
    """A statistic with its 95% bootstrap confidence interval; NaN where there is no data."""

    value: float
    low: float
    high: float
    n: int

    def format(self, fmt: str = "{:.4f}") -> str:
        if self.n == 0 or np.isnan(self.value):
            return "n/a"
        return f"{fmt.format(self.value)} [{fmt.format(self.low)}, {fmt.format(self.high)}]"


def bootstrap_ci(
    values: Sequence[float] | np.ndarray,
    statistic: str = "mean",
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> Estimate:
    """Percentile bootstrap of ``statistic`` (``mean``, ``median`` or ``pNN``) of ``values``."""
    x = np.asarray(values, dtype=float)
    n = x.size
    if n == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), 0)
    stat = _statistic(statistic)
    value = float(stat(x[None, :])[0])
    rng = np.random.default_rng(seed)
    # Resample in chunks so memory stays bounded for large result sets.
    chunk = max(1, min(n_boot, 2_000_000 // max(n, 1)))
    boots = []
    for start in range(0, n_boot, chunk):
        k = min(chunk, n_boot - start)
        idx = rng.integers(0, n, size=(k, n))
        boots.append(stat(x[idx]))
    b = np.concatenate(boots)
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(b, [alpha, 1.0 - alpha])
    return Estimate(value, float(low), float(high), n)


def _statistic(name: str):
    if name == "mean":
        return lambda a: a.mean(axis=1)
    if name == "median":
        return lambda a: np.median(a, axis=1)
    if name.startswith("p") and name[1:].isdigit():
        q = int(name[1:]) / 100.0
        return lambda a: np.quantile(a, q, axis=1)
    raise ValueError(f"unknown statistic {name!r}")


@dataclass(frozen=True)
class Summary:
    """The summary line of one planner on one suite."""

    planner: str
    queries: int
    success: Estimate
    accuracy: Estimate
    time_median: Estimate
    time_p95: Estimate
    failures: dict[str, int]


def summarize(planner: str, rows: Sequence[dict[str, Any]], seed: int = 0) -> Summary:
    """Aggregate result rows (``success``, ``accuracy``, ``time_s``, ``status``) of one planner."""
    success = np.array([bool(r["success"]) for r in rows], dtype=float)
    accuracy = np.array([r["accuracy"] for r in rows if r["success"]], dtype=float)
    times = np.array([r["time_s"] for r in rows if r["time_s"] is not None], dtype=float)
    failures: dict[str, int] = {}
    for r in rows:
        if not r["success"]:
            failures[r["status"]] = failures.get(r["status"], 0) + 1
    return Summary(
        planner=planner,
        queries=len(rows),
        success=bootstrap_ci(success, "mean", seed=seed),
        accuracy=bootstrap_ci(accuracy, "mean", seed=seed),
        time_median=bootstrap_ci(times, "median", seed=seed),
        time_p95=bootstrap_ci(times, "p95", seed=seed),
        failures=failures,
    )
