"""Neural A*: the compiled search against the differentiable one, its gradient against autograd,
the original checkpoint's figures, path validity, the planner's refusals, and the trainer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import ROOT, run_cli  # noqa: E402

from gridbench.api import Budget, NotApplicable, Problem, SuiteInfo  # noqa: E402
from gridbench.errors import GridbenchError  # noqa: E402
from gridbench.maps.planning_dataset import read_planning_dataset  # noqa: E402
from gridbench.metrics import path_cost, validate_path  # noqa: E402
from gridbench.oracle import distances  # noqa: E402
from gridbench.stats import search_efficiency  # noqa: E402
from gridbench.suite import load_suite  # noqa: E402
from gridbench.training import spec_for  # noqa: E402
from planners.neural_astar import checkpoint  # noqa: E402
from planners.neural_astar.differentiable import backtrack, differentiable_astar  # noqa: E402
from planners.neural_astar.encoder import batch_inputs  # noqa: E402
from planners.neural_astar.planner import NeuralAstar, make, make_vanilla  # noqa: E402
from planners.neural_astar.search import search, search_batch  # noqa: E402
from planners.neural_astar.train import (  # noqa: E402
    CompiledSearch,
    demonstrations,
    dihedral,
    validation_problems,
)

DATA = ROOT.parent / "shared" / "data" / "planning-datasets"
MAZES = DATA / "mazes_032_moore_c8.trainval.npz"
ORIGINAL = DATA / "neural-astar-cnn-mazes_032_moore_c8-epoch33.ckpt"
needs_data = pytest.mark.skipif(
    not (MAZES.is_file() and ORIGINAL.is_file()), reason=f"planning datasets not found at {DATA}"
)
MOORE = SuiteInfo(name="t", distribution={}, budget=Budget(), moves="moore")
MAZE_SUITE = ROOT / "suites" / "planning" / "mazes_032_moore.yaml"


@pytest.fixture(scope="module")
def valid():
    """The shipped maze suite's 500 problems (valid split, 5 starts per map)."""
    return validation_problems(spec_for(load_suite(MAZE_SUITE, [DATA])).dataset, seed=0, per_map=5)


@pytest.fixture(scope="module")
def original_phi(valid):
    """The original checkpoint's guidance maps on those problems (float32 encoder)."""
    encoder, _ = checkpoint.build_encoder(ORIGINAL)
    free = torch.from_numpy(valid.free.astype(np.float32))
    with torch.no_grad():
        x = batch_inputs(free, torch.from_numpy(valid.starts), torch.from_numpy(valid.goals))
        return encoder(x)[:, 0].double().numpy()


def _random_problems(n: int, size: int, seed: int):
    rng = np.random.default_rng(seed)
    frees, starts, goals = [], [], []
    while len(frees) < n:
        grid = rng.random((size, size)) < 0.3
        cells = np.flatnonzero(~grid.ravel())
        s, g = rng.choice(cells, 2, replace=False)
        if np.isfinite(distances(grid, divmod(int(g), size), "moore").ravel()[s]):
            frees.append(~grid)
            starts.append(s)
            goals.append(g)
    return np.stack(frees), np.array(starts), np.array(goals)


@needs_data
@pytest.mark.slow
def test_compiled_search_equals_differentiable_search_on_the_valid_split(valid, original_phi):
    """Same path and same expansions on every problem, for the original weights and for vanilla
    A* (phi = 1): tie-breaking included (least f, then lowest cell index)."""
    n, width = len(valid), valid.free.shape[2]
    for phi in (original_phi, valid.free.astype(np.float64)):
        out = differentiable_astar(
            torch.from_numpy(phi), torch.from_numpy(valid.free.astype(np.float64)),
            torch.from_numpy(valid.starts), torch.from_numpy(valid.goals),
        )
        assert bool(out.solved.all())
        for i in range(n):
            s, t = int(valid.starts[i]), int(valid.goals[i])
            path, expansions, history = search(
                valid.free[i], phi[i], divmod(s, width), divmod(t, width)
            )
            assert expansions == int(out.expansions[i]), i
            assert path == backtrack(out.parents[i], s, t, width), i
            assert np.array_equal(history.ravel(), out.histories[i].numpy() > 0.5), i


