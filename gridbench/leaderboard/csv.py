"""The leaderboard's numbers as CSV frames and files: summary.csv (one row per run: every statistic
with its interval, ``prepare_s`` and ``index_bytes`` per map (:func:`.model.preparation_costs`,
raw seconds and bytes, empty where the run prepares nothing) with ``prepared_maps`` and
``prepare_failures``, and ``undominated``, True or False (:func:`.model.mark_undominated`), empty
for runs that did not plan, and ``trained_on`` (a learner's training suite, or distribution
digest, as its run recorded it; empty where none is) with ``in_distribution``, True where the
suite draws from that distribution, False where not, empty where unknown), comparisons.csv
(one row per pair and metric; ``cross_node``: for time, the scenarios both timed on different
nodes, left out), failures.csv (each failure reason of a run with its count) and
results/<section>.csv (one row per run and scenario: the results behind every number, each with
the node that timed it: ``node``, ``cpu``, ``cores``, ``calibration_s``).

Every file is safe to open in a spreadsheet (OWASP's CSV-injection rule): a text cell that
starts with ``=``, ``+``, ``-``, ``@``, a tab or a carriage return (a suite's name, a planner's
reason, a stored status) is written with a ``'`` before it, so that no spreadsheet runs it as a
formula; numbers stay numbers (a negative value in a numeric column is not text). Control,
bidi and invisible characters in text cells are written escaped (``\\x1b``, ``\\u202e``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from gridbench.leaderboard.load import INFO_KEYS
from gridbench.leaderboard.model import Leaderboard, Section, trained_on_name
from gridbench.safe_text import printable
from gridbench.stats import Estimate

#: What a text cell may not start with: a spreadsheet would read it as a formula.
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def defuse(value: object) -> object:
    """``value`` as a CSV cell: text with its control, bidi and invisible characters escaped
    (``safe_text.printable``: an ESC sequence, a NUL or a U+202E in a planner's reason never
    reaches the terminal that shows the file, nor a spreadsheet) and, where it then starts
    like a formula (:data:`FORMULA_START`), a ``'`` before it; anything else (numbers,
    booleans, empty cells) as it is."""
    if not isinstance(value, str):
        return value
    value = printable(value)
    return "'" + value if value.startswith(FORMULA_START) else value


def defused(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with every text cell through :func:`defuse` (a copy; numeric columns as they
    are)."""
    frame = frame.copy()
    for column in frame.columns:
        if pd.api.types.is_object_dtype(frame[column]) or pd.api.types.is_string_dtype(
            frame[column]
        ):
            frame[column] = frame[column].map(defuse)
    return frame


#: summary.csv's names of the per-query training means (its ``train_steps`` and ``train_time_s``
#: are the run's own training record).
_PER_QUERY = {k: f"{k}_per_query" for k in INFO_KEYS}


def _estimate_columns(prefix: str, est: Estimate, scale: float = 1.0) -> dict[str, float]:
    return {
        prefix: est.value * scale,
        f"{prefix}_low": est.low * scale,
        f"{prefix}_high": est.high * scale,
    }


