"""Training, checkpoints and the planner of planners/dqn (small runs on 5x5 maps)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from gridbench import registry  # noqa: E402
from gridbench.api import Budget, ConfigError, Problem, SuiteInfo  # noqa: E402
from gridbench.errors import GridbenchError  # noqa: E402
from gridbench.suite import load_suite  # noqa: E402
from gridbench.training import spec_for  # noqa: E402
from planners.dqn import checkpoint  # noqa: E402
from planners.dqn.config import config_from  # noqa: E402
from planners.dqn.networks import ENetwork, q_input, q_network  # noqa: E402
from planners.dqn.replay import Batch  # noqa: E402
from planners.dqn.train import _eval_scenarios, evaluate, q_loss, train  # noqa: E402
from planners.dqn.trainer import (  # noqa: E402
    DQN_TRAINER,
    N_DQN_TRAINER,
    P_DQN_TRAINER,
    PN_DQN_TRAINER,
    SettingError,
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
@pytest.mark.parametrize("model", ["dqn", "pn-dqn"])
def test_each_model_learns_on_5x5(model, tmp_path):
    """The four models are two switches (dense network, the three policy changes); dqn has
    neither and pn-dqn both, so these two learn through every part (p-dqn and n-dqn, one switch
    each, are trained in the other tests here and shipped with their figures)."""
    suite = load_suite(SUITE_5)
    spec = spec_for(suite)
    cfg = config_from(model, {**SMOKE, "total_steps": 6000})
    height, width = suite.height, suite.width
    eval_set = _eval_scenarios(spec, cfg.eval_count)
    torch.manual_seed(0)
    untrained = evaluate(
        q_network(cfg.network, "grid", height, width).eval(),
        ENetwork().eval() if cfg.depth else None,
        "grid",
        eval_set,
        15,
    )
    result = train(cfg, spec, out=tmp_path / f"{model}.pt", progress=False)
    trained = result.metrics
    # On 300 held-out scenarios, +0.1 from an untrained ~0.08 is many standard errors.
    assert trained["eval_success"] >= max(untrained["success"] + 0.1, 2 * untrained["success"]), (
        untrained,
        trained,
    )
    assert result.curves.read_text().startswith("step,phase,epsilon,loss,e_loss")


def test_checkpoint_records_what_it_was_trained_on(tmp_path):
    suite = load_suite(SUITE_5)
    spec = spec_for(suite)
    result = train(
        config_from("pn-dqn", _tiny()), spec, seed=3, out=tmp_path / "pn.pt", progress=False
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


@pytest.mark.slow
def test_interrupted_training_resumes_exactly(tmp_path):
    suite = load_suite(SUITE_5)
    spec = spec_for(suite)
    settings = _tiny(total_steps=600, pre_train_steps=200)
    whole = train(config_from("pn-dqn", settings), spec, out=tmp_path / "a.pt", progress=False)
    part = train(
        config_from("pn-dqn", settings), spec, out=tmp_path / "b.pt", progress=False, stop_at=360
    )
    assert part.interrupted and part.steps == 360 and not (tmp_path / "b.pt").exists()
    rest = train(config_from("pn-dqn", settings), spec, out=tmp_path / "b.pt", progress=False)
    assert rest.resumed_from == 360 and rest.steps == 600
    _assert_same_weights(whole.path, rest.path)
    assert whole.metrics == rest.metrics
    # A finished run continued to a larger budget is the run made with that budget at once
    # (how the shipped 8x8 checkpoints were trained in stages).
    longer = {**settings, "total_steps": 840}
    at_once = train(config_from("pn-dqn", longer), spec, out=tmp_path / "c.pt", progress=False)
    extended = train(config_from("pn-dqn", longer), spec, out=tmp_path / "b.pt", progress=False)
    assert extended.resumed_from == 600 and extended.steps == 840
    _assert_same_weights(at_once.path, extended.path)
    # Other settings cannot resume this state.
    with pytest.raises(GridbenchError, match="--restart"):
        train(
            config_from("pn-dqn", {**settings, "lr": 0.5}),
            spec,
            out=tmp_path / "b.pt",
            progress=False,
        )


def test_target_network_copies_q_with_its_batch_norm_buffers(tmp_path):
    # target_every=1: the target copies Q after every gradient step, so the saved state of a
    # finished run holds the same parameters and batch-norm statistics in both.
    suite = load_suite(SUITE_5)
    spec = spec_for(suite)
    cfg = config_from("n-dqn", _tiny(target_every=1))
    train(cfg, spec, out=tmp_path / "a.pt", progress=False)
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
    spec = spec_for(suite)
    for truncation, limit_stored in (("drop", False), ("terminal", True)):
        out = tmp_path / f"{truncation}.pt"
        train(
            config_from("dqn", _tiny(truncation=truncation, total_steps=200, eval_count=5)),
            spec,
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


def test_missing_checkpoint_message_is_true_for_any_suite(tmp_path, monkeypatch):
    monkeypatch.setenv(checkpoint.ENV_VAR, str(tmp_path))
    monkeypatch.chdir(ROOT)
    message = checkpoint.missing_message("pn-dqn", "grid", _distribution(), "random_5x5")
    assert "\n" not in message
    assert message.startswith(
        "no pn-dqn checkpoint for suite random_5x5 (random 5x5 maps {'density': [0.1, 0.3]}, "
        "max_steps 15)"
    )
    assert message.endswith("make one with: gridbench train pn-dqn --suite suites/random_5x5.yaml")
    image = checkpoint.missing_message("dqn", "image", _distribution(), "random_5x5")
    assert image.endswith("--suite suites/random_5x5.yaml --set obs=image")
    # A distribution no suite file draws: the command names the suite by its name.
    other = {**_distribution(), "max_steps": 99}
    assert checkpoint.missing_message("dqn", "grid", other, "mine").endswith(
        "gridbench train dqn --suite mine"
    )
    # Map files (here an image) are no distribution to train on: it says so.
    plan = load_suite(ROOT / "suites" / "images" / "floorplan.yaml")
    files = checkpoint.missing_message("pn-dqn", "grid", plan.distribution(), plan.name)
    assert "None" not in files and "\n" not in files
    assert files.startswith("no pn-dqn checkpoint for suite floorplan: its maps come from files")
    assert files.endswith("run this one with --checkpoint pn-dqn=PATH")
    # ... and training on it is refused with a one-line reason.
    with pytest.raises(GridbenchError, match="no map distribution to train on"):
        DQN_TRAINER.train(spec_for(plan), settings={"threads": "1"}, out=str(tmp_path / "x.pt"))


def test_planner_rolls_out_the_trained_policy(tmp_path, monkeypatch):
    monkeypatch.setenv(checkpoint.ENV_VAR, str(tmp_path))
    suite = load_suite(SUITE_5)
    spec = spec_for(suite)
    train(config_from("p-dqn", _tiny()), spec, progress=False)
    assert checkpoint.default_path("p-dqn", "grid", suite.distribution()).is_file()
    budget = Budget(time_s=1.0, max_steps=15)
    built = registry.build("p-dqn", suite=SuiteInfo(suite.name, suite.distribution(), budget))
    planner = built.planner
    assert built.declaration.rollout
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


@pytest.mark.slow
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
    assert "n-dqn (grid, seed 0) trained 304 steps on tiny5" in done.stdout
    made = list((tmp_path / "ck").glob("n-dqn-grid-*.pt"))
    assert len(made) == 1 and made[0].with_suffix(".csv").is_file()
    again = run_cli(
        "train", "n-dqn", "--suite", str(suite), "--steps", "300", "--no-progress", *sets, env=env
    )
    assert again.returncode == 0 and "already trained 304 steps" in again.stdout, again.stderr
    db = str(tmp_path / "r.sqlite")
    ran = run_cli("run", str(suite), "--planners", "n-dqn", "--db", db, "--no-progress", env=env)
    assert ran.returncode == 0, ran.stderr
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
    spec = spec_for(suite)
    good = train(config_from("dqn", _tiny()), spec, seed=1, out=tmp_path / "d.pt", progress=False)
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


def _edit_saved_config(state_file, edit):
    state = torch.load(state_file, weights_only=True)
    meta = json.loads(state["meta"])
    edit(meta["identity"]["config"])
    state["meta"] = json.dumps(meta)
    torch.save(state, state_file)


@pytest.mark.parametrize(
    ("edit", "resumes"),
    [
        # saved before precision existed: it resumes at precision's default
        (lambda config: config.pop("precision"), True),
        # saved with a setting since removed, at the value that behaves as this version does
        (lambda config: config.update(target_bn="running", lr_decay="none"), True),
        # ... or at another value: that run was another training
        (lambda config: config.update(target_bn="batch"), False),
        (lambda config: config.update(lr=0.5), False),
    ],
)
def test_a_state_saved_by_another_version_resumes_when_it_agrees(tmp_path, edit, resumes):
    suite = load_suite(SUITE_5)
    spec = spec_for(suite)
    settings = _tiny(total_steps=600, pre_train_steps=200)
    out = tmp_path / "a.pt"
    train(config_from("dqn", settings), spec, out=out, progress=False, stop_at=360)
    _edit_saved_config(checkpoint.state_path(out), edit)
    if resumes:
        rest = train(config_from("dqn", settings), spec, out=out, progress=False)
        assert rest.resumed_from == 360 and rest.steps == 600
    else:
        with pytest.raises(GridbenchError, match="--restart"):
            train(config_from("dqn", settings), spec, out=out, progress=False)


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
        loss = q_loss(q_net, target, batch, 0.9, "grid", precision)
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
        spec_for(load_suite(SUITE_5)),
        out=tmp_path / "bf.pt",
        progress=False,
    )
    tensors, meta = checkpoint.load(result.path)
    assert meta["config"]["precision"] == "bfloat16"
    assert all(t.dtype != torch.bfloat16 for t in tensors["q"].values())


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
    monkeypatch.setattr(train_mod, "Episodes", record("env", train_mod.Episodes))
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
        spec_for(load_suite(SUITE_5)),
        out=tmp_path / "ck.pt",
        progress=False,
    )
    assert checks["structures"] > 0 and checks["ended"] > 0


#: What a sweep hands each training: settings as strings, as ``--set`` gives them.
TINY_SETTINGS = {
    "num_envs": "8",
    "batch_size": "16",
    "pre_train_steps": "80",
    "decline_steps": "80",
    "eval_every": "0",
    "eval_count": "20",
    "threads": "1",
}


def test_trainers_are_gridbench_trainers_and_parse_settings():
    from gridbench.api import Trainer

    trainers = (DQN_TRAINER, P_DQN_TRAINER, N_DQN_TRAINER, PN_DQN_TRAINER)
    assert [t.model for t in trainers] == ["dqn", "p-dqn", "n-dqn", "pn-dqn"]
    assert all(isinstance(t, Trainer) for t in trainers)
    # FAST by default; paper=true is the paper-exact loop; --steps is total_steps.
    fast, run = PN_DQN_TRAINER.parse({}, steps=300)
    assert (fast.num_envs, fast.batch_size, fast.lr, fast.max_grad_norm) == (32, 128, 2.5e-4, 10.0)
    assert fast.total_steps == 300 and run == {"obs": "grid", "paper": False, "device": "cpu"}
    paper, run = PN_DQN_TRAINER.parse({"paper": "true", "obs": "image", "depth": "false"})
    assert (paper.num_envs, paper.batch_size, paper.lr, paper.max_grad_norm) == (1, 32, 1e-4, None)
    assert run["obs"] == "image" and paper.depth is False and paper.network == "dense"
    # The CPUs one training uses: its threads setting.
    assert DQN_TRAINER.threads({}) == 2 and DQN_TRAINER.threads({"threads": "1"}) == 1
    for settings, message in [
        ({"dept": "1"}, "pn-dqn: unknown setting 'dept'; did you mean depth"),
        ({"depth": "maybe"}, "pn-dqn setting depth: not a boolean"),
        ({"network": "nope"}, "pn-dqn: network must be 'plain' or 'dense'"),
        ({"obs": "rgb"}, "setting obs must be grid or image"),
        ({"paper": "sometimes"}, "setting paper: not a boolean"),
        ({"device": "cuda"}, "training runs on the CPU"),
        ({"select": "best"}, "unknown setting 'select'"),  # a rejected switch, removed
        ({"target_bn": "batch"}, "unknown setting 'target_bn'"),
        ({"lr_decay": "linear"}, "unknown setting 'lr_decay'"),
    ]:
        with pytest.raises(ConfigError, match=message) as info:
            PN_DQN_TRAINER.threads(settings)
        assert isinstance(info.value, GridbenchError) and "\n" not in str(info.value)
    with pytest.raises(SettingError, match="steps must be an integer >= 1"):
        DQN_TRAINER.parse({}, steps=0)


def test_trainer_writes_one_checkpoint_per_model_and_seed_and_keeps_finished_ones(
    tmp_path, monkeypatch
):
    monkeypatch.setenv(checkpoint.ENV_VAR, str(tmp_path))
    suite = load_suite(SUITE_5)
    spec = spec_for(suite)
    lines = [
        DQN_TRAINER.train(spec, seed=seed, steps=240, settings=TINY_SETTINGS, progress=False)
        for seed in (0, 2)
    ]
    assert lines[0].startswith("dqn (grid, seed 0) trained 240 steps on random_5x5: held-out")
    assert "\n" not in lines[0] and "seed 2" in lines[1]
    names = sorted(p.name for p in tmp_path.glob("*.pt"))
    assert len(names) == 2 and sum(n.endswith("-seed2.pt") for n in names) == 1
    paths = [tmp_path / n for n in names]
    assert sorted(checkpoint.load(p)[1]["seed"] for p in paths) == [0, 2]
    # The same training again: the checkpoint there is kept, nothing runs.
    seed0 = checkpoint.default_path("dqn", "grid", suite.distribution())
    before = seed0.stat().st_mtime_ns
    again = DQN_TRAINER.train(spec, seed=0, steps=240, settings=TINY_SETTINGS, progress=False)
    assert again.startswith("dqn (grid, seed 0) already trained 240 steps on random_5x5")
    assert seed0.stat().st_mtime_ns == before
    # Settings that do not change the weights (how often to log, evaluate) keep it too.
    quiet = {**TINY_SETTINGS, "log_every": "120", "eval_count": "10"}
    assert "already trained" in DQN_TRAINER.train(spec, steps=240, settings=quiet)
    # restart trains it again, to the same weights.
    weights = checkpoint.load(seed0)[0]["q"]
    redone = DQN_TRAINER.train(
        spec, seed=0, steps=240, settings=TINY_SETTINGS, restart=True, progress=False
    )
    assert " trained 240 steps" in redone and "already" not in redone
    assert seed0.stat().st_mtime_ns != before
    assert all(torch.equal(v, checkpoint.load(seed0)[0]["q"][k]) for k, v in weights.items())
    # A larger budget is not done: it continues from the saved state.
    longer = DQN_TRAINER.train(spec, seed=0, steps=320, settings=TINY_SETTINGS, progress=False)
    assert "trained 320 steps on random_5x5 (resumed at step 240)" in longer
    # Other settings are another training: its state there is refused.
    with pytest.raises(GridbenchError, match="--restart"):
        DQN_TRAINER.train(spec, steps=240, settings={**TINY_SETTINGS, "lr": "0.01"})