def test_compiled_gradient_equals_autograd_through_the_torch_search():
    """The compiled backward (a replay of each search) is the gradient autograd takes through
    the batched torch search, post-solve selections of early-solved problems included."""
    free, starts, goals = _random_problems(12, 12, seed=3)
    phi = torch.rand(12, 12, 12, dtype=torch.float64, requires_grad=True)
    target = torch.rand(12, 144, dtype=torch.float64)
    out = differentiable_astar(
        phi, torch.from_numpy(free.astype(np.float64)), torch.from_numpy(starts),
        torch.from_numpy(goals), limit=40,
    )
    (out.histories - target).abs().mean().backward()
    expected = phi.grad.clone()
    phi.grad = None
    histories, counts = CompiledSearch.apply(phi, free, starts, goals, 0.5, 40)
    assert torch.equal(histories, out.histories.detach())
    # Some problems are solved before the batch's last: their post-solve selections count too.
    from planners.neural_astar.search import post_solve_steps

    assert (post_solve_steps(out.expansions.numpy(), 40) > 0).sum() >= 3
    (histories - target).abs().mean().backward()
    assert expected.abs().max() > 0
    torch.testing.assert_close(phi.grad, expected, rtol=1e-9, atol=1e-15)


@needs_data
def test_original_checkpoint_reproduces_the_published_figures(valid, original_phi):
    """The original implementation measured Opt 0.822, Exp 0.458 (Hmean 0.588) on a draw of 5
    starts per valid map; ours draws its own 500 starts, so the figures agree within sampling
    noise (binomial s.e. of Opt ~0.017 on 500 problems), not exactly."""
    width = valid.free.shape[2]
    ones = valid.free.astype(np.float64)
    na, va = [], []
    for i in range(len(valid)):
        s, t = divmod(int(valid.starts[i]), width), divmod(int(valid.goals[i]), width)
        na.append(search(valid.free[i], original_phi[i], s, t)[:2])
        va.append(search(valid.free[i], ones[i], s, t)[:2])
    length = np.array([len(p) for p, _ in na], dtype=float)
    ref = np.array([len(p) for p, _ in va], dtype=float)
    m = search_efficiency(length, [e for _, e in na], ref, [e for _, e in va])
    assert abs(m["opt"] - 0.822) < 0.05
    assert abs(m["exp"] - 0.458) < 0.04
    assert abs(m["hmean"] - 0.588) < 0.04
    assert abs(np.mean([e for _, e in va]) - 157.9) < 10


@needs_data
@pytest.mark.parametrize("encoder", ["cnn", "none"])
def test_planner_paths_are_valid_and_never_shorter_than_the_optimum(encoder):
    suite = load_suite(ROOT / "suites" / "planning" / "mazes_032_moore.yaml", [DATA])
    config = {"checkpoint": str(ORIGINAL)} if encoder == "cnn" else {}
    built = (make if encoder == "cnn" else make_vanilla)(MOORE, **config)
    planner = built.planner
    rng = np.random.default_rng(0)
    longer = 0
    for sc in suite.scenarios()[:200]:
        res = planner.plan(sc.problem(), Budget(), rng)
        assert res.path is not None
        validate_path(sc.grid, res.path, sc.start, sc.goal, moves="moore")
        cost = path_cost(res.path, "moore")
        assert cost >= sc.optimal - 1e-9
        longer += cost > sc.optimal
        assert res.expansions >= cost + 1  # every cell on the path was selected
    if encoder == "none":
        assert longer == 0  # vanilla A* is optimal
    else:
        assert 0 < longer < 100


def test_planner_refuses_other_movement_models_and_bad_config(tmp_path):
    four = SuiteInfo(name="t", distribution={}, budget=Budget(), moves="4")
    with pytest.raises(NotApplicable, match="moves: moore"):
        make(four)
    with pytest.raises(NotApplicable, match="octile"):
        make_vanilla(SuiteInfo(name="t", distribution={}, budget=Budget(), moves="octile"))
    with pytest.raises(GridbenchError, match="tmax"):
        make_vanilla(MOORE, tmax=0)
    with pytest.raises(GridbenchError, match="unknown config key 'encodr'"):
        make(MOORE, encodr="cnn")
    bad = tmp_path / "bad.ckpt"
    torch.save({"state_dict": {"x": torch.zeros(1)}}, bad)
    with pytest.raises(GridbenchError, match="not a Neural A\\* checkpoint"):
        make(MOORE, checkpoint=str(bad))
    with pytest.raises(GridbenchError, match="not found"):
        make(MOORE, checkpoint=str(tmp_path / "missing.pt"))


