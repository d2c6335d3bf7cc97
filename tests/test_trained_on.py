"""What learned planners were trained on: ``Declaration.trained_on``, what the runner stores
(``runs.trained_on``, with whether the suite evaluated on is the training distribution), and
the leaderboard's "trained on" column and "trained on -> evaluated on" table."""

from __future__ import annotations

import json
import sqlite3
import textwrap
from pathlib import Path

import pandas as pd
import pytest
from conftest import run_cli
from test_leaderboard import XSS, Spec, write_synthetic_db

from gridbench import leaderboard
from gridbench.api import Declaration, training_matches
from gridbench.leaderboard import tables
from gridbench.suite import load_suite
from gridbench.training import distribution_digest

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_DQN_8X8 = ROOT / "planners" / "dqn" / "shipped" / "dqn-grid-f26119edf982.pt"


# -- the declaration and the stored record ---------------------------------------------------


def test_the_contract_digests_distributions_as_training_does():
    from gridbench.api import _distribution_digest

    for name in ("random_8x8", "random_5x5", "maze_31x31", "planning/mazes_032_moore"):
        distribution = load_suite(ROOT / "suites" / f"{name}.yaml").distribution()
        assert _distribution_digest(distribution) == distribution_digest(distribution)


def test_training_matches_by_digest_then_by_suite_name():
    eight = load_suite(ROOT / "suites" / "random_8x8.yaml")
    five = load_suite(ROOT / "suites" / "random_5x5.yaml")
    digest = distribution_digest(eight.distribution())
    record = {"suite": "random_8x8", "distribution": digest}
    assert training_matches(record, "random_8x8", eight.distribution()) is True
    # Another name, the same distribution: the digest decides.
    assert training_matches(record, "my_copy", eight.distribution()) is True
    assert training_matches(record, "random_8x8", five.distribution()) is False
    # Without a digest (weights trained on map files): the training suite's name.
    maps = {"suite": "mazes_032_moore", "dataset": "mazes_032_moore_c8.trainval.npz"}
    assert training_matches(maps, "mazes_032_moore", {"generator": None}) is True
    assert training_matches(maps, "other", {"generator": None}) is False
    assert training_matches({"dataset": "x.npz"}, "mazes_032_moore", {}) is None


def test_declaration_trained_on_text_and_checks():
    suite = load_suite(ROOT / "suites" / "random_8x8.yaml")
    assert Declaration().trained_on == {} and Declaration().trained_on_text("s", {}) == ""
    digest = distribution_digest(suite.distribution())
    d = Declaration(trained_on={"suite": "random_8x8", "distribution": digest})
    assert json.loads(d.trained_on_text(suite.name, suite.distribution())) == {
        "suite": "random_8x8",
        "distribution": digest,
        "matches": True,
    }
    off = json.loads(d.trained_on_text("random_5x5", {"generator": "random", "height": 5}))
    assert off["matches"] is False
    hash(d)  # a declaration stays hashable
    with pytest.raises(TypeError, match="trained_on must be a mapping"):
        Declaration(trained_on="random_8x8")  # type: ignore[arg-type]


def test_shipped_weights_say_what_they_were_trained_on():
    pytest.importorskip("torch")
    from planners.dqn import checkpoint as dqn_checkpoint
    from planners.dqn.planner import trained_on as dqn_trained_on
    from planners.neural_astar import checkpoint as na_checkpoint
    from planners.neural_astar.planner import trained_on as na_trained_on

    _, meta = dqn_checkpoint.load(SHIPPED_DQN_8X8)
    eight = load_suite(ROOT / "suites" / "random_8x8.yaml")
    assert dqn_trained_on(meta) == {
        "suite": "random_8x8",
        "suite_hash": meta["suite"]["hash"],
        "distribution": distribution_digest(eight.distribution()),
    }
    # Older metadata: only the facts it holds; none at all: nothing (unknown).
    assert dqn_trained_on({"distribution_hash": "abc"}) == {"distribution": "abc"}
    assert dqn_trained_on({}) == {}

    _, meta = na_checkpoint.load(na_checkpoint.SHIPPED_DIR / na_checkpoint.NAME)
    assert na_trained_on(meta) == {
        "suite": "mazes_032_moore",
        "dataset": meta["dataset"]["file"],
    }
    assert na_trained_on({"source": "original", "epoch": 3, "global_step": 9}) == {}


# -- the leaderboard on a synthetic database -------------------------------------------------

WEIGHTS = {"version": "1", "weights": "f00dfeedbeef0123"}


