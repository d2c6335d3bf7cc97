"""Shared test helpers: a throwaway third-party plugin distribution, and running the CLI."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_MOVINGAI = ROOT.parent / "shared" / "data" / "movingai"


def write_plugin(
    folder: Path, dist: str, entry_points: dict[str, str], source: str, version: str = "0.1"
) -> Path:
    """Install a fake distribution ``dist`` of ``version`` into ``folder`` (a sys.path entry): a
    module named ``dist`` with ``source`` and a dist-info that declares ``entry_points``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{dist}.py").write_text(textwrap.dedent(source))
    for old in folder.glob(f"{dist}-*.dist-info"):
        for child in old.iterdir():
            child.unlink()
        old.rmdir()
    info = folder / f"{dist}-{version}.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
    lines = "\n".join(f"{name} = {target}" for name, target in entry_points.items())
    (info / "entry_points.txt").write_text(f"[gridbench.planners]\n{lines}\n")
    return folder


def cli_env(*paths: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([*(str(p) for p in paths), env.get("PYTHONPATH", "")])
    env.pop("GRIDBENCH_DB", None)
    return env


def cli_command(*args: str) -> list[str]:
    """The argv that runs ``gridbench *args`` with this Python (for subprocess.Popen)."""
    return [sys.executable, "-m", "gridbench.cli", *args]


def wait_for_results(db: Path, at_least: int, timeout_s: float = 60.0) -> int:
    """Wait until ``db`` holds at least ``at_least`` results (a run writing it concurrently);
    returns how many it holds then."""
    import sqlite3
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        time.sleep(0.05)
        if not db.exists():
            continue
        try:
            with sqlite3.connect(db, timeout=5) as conn:
                stored = conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
        except sqlite3.OperationalError:
            continue
        if stored >= at_least:
            return stored
    raise AssertionError(f"fewer than {at_least} results in {db} after {timeout_s} s")


def run_cli(
    *args: str, env: dict[str, str] | None = None, cwd: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    return subprocess.run(
        cli_command(*args),
        capture_output=True,
        text=True,
        env=env or cli_env(),
        cwd=cwd or ROOT,
        timeout=timeout,
    )


def one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    """Assert the bad-input promise on a finished CLI process: exit 2, no traceback, one line on
    stderr (``gridbench: error: ...``) holding every needle; returns that line."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("gridbench: error: "), lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def write_suite(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path


#: Plugin source of ``oracle_walk(problem)``: a path down the oracle's distances (an optimal
#: planner for test plugins), with its imports; test plugins' sources begin with it.
ORACLE_WALK = """
from gridbench.moves import STEPS
from gridbench.oracle import distances


def oracle_walk(problem):
    cost = distances(problem.grid, problem.goal, problem.moves)
    cell, path = problem.start, [problem.start]
    while cell != problem.goal:
        r, c = cell
        options = [(r + dr, c + dc) for dr, dc in STEPS[problem.moves]
                   if 0 <= r + dr < cost.shape[0] and 0 <= c + dc < cost.shape[1]]
        cell = min(options, key=lambda x: cost[x])
        path.append(cell)
    return path
"""


#: A suite of three 8x8 random maps (the hostile-input tests' smallest run).
TINY_SUITE = """
name: tiny
seed: 3
count: 3
map: {generator: random, size: 8, density: [0.1, 0.3]}
scenario: {max_distance: 25}
budget: {time_s: 1.0, max_steps: 25}
"""


@pytest.fixture
def tiny_suite(tmp_path: Path) -> Path:
    return write_suite(tmp_path / "tiny.yaml", TINY_SUITE)


def clean(proc: subprocess.CompletedProcess, escapes: bool = True) -> None:
    """Assert a CLI process ended well: exit 0, no traceback and (``escapes``) no raw ESC."""
    assert proc.returncode == 0, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stdout + proc.stderr, proc.stderr
    if escapes:
        assert "\x1b" not in proc.stdout + proc.stderr


@pytest.fixture
def small_suite(tmp_path: Path) -> Path:
    return write_suite(
        tmp_path / "small.yaml",
        """
        name: small
        seed: 3
        count: 40
        map: {generator: random, size: 8, density: [0.1, 0.3]}
        scenario: {max_distance: 25}
        budget: {time_s: 1.0, max_steps: 25}
        """,
    )
