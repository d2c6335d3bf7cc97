"""research/lv2019/report.py: the remaking command, reading recorded rows, the seed statistics
and the generated table (golden: paper-table3.md and plots/ as committed)."""

from __future__ import annotations

import importlib.util
import itertools
import json
import shlex
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from planners.dqn import checkpoint  # noqa: E402
from planners.dqn.config import FAST, as_dict, config_from  # noqa: E402

STUDY = Path(__file__).resolve().parents[1]


def _load_report():
    """The study's report script, loaded from its file (a study is not an importable package)."""
    spec = importlib.util.spec_from_file_location("lv2019_report", STUDY / "report.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


report = _load_report()


def _sets(command: str) -> dict[str, str]:
    words = shlex.split(command)
    return dict(w.split("=", 1) for flag, w in itertools.pairwise(words) if flag == "--set")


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
    words = shlex.split(report.remaking_command(meta))
    assert words[:5] == ["gridbench", "train", "pn-dqn", "--suite", "suites/random_8x8.yaml"]
    assert words[words.index("--steps") + 1] == "400000" and words[words.index("--seed") + 1] == "2"
    sets = dict(w.split("=", 1) for w in words[words.index("--seed") + 2 :] if "=" in w)
    assert sets == {"lr": "0.001", "breadth": "False", "threads": "1"}
    rebuilt = config_from("pn-dqn", {**FAST, **sets})
    assert as_dict(rebuilt) == as_dict(cfg)


def test_remaking_command_new_flags_and_removed_switches():
    """The paper loop and image observations are written as ``--set``; a removed switch
    (target_bn, lr_decay, select) recorded at its old default is left out, otherwise kept."""
    config = as_dict(config_from("pn-dqn")) | {"target_bn": "running", "lr_decay": "linear"}
    meta = {
        "model": "pn-dqn",
        "config": config,
        "suite": {"path": "suites/random_5x5.yaml"},
        "steps": 150_000,
        "observation": "image",
        "seed": 0,
    }
    command = report.remaking_command(meta)
    assert "--paper" not in command and "--obs" not in command and "--seed" not in command
    assert _sets(command) == {"paper": "true", "obs": "image", "lr_decay": "linear"}


def test_recorded_config_reads_old_and_new_commands():
    """Rows recorded without a config get it from their command: the old ``--paper`` flag and
    ``--set paper=true`` mean the same, and a removed setting stays as recorded."""
    old = "gridbench train pn-dqn --suite s.yaml --paper --steps 150000 --set threads=1"
    new = "gridbench train pn-dqn --suite s.yaml --steps 150000 --set paper=true --set threads=1"
    a = report._recorded_config({"model": "pn-dqn", "command": old + " --set target_bn=batch"})
    b = report._recorded_config({"model": "pn-dqn", "command": new + " --set target_bn=batch"})
    assert a == b and a["num_envs"] == 1 and a["threads"] == 1 and a["target_bn"] == "batch"
    default = "gridbench train pn-dqn --suite s.yaml --steps 400000 --set lr_decay=linear"
    c = report._recorded_config({"model": "pn-dqn", "command": default})
    assert c["num_envs"] == FAST["num_envs"] and c["lr"] == FAST["lr"]
    assert c["lr_decay"] == "linear"
    recorded = {"model": "pn-dqn", "command": default, "config": {"num_envs": 7}}
    assert report._recorded_config(recorded) == {"num_envs": 7}


def test_seed_intervals():
    m, lo, hi = report.mean_ci([0.9, 0.92, 0.94])
    assert m == pytest.approx(0.92) and lo == pytest.approx(0.92 - 4.303 * 0.02 / np.sqrt(3))
    assert hi == pytest.approx(2 * m - lo)
    assert np.isnan(report.mean_ci([0.5])[1])
    d, lo, hi = report.welch_ci([0.95, 0.96, 0.97], [0.80, 0.82, 0.84])
    assert d == pytest.approx(0.14) and 0 < lo < d < hi
    d, lo, hi = report.welch_ci([0.90, 0.80, 0.95], [0.85, 0.91, 0.82])
    assert lo < 0 < hi


def test_paired_difference():
    rng = np.random.default_rng(1)
    a = rng.random(2000) < 0.9
    d, lo, hi = report.paired_difference(a, a)
    assert d == lo == hi == 0.0
    b = a & (rng.random(2000) < 0.9)  # b fails on about a tenth of a's successes
    d, lo, hi = report.paired_difference(a, b)
    assert d == pytest.approx(a.mean() - b.mean()) and 0 < lo < d < hi
    d, lo, hi = report.paired_difference(b, a)
    assert lo < d < hi < 0


def _budget_row(model, seed, held, second):
    """A study row at the paper's 5x5 budget: held-out outcomes ``held`` (booleans), and a
    second-set success estimate (value, low, high)."""
    value, low, high = second
    est = {"value": float(held.mean()), "low": 0.0, "high": 1.0}
    return {
        "model": model, "map": "5x5", "seed": seed, "steps": 1_500_000, "wall_s": 60.0,
        "evaluation": {
            "held_out": {"outcomes": "".join("R" if x else "L" for x in held),
                         "success": est, "accuracy": est},
            "second_set": {"success": {"value": value, "low": low, "high": high}},
        },
    }


def test_paper_budget_verdicts(tmp_path):
    """The gap to the paper is judged on the second set's interval, and an ordering is
    supported across seeds only when every seed supports it."""
    rng = np.random.default_rng(3)
    good = rng.random(2000) < 0.99
    worse = good & (rng.random(2000) < 0.9)
    paper_pn, paper_n = report.PAPER_TABLE3[(5, "pn-dqn")][0], report.PAPER_TABLE3[(5, "n-dqn")][0]
    rows = {
        "a": _budget_row("pn-dqn", 0, good, (paper_pn, paper_pn - 0.004, paper_pn + 0.003)),
        "b": _budget_row("n-dqn", 0, worse, (0.90, 0.88, 0.92)),
        "c": _budget_row("pn-dqn", 1, good, (paper_pn, paper_pn - 0.02, paper_pn + 0.003)),
        "d": _budget_row("n-dqn", 1, worse, (0.90, 0.88, 0.92)),
    }
    study = tmp_path / "study.json"
    study.write_text(json.dumps(rows))
    text = "\n".join(report._paper_budget_section(study))
    assert "| 5×5 | pn-dqn | 0 |" in text and "within 0.01 |" in text
    assert "not resolved at ±0.01" in text  # seed 1's interval reaches below -0.01
    assert f"{0.90 - paper_n:+.4f}" in text and "| below |" in text
    assert "- pn-dqn > n-dqn: supported on every seed" in text
    rows["d"] = _budget_row("n-dqn", 1, good, (0.99, 0.98, 1.0))
    study.write_text(json.dumps(rows))
    text = "\n".join(report._paper_budget_section(study))
    assert "- pn-dqn > n-dqn: cannot be resolved across seeds" in text
    assert "- p-dqn > dqn: no seed has both runs yet" in text


def test_image_section_sets_the_image_run_beside_the_grid_run(tmp_path):
    """The image run is compared with the grid run on the same scenarios (paired), and both
    evaluation curves are listed by step; without an image row there is no section."""
    rng = np.random.default_rng(5)
    grid = rng.random(2000) < 0.95
    image = grid & (rng.random(2000) < 0.8)
    rows = {}
    for name, outcomes, curve in (
        ("grid", grid, [[50000, 0.5], [100000, 0.9]]),
        ("image", image, [[50000, 0.25]]),
    ):
        row = _budget_row("pn-dqn", 0, outcomes, (0.9, 0.88, 0.92))
        row["evaluation"]["second_set"]["outcomes"] = row["evaluation"]["held_out"]["outcomes"]
        row.update(observation=name, steps=300_000, eval_curve=curve, command=f"train {name}")
        rows[name] = row
    study = tmp_path / "image.json"
    study.write_text(json.dumps({"grid": rows["grid"]}))
    assert report._image_section(study) == []
    study.write_text(json.dumps(rows))
    text = "\n".join(report._image_section(study))
    d = image.mean() - grid.mean()
    assert "| image | 300,000 |" in text and f"{d:+.4f}" in text and ": below |" in text
    assert "| 50,000 | 0.500 | 0.250 |" in text and "| 100,000 | 0.900 | – |" in text
    assert "- `train image`" in text


def test_committed_table_is_what_the_command_writes(tmp_path):
    if not list(checkpoint.SHIPPED_DIR.glob("*.pt")):
        pytest.skip("no shipped checkpoints")
    results = STUDY / "results"
    out = report.table(
        out=tmp_path / "paper-table3.md",
        seeds_file=results / "dqn-seeds.json",
        budget_file=results / "dqn-budget.json",
        target_bn_file=results / "dqn-target-bn.json",
        lr_decay_file=results / "dqn-lr-decay.json",
        paper_loop_file=results / "dqn-paper-loop.json",
        select_file=results / "dqn-select.json",
        fast_file=results / "dqn-fast-30.json",
        bf16_file=results / "dqn-bf16.json",
        ratio_file=results / "dqn-ratio-2.json",
        between_file=results / "dqn-between.json",
        second_seed_file=results / "dqn-fast-seed1.json",
        image_note=results / "dqn-image-cost.md",
        paper_budget_file=results / "dqn-paper-budget.json",
        image_file=results / "dqn-image.json",
    )
    assert out.read_text() == (STUDY / "paper-table3.md").read_text()
    plots = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert plots == sorted(p.name for p in (STUDY / "plots").iterdir())
    for name in plots:
        assert (tmp_path / "plots" / name).read_bytes() == (STUDY / "plots" / name).read_bytes()
