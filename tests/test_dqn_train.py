"""Training, checkpoints and the planner of planners/dqn (small runs on 5x5 maps)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from gridbench import registry  # noqa: E402
from gridbench.api import Budget, Problem  # noqa: E402
from gridbench.errors import GridbenchError  # noqa: E402
from gridbench.suite import load_suite  # noqa: E402
from planners.dqn import checkpoint  # noqa: E402
from planners.dqn.config import config_from  # noqa: E402
from planners.dqn.networks import ENetwork, q_input, q_network  # noqa: E402
from planners.dqn.replay import Batch  # noqa: E402
from planners.dqn.train import (  # noqa: E402
    _eval_scenarios,
    evaluate,
    learning_rate,
    q_loss,
    train,
)
from tests.conftest import ROOT, cli_env, run_cli, write_suite  # noqa: E402

SUITE_5 = ROOT / "suites" / "random_5x5.yaml"

#: A few thousand steps: 8 environments, two gradient steps of 32 per vector step.
SMOKE = {
    "num_envs": 8,
    "batch_size": 32,
    "gradient_steps": 2,
    "lr": 1e-3,
    "pre_train_steps": 800,
    "decline_steps": 1600,
    "target_every": 20,
    "eval_every": 0,
    "log_every": 1000,
    "eval_count": 300,
    "threads": 1,
}


def _tiny(**extra):
    return {
        **SMOKE,
        "gradient_steps": 1,
        "total_steps": 400,
        "pre_train_steps": 200,
        "decline_steps": 100,
        **extra,
    }


@pytest.mark.slow
@pytest.mark.parametrize("model", ["dqn", "p-dqn", "n-dqn", "pn-dqn"])
def test_each_model_learns_on_5x5(model, tmp_path):
    suite = load_suite(SUITE_5)
    cfg = config_from(model, {**SMOKE, "total_steps": 6000})
    height, width = suite.height, suite.width
    eval_set = _eval_scenarios(suite, cfg.eval_count)
    torch.manual_seed(0)
    untrained = evaluate(
        q_network(cfg.network, "grid", height, width).eval(),
        ENetwork().eval() if cfg.depth else None,
        "grid",
        eval_set,
        15,
    )
    result = train(cfg, suite, out=tmp_path / f"{model}.pt", progress=False)
    trained = result.metrics
    # On 300 held-out scenarios, +0.1 from an untrained ~0.08 is many standard errors.
    assert trained["eval_success"] >= max(untrained["success"] + 0.1, 2 * untrained["success"]), (
        untrained,
        trained,
    )
    assert result.curves.read_text().startswith("step,phase,epsilon,loss,e_loss")


def test_checkpoint_records_what_it_was_trained_on(tmp_path):
    suite = load_suite(SUITE_5)
    result = train(
        config_from("pn-dqn", _tiny()), suite, seed=3, out=tmp_path / "pn.pt", progress=False
    )
    tensors, meta = checkpoint.load(result.path)
    assert set(tensors) == {"q", "e"}
    assert meta["model"] == "pn-dqn" and meta["observation"] == "grid" and meta["seed"] == 3
    assert meta["steps"] == 400 and meta["suite"]["hash"] == suite.hash
    assert meta["distribution_hash"] == checkpoint.distribution_hash(suite.distribution())
    assert {"torch", "numpy"} <= set(meta["versions"]) and "eval_success" in meta["metrics"]
    assert meta["wall_s"] >= 0 and meta["config"]["truncation"] == "drop"


def test_checkpoint_that_needs_unpickling_is_refused(tmp_path):
    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    bad = tmp_path / "bad.pt"
    torch.save({"format": checkpoint.FORMAT, "meta": "{}", "q": Evil()}, bad)
    with pytest.raises(GridbenchError, match="not a loadable checkpoint"):
        checkpoint.load(bad)


def _assert_same_weights(path_a, path_b):
    a, _ = checkpoint.load(path_a)
    b, _ = checkpoint.load(path_b)
    for net in ("q", "e"):
        for key in a[net]:
            assert torch.equal(a[net][key], b[net][key]), (net, key)


def test_interrupted_training_resumes_exactly(tmp_path):
    suite = load_suite(SUITE_5)
    settings = _tiny(total_steps=600, pre_train_steps=200)
    whole = train(config_from("pn-dqn", settings), suite, out=tmp_path / "a.pt", progress=False)
    part = train(
        config_from("pn-dqn", settings), suite, out=tmp_path / "b.pt", progress=False, stop_at=360
    )
    assert part.interrupted and part.steps == 360 and not (tmp_path / "b.pt").exists()
    rest = train(config_from("pn-dqn", settings), suite, out=tmp_path / "b.pt", progress=False)
    assert rest.resumed_from == 360 and rest.steps == 600
    _assert_same_weights(whole.path, rest.path)
    assert whole.metrics == rest.metrics
    # A finished run continued to a larger budget is the run made with that budget at once
    # (how the shipped 8x8 checkpoints were trained in stages).
    longer = {**settings, "total_steps": 840}
    at_once = train(config_from("pn-dqn", longer), suite, out=tmp_path / "c.pt", progress=False)
    extended = train(config_from("pn-dqn", longer), suite, out=tmp_path / "b.pt", progress=False)
    assert extended.resumed_from == 600 and extended.steps == 840
    _assert_same_weights(at_once.path, extended.path)
    # Other settings cannot resume this state.
    with pytest.raises(GridbenchError, match="--restart"):
        train(
            config_from("pn-dqn", {**settings, "lr": 0.5}),
            suite,
            out=tmp_path / "b.pt",
            progress=False,
        )


def test_linear_lr_decay_falls_to_zero_over_the_learning_phase_and_resumes_exactly(tmp_path):
    flat = config_from("pn-dqn", {"lr": 1e-3})
    linear = config_from("pn-dqn", {"lr": 1e-3, "lr_decay": "linear"})
    assert [learning_rate(flat, s, 200, 1000) for s in (200, 600, 1000)] == [1e-3] * 3
    assert [learning_rate(linear, s, 200, 1000) for s in (200, 600, 1000)] == pytest.approx(
        [1e-3, 5e-4, 0.0]
    )
    with pytest.raises(GridbenchError, match="lr_decay must be one of none, linear"):
        config_from("pn-dqn", {"lr_decay": "cosine"})
    suite = load_suite(SUITE_5)
    settings = _tiny(total_steps=600, pre_train_steps=200)
    runs = {}
    for decay in ("none", "linear"):
        cfg = config_from("pn-dqn", {**settings, "lr_decay": decay})
        runs[decay] = train(cfg, suite, out=tmp_path / f"{decay}.pt", progress=False)
    q_none, q_linear = (checkpoint.load(runs[d].path)[0]["q"] for d in ("none", "linear"))
    assert any(not torch.equal(q_none[k], q_linear[k]) for k in q_none)
    cfg = config_from("pn-dqn", {**settings, "lr_decay": "linear"})
    train(cfg, suite, out=tmp_path / "part.pt", progress=False, stop_at=360)
    rest = train(cfg, suite, out=tmp_path / "part.pt", progress=False)
    assert rest.resumed_from == 360
    _assert_same_weights(runs["linear"].path, rest.path)


def test_target_network_copies_q_with_its_batch_norm_buffers(tmp_path):
    # target_every=1: the target copies Q after every gradient step, so the saved state of a
    # finished run holds the same parameters and batch-norm statistics in both.
    suite = load_suite(SUITE_5)
    cfg = config_from("n-dqn", _tiny(target_every=1))
    train(cfg, suite, out=tmp_path / "a.pt", progress=False)
    state = torch.load(checkpoint.state_path(tmp_path / "a.pt"), weights_only=True)
    assert state["q"].keys() == state["target"].keys()
    assert any("running_mean" in k for k in state["q"])
    assert all(torch.equal(state["q"][k], state["target"][k]) for k in state["q"])
    assert any(v.float().abs().sum() > 0 for k, v in state["q"].items() if "running_mean" in k)


def test_step_limit_transitions_are_not_stored_with_the_switch_on(tmp_path):
    # max_steps 1: every episode ends after one move: reach, crash or the step limit.
    suite_path = write_suite(
        tmp_path / "one.yaml",
        """
        count: 20
        map: {generator: random, size: 5, density: [0.1, 0.3]}
        budget: {max_steps: 1}
    """,
    )
    suite = load_suite(suite_path)
    for truncation, limit_stored in (("drop", False), ("terminal", True)):
        out = tmp_path / f"{truncation}.pt"
        train(
            config_from("dqn", _tiny(truncation=truncation, total_steps=200, eval_count=5)),
            suite,
            out=out,
            progress=False,
        )
        state = torch.load(checkpoint.state_path(out), weights_only=True)
        rewards = state["buffer"]["rewards"].numpy()
        terminals = state["buffer"]["terminals"].numpy()
        assert len(rewards) == state["buffer"]["size"] > 0
        assert ((rewards == 0).any()) == limit_stored
        assert terminals.all()  # every stored one-move transition ends its episode


def _distribution(path=SUITE_5):
    return load_suite(path).distribution()


def test_missing_checkpoint_names_the_train_command(tmp_path, monkeypatch):
    monkeypatch.setenv(checkpoint.ENV_VAR, str(tmp_path))
    monkeypatch.setenv(checkpoint.SHIPPED_ENV_VAR, "")
    monkeypatch.chdir(ROOT)
    with pytest.raises(GridbenchError) as info:
        registry.make("pn-dqn", suite=_distribution())
    message = str(info.value)
    assert "\n" not in message
    assert message.endswith("make one with: gridbench train pn-dqn --suite suites/random_5x5.yaml")
    with pytest.raises(GridbenchError, match="--obs image"):
        registry.make("dqn", suite=_distribution(), obs="image")


def test_planner_rolls_out_the_trained_policy(tmp_path, monkeypatch):
    monkeypatch.setenv(checkpoint.ENV_VAR, str(tmp_path))
    suite = load_suite(SUITE_5)
    train(config_from("p-dqn", _tiny()), suite, progress=False)
    assert checkpoint.default_path("p-dqn", "grid", suite.distribution()).is_file()
    planner = registry.make("p-dqn", suite=suite.distribution())
    assert planner.step_limited
    budget = Budget(time_s=1.0, max_steps=15)
    rng = np.random.default_rng(0)
    outcomes = set()
    for s in suite.scenarios()[:30]:
        problem = Problem(s.grid, s.start, s.goal)
        first = planner.plan(problem, budget, rng)
        again = planner.plan(problem, budget, rng)
        assert (first.path, first.steps, first.info) == (again.path, again.steps, again.info)
        outcomes.add(first.info["outcome"])
        assert 1 <= first.steps <= 15
        if first.path is not None:
            assert first.path[0] == s.start and first.path[-1] == s.goal
            assert len(first.path) == first.steps + 1
            assert not any(s.grid[c] for c in first.path)
    assert outcomes <= {"reach", "crash", "step-limit"}


def test_cli_train_then_run_with_checkpoint_override(tmp_path):
    suite = write_suite(
        tmp_path / "s.yaml",
        """
        name: tiny5
        count: 12
        map: {generator: random, size: 5, density: [0.1, 0.3]}
        scenario: {max_distance: 15}
        budget: {time_s: 1.0, max_steps: 15}
    """,
    )
    env = cli_env()
    env["GRIDBENCH_CHECKPOINTS"] = str(tmp_path / "ck")
    env[checkpoint.SHIPPED_ENV_VAR] = ""
    sets = [f"--set={k}={v}" for k, v in _tiny(eval_count=10).items() if k != "total_steps"]
    done = run_cli(
        "train", "n-dqn", "--suite", str(suite), "--steps", "300", "--no-progress", *sets, env=env
    )
    assert done.returncode == 0, done.stderr
    assert "trained 304 steps" in done.stdout or "trained 300 steps" in done.stdout
    made = list((tmp_path / "ck").glob("n-dqn-grid-*.pt"))
    assert len(made) == 1 and made[0].with_suffix(".csv").is_file()
    db = str(tmp_path / "r.sqlite")
    ran = run_cli(
        "run", str(suite), "--planners", "n-dqn,pn-dqn", "--db", db, "--no-progress", env=env
    )
    assert ran.returncode == 0, ran.stderr
    import sqlite3

    with sqlite3.connect(db) as con:
        reasons = dict(
            con.execute(
                "SELECT runs.planner, group_concat(DISTINCT results.reason) FROM results "
                "JOIN runs ON runs.id = results.run_id GROUP BY runs.planner"
            ).fetchall()
        )
    assert reasons["pn-dqn"].startswith(
        "cannot build planner: GridbenchError: no pn-dqn checkpoint"
    )
    # The tiny suite draws from the same distribution as the shipped 5x5 suite.
    assert reasons["pn-dqn"].endswith("gridbench train pn-dqn --suite suites/random_5x5.yaml")
    assert "cannot build" not in (reasons["n-dqn"] or "")
    # --checkpoint NAME=PATH: pn-dqn's queries run the n-dqn file (a model mismatch is refused).
    other = run_cli(
        "run",
        str(suite),
        "--planners",
        "n-dqn",
        "--db",
        db,
        "--no-progress",
        "--checkpoint",
        f"n-dqn={made[0]}",
        env=env,
    )
    assert other.returncode == 0, other.stderr
    bad = run_cli(
        "run",
        str(suite),
        "--planners",
        "n-dqn",
        "--db",
        db,
        "--checkpoint",
        "n-dqn=nope.pt",
        env=env,
    )
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    bad_set = run_cli("train", "dqn", "--suite", str(suite), "--set", "depth=maybe", env=env)
    assert bad_set.returncode == 2 and "depth" in bad_set.stderr
    json.dumps(str(Path(made[0])))


def test_damaged_foreign_and_newer_checkpoints_are_one_line_errors(tmp_path):
    suite = load_suite(SUITE_5)
    good = train(config_from("dqn", _tiny()), suite, seed=1, out=tmp_path / "d.pt", progress=False)
    data = good.path.read_bytes()

    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(data[: len(data) // 2])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"\x00not a checkpoint" * 50)
    newer = tmp_path / "newer.pt"
    torch.save({"format": "gridbench-dqn-v9", "meta": "{}"}, newer)
    damaged = tmp_path / "damaged.pt"
    torch.save({"format": checkpoint.FORMAT, "meta": "{not json"}, damaged)
    cases = [
        (truncated, "not a loadable checkpoint"),
        (garbage, "not a loadable checkpoint"),
        (newer, "another gridbench version"),
        (damaged, "metadata is damaged"),
    ]
    for path, needle in cases:
        with pytest.raises(GridbenchError) as info:
            checkpoint.load(path)
        assert needle in str(info.value) and str(path) in str(info.value)
        assert "\n" not in str(info.value)
    with pytest.raises(GridbenchError, match="a dqn checkpoint, not pn-dqn"):
        registry.make("pn-dqn", checkpoint=str(good.path))


def test_target_bn_batch_normalises_the_target_with_the_batch_statistics():
    rng = np.random.default_rng(0)
    n = 16
    grids = rng.random((n, 5, 5)) < 0.2
    batch = Batch(
        grids=grids,
        agents=rng.integers(0, 25, n),
        actions=rng.integers(0, 4, n),
        rewards=np.zeros(n, np.float32),
        next_agents=rng.integers(0, 25, n),
        goals=rng.integers(0, 25, n),
        terminals=np.zeros(n, bool),
    )
    torch.manual_seed(0)
    q_net = q_network("dense", "grid", 5, 5)
    target = q_network("dense", "grid", 5, 5)
    for module in target.modules():  # running statistics far from any batch's
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.fill_(3.0)
            module.running_var.fill_(0.01)
    target.eval()
    s_next = q_input(batch.grids, batch.next_agents, batch.goals, "grid")
    with torch.no_grad():
        running = target(s_next).max(dim=1).values
    q_net.train()
    losses = {}
    for mode in ("running", "batch"):
        copy = q_network("dense", "grid", 5, 5)
        copy.load_state_dict(target.state_dict())
        copy.eval()
        losses[mode] = float(q_loss(q_net, copy, batch, 0.9, "grid", mode).detach())
        assert not copy.training  # left in evaluation mode
        if mode == "batch":
            copy.train()
            with torch.no_grad():
                batch_stats = copy(s_next).max(dim=1).values
    q_sa = q_net(q_input(batch.grids, batch.agents, batch.goals, "grid"))
    q_sa = q_sa.gather(1, torch.from_numpy(batch.actions)[:, None])[:, 0].detach()
    assert losses["running"] == pytest.approx(float(((q_sa - 0.9 * running) ** 2).mean()), rel=1e-4)
    assert losses["batch"] == pytest.approx(
        float(((q_sa - 0.9 * batch_stats) ** 2).mean()), rel=1e-4
    )
    assert losses["running"] != pytest.approx(losses["batch"], rel=0.1)


def test_a_state_saved_before_a_new_setting_resumes_at_its_default(tmp_path):
    suite = load_suite(SUITE_5)
    settings = _tiny(total_steps=600, pre_train_steps=200)
    out = tmp_path / "a.pt"
    train(config_from("dqn", settings), suite, out=out, progress=False, stop_at=360)
    state_file = checkpoint.state_path(out)
    state = torch.load(state_file, weights_only=True)
    meta = json.loads(state["meta"])
    del meta["identity"]["config"]["target_bn"]  # as saved before target_bn existed
    state["meta"] = json.dumps(meta)
    torch.save(state, state_file)
    rest = train(config_from("dqn", settings), suite, out=out, progress=False)
    assert rest.resumed_from == 360 and rest.steps == 600
    with pytest.raises(GridbenchError, match="--restart"):
        train(config_from("dqn", {**settings, "target_bn": "batch"}), suite, out=out)


def test_bfloat16_precision_trains_in_bfloat16_and_keeps_float32_weights(tmp_path):
    with pytest.raises(GridbenchError, match="precision must be one of float32, bfloat16"):
        config_from("pn-dqn", {"precision": "float16"})
    rng = np.random.default_rng(1)
    n = 64
    batch = Batch(
        grids=rng.random((n, 5, 5)) < 0.2,
        agents=rng.integers(0, 25, n),
        actions=rng.integers(0, 4, n),
        rewards=rng.choice(np.array([-1.0, 0.0, 1.0], np.float32), n),
        next_agents=rng.integers(0, 25, n),
        goals=rng.integers(0, 25, n),
        terminals=rng.random(n) < 0.3,
    )
    torch.manual_seed(0)
    q_net, target = q_network("dense", "grid", 5, 5), q_network("dense", "grid", 5, 5)
    target.eval()
    losses, grads = {}, {}
    for precision in ("float32", "bfloat16"):
        q_net.zero_grad()
        loss = q_loss(q_net, target, batch, 0.9, "grid", "running", precision)
        assert loss.dtype == torch.float32
        loss.backward()
        losses[precision] = float(loss.detach())
        grads[precision] = torch.cat([p.grad.flatten() for p in q_net.parameters()])
    # bfloat16 arithmetic: close to float32 (about 3 significant digits) but not the same.
    assert losses["bfloat16"] == pytest.approx(losses["float32"], rel=0.05)
    assert losses["bfloat16"] != losses["float32"]
    cosine = torch.nn.functional.cosine_similarity(grads["float32"], grads["bfloat16"], dim=0)
    assert float(cosine) > 0.8  # 0.89 here; two mini-batches' float32 gradients differ far more
    # A bfloat16 run saves float32 weights that the float32 planner loads.
    settings = _tiny(total_steps=400, pre_train_steps=200)
    result = train(
        config_from("n-dqn", {**settings, "precision": "bfloat16"}),
        load_suite(SUITE_5),
        out=tmp_path / "bf.pt",
        progress=False,
    )
    tensors, meta = checkpoint.load(result.path)
    assert meta["config"]["precision"] == "bfloat16"
    assert all(t.dtype != torch.bfloat16 for t in tensors["q"].values())


def test_select_best_keeps_the_weights_that_scored_best_on_the_validation_scenarios(tmp_path):
    from planners.dqn.train import VALIDATION_SEED_OFFSET, _validation_scenarios

    with pytest.raises(GridbenchError, match="select must be one of last, best"):
        config_from("pn-dqn", {"select": "first"})
    suite = load_suite(SUITE_5)
    settings = _tiny(total_steps=1600, pre_train_steps=200, eval_every=200, eval_count=200)
    best_run = train(
        config_from("pn-dqn", {**settings, "select": "best"}), suite, out=tmp_path / "best.pt"
    )
    tensors, meta = checkpoint.load(best_run.path)
    chosen = meta["selected"]
    assert chosen["validation_seed"] == suite.seed + VALIDATION_SEED_OFFSET
    with open(best_run.curves, encoding="utf-8") as fh:
        curve = [r for r in csv.DictReader(fh) if r["validation_success"]]
    scores = {int(r["step"]): float(r["validation_success"]) for r in curve}
    assert sorted(scores) == list(range(400, 1601, 200))  # every 200 steps once learning
    assert chosen["validation_success"] == max(scores.values())
    assert chosen["step"] == max(s for s, v in scores.items() if v == max(scores.values()))
    # The same run stopped at the chosen step has exactly the kept weights ...
    stopped = tmp_path / "stopped.pt"
    train(config_from("pn-dqn", settings), suite, out=stopped, stop_at=chosen["step"])
    state = torch.load(checkpoint.state_path(stopped), weights_only=True)
    for name in ("q", "e"):
        assert state[name].keys() == tensors[name].keys()
        assert all(torch.equal(state[name][k], tensors[name][k]) for k in state[name])
    # ... and they score what was recorded on the validation scenarios.
    q_net = q_network("dense", "grid", 5, 5)
    q_net.load_state_dict(tensors["q"])
    e_net = ENetwork()
    e_net.load_state_dict(tensors["e"])
    again = evaluate(q_net, e_net, "grid", _validation_scenarios(suite, 200), meta["max_steps"])
    assert again["success"] == chosen["validation_success"]
    # Selection does not change training: the last weights equal those of a select=last run.
    last_run = train(config_from("pn-dqn", settings), suite, out=tmp_path / "last.pt")
    best_state = torch.load(checkpoint.state_path(best_run.path), weights_only=True)
    last_tensors, _ = checkpoint.load(last_run.path)
    assert all(torch.equal(best_state["q"][k], v) for k, v in last_tensors["q"].items())


def test_terminal_w_is_judged_by_the_current_weights_at_both_wandering_states(
    tmp_path, monkeypatch
):
    """The parallel structure ends (terminal_w) when the current weights' greedy choice,
    argmax q·e, at either of its two wandering states differs from the wandering action.
    Each check's greedy actions are recomputed here, one structure at a time, with the
    networks as they are when the check is made."""
    from planners.dqn import train as train_mod
    from planners.dqn.policy import greedy

    made: dict[str, list] = {"q": [], "e": [], "env": [], "structure": []}

    def record(name, factory):
        def make(*args, **kwargs):
            obj = factory(*args, **kwargs)
            made[name].append(obj)
            return obj

        return make

    monkeypatch.setattr(train_mod, "q_network", record("q", train_mod.q_network))
    monkeypatch.setattr(train_mod, "ENetwork", record("e", train_mod.ENetwork))
    monkeypatch.setattr(train_mod, "BatchEnv", record("env", train_mod.BatchEnv))
    monkeypatch.setattr(
        train_mod, "ParallelStructure", record("structure", train_mod.ParallelStructure)
    )
    checks = {"structures": 0, "ended": 0}
    real_ends = train_mod.structure_ends

    def spy(active, greedy_now, wander_actions, episode_done):
        q_net, e_net, env = made["q"][0], made["e"][0], made["env"][0]
        structure = made["structure"][0]
        assert not q_net.training and not e_net.training
        for i in np.flatnonzero(active):
            grids = np.repeat(env.grids[i : i + 1], 2, axis=0)
            agents, goals = structure.agents[i], np.repeat(env.goals[i : i + 1], 2)
            with torch.no_grad():
                q = q_net(q_input(grids, agents, goals, "grid"))
                e = e_net(train_mod.e_input(grids, agents, goals))
            assert (greedy_now[i] == greedy(q, e)).all()
            checks["structures"] += 1
        ends = real_ends(active, greedy_now, wander_actions, episode_done)
        checks["ended"] += int(ends.sum())
        return ends

    monkeypatch.setattr(train_mod, "structure_ends", spy)
    train(
        config_from("pn-dqn", _tiny(total_steps=1200, eval_count=5)),
        load_suite(SUITE_5),
        out=tmp_path / "ck.pt",
        progress=False,
    )
    assert checks["structures"] > 0 and checks["ended"] > 0
