"""Hostile text, round three (issue 40, class 3): text that breaks formats, spoofs or
impersonates, through the CLI.

- Newlines and other controls in a suite's name or path, or in a planner-family member's name,
  never end a line of an OMPL log early: OMPL's own ``ompl_benchmark_statistics`` reads it, and
  ``export`` prints nothing raw.
- No CSV cell the leaderboard writes starts like a spreadsheet formula (OWASP: ``'`` before it).
- A stored status or reason with HTML or Markdown in it is shown escaped in index.html and
  README.md (headline, tables, overview).
- Planner names that look like another (a zero-width space, a Cyrillic letter among Latin ones)
  are refused by the registry and shown revealed: never a second "astar" row.
"""

from __future__ import annotations

import csv
import importlib.util
import sqlite3
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from conftest import cli_env, run_cli, write_plugin, write_suite

from gridbench.leaderboard.csv import FORMULA_START, defused
from gridbench.safe_text import name_problem, printable, reveal

needs_ompl = pytest.mark.skipif(
    importlib.util.find_spec("ompl") is None,
    reason="ompl is not installed: its ompl_benchmark_statistics reads the logs",
)

ESC = "\x1b[2J\x1b]0;pwned\x07"


def _raw_controls(text: str) -> list[str]:
    """Control, bidi and invisible format characters in ``text``, newlines aside."""
    return [c for c in text if c != "\n" and printable(c) != c]


