"""``gridbench run``'s summary and wording, through the CLI (issue 39, points 1, 6 and 7).

The summary is ordered and ranked as the leaderboard ranks (``leaderboard.model.rank``), prints
the leaderboard's significant figures and ends with its headline; without pandas it keeps the
``--planners`` order. "Most common failure" counts statuses first, then reasons within one.
"""

from __future__ import annotations

import re
import sqlite3
from pathlib import Path

from conftest import cli_env, one_line_error, run_cli, write_plugin, write_suite

from gridbench.stats import summarize

PLUGIN = """
from gridbench.api import PlanResult

_calls = [0]


def _shortest(grid, start, goal):
    from collections import deque

    before = {start: None}
    todo = deque([start])
    while todo:
        cell = todo.popleft()
        if cell == goal:
            path = []
            while cell is not None:
                path.append(cell)
                cell = before[cell]
            return path[::-1]
        r, c = cell
        for nxt in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if (0 <= nxt[0] < grid.shape[0] and 0 <= nxt[1] < grid.shape[1]
                    and not grid[nxt] and nxt not in before):
                before[nxt] = cell
                todo.append(nxt)
    return None


class Padder:
    '''Three queries given up with one reason, then valid paths padded past max_steps, each
    to another length (so each too-long reason differs).'''

    def plan(self, problem, budget, rng):
        k = _calls[0]
        _calls[0] += 1
        if k < 3:
            return PlanResult(path=None, failure="gave up")
        path = _shortest(problem.grid, problem.start, problem.goal)
        pad = [problem.start, path[1]] * (13 + 20 * k)
        return PlanResult(path=pad + path)


class Scribbler:
    '''Invalid paths: a step outside the grid, the same cell for 5 queries, another each else.'''

    def plan(self, problem, budget, rng):
        k = _calls[0]
        _calls[0] += 1
        row = 100 + (k if k < 36 else 0)
        return PlanResult(path=[problem.start, (row, 0), problem.goal])


class Quitter:
    def plan(self, problem, budget, rng):
        return PlanResult(path=None, failure="refuses on principle")


def make_padder(**config):
    '''Pads paths.'''
    return Padder()


def make_scribbler(**config):
    '''Leaves the grid.'''
    return Scribbler()


def make_quitter(**config):
    '''Never plans.'''
    return Quitter()
"""

POINTS = {
    "padder": "sumplug:make_padder",
    "scribbler": "sumplug:make_scribbler",
    "quitter": "sumplug:make_quitter",
    "broken": "brokenplug:make",
}


def _env(tmp_path: Path, *extra: Path) -> dict[str, str]:
    site = tmp_path / "site"
    write_plugin(site, "sumplug", {k: v for k, v in POINTS.items() if k != "broken"}, PLUGIN)
    write_plugin(site, "brokenplug", {"broken": POINTS["broken"]}, "import no_such_module_xyz\n")
    return cli_env(*extra, site)


def _run(tmp_path: Path, suite: Path, planners: str, *extra: Path, db: str = "r.sqlite"):
    return run_cli(
        "run",
        str(suite),
        "--planners",
        planners,
        "--db",
        str(tmp_path / db),
        "--no-progress",
        "--in-process",
        env=_env(tmp_path, *extra),
    )


def _table(stdout: str) -> tuple[list[str], list[list[str]]]:
    """The summary table's header and rows, as stripped cells."""
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if "success [95% CI]" in line)
    header = [c.strip() for c in lines[start].split(" | ")]
    rows = []
    for line in lines[start + 2 :]:
        if " | " not in line:
            break
        rows.append([c.strip() for c in line.split(" | ")])
    return header, rows


def _rows(db: Path, planner: str) -> list[dict]:
    with sqlite3.connect(db) as conn:
        conn.row_factory = sqlite3.Row
        return [
            dict(r)
            for r in conn.execute(
                "SELECT results.* FROM results JOIN runs ON runs.id = run_id WHERE planner = ?",
                (planner,),
            )
        ]


def test_the_summary_is_ranked_as_the_leaderboard_with_its_figures_and_headline(
    tmp_path, small_suite
):
    from gridbench.leaderboard.tables import figures, rate

    proc = _run(tmp_path, small_suite, "quitter,astar")
    assert proc.returncode == 0, proc.stderr
    header, rows = _table(proc.stdout)
    assert header[:2] == ["rank", "planner"]
    # quitter was asked for first; astar solves every query and leads.
    assert [(r[0], r[1]) for r in rows] == [("1", "astar"), ("2", "quitter")]
    astar = summarize("astar", _rows(tmp_path / "r.sqlite", "astar"))
    cells = dict(zip(header, rows[0], strict=True))
    assert cells["success [95% CI]"] == "1.00 [1.00, 1.00]"
    assert cells["accuracy [95% CI]"] == f"{rate(astar.accuracy.value)} [1.00, 1.00]"
    t = astar.time_median
    assert cells["time median ms [95% CI]"] == (
        f"{figures(t.value * 1e3)} [{figures(t.low * 1e3)}, {figures(t.high * 1e3)}]"
    )
    assert re.fullmatch(r"\d\.\d\d", cells["success [95% CI]"][:4])
    last = proc.stdout.rstrip().splitlines()[-1]
    assert last.startswith("Best on success (1.00): astar · fastest of them: astar, "), last
    assert "most failures: quitter 40 of 40 (no-path)." in last


