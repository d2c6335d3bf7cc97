"""The leaderboard's preparation costs, undominated marks, preparation plot and not-applicable runs
(issue 36, item 4), on databases written by the real runner and on hand-built ones."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from gridbench import leaderboard, runner, stats
from gridbench.leaderboard import tables
from gridbench.maps.movingai import write_map
from gridbench.store import RunKey, Store
from gridbench.suite import load_suite

OCTILE_PLANNERS = ["astar", "jps-plus", "subgoal-graph", "bfs"]


def _write_suites(folder: Path) -> dict[str, Path]:
    """A generated octile suite (one map per scenario), a MovingAI octile suite on three maps
    (several queries per map) and a 4-connected suite (jps-plus does not apply to it)."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(7)
    maps = []
    for k in range(3):
        grid = rng.random((12 + 4 * k, 14)) < 0.15
        name = f"m{k}.map"
        write_map(folder / name, grid)
        maps.append(name)
    suites = {
        "octile": "name: tiny-octile\nmoves: octile\nseed: 3\ncount: 30\n"
        "map: {generator: random, size: 16, density: 0.2}\n",
        "movingai": f"name: tiny-movingai\nmoves: octile\nseed: 1\ncount: 24\n"
        f"map: {{source: movingai, files: {json.dumps(maps)}}}\n",
        "four": 'name: tiny-four\nmoves: "4"\nseed: 2\ncount: 12\n'
        "map: {generator: random, size: 10, density: 0.2}\n",
    }
    paths = {}
    for key, text in suites.items():
        paths[key] = folder / f"{key}.yaml"
        paths[key].write_text(text)
    return paths


