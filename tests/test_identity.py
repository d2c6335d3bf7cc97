"""A result belongs to the code that made it (issue 38 item 3): a run's identity holds the digest
of its planner's source, so editing a planner and running the same command plans again (an
unchanged copy, or an edit to another planner, reuses what is stored); and the commit recorded
with a run says ``-dirty`` when the checkout's tracked files differ from it."""

from __future__ import annotations

import json
import re
import shutil
import sqlite3
import subprocess
from pathlib import Path

import pytest
from conftest import ROOT, cli_env, run_cli, write_plugin

from gridbench import registry
from gridbench.runner import git_commit, provenance


def _identities(db: Path, planner: str) -> list[dict[str, str]]:
    with sqlite3.connect(db) as conn:
        rows = conn.execute(
            "SELECT planner_identity FROM runs WHERE planner = ? ORDER BY id", (planner,)
        ).fetchall()
    return [json.loads(text) for (text,) in rows]


def _results(db: Path) -> int:
    with sqlite3.connect(db) as conn:
        return conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]


@pytest.mark.slow
def test_editing_a_planner_plans_again_and_an_unchanged_copy_reuses(tmp_path, small_suite):
    # A copy of the built-in planners, imported in place of the checkout's (first on the path;
    # the command runs elsewhere, so the checkout's folder is not on sys.path).
    code, work = tmp_path / "code", tmp_path / "work"
    work.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "shipped")
    shutil.copytree(ROOT / "planners", code / "planners", ignore=ignore)
    env = cli_env(code)
    db = work / "r.sqlite"
    args = ("run", str(small_suite), "--planners", "astar", "--db", str(db), "--no-progress")

    first = run_cli(*args, env=env, cwd=work)
    assert first.returncode == 0, first.stderr
    assert "already in the database" not in first.stdout
    (identity,) = _identities(db, "astar")
    # The copy is the checkout's astar.py, byte for byte: the same digest as this process reads.
    assert identity == {
        "version": registry.version_of("astar"),
        "source": registry.source_digest("astar"),
    }
    assert re.fullmatch(r"[0-9a-f]{16}", identity["source"])

    # Unchanged (another planner's module edited): the same run, nothing planned.
    other = code / "planners" / "qlearning.py"
    other.write_text(other.read_text() + "\n# a comment added to another planner\n")
    again = run_cli(*args, env=env, cwd=work)
    assert again.returncode == 0, again.stderr
    assert "astar: 40 results already in the database, 0 new" in again.stdout
    assert len(_identities(db, "astar")) == 1 and _results(db) == 40

    astar = code / "planners" / "astar.py"
    astar.write_text(astar.read_text() + "\n# a comment: the code that made the results changed\n")
    edited = run_cli(*args, env=env, cwd=work)
    assert edited.returncode == 0, edited.stderr
    assert "already in the database" not in edited.stdout
    old, new = _identities(db, "astar")
    assert old["version"] == new["version"] and old["source"] != new["source"]
    assert _results(db) == 80


def test_the_source_of_each_kind_of_planner(tmp_path, monkeypatch):
    def rels(module: str) -> list[str]:
        return [rel for rel, _ in registry.source_files(module)]

    assert rels("planners.astar") == ["planners/astar.py"]
    assert rels("planners.ompl") == ["planners/ompl.py"]
    assert rels("gridbench.gppc") == ["gridbench/gppc.py", "gridbench/gppc_driver/main.cpp"]
    # A module of a package below the top level: every .py of that package.
    dqn = ROOT / "planners" / "dqn"
    expected = sorted(f"planners/dqn/{p.relative_to(dqn).as_posix()}" for p in dqn.rglob("*.py"))
    assert rels("planners.dqn.planner") == expected and "planners/dqn/config.py" in expected
    assert registry.source_module("dqn") == "planners.dqn.planner"
    assert registry.source_module("ompl:RRTConnect") == "planners.ompl"
    assert registry.source_digest("bfs") == registry.source_digest("astar")  # one module

    # A third-party planner in a single module: that file, once per process.
    site = write_plugin(tmp_path / "site", "tpidplug", {"tp": "tpidplug:make"}, "X = 1\n")
    monkeypatch.syspath_prepend(str(site))
    assert registry.source_files("tpidplug") == [("tpidplug.py", site / "tpidplug.py")]
    before = registry._module_digest("tpidplug")
    (site / "tpidplug.py").write_text("X = 2\n")
    assert registry._module_digest("tpidplug") == before  # cached for the process
    registry.refresh()
    assert registry._module_digest("tpidplug") != before


def test_a_built_planner_is_identified_by_version_and_source():
    built = registry.build("astar")
    assert built.identity == {
        "version": registry.version_of("astar"),
        "source": registry.source_digest("astar"),
    }


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=repo, check=True, capture_output=True, text=True
    ).stdout.strip()


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    repo = tmp_path / "checkout"
    (repo / "pkg").mkdir(parents=True)
    (repo / "pkg" / "code.py").write_text("X = 1\n")
    _git(repo, "init", "-q")
    _git(repo, "add", "pkg/code.py")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@example.com", "commit", "-qm", "one")
    return repo


def test_the_recorded_commit_says_dirty_when_tracked_files_changed(repo):
    head = _git(repo, "rev-parse", "HEAD")
    assert git_commit(repo / "pkg") == head
    (repo / "pkg" / "notes.txt").write_text("untracked\n")  # not the code that ran
    assert git_commit(repo / "pkg") == head
    (repo / "pkg" / "code.py").write_text("X = 2\n")
    assert git_commit(repo / "pkg") == f"{head}-dirty"
    _git(repo, "add", "pkg/code.py")  # staged, not committed: still not the commit
    assert git_commit(repo / "pkg") == f"{head}-dirty"


def test_no_commit_outside_a_checkout(tmp_path):
    assert git_commit(tmp_path) == ""


def test_provenance_records_this_checkout_dirty_aware():
    import gridbench

    recorded = provenance()["git_commit"]
    assert recorded == git_commit(Path(gridbench.__file__).parent)
    if recorded:
        assert re.fullmatch(r"[0-9a-f]{40}(-dirty)?", recorded), recorded
