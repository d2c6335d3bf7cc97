"""The Lv et al. 2019 reproduction: shipping, evaluating and reporting the trained models (the
paper's Table 3 beside ours). A study script, run from the repository root (suite and
checkpoint paths are relative to it; ``make -C research/lv2019 ...`` does that):

    python research/lv2019/report.py ship CHECKPOINT...   # copy into planners/dqn/shipped/
    python research/lv2019/report.py seeds CHECKPOINT...  # evaluate a seed study
    python research/lv2019/report.py budget CHECKPOINT... # one run kept at several budgets
    python research/lv2019/report.py runs CHECKPOINT...   # runs with different settings
    python research/lv2019/report.py select CHECKPOINT... # select=best runs, last weights
    python research/lv2019/report.py paper-budget CKPT... # the runs at the paper's budgets
    python research/lv2019/report.py table                # paper-table3.md + plots
    python research/lv2019/report.py image-cost           # measure image observations' cost

It uses gridbench and planners as any user does; nothing imports it.

``ship`` copies a checkpoint made by ``gridbench train`` into the package (``SHIPPED``), where
``gridbench run`` finds it when the user has trained none of their own. On the way it adds the
provenance (the ``gridbench train`` command that remakes it, the commit, the machine) and the
evaluation of the shipped weights themselves: greedy rollouts on the training suite's held-out
scenarios (its own seed and count) and on a second set drawn with another seed
(``SECOND_SEED_OFFSET``), each with a 95% bootstrap interval. Weights are stored as float16
(the evaluation is of the stored weights, so the recorded figures are exactly what a user
gets); the training curves are copied next to each file.

``seeds`` evaluates several checkpoints the same way and writes ``results/dqn-seeds.json``;
``table`` turns the shipped provenance and the study files in ``results/`` into
``paper-table3.md`` and the training-curve plots (the paper's Figures 8 and 10) under
``plots/`` (all in this folder, ``research/lv2019/``).

Recorded rows are history: their configs may hold settings that were tried and removed
(``target_bn``, ``lr_decay``, ``select``) and their commands the old flags (``--paper``,
``--obs``). They are rendered from what was recorded; new commands use ``--set paper=true`` and
``--set obs=...``.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import platform
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from gridbench.errors import GridbenchError
from planners.dqn.checkpoint import SHIPPED_DIR as SHIPPED

#: This study's folder, and the study files in it.
HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
#: Queries whose outcomes are recorded one by one (for the reproduction test).
RECORDED = 500
#: The second evaluation set is drawn with the suite's seed plus this.
SECOND_SEED_OFFSET = 1_000
#: The paper's Table 3 (test, last 50 000 steps): (map side, model) -> (success, accuracy, loss).
PAPER_TABLE3: dict[tuple[int, str], tuple[float, float, float]] = {
    (5, "dqn"): (0.9929, 0.9937, 3.4507e-4),
    (5, "p-dqn"): (0.9940, 0.9985, 1.1275e-4),
    (5, "n-dqn"): (0.9949, 0.9966, 1.4953e-4),
    (5, "pn-dqn"): (0.9958, 0.9995, 4.0800e-5),
    (8, "dqn"): (0.9757, 0.9858, 7.2958e-4),
    (8, "p-dqn"): (0.9775, 0.9912, 2.6321e-4),
    (8, "n-dqn"): (0.9857, 0.9930, 2.5677e-4),
    (8, "pn-dqn"): (0.9870, 0.9970, 1.0741e-4),
}
MODELS = ("dqn", "p-dqn", "n-dqn", "pn-dqn")
#: Two-sided 95% Student t quantiles by degrees of freedom (mean across seeds).
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}
#: Settings the remaking command leaves out (``--steps`` gives the total).
_LEFT_OUT = {"total_steps", "model"}
#: Settings that were tried and removed, at the value they had by default: a recorded config
#: holding one at this value ran without it (README.md, "Rejected switches").
_REMOVED_DEFAULTS = {"target_bn": "running", "lr_decay": "none", "select": "last"}


# -- evaluation -------------------------------------------------------------------------------


def evaluate(path: str | Path, suite: Any, seed: int, count: int) -> dict[str, Any]:
    """Greedy rollouts of checkpoint ``path`` (loaded as ``gridbench run`` loads it) on
    ``count`` scenarios of ``suite`` drawn with ``seed``: success and accuracy with 95%
    bootstrap intervals (accuracy = optimum / steps over successes, as the runner grades)."""
    import torch

    from gridbench.stats import bootstrap_ci
    from planners.dqn.planner import DQNPlanner
    from planners.dqn.train import scenario_arrays

    planner = DQNPlanner(path)
    from gridbench.training import spec_for

    grids, starts, goals, optimal = scenario_arrays(spec_for(suite), seed, count)
    with torch.inference_mode():
        reached, crashed, steps, _ = planner._rollout(grids, starts, goals, planner.max_steps)
    ratio = np.where(reached, optimal / np.maximum(steps, 1), np.nan)
    success = bootstrap_ci(reached.astype(float))
    accuracy = bootstrap_ci(ratio[reached]) if reached.any() else None

    def est(e: Any) -> dict[str, float] | None:
        return None if e is None else {"value": e.value, "low": e.low, "high": e.high}

    code = "".join(np.where(reached, "R", np.where(crashed, "C", "L")))
    return {
        "suite": suite.name,
        "seed": seed,
        "scenarios": int(count),
        # Per-query outcome of every scenario (Reach, Crash, step Limit), for paired
        # comparisons between checkpoints on the same scenarios.
        "outcomes": code,
        # And of the first RECORDED with their steps, so a test can check that `gridbench run`
        # reproduces them query by query.
        "first_outcomes": code[:RECORDED],
        "first_steps": [int(x) for x in steps[:RECORDED]],
        "success": est(success),
        "accuracy": est(accuracy),
        "crash": float(crashed.mean()),
        "step_limit": float((~reached & ~crashed).mean()),
    }


def evaluations(path: str | Path, suite: Any) -> dict[str, Any]:
    """The held-out set (the suite's own seed and count) and the second set."""
    return {
        "held_out": evaluate(path, suite, suite.seed, suite.count),
        "second_set": evaluate(path, suite, suite.seed + SECOND_SEED_OFFSET, suite.count),
    }


# -- provenance and shipping ------------------------------------------------------------------


def is_paper_loop(config: dict[str, Any]) -> bool:
    """Whether a recorded config ran the paper-exact loop: every setting ``FAST`` changes (what
    ``--set paper=true`` leaves out) at the config's own default."""
    from planners.dqn.config import FAST, as_dict, config_from

    paper = as_dict(config_from(config["model"]))
    return all(config.get(k) == paper[k] for k in FAST)


def remaking_command(meta: dict[str, Any]) -> str:
    """The ``gridbench train`` command that remakes a checkpoint from its recorded config."""
    from planners.dqn.config import FAST, as_dict, config_from

    config = meta["config"]
    paper_loop = is_paper_loop(config)
    default = _REMOVED_DEFAULTS | as_dict(
        config_from(meta["model"], {} if paper_loop else dict(FAST))
    )
    chosen = {"paper": "true"} if paper_loop else {}
    if meta["observation"] != "grid":
        chosen["obs"] = meta["observation"]
    chosen |= {
        k: v
        for k, v in config.items()
        if k not in _LEFT_OUT and k not in chosen and default.get(k) != v
    }
    parts = [
        f"gridbench train {meta['model']} --suite {meta['suite']['path']}",
        f"--steps {meta['steps']}",
        *([f"--seed {meta['seed']}"] if meta["seed"] else []),
        *(f"--set {k}={v}" for k, v in chosen.items()),
    ]
    return " ".join(parts)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short=12", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).resolve().parent,
        )
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def ship(path: str | Path, commit: str | None = None, folder: Path = SHIPPED) -> Path:
    """Copy checkpoint ``path`` into ``folder`` with provenance and evaluation; returns the new
    file. Its name is the one ``gridbench run`` looks for (seed suffix dropped)."""
    import torch

    from gridbench.suite import load_suite
    from planners.dqn import checkpoint

    tensors, meta = checkpoint.load(path)
    suite = load_suite(meta["suite"]["path"])
    if checkpoint.distribution_hash(suite.distribution()) != meta["distribution_hash"]:
        raise GridbenchError(f"{path}: {suite.path} no longer draws the maps it was trained on")
    meta["provenance"] = {
        "command": remaking_command(meta),
        "commit": commit or _commit(),
        "steps": meta["steps"],
        "seed": meta["seed"],
        "wall_s": meta["wall_s"],
        "machine": machine(),
        "weights": "float16",
    }
    half = {
        name: {k: v.to(torch.float16) if v.is_floating_point() else v for k, v in state.items()}
        for name, state in tensors.items()
    }
    name = checkpoint.checkpoint_name(meta["model"], meta["observation"], meta["distribution"])
    target = folder / name
    checkpoint.save(target, half, meta)
    meta["evaluation"] = evaluations(target, suite)
    checkpoint.save(target, half, meta)
    curves = checkpoint.curves_path(path)
    if curves.is_file():
        shutil.copyfile(curves, checkpoint.curves_path(target))
    return target


