"""The checkpoints shipped in planners/dqn/shipped/: all eight are there, `gridbench run` finds
them on a fresh clone, and running them reproduces what their provenance records."""

from __future__ import annotations

import json
import math
import sqlite3

import pytest

torch = pytest.importorskip("torch")

from planners.dqn import checkpoint  # noqa: E402
from tests.conftest import ROOT, cli_env, run_cli  # noqa: E402

#: How many first outcomes per checkpoint research/lv2019/report.py records in provenance.json.
RECORDED = 500

MODELS = ("dqn", "p-dqn", "n-dqn", "pn-dqn")
SHIPPED = sorted(checkpoint.SHIPPED_DIR.glob("*.pt"))


def _metas():
    return {(m["height"], m["model"]): m for m in (checkpoint.load(p)[1] for p in SHIPPED)}


def test_eight_checkpoints_ship_with_provenance():
    metas = _metas()
    assert set(metas) == {(side, model) for side in (5, 8) for model in MODELS}
    for meta in metas.values():
        prov = meta["provenance"]
        assert prov["command"].startswith(f"gridbench train {meta['model']} --suite suites/")
        assert prov["steps"] == meta["steps"] > 0 and prov["wall_s"] > 0 and prov["machine"]
        assert len(prov["commit"]) >= 7
        for name in ("held_out", "second_set"):
            ev = meta["evaluation"][name]
            assert ev["scenarios"] >= 2000 and len(ev["first_outcomes"]) == RECORDED
            # Every scenario's outcome, and the recorded success is their mean.
            assert len(ev["outcomes"]) == ev["scenarios"]
            assert ev["outcomes"].startswith(ev["first_outcomes"])
            assert ev["outcomes"].count("R") / ev["scenarios"] == ev["success"]["value"]
        assert meta["evaluation"]["second_set"]["seed"] != meta["evaluation"]["held_out"]["seed"]
    assert all(p.stat().st_size < 8_000_000 for p in SHIPPED)  # float16 weights


@pytest.mark.slow
@pytest.mark.parametrize("side", [5, 8])
def test_gridbench_run_reproduces_the_recorded_figures(side, tmp_path):
    """`gridbench run` on the first RECORDED held-out scenarios, with no user checkpoints:
    per-query outcomes match the recorded ones (at least 99% of them: batched and one-by-one
    rollouts may round differently), and the recorded 2 000-scenario success rate lies in the
    99% interval of the run's success rate on these scenarios."""
    metas = _metas()
    suite = tmp_path / f"random_{side}x{side}.yaml"
    text = (ROOT / "suites" / f"random_{side}x{side}.yaml").read_text()
    assert "count: 2000" in text
    suite.write_text(text.replace("count: 2000", f"count: {RECORDED}"))
    env = cli_env()
    env[checkpoint.ENV_VAR] = str(tmp_path / "none")
    env.pop(checkpoint.SHIPPED_ENV_VAR, None)
    db = tmp_path / "r.sqlite"
    done = run_cli(
        "run", str(suite), "--planners", ",".join(MODELS), "--db", str(db), "--no-progress",
        env=env, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    with sqlite3.connect(db) as con:
        rows = con.execute(
            "SELECT runs.planner, results.scenario_index, results.success, results.info "
            "FROM results JOIN runs ON runs.id = results.run_id ORDER BY 1, 2"
        ).fetchall()
    for model in MODELS:
        mine = [r for r in rows if r[0] == model]
        assert len(mine) == RECORDED, model
        codes = "".join(
            "R" if ok else "C" if json.loads(info).get("outcome") == "crash" else "L"
            for _, _, ok, info in mine
        )
        held = metas[(side, model)]["evaluation"]["held_out"]
        agree = sum(a == b for a, b in zip(codes, held["first_outcomes"], strict=True))
        assert agree >= 0.99 * RECORDED, (model, agree)
        rate = codes.count("R") / RECORDED
        assert rate == pytest.approx(held["first_outcomes"].count("R") / RECORDED, abs=0.01)
        half = 2.576 * math.sqrt(max(rate * (1 - rate), 1 / RECORDED) / RECORDED)
        assert abs(held["success"]["value"] - rate) <= half, (model, rate, held["success"], half)