def _learners_db(path: Path, trained_suite: str = "random_8x8", off: bool = True) -> Path:
    """A learner (dqn, trained on suite A = random_8x8) evaluated on A and on B = dense_8x8, an
    sb3 model that records nothing of its training, and astar; dqn's stored records say
    whether each suite is its training distribution (B is not, unless ``off`` is False)."""
    planners = {
        "astar": Spec(success=1.0, time_ms=0.05),
        "dqn": Spec(success=0.95, steps=6, identity=WEIGHTS, train_steps=2_000_000),
        "sb3": Spec(success=0.7, steps=6, identity={"version": "2", "weights": "5b35b35b"}),
    }
    write_synthetic_db(path, planners, suite="random_8x8", suite_hash="aaaa1111")
    dense = {"astar": Spec(success=1.0), "dqn": Spec(success=0.5, identity=WEIGHTS, steps=6)}
    write_synthetic_db(path, dense, suite="dense_8x8", suite_hash="bbbb2222", seed=1)
    record = {"suite": trained_suite, "distribution": "f26119edf982"}
    with sqlite3.connect(path) as conn:
        for suite, matches in (("random_8x8", True), ("dense_8x8", not off)):
            conn.execute(
                "UPDATE runs SET trained_on=? WHERE planner='dqn' AND suite=?",
                (json.dumps({**record, "matches": matches}), suite),
            )
    return path


def _stored_success(db: Path, planner: str, suite: str) -> float:
    with sqlite3.connect(db) as conn:
        (value,) = conn.execute(
            "SELECT AVG(r.success) FROM results r JOIN runs u ON u.id = r.run_id "
            "WHERE u.planner=? AND u.suite=?",
            (planner, suite),
        ).fetchone()
    return float(value)


def _column(table: leaderboard.Table, header: str) -> dict[str, str]:
    k = table.headers.index(header)
    return {row[1].text: row[k].text for row in table.rows}


def test_sections_show_trained_on_and_the_cross_table(tmp_path: Path):
    db = _learners_db(tmp_path / "r.sqlite")
    out = tmp_path / "board"
    board = leaderboard.generate(db, out, n_boot=300)
    by_title = {s.title: s for s in board.sections}
    assert set(by_title) == {"random_8x8", "dense_8x8"}

    a = tables.ranking_table(by_title["random_8x8"])
    assert _column(a, "trained on") == {
        "astar": "",
        "dqn": "random_8x8 (same)",
        "sb3": "unknown",
    }
    b = tables.ranking_table(by_title["dense_8x8"])
    assert _column(b, "trained on") == {"astar": "", "dqn": "random_8x8 (off)"}
    assert tables.TRAINED_ON_NOTE in tables.ranking_notes(by_title["dense_8x8"])

    # One row for dqn's weights: A -> A and A -> B, with the stored success rates.
    (row,) = board.generalisation
    assert (row.planner, row.trained_on) == ("dqn", "random_8x8")
    assert list(row.cells) == ["dense_8x8", "random_8x8"]  # the board's section order
    for title, same in (("random_8x8", True), ("dense_8x8", False)):
        cell = row.cells[title]
        assert cell.in_distribution is same
        assert cell.success.value == pytest.approx(_stored_success(db, "dqn", title))
    table = tables.generalisation_table(board)
    assert table.headers == ["planner", "trained on", "dense_8x8", "random_8x8"]
    ((name, trained, off, same),) = table.rows
    assert (name.text, trained.text) == ("dqn", "random_8x8")
    rate_a = tables.rate(_stored_success(db, "dqn", "random_8x8"))
    rate_b = tables.rate(_stored_success(db, "dqn", "dense_8x8"))
    assert same.text.startswith(f"{rate_a} [") and same.text.endswith(" · same") and same.best
    assert off.text.startswith(f"{rate_b} [") and off.text.endswith(" · off") and not off.best

    readme = (out / "README.md").read_text()
    top = readme.split("## random_8x8")[0]
    assert top.index("## Overview") < top.index("## Trained on → evaluated on")
    assert top.index("## Trained on → evaluated on") < top.index("<details><summary>Methods")
    assert "| dqn | random\\_8x8 | " + off.text + " | **" + same.text + "** |" in top
    assert "random\\_8x8 (off)" in readme and "| unknown |" in readme
    page = (out / "index.html").read_text()
    assert page.index('id="overview"') < page.index('id="generalisation"') < page.index('id="s0"')
    assert "random_8x8 (same)" in page

    summary = pd.read_csv(out / "summary.csv")
    rows = {(r.suite, r.planner): r for r in summary.itertuples()}
    assert rows[("random_8x8", "dqn")].trained_on == "random_8x8"
    assert bool(rows[("random_8x8", "dqn")].in_distribution) is True
    assert bool(rows[("dense_8x8", "dqn")].in_distribution) is False
    assert pd.isna(rows[("random_8x8", "sb3")].in_distribution)
    assert pd.isna(rows[("random_8x8", "astar")].trained_on)
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    dqn_b = next(r for r in runs if r["planner"] == "dqn" and r["suite"] == "dense_8x8")
    assert dqn_b["trained_on"] == {
        "suite": "random_8x8",
        "distribution": "f26119edf982",
        "matches": False,
    }


def test_no_cross_table_when_every_learner_ran_on_its_own_distribution(tmp_path: Path):
    db = _learners_db(tmp_path / "r.sqlite", off=False)
    out = tmp_path / "board"
    board = leaderboard.generate(db, out, n_boot=200)
    assert board.generalisation == []
    dense = next(s for s in board.sections if s.title == "dense_8x8")
    assert _column(tables.ranking_table(dense), "trained on")["dqn"] == ("random_8x8 (same)")
    assert "Trained on → evaluated on" not in (out / "README.md").read_text()
    assert 'id="generalisation"' not in (out / "index.html").read_text()