def test_vanilla_declares_itself_the_search_reference():
    built = make_vanilla(MOORE)
    assert built.declaration.search_reference
    assert not built.declaration.weights


def test_search_respects_tmax_and_reports_unreachable_goals():
    grid = np.zeros((8, 8), dtype=bool)
    grid[:, 4] = True  # a wall: the right half is out of reach
    planner = NeuralAstar(None, tmax=1.0)
    res = planner.plan(Problem(grid, (0, 0), (0, 7), "moore"), Budget(), np.random.default_rng(0))
    assert res.path is None and "cannot be reached" in res.failure
    short = NeuralAstar(None, tmax=0.05)
    res = short.plan(Problem(np.zeros((8, 8), bool), (0, 0), (7, 7), "moore"), Budget(),
                     np.random.default_rng(0))
    assert res.path is None and "tmax" in res.failure and res.expansions == 3


def test_batch_search_equals_single_searches():
    free, starts, goals = _random_problems(30, 16, seed=5)
    phi = np.random.default_rng(1).random(free.shape)
    histories, counts, _ = search_batch(free, phi, starts, goals)
    for i in range(30):
        _, e, h = search(free[i], phi[i], divmod(int(starts[i]), 16), divmod(int(goals[i]), 16))
        assert counts[i] == e and np.array_equal(histories[i], h.ravel())


@needs_data
def test_dataset_directions_give_optimal_demonstrations():
    from gridbench.maps.planning_dataset import DIRECTION_MOVES, read_directions

    split = read_planning_dataset(MAZES, "train")
    directions = read_directions(MAZES, "train")
    rng = np.random.default_rng(0)
    starts = []
    for i in range(100):
        d = split.distances[i].ravel()
        starts.append(int(rng.choice(np.flatnonzero(np.isfinite(d) & (d > 0)))))
    dist = np.where(np.isinf(split.distances[:100]), -1.0, split.distances[:100])
    demo = demonstrations(dist, np.array(starts), directions[:100], DIRECTION_MOVES)
    descended = demonstrations(dist, np.array(starts))
    for i in range(100):
        cells = [tuple(c) for c in np.argwhere(demo[i] > 0)]
        assert demo[i].sum() == split.distances[i].ravel()[starts[i]] + 1
        assert not (demo[i] > 0)[split.grids[i]].any()
        assert split.goal(i) in cells
    # Another optimal path on most problems: which one is demonstrated is part of the recipe.
    assert (demo != descended).reshape(100, -1).any(axis=1).mean() > 0.5


@needs_data
def test_demonstrations_are_optimal_paths_under_every_dihedral_transform():
    split = read_planning_dataset(MAZES, "valid")
    rng = np.random.default_rng(0)
    for k in range(8):
        dist = np.stack([dihedral(d, k) for d in split.distances[:20]])
        grids = np.stack([dihedral(g, k) for g in split.grids[:20]])
        starts = []
        for d in dist:
            cells = np.flatnonzero(np.isfinite(d.ravel()) & (d.ravel() > 3))
            starts.append(int(rng.choice(cells)))
        demo = demonstrations(np.where(np.isinf(dist), -1.0, dist), np.array(starts))
        for i in range(20):
            assert demo[i].sum() == dist[i].ravel()[starts[i]] + 1
            assert not (demo[i] > 0)[grids[i]].any()


def _tiny_suite(tmp_path: Path) -> Path:
    """A planning-dataset suite over a small dataset made here (12 x 12 moore maps)."""
    from test_planning_dataset import write_dataset

    write_dataset(tmp_path / "tiny.npz", per_split=24, splits=2, moves="moore", seed=4)
    suite = tmp_path / "tiny.yaml"
    suite.write_text(
        "name: tiny\nseed: 0\ncount: 12\nmoves: moore\n"
        "map: {source: planning-dataset, file: tiny.npz, split: valid}\n"
    )
    return suite


