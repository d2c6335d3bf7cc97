"""Neural A* planning and training speed (run with --benchmark-only).

Planning: time per query on the shipped maze suite's problems (32 x 32, valid split), one
torch thread, encoder included: ``neural-astar`` at both precisions, the paper's vanilla A*
(``neural-astar-vanilla``) and gridbench's ``astar`` under moore, side by side (group
``neural-a-star-32x32-per-query``; test ids spell A* ``a-star`` so that ``-k astar`` selects
only ``test_bench_astar.py``). The issue's target is <= 2 ms per query for ``neural-astar``.
Training: one batch of 100 (encoder forward and backward, the compiled differentiable search at
tmax 25%, RMSprop step) at both training precisions; 50 epochs on 800 maps are 400 batches plus
50 validations (group ``neural-a-star-32x32-train-per-batch-of-100``).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from gridbench import registry  # noqa: E402
from gridbench.api import Budget, SuiteInfo  # noqa: E402
from gridbench.suite import load_suite  # noqa: E402
from tests.conftest import ROOT  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "planning-datasets"
SUITE = ROOT / "suites" / "planning" / "mazes_032_moore.yaml"
pytestmark = pytest.mark.skipif(
    not (DATA / "mazes_032_moore_c8.trainval.npz").is_file(), reason=f"no dataset at {DATA}"
)
MOORE = SuiteInfo(name="mazes", distribution={}, budget=Budget(), moves="moore")


@pytest.fixture(scope="module")
def problems():
    return [s.problem() for s in load_suite(SUITE, [DATA]).scenarios()[:200]]


@pytest.mark.parametrize(
    "name,config",
    [
        ("neural-astar", {"precision": "bfloat16"}),
        ("neural-astar", {"precision": "float32"}),
        ("neural-astar-vanilla", {}),
        ("astar", {}),
    ],
    ids=["neural-a-star-bf16", "neural-a-star-fp32", "vanilla-a-star", "grid-a-star"],
)
def test_plan_per_query(benchmark, problems, name, config):
    torch.set_num_threads(1)
    planner = registry.build(name, config, MOORE).planner
    rng = np.random.default_rng(0)
    cycle = itertools.cycle(problems)
    for p in problems[:20]:
        planner.plan(p, Budget(), rng)
    benchmark.group = "neural-a-star-32x32-per-query"
    benchmark.pedantic(
        lambda: planner.plan(next(cycle), Budget(), rng),
        rounds=400,
        iterations=1,
        warmup_rounds=10,
    )


@pytest.mark.parametrize("precision", ["bfloat16", "float32"])
def test_train_batch(benchmark, precision):
    from gridbench.maps.planning_dataset import read_planning_dataset
    from gridbench.scenarios.planning import draw_start
    from planners.neural_astar.encoder import CNNEncoder, batch_inputs
    from planners.neural_astar.train import CompiledSearch, demonstrations

    torch.set_num_threads(2)
    split = read_planning_dataset(DATA / "mazes_032_moore_c8.trainval.npz", "train")
    rng = np.random.default_rng(0)
    idx = np.arange(100)
    width = split.grids.shape[2]
    starts = np.array(
        [
            (lambda c: c[0] * width + c[1])(draw_start(split.distances[i], split.goal(i), rng))
            for i in idx
        ]
    )
    goals = np.array([split.goal(i)[0] * width + split.goal(i)[1] for i in idx])
    free = ~split.grids[idx]
    target = torch.from_numpy(
        demonstrations(np.where(np.isinf(split.distances[idx]), -1.0, split.distances[idx]), starts)
    ).reshape(100, -1)
    encoder = CNNEncoder()
    opt = torch.optim.RMSprop(encoder.parameters(), lr=1e-3)

    def step():
        with torch.autocast("cpu", torch.bfloat16, enabled=precision == "bfloat16"):
            x = batch_inputs(
                torch.from_numpy(free.astype(np.float32)),
                torch.from_numpy(starts),
                torch.from_numpy(goals),
            )
            phi = encoder(x)[:, 0]
        histories, _ = CompiledSearch.apply(phi.float(), free, starts, goals, 0.5, 256)
        loss = (histories - target).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    step()
    benchmark.group = "neural-a-star-32x32-train-per-batch-of-100"
    benchmark.pedantic(step, rounds=5, iterations=1)
