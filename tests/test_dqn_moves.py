"""The four DQN models are the 2019 paper's 4-action models: under another movement model
their factories refuse as not applicable (with the reason) and their trainers refuse to train."""

from __future__ import annotations

import pytest
from conftest import ROOT

from gridbench import registry
from gridbench.api import NotApplicable, SuiteInfo
from gridbench.errors import GridbenchError
from gridbench.suite import load_suite
from gridbench.training import spec_for
from planners.dqn import checkpoint
from planners.dqn.trainer import DQN_TRAINER, PN_DQN_TRAINER

SUITE_8 = ROOT / "suites" / "random_8x8.yaml"
MODELS = ("dqn", "p-dqn", "n-dqn", "pn-dqn")


def info(moves: str) -> SuiteInfo:
    suite = load_suite(SUITE_8)
    return SuiteInfo(suite.name, suite.distribution(), suite.budget, str(SUITE_8), moves=moves)


@pytest.mark.parametrize("moves", ["octile", "moore"])
@pytest.mark.parametrize("model", MODELS)
def test_the_factories_refuse_another_movement_model(model: str, moves: str) -> None:
    expected = (
        f"{model} has 4 actions (the 2019 paper's MDP); this suite's movement model is {moves}"
    )
    with pytest.raises(NotApplicable) as refused:
        registry.build(model, {}, info(moves))
    assert str(refused.value) == expected
    # A checkpoint of the suite's own distribution does not change that: it has 4 actions too.
    shipped = checkpoint.find(model, "grid", dict(info("4").distribution))
    assert shipped is not None
    with pytest.raises(NotApplicable, match="has 4 actions"):
        registry.build(model, {"checkpoint": str(shipped)}, info(moves))


def test_the_4_connected_suite_still_finds_its_shipped_weights() -> None:
    built = registry.build("dqn", {}, info("4"))
    assert built.declaration.weights and built.declaration.rollout


@pytest.mark.parametrize("trainer", [DQN_TRAINER, PN_DQN_TRAINER])
def test_the_trainers_refuse_another_movement_model(trainer, tmp_path) -> None:
    suite = load_suite(SUITE_8).with_moves("octile")
    with pytest.raises(GridbenchError) as refused:
        trainer.train(spec_for(suite), steps=10, out=str(tmp_path / "x.pt"), progress=False)
    message = str(refused.value)
    assert "\n" not in message
    assert message == (
        f"{trainer.model} has 4 actions (the 2019 paper's MDP) and cannot train on "
        f"{suite.name}, whose movement model is octile"
    )
    assert not list(tmp_path.iterdir())
