"""planners/dqn/report.py: the remaking command, the seed statistics and the generated table."""

from __future__ import annotations

import shlex

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from planners.dqn import checkpoint  # noqa: E402
from planners.dqn.config import FAST, as_dict, config_from  # noqa: E402
from planners.dqn.report import (  # noqa: E402
    mean_ci,
    paired_difference,
    remaking_command,
    table,
    welch_ci,
)
from tests.conftest import ROOT  # noqa: E402


def test_remaking_command_rebuilds_the_recorded_config():
    cfg = config_from("pn-dqn", {**FAST, "lr": 1e-3, "breadth": False, "threads": 1})
    meta = {
        "model": "pn-dqn",
        "config": as_dict(cfg),
        "suite": {"path": "suites/random_8x8.yaml"},
        "steps": 400_000,
        "observation": "grid",
        "seed": 2,
    }
    words = shlex.split(remaking_command(meta))
    assert words[:5] == ["gridbench", "train", "pn-dqn", "--suite", "suites/random_8x8.yaml"]
    assert words[words.index("--steps") + 1] == "400000" and words[words.index("--seed") + 1] == "2"
    sets = dict(w.split("=", 1) for w in words[words.index("--seed") + 2 :] if "=" in w)
    assert sets == {"lr": "0.001", "breadth": "False", "threads": "1"}
    rebuilt = config_from("pn-dqn", {**FAST, **sets})
    assert as_dict(rebuilt) == as_dict(cfg)


def test_seed_intervals():
    m, lo, hi = mean_ci([0.9, 0.92, 0.94])
    assert m == pytest.approx(0.92) and lo == pytest.approx(0.92 - 4.303 * 0.02 / np.sqrt(3))
    assert hi == pytest.approx(2 * m - lo)
    assert np.isnan(mean_ci([0.5])[1])
    d, lo, hi = welch_ci([0.95, 0.96, 0.97], [0.80, 0.82, 0.84])
    assert d == pytest.approx(0.14) and 0 < lo < d < hi
    d, lo, hi = welch_ci([0.90, 0.80, 0.95], [0.85, 0.91, 0.82])
    assert lo < 0 < hi


def test_paired_difference():
    rng = np.random.default_rng(1)
    a = rng.random(2000) < 0.9
    d, lo, hi = paired_difference(a, a)
    assert d == lo == hi == 0.0
    b = a & (rng.random(2000) < 0.9)  # b fails on about a tenth of a's successes
    d, lo, hi = paired_difference(a, b)
    assert d == pytest.approx(a.mean() - b.mean()) and 0 < lo < d < hi
    d, lo, hi = paired_difference(b, a)
    assert lo < d < hi < 0


def test_committed_table_is_what_the_command_writes(tmp_path):
    if not list(checkpoint.SHIPPED_DIR.glob("*.pt")):
        pytest.skip("no shipped checkpoints")
    committed = ROOT / "leaderboard" / "paper-table3.md"
    out = table(
        out=tmp_path / "paper-table3.md",
        seeds_file=ROOT / "leaderboard" / "dqn-seeds.json",
        budget_file=ROOT / "leaderboard" / "dqn-budget.json",
        target_bn_file=ROOT / "leaderboard" / "dqn-target-bn.json",
        lr_decay_file=ROOT / "leaderboard" / "dqn-lr-decay.json",
        paper_loop_file=ROOT / "leaderboard" / "dqn-paper-loop.json",
        select_file=ROOT / "leaderboard" / "dqn-select.json",
        fast_file=ROOT / "leaderboard" / "dqn-fast-30.json",
        bf16_file=ROOT / "leaderboard" / "dqn-bf16.json",
        ratio_file=ROOT / "leaderboard" / "dqn-ratio-2.json",
        between_file=ROOT / "leaderboard" / "dqn-between.json",
        second_seed_file=ROOT / "leaderboard" / "dqn-fast-seed1.json",
        image_note=ROOT / "leaderboard" / "dqn-image-cost.md",
    )
    assert out.read_text() == committed.read_text()
    for name in (tmp_path / "plots").iterdir():
        assert name.read_bytes() == (ROOT / "leaderboard" / "plots" / name.name).read_bytes()