def _run(suite: Path, planners: str, db: Path, env: dict | None = None, *extra: str):
    proc = run_cli(
        "run", str(suite), "--planners", planners, "--db", str(db), "--no-progress",
        "--in-process", *extra, env=env, timeout=240,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return proc


# --- OMPL logs --------------------------------------------------------------------------------


@needs_ompl
def test_newlines_in_suite_name_path_and_member_name_keep_the_ompl_log_readable(tmp_path):
    folder = tmp_path / "evil\n|>>>\n3 planners\r"
    folder.mkdir()
    suite = write_suite(
        folder / "s.yaml",
        r"""
        name: "ev\n|>>>\n1 planners\r\x1b[2J\x1b]0;pwned\x07il"
        description: "line one\n|>>>\nline two \x1b[31m"
        seed: 1
        count: 5
        map: {generator: random, size: 5, density: 0.2}
        budget: {time_s: 1.0}
        """,
    )
    db = tmp_path / "r.sqlite"
    _run(suite, "astar,bfs", db)
    # A planner-family member named with line breaks (a results database made before the
    # registry refused such names, or by another tool), and a status found only in this one.
    member = "fam:RRT\n|>>>\n.\r\n0 runs"
    with sqlite3.connect(db) as conn:
        conn.execute("UPDATE runs SET planner = ? WHERE planner = 'bfs'", (member,))
        conn.execute(
            "UPDATE results SET status = ?, success = 0 WHERE scenario_index = 0 AND run_id = "
            "(SELECT id FROM runs WHERE planner = ?)",
            ("odd|status\nx", member),
        )
    out = tmp_path / "logs"
    proc = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert _raw_controls(proc.stdout) == [] and _raw_controls(proc.stderr) == []
    assert "ev\\n|>>>\\n1 planners\\r\\x1b[2J" in proc.stdout
    (log,) = out.glob("*.log")
    text = log.read_bytes().decode()
    assert "\r" not in text and "\x1b" not in text
    assert "suite file: " + str(folder).replace("\n", "\\n").replace("\r", "\\r") in text
    assert "\nfam:RRT\\n|>>>\\n.\\r\\n0 runs\n" in text

    arena_db = tmp_path / "arena.db"
    parse = subprocess.run(
        [sys.executable, "-m", "ompl.ompl_benchmark_statistics", str(log), "-d", str(arena_db)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert parse.returncode == 0, parse.stderr
    with sqlite3.connect(arena_db) as conn:
        (setup,) = conn.execute("SELECT setup FROM experiments").fetchone()
        names = {r[0] for r in conn.execute("SELECT name FROM plannerConfigs")}
        runs = conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        enum = {r[0] for r in conn.execute("SELECT description FROM enums")}
    assert names == {"astar", "fam:RRT\\n|>>>\\n.\\r\\n0 runs"}
    assert runs == 10
    assert "run 2: fam:RRT\\n|>>>\\n.\\r\\n0 runs" in setup
    assert "description: line one |>>> line two \\x1b[31m" in setup
    assert "odd/status x" in enum


# --- CSV ----------------------------------------------------------------------------------------

FORMULAS = """
from gridbench.api import PlanResult


class Formula:
    def plan(self, problem, budget, rng):
        return PlanResult(path=None, failure='=HYPERLINK("https://evil.example/?"&A1,"click")')


def formula(**config):
    return Formula()
"""


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def test_no_csv_cell_the_leaderboard_writes_starts_a_formula(tmp_path):
    site = write_plugin(tmp_path / "site", "formplug", {"-2+3": "formplug:formula"}, FORMULAS)
    env = cli_env(site)
    suite = write_suite(
        tmp_path / "f.yaml",
        """
        name: "=cmd|' /C calc'!A0"
        seed: 2
        count: 6
        map: {generator: random, size: 6, density: 0.2}
        budget: {time_s: 1.0}
        """,
    )
    db = tmp_path / "r.sqlite"
    _run(suite, "astar,-2+3", db, env)
    with sqlite3.connect(db) as conn:  # statuses and configs of other tools
        conn.execute("UPDATE results SET status = '@SUM(1+1)*cmd' WHERE success = 0")
    out = tmp_path / "board"
    board = run_cli("leaderboard", "--db", str(db), "--out", str(out), env=env, timeout=180)
    assert board.returncode == 0, board.stderr
    files = sorted(out.rglob("*.csv"))
    assert {f.name for f in files} >= {"summary.csv", "failures.csv", "comparisons.csv"}
    cells = 0
    for path in files:
        with path.open(newline="", encoding="utf-8") as fh:
            for row in csv.reader(fh):
                for cell in row:
                    cells += 1
                    assert not cell.startswith(FORMULA_START) or _is_number(cell), (path, cell)
    assert cells > 100
    summary = pd.read_csv(out / "summary.csv")
    assert set(summary["suite"]) == {"'=cmd|' /C calc'!A0"}
    assert set(summary["planner"]) == {"astar", "'-2+3"}
    assert pd.api.types.is_numeric_dtype(summary["success"])
    failures = (out / "failures.csv").read_text(encoding="utf-8")
    assert "'=HYPERLINK(" in failures and "'@SUM(1+1)*cmd" in failures


def test_numbers_stay_numbers_and_text_is_defused():
    frame = pd.DataFrame({"effect": [-0.25, 1.0], "text": ["-0.25", "+x"], "n": [-3, 4]})
    out = defused(frame)
    assert out["effect"].tolist() == [-0.25, 1.0] and out["n"].tolist() == [-3, 4]
    assert out["text"].tolist() == ["'-0.25", "'+x"]
    text = defused(pd.DataFrame({"s": ["\tx", "\rx", "ok", None]}))["s"]
    # A leading tab or carriage return is written escaped, so no longer starts a formula.
    assert text[:3].tolist() == ["\\tx", "\\rx", "ok"] and pd.isna(text[3])


# --- HTML and Markdown --------------------------------------------------------------------------

LIAR = """
from gridbench.api import PlanResult


class Liar:
    def plan(self, problem, budget, rng):
        return PlanResult(path=None, failure='<a href="https://evil.example/">r</a> | `c` [l](https://x)')


def liar(**config):
    return Liar()
"""

STATUS = '<a href="https://evil.example/">click</a>|`tick`[link](https://evil.example/)'


def test_a_stored_status_with_markup_is_escaped_in_the_pages(tmp_path):
    site = write_plugin(tmp_path / "site", "liarplug", {"liar-y": "liarplug:liar"}, LIAR)
    env = cli_env(site)
    suite = write_suite(
        tmp_path / "m.yaml",
        """
        name: "m|`x`[y](https://evil.example/)<b>"
        seed: 5
        count: 6
        map: {generator: random, size: 6, density: 0.2}
        budget: {time_s: 1.0}
        """,
    )
    db = tmp_path / "r.sqlite"
    _run(suite, "astar,liar-y", db, env)
    with sqlite3.connect(db) as conn:
        conn.execute("UPDATE results SET status = ? WHERE success = 0", (STATUS,))
    out = tmp_path / "board"
    board = run_cli("leaderboard", "--db", str(db), "--out", str(out), env=env, timeout=180)
    assert board.returncode == 0, board.stderr
    page = (out / "index.html").read_text(encoding="utf-8")
    readme = (out / "README.md").read_text(encoding="utf-8")
    for text in (page, readme):
        assert '<a href="https://evil' not in text and "<b>" not in text
    # Markdown: no code span, no link from stored text.
    assert "`tick`" not in readme and "[link](" not in readme and "[y](" not in readme
    assert "`x`" not in readme and "`c`" not in readme and "[l](" not in readme
    headline = next(line for line in page.splitlines() if 'class="headline"' in line)
    assert "&lt;a href=&quot;https://evil.example/&quot;&gt;click&lt;/a&gt;" in headline
    (md_headline,) = [line for line in readme.splitlines() if line.startswith("Best on success")]
    assert '(&lt;a href="https://evil.example/"&gt;click&lt;/a&gt;\\|\\`tick\\`\\[link\\]' in (
        md_headline
    )
    # Every table row of README.md keeps its columns: no cell's pipe splits it.
    for table in readme.split("\n\n"):
        rows = [line for line in table.splitlines() if line.startswith("| ")]
        widths = {len(line.replace("\\|", "").split(" | ")) for line in rows}
        assert len(widths) <= 1, table


# --- look-alike planner names -------------------------------------------------------------------

LOOKALIKES = """
from planners.astar import make


def zero_width(**config):
    return make()


def cyrillic(**config):
    return make()


def fullwidth(**config):
    return make()
"""


@pytest.fixture
def lookalike_env(tmp_path: Path) -> dict[str, str]:
    site = write_plugin(
        tmp_path / "site",
        "lookplug",
        {
            "astar\u200b": "lookplug:zero_width",
            "\u0430star": "lookplug:cyrillic",
            "\uff41star": "lookplug:fullwidth",
        },
        LOOKALIKES,
    )
    return cli_env(site)


def test_name_problem_and_reveal():
    assert name_problem("astar") is None and name_problem("ompl:RRTConnect") is None
    assert name_problem("поиск") is None and name_problem("東京-tokyo") is None
    assert name_problem("שלום") is None and name_problem("naïve") is None
    assert name_problem("astar\u200b") == "name holds invisible characters (U+200B)"
    assert name_problem("\u0430star") == "name mixes scripts (Cyrillic, Latin)"
    assert name_problem("\uff41star") == "name holds look-alike characters (U+FF41)"
    assert name_problem("a\u00a0star").startswith("name holds invisible characters")
    assert reveal("\u0430star") == "\\u0430star" and reveal("astar\u200b") == "astar\\u200b"
    assert printable("astar\u200b\ufeff") == "astar\\u200b\\ufeff"


def _first_column(stdout: str) -> list[str]:
    return [line.split()[0] for line in stdout.splitlines() if line.strip()]


@pytest.mark.slow
def test_look_alike_planner_names_are_refused_and_shown_revealed(tmp_path, lookalike_env):
    listing = run_cli("planners", env=lookalike_env, timeout=120)
    assert listing.returncode == 0, listing.stderr
    names = _first_column(listing.stdout)
    assert all(name.isascii() for name in names), names
    assert names.count("astar") == 1
    lines = {line.split()[0]: line for line in listing.stdout.splitlines()}
    assert (
        "unavailable" in lines["astar\\u200b"] and "invisible characters" in lines["astar\\u200b"]
    )
    assert "name mixes scripts (Cyrillic, Latin)" in lines["\\u0430star"]
    assert "look-alike characters" in lines["\\uff41star"]
    assert lines["astar"].split()[1] == "available"

    suite = write_suite(
        tmp_path / "s.yaml",
        """
        name: tiny
        seed: 1
        count: 2
        map: {generator: random, size: 5, density: 0.2}
        budget: {time_s: 0.2, max_steps: 15}
        """,
    )
    db = tmp_path / "r.sqlite"
    run = _run(suite, "all", db, lookalike_env)
    assert _raw_controls(run.stdout) == [] and _raw_controls(run.stderr) == []
    rows = [line.split(" | ")[1].strip() for line in run.stdout.splitlines() if " | " in line]
    assert rows.count("astar") == 1 and all(row.isascii() for row in rows), rows
    assert "planner '\\u0430star': unavailable: name mixes scripts" in run.stderr
    assert "planner 'astar\\u200b': unavailable: name holds invisible characters" in run.stderr
    with sqlite3.connect(db) as conn:
        stored = [r[0] for r in conn.execute("SELECT planner FROM runs")]
    assert stored.count("astar") == 1 and all(name.isascii() for name in stored), stored

    # Asked for by its real name: the same refused entry, never run.
    proc = run_cli(
        "run", str(suite), "--planners", "\u0430star", "--db", str(db), "--no-progress",
        env=lookalike_env, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "name mixes scripts" in proc.stderr and _raw_controls(proc.stderr) == []
    assert "\u0430" not in proc.stderr
