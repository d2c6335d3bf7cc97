"""Training throughput of the four DQN-family models on 8x8 maps (run with --benchmark-only).

Each round trains a short run after a short pre-training and reports, in ``extra_info``,
environment steps per second and gradient steps per second of the learning phase, for the
paper-exact loop (1 environment, 1 gradient step of 32 per step) and the faster default of
``gridbench train`` (``config.FAST``: 32 environments, 1 gradient step of 128 per vector step:
4 samples per environment step). Groups: one per observation and loop, such as
``dqn-8x8-grid-paper-loop-per-short-training-run`` (the four models; a round is one short run),
and ``dqn-8x8-default-loop-per-iteration-part`` (a round is one call of one part).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from gridbench.suite import load_suite  # noqa: E402
from gridbench.training import spec_for  # noqa: E402
from planners.dqn.config import FAST, config_from  # noqa: E402
from planners.dqn.train import train  # noqa: E402
from tests.conftest import ROOT  # noqa: E402

SUITE_8 = ROOT / "suites" / "random_8x8.yaml"
LEARN_STEPS = {"grid": 256, "image": 16}
LOOPS = {"paper": {"num_envs": 1, "batch_size": 32, "gradient_steps": 1}, "fast": FAST}


@pytest.mark.parametrize("loop", ["paper", "fast"])
@pytest.mark.parametrize("observation", ["grid", "image"])
@pytest.mark.parametrize("model", ["dqn", "p-dqn", "n-dqn", "pn-dqn"])
def test_training_throughput(benchmark, tmp_path, model, observation, loop):
    suite = spec_for(load_suite(SUITE_8))
    settings = dict(LOOPS[loop])
    k = settings["num_envs"]
    pre = 32 * k
    learn = max(LEARN_STEPS[observation], 4 * k) if loop == "paper" else 16 * k
    if observation == "image" and loop == "fast":
        learn = 4 * k
    cfg = config_from(
        model,
        {
            **settings,
            "pre_train_steps": pre,
            "total_steps": pre + learn,
            "eval_every": 0,
            "eval_count": 16,
            "log_every": pre,
            "threads": 2,
        },
    )
    benchmark.group = f"dqn-8x8-{observation}-{loop}-loop-per-short-training-run"
    timing = {}

    def run():
        t0 = time.perf_counter()
        result = train(
            cfg,
            suite,
            observation=observation,
            out=tmp_path / "ck.pt",
            restart=True,
            progress=False,
        )
        timing["total_s"] = time.perf_counter() - t0
        return result

    result = benchmark.pedantic(run, rounds=1, iterations=1)
    assert result.steps >= pre + learn
    # The learning phase's own speed, from the training curves.
    rows = result.curves.read_text().splitlines()
    last = dict(zip(rows[0].split(","), rows[-1].split(","), strict=True))
    steps_per_s = float(last["steps_per_s"])
    benchmark.extra_info.update(
        env_steps_per_s=round(steps_per_s, 1),
        updates_per_s=round(steps_per_s * settings["gradient_steps"] / k, 1),
        samples_per_env_step=settings["batch_size"] * settings["gradient_steps"] / k,
        num_envs=k,
    )


#: The parts of one iteration of the default loop (PN-DQN 8x8, grid), each timed alone on
#: both cores: what bounds the default's speed. 2.0 M steps at 32 environments are 57 800
#: gradient steps after pre-training, so the parts of one gradient step times 57 800 are the
#: least a full run can take with the default's replay ratio.
ITERATION_PARTS = ("online forward+backward", "target forward", "clip+adam", "action pass")


@pytest.mark.parametrize("part", ITERATION_PARTS)
def test_default_iteration_parts(benchmark, part):
    from planners.dqn.networks import q_input, q_network

    torch.set_num_threads(2)
    rng = np.random.default_rng(0)
    batch, envs = FAST["batch_size"], FAST["num_envs"]
    q_net, target_net = (q_network("dense", "grid", 8, 8) for _ in range(2))
    target_net.load_state_dict(q_net.state_dict())
    target_net.eval()
    opt = torch.optim.Adam(q_net.parameters(), lr=FAST["lr"])

    def states(count):
        grids = rng.random((count, 8, 8)) < 0.2
        return q_input(grids, rng.integers(64, size=count), rng.integers(64, size=count), "grid")

    s, s_next, s_act = states(batch), states(batch), states(envs)
    actions = torch.from_numpy(rng.integers(4, size=(batch, 1)))

    def online():
        q_net.train()
        q_net(s).gather(1, actions).sum().backward()

    def target():
        with torch.no_grad():
            target_net(s_next).max(dim=1)

    def step():
        torch.nn.utils.clip_grad_norm_(q_net.parameters(), FAST["max_grad_norm"])
        opt.step()

    def act():
        q_net.eval()
        with torch.no_grad():
            q_net(s_act).argmax(dim=1)

    online()  # gradients for clip+adam
    run = dict(zip(ITERATION_PARTS, (online, target, step, act), strict=True))[part]
    benchmark.group = "dqn-8x8-default-loop-per-iteration-part"
    benchmark.pedantic(run, rounds=50, iterations=1, warmup_rounds=5)
    per_call = benchmark.stats.stats.mean
    benchmark.extra_info.update(
        ms=round(per_call * 1e3, 2), minutes_for_57800=round(per_call * 57_800 / 60, 1)
    )
