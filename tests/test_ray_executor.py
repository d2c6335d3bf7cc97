"""The Ray executor: same outcomes as the process pool, same failure records, and a Ray worker
killed mid-run costs nothing (its batch is retried once, then recorded as failed).

Each Ray instance takes a few seconds to start on two cores, so these tests are few: one
in-process instance for the comparison, and one per CLI run for the others.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, cli_env, run_cli, write_plugin, write_suite
from test_hostile import HOSTILE

from gridbench.runner import run_suite
from gridbench.store import Store
from gridbench.suite import load_suite

ray = pytest.importorskip("ray")
# Ray under load from other tests times out and mis-times: `make test` runs these after the
# others, alone (see the `alone` marker).
pytestmark = pytest.mark.alone

# A planner that kills the Ray worker running its task: its forkserver's parent. Every attempt of
# its batch dies the same way, so its queries end as recorded crashes after one retry.
KILLS_RAY_WORKER = """

class KillsRayWorker:
    def plan(self, problem, budget, rng):
        import signal

        with open(f"/proc/{os.getppid()}/stat") as fh:
            grandparent = int(fh.read().rsplit(")", 1)[1].split()[1])
        os.kill(grandparent, signal.SIGKILL)
        time.sleep(60)


kills_ray_worker = factory(KillsRayWorker)
"""

PLANNERS = {
    "h-sleeps": "sleeps",
    "h-segfaults": "segfaults",
    "h-slow": "slow",
    "h-killray": "kills_ray_worker",
}


@pytest.fixture
def ray_env(tmp_path: Path) -> dict[str, str]:
    site = write_plugin(
        tmp_path / "site",
        "rayplug",
        {k: f"rayplug:{v}" for k, v in PLANNERS.items()},
        HOSTILE + KILLS_RAY_WORKER,
    )
    return cli_env(site)


def _suite(tmp_path: Path, count: int, seed: int = 5, time_s: float = 0.2) -> Path:
    return write_suite(
        tmp_path / f"suite_{count}_{time_s}.yaml",
        f"""
        seed: {seed}
        count: {count}
        map: {{generator: random, size: 8, density: [0.1, 0.3]}}
        scenario: {{max_distance: 25}}
        budget: {{time_s: {time_s}, max_steps: 25}}
        """,
    )


def _rows(db: Path) -> list[tuple]:
    with sqlite3.connect(db) as conn:
        return conn.execute(
            "SELECT planner, scenario_index, scenario_id, success, status, path_length, path "
            "FROM results JOIN runs ON runs.id = run_id ORDER BY planner, scenario_index"
        ).fetchall()


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray instance of 2 CPUs for this module, quiet: RayPool uses it and leaves it up."""
    ray.init(
        address="local",
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        logging_level="ERROR",
    )
    yield
    ray.shutdown()


def test_ray_gives_the_scenarios_and_outcomes_of_the_process_pool(tmp_path, local_ray):
    # A time limit no plan() of A* comes near, even on two cores busy with a training beside
    # the tests (2 s was once exceeded there by a worker's first query): outcomes, not timing.
    suite = load_suite(_suite(tmp_path, 300, time_s=30.0))
    stored = {}
    # The process pool, Ray (isolated, the default) and Ray planning in its worker processes.
    for executor, isolate in (("local", True), ("ray", True), ("ray", False)):
        db = tmp_path / f"{executor}-{isolate}.sqlite"
        with Store(db) as store:
            outcomes = run_suite(
                suite,
                ["astar", "bfs"],
                store,
                workers=2,
                progress=False,
                isolate=isolate,
                executor=executor,
            )
            assert [o.new for o in outcomes] == [300, 300]
        stored[executor, isolate] = _rows(db)
    local = stored["local", True]
    expected = [(s.index, s.id) for s in suite.scenarios()]
    assert [(r[1], r[2]) for r in local if r[0] == "astar"] == expected
    assert sum(r[3] for r in local) == 600
    assert stored["ray", True] == local
    assert stored["ray", False] == local


def test_ray_records_hangs_crashes_and_dead_workers_and_the_run_completes(tmp_path, ray_env):
    suite = _suite(tmp_path, 2)
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run",
        str(suite),
        "--planners",
        "h-sleeps,h-segfaults,h-killray,astar",
        "--executor",
        "ray",
        "--workers",
        "2",
        "--grace",
        "0.5",
        "--db",
        str(db),
        "--no-progress",
        env=ray_env,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    by_planner: dict[str, set] = {}
    with sqlite3.connect(db) as conn:
        for planner, status, reason in conn.execute(
            "SELECT planner, status, reason FROM results JOIN runs ON runs.id = run_id"
        ):
            by_planner.setdefault(planner, set()).add((status, reason.split(" (")[0]))
    assert {p: {s for s, _ in v} for p, v in by_planner.items()} == {
        "h-sleeps": {"timeout"},
        "h-segfaults": {"crash"},
        "h-killray": {"crash"},
        "astar": {"ok"},
    }
    assert all("SIGSEGV" in r for _, r in by_planner["h-segfaults"])
    # Two attempts, both lost with their Ray worker: recorded as Ray's own error.
    assert all(r.startswith("Ray: ") for _, r in by_planner["h-killray"])
    assert len(_rows(db)) == 8


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(entry.name))
    return out


def _busy_ray_worker(root: int) -> int | None:
    """A descendant of ``root`` that is a Ray worker running ``plan_task`` (by its title)."""
    todo = [root]
    while todo:
        pid = todo.pop()
        try:
            title = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if title.startswith(b"ray::plan_task"):
            return pid
        todo.extend(_children(pid))
    return None


def _count(db: Path) -> int:
    try:
        with sqlite3.connect(db, timeout=5) as conn:
            return conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
    except sqlite3.OperationalError:
        return 0


@pytest.mark.slow
def test_killing_a_ray_worker_mid_run_loses_and_duplicates_nothing(tmp_path, ray_env):
    suite = _suite(tmp_path, 600, seed=8)
    reference = tmp_path / "reference.sqlite"
    proc = run_cli(
        "run", str(suite), "--planners", "h-slow", "--workers", "2", "--db", str(reference),
        env=ray_env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr

    db = tmp_path / "ray.sqlite"
    args = [sys.executable, "-m", "gridbench.cli", "run", str(suite), "--planners", "h-slow",
            "--executor", "ray", "--workers", "2", "--db", str(db), "--no-progress"]  # fmt: skip
    child = subprocess.Popen(
        args, env=ray_env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    killed = None
    deadline = time.monotonic() + 120
    while killed is None and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
        if _count(db) >= 50:
            killed = _busy_ray_worker(child.pid)
            if killed is not None:
                os.kill(killed, signal.SIGKILL)
    _, err = child.communicate(timeout=180)
    assert killed is not None, "no Ray worker was caught running a task"
    assert child.returncode == 0, err
    rows = _rows(db)
    assert 50 <= _count(db) == len(rows) == 600
    assert len({r[2] for r in rows}) == 600
    assert rows == _rows(reference)


def test_without_ray_the_option_says_how_to_install_it(tmp_path, small_suite):
    # A module named ``ray`` that fails to import stands for Ray not being installed.
    fake = tmp_path / "noray"
    fake.mkdir()
    (fake / "ray.py").write_text("raise ImportError(\"No module named 'ray'\")\n")
    proc = run_cli(
        "run", str(small_suite), "--executor", "ray", "--db", str(tmp_path / "r.sqlite"),
        env=cli_env(fake),
    )  # fmt: skip
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "pip install 'gridbench[ray]'" in proc.stderr
    assert not (tmp_path / "r.sqlite").exists()
