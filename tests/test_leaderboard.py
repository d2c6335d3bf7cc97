"""The leaderboard on synthetic results databases: statistics, ranking, files, escaping."""

from __future__ import annotations

import json
import math
import sqlite3
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from conftest import run_cli

from gridbench import leaderboard
from gridbench.errors import GridbenchError
from gridbench.stats import Estimate, summarize
from gridbench.store import RunKey, Store

XSS = "<script>alert(1)</script>"


@dataclass(frozen=True)
class Spec:
    """How a synthetic planner behaves on every scenario, independently."""

    success: float = 0.9  # probability of solving a query
    detour: float = 0.5  # mean extra moves over the optimum (Poisson)
    time_ms: float = 1.0  # median planning time (log-normal, sigma 0.5)
    expansions: int = 100
    samples: int = 0
    steps: int = 0  # rollout steps
    info: dict[str, Any] = field(default_factory=dict)
    broken: bool = False  # every query fails before planning (no time), like an unbuildable one
    failure: str = "no-path"  # the status of a failed query
    reason: str = "the planner returned no path"  # and its reason
    untrained: str = ""  # a learner without weights: every query untrained, with this command
    identity: dict[str, str] = field(default_factory=dict)  # the planner identity of the run
    train_steps: int | None = None  # the run's training record
    train_time_s: float | None = None


def write_synthetic_db(
    path: Path,
    planners: dict[str, Spec],
    scenarios: int = 200,
    seed: int = 0,
    suite: str = "synthetic",
    suite_hash: str = "5e7d1a2b3c4d5e6f",
    suite_seed: int = 0,
    config: dict[str, Any] | None = None,
    stored: int | None = None,
    finished: bool = True,
) -> Path:
    """Store one run per planner on ``scenarios`` shared scenarios (the first ``stored`` of them;
    ``finished``: the run ended, rather than being killed)."""
    rng = np.random.default_rng(seed)
    optimal = rng.integers(2, 30, size=scenarios)
    provenance = {
        "versions": {"python": "3.11.7", "gridbench": "0.1.0"},
        "git_commit": "0123456789abcdef",
        "machine": {"node": "test-host", "system": "Linux", "cpus": 2},
    }
    with Store(path) as store:
        for name, spec in planners.items():
            key = RunKey(
                suite,
                f"suites/{suite}.yaml",
                suite_hash,
                name,
                config or {},
                suite_seed,
                scenarios,
                planner_identity=spec.identity,
                train_steps=spec.train_steps,
                train_time_s=spec.train_time_s,
                weights_path="weights/x.safetensors" if spec.train_steps else "",
            )
            run_id = store.open_run(key, provenance)
            solved = (rng.random(scenarios) < spec.success) & (not spec.broken)
            extra = rng.poisson(spec.detour, size=scenarios)
            times = spec.time_ms / 1e3 * rng.lognormal(0.0, 0.5, size=scenarios)
            rows = []
            for i in range(stored if stored is not None else scenarios):
                length = int(optimal[i] + extra[i])
                if spec.untrained:
                    rows.append(_untrained_row(i, int(optimal[i]), spec.untrained))
                    continue
                rows.append(
                    {
                        "scenario_id": f"sc{i:05d}",
                        "scenario_index": i,
                        "success": bool(solved[i]),
                        "status": "ok" if solved[i] else "error" if spec.broken else spec.failure,
                        "reason": "" if solved[i] else spec.reason,
                        "optimal": int(optimal[i]),
                        "path_length": length if solved[i] else None,
                        "accuracy": optimal[i] / length if solved[i] else None,
                        "time_s": None if spec.broken else float(times[i]),
                        "expansions": spec.expansions,
                        "samples": spec.samples,
                        "steps": spec.steps,
                        "path": None,
                        "info": dict(spec.info),
                    }
                )
            store.add_results(run_id, rows)
            if finished:
                store.finish_run(run_id)
    return path


def _untrained_row(index: int, optimal: int, command: str) -> dict[str, Any]:
    """What the runner stores for a query of a learned planner that has no weights."""
    return {
        "scenario_id": f"sc{index:05d}",
        "scenario_index": index,
        "success": False,
        "status": "untrained",
        "reason": command,
        "optimal": optimal,
        "path_length": None,
        "accuracy": None,
        "time_s": None,
        "expansions": 0,
        "samples": 0,
        "steps": 0,
        "path": None,
        "info": {},
    }


def _board(db: Path, **kwargs: Any) -> leaderboard.Leaderboard:
    runs, results, training = leaderboard.load(db)
    return leaderboard.build(runs, results, training, n_boot=500, **kwargs)


def _comparison(section: leaderboard.Section, a: str, b: str, metric: str):
    for c in section.comparisons:
        if {c.a, c.b} == {a, b} and c.metric == metric:
            return c
    raise AssertionError(f"no comparison {a} vs {b} on {metric}")


