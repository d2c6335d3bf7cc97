"""Load the per-scenario results a leaderboard exported back into a results database.

    python tests/tools/import_results_csv.py LEADERBOARD_DIR DB [--planners GLOB]

Reads ``LEADERBOARD_DIR/runs.jsonl`` (each run's provenance) and ``results/<suite>.csv`` (its
results) and writes, through ``gridbench.store.Store``, one run per (suite hash, planner,
config) whose planner matches ``--planners`` (a glob; default every planner), with its recorded
provenance, training record, start and end times, and, into a fresh database, its recorded id.
The export holds no paths; a failure's ``reason`` is taken from ``failures.csv`` where that
lists one reason for its run and status, an untrained run's from the planner (asked again), and
otherwise rebuilt from its status (the planner returned no path, or the time over the limit).
Statuses are re-graded under today's rules where the export allows it: a successful path with
more steps than the suite's ``max_steps`` becomes ``too-long``. Each result keeps its node
record and a learner's per-query training figures. Times come back with the export's six
significant digits, so intervals and plots written from an import can differ from the exported
ones in their last digit; the per-scenario results files come back identical.

Used to rebuild the reference leaderboard without re-running its 10-hour OMPL part.
"""

from __future__ import annotations

import argparse
import csv
import fnmatch
import json
import math
import sys
from datetime import datetime
from pathlib import Path

from gridbench import runner
from gridbench.store import RunKey, Store
from gridbench.suite import load_suite


def _time(text: str) -> float:
    return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()


def _number(text: str, kind=float):
    return None if text == "" else kind(float(text))


def _reason(status: str, time_s: float | None, limit: float, max_steps: int | None, n) -> str:
    if status == "no-path":
        return "the planner returned no path"
    if status == "timeout" and time_s is not None:
        return f"plan() took {time_s:.3f} s > {limit} s"
    if status == "too-long":
        return f"path has {n} steps, over the suite's max_steps {max_steps}"
    return ""


def _only(recorded: set[str]) -> str:
    """The one reason ``failures.csv`` lists for a run and status, or "" if not exactly one."""
    return next(iter(recorded)) if len(recorded) == 1 else ""


