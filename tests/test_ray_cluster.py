"""Fair timings on a Ray cluster: every planner's query for a scenario is timed on one node, each
result records its node, and the leaderboard pairs planning times only on the same node.

The cluster is two Ray nodes on this machine (``ray.cluster_utils.Cluster``, bound to
127.0.0.1), named ``fast`` (one CPU) and ``slow`` (two) through ``$GRIDBENCH_NODE``; on ``slow``
the test planners wait ``SLOWDOWN`` times longer, as on a slower machine. Starting it takes a
few seconds on two cores, so one cluster, and one connection to it, serves the module: the Ray
workers that a sweep starts serve the next one.
"""

from __future__ import annotations

import math
import os
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from conftest import write_plugin, write_suite

from gridbench import registry
from gridbench.api import Budget
from gridbench.execution.ray_pool import scenario_batches
from gridbench.execution.worker import NODE_ENV, PlanJob, Query
from gridbench.leaderboard.load import load
from gridbench.leaderboard.model import build
from gridbench.leaderboard.tables import render_markdown
from gridbench.runner import run_suite
from gridbench.store import Store
from gridbench.suite import load_suite

ray = pytest.importorskip("ray")
# Ray under load from other tests times out and mis-times: `make test` runs these after the
# others, alone (see the `alone` marker).
pytestmark = pytest.mark.alone

#: How many times longer the test planners wait on the slow node.
SLOWDOWN = 4
#: What the test planners wait per query on a normal node: pace-2 twice what pace-1 waits
#: (long enough that a loaded machine's late wake-ups barely move the ratio).
PACES = {"pace-1": 0.02, "pace-2": 0.04}

# A* paths, each query padded to a fixed wait that the node's PACE_SLOWDOWN stretches.
PACED = """
import os
import time

from planners.astar import make as astar


class Paced:
    def __init__(self, wait_s):
        self.astar = astar()
        self.wait_s = wait_s * float(os.environ.get("PACE_SLOWDOWN", "1"))

    def plan(self, problem, budget, rng):
        result = self.astar.plan(problem, budget, rng)
        time.sleep(self.wait_s)
        return result


def pace_1():
    return Paced({pace_1})


def pace_2():
    return Paced({pace_2})
""".format(pace_1=PACES["pace-1"], pace_2=PACES["pace-2"])


def test_scenario_batches_keep_every_planners_query_for_a_scenario_together():
    grid = np.zeros((2, 2), dtype=bool)
    job = PlanJob("astar", {}, Budget(time_s=1.0), 0)

    def queries(indices):
        return [Query(i, f"s{i}", grid, (0, 0), (1, 1)) for i in indices]

    # A resumed run: the second planner still needs scenario 1, which the first one has.
    work = [(job, queries([0, 2, 3, 4])), (job, queries([0, 1, 2, 3, 4]))]
    batches = scenario_batches(work, 4)
    shape = [[(k, [q.index for q in qs]) for k, qs in b.parts] for b in batches]
    assert shape == [
        [(0, [0]), (1, [0, 1])],
        [(0, [2, 3]), (1, [2, 3])],
        [(0, [4]), (1, [4])],
    ]
    # One job: consecutive slices, as batches by planner always were.
    one = scenario_batches([(job, queries(range(7)))], 3)
    assert [[q.index for q in b.parts[0][1]] for b in one] == [[0, 1, 2], [3, 4, 5], [6]]


def _node(name: str, site: Path, cpus: int, slowdown: float = 1) -> dict:
    env = {
        NODE_ENV: name,
        "PACE_SLOWDOWN": str(slowdown),
        "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]),
    }
    return {"num_cpus": cpus, "node_ip_address": "127.0.0.1", "env_vars": env}


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """The address of a two-node cluster (``fast``, and ``slow``) whose nodes and this
    process find the test planners."""
    from ray._private import ray_constants
    from ray.cluster_utils import Cluster

    site = write_plugin(
        tmp_path_factory.mktemp("site"),
        "paced",
        {name: f"paced:{name.replace('-', '_')}" for name in PACES},
        PACED,
    )
    with pytest.MonkeyPatch.context() as patch:
        # Ray takes the driver's own address from its network interface, not 127.0.0.1
        # where the nodes are bound, unless told this machine is no cluster.
        patch.setattr(ray_constants, "ENABLE_RAY_CLUSTER", False)
        patch.syspath_prepend(str(site))
        registry.refresh()
        nodes = Cluster(
            initialize_head=True, enable_token_auth=False, head_node_args=_node("fast", site, 1)
        )
        try:
            # Three CPUs: the slow node then plans about a third of the tasks, not a fifth.
            nodes.add_node(**_node("slow", site, 3, SLOWDOWN))
            nodes.wait_for_nodes()
            ray.init(
                address=nodes.address,
                include_dashboard=False,
                log_to_driver=False,
                logging_level="ERROR",
            )
            yield nodes.address
        finally:
            if ray.is_initialized():
                ray.shutdown()
            nodes.shutdown()
            registry.refresh()