def test_trained_on_names_are_escaped(tmp_path: Path):
    db = _learners_db(tmp_path / "r.sqlite", trained_suite=f"evil|{XSS}")
    out = tmp_path / "board"
    leaderboard.generate(db, out, n_boot=200)
    readme = (out / "README.md").read_text()
    page = (out / "index.html").read_text()
    assert XSS not in readme and XSS not in page
    assert "evil\\|&lt;script&gt;alert(1)&lt;/script&gt; (off)" in readme
    assert "<bdi>evil|&lt;script&gt;alert(1)&lt;/script&gt;</bdi>" in page


def test_a_database_without_trained_on_renders(tmp_path: Path):
    """Runs stored before ``runs.trained_on`` (the column missing, or empty): no "trained on"
    column (it would say only "unknown"), and no cross table."""
    db = _learners_db(tmp_path / "r.sqlite")
    with sqlite3.connect(db) as conn:
        conn.execute("ALTER TABLE runs DROP COLUMN trained_on")
    out = tmp_path / "board"
    board = leaderboard.generate(db, out, n_boot=200)
    assert board.generalisation == []
    for s in board.sections:
        assert "trained on" not in tables.ranking_table(s).headers
    readme = (out / "README.md").read_text()
    assert "Trained on → evaluated on" not in readme and "| unknown |" not in readme
    summary = pd.read_csv(out / "summary.csv")
    assert summary["in_distribution"].isna().all()

    plain = write_synthetic_db(tmp_path / "plain.sqlite", {"astar": Spec(), "bfs": Spec()})
    (section,) = leaderboard.generate(plain, tmp_path / "plain", n_boot=200).sections
    assert "trained on" not in tables.ranking_table(section).headers


# -- through the command line ----------------------------------------------------------------


def _suite(path: Path, name: str, density: str, count: int) -> Path:
    path.write_text(
        textwrap.dedent(
            f"""\
            name: {name}
            seed: 3
            count: {count}
            map:
              generator: random
              size: 8
              density: {density}
            scenario:
              min_distance: 1
              max_distance: 25
            budget:
              time_s: 1.0
              max_steps: 25
            """
        )
    )
    return path


@pytest.mark.slow
def test_one_checkpoint_on_two_suites_through_the_cli(tmp_path: Path):
    """The shipped 8x8 DQN on a small copy of random_8x8's distribution (found by its digest)
    and, with --checkpoint, on denser 8x8 maps: the leaderboard says which is which."""
    pytest.importorskip("torch")
    db = tmp_path / "r.sqlite"
    small = _suite(tmp_path / "small_8x8.yaml", "small_8x8", "[0.1, 0.3]", 20)
    dense = _suite(tmp_path / "dense_8x8.yaml", "dense_8x8", "[0.35, 0.45]", 20)
    common = ["--planners", "dqn", "--db", str(db), "--no-progress", "--in-process"]
    proc = run_cli("run", str(small), *common, timeout=120)
    assert proc.returncode == 0, proc.stderr
    checkpoint = f"dqn={SHIPPED_DQN_8X8}"
    proc = run_cli("run", str(dense), *common, "--checkpoint", checkpoint, timeout=120)
    assert proc.returncode == 0, proc.stderr

    with sqlite3.connect(db) as conn:
        stored = dict(conn.execute("SELECT suite, trained_on FROM runs").fetchall())
    records = {k: json.loads(v) for k, v in stored.items()}
    assert records["small_8x8"]["suite"] == "random_8x8" and records["small_8x8"]["matches"]
    assert records["dense_8x8"]["suite"] == "random_8x8"
    assert records["dense_8x8"]["matches"] is False

    out = tmp_path / "board"
    proc = run_cli("leaderboard", "--db", str(db), "--out", str(out), timeout=120)
    assert proc.returncode == 0, proc.stderr
    readme = (out / "README.md").read_text()
    assert "random\\_8x8 (same)" in readme
    assert "random\\_8x8 (off)" in readme
    cross = readme.split("## Trained on → evaluated on")[1].split("<details>")[0]
    assert "| planner | trained on | dense\\_8x8 | small\\_8x8 |" in cross
    (line,) = [x for x in cross.splitlines() if x.startswith("| dqn |")]
    assert " · off | **" in line and line.rstrip().endswith(" · same** |")
    summary = pd.read_csv(out / "summary.csv").set_index("suite")
    for suite in ("small_8x8", "dense_8x8"):
        with sqlite3.connect(db) as conn:
            (rate,) = conn.execute(
                "SELECT AVG(r.success) FROM results r JOIN runs u ON u.id = r.run_id "
                "WHERE u.suite=?",
                (suite,),
            ).fetchone()
        assert summary.loc[suite, "success"] == pytest.approx(rate, abs=1e-6)
        assert tables.rate(rate) in line