def _curves(path: Path) -> list[dict[str, str]]:
    """The training curves of checkpoint ``path`` without their timing column."""
    import csv

    rows = csv.DictReader(checkpoint.curves_path(path).read_text().splitlines())
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in rows]


def test_training_writes_a_checkpoint_the_planner_loads_and_resumes_exactly(tmp_path):
    from planners.neural_astar.train import TrainConfig, train

    spec = spec_for(load_suite(_tiny_suite(tmp_path)))
    cfg = TrainConfig(epochs=2, batch_size=8, threads=1, valid_starts=1)
    straight = train(cfg, spec, out=tmp_path / "a.pt", progress=False)
    assert straight.steps == 6 and straight.epochs == 2
    assert set(straight.metrics) == {"opt", "exp", "hmean", "ratio"}
    stopped = train(cfg, spec, out=tmp_path / "b.pt", progress=False, max_steps=4)
    assert stopped.steps == 4 and checkpoint.state_path(tmp_path / "b.pt").is_file()
    resumed = train(cfg, spec, out=tmp_path / "b.pt", progress=False)
    assert resumed.resumed_from == 4 and resumed.steps == 6
    a, meta = checkpoint.load(tmp_path / "a.pt")
    b, _ = checkpoint.load(tmp_path / "b.pt")
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=1e-5, atol=1e-6)
    # The curves too: stopped mid-epoch (batch 4 of 3 per epoch), epoch 2's loss is still the
    # mean over all its batches.
    curves = [_curves(tmp_path / name) for name in ("a.pt", "b.pt")]
    assert curves[0] == curves[1] and len(curves[0]) == 2
    assert meta["steps"] == 6 and meta["config"]["epochs"] == 2
    # precision=auto (the default) is recorded as what ran on this CPU.
    from planners.neural_astar.planner import resolve_precision

    assert meta["config"]["precision"] == resolve_precision("auto") != "auto"
    again = train(cfg, spec, out=tmp_path / "a.pt", progress=False)
    assert again.already
    built = make(MOORE, checkpoint=str(tmp_path / "a.pt"))
    assert built.declaration.train_steps == 6 and built.declaration.weights


def test_holdout_selection_keeps_the_best_epoch_on_held_out_train_maps(tmp_path):
    import csv

    from planners.neural_astar.train import TrainConfig, train

    spec = spec_for(load_suite(_tiny_suite(tmp_path)))
    cfg = TrainConfig(epochs=3, batch_size=8, threads=1, valid_starts=1, holdout_maps=4,
                      select="holdout")
    done = train(cfg, spec, out=tmp_path / "h.pt", progress=False)
    _, meta = checkpoint.load(tmp_path / "h.pt")
    text = checkpoint.curves_path(tmp_path / "h.pt").read_text()
    rows = list(csv.DictReader(text.splitlines()))
    assert len(rows) == 3 and all(r["holdout_hmean"] for r in rows)
    best = max(rows, key=lambda r: float(r["holdout_hmean"]))  # the first of equal bests
    assert meta["selected_epoch"] == int(best["epoch"])
    assert done.metrics["hmean"] == pytest.approx(float(best["hmean"]))
    assert meta["dataset"]["holdout_maps"] == 4
    # Stopped after the first epoch and resumed: the same selection, the same weights.
    train(cfg, spec, out=tmp_path / "s.pt", progress=False, max_steps=done.steps // 3)
    train(cfg, spec, out=tmp_path / "s.pt", progress=False)
    a, _ = checkpoint.load(tmp_path / "h.pt")
    b, meta_b = checkpoint.load(tmp_path / "s.pt")
    assert meta_b["selected_epoch"] == meta["selected_epoch"]
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="select=holdout needs holdout_maps"):
        TrainConfig(select="holdout")


