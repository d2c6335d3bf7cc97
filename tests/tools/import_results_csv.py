"""Load the per-scenario results a leaderboard exported back into a results database.

    python tests/tools/import_results_csv.py LEADERBOARD_DIR DB [--planners GLOB]

Reads ``LEADERBOARD_DIR/runs.jsonl`` (each run's provenance) and ``results/<suite>.csv`` (its
results) and writes, through ``gridbench.store.Store``, one run per (suite hash, planner,
config) whose planner matches ``--planners`` (a glob; default every planner), with its recorded
provenance, start and end times. The export holds no paths; a result's ``reason`` is rebuilt
from its status (what gridbench recorded for it: the planner returned no path, or the time over
the limit). Statuses are re-graded under today's rules where the export allows it: a successful
path with more steps than the suite's ``max_steps`` becomes ``too-long``.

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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("board", type=Path)
    parser.add_argument("db")
    parser.add_argument("--planners", default="*")
    args = parser.parse_args(argv)
    runs = [json.loads(line) for line in (args.board / "runs.jsonl").read_text().splitlines()]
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
                planner_identity={"version": run["versions"].get("gridbench", "")},
            )
            run_id = store.open_run(key, run, started=_time(run["started"]))
            rows = []
            with open(args.board / "results" / f"{run['suite']}.csv", newline="") as fh:
                for r in csv.DictReader(fh):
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
                            "reason": _reason(
                                status, time_s, budget.time_s, budget.max_steps, length
                            ),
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
                            "info": {},
                        }
                    )
            added = store.add_results(run_id, rows)
            if run.get("finished"):
                store.finish_run(run_id, at=_time(run["finished"]))
            print(f"{run['suite']} {run['planner']}: {added} results")
    return 0


if __name__ == "__main__":
    sys.exit(main())