def test_a_real_difference_is_significant_and_none_is_not(tmp_path: Path):
    db = write_synthetic_db(
        tmp_path / "r.sqlite",
        {
            "good": Spec(success=0.95, detour=0.1, time_ms=1.0),
            "bad": Spec(success=0.70, detour=2.0, time_ms=3.0),
            "twin": Spec(success=0.95, detour=0.1, time_ms=1.0),
        },
        scenarios=400,
    )
    (section,) = _board(db).sections
    assert [e.label for e in section.entries][-1] == "bad"
    for metric in ("success", "accuracy", "time"):
        c = _comparison(section, "good", "bad", metric)
        assert c.verdict == f"good beats bad on {metric}: significant", c.verdict
        assert c.significant
        c = _comparison(section, "good", "twin", metric)
        assert c.verdict.endswith(f"on {metric}: not significant"), c.verdict
        assert not c.significant
    success = _comparison(section, "good", "bad", "success")
    assert success.effect.value == pytest.approx(
        section.entries[0].success.value - section.entries[-1].success.value, abs=1e-9
    )
    assert "McNemar" in success.test and success.p_value < 1e-6
    time = _comparison(section, "good", "bad", "time")
    assert 2.5 < time.effect.value < 3.6  # bad takes 3x as long
    # good and twin are indistinguishable: one rank.
    ranks = {e.label: e.rank for e in section.entries}
    assert ranks["good"] == ranks["twin"] == 1 and ranks["bad"] == 3


def _entry(label: str, success: float, accuracy: float, time_ms: float, width: float) -> Any:
    def est(v: float) -> Estimate:
        return Estimate(v, v - width, v + width, 100)

    return leaderboard.Entry(
        run_id=hash(label) % 1000,
        planner=label,
        config="{}",
        label=label,
        queries=100,
        expected=100,
        finished=True,
        success=est(success),
        accuracy=est(accuracy),
        time_median=est(time_ms),
        time_p95=est(time_ms),
        counters={},
        failures={},
        provenance={},
    )


def test_ranking_breaks_ties_on_success_by_accuracy_then_time():
    entries = [
        _entry("fast", 0.90, 0.95, 1.0, 0.02),
        _entry("accurate", 0.91, 0.99, 5.0, 0.01),  # the best on success: its interval groups
        _entry("slow", 0.905, 0.95, 3.0, 0.02),  # within accurate's success: accuracy decides
        _entry("twin", 0.90, 0.95, 1.01, 0.02),  # within fast's accuracy and time: a tie
        _entry("lower", 0.895, 0.99, 0.5, 0.02),  # overlaps accurate, yet outside its interval
        _entry("failing", 0.50, 1.00, 0.1, 0.02),  # success separates it, whatever else
        _entry("none", math.nan, math.nan, math.nan, 0.0),
    ]
    ranked = leaderboard.rank(entries)
    assert [(e.label, e.rank) for e in ranked] == [
        ("accurate", 1),
        ("fast", 2),  # ties are listed by point estimates
        ("twin", 2),
        ("slow", 4),
        ("lower", 5),
        ("failing", 6),
        ("none", 7),
    ]
    # One order whatever the order of the input.
    for shuffled in (entries[::-1], entries[3:] + entries[:3]):
        assert [e.label for e in leaderboard.rank(shuffled)] == [e.label for e in ranked]


def _estimates(label: str, success: tuple, accuracy: tuple, time_ms: tuple) -> Any:
    """An entry with the given (value, low, high) of success, accuracy and median time."""
    e = _entry(label, 0.0, 0.0, 0.0, 0.0)
    e.success, e.accuracy, e.time_median = (Estimate(*v, 40) for v in (success, accuracy, time_ms))
    return e


def _overlap_verdict(a: Any, b: Any) -> int:
    """The old pairwise rule: the first criterion whose intervals do not overlap decides
    (+1: a is better, -1: b is, 0: a tie)."""
    from gridbench import stats

    for attr, higher in leaderboard.CRITERIA:
        x, y = getattr(a, attr), getattr(b, attr)
        if not stats.overlap(x, y):
            return 1 if (x.value > y.value) == higher else -1
    return 0


def test_ranking_has_no_cycle_on_the_issue_example():
    """A 40-scenario suite: dqn solves 38 of 40 (its interval reaches 1.00), pn-dqn all of them
    optimally, ompl:RRTConnect all of them, ~19x faster than dqn but with longer paths. Overlap
    read pair by pair is a cycle (RRTConnect > dqn on time, dqn > pn-dqn on time, pn-dqn >
    RRTConnect on accuracy), and the old ranking put dqn above both; now success comes first."""
    astar = _estimates("astar", (1, 1, 1), (1, 1, 1), (0.01, 0.009, 0.011))
    pn_dqn = _estimates("pn-dqn", (1, 1, 1), (1, 1, 1), (4.0, 3.7, 4.4))
    rrt = _estimates("ompl:RRTConnect", (1, 1, 1), (0.975, 0.96, 0.99), (0.08, 0.07, 0.09))
    dqn = _estimates("dqn", (0.95, 0.875, 1.0), (0.995, 0.985, 1.0), (1.5, 1.4, 1.6))
    assert _overlap_verdict(rrt, dqn) == 1
    assert _overlap_verdict(dqn, pn_dqn) == 1
    assert _overlap_verdict(pn_dqn, rrt) == 1
    ranked = leaderboard.rank([dqn, rrt, pn_dqn, astar])
    assert [(e.label, e.rank) for e in ranked] == [
        ("astar", 1),
        ("pn-dqn", 2),  # tied with astar on success and accuracy, slower
        ("ompl:RRTConnect", 3),  # tied on success, outside astar's accuracy interval
        ("dqn", 4),  # 0.95 lies outside the best's success interval [1.00, 1.00]
    ]
    assert _lexicographic_violations(ranked) == []
    # The old order: dqn above pn-dqn and ompl:RRTConnect, which beat it on success.
    old = [astar, dqn, pn_dqn, rrt]
    assert _lexicographic_violations(old) == [
        ("dqn", "pn-dqn", "success"),
        ("dqn", "ompl:RRTConnect", "success"),
    ]