def _untrained(suite, planner: str, known: dict[tuple, str]) -> str:
    """Why ``planner`` is untrained for ``suite``, as the run recorded it. That reason is in no
    export, so the planner is asked again, as the run asked it (its answer depends only on the
    weights shipped or trained for the suite)."""
    key = (planner, suite.hash)
    if key not in known:
        text = runner.prepare(suite, [planner])[0].untrained
        known[key] = runner.stored_reason(text or f"{planner} has no weights for this suite")
    return known[key]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("board", type=Path)
    parser.add_argument("db")
    parser.add_argument("--planners", default="*")
    args = parser.parse_args(argv)
    runs = [json.loads(line) for line in (args.board / "runs.jsonl").read_text().splitlines()]
    # A failure's recorded reason, where failures.csv gives one reason for its run and status.
    reasons: dict[tuple, set[str]] = {}
    failures = args.board / "failures.csv"
    if failures.is_file():
        with open(failures, newline="") as fh:
            for r in csv.DictReader(fh):
                key = (r["suite_hash"], r["planner"], r["planner_config"], r["status"])
                reasons.setdefault(key, set()).add(r["reason"])
    untrained_reasons: dict[tuple, str] = {}
    ids: dict[int, int] = {}  # the id each imported run got -> the id it had (run_id)
    exported: dict[str, list[dict[str, str]]] = {}  # each suite's results file, read once
    with Store(args.db) as store:
        for run in runs:
            if not fnmatch.fnmatchcase(run["planner"], args.planners):
                continue
            suite = load_suite(run["suite_path"])
            if suite.hash != run["suite_hash"]:
                raise SystemExit(
                    f"{run['suite_path']}: hash {suite.hash}, recorded {run['suite_hash']}"
                )
            budget = suite.budget
            config = json.dumps(run["planner_config"], sort_keys=True)
            key = RunKey(
                suite=run["suite"],
                suite_path=run["suite_path"],
                suite_hash=run["suite_hash"],
                planner=run["planner"],
                planner_config=run["planner_config"],
                seed=run["seed"],
                scenarios=run["scenarios"],
                planner_identity=run.get("planner_identity")
                or {"version": run["versions"].get("gridbench", "")},
                train_steps=run.get("train_steps"),
                train_time_s=run.get("train_time_s"),
                weights_path=run.get("weights_path", ""),
                moves=run.get("moves") or suite.moves,
            )
            run_id = store.open_run(key, run, started=_time(run["started"]))
            ids[run_id] = int(run["run_id"])
            rows = []
            if run["suite"] not in exported:
                with open(args.board / "results" / f"{run['suite']}.csv", newline="") as fh:
                    exported[run["suite"]] = list(csv.DictReader(fh))
            for r in exported[run["suite"]]:
                if r["planner"] != run["planner"] or r["planner_config"] != config:
                    continue
                length = _number(r["path_length"], int)
                time_s = _number(r["time_s"])
                status, success = r["status"], r["success"] == "1"
                if success and budget.max_steps is not None and length > budget.max_steps:
                    status, success = "too-long", False
                accuracy = _number(r["accuracy"]) if success else None
                rows.append(
                    {
                        "scenario_id": r["scenario_id"],
                        "scenario_index": int(r["scenario_index"]),
                        "success": success,
                        "status": status,
                        "reason": _untrained(suite, run["planner"], untrained_reasons)
                        if status == "untrained"
                        else _only(reasons.get((run["suite_hash"], run["planner"], config,
                                                status), set()))
                        or _reason(status, time_s, budget.time_s, budget.max_steps, length),
                        "optimal": int(r["optimal"]),
                        "path_length": length,
                        "accuracy": None
                        if accuracy is None or math.isnan(accuracy)
                        else accuracy,
                        "time_s": time_s,
                        "expansions": int(r["expansions"]),
                        "samples": int(r["samples"]),
                        "steps": int(r["steps"]),
                        "path": None,
                        # A learner's per-query training record, as the leaderboard reads
                        # it back (INFO_KEYS), and the node that timed the result.
                        "info": {
                            k: _number(r[k], int if k == "train_steps" else float)
                            for k in ("train_steps", "train_time_s")
                            if r.get(k, "") != ""
                        },
                        "node": None
                        if r.get("node", "") == ""
                        else {
                            "node": r["node"],
                            "cpu": r["cpu"],
                            "cores": _number(r["cores"], int),
                            "calibration_s": _number(r["calibration_s"]),
                        },
                    }
                )
            added = store.add_results(run_id, rows)
            if run.get("finished"):
                store.finish_run(run_id, at=_time(run["finished"]))
            print(f"{run['suite']} {run['planner']}: {added} results")
        _restore_ids(store, ids)
    return 0


def _restore_ids(store: Store, ids: dict[int, int]) -> None:
    """Give each imported run the id it had, so that a leaderboard written from the import is
    the exported one (ids are part of it). Only into a fresh database, and only while the
    recorded ids keep the import's order (each at least the new one): then moving them from the
    largest down never lands on an id still in use."""
    pairs = sorted(ids.items(), reverse=True)
    count = store.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    if count != len(ids) or any(new > old for new, old in pairs):
        return
    store.conn.execute("PRAGMA foreign_keys=OFF")  # results follow their run right after
    try:
        with store.conn:
            for new, old in pairs:
                if new != old:
                    store.conn.execute("UPDATE runs SET id = ? WHERE id = ?", (old, new))
                    store.conn.execute(
                        "UPDATE results SET run_id = ? WHERE run_id = ?", (old, new)
                    )
    finally:
        store.conn.execute("PRAGMA foreign_keys=ON")


if __name__ == "__main__":
    sys.exit(main())