def _suite(tmp_path: Path, count: int) -> Path:
    return write_suite(
        tmp_path / "suite.yaml",
        f"""
        name: paced
        seed: 11
        count: {count}
        map: {{generator: random, size: 8, density: [0.1, 0.3]}}
        scenario: {{max_distance: 25}}
        budget: {{time_s: 30.0, max_steps: 25}}
        """,
    )


def _results(db: Path, attempt: int = 0) -> dict[tuple[str, int], tuple]:
    """(planner, scenario index) -> (success, path length, path, time, node), of the runs'
    ``attempt``."""
    with sqlite3.connect(db) as conn:
        rows = conn.execute(
            "SELECT planner, scenario_index, success, path_length, path, time_s, nodes.name "
            "FROM results JOIN runs ON runs.id = run_id LEFT JOIN nodes ON nodes.id = node_id "
            "WHERE attempt = ?",
            (attempt,),
        ).fetchall()
    return {(r[0], r[1]): r[2:] for r in rows}


def _time_comparison(db: Path, a: str, b: str):
    """The leaderboard's time comparison of ``a`` and ``b`` (ranked either way), as the ratio
    of b's time to a's, and the section's timing."""
    board = build(*load(db), n_boot=200)
    (section,) = board.sections
    (c,) = [c for c in section.comparisons if c.metric == "time" and {c.a, c.b} == {a, b}]
    ratio = c.effect.value if c.a == a else 1.0 / c.effect.value
    return ratio, c, section, board


@pytest.mark.slow
def test_a_slow_node_leaves_the_paired_time_comparison_as_it_is(tmp_path, cluster, monkeypatch):
    count = 40
    suite = load_suite(_suite(tmp_path, count))
    planners = ["astar", "bfs", *PACES]
    local_db, db = tmp_path / "local.sqlite", tmp_path / "cluster.sqlite"
    with Store(local_db) as store:
        run_suite(suite, ["astar", "bfs"], store, workers=2, progress=False)
    with Store(db) as store:
        outcomes = run_suite(
            suite, planners, store, workers=4, progress=False, executor="ray", ray_address=cluster
        )
    assert [o.new for o in outcomes] == [count] * len(planners)

    # Outcomes on the cluster are the local pool's (the paced planners return A*'s paths).
    local, paired = _results(local_db), _results(db)
    for (planner, i), (success, length, path, *_) in paired.items():
        expected = local["astar" if planner in PACES else planner, i]
        assert (success, length, path) == expected[:3]

    # Every planner's query for a scenario was timed on one node, and both nodes timed some.
    node = {i: {paired[p, i][4] for p in planners} for i in range(count)}
    assert all(len(on) == 1 for on in node.values())
    on_slow = [i for i in range(count) if node[i] == {"slow"}]
    assert 0 < len(on_slow) < count, "Ray planned every scenario on one node"

    # So the slow node slows both paced planners of a scenario alike: pace-2 takes twice
    # pace-1's time, on every pair the comparison uses.
    ratio, c, section, _ = _time_comparison(db, "pace-1", "pace-2")
    assert 1.5 < ratio < 2.5 and c.paired == count and c.cross_node == 0
    assert section.timing.node_count == 2 and not section.timing.unpaired

    # Timed apart: pace-2 once more (a new attempt), alone on the fast node (here, in this
    # process), as when a planner's times come from a separate sweep on another machine.
    monkeypatch.setenv(NODE_ENV, "fast")
    with Store(db) as store:
        run_suite(suite, ["pace-2"], store, isolate=False, progress=False, rerun=True)
    apart = {i: r for (_, i), r in _results(db, attempt=1).items()}
    assert {r[4] for r in apart.values()} == {"fast"}

    # Paired on the node, the comparison still finds 2: it leaves out the scenarios pace-1
    # planned on the slow node. Unpaired, they would pull the ratio down by the slowdown.
    ratio, c, section, board = _time_comparison(db, "pace-1", "pace-2 attempt 1")
    assert c.paired == count - len(on_slow) and c.cross_node == len(on_slow)
    assert 1.5 < ratio < 2.5
    logs = [math.log(apart[i][3] / paired["pace-1", i][3]) for i in range(count)]
    unpaired = math.exp(sum(logs) / count)
    assert unpaired == pytest.approx(ratio / SLOWDOWN ** (len(on_slow) / count), rel=0.1)
    assert unpaired < ratio

    # And the page says so, beside the time columns.
    assert section.timing.unpaired and section.timing.cross_class == 0
    page = render_markdown(board)
    assert "time median ms †" in page and "timed on 2 nodes (1 hardware class)" in page
    assert "the time comparisons use only the" in page
    assert f"({len(on_slow)} timed on different nodes: left out)" in page