def shipped_meta(folder: Path = SHIPPED) -> list[dict[str, Any]]:
    from planners.dqn import checkpoint

    return [checkpoint.load(p)[1] | {"_file": p.name} for p in sorted(folder.glob("*.pt"))]


def write_provenance(folder: Path = SHIPPED) -> Path:
    """``provenance.json``: what every shipped file is, readable without torch."""
    rows = []
    for meta in shipped_meta(folder):
        rows.append(
            {
                "file": meta["_file"],
                "model": meta["model"],
                "observation": meta["observation"],
                "map": f"{meta['height']}x{meta['width']}",
                "suite": meta["suite"],
                "provenance": meta["provenance"],
                "training": meta["metrics"],
                "evaluation": meta["evaluation"],
                "versions": meta["versions"],
            }
        )
    out = folder / "provenance.json"
    out.write_text(json.dumps(rows, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return out


# -- the seed and budget studies -------------------------------------------------------------


def _study_row(path: str | Path) -> dict[str, Any]:
    """Evaluation (held-out and second set) and provenance of one checkpoint, with its
    held-out evaluation curve (every ``eval_every`` steps during training) when its CSV is
    next to it."""
    from gridbench.suite import load_suite
    from planners.dqn import checkpoint

    _, meta = checkpoint.load(path)
    suite = load_suite(meta["suite"]["path"])
    curve, losses = [], []
    csv_path = checkpoint.curves_path(Path(path))
    if csv_path.is_file():
        for r in _read_curves(csv_path):
            if r.get("loss") not in ("", None):
                losses.append(float(r["loss"]))
            if r.get("eval_success") not in ("", None):
                curve.append([int(r["step"]), float(r["eval_success"])])
    row = {
        "model": meta["model"],
        "observation": meta["observation"],
        "map": f"{meta['height']}x{meta['width']}",
        "seed": meta["seed"],
        "steps": meta["steps"],
        "wall_s": meta["wall_s"],
        "command": remaking_command(meta),
        "training": meta["metrics"],
        "eval_curve": curve,
        "max_loss": max(losses) if losses else None,
        "config": meta["config"],
        "selected": meta.get("selected"),
        "evaluation": evaluations(path, suite),
    }
    held = row["evaluation"]["held_out"]
    print(f"{path} ({meta['steps']:,} steps): held-out success {held['success']['value']:.4f}")
    return row


def _study(paths: list[str], out: Path, key: Any) -> Path:
    rows = json.loads(out.read_text()) if out.is_file() else {}
    for path in paths:
        row = _study_row(path)
        rows[key(Path(path), row)] = row
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return out


def seed_study(paths: list[str], out: Path) -> Path:
    """Evaluate each checkpoint (held-out and second set) into ``out`` (JSON), keyed by file."""
    return _study(paths, out, lambda path, row: path.name)


def budget_study(paths: list[str], out: Path) -> Path:
    """Evaluate checkpoints of one run saved at several budgets into ``out`` (JSON), keyed by
    model, map, seed and steps (the files share a name, so each lies in its own folder)."""
    return _study(
        paths,
        out,
        lambda path, row: f"{row['model']} {row['map']} seed {row['seed']} {row['steps']}",
    )


def runs_study(paths: list[str], out: Path) -> Path:
    """Evaluate runs that differ in their settings into ``out`` (JSON), keyed by the command
    that remakes each (the files may share a name and a budget)."""
    return _study(paths, out, lambda path, row: row["command"])


def select_study(paths: list[str], out: Path) -> Path:
    """Evaluate runs kept with ``select=best`` and their last weights into ``out`` (JSON),
    keyed by model, map, seed, steps and ``select``."""
    return _study(
        paths,
        out,
        lambda path, row: (
            f"{row['model']} {row['map']} seed {row['seed']} {row['steps']} "
            f"select={row['config'].get('select', 'last')}"
        ),
    )


def paper_budget_study(paths: list[str], out: Path) -> Path:
    """Evaluate the runs at the paper's budgets (issue 21) into ``out`` (JSON), keyed by
    model, map and seed."""
    return _study(paths, out, lambda path, row: f"{row['model']} {row['map']} seed {row['seed']}")


def mean_ci(values: list[float]) -> tuple[float, float, float]:
    """Mean and 95% t interval across seeds (nan interval for one value)."""
    x = np.asarray(values, dtype=float)
    m = float(x.mean())
    if x.size < 2:
        return m, float("nan"), float("nan")
    half = T95.get(x.size - 1, 1.96) * float(x.std(ddof=1)) / math.sqrt(x.size)
    return m, m - half, m + half


def welch_ci(a: list[float], b: list[float]) -> tuple[float, float, float]:
    """Difference of means mean(a) - mean(b) with a 95% Welch t interval."""
    a_, b_ = np.asarray(a, float), np.asarray(b, float)
    d = float(a_.mean() - b_.mean())
    va, vb = a_.var(ddof=1) / a_.size, b_.var(ddof=1) / b_.size
    se = math.sqrt(va + vb)
    if se == 0:
        return d, d, d
    df = (va + vb) ** 2 / (va**2 / (a_.size - 1) + vb**2 / (b_.size - 1))
    t = T95.get(max(1, int(df)), 1.96)
    return d, d - t * se, d + t * se


# -- the table --------------------------------------------------------------------------------


def _fmt(x: float | None, digits: int = 4) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _est(e: dict[str, float] | None) -> str:
    if e is None:
        return "–"
    return f"{e['value']:.4f} [{e['low']:.4f}, {e['high']:.4f}]"


def _scores(ev: dict) -> str:
    """The held-out success, held-out accuracy and second-set success cells of a table row."""
    return (
        f"{_est(ev['held_out']['success'])} | {_est(ev['held_out']['accuracy'])} "
        f"| {_est(ev['second_set']['success'])}"
    )


def _loss(x: float | None) -> str:
    return "–" if x is None else f"{x:.3e}"


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min"


def table(
    out: Path = HERE / "paper-table3.md",
    seeds_file: Path = RESULTS / "dqn-seeds.json",
    budget_file: Path = RESULTS / "dqn-budget.json",
    target_bn_file: Path = RESULTS / "dqn-target-bn.json",
    lr_decay_file: Path = RESULTS / "dqn-lr-decay.json",
    paper_loop_file: Path = RESULTS / "dqn-paper-loop.json",
    select_file: Path = RESULTS / "dqn-select.json",
    fast_file: Path = RESULTS / "dqn-fast-30.json",
    bf16_file: Path = RESULTS / "dqn-bf16.json",
    ratio_file: Path = RESULTS / "dqn-ratio-2.json",
    between_file: Path = RESULTS / "dqn-between.json",
    second_seed_file: Path = RESULTS / "dqn-fast-seed1.json",
    image_note: Path | None = RESULTS / "dqn-image-cost.md",
    paper_budget_file: Path = RESULTS / "dqn-paper-budget.json",
    image_file: Path = RESULTS / "dqn-image.json",
) -> Path:
    """Write the paper's Table 3 beside ours, the seed study and the training-curve plots."""
    shipped = {(m["height"], m["model"]): m for m in shipped_meta() if m["observation"] == "grid"}
    lines = [
        "# The paper's Table 3 beside ours",
        "",
        "Generated by `make paper-table3` (`python research/lv2019/report.py table`) from the "
        "shipped checkpoints in `planners/dqn/shipped/` and the seed study in "
        "`research/lv2019/results/dqn-seeds.json`. Do not edit by hand.",
        "",
        "- **paper**: Lv et al. 2019, Table 3: the last 50 000 training steps, image "
        "observations, one run per model, the paper's full budgets (1.5 M steps on 5×5, 2.0 M "
        "on 8×8).",
        "- **ours, held-out**: greedy rollouts of the shipped weights on the suite's 2 000 "
        "held-out scenarios (its own seed), and on a second set of 2 000 drawn with seed + "
        f"{SECOND_SEED_OFFSET}; 95% bootstrap intervals. `grid` observations.",
        "- **ours, training**: the ε-greedy episodes of the last quarter of training (the "
        "paper's window is the last 50 000 steps), and the mean TD loss there.",
        "",
        "| map | model | paper success | paper accuracy | paper loss | ours: held-out success "
        "| held-out accuracy | second-set success | training success | training accuracy "
        "| training loss | steps | wall time |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for side in (5, 8):
        for model in MODELS:
            paper = PAPER_TABLE3[(side, model)]
            meta = shipped.get((side, model))
            if meta is None:
                lines.append(
                    f"| {side}×{side} | {model} | {paper[0]:.4f} | {paper[1]:.4f} | "
                    f"{paper[2]:.3e} | not trained | | | | | | | |"
                )
                continue
            ev, tr = meta["evaluation"], meta["metrics"]
            lines.append(
                f"| {side}×{side} | {model} | {paper[0]:.4f} | {paper[1]:.4f} | {paper[2]:.3e} "
                f"| {_scores(ev)} | {_fmt(tr.get('train_success'))} "
                f"| {_fmt(tr.get('train_accuracy'))} | {_loss(tr.get('train_loss'))} "
                f"| {meta['steps']:,} | {_minutes(meta['wall_s'])} |"
            )
    lines += [
        "",
        "Remaking commands (each ran with one torch thread, two or more trainings sharing the "
        "two cores; wall times are as measured, so they include that sharing):",
        "",
    ]
    for side in (5, 8):
        for model in MODELS:
            meta = shipped.get((side, model))
            if meta is not None:
                prov = meta["provenance"]
                lines.append(f"- `{prov['command']}` (commit {prov['commit']})")
    lines += _paper_budget_section(paper_budget_file, budget_file, out.parent / "plots")
    lines += _orderings(shipped, _rows(budget_file))
    lines += _seed_section(seeds_file)
    lines += _budget_section(budget_file, out.parent / "plots")
    lines += _target_bn_section(target_bn_file, seeds_file)
    lines += _lr_decay_section(lr_decay_file, seeds_file, budget_file)
    lines += _select_section(select_file)
    lines += _paper_loop_section(paper_loop_file)
    lines += _fast_section(fast_file, budget_file)
    lines += _speed_change_sections(bf16_file, ratio_file, seeds_file, budget_file)
    lines += _fast_section(
        between_file,
        budget_file,
        "Between the default and the fast-30 run: step size and replay ratio",
        "One thread each, two trainings sharing the two cores (as in the budget study), so "
        "their wall times are not those of a run given both cores; beside the default run of "
        "the same model, seed and budget. Paired differences on the 2 000 held-out scenarios.",
    )
    lines += _fast_section(
        second_seed_file,
        budget_file,
        "The 48-environment bfloat16 run on a second seed",
        "Given both cores, but the test suite ran beside it for part of the run, so its wall "
        "time is not a timing (seed 0's run above is); beside the default run of the same "
        "seed and budget. Paired differences on the 2 000 held-out scenarios.",
    )
    lines += _plots(shipped, out.parent / "plots")
    lines += _image_section(image_file)
    if image_note is not None and image_note.is_file():
        lines += ["", image_note.read_text(encoding="utf-8").strip()]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return out


#: How close to the paper's success a run must come to count as reproducing it (issue 21).
PAPER_TOLERANCE = 0.01
#: The paper's budgets: environment steps in all, per map side.
PAPER_STEPS = {5: 1_500_000, 8: 2_000_000}


def _paper_budget_section(
    study_file: Path, budget_file: Path | None = None, plots: Path | None = None
) -> list[str]:
    """Every run at the paper's budget, each seed scored on the never-used second set beside
    the paper's success, and the paper's orderings judged on every seed. A run of the budget
    study kept at the paper's budget stands in for a seed the paper-budget runs lack. With
    ``plots``, each map's training curves are drawn there (one SVG per map)."""
    lines = ["", "## At the paper's budgets: every model, every seed", ""]

    def at_budget(rows: list[dict]) -> list[dict]:
        return [r for r in rows if r["steps"] == PAPER_STEPS.get(int(r["map"].split("x")[0]))]

    rows = at_budget(_rows(study_file))
    have = {(r["map"], r["model"], r["seed"]) for r in rows}
    stand_ins = [
        r | {"stand_in": True}
        for r in at_budget(_rows(budget_file) if budget_file is not None else [])
        if (r["map"], r["model"], r["seed"]) not in have
    ]
    rows += stand_ins
    if not rows:
        return lines + ["No run at the paper's budgets evaluated yet "
                        "(`python research/lv2019/report.py paper-budget ...`)."]
    lines += [
        "Runs of the default loop at the paper's budgets (1.5 M steps on 5×5, 2.0 M on 8×8), "
        "last weights. Held-out: the suite's 2 000 scenarios (the periodic evaluation during "
        "training used the first 500 of them; nothing was selected on them). Second set: 2 000 "
        f"scenarios drawn with the suite's seed + {SECOND_SEED_OFFSET}, a seed no training, "
        "selection or test uses; the gap to the paper is measured there, with the 95% "
        "bootstrap interval of our success (the paper reports one figure without an interval, "
        f"over its last 50 000 training steps). Within {PAPER_TOLERANCE}: the gap's interval "
        f"lies inside ±{PAPER_TOLERANCE}; below: its upper end is under −{PAPER_TOLERANCE}. "
        "A seed marked (budget study) is that study's run kept at the paper's budget (the same "
        "command; a finished run continued further is bit-identical to one stopped there).",
        "",
        "| map | model | seed | held-out success | held-out accuracy | second-set success "
        "| paper success | gap (second set − paper) | verdict | wall time |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    order = {m: i for i, m in enumerate(MODELS)}
    rows.sort(key=lambda r: (r["map"], order.get(r["model"], 99), r["seed"]))
    for row in rows:
        side = int(row["map"].split("x")[0])
        paper = PAPER_TABLE3[(side, row["model"])][0]
        ev = row["evaluation"]
        second = ev["second_set"]["success"]
        gap, low, high = second["value"] - paper, second["low"] - paper, second["high"] - paper
        if high < -PAPER_TOLERANCE:
            verdict = "below"
        elif low > PAPER_TOLERANCE:
            verdict = "above"
        elif low >= -PAPER_TOLERANCE and high <= PAPER_TOLERANCE:
            verdict = f"within {PAPER_TOLERANCE}"
        else:
            verdict = f"not resolved at ±{PAPER_TOLERANCE}"
        seed = f"{row['seed']} (budget study)" if row.get("stand_in") else str(row["seed"])
        lines.append(
            f"| {side}×{side} | {row['model']} | {seed} | {_scores(ev)} | {paper:.4f} "
            f"| {gap:+.4f} [{low:+.4f}, {high:+.4f}] | {verdict} | {_minutes(row['wall_s'])} |"
        )
    if plots is not None:
        lines += _paper_budget_plots(rows, plots)
    lines += [
        "",
        "The paper's orderings, per seed: paired bootstrap of the difference in held-out "
        "success on the same 2 000 scenarios, for runs of the same seed; across seeds, an "
        "ordering is supported (contradicted) when every seed supports (contradicts) it.",
    ]
    for side in (5, 8):
        by = {(r["model"], r["seed"]): r for r in rows if r["map"] == f"{side}x{side}"}
        seeds = sorted({seed for _, seed in by})
        if not by:
            continue
        lines += ["", f"{side}×{side}:", ""]
        for better, worse in (("pn-dqn", "dqn"), *PAPER_ORDER):
            per_seed, verdicts = [], []
            for seed in seeds:
                a, b = by.get((better, seed)), by.get((worse, seed))
                if a is None or b is None:
                    continue
                d, lo, hi = paired_difference(
                    _outcomes(a["evaluation"]["held_out"]["outcomes"]),
                    _outcomes(b["evaluation"]["held_out"]["outcomes"]),
                )
                v = _verdict(lo, hi).split(" (")[0]
                verdicts.append(v)
                per_seed.append(f"seed {seed} {d:+.4f} [{lo:+.4f}, {hi:+.4f}] {v}")
            if not verdicts:
                lines.append(f"- {better} > {worse}: no seed has both runs yet")
                continue
            if len(verdicts) < 2:
                overall = f"one seed only: {verdicts[0]}"
            elif all(v == "supported" for v in verdicts):
                overall = "supported on every seed"
            elif all(v == "contradicted" for v in verdicts):
                overall = "contradicted on every seed"
            else:
                overall = "cannot be resolved across seeds"
            lines.append(f"- {better} > {worse}: {overall} ({'; '.join(per_seed)})")
    return lines


def _paper_budget_plots(rows: list[dict], folder: Path) -> list[str]:
    """Per map, every paper-budget run's success on the held-out set's first 500 scenarios
    during training, with each model's paper figure as a dotted line of the same colour."""
    plt = _pyplot(folder)
    if plt is None:
        return []
    out = [""]
    for side in (5, 8):
        runs = [r for r in rows if r["map"] == f"{side}x{side}" and r["eval_curve"]]
        if not runs:
            continue
        f, ax = plt.subplots(figsize=(6.4, 3.6))
        colours = {m: f"C{i}" for i, m in enumerate(MODELS)}
        for row in runs:
            ax.plot(
                *zip(*row["eval_curve"], strict=True),
                color=colours[row["model"]],
                linestyle="-" if row["seed"] == 0 else "--",
                marker="o",
                markersize=2,
                linewidth=1,
                label=f"{row['model']} seed {row['seed']}",
            )
        for model in sorted({r["model"] for r in runs}, key=MODELS.index):
            ax.axhline(PAPER_TABLE3[(side, model)][0], color=colours[model], linestyle=":",
                       linewidth=1)
        ax.set_ylim(0.8, 1.0)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("held-out success (first 500)")
        ax.set_title(f"{side}×{side} at the paper's budget (dotted: the paper's success)")
        ax.legend(fontsize=7, ncol=2)
        name = f"dqn-paper-budget-{side}x{side}.svg"
        _save(plt, f, folder, name)
        out.append(f"![{side}×{side} training curves at the paper's budget](plots/{name})")
    return out if len(out) > 1 else []


#: The paper's ordering, as adjacent pairs (better, worse).
PAPER_ORDER = (("pn-dqn", "n-dqn"), ("n-dqn", "p-dqn"), ("p-dqn", "dqn"))


def _verdict(low: float, high: float) -> str:
    if low > 0:
        return "supported"
    if high < 0:
        return "contradicted"
    return "not resolved (the interval includes 0)"


def _orderings(shipped: dict, budget_rows: list[dict]) -> list[str]:
    """The paper's ordering against the shipped models of each size: one seed each, so the
    intervals are over scenarios only (a paired bootstrap of the held-out success
    difference). Models are compared at one budget: a model shipped with a larger one is
    represented by the same run's checkpoint at the others' budget (the budget study)."""
    lines = [
        "",
        "## The paper's ordering on the shipped checkpoints (one seed per model)",
        "",
        "Paired bootstrap (2 000 resamples) of the difference in held-out success on the same "
        "2 000 scenarios. One training seed per model, so this says nothing about "
        "seed-to-seed spread (see the seed study below for that).",
    ]
    for side in (5, 8):
        runs = {m: shipped.get((side, m)) for m in MODELS}
        if any(v is None for v in runs.values()):
            continue
        common = min(r["steps"] for r in runs.values())
        stand_ins = []
        for model, run in runs.items():
            same = _run_at(budget_rows, model, f"{side}x{side}", run["seed"], common)
            if run["steps"] != common and same is not None:
                runs[model] = same
                stand_ins.append(
                    f"{model} is shipped at {run['steps']:,} steps; here its run's "
                    f"{common:,}-step checkpoint (the budget study)."
                )
        steps = ", ".join(sorted({f"{r['steps']:,}" for r in runs.values()}))
        lines += ["", f"{side}×{side}, {steps} steps each:", ""]
        lines += [f"- {text}" for text in stand_ins]
        outcomes = {m: _outcomes(r["evaluation"]["held_out"]["outcomes"]) for m, r in runs.items()}
        for better, worse in (("pn-dqn", "dqn"), *PAPER_ORDER):
            diff, low, high = paired_difference(outcomes[better], outcomes[worse])
            lines.append(
                f"- {better} > {worse}: {diff:+.4f} [{low:+.4f}, {high:+.4f}]: "
                f"{_verdict(low, high)}"
            )
    return lines


def paired_difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """Difference in success mean(a) - mean(b) of two checkpoints on the same scenarios
    (per-scenario booleans), with a 95% paired bootstrap interval (2 000 resamples)."""
    diff = a.astype(float) - b.astype(float)
    idx = np.random.default_rng(0).integers(0, diff.size, size=(2000, diff.size))
    low, high = np.quantile(diff[idx].mean(axis=1), [0.025, 0.975])
    return float(diff.mean()), float(low), float(high)


def _held_out_versus(run: dict, base: dict, word: bool = True) -> str:
    """Paired difference in held-out success of two evaluated runs, "d [low, high]", with
    "below", "above" or "not distinguishable" unless ``word`` is false."""
    d, lo, hi = paired_difference(
        _outcomes(run["evaluation"]["held_out"]["outcomes"]),
        _outcomes(base["evaluation"]["held_out"]["outcomes"]),
    )
    text = f"{d:+.4f} [{lo:+.4f}, {hi:+.4f}]"
    if not word:
        return text
    return text + ": " + ("below" if hi < 0 else "above" if lo > 0 else "not distinguishable")


def _seed_section(seeds_file: Path) -> list[str]:
    lines = ["", "## Several seeds on 8×8", ""]
    if not seeds_file.is_file():
        return lines + ["No seed study yet (`python research/lv2019/report.py seeds ...`)."]
    rows = json.loads(seeds_file.read_text(encoding="utf-8"))
    by_model: dict[str, list[dict]] = {}
    for row in rows.values():
        if row["map"] == "8x8":
            by_model.setdefault(row["model"], []).append(row)
    lines += [
        "Mean across training seeds with a 95% t interval; each seed is scored on the 2 000 "
        "held-out scenarios.",
        "",
        "| model | seeds | held-out success | held-out accuracy | second-set success "
        "| per seed (success) | steps | wall time per run |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    values: dict[str, dict[str, list[float]]] = {}
    for model in MODELS:
        runs = sorted(by_model.get(model, []), key=lambda r: r["seed"])
        if not runs:
            lines.append(f"| {model} | 0 | not trained | | | | | |")
            continue
        succ = [r["evaluation"]["held_out"]["success"]["value"] for r in runs]
        acc = [(r["evaluation"]["held_out"]["accuracy"] or {"value": 0.0})["value"] for r in runs]
        second = [r["evaluation"]["second_set"]["success"]["value"] for r in runs]
        values[model] = {"success": succ, "accuracy": acc}
        s, a, s2 = mean_ci(succ), mean_ci(acc), mean_ci(second)
        per = ", ".join(f"{r['seed']}: {v:.3f}" for r, v in zip(runs, succ, strict=True))
        steps = sorted({r["steps"] for r in runs})
        wall = np.mean([r["wall_s"] for r in runs])
        lines.append(
            f"| {model} | {len(runs)} | {s[0]:.4f} [{_fmt(s[1])}, {_fmt(s[2])}] "
            f"| {a[0]:.4f} [{_fmt(a[1])}, {_fmt(a[2])}] | {s2[0]:.4f} [{_fmt(s2[1])}, "
            f"{_fmt(s2[2])}] | {per} | {', '.join(f'{x:,}' for x in steps)} "
            f"| {_minutes(wall)} |"
        )
    lines += ["", "Differences between models (mean over seeds, 95% Welch interval):", ""]
    pairs = [("pn-dqn", "dqn"), *PAPER_ORDER]
    for a_, b_ in pairs:
        if len(values.get(a_, {}).get("success", [])) < 2:
            continue
        if len(values.get(b_, {}).get("success", [])) < 2:
            continue
        for metric in ("success", "accuracy"):
            d, lo, hi = welch_ci(values[a_][metric], values[b_][metric])
            spread = (
                "larger than the seed-to-seed spread"
                if lo > 0 or hi < 0
                else "within the seed-to-seed spread"
            )
            lines.append(
                f"- {a_} > {b_}, {metric}: {d:+.4f} [{lo:+.4f}, {hi:+.4f}]: "
                f"{_verdict(lo, hi).split(' (')[0]}, {spread}"
            )
    return lines


def _budget_section(budget_file: Path, folder: Path) -> list[str]:
    """The same runs evaluated at several budgets: does a smaller one reach the success of the
    largest? Paired on the 2 000 held-out scenarios, plus the held-out curve of each run."""
    if not budget_file.is_file():
        return []
    rows = json.loads(budget_file.read_text(encoding="utf-8"))
    runs: dict[tuple[str, str, int], list[dict]] = {}
    for row in rows.values():
        runs.setdefault((row["map"], row["model"], row["seed"]), []).append(row)
    lines = [
        "",
        "## Training budget: does a smaller budget reach a larger one's success?",
        "",
        "Each run below was trained once and evaluated at several budgets on its way (a "
        "finished run continued to a larger budget is bit-identical to one trained with that "
        "budget at once; `tests/test_dqn_train.py` checks it). Held-out success on the 2 000 "
        "held-out scenarios; the last column is the paired difference from the largest budget "
        "of the same run on the same scenarios, with a 95% paired bootstrap interval.",
        "",
        "| map | model | seed | steps | wall time | held-out success | held-out accuracy "
        "| second-set success | against the largest budget |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    order = {m: i for i, m in enumerate(MODELS)}
    keys = sorted(runs, key=lambda k: (k[0], order.get(k[1], 99), k[2]))
    for key in keys:
        stages = sorted(runs[key], key=lambda r: r["steps"])
        for row in stages:
            ev = row["evaluation"]
            versus = "(largest)" if row is stages[-1] else _held_out_versus(row, stages[-1])
            lines.append(
                f"| {key[0].replace('x', '×')} | {key[1]} | {key[2]} | {row['steps']:,} "
                f"| {_minutes(row['wall_s'])} | {_scores(ev)} | {versus} |"
            )
    lines += [
        "",
        "Commands (the largest budget of each run):",
        "",
    ]
    for key in keys:
        last = max(runs[key], key=lambda r: r["steps"])
        lines.append(f"- `{last['command']}`")
    lines += _budget_plot(runs, folder)
    return lines


def _rows(*files: Path) -> list[dict]:
    """The evaluated runs of study files (those that exist), in file order."""
    rows: list[dict] = []
    for path in files:
        if path.is_file():
            rows += json.loads(path.read_text(encoding="utf-8")).values()
    return rows


def _variant_section(
    variants: list[dict],
    baselines: list[dict],
    setting: str,
    values: tuple[str, str],
    title: str,
    intro: str,
) -> list[str]:
    """Runs trained with one setting changed (``values``: default, variant) beside the runs of
    the same model, map, seed and budget with the default (``baselines``); paired differences
    on the 2 000 held-out scenarios. A variant run is also set against the largest default
    budget of its model, map and seed when that one is larger."""
    if not variants:
        return []
    default = {(r["model"], r["map"], r["seed"], r["steps"]): r for r in baselines}
    lines = [
        "",
        f"## {title}",
        "",
        intro,
        "",
        f"| map | model | seed | steps | {setting} | held-out success | held-out accuracy "
        "| second-set success | largest TD loss | wall time "
        f"| paired difference ({values[1]} − {values[0]}) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    ordered = sorted(variants, key=lambda r: (r["map"], r["model"], r["seed"], r["steps"]))
    against_largest = []
    for row in ordered:
        key = (row["model"], row["map"], row["seed"], row["steps"])
        for value, run in ((values[0], default.get(key)), (values[1], row)):
            if run is None:
                continue
            ev = run["evaluation"]
            diff = ""
            if run is row and default.get(key) is not None:
                diff = _held_out_versus(row, default[key], word=False)
            if run.get("selected"):
                value += f" (kept step {run['selected']['step']:,})"
            lines.append(
                f"| {row['map'].replace('x', '×')} | {row['model']} | {row['seed']} "
                f"| {row['steps']:,} | {value} | {_scores(ev)} "
                f"| {_loss(run.get('max_loss'))} | {_minutes(run['wall_s'])} | {diff} |"
            )
        same_run = [k for k in default if k[:3] == key[:3]]
        largest = max(same_run, key=lambda k: k[3]) if same_run else None
        if largest is not None and largest[3] > row["steps"]:
            against_largest.append(
                f"- {row['model']} {row['map'].replace('x', '×')} seed {row['seed']}, "
                f"{setting}={values[1]} at {row['steps']:,} steps against {values[0]} at "
                f"{largest[3]:,}: {_held_out_versus(row, default[largest])}"
            )
    if against_largest:
        lines += ["", f"Against the largest budget trained with {setting}={values[0]}:", ""]
        lines += against_largest
    lines += ["", "Commands:", ""]
    lines += [f"- `{r['command']}`" for r in ordered]
    return lines


def _target_bn_section(target_bn_file: Path, seeds_file: Path) -> list[str]:
    return _variant_section(
        _rows(target_bn_file),
        _rows(seeds_file),
        "target_bn",
        ("running", "batch"),
        "The target network's batch norm statistics (`target_bn`)",
        "The same model, seed and budget trained with the target network normalising with "
        "the s' batch's statistics (`--set target_bn=batch`) beside the default (running "
        "statistics, the seed study above). Held-out success on the 2 000 held-out scenarios "
        "and the largest TD loss of a logged training interval.",
    )


def _lr_decay_section(lr_file: Path, seeds_file: Path, budget_file: Path) -> list[str]:
    return _variant_section(
        _rows(lr_file),
        _rows(seeds_file, budget_file),
        "lr_decay",
        ("none", "linear"),
        "A decaying learning rate (`lr_decay`)",
        "The same model and seed trained with the Q network's learning rate falling linearly "
        "from 2.5e-4 at the end of pre-training to 0 at the run's last step (`--set "
        "lr_decay=linear`) beside the constant rate (the budget study above, whose runs "
        "were evaluated on their way to 2.0 M steps; a linear run's schedule depends on its "
        "budget, so each budget is a run of its own). Paired differences on the 2 000 "
        "held-out scenarios.",
    )


def _select_section(select_file: Path) -> list[str]:
    rows = _rows(select_file)
    return _variant_section(
        [r for r in rows if r["config"].get("select") == "best"],
        [r for r in rows if r["config"].get("select", "last") == "last"],
        "select",
        ("last", "best"),
        "Keeping the weights that score best on validation scenarios (`select`)",
        "The same run's checkpoint with the weights of its last step (`select=last`, the "
        "default, as the paper reports) and with the weights that scored best on 500 "
        "validation scenarios at its periodic evaluations (`--set select=best`; the "
        "validation scenarios are drawn with the suite's seed + 2 000, so they are neither "
        "the held-out nor the second set). The runs continue the budget study's runs above, "
        "so the best is taken over the evaluations after the continuation started. Paired "
        "differences on the 2 000 held-out scenarios.",
    )


def _speed_change_sections(
    bf16_file: Path, ratio_file: Path, seeds_file: Path, budget_file: Path
) -> list[str]:
    """The fast-30 run's two changes, each alone beside the default."""
    baselines = _rows(seeds_file, budget_file)
    lines = _variant_section(
        _rows(bf16_file),
        baselines,
        "precision",
        ("float32", "bfloat16"),
        "bfloat16 alone (`precision`)",
        "The default loop with the Q network's passes in bfloat16 while training (`--set "
        "precision=bfloat16`) beside the same run in float32 (the seed study). Paired "
        "differences on the 2 000 held-out scenarios.",
    )
    lines += _variant_section(
        _rows(ratio_file),
        baselines,
        "num_envs",
        ("32", "64"),
        "Half the replay ratio alone (`num_envs=64`)",
        "The default loop with 64 environments instead of 32, so one gradient step of 128 per "
        "vector step replays 2 samples per environment step instead of 4 (`--set "
        "num_envs=64`), float32, beside the default run of the same seed and budget (the "
        "budget study). Paired differences on the 2 000 held-out scenarios.",
    )
    return lines


def _recorded_config(row: dict) -> dict[str, Any]:
    """A study row's config; rows evaluated before rows recorded it get it back from their
    remaking command (the default loop, or the paper's: ``--paper`` in old commands,
    ``--set paper=true`` in new ones, with its ``--set`` settings). A setting the product no
    longer has (``_REMOVED_DEFAULTS``) is kept as the recorded string."""
    if "config" in row:
        return row["config"]
    from planners.dqn.config import FAST, as_dict, config_from

    words = row["command"].split()
    sets = dict(w.split("=", 1) for flag, w in itertools.pairwise(words) if flag == "--set")
    paper = "--paper" in words or sets.pop("paper", "false").lower() == "true"
    sets.pop("obs", None)
    known = as_dict(config_from(row["model"]))
    config = as_dict(
        config_from(
            row["model"],
            ({} if paper else dict(FAST)) | {k: v for k, v in sets.items() if k in known},
        )
    )
    return config | {k: v for k, v in sets.items() if k not in known}


FAST_INTRO = (
    "Runs given both cores (`--set threads=2`) and nothing else running, beside the default "
    "run of the same model, seed and budget (the budget study, one core shared with one other "
    "training). Paired differences on the 2 000 held-out scenarios."
)


def _run_at(
    rows: list[dict], model: str, map_: str, seed: int, steps: int, within: int = 1
) -> dict | None:
    """The first of ``rows`` of that model, map and seed whose budget is ``steps`` or up to
    ``within - 1`` steps fewer (a run of K environments stops at the first multiple of K)."""
    for r in rows:
        if (r["model"], r["map"], r["seed"]) == (model, map_, seed):
            if 0 <= steps - r["steps"] < within:
                return r
    return None


def _same_budget(row: dict, defaults: list[dict]) -> dict | None:
    """The default run of ``row``'s model, map and seed at its budget, to within one vector
    step of ``row``'s environments."""
    k = _recorded_config(row)["num_envs"]
    return _run_at(defaults, row["model"], row["map"], row["seed"], row["steps"], k)


def _fast_section(
    fast_file: Path,
    budget_file: Path,
    title: str = "A full 8×8 training run in under 30 minutes?",
    intro: str = FAST_INTRO,
) -> list[str]:
    """Runs made for the 30-minute target beside the default run of the same model, map and
    seed at the same budget (the budget study), with the loop settings that set their speed."""
    runs = _rows(fast_file)
    if not runs:
        return []
    defaults = _rows(budget_file)
    lines = [
        "",
        f"## {title}",
        "",
        intro,
        "",
        "| model | seed | steps | environments | replayed samples per step | lr | precision "
        "| threads | wall time | held-out success | held-out accuracy | second-set success "
        "| largest TD loss | against the default |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    shown = set()
    for row in sorted(runs, key=lambda r: (r["model"], r["seed"], r["steps"], r["wall_s"])):
        base = _same_budget(row, defaults)
        for run in (base, row):
            if run is None or (run is base and id(base) in shown):
                continue
            shown.add(id(base))
            c, ev = _recorded_config(run), run["evaluation"]
            ratio = c["batch_size"] * c["gradient_steps"] / c["num_envs"]
            versus = "(default)" if run is base else ""
            if run is row and base is not None:
                versus = _held_out_versus(row, base)
            lines.append(
                f"| {run['model']} | {run['seed']} | {run['steps']:,} | {c['num_envs']} "
                f"| {ratio:.3g} | {c['lr']:g} | {c.get('precision', 'float32')} | {c['threads']} "
                f"| {_minutes(run['wall_s'])} | {_scores(ev)} | {_loss(run.get('max_loss'))} "
                f"| {versus} |"
            )
    lines += ["", "Commands:", ""]
    lines += [f"- `{r['command']}`" for r in runs]
    return lines


def _paper_loop_section(loop_file: Path) -> list[str]:
    """The paper-exact loop (``--set paper=true``) beside the default loop trained for as many
    environment steps and for longer, sorted by wall time; paired differences from the
    paper-exact run on the 2 000 held-out scenarios."""
    rows = sorted(_rows(loop_file), key=lambda r: r["wall_s"])
    paper = [r for r in rows if is_paper_loop(_recorded_config(r))]
    if not paper:
        return []
    base = paper[0]
    lines = [
        "",
        "## The paper-exact training loop against the default",
        "",
        f"{base['model']} on {base['map'].replace('x', '×')}, seed {base['seed']}, one torch "
        "thread each (sharing the two cores with one other training). The paper's loop "
        "(`--paper`: one environment, one gradient step of 32 samples per step, Adam lr 1e-4 "
        "without clipping) against the default (`FAST`: 32 environments, one gradient step of "
        "128 per vector step, lr 2.5e-4, gradient norm clipped to 10) at the same number of "
        "environment steps and at larger budgets (continued runs). Last column: paired "
        "difference from the paper-exact run on the 2 000 held-out scenarios.",
        "",
        "| loop | steps | wall time | held-out success | held-out accuracy | second-set success "
        "| against the paper-exact run |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        ev = row["evaluation"]
        versus = "(paper-exact)" if row is base else _held_out_versus(row, base)
        loop = "paper-exact" if row in paper else "default"
        lines.append(
            f"| {loop} | {row['steps']:,} | {_minutes(row['wall_s'])} | {_scores(ev)} | {versus} |"
        )
    lines += ["", "Commands:", ""]
    lines += [f"- `{r['command']}`" for r in rows]
    return lines


def _image_section(image_file: Path) -> list[str]:
    """The image observation (the paper's 80x80 input and Table 1's networks) beside the grid
    observation at the same model, map, seed and budget: held-out and second-set figures,
    paired differences from the grid run on both sets, and both evaluation curves."""
    rows = _rows(image_file)
    grid = [r for r in rows if r.get("observation", "grid") == "grid"]
    image = [r for r in rows if r.get("observation") == "image"]
    if not grid or not image:
        return []
    base = grid[0]

    def versus(run: dict, which: str) -> str:
        d, lo, hi = paired_difference(
            _outcomes(run["evaluation"][which]["outcomes"]),
            _outcomes(base["evaluation"][which]["outcomes"]),
        )
        word = "below" if hi < 0 else "above" if lo > 0 else "not distinguishable"
        return f"{d:+.4f} [{lo:+.4f}, {hi:+.4f}]: {word}"

    lines = [
        "",
        "## The 80×80 image observation, trained once",
        "",
        f"{base['model']} on {base['map'].replace('x', '×')}, seed {base['seed']}: the paper's "
        "input (an 80×80 image of the map, agent and goal; Table 1's network) against the "
        "`grid` observation, at the same number of environment steps with the default loop, "
        "one torch thread each. Wall times are as measured, with other work (trainings, "
        "benchmarks) sharing the two cores. Last two columns: paired differences from the "
        "grid run on the same 2 000 held-out and 2 000 second-set scenarios.",
        "",
        "| observation | steps | wall time | held-out success | held-out accuracy "
        "| second-set success | against grid, held-out | against grid, second set |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in [base, *image]:
        ev = row["evaluation"]
        if row is base:
            cells = "(grid) | (grid)"
        else:
            cells = f"{versus(row, 'held_out')} | {versus(row, 'second_set')}"
        lines.append(
            f"| {row.get('observation', 'grid')} | {row['steps']:,} | "
            f"{_minutes(row['wall_s'])} | {_scores(ev)} | {cells} |"
        )
    curves = {r.get("observation", "grid"): dict(r["eval_curve"]) for r in [base, *image]}
    steps = sorted(set().union(*curves.values()))
    if steps:
        names = list(curves)
        lines += [
            "",
            "Training curves: success on the training run's evaluation scenarios every "
            "`eval_every` steps.",
            "",
            "| steps | " + " | ".join(names) + " |",
            "| --- | " + " | ".join("---" for _ in names) + " |",
        ]
        for step in steps:
            cells = [_fmt(curves[n].get(step), 3) for n in names]
            lines.append(f"| {step:,} | " + " | ".join(cells) + " |")
    lines += ["", "Commands:", ""]
    lines += [f"- `{r['command']}`" for r in [base, *image]]
    return lines


def _outcomes(codes: str) -> np.ndarray:
    return np.frombuffer(codes.encode("ascii"), dtype=np.uint8) == ord("R")


def _pyplot(folder: Path) -> Any:
    """matplotlib's pyplot, set up for reproducible SVGs in ``folder``; None without it."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    folder.mkdir(parents=True, exist_ok=True)
    plt.rcParams["svg.hashsalt"] = "gridbench"
    return plt


def _save(plt: Any, fig: Any, folder: Path, name: str) -> None:
    fig.tight_layout()
    fig.savefig(folder / name, metadata={"Date": None})
    plt.close(fig)


def _budget_plot(runs: dict, folder: Path) -> list[str]:
    """Held-out success (the first eval_count scenarios) during training, per run."""
    plt = _pyplot(folder)
    if plt is None:
        return []
    f, ax = plt.subplots(figsize=(6.4, 3.6))
    for (side, model, seed), stages in sorted(runs.items()):
        curve = max(stages, key=lambda r: r["steps"])["eval_curve"]
        if curve:
            ax.plot(
                *zip(*curve, strict=True),
                marker="o",
                markersize=3,
                linewidth=1,
                label=f"{model} {side} seed {seed}",
            )
    ax.set_xlabel("environment steps")
    ax.set_ylabel("held-out success (first 500)")
    ax.set_title("Held-out success during training")
    ax.legend()
    name = "dqn-budget-held-out.svg"
    _save(plt, f, folder, name)
    return ["", f"![held-out success during training](plots/{name})"]


def _read_curves(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _plots(shipped: dict, folder: Path) -> list[str]:
    """Training curves of the shipped runs: success (Fig. 8) and loss (Fig. 10) per size."""
    from planners.dqn import checkpoint

    plt = _pyplot(folder)
    if plt is None:
        return ["", "(plots need the leaderboard extra: matplotlib)"]
    lines = ["", "## Training curves", ""]
    for side in (5, 8):
        curves = {}
        for model in MODELS:
            meta = shipped.get((side, model))
            if meta is None:
                continue
            csv_path = checkpoint.curves_path(SHIPPED / meta["_file"])
            if csv_path.is_file():
                curves[model] = _read_curves(csv_path)
        if not curves:
            continue
        for key, label, fig, logy in (
            ("success", "training success rate", "fig8", False),
            ("loss", "TD loss", "fig10", True),
        ):
            f, ax = plt.subplots(figsize=(6.4, 3.6))
            for model, rows in curves.items():
                pts = [(int(r["step"]), float(r[key])) for r in rows if r[key] not in ("", None)]
                if pts:
                    ax.plot(*zip(*pts, strict=True), label=model, linewidth=1)
            ax.set_xlabel("environment steps")
            ax.set_ylabel(label)
            if logy:
                ax.set_yscale("log")
            ax.set_title(f"{side}×{side}: {label} ({'Fig. 8' if fig == 'fig8' else 'Fig. 10'})")
            ax.legend()
            name = f"paper-{fig}-{key}-{side}x{side}.svg"
            _save(plt, f, folder, name)
            lines.append(f"![{side}×{side} {label}](plots/{name})")
    return lines


def image_cost(
    out: Path = RESULTS / "dqn-image-cost.md", vector_steps: int = 12, threads: int = 1
) -> Path:
    """Measure training speed with ``image`` observations (the paper's 80x80 networks) against
    ``grid``, for each model on 8x8 with the default loop, and project the time of our budget
    and of the paper's; written as a Markdown section that ``table`` includes."""
    import tempfile

    from gridbench.suite import load_suite
    from planners.dqn.config import FAST, config_from
    from planners.dqn.train import train

    suite = load_suite("suites/random_8x8.yaml")
    k = FAST["num_envs"]
    rows = []
    for model in MODELS:
        speed = {}
        for observation in ("grid", "image"):
            settings = {
                **FAST,
                "pre_train_steps": 4 * k,
                "total_steps": (4 + vector_steps) * k,
                "eval_every": 0,
                "eval_count": 8,
                "log_every": 4 * k,
                "threads": threads,
            }
            with tempfile.TemporaryDirectory() as tmp:
                result = train(
                    config_from(model, settings),
                    suite,
                    observation=observation,
                    out=Path(tmp) / "ck.pt",
                    progress=False,
                )
                rows_ = _read_curves(result.curves)
                speed[observation] = float(rows_[-1]["steps_per_s"])
        rows.append((model, speed["grid"], speed["image"]))
    budget, paper = 400_000, 2_000_000
    lines = [
        "## Image observations: measured cost and projection",
        "",
        f"Measured by `python research/lv2019/report.py image-cost` on {machine()}: the default "
        f"loop ({k} environments, one gradient step of {FAST['batch_size']} per vector step) "
        f"on 8×8, {threads} torch thread, learning phase only ({vector_steps} vector steps), "
        "environment steps per second. The projections assume that speed for the whole run "
        "(pre-training is faster).",
        "",
        "| model | grid steps/s | image steps/s | image / grid cost | 400 000 steps, image "
        "| 2.0 M steps (paper), image |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for model, grid, image in rows:
        lines.append(
            f"| {model} | {grid:.0f} | {image:.1f} | {grid / image:.1f}× "
            f"| {budget / image / 3600:.1f} h | {paper / image / 3600:.1f} h |"
        )
    hours = [budget / image / 3600 for _, _, image in rows]
    lines += [
        "",
        "At these speeds one 8×8 image run at our budget would take "
        f"{min(hours):.1f}–{max(hours):.1f} h per model on one CPU core (the plain network "
        "shrinks 80×80 quickly, so DQN and P-DQN cost little more than with `grid`; the dense "
        "network of Table 1 keeps 20×20 maps through its first block), against 10–13 minutes "
        "with `grid` observations. A short measurement (a few seconds per row): expect ±20%.",
    ]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python research/lv2019/report.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p_ship = sub.add_parser("ship", help="copy checkpoints into the package, with provenance")
    p_ship.add_argument("checkpoints", nargs="+")
    p_ship.add_argument(
        "--commit", default=None, help="the commit the training ran (default: HEAD)"
    )
    p_seeds = sub.add_parser("seeds", help="evaluate checkpoints of a seed study")
    p_seeds.add_argument("checkpoints", nargs="+")
    p_seeds.add_argument("--out", default=str(RESULTS / "dqn-seeds.json"))
    p_budget = sub.add_parser("budget", help="evaluate one run saved at several budgets")
    p_budget.add_argument("checkpoints", nargs="+")
    p_budget.add_argument("--out", default=str(RESULTS / "dqn-budget.json"))
    p_runs = sub.add_parser("runs", help="evaluate runs that differ in their settings")
    p_runs.add_argument("checkpoints", nargs="+")
    p_runs.add_argument("--out", default=str(RESULTS / "dqn-between.json"))
    p_select = sub.add_parser("select", help="evaluate select=best runs and their last weights")
    p_select.add_argument("checkpoints", nargs="+")
    p_select.add_argument("--out", default=str(RESULTS / "dqn-select.json"))
    p_paper = sub.add_parser("paper-budget", help="evaluate the runs at the paper's budgets")
    p_paper.add_argument("checkpoints", nargs="+")
    p_paper.add_argument("--out", default=str(RESULTS / "dqn-paper-budget.json"))
    sub.add_parser("table", help="write research/lv2019/paper-table3.md and its plots")
    sub.add_parser("image-cost", help="measure the image observation's cost (a few minutes)")
    args = parser.parse_args(argv)
    try:
        if args.command == "ship":
            for path in args.checkpoints:
                target = ship(path, args.commit)
                print(f"shipped {path} -> {target}")
            print(f"wrote {write_provenance()}")
        elif args.command == "seeds":
            print(f"wrote {seed_study(args.checkpoints, Path(args.out))}")
        elif args.command == "budget":
            print(f"wrote {budget_study(args.checkpoints, Path(args.out))}")
        elif args.command == "runs":
            print(f"wrote {runs_study(args.checkpoints, Path(args.out))}")
        elif args.command == "paper-budget":
            print(f"wrote {paper_budget_study(args.checkpoints, Path(args.out))}")
        elif args.command == "select":
            print(f"wrote {select_study(args.checkpoints, Path(args.out))}")
        elif args.command == "image-cost":
            print(f"wrote {image_cost()}")
        else:
            print(f"wrote {table()}")
    except GridbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