def test_valid_selection_keeps_the_best_epoch_on_another_draw_of_the_valid_split(tmp_path):
    import csv

    from planners.neural_astar.train import (
        SELECT_SEED_OFFSET,
        TrainConfig,
        train,
        validation_problems,
    )

    spec = spec_for(load_suite(_tiny_suite(tmp_path)))
    cfg = TrainConfig(epochs=2, batch_size=8, threads=1, valid_starts=1, select="valid")
    done = train(cfg, spec, out=tmp_path / "v.pt", progress=False)
    _, meta = checkpoint.load(tmp_path / "v.pt")
    rows = list(csv.DictReader(checkpoint.curves_path(tmp_path / "v.pt").read_text()
                               .splitlines()))
    assert len(rows) == 2 and all(r["select_hmean"] and not r["holdout_hmean"] for r in rows)
    best = max(rows, key=lambda r: float(r["select_hmean"]))  # the first of equal bests
    assert meta["selected_epoch"] == int(best["epoch"])
    assert done.metrics["hmean"] == pytest.approx(float(best["hmean"]))
    assert meta["dataset"]["select_seed"] == spec.seed + SELECT_SEED_OFFSET
    # The selection draw is not the validation draw: same maps, other starts.
    data = spec.dataset
    chosen = validation_problems(data, spec.seed + SELECT_SEED_OFFSET, 1)
    valid = validation_problems(data, spec.seed, 1)
    assert (chosen.goals == valid.goals).all() and (chosen.starts != valid.starts).any()


def test_average_writes_the_mean_of_the_last_epochs_weights(tmp_path):
    from planners.neural_astar.train import TrainConfig, train

    spec = spec_for(load_suite(_tiny_suite(tmp_path)))
    plain = TrainConfig(epochs=3, batch_size=8, threads=1, valid_starts=1)
    last = train(plain, spec, out=tmp_path / "last.pt", progress=False)
    train(plain, spec, out=tmp_path / "two.pt", progress=False, max_steps=2 * last.steps // 3)
    second = torch.load(checkpoint.state_path(tmp_path / "two.pt"), weights_only=True)["encoder"]
    third, _ = checkpoint.load(tmp_path / "last.pt")
    avg = TrainConfig(epochs=3, batch_size=8, threads=1, valid_starts=1, average=2)
    done = train(avg, spec, out=tmp_path / "avg.pt", progress=False)
    mean, meta = checkpoint.load(tmp_path / "avg.pt")
    assert meta["averaged_epochs"] == 2 and set(done.metrics) == {"opt", "exp", "hmean", "ratio"}
    for key, value in mean.items():
        if value.is_floating_point():
            torch.testing.assert_close(value, (second[key] + third[key]) / 2)
    with pytest.raises(ValueError, match="average must be in"):
        TrainConfig(epochs=3, average=4)


@pytest.mark.slow
def test_train_cli_and_run_cli_on_a_moore_suite(tmp_path):
    suite = _tiny_suite(tmp_path)
    out = tmp_path / "w.pt"
    r = run_cli("train", "neural-astar", "--suite", str(suite), "--set", "epochs=1",
                "--set", "batch_size=8", "--set", "valid_starts=1", "--out", str(out),
                "--no-progress", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "trained 3 batches" in r.stdout and out.is_file()
    r = run_cli("train", "neural-astar", "--suite", str(suite), "--set", "epoch=1", cwd=tmp_path)
    assert r.returncode == 2 and "unknown setting 'epoch'" in r.stderr
    assert "Traceback" not in r.stderr
    db = tmp_path / "r.sqlite"
    r = run_cli("run", str(suite), "--planners", "neural-astar,neural-astar-vanilla",
                "--checkpoint", f"neural-astar={out}", "--db", str(db), "--no-progress",
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = run_cli("leaderboard", "--db", str(db), "--out", str(tmp_path / "lb"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "lb" / "README.md").read_text()
    assert "### Search efficiency" in text and "against neural-astar-vanilla" in text


def test_read_directions_refuses_a_wrong_shape(tmp_path):
    from gridbench.maps.planning_dataset import PlanningDatasetError, read_directions

    path = tmp_path / "d.npz"
    maps = np.ones((2, 6, 6), dtype=np.float32)
    goals = np.zeros((2, 1, 6, 6))
    goals[:, 0, 0, 0] = 1
    dist = np.zeros((2, 1, 6, 6))
    np.savez(path, maps, goals, np.zeros((2, 4, 1, 6, 6)), dist)
    with pytest.raises(PlanningDatasetError, match=r"arr_2 .*expected \(2, 8, 6, 6\)"):
        read_directions(path, "train")
    with pytest.raises(PlanningDatasetError, match="split 'valid' is not in this file"):
        read_directions(path, "valid")
