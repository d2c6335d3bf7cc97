"""The ``sb3`` planner (planners/sb3.py): a Stable-Baselines3 model trained on the env, benchmarked
by ``gridbench run``. Its rollouts are compared with SB3's own loading and the env's own episodes;
its config errors, its Untrained cases, safe loading and its absence without stable_baselines3."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch
from conftest import ROOT, cli_env, run_cli

import gridbench
from gridbench import registry
from gridbench.api import Budget, ConfigError, Problem, SuiteInfo, Untrained
from gridbench.errors import GridbenchError
from gridbench.metrics import validate_path
from gridbench.store import Store
from gridbench.suite import load_suite
from gridbench.training import file_digest

pytest.importorskip("stable_baselines3", reason="Stable-Baselines3 is in the learn extra")
from stable_baselines3 import DQN, PPO  # noqa: E402
from stable_baselines3.common import save_util  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402

from planners import sb3  # noqa: E402

SUITE_5 = ROOT / "suites" / "random_5x5.yaml"


def _suite_info(path: Path = SUITE_5, moves: str = "4") -> SuiteInfo:
    suite = load_suite(path)
    return SuiteInfo(
        name=suite.name, distribution=suite.distribution(), budget=suite.budget, moves=moves
    )


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> dict[str, Path]:
    """Barely trained models (what they do matters, not how well): PPO on the flat grid, PPO's
    CnnPolicy on the uint8 image, DQN, and PPO under octile (8 actions), on random_5x5.
    One torch thread (tiny networks); SB3's logger folders go to this test's tmp folder."""
    out = tmp_path_factory.mktemp("sb3")
    before, tempdir = torch.get_num_threads(), tempfile.tempdir
    torch.set_num_threads(1)
    tempfile.tempdir = str(out)
    try:

        def envs(n: int = 2, **kwargs):
            kwargs = {"source": str(SUITE_5), **kwargs}
            return make_vec_env(gridbench.ENV_ID, n_envs=n, seed=0, env_kwargs=kwargs)

        small = {"n_steps": 32, "batch_size": 32, "n_epochs": 1, "seed": 0, "device": "cpu"}
        PPO("MlpPolicy", envs(flatten=True), **small).learn(64).save(out / "ppo.zip")
        PPO("MlpPolicy", envs(flatten=True, moves="octile"), **small).learn(64).save(
            out / "octile.zip"
        )
        cnn = envs(observation="image", dtype="uint8")
        PPO("CnnPolicy", cnn, **small).learn(64).save(out / "cnn.zip")
        dqn = DQN(
            "MlpPolicy",
            envs(1, flatten=True),
            buffer_size=1000,
            learning_starts=32,
            policy_kwargs={"net_arch": [32], "activation_fn": torch.nn.Tanh},
            seed=0,
            device="cpu",
        )
        dqn.learn(96).save(out / "dqn.zip")
    finally:
        torch.set_num_threads(before)
        tempfile.tempdir = tempdir
    return {p.stem: p for p in out.glob("*.zip")}


def _env_episode(model, env: gymnasium.Env, seed: int, **options) -> tuple[Problem, str, list]:
    """One episode of ``env`` (reset with ``seed`` and ``options``) under SB3's own loaded
    ``model``, greedy: the problem, the outcome and the cells visited."""
    obs, _ = env.reset(seed=seed, options=options)
    problem = Problem(env.grid, env.agent, env.goal, moves=env.moves)
    cells = [env.agent]
    while True:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(int(action))
        if reward == env.rewards.crash:
            return problem, "crash", cells
        cells.append(env.agent)
        if info["reached"]:
            return problem, "reach", cells
        if truncated:
            return problem, "step-limit", cells


@pytest.mark.parametrize(
    ("name", "algorithm", "env_kwargs", "config"),
    [
        ("ppo", PPO, {"flatten": True}, {"algorithm": "PPO"}),
        ("ppo", PPO, {"flatten": True}, {}),  # algorithm read from the zip
        ("dqn", DQN, {"flatten": True}, {}),
        ("cnn", PPO, {"observation": "image", "dtype": "uint8"}, {"observation": "image"}),
        ("octile", PPO, {"flatten": True, "moves": "octile"}, {}),
    ],
)
def test_the_rollout_is_the_envs_greedy_episode(models, name, algorithm, env_kwargs, config):
    moves = env_kwargs.get("moves", "4")
    made = sb3.make(_suite_info(moves=moves), checkpoint=str(models[name]), **config)
    assert made.planner.model.algorithm == algorithm.__name__
    reference = algorithm.load(models[name], device="cpu")
    env = gymnasium.make(gridbench.ENV_ID, source=str(SUITE_5), **env_kwargs).unwrapped
    budget = Budget(max_steps=env.max_steps)
    outcomes = []
    for seed in range(100):
        problem, outcome, cells = _env_episode(reference, env, seed)
        result = made.planner.plan(problem, budget, np.random.default_rng(seed))
        assert result.info["outcome"] == outcome, seed
        assert result.steps == len(cells) - (outcome != "crash")
        if outcome == "reach":
            assert result.path == cells and result.failure == ""
            valid, why = validate_path(
                problem.grid, problem.start, problem.goal, result.path, moves=moves
            )
            assert valid is not None, why
        else:
            assert result.path is None and result.failure == sb3.FAILURES[outcome]
        outcomes.append(outcome)
    assert len(set(outcomes)) >= 2, outcomes  # the comparison covered more than one ending


def test_it_declares_a_rollout_the_zips_digest_and_the_training_steps(models):
    made = sb3.make(_suite_info(), checkpoint=str(models["ppo"]))
    steps = PPO.load(models["ppo"], device="cpu").num_timesteps
    d = made.declaration
    assert d.rollout and d.weights == file_digest(models["ppo"])
    assert d.weights_path == str(models["ppo"].resolve())
    assert d.train_steps == steps == 64 and d.train_time_s is None


def test_nothing_in_the_zip_is_unpickled(models, monkeypatch):
    data = json.loads(zipfile.ZipFile(models["dqn"]).read("data"))
    pickled = {k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v}
    # Classes, spaces, schedules and the policy_kwargs (an activation class) are pickled there.
    assert {"policy_class", "observation_space", "action_space", "policy_kwargs"} <= pickled

    def refuse(*args, **kwargs):
        raise AssertionError("the zip's pickles were read")

    monkeypatch.setattr(save_util.cloudpickle, "loads", refuse)
    monkeypatch.setattr(save_util.pickle, "loads", refuse, raising=False)
    made = sb3.make(_suite_info(), checkpoint=str(models["dqn"]))
    net = made.planner.policy.q_net.q_net
    assert isinstance(net[1], torch.nn.Tanh) and net[0].out_features == 32
    with pytest.raises(AssertionError, match="pickles were read"):
        DQN.load(models["dqn"], device="cpu")  # SB3's own load does unpickle them


def test_config_errors_are_one_line_naming_the_key(models, tmp_path):
    info, ppo = _suite_info(), str(models["ppo"])
    (tmp_path / "notes.zip").write_text("not a zip")
    with zipfile.ZipFile(tmp_path / "other.zip", "w") as archive:
        archive.writestr("weights.bin", b"")
    cases = [
        ({}, "config key 'checkpoint' is required: train a Stable-Baselines3 model on"),
        ({"checkpoint": str(tmp_path / "no.zip")}, f"config key 'checkpoint': {tmp_path}/no.zip"),
        ({"checkpoint": str(tmp_path / "notes.zip")}, "is not a Stable-Baselines3 model zip"),
        ({"checkpoint": str(tmp_path / "other.zip")}, "is not a Stable-Baselines3 model (no"),
        ({"checkpoint": ppo, "algorithm": "DQN"}, "holds a PPO model (policy ActorCritic"),
        ({"checkpoint": ppo, "algorithm": "A2C"}, "holds a PPO model"),
        ({"checkpoint": str(models["dqn"]), "algorithm": "PPO"}, "holds a DQN model"),
        ({"checkpoint": ppo, "algorithm": "SAC"}, "SAC acts in continuous action spaces"),
        ({"checkpoint": ppo, "algorithm": "ppo"}, "none of PPO, A2C, DQN; did you mean 'PPO'?"),
        ({"checkpoint": ppo, "algoritm": "PPO"}, "unknown config key 'algoritm' for planner"),
        ({"checkpoint": ppo, "dtype": "uint8"}, "config key 'dtype': "),
        ({"checkpoint": ppo, "dtype": "int8"}, "config key 'dtype' must be float32 or uint8"),
        ({"checkpoint": ppo, "flatten": False}, "config key 'flatten' is False, but"),
        ({"checkpoint": ppo, "observation": "imag"}, "config key 'observation' must be grid"),
        ({"checkpoint": ppo, "threads": 0}, "config key 'threads' must be in 1..256"),
        (
            {"checkpoint": str(models["cnn"])},
            "config key 'observation' is 'grid', but ",
        ),
    ]
    for config, part in cases:
        with pytest.raises(ConfigError) as caught:
            sb3.make(None if not config else info, **config)
        message = str(caught.value)
        assert part in message and "\n" not in message, (config, message)
        assert "'sb3'" in message


def test_no_checkpoint_on_a_suite_and_models_for_other_suites_are_untrained(models):
    cases = [
        (_suite_info(), {}, "sb3 has no model (config key 'checkpoint'): train a Stable"),
        (
            _suite_info(moves="octile"),
            {"checkpoint": str(models["ppo"])},
            "ppo.zip has 4 actions; movement model 'octile' has 8: train a model on an env "
            "made with moves='octile'",
        ),
        (
            _suite_info(),
            {"checkpoint": str(models["octile"])},
            "octile.zip has 8 actions; movement model '4' has 4",
        ),
        (
            _suite_info(ROOT / "suites" / "random_8x8.yaml"),
            {"checkpoint": str(models["ppo"])},
            "ppo.zip observes [100]; 8x8 maps give [256] with observation='grid': train a model "
            "on this suite's maps",
        ),
    ]
    for info, config, part in cases:
        with pytest.raises(Untrained) as caught:
            sb3.make(info, **config)
        assert part in str(caught.value), str(caught.value)
    # Without a suite, the query's map and movement model are checked when it plans.
    made = sb3.make(None, checkpoint=str(models["ppo"]))
    with pytest.raises(GridbenchError, match=r"8x8 maps give \[256\]"):
        made.planner.plan(Problem(np.zeros((8, 8), bool), (0, 0), (7, 7)), Budget(), None)


@pytest.mark.parametrize("missing", ["stable_baselines3", "torch"])
def test_without_the_learn_extra_it_is_unavailable(missing):
    code = (
        "import sys\n"
        f"sys.modules[{missing!r}] = None\n"
        "from gridbench import registry\n"
        "info = registry.check('sb3')\n"
        "print(info.available, info.error)\n"
        "try:\n"
        "    import planners.sb3\n"
        "except ModuleNotFoundError as exc:\n"
        "    print(type(exc).__name__, exc.name)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(), timeout=120
    )
    assert done.returncode == 0, done.stderr
    listed, raised = done.stdout.strip().splitlines()
    # "No module named 'x'" where it is not installed; blocked here, Python words it otherwise.
    assert listed.startswith("False planner 'sb3' is unavailable: ") and missing in listed
    assert listed.endswith("(pip install 'gridbench[learn]')"), listed
    assert raised == f"ModuleNotFoundError {missing}"
    assert registry.check("sb3").available  # here it is installed


@pytest.mark.slow
def test_gridbench_run_benchmarks_a_trained_model_onto_the_leaderboard(tmp_path, monkeypatch):
    """A PPO trained for a few thousand steps on random_5x5, saved, run by ``gridbench run`` on a
    copy of the suite (40 scenarios) through its ``planners:`` section, then with
    ``--checkpoint sb3=PATH`` (the README's command: the algorithm read from the zip); every
    result is graded by the runner; the leaderboard lists the entry with its training steps."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # SB3's logger folder
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        envs = make_vec_env(
            gridbench.ENV_ID, n_envs=4, seed=0, env_kwargs={"source": "random_5x5", "flatten": True}
        )
        settings = {"n_steps": 128, "batch_size": 128, "n_epochs": 4, "seed": 0, "device": "cpu"}
        model = PPO("MlpPolicy", envs, **settings)
        model.learn(2048)
    finally:
        torch.set_num_threads(before)
    checkpoint = tmp_path / "model.zip"
    model.save(checkpoint)
    text = SUITE_5.read_text()
    assert "count: 2000" in text
    plain = tmp_path / "random_5x5.yaml"
    plain.write_text(text.replace("count: 2000", "count: 40"))
    configured = tmp_path / "random_5x5_sb3.yaml"
    configured.write_text(
        plain.read_text() + f"planners:\n  sb3: {{checkpoint: {checkpoint}, algorithm: PPO}}\n"
    )
    db = tmp_path / "tmp.sqlite"
    done = run_cli("run", str(configured), "--planners", "sb3", "--db", str(db), "--no-progress")
    assert done.returncode == 0, done.stderr
    assert "sb3" in done.stdout and "Traceback" not in done.stderr
    again = run_cli(  # in the driver's process, to save a worker's start (torch, SB3)
        "run", str(plain), "--planners", "sb3", "--checkpoint", f"sb3={checkpoint}",
        "--db", str(db), "--no-progress", "--in-process",
    )  # fmt: skip
    assert again.returncode == 0, again.stderr

    reference = PPO.load(checkpoint, device="cpu")
    scenarios = load_suite(plain).scenarios()
    budget = load_suite(plain).budget
    with Store(db, readonly=True) as store:
        runs = store.runs()
        assert [r["planner"] for r in runs] == ["sb3", "sb3"]
        assert json.loads(runs[0]["planner_config"]) == {
            "algorithm": "PPO",
            "checkpoint": str(checkpoint),
        }
        assert json.loads(runs[1]["planner_config"]) == {"checkpoint": str(checkpoint)}
        stored = [store.results(r["id"]) for r in runs]
    for run, rows in zip(runs, stored, strict=True):
        assert run["train_steps"] == model.num_timesteps and run["train_time_s"] is None
        assert json.loads(run["planner_identity"])["weights"] == file_digest(checkpoint)
        assert len(rows) == 40
        for row in sorted(rows, key=lambda r: r["scenario_index"]):
            scenario = scenarios[row["scenario_index"]]
            if row["status"] == "ok":
                valid, why = validate_path(
                    scenario.grid, scenario.start, scenario.goal, row["path"], budget.max_steps
                )
                assert valid is not None and row["success"], why
                assert row["info"]["outcome"] == "reach"
            else:
                assert row["status"] == "no-path" and not row["success"]
                assert row["reason"] == sb3.FAILURES[row["info"]["outcome"]]
        # The outcomes are SB3's own model's in the env, scenario by scenario.
        env = gymnasium.make(gridbench.ENV_ID, source=str(plain), flatten=True).unwrapped
        for row in rows:
            scenario = scenarios[row["scenario_index"]]
            _, outcome, cells = _env_episode(reference, env, 0, scenario=scenario)
            assert row["info"]["outcome"] == outcome, row
            if outcome == "reach":
                assert row["path"] == [list(cell) for cell in cells]
    assert {r["status"] for rows in stored for r in rows} >= {"ok"}  # it reaches some goals

    out = tmp_path / "board"
    board = run_cli("leaderboard", "--db", str(db), "--out", str(out))
    assert board.returncode == 0, board.stderr
    readme = (out / "README.md").read_text()
    ranked = [line for line in readme.splitlines() if line.startswith(("| 1 | sb3 |", "| 2 | sb3"))]
    assert len(ranked) == 2, readme[:3000]
    for line in ranked:
        assert "k steps" in line  # its training steps, beside its planning time
    assert sum('"algorithm": "PPO"' in line for line in ranked) == 1  # the two configs
    assert "sb3" in (out / "index.html").read_text()
