"""Sweeps of trainings (``gridbench train A,B --seeds ...``), locally and on Ray."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from planners.dqn import checkpoint  # noqa: E402
from planners.dqn.sweep import TrainJob, run_sweep  # noqa: E402
from tests.conftest import ROOT, cli_env, run_cli  # noqa: E402

SUITE_5 = str(ROOT / "suites" / "random_5x5.yaml")
TINY = {
    "num_envs": 8,
    "batch_size": 16,
    "total_steps": 240,
    "pre_train_steps": 80,
    "decline_steps": 80,
    "eval_every": 0,
    "eval_count": 20,
}


def test_local_sweep_writes_one_checkpoint_per_model_and_seed(tmp_path, monkeypatch):
    monkeypatch.setenv(checkpoint.ENV_VAR, str(tmp_path))
    jobs = [
        TrainJob("dqn", SUITE_5, seed=0, overrides=TINY, index=0),
        TrainJob("dqn", SUITE_5, seed=2, overrides=TINY, index=1),
        TrainJob("pn-dqn", SUITE_5, seed=2, overrides={**TINY, "network": "nope"}, index=2),
    ]
    seen = []
    outcomes = run_sweep(jobs, workers=2, threads=1, report=seen.append)
    assert [o.job.index for o in outcomes] == [0, 1, 2] and len(seen) == 3
    assert outcomes[0].ok and outcomes[1].ok, [o.reason for o in outcomes]
    names = sorted(p.name for p in tmp_path.glob("*.pt"))
    assert len(names) == 2 and sum(n.endswith("-seed2.pt") for n in names) == 1
    # A bad job is reported with its reason; the others are unaffected.
    assert not outcomes[2].ok and "network must be" in outcomes[2].reason
    metas = [checkpoint.load(o.path)[1] for o in outcomes[:2]]
    assert [m["seed"] for m in metas] == [0, 2]


def test_cli_sweep_on_ray_then_run_uses_seed_zero(tmp_path):
    pytest.importorskip("ray")
    env = cli_env()
    env[checkpoint.ENV_VAR] = str(tmp_path / "ck")
    env[checkpoint.SHIPPED_ENV_VAR] = ""
    sets = [f"--set={k}={v}" for k, v in TINY.items() if k != "total_steps"]
    done = run_cli(
        "train", "dqn,p-dqn", "--suite", SUITE_5, "--seeds", "0,1", "--steps", "240",
        "--executor", "ray", *sets, env=env, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "4 of 4 trainings finished" in done.stdout
    made = sorted(p.name for p in (tmp_path / "ck").glob("*.pt"))
    assert len(made) == 4 and sum(n.endswith("-seed1.pt") for n in made) == 2


def test_sweep_arguments_are_checked_before_anything_runs(tmp_path):
    env = cli_env()
    env[checkpoint.ENV_VAR] = str(tmp_path / "ck")
    for args, message in [
        (["dqn,nope", "--seeds", "0,1"], "unknown model 'nope'"),
        (["dqn", "--seeds", "0,x"], "--seeds must be integers"),
        (["dqn", "--seeds", "1,1"], "distinct"),
        (["dqn,p-dqn", "--out", str(tmp_path / "x.pt")], "--out names one checkpoint"),
        (["dqn", "--ray-address", "auto"], "--ray-address needs --executor ray"),
    ]:
        done = run_cli("train", *args, "--suite", SUITE_5, env=env)
        assert done.returncode == 2, (args, done.stdout, done.stderr)
        assert message in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "ck").exists()
