"""The Neural A* reproduction (Yonetani et al., ICML 2021): conformance and our checkpoint.

A study script, run from the repository root with the product's environment:

    python research/neural_astar/report.py [--maps-dir ../shared/data/planning-datasets]
                                           [--ours CHECKPOINT] [--original CKPT]

It plans the 500 problems of ``suites/planning/mazes_032_moore.yaml`` (valid split, 5 starts
per map) with ``neural-astar`` as any user gets it (``planners.neural_astar.planner``) and with
vanilla A* (``encoder: none``), and writes ``research/neural_astar/results.json``: the paper's
metrics (Opt, Exp, Hmean, the unfloored E / E_A*, mean expansions) with 95% bootstrap intervals
for the original implementation's published checkpoint and for ours, each at both planning
precisions, and the paired bootstrap interval of Hmean(ours) - Hmean(original) on the same
problems. ``--ours`` defaults to the shipped checkpoint. It uses gridbench and planners as any
user does; nothing imports it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from gridbench import stats
from gridbench.api import Budget
from gridbench.suite import load_suite
from planners.neural_astar import checkpoint
from planners.neural_astar.planner import NeuralAstar

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
SUITE = ROOT / "suites" / "planning" / "mazes_032_moore.yaml"
DATA = ROOT.parent / "shared" / "data" / "planning-datasets"
ORIGINAL = DATA / "neural-astar-cnn-mazes_032_moore_c8-epoch33.ckpt"
#: The original implementation's figures on its own draw of the same kind (see ../shared).
PUBLISHED = {"opt": 0.822, "exp": 0.458, "hmean": 0.588, "va_expansions": 157.9,
             "na_expansions": 72.2}


def plan_all(planner: NeuralAstar, scenarios) -> tuple[np.ndarray, np.ndarray]:
    """(path cost, expansions) of every scenario (NaN cost without a path)."""
    rng = np.random.default_rng(0)
    cost, expansions = [], []
    for sc in scenarios:
        res = planner.plan(sc.problem(), Budget(), rng)
        cost.append(np.nan if res.path is None else len(res.path) - 1.0)
        expansions.append(res.expansions)
    return np.array(cost), np.array(expansions, dtype=float)


def figures(columns: np.ndarray, defined: np.ndarray, expansions: np.ndarray) -> dict:
    est = stats.search_efficiency_estimates(columns, defined, seed=0)
    out = {k: [round(e.value, 4), round(e.low, 4), round(e.high, 4)] for k, e in est.items()}
    out["expansions"] = round(float(expansions.mean()), 2)
    return out


def hmean_difference(a: np.ndarray, b: np.ndarray, defined: np.ndarray) -> list[float]:
    """Paired bootstrap of Hmean(a) - Hmean(b): one resample of the problems for both."""
    counts = stats.scenario_resample(len(defined), stats.N_BOOT, 0)
    mask = np.repeat(defined[:, None], 3, axis=1)
    pa, ra = stats.weighted_means(counts, a, mask)
    pb, rb = stats.weighted_means(counts, b, mask)
    point = float(stats._hmean(pa[0], pa[1]) - stats._hmean(pb[0], pb[1]))
    reps = stats._hmean(ra[:, 0], ra[:, 1]) - stats._hmean(rb[:, 0], rb[:, 1])
    low, high = stats.percentile_interval(reps[:, None])[:, 0]
    return [round(point, 4), round(float(low), 4), round(float(high), 4)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps-dir", default=str(DATA))
    parser.add_argument("--ours", default=None, help="our checkpoint (default: the shipped one)")
    parser.add_argument("--original", default=str(ORIGINAL))
    parser.add_argument("--out", default=str(HERE / "results.json"))
    parser.add_argument(
        "--precisions", default="float32,bfloat16",
        help="the encoder precisions to plan in, comma-separated (bfloat16 is ~50x slower where "
             "the CPU emulates it)",
    )
    parser.add_argument(
        "--seed", type=int, default=None,
        help="draw the valid split's starts with this seed instead of the suite's (a draw that "
             "no selection saw)",
    )
    args = parser.parse_args(argv)
    precisions = [p.strip() for p in args.precisions.split(",") if p.strip()]
    if not precisions or set(precisions) - {"float32", "bfloat16"}:
        parser.error(f"--precisions: float32 and/or bfloat16, got {args.precisions!r}")
    suite = load_suite(SUITE, [args.maps_dir])
    if args.seed is not None:
        suite = suite.with_seed(args.seed)
    scenarios = suite.scenarios()
    ours = Path(args.ours) if args.ours else checkpoint.shipped_path()
    vanilla_cost, vanilla_exp = plan_all(NeuralAstar(None), scenarios)
    ok_ref = np.isfinite(vanilla_cost)
    result: dict = {
        "suite": str(SUITE.relative_to(ROOT)),
        "problems": len(scenarios),
        "seed": suite.seed,
        "published_original": PUBLISHED,
        "vanilla_expansions": round(float(vanilla_exp.mean()), 2),
        "vanilla_optimal": bool(
            np.allclose(vanilla_cost, [float(s.optimal) for s in scenarios])
        ),
    }
    columns = {}
    for name, path in (("original", Path(args.original)), ("ours", ours)):
        encoder, meta = checkpoint.build_encoder(path)
        for precision in precisions:
            cost, exp = plan_all(NeuralAstar(encoder, precision=precision), scenarios)
            ok = np.isfinite(cost)
            cols, defined = stats.search_columns(cost, exp, ok, vanilla_cost, vanilla_exp, ok_ref)
            columns[(name, precision)] = cols
            result[f"{name}-{precision}"] = {
                "checkpoint": str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path),
                **figures(cols, defined, exp),
            }
        if name == "ours":
            result["ours-training"] = {
                k: meta.get(k) for k in ("command", "steps", "epochs", "wall_s", "config",
                                         "metrics")
            }
    for precision in precisions:
        result[f"hmean_difference-{precision}"] = hmean_difference(
            columns[("ours", precision)], columns[("original", precision)], ok_ref
        )
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    json.dump(result, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