def _lexicographic_violations(ranked: list) -> list[tuple[str, str, str]]:
    """Pairs (a above b) where b beats a on the first criterion whose estimates differ yet does
    not share a group with it there: no entry at least as good as both there holds both within
    its interval."""
    from gridbench import stats

    out = []
    for i, a in enumerate(ranked):
        for b in ranked[i + 1 :]:
            for attr, higher in leaderboard.CRITERIA:
                x, y = getattr(a, attr), getattr(b, attr)
                if x.value == y.value:
                    continue
                if (x.value > y.value) != higher and not any(
                    stats.within(x, getattr(g, attr))
                    and stats.within(y, getattr(g, attr))
                    and (
                        getattr(g, attr).value >= y.value
                        if higher
                        else getattr(g, attr).value <= y.value
                    )
                    for g in ranked
                ):
                    out.append((a.label, b.label, attr))
                break
    return out


def test_ranking_is_lexicographic_on_random_entries():
    """On random entries: one order whatever the input order, and an entry ranked below one
    that it beats on the first criterion where their estimates differ shares a group with it
    there."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        entries = []
        for k in range(8):
            values = [rng.choice([1.0, 0.98, 0.95, 0.9]), rng.uniform(0.9, 1.0), rng.uniform(1, 3)]
            widths = rng.uniform(0.0, 0.05, 3) * [1, 1, 10]
            entries.append(
                _estimates(
                    f"p{k}", *((v, v - w, v + w) for v, w in zip(values, widths, strict=True))
                )
            )
        ranked = leaderboard.rank(entries)
        assert [e.label for e in leaderboard.rank(entries[::-1])] == [e.label for e in ranked]
        assert _lexicographic_violations(ranked) == []


def test_files_escaping_and_provenance(tmp_path: Path):
    planners = {
        "astar": Spec(success=1.0, detour=0.0),
        XSS: Spec(success=0.6),
        "pipe|and*stars_[x](y)": Spec(success=0.8),
        "cost $5 $\\frac$": Spec(success=0.7),
    }
    db = write_synthetic_db(tmp_path / "r.sqlite", planners)
    out = tmp_path / "board"
    board = leaderboard.generate(db, out, n_boot=300)
    names = {p.name for p in out.iterdir()}
    assert {"README.md", "index.html", "runs.jsonl", "failures.csv", "summary.csv"} <= names
    assert {"comparisons.csv", "plots"} <= names
    plots = sorted(p.name for p in (out / "plots").iterdir())
    assert plots == ["overview.svg", "synthetic-intervals.svg", "synthetic-time-ecdf.svg"]

    page = (out / "index.html").read_text()
    readme = (out / "README.md").read_text()
    for text in (page, readme):
        assert XSS not in text
        assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text
    assert page.count("<script>") == 1  # ours
    assert "http://" not in page and "https://" not in page  # nothing to fetch
    assert "pipe\\|and\\*stars\\_\\[x\\](y)" in readme
    # One Markdown table row per planner in the ranking, and in its folded intervals.
    ranking, intervals = readme.split("### Ranking")[1].split("###")[0].split("<details>")
    for table in (ranking, intervals):
        rows = [ln for ln in table.splitlines() if ln.startswith("| ")]
        assert len(rows) == 2 + len(planners)  # header, separator, one per planner

    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert {r["planner"] for r in runs} == set(planners)
    for r in runs:
        assert r["git_commit"] == "0123456789abcdef"
        assert r["suite_hash"] == "5e7d1a2b3c4d5e6f" and r["seed"] == 0
        assert r["versions"]["gridbench"] == "0.1.0" and r["machine"]["node"] == "test-host"
    assert sorted(p.name for p in (out / "results").iterdir()) == ["synthetic.csv"]
    results = pd.read_csv(out / "results" / "synthetic.csv", keep_default_na=False)
    assert len(results) == 200 * len(planners)
    assert set(results["planner"]) == set(planners)
    failures = pd.read_csv(out / "failures.csv", keep_default_na=False)
    failed = results[results["success"] == 0].groupby("planner").size()
    assert failures.groupby("planner")["count"].sum().to_dict() == failed.to_dict()
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["rank"]) == [e.rank for e in board.sections[0].entries]
    assert (summary["success_low"] <= summary["success_high"]).all()


def test_output_is_reproducible(tmp_path: Path):
    db = write_synthetic_db(tmp_path / "r.sqlite", {"a": Spec(), "b": Spec(success=0.8)})
    first, second = tmp_path / "one", tmp_path / "two"
    leaderboard.generate(db, first, n_boot=300)
    leaderboard.generate(db, second, n_boot=300)
    for path in sorted(first.rglob("*")):
        if path.is_file():
            assert path.read_bytes() == (second / path.relative_to(first)).read_bytes(), path


def test_configs_seeds_and_incomplete_runs(tmp_path: Path):
    db = tmp_path / "r.sqlite"
    write_synthetic_db(db, {"astar": Spec(), "bfs": Spec()}, scenarios=100)
    write_synthetic_db(db, {"astar": Spec()}, scenarios=100, config={"max_expansions": 10})
    # Another seed of the same suite: another scenario set, hence another section.
    write_synthetic_db(
        db, {"astar": Spec(), "bfs": Spec()}, scenarios=50, suite_hash="ffff0000", suite_seed=7
    )
    # A run stopped after 30 of its 100 queries.
    write_synthetic_db(db, {"stopped": Spec()}, scenarios=100, stored=30, finished=False)
    board = _board(db)
    titles = [s.title for s in board.sections]
    assert titles == [
        "synthetic · seed 0 · 100 scenarios",
        "synthetic · seed 7 · 50 scenarios",
    ]
    first = board.sections[0]
    labels = {e.label for e in first.entries}
    assert labels == {"astar {}", 'astar {"max_expansions": 10}', "bfs", "stopped"}
    stopped = next(e for e in first.entries if e.label == "stopped")
    assert not stopped.complete and stopped.queries == 30 and stopped.success.n == 30
    c = _comparison(first, "stopped", "bfs", "success")
    assert c.paired == 30
    table = leaderboard.ranking_table(first)
    queries = {row[1].text + row[2].text: row[3].text for row in table.rows}
    assert queries["stopped{}"] == "30 of 100 (incomplete)"
    assert len(board.sections[1].entries) == 2


def test_training_columns_only_when_present(tmp_path: Path):
    db = write_synthetic_db(tmp_path / "plain.sqlite", {"astar": Spec(), "bfs": Spec()})
    (section,) = _board(db).sections
    headers = leaderboard.ranking_table(section).headers
    assert not any("training" in h for h in headers)
    assert "expansions" in headers and "samples" not in headers
    assert "expansions [95% CI]" in leaderboard.intervals_table(section).headers

    db = write_synthetic_db(
        tmp_path / "learn.sqlite",
        {
            "astar": Spec(),
            "pn-dqn": Spec(train_steps=2_000_000, train_time_s=2700.0),
            "qlearning": Spec(info={"train_steps": 5000, "train_time_s": 0.25}),
        },
    )
    # Learning curves of pn-dqn (run 2), as a learner may log them.
    with sqlite3.connect(db) as conn:
        conn.execute("CREATE TABLE training (run_id INTEGER, step INTEGER, wall_s REAL, ret REAL)")
        conn.executemany(
            "INSERT INTO training VALUES (2, ?, ?, ?)",
            [(s, s / 1000.0, math.log1p(s)) for s in range(0, 10_001, 500)],
        )
    out = tmp_path / "board"
    board = leaderboard.generate(db, out, n_boot=300)
    (section,) = board.sections
    table = leaderboard.ranking_table(section)
    # The run's training record beside planning time; per-query training of learners that
    # train on the query's map in columns of their own.
    assert table.headers.index("training") == table.headers.index("time p95 ms") + 1
    assert "training steps / query" in table.headers
    cells = {row[1].text: row[table.headers.index("training")].text for row in table.rows}
    assert cells == {"astar": "-", "pn-dqn": "2.0 M steps, 45 min", "qlearning": "-"}
    dqn = next(e for e in section.entries if e.planner == "pn-dqn")
    assert (dqn.train_steps, dqn.train_time_s) == (2_000_000, 2700.0)
    q = next(e for e in section.entries if e.planner == "qlearning")
    assert q.counters["train_steps"].value == 5000 and q.train_steps is None
    assert "2.0 M steps, 45 min" in (out / "README.md").read_text()
    assert "2.0 M steps, 45 min" in (out / "index.html").read_text()

    summary = pd.read_csv(out / "summary.csv").set_index("planner")
    assert summary.loc["pn-dqn", "train_steps"] == 2_000_000
    assert summary.loc["pn-dqn", "train_time_s"] == 2700.0
    assert summary[["train_steps", "train_time_s"]].drop(index="pn-dqn").isna().all().all()
    assert summary.loc["qlearning", "train_steps_per_query"] == 5000
    raw = (out / "summary.csv").read_text().splitlines()
    assert ",2000000,2700," in next(line for line in raw if ",pn-dqn," in line)

    runs = {
        json.loads(line)["planner"]: json.loads(line)
        for line in (out / "runs.jsonl").read_text().splitlines()
    }
    assert runs["pn-dqn"]["train_steps"] == 2_000_000
    assert runs["pn-dqn"]["weights_path"] == "weights/x.safetensors"
    assert runs["astar"]["train_steps"] is None

    assert (out / "plots" / "synthetic-training.svg").is_file()
    assert "training" in section.plots


def test_training_text():
    assert leaderboard.training_text(2_000_000, 2700.0) == "2.0 M steps, 45 min"
    assert leaderboard.training_text(12_500, 90.0) == "12.5 k steps, 1.5 min"
    assert leaderboard.training_text(500, None) == "500 steps"
    assert leaderboard.training_text(None, 3 * 3600.0) == "3.0 h"
    assert leaderboard.training_text(None, 12.34) == "12.3 s"
    assert leaderboard.training_text(None, None) == "-"


UNTRAINED = "gridbench train pn-dqn --suite synthetic"


def test_untrained_runs_are_listed_apart_not_ranked_or_compared(tmp_path: Path):
    db = tmp_path / "r.sqlite"
    planners = {"astar": Spec(success=1.0), "bfs": Spec(), "pn-dqn": Spec(untrained=UNTRAINED)}
    write_synthetic_db(db, planners, scenarios=100)
    # Another suite where the learner is the only planner.
    write_synthetic_db(
        db, {"pn-dqn": Spec(untrained=UNTRAINED)}, scenarios=20, suite="maze", suite_hash="aa11"
    )
    out = tmp_path / "board"
    board = leaderboard.generate(db, out, n_boot=300)
    maze, synthetic = board.sections
    assert [e.label for e in synthetic.entries] == ["astar", "bfs"]
    assert [e.rank for e in synthetic.entries] == [1, 2]
    (untrained,) = synthetic.untrained
    assert (untrained.planner, untrained.queries, untrained.command) == ("pn-dqn", 100, UNTRAINED)
    assert all("pn-dqn" not in (c.a, c.b) for c in synthetic.comparisons)
    assert len(synthetic.comparisons) == 3  # astar vs bfs only
    assert "pn-dqn" not in synthetic.times
    # A suite with untrained runs only: listed, nothing ranked, no plots.
    assert maze.entries == [] and maze.comparisons == [] and maze.plots == {}
    assert [u.planner for u in maze.untrained] == ["pn-dqn"]
    assert sorted(p.name for p in (out / "plots").iterdir()) == [
        "overview.svg",
        "synthetic-intervals.svg",
        "synthetic-time-ecdf.svg",
    ]
    assert b"pn-dqn" not in (out / "plots" / "synthetic-intervals.svg").read_bytes()

    readme = (out / "README.md").read_text()
    part = readme.split("## synthetic")[1]
    assert "2 planners ranked, 1 not trained for this suite" in part
    ranking = part.split("### Ranking")[1].split("###")[0]
    assert "pn-dqn" not in ranking
    listed = part.split("### Not trained for this suite")[1].split("###")[0]
    assert f"| pn-dqn | {{}} | 100 | {UNTRAINED} |" in listed
    assert "No trained planner has results" in readme.split("## maze")[1].split("\n## ")[0]
    page = (out / "index.html").read_text()
    assert page.count("<h3>Not trained for this suite</h3>") == 2 and UNTRAINED in page

    summary = pd.read_csv(out / "summary.csv", dtype={"rank": "Int64"})
    rows = summary.set_index(["suite", "planner"])
    assert pd.isna(rows.loc[("synthetic", "pn-dqn"), "rank"])
    assert pd.isna(rows.loc[("maze", "pn-dqn"), "rank"])
    assert pd.isna(rows.loc[("synthetic", "pn-dqn"), "success"])
    assert list(rows.loc[("synthetic", "astar") : ("synthetic", "bfs"), "rank"]) == [1, 2]
    assert json.loads(rows.loc[("synthetic", "pn-dqn"), "failures"]) == {"untrained": 100}
    raw = (out / "summary.csv").read_text()
    assert "synthetic,5e7d1a2b3c4d5e6f,1,astar," in raw  # ranks stay integers
    assert "synthetic,5e7d1a2b3c4d5e6f,,pn-dqn," in raw
    # Untrained is not failed: no failure rows; its results are still exported.
    failures = pd.read_csv(out / "failures.csv")
    assert "pn-dqn" not in set(failures["planner"]) and "untrained" not in set(failures["status"])
    results = pd.read_csv(out / "results" / "synthetic.csv")
    assert (results[results["planner"] == "pn-dqn"]["status"] == "untrained").all()


def test_a_path_over_the_step_limit_is_a_failure_with_its_reason(tmp_path: Path):
    reason = "path has 40 moves, over the step limit 30"
    planners = {"astar": Spec(), "walker": Spec(success=0.7, failure="too-long", reason=reason)}
    db = write_synthetic_db(tmp_path / "r.sqlite", planners, scenarios=100)
    out = tmp_path / "board"
    (section,) = leaderboard.generate(db, out, n_boot=200).sections
    walker = next(e for e in section.entries if e.planner == "walker")
    failed = 100 - round(walker.success.value * 100)
    assert walker.failures == {"too-long": failed}
    table = leaderboard.ranking_table(section)
    row = next(r for r in table.rows if r[1].text == "walker")
    assert row[-1].text == f"too-long: {failed}"
    failures = pd.read_csv(out / "failures.csv")
    rows = failures[failures["planner"] == "walker"]
    assert rows[["status", "reason", "count"]].values.tolist() == [["too-long", reason, failed]]


def test_runs_of_one_planner_with_other_weights_get_their_own_label(tmp_path: Path):
    db = tmp_path / "r.sqlite"
    write_synthetic_db(db, {"pn-dqn": Spec(identity={"version": "1", "weights": "aaaa1111bbbb"})})
    write_synthetic_db(db, {"pn-dqn": Spec(identity={"version": "1", "weights": "cccc2222dddd"})})
    (section,) = _board(db).sections
    assert sorted(e.label for e in section.entries) == [
        "pn-dqn weights aaaa1111",
        "pn-dqn weights cccc2222",
    ]
    assert {(c.a, c.b) for c in section.comparisons} == {tuple(e.label for e in section.entries)}


def test_run_summary_and_leaderboard_give_identical_numbers(tmp_path: Path):
    """`gridbench run` prints stats.summarize of a run's results; the leaderboard's entry for
    that run, with the same seed, is the same numbers (one code path)."""
    db = write_synthetic_db(
        tmp_path / "r.sqlite",
        {
            "astar": Spec(success=0.97, info={"train_steps": 10}),
            "bfs": Spec(success=0.6, failure="too-long", reason="over the step limit"),
            "broken": Spec(broken=True),
        },
        scenarios=150,
    )
    write_synthetic_db(db, {"stopped": Spec()}, scenarios=150, stored=40, finished=False)
    for seed in (0, 5):
        board = _board(db, seed=seed)
        (section,) = board.sections
        with Store(db) as store:
            for e in section.entries:
                s = summarize(e.planner, store.results(e.run_id), seed=seed, n_boot=500)
                assert (s.success, s.accuracy) == (e.success, e.accuracy), e.label
                assert (s.time_median, s.time_p95) == (e.time_median, e.time_p95), e.label
                assert s.failures == e.failures and s.queries == e.queries
                assert {c: s.counters[c] for c in e.counters} == e.counters
        assert section.entries[0].success.n > 0


def test_empty_database_and_errors(tmp_path: Path):
    db = tmp_path / "empty.sqlite"
    Store(db).close()
    board = leaderboard.generate(db, tmp_path / "board", n_boot=100)
    assert board.sections == []
    assert "no results yet" in (tmp_path / "board" / "README.md").read_text()
    with pytest.raises(GridbenchError, match="no such results database"):
        leaderboard.load(tmp_path / "missing.sqlite")
    (tmp_path / "junk.sqlite").write_text("not a database")
    with pytest.raises(GridbenchError, match="junk.sqlite"):
        leaderboard.load(tmp_path / "junk.sqlite")


def test_cli(tmp_path: Path):
    db = write_synthetic_db(tmp_path / "r.sqlite", {"astar": Spec(), "bfs": Spec(success=0.5)})
    out = tmp_path / "lb"
    proc = run_cli("leaderboard", "--db", str(db), "--out", str(out), timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert (out / "index.html").is_file() and (out / "README.md").is_file()
    proc = run_cli("leaderboard", "--db", str(tmp_path / "nope.sqlite"), "--out", str(out))
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "no such results database" in proc.stderr


def test_identical_scenarios_sharing_an_id_are_not_missing_results(tmp_path: Path):
    """A suite can draw the same (map, start, goal) twice; the store keeps one result per id."""
    db = write_synthetic_db(tmp_path / "r.sqlite", {"a": Spec(), "b": Spec()}, stored=198)
    (section,) = _board(db).sections
    assert section.distinct == 198 and section.scenarios == 200
    assert all(e.complete and e.queries_text() == "198" for e in section.entries)
    assert "200 scenarios (198 distinct" in leaderboard.render_markdown(_board(db))


def test_run_and_stats_do_not_import_pandas_or_matplotlib():
    code = (
        "import sys, gridbench.cli, gridbench.runner, gridbench.stats; "
        "print(sorted(m for m in ('pandas', 'matplotlib') if m in sys.modules))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]"


def test_many_planners_and_a_broken_one(tmp_path: Path):
    specs = {f"p{k:02d}": Spec(success=0.3 + 0.05 * k) for k in range(11)}
    specs["broken"] = Spec(broken=True)
    db = write_synthetic_db(tmp_path / "r.sqlite", specs, scenarios=60)
    out = tmp_path / "board"
    (section,) = leaderboard.generate(db, out, n_boot=200).sections
    assert len(section.comparisons) == 3 * 66
    assert section.entries[-1].label == "broken"
    assert section.entries[-1].failures == {"error": 60}
    c = _comparison(section, "p00", "broken", "time")
    assert c.verdict == "p00 vs broken on time: no paired results" and not c.significant
    c = _comparison(section, "p00", "broken", "accuracy")
    assert c.verdict == "p00 vs broken on accuracy: no scenario both solved"
    # README.md: each planner against the next in the ranking; index.html: every pair.
    readme = (out / "README.md").read_text()
    pairs = readme.split("### Paired comparisons")[1].split("###")[0]
    assert "all 66 pairs are in index.html" in pairs
    assert len([ln for ln in pairs.splitlines() if ln.startswith("| ")]) == 2 + 3 * 11
    page = (out / "index.html").read_text()
    assert page.split('id="pairs-0"')[1].split("</table>")[0].count("<tr>") == 1 + 3 * 66


def test_numbers_have_three_significant_figures():
    from gridbench.leaderboard.tables import figures, rate

    cases = {1.0: "1.00", 0.0188745: "0.0189", 18.19: "18.2", 904.7: "905", 32187: "32,200"}
    cases |= {0.99999: "1.00", 9.9951: "10.0", 0.0: "0.00", math.nan: "n/a"}
    assert {x: figures(x) for x in cases} == cases
    # A rate below 1 never reads 1.00: one failure in 2 000 stays visible.
    assert [rate(x) for x in (1.0, 0.9995, 0.976, 0.9949)] == ["1.00", "0.9995", "0.976", "0.995"]


def test_overview_headline_and_compact_tables(tmp_path: Path):
    db = tmp_path / "r.sqlite"
    planners = {
        "astar": Spec(success=1.0, time_ms=0.02),
        "rrt": Spec(success=0.8, time_ms=3.0, expansions=0, samples=500),
        "pn-dqn": Spec(untrained=UNTRAINED),
    }
    write_synthetic_db(db, planners)
    other = {"astar": Spec(success=1.0), "pn-dqn": Spec(success=0.9, steps=7)}
    write_synthetic_db(db, other, suite="warehouse", suite_hash="77aa", scenarios=50)
    out = tmp_path / "board"
    board = leaderboard.generate(db, out, n_boot=300)
    synthetic, warehouse = board.sections

    overview = leaderboard.overview_table(board)
    assert overview.headers == ["planner", "synthetic", "warehouse"]
    cells = {row[0].text: row[1:] for row in overview.rows}
    assert list(cells) == ["astar", "pn-dqn", "rrt"]  # by mean rank (rank / ranked), then name
    assert [c.text for c in cells["pn-dqn"]][0] == "—"  # not trained for synthetic
    assert cells["rrt"][1].text == ""  # not run on warehouse
    astar = synthetic.entries[0]
    time_ms = leaderboard.tables.figures(astar.time_median.value * 1e3)
    assert cells["astar"][0].text == f"1.00 · {time_ms} ms" and cells["astar"][0].best
    assert not cells["rrt"][0].best and cells["pn-dqn"][1].text.endswith(" ms")

    # Only columns that say something; n/a, not zeros, for a counter a planner does not have.
    table = leaderboard.ranking_table(synthetic)
    assert table.headers == [
        "rank", "planner", "success", "accuracy", "time median ms", "time p95 ms",
        "undominated", "expansions", "samples", "failures",
    ]  # fmt: skip
    rows = {row[1].text: [c.text for c in row] for row in table.rows}
    assert rows["astar"][2] == "1.00" and rows["astar"][8] == "n/a"
    assert rows["rrt"][7] == "n/a" and rows["rrt"][8] == "500"
    for text in rows["rrt"][2:6]:
        digits = text.replace(".", "").lstrip("0")
        assert len(digits) == 3, text
    intervals = leaderboard.intervals_table(synthetic)
    assert intervals.headers[1] == "success [95% CI]" and len(intervals.rows) == 2

    failed = synthetic.entries[1].failures["no-path"]
    assert leaderboard.tables.headline(synthetic, str) == (
        f"Best on success (1.00): astar · fastest of them: astar, {time_ms} ms median · "
        f"most failures: rrt {failed} of 200 (no-path)."
    )
    assert leaderboard.tables.headline(warehouse, str).endswith(" 50 (no-path).")

    # README.md and index.html open with the overview and its plot; methods folded away.
    readme = (out / "README.md").read_text()
    top = readme.split("## synthetic")[0]
    assert "## Overview" in top and "| planner | synthetic | warehouse |" in top
    assert "| **1.00 · " in top and "![" in top and "(plots/overview.svg)" in top
    assert "<details><summary>Methods" in top and "Ranking, one criterion" in top
    assert readme.split("## synthetic")[1].lstrip().startswith("Best on success (1.00): astar")
    page = (out / "index.html").read_text()
    assert page.index('id="overview"') < page.index('id="ranking-0"')
    assert page.index("<details><summary>Methods") < page.index('id="s0"')
    assert b"success rate" in (out / "plots" / "overview.svg").read_bytes()


#: Two synthetic nodes of different hardware; on "old" every query takes SLOW times longer.
NODES = {
    "new": {"node": "new", "cpu": "Fast CPU", "cores": 8, "calibration_s": 0.0005},
    "old": {"node": "old", "cpu": "Slow CPU", "cores": 4, "calibration_s": 0.0025},
    # The old machine under the new one's name (a host replaced, its name kept).
    "renamed": {"node": "new", "cpu": "Slow CPU", "cores": 4, "calibration_s": 0.0025},
}
SLOW = 5.0


def _timed_db(path: Path, placement: dict[str, Any], scenarios: int = 200) -> Path:
    """Planners "a" (1 ms) and "b" (2 ms, so b / a = 2) on every scenario, each query timed on
    the node ``placement[planner](scenario index)`` names."""
    rng = np.random.default_rng(3)
    with Store(path) as store:
        for name, base_ms in (("a", 1.0), ("b", 2.0)):
            key = RunKey("timed", "suites/timed.yaml", "71e3d", name, {}, 0, scenarios)
            run_id = store.open_run(key, {"machine": {"node": "driver", "cpus": 2}})
            rows = []
            for i in range(scenarios):
                node = NODES[placement[name](i)]
                slow = SLOW if node["cpu"] == "Slow CPU" else 1.0
                rows.append(
                    {
                        "scenario_id": f"sc{i:05d}",
                        "scenario_index": i,
                        "success": True,
                        "status": "ok",
                        "reason": "",
                        "optimal": 10,
                        "path_length": 10,
                        "accuracy": 1.0,
                        "time_s": base_ms * slow / 1e3 * rng.lognormal(0.0, 0.1),
                        "expansions": 10,
                        "samples": 0,
                        "steps": 0,
                        "path": None,
                        "info": {},
                        "node": node,
                    }
                )
            store.add_results(run_id, rows)
            store.finish_run(run_id)
    return path


def test_time_comparisons_pair_only_scenarios_timed_on_the_same_node(tmp_path: Path):
    # Every scenario's planners on one node (what --executor ray does): nothing to flag.
    half = {p: (lambda i: "old" if i % 2 else "new") for p in ("a", "b")}
    (section,) = _board(_timed_db(tmp_path / "paired.sqlite", half)).sections
    time = _comparison(section, "a", "b", "time")
    assert 1.8 < time.effect.value < 2.2 and time.paired == 200 and time.cross_node == 0
    t = section.timing
    assert (t.node_count, t.classes, t.pairs, t.same_node, t.unpaired) == (2, 2, 200, 200, False)
    assert [(n.node, n.hardware, n.results) for n in t.nodes] == [
        ("new", "Fast CPU, 8 CPUs", 200),
        ("old", "Slow CPU, 4 CPUs", 200),
    ]
    assert t.nodes[1].calibration_s == pytest.approx(0.0025)
    assert "time median ms" in leaderboard.ranking_table(section).headers
    assert "every scenario's planners were timed on the same node" in leaderboard.render_markdown(
        _board(tmp_path / "paired.sqlite")
    )

    # b timed apart, half of it on the old node: only the other half pairs with a.
    apart = {"a": lambda i: "new", "b": lambda i: "old" if i % 2 else "new"}
    db = _timed_db(tmp_path / "apart.sqlite", apart)
    out = tmp_path / "board"
    board = leaderboard.generate(db, out, n_boot=300)
    (section,) = board.sections
    time = _comparison(section, "a", "b", "time")
    assert 1.8 < time.effect.value < 2.2 and time.paired == 100 and time.cross_node == 100
    t = section.timing
    assert (t.pairs, t.same_node, t.cross_class, t.unpaired) == (200, 100, 100, True)
    # Ignoring the nodes, the old node's share would double the ratio: sqrt(SLOW) ~ 2.2 times.
    with sqlite3.connect(db) as conn:
        times = conn.execute("SELECT run_id, time_s FROM results ORDER BY run_id, scenario_index")
        a, b = np.log([t for _, t in times]).reshape(2, 200)
    assert math.exp(np.mean(b - a)) > 1.8 * time.effect.value

    headers = leaderboard.ranking_table(section).headers
    assert "time median ms †" in headers and "time p95 ms †" in headers
    assert "time median ms [95% CI] †" in leaderboard.intervals_table(section).headers
    cells = {row[0].text: row[1] for row in leaderboard.overview_table(board).rows}
    assert cells["a"].text.endswith(" ms †")
    readme, page = (out / "README.md").read_text(), (out / "index.html").read_text()
    for text in (readme, page):
        assert "timed on 2 nodes (2 hardware classes)" in text
        assert "100 of 200 scenario pairs crossed nodes, 100 of them on different hardware" in text
        assert "the time comparisons use only the 100 pairs timed on the same node" in text
        assert "100 (100 timed on different nodes: left out)" in text
        assert "Slow CPU, 4 CPUs" in text
    comparisons = pd.read_csv(out / "comparisons.csv").set_index("metric")
    assert comparisons.loc["time", "cross_node"] == 100 and comparisons.loc["time", "paired"] == 100
    results = pd.read_csv(out / "results" / "timed.csv")
    b = results[results["planner"] == "b"].set_index("scenario_index")
    assert list(b.loc[[0, 1], "node"]) == ["new", "old"]
    assert list(b.loc[[0, 1], "cpu"]) == ["Fast CPU", "Slow CPU"]
    assert list(b.loc[[0, 1], "cores"]) == [8, 4]
    assert b.loc[1, "calibration_s"] == pytest.approx(0.0025)


def test_one_node_name_on_two_cpus_is_two_nodes(tmp_path: Path):
    # b timed apart, half of it on a slower machine that kept the hostname: those pairs cross.
    apart = {"a": lambda i: "new", "b": lambda i: "renamed" if i % 2 else "new"}
    (section,) = _board(_timed_db(tmp_path / "renamed.sqlite", apart)).sections
    time = _comparison(section, "a", "b", "time")
    assert 1.8 < time.effect.value < 2.2 and time.paired == 100 and time.cross_node == 100
    t = section.timing
    assert (t.node_count, t.pairs, t.same_node, t.unpaired) == (2, 200, 100, True)
    assert "timed on 2 nodes" in leaderboard.render_markdown(_board(tmp_path / "renamed.sqlite"))


def test_results_without_a_node_record_count_on_their_runs_machine(tmp_path: Path):
    db = write_synthetic_db(tmp_path / "r.sqlite", {"a": Spec(), "b": Spec()}, scenarios=50)
    (section,) = _board(db).sections
    t = section.timing
    assert [(n.node, n.hardware, n.results) for n in t.nodes] == [
        ("test-host", "unknown CPU, 2 CPUs", 100)
    ]
    assert math.isnan(t.nodes[0].calibration_s)
    assert not t.unpaired and _comparison(section, "a", "b", "time").paired == 50
    readme = leaderboard.render_markdown(_board(db))
    assert "· timed on 1 node" in readme and "†" not in readme.split("## synthetic")[1]