def summary_frame(board: Leaderboard) -> pd.DataFrame:
    """One row per run: every statistic with its interval; ``rank`` and ``undominated`` are
    empty for runs that are not trained for their suite or that it does not apply to (they have
    no statistics either)."""
    rows = []
    for s in board.sections:
        for e in s.entries:
            row: dict[str, Any] = {
                "suite": s.suite,
                "suite_hash": s.suite_hash,
                "rank": e.rank,
                "planner": e.planner,
                "planner_config": e.config,
                "run_id": e.run_id,
                "queries": e.queries,
                "scenarios": e.expected,
                "finished": e.finished,
            }
            row |= _estimate_columns("success", e.success)
            row |= _estimate_columns("accuracy", e.accuracy)
            row |= _estimate_columns("time_median_s", e.time_median)
            row |= _estimate_columns("time_p95_s", e.time_p95)
            row |= {
                "prepare_s": e.prepare_s,
                "index_bytes": e.index_bytes,
                "prepared_maps": e.prepared_maps,
                "prepare_failures": e.prepare_failures,
            }
            row |= {"train_steps": e.train_steps, "train_time_s": e.train_time_s}
            row |= {
                "trained_on": trained_on_name(e.trained_on),
                "in_distribution": e.in_distribution,
            }
            row["undominated"] = e.undominated
            for c, est in e.counters.items():
                row |= _estimate_columns(_PER_QUERY.get(c, c), est)
            row["failures"] = json.dumps(e.failures, sort_keys=True)
            rows.append(row)
        for u in [*s.untrained, *s.not_applicable]:
            rows.append(
                {
                    "suite": s.suite,
                    "suite_hash": s.suite_hash,
                    "rank": None,
                    "planner": u.planner,
                    "planner_config": u.config,
                    "run_id": u.run_id,
                    "queries": u.queries,
                    "scenarios": s.distinct,
                    "finished": bool(u.provenance["finished"]),
                    "train_steps": u.provenance["train_steps"],
                    "train_time_s": u.provenance["train_time_s"],
                    "undominated": None,
                    "failures": json.dumps({u.status: u.queries}),
                }
            )
    frame = pd.DataFrame(rows)
    for column in ("rank", "train_steps", "prepared_maps", "prepare_failures"):
        if column in frame:
            frame[column] = frame[column].astype("Int64")  # empty, not NaN, where missing
    for column in ("undominated", "in_distribution"):
        if column in frame:
            frame[column] = frame[column].astype("boolean")
    return frame


def comparisons_frame(board: Leaderboard) -> pd.DataFrame:
    rows = [
        {
            "suite": s.suite,
            "suite_hash": s.suite_hash,
            "a": c.a,
            "b": c.b,
            "metric": c.metric,
            "paired": c.paired,
            "effect": c.effect.value,
            "effect_low": c.effect.low,
            "effect_high": c.effect.high,
            "significant": c.significant,
            "p_value": c.p_value,
            "verdict": c.verdict,
            "test": c.test,
            "cross_node": c.cross_node,
        }
        for s in board.sections
        for c in s.comparisons
    ]
    return pd.DataFrame(rows)


def results_frame(board: Leaderboard) -> pd.DataFrame:
    """The results behind the leaderboard, one row per (run, scenario), in a stable order."""
    keys = board.runs[["run_id", "suite", "suite_hash", "planner", "planner_config", "seed"]]
    df = keys.merge(board.results, on="run_id", how="inner")
    df["success"] = df["success"].astype(int)
    order = ["suite", "suite_hash", "planner", "planner_config", "run_id", "scenario_index"]
    df = df.sort_values(order, kind="stable")
    return df.drop(columns=[k for k in INFO_KEYS if df[k].isna().all()])


def failures_frame(results: pd.DataFrame, board: Leaderboard) -> pd.DataFrame:
    """Failure reasons counted per run: a reason repeated on thousands of rows, said once. Runs
    that are not trained for their suite, or that it does not apply to, did not fail and are
    left out."""
    untrained = {u.run_id for s in board.sections for u in [*s.untrained, *s.not_applicable]}
    failed = results[(results["success"] == 0) & ~results["run_id"].isin(untrained)]
    keys = ["suite", "suite_hash", "planner", "planner_config", "status", "reason"]
    counts = failed.groupby(keys, sort=True).size().reset_index(name="count")
    return counts.sort_values(keys, kind="stable")


def section_results(results: pd.DataFrame, section: Section) -> pd.DataFrame:
    """One section's rows of ``results`` without the columns that name the section or the
    reason (it is in failures.csv)."""
    rows = results[
        (results["suite"] == section.suite) & (results["suite_hash"] == section.suite_hash)
    ]
    return rows.drop(columns=["run_id", "suite", "suite_hash", "seed", "reason"])


def write_frames(board: Leaderboard, out: Path) -> list[Path]:
    """Write the CSV files into ``out`` (a fresh folder: see :mod:`.output`); returns their
    paths."""
    results = results_frame(board)
    (out / "results").mkdir(exist_ok=True)
    frames = {f"results/{s.slug}.csv": section_results(results, s) for s in board.sections}
    frames.update(
        {
            "failures.csv": failures_frame(results, board),
            "summary.csv": summary_frame(board),
            "comparisons.csv": comparisons_frame(board),
        }
    )
    written = []
    for name, frame in frames.items():
        defused(frame).to_csv(out / name, index=False, float_format="%.6g", lineterminator="\n")
        written.append(out / name)
    return written