def test_without_pandas_the_summary_keeps_the_planners_order_without_rank(tmp_path, small_suite):
    blocker = tmp_path / "nopandas"
    (blocker / "pandas").mkdir(parents=True)
    (blocker / "pandas" / "__init__.py").write_text("raise ImportError('no pandas here')\n")
    proc = _run(tmp_path, small_suite, "quitter,astar", blocker)
    assert proc.returncode == 0, proc.stderr
    header, rows = _table(proc.stdout)
    assert header[0] == "planner" and "rank" not in header
    assert [r[0] for r in rows] == ["quitter", "astar"]
    assert "Best on success" not in proc.stdout


def test_most_common_failure_counts_statuses_then_reasons(tmp_path, small_suite):
    proc = _run(tmp_path, small_suite, "padder")
    assert proc.returncode == 0, proc.stderr
    statuses = sorted(r["status"] for r in _rows(tmp_path / "r.sqlite", "padder"))
    assert statuses == ["no-path"] * 3 + ["too-long"] * 37
    line = next(x for x in proc.stdout.splitlines() if "most common failure" in x)
    assert line.startswith(
        "  padder: most common failure: too-long 37 of 40 failures (37 distinct reasons, "
        "e.g. path has "
    ), line

    proc = _run(tmp_path, small_suite, "scribbler,quitter", db="s.sqlite")
    assert proc.returncode == 0, proc.stderr
    lines = [x for x in proc.stdout.splitlines() if "most common failure" in x]
    assert (
        "  scribbler: most common failure: invalid-path 40 of 40 failures (36 distinct "
        "reasons, e.g. step 1 (100, 0) is outside the 8x8 grid)"
    ) in lines, lines
    assert "  quitter: most common failure: no-path 40 of 40 failures (refuses on principle)" in (
        lines
    )
    assert not any("(1 of" in x or "(5 of" in x for x in lines)


def test_wording_of_config_errors_and_skipped_planners(tmp_path):
    typo = write_suite(
        tmp_path / "typo.yaml",
        """
        name: typo
        count: 2
        map: {generator: random, size: 8}
        planners: {astar: {heurstic: 1}}
        """,
    )
    line = one_line_error(_run(tmp_path, typo, "astar"), "unknown config key 'heurstic'")
    assert "): unknown config key 'heurstic' for planner 'astar'" in line
    assert "planner unknown" not in line

    bad = write_suite(
        tmp_path / "bad.yaml",
        """
        name: bad
        count: 2
        map: {generator: random, size: 8}
        planners: {astar: {max_expansions: -1}}
        """,
    )
    line = one_line_error(_run(tmp_path, bad, "astar"), "planner 'astar': ", "max_expansions")
    assert "planner planner" not in line

    proc = _run(tmp_path, bad, "broken,quitter")
    assert proc.returncode == 0, proc.stderr
    assert "gridbench: skipping planner 'broken': unavailable: " in proc.stderr
    assert "no_such_module_xyz" in proc.stderr and "is unavailable" not in proc.stderr


def test_run_help_names_shipped_suites(tmp_path):
    proc = run_cli("run", "--help")
    assert proc.returncode == 0
    text = " ".join(proc.stdout.split())
    assert "a shipped suite's name (see `gridbench suites`) or a YAML file" in text


def test_suites_columns_fit_the_longest_names(tmp_path):
    folder = tmp_path / "suites"
    folder.mkdir()
    write_suite(folder / "a.yaml", "name: short\ncount: 2\nmap: {generator: random, size: 8}\n")
    write_suite(
        folder / "b.yaml",
        "name: a_suite_name_longer_than_sixteen\ncount: 2\nmap: {generator: maze, size: 9}\n",
    )
    proc = run_cli("suites", "--dir", str(folder))
    assert proc.returncode == 0, proc.stderr
    header, *lines = proc.stdout.splitlines()
    column = header.index("MAPS")
    kinds = {line.split()[1]: line.split()[2] for line in lines}
    assert kinds == {"short": "random", "a_suite_name_longer_than_sixteen": "maze"}
    for line in lines:
        kind = line.split()[2]
        assert line.index(f" {kind} ") + 1 == column, (header, line)