@pytest.fixture(scope="module")
def real(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A database written by ``runner.run_suite`` and its leaderboard, written by
    ``leaderboard.generate`` (what ``gridbench leaderboard --db DB --out DIR`` calls)."""
    tmp = tmp_path_factory.mktemp("prepare")
    suites = _write_suites(tmp / "suites")
    db = tmp / "r.sqlite"
    with Store(db) as store:
        for key, planners in (
            ("octile", OCTILE_PLANNERS),
            ("movingai", ["astar", "jps-plus", "subgoal-graph"]),
            ("four", ["astar", "jps-plus"]),
        ):
            runner.run_suite(
                load_suite(suites[key]), planners, store, isolate=False, progress=False
            )
    out = tmp / "board"
    board = leaderboard.generate(db, out, n_boot=200)
    with Store(db, readonly=True) as store:
        preparations = store.preparations()
        runs = store.runs()
        results = {r["id"]: store.results(r["id"]) for r in runs}
    return {
        "db": db,
        "out": out,
        "board": board,
        "preparations": preparations,
        "runs": runs,
        "results": results,
        "summary": pd.read_csv(out / "summary.csv"),
    }


def _expected_costs(preparations: list[dict], run_id: int) -> tuple[float | None, float | None]:
    """Per map the median over its nodes' successful rows, then the median over maps."""
    per_map: dict[str, dict[str, list[float]]] = {}
    for p in preparations:
        if p["run_id"] != run_id or p["status"]:
            continue
        m = per_map.setdefault(p["map_id"], {"prepare_s": [], "index_bytes": []})
        for k in m:
            if p[k] is not None:
                m[k].append(float(p[k]))

    def median(key: str) -> float | None:
        maps = [float(np.median(m[key])) for m in per_map.values() if m[key]]
        return float(np.median(maps)) if maps else None

    return median("prepare_s"), median("index_bytes")


def _section(board: leaderboard.Leaderboard, suite: str) -> leaderboard.Section:
    return next(s for s in board.sections if s.suite == suite)


def test_preparation_columns_hold_the_medians_per_map(real: dict[str, Any]):
    board, preparations, summary = real["board"], real["preparations"], real["summary"]
    movingai = _section(board, "tiny-movingai")
    # Several queries share a map: three maps, one preparation per map per planner (one node).
    assert {e.planner: e.prepared_maps for e in movingai.entries} == {
        "astar": 3,
        "jps-plus": 3,
        "subgoal-graph": 3,
    }
    checked = 0
    for s in board.sections:
        for e in s.entries:
            prepare_s, index_bytes = _expected_costs(preparations, e.run_id)
            assert e.prepare_s == pytest.approx(prepare_s, rel=1e-12)
            assert e.index_bytes == pytest.approx(index_bytes, rel=1e-12)
            row = summary[summary["run_id"] == e.run_id].iloc[0]
            for column, expected in (("prepare_s", prepare_s), ("index_bytes", index_bytes)):
                if expected is None:
                    assert pd.isna(row[column])
                else:
                    assert row[column] == pytest.approx(expected, rel=1e-5)  # %.6g in the CSV
            checked += prepare_s is not None
    # jps-plus and subgoal-graph prepare on both octile suites (and report their index).
    prepared = {(s.suite, e.planner) for s in board.sections for e in s.entries if e.prepares}
    for suite in ("tiny-octile", "tiny-movingai"):
        assert {(suite, "jps-plus"), (suite, "subgoal-graph")} <= prepared
    assert checked >= 4

    # The ranking shows them beside planning time, readably; README and index.html alike.
    octile = _section(board, "tiny-octile")
    table = leaderboard.ranking_table(octile)
    i = table.headers.index("preparation / map")
    assert table.headers[i - 1].startswith("time p95 ms")
    assert table.headers[i + 1] == "index / map"
    jps = next(e for e in octile.entries if e.planner == "jps-plus")
    row = next(r for r in table.rows if r[1].text == "jps-plus")
    assert row[i].text == tables.duration_text(jps.prepare_s) and row[i].value == jps.prepare_s
    assert row[i + 1].text == tables.size_text(jps.index_bytes)
    assert row[i + 1].text.endswith(" kB")
    readme = (real["out"] / "README.md").read_text()
    page = (real["out"] / "index.html").read_text()
    for text in (readme, page):
        assert "preparation / map" in text and "index / map" in text
        assert tables.size_text(jps.index_bytes) in text
    assert "Preparation and index:" in readme and "Preparation and index:" in page


def _brute_force_undominated(real: dict[str, Any]) -> dict[int, bool]:
    """Every ranked run's undominated flag, from the store's rows alone."""
    figures: dict[tuple[str, str], dict[int, list[float]]] = {}
    for run in real["runs"]:
        rows = real["results"][run["id"]]
        if all(r["status"] in stats.IDLE for r in rows):
            continue
        ok = np.array([bool(r["success"]) for r in rows])
        acc = np.array([r["accuracy"] for r in rows if r["success"]], dtype=float)
        times = np.array([r["time_s"] for r in rows if r["time_s"] is not None], dtype=float)
        prepare_s, index_bytes = _expected_costs(real["preparations"], run["id"])
        costs = [
            -ok.mean(),
            -acc.mean() if acc.size else math.inf,
            float(np.median(times)) if times.size else math.inf,
            prepare_s or 0.0,
            index_bytes or 0.0,
            run["train_time_s"] or 0.0,
        ]
        figures.setdefault((run["suite"], run["suite_hash"]), {})[run["id"]] = costs

    def better(x: float, y: float) -> bool:  # level within a relative 1e-9
        return x < y if math.isinf(x) or math.isinf(y) else x < y - 1e-9 * max(abs(x), abs(y))

    flags = {}
    for runs in figures.values():
        for r, mine in runs.items():
            flags[r] = not any(
                not any(better(b, a) for a, b in zip(other, mine, strict=True))
                and any(better(a, b) for a, b in zip(other, mine, strict=True))
                for o, other in runs.items()
                if o != r
            )
    return flags


def test_undominated_in_summary_matches_a_brute_force_check(real: dict[str, Any]):
    summary = real["summary"]
    expected = _brute_force_undominated(real)
    ranked = summary[summary["rank"].notna()]
    assert set(ranked["run_id"]) == set(expected)
    got = dict(zip(ranked["run_id"], ranked["undominated"], strict=True))
    assert got == expected
    assert any(expected.values())
    # The written text is True / False (empty for runs that did not plan).
    raw = (real["out"] / "summary.csv").read_text().splitlines()
    column = raw[0].split(",").index("undominated")
    assert {line.split(",")[column] for line in raw[1:]} <= {"True", "False", ""}
    # The ranking marks the same entries.
    for s in real["board"].sections:
        table = leaderboard.ranking_table(s)
        k = table.headers.index("undominated")
        marks = {row[1].text: row[k].text for row in table.rows}
        assert marks == {e.label: "★" if expected[e.run_id] else "" for e in s.entries}


def test_preparation_plot_is_drawn_and_linked(real: dict[str, Any]):
    out, board = real["out"], real["board"]
    readme = (out / "README.md").read_text()
    page = (out / "index.html").read_text()
    for suite in ("tiny-octile", "tiny-movingai"):
        s = _section(board, suite)
        path = out / leaderboard.plot_file(s, "preparation")
        assert path.is_file() and "preparation" in s.plots
        svg = path.read_bytes()
        assert svg.startswith(b"<?xml") and b"preparation per map" in svg
        assert b"index per map" in svg
        for e in s.entries:
            if e.undominated:
                assert e.label.encode() in svg
        assert f"![preparation]({leaderboard.plot_file(s, 'preparation')})" in readme
        assert f'alt="{s.title}: preparation"' in page


def test_not_applicable_runs_are_listed_apart_with_their_reason(real: dict[str, Any]):
    board, out, summary = real["board"], real["out"], real["summary"]
    four = _section(board, "tiny-four")
    assert [e.planner for e in four.entries] == ["astar"]
    assert four.untrained == []
    (na,) = four.not_applicable
    assert na.planner == "jps-plus" and na.status == stats.NOT_APPLICABLE
    assert na.queries == 12 and "octile" in na.reason
    assert all("jps-plus" not in (c.a, c.b) for c in four.comparisons)

    readme = (out / "README.md").read_text()
    part = readme.split("## tiny-four")[1].split("\n## ")[0]
    assert "1 planners ranked, 1 not applicable to it" in part
    assert "### Not trained for this suite" not in part
    ranking = part.split("### Ranking")[1].split("###")[0]
    assert "jps-plus" not in ranking
    listed = part.split("### Does not apply to this suite")[1].split("###")[0]
    assert tables.NOT_APPLICABLE_NOTE in listed
    assert f"| jps-plus | {{}} | 12 | {tables.md_escape(na.reason)} |" in listed
    assert "gridbench train" not in listed and "train with" not in listed

    page = (out / "index.html").read_text()
    html_part = page.split("<h2><bdi>tiny-four</bdi></h2>")[1].split("</section>")[0]
    assert "<h3>Does not apply to this suite</h3>" in html_part
    assert "<h3>Not trained for this suite</h3>" not in html_part
    assert "why it does not apply" in html_part and "train with" not in html_part

    row = summary[(summary["suite"] == "tiny-four") & (summary["planner"] == "jps-plus")].iloc[0]
    assert pd.isna(row["rank"]) and pd.isna(row["undominated"]) and pd.isna(row["success"])
    assert json.loads(row["failures"]) == {stats.NOT_APPLICABLE: 12}
    failures = pd.read_csv(out / "failures.csv")
    assert stats.NOT_APPLICABLE not in set(failures["status"])
    # The overview says it does not apply there, and the plots leave it out.
    overview = leaderboard.overview_table(board)
    column = 1 + board.sections.index(four)
    cells = {row[0].text: row[column].text for row in overview.rows}
    assert cells["jps-plus"] == tables.NOT_APPLICABLE_CELL
    assert b"jps-plus" not in (out / leaderboard.plot_file(four, "intervals")).read_bytes()


def test_stats_treat_not_applicable_as_idle_and_untrained_as_before():
    rows = [
        {"success": False, "status": stats.NOT_APPLICABLE, "accuracy": None, "time_s": None}
    ] * 4
    s = stats.summarize("jps-plus", rows)
    assert s.not_applicable and s.idle and not s.untrained
    u = stats.summarize("dqn", [{**r, "status": stats.UNTRAINED} for r in rows])
    assert u.untrained and u.idle and not u.not_applicable
    ok = stats.summarize("astar", [{**r, "status": "ok", "success": True} for r in rows])
    assert not (ok.idle or ok.untrained or ok.not_applicable)


# --------------------------------------------------------------------------------------------
# A hand-built database: every figure chosen, so dominance is known


SCENARIOS = 40


def _hand_built(path: Path, specs: dict[str, dict[str, Any]]) -> Path:
    """One run per planner on the same ``SCENARIOS`` scenarios, every query solved optimally
    in ``time_ms``; ``preparations``: rows to store for the run (map, node, seconds, bytes,
    status); ``train_time_s``: the run's training record."""
    machine = {"node": "host", "system": "Linux", "cpus": 2}
    with Store(path) as store:
        for name, spec in specs.items():
            key = RunKey(
                "hand",
                "suites/hand.yaml",
                "abcd1234",
                name,
                {},
                0,
                SCENARIOS,
                train_time_s=spec.get("train_time_s"),
            )
            run_id = store.open_run(key, {"versions": {}, "git_commit": "", "machine": machine})
            solved = [spec.get("success", True) or i % 2 == 0 for i in range(SCENARIOS)]
            store.add_results(
                run_id,
                [
                    {
                        "scenario_id": f"sc{i:03d}",
                        "scenario_index": i,
                        "success": solved[i],
                        "status": "ok" if solved[i] else "no-path",
                        "reason": "" if solved[i] else "no path found",
                        "optimal": 10,
                        "path_length": 10 if solved[i] else None,
                        "accuracy": 1.0 if solved[i] else None,
                        "time_s": spec["time_ms"] / 1e3 * (1 + 0.01 * (i % 3)),
                        "expansions": 5,
                        "samples": 0,
                        "steps": 0,
                        "path": None,
                        "info": {},
                    }
                    for i in range(SCENARIOS)
                ],
            )
            store.add_preparations(
                run_id,
                [
                    {
                        "map_id": m,
                        "node": {"node": node, "cpu": "test CPU", "cores": 2},
                        "prepare_s": seconds,
                        "index_bytes": size,
                        "peak_bytes": 0,
                        "status": status,
                        "reason": "prepare() failed: boom" if status else "",
                    }
                    for m, node, seconds, size, status in spec.get("preparations", [])
                ],
            )
            store.finish_run(run_id)
    return path


def _prep(seconds: float, size: int) -> list[tuple]:
    """Three maps, prepared in ``seconds`` times 1, 2 and 10 (median 2x, mean 4.3x)."""
    return [(f"map{m}", "host", seconds * k, size, "") for m, k in enumerate((1, 2, 10))]


HAND = {
    # A and B: the same successes; B slower, slower to prepare and bigger: dominated by A.
    "a-index": {"time_ms": 1.0, "preparations": _prep(0.01, 1_000)},
    "b-dominated": {"time_ms": 2.0, "preparations": _prep(0.02, 2_000)},
    # The fastest, at a big price in preparation: undominated.
    "c-fast": {"time_ms": 0.5, "preparations": _prep(1.0, 3_300_000)},
    # No preparation (counts as 0): undominated; E the same but slower: dominated by D.
    "d-plain": {"time_ms": 3.0},
    # Level with D on everything: neither dominates the other.
    "d-twin": {"time_ms": 3.0},
    "e-slow-plain": {"time_ms": 4.0},
    # Fastest of all but trained for 100 s: undominated (nobody beats its time) and it
    # dominates nobody who has no training.
    "f-learner": {"time_ms": 0.1, "train_time_s": 100.0},
    # Half its queries fail: dominated by D (as fast, better on success), although it prepares
    # nothing.
    "g-failing": {"time_ms": 3.0, "success": False},
}
HAND_UNDOMINATED = {"a-index", "c-fast", "d-plain", "d-twin", "f-learner"}


def test_hand_built_dominance(tmp_path: Path):
    specs = dict(HAND)
    # a-index prepared map0 on three nodes (the map's figure is the median over them), and
    # failed on another node for map1 (left out).
    specs["a-index"] = {
        **HAND["a-index"],
        "preparations": [
            ("map0", "host", 0.001, 1_000, ""),
            ("map0", "other", 0.025, 1_000, ""),
            ("map0", "third", 0.1, 1_000, ""),
            ("map1", "host", 0.02, 1_000, ""),
            ("map1", "other", 500.0, 10**9, "timeout"),
            ("map2", "host", 0.1, 1_000, ""),
        ],
    }
    db = _hand_built(tmp_path / "hand.sqlite", specs)
    out = tmp_path / "board"
    board = leaderboard.generate(db, out, n_boot=200)
    (section,) = board.sections
    entries = {e.planner: e for e in section.entries}
    assert {p for p, e in entries.items() if e.undominated} == HAND_UNDOMINATED
    assert leaderboard.dominates(entries["a-index"], entries["b-dominated"])
    assert leaderboard.dominates(entries["d-plain"], entries["e-slow-plain"])
    assert leaderboard.dominates(entries["d-plain"], entries["g-failing"])
    assert not leaderboard.dominates(entries["f-learner"], entries["d-plain"])

    assert not leaderboard.dominates(entries["d-plain"], entries["d-twin"])
    assert not leaderboard.dominates(entries["d-twin"], entries["d-plain"])
    # A last-bit difference in accuracy (equally long octile paths summed in another order)
    # decides nothing.
    twin = entries["d-twin"]
    twin.accuracy = stats.Estimate(1.0 - 1e-13, 1.0, 1.0, twin.accuracy.n)
    assert not leaderboard.dominates(entries["d-plain"], twin)
    twin.accuracy = stats.Estimate(0.99, 0.99, 0.99, twin.accuracy.n)
    assert leaderboard.dominates(entries["d-plain"], twin)
    # What prepares nothing and trained for nothing counts 0 there.
    assert leaderboard.model.dominance_costs(entries["d-plain"])[3:] == (0.0, 0.0, 0.0)

    # a-index: map0 the median over its nodes (0.001, 0.025, 0.1) = 0.025 (their mean would
    # be 0.042); map1 0.02 (the timeout left out); map2 0.1: the median over maps is 0.025
    # (their mean would be 0.048). Index 1000 everywhere.
    a = entries["a-index"]
    assert a.prepare_s == pytest.approx(0.025) and a.index_bytes == 1_000
    assert entries["c-fast"].prepare_s == pytest.approx(2.0)
    assert a.prepared_maps == 3 and a.prepare_failures == 1
    assert entries["c-fast"].index_bytes == 3_300_000
    assert entries["d-plain"].prepare_s is None and not entries["d-plain"].prepares

    summary = pd.read_csv(out / "summary.csv").set_index("planner")
    assert {p for p in summary.index if summary.loc[p, "undominated"]} == HAND_UNDOMINATED
    assert summary.loc["b-dominated", "undominated"] == False  # noqa: E712 (a bool column)
    assert summary.loc["a-index", "prepare_s"] == pytest.approx(0.025)
    assert summary.loc["a-index", "index_bytes"] == 1_000
    assert summary.loc["a-index", "prepare_failures"] == 1
    assert pd.isna(summary.loc["d-plain", "prepare_s"])
    assert pd.isna(summary.loc["d-plain", "index_bytes"])
    assert summary.loc["f-learner", "train_time_s"] == 100.0

    table = leaderboard.ranking_table(section)
    rows = {row[1].text: row for row in table.rows}
    k = table.headers.index("undominated")
    i = table.headers.index("index / map")
    assert rows["b-dominated"][k].text == "" and rows["a-index"][k].text == "★"
    assert rows["c-fast"][i].text == "3.3 MB" and rows["d-plain"][i].text == "-"
    assert table.headers[table.headers.index("training") - 1] == "index / map"
    readme = (out / "README.md").read_text()
    page = (out / "index.html").read_text()
    for text in (readme, page):
        assert "undominated: no other entry of this suite is at least as good" in text
        assert "a missing preparation, index or training figure counts as 0" in text
    assert "| 3.3 MB |" in readme and "**★**" in readme
    assert (out / leaderboard.plot_file(section, "preparation")).is_file()


def test_no_preparation_columns_where_nothing_prepares(tmp_path: Path):
    specs = {k: v for k, v in HAND.items() if "preparations" not in v}
    db = _hand_built(tmp_path / "plain.sqlite", specs)
    out = tmp_path / "board"
    (section,) = leaderboard.generate(db, out, n_boot=100).sections
    headers = leaderboard.ranking_table(section).headers
    assert "preparation / map" not in headers and "index / map" not in headers
    assert "undominated" in headers
    assert "preparation" not in section.plots
    assert not (out / leaderboard.plot_file(section, "preparation")).exists()
    summary = pd.read_csv(out / "summary.csv")
    assert summary["prepare_s"].isna().all() and summary["index_bytes"].isna().all()
    assert "Preparation and index:" not in (out / "README.md").read_text()


def test_readable_sizes_and_durations():
    assert tables.size_text(512) == "512 B"
    assert tables.size_text(77_008) == "77 kB"
    assert tables.size_text(16_200) == "16.2 kB"
    assert tables.size_text(3_300_000) == "3.3 MB"
    assert tables.size_text(999_999) == "1 MB"
    assert tables.size_text(None) == "-"
    assert tables.duration_text(2.5e-5) == "25.0 µs"
    assert tables.duration_text(0.0125) == "12.5 ms"
    assert tables.duration_text(0.99996) == "1.00 s"
    assert tables.duration_text(150.0) == "2.50 min"
    assert tables.duration_text(None) == "-"
