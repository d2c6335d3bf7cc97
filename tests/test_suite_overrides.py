"""Suite overrides in one place: ``Suite.with_*``, ``Suite.with_overrides`` and
``load_suite(path, maps_dirs, seed=, moves=, checkpoints=)``; the same results as the overrides
one by one, and one line naming the flag for a bad value."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import ROOT, SHARED_MOVINGAI, write_suite

from gridbench.errors import GridbenchError
from gridbench.maps.files import MAPS_ENV
from gridbench.suite import SuiteError, load_suite

SUITE_8 = ROOT / "suites" / "random_8x8.yaml"
SAMPLE10 = ROOT / "suites" / "movingai" / "sample10.yaml"

needs_data = pytest.mark.skipif(
    not SHARED_MOVINGAI.is_dir(), reason=f"MovingAI test maps not found at {SHARED_MOVINGAI}"
)


@pytest.fixture(autouse=True)
def _no_env_maps(monkeypatch):
    monkeypatch.delenv(MAPS_ENV, raising=False)


def _same(a, b) -> None:
    assert a.hash == b.hash and a.seed == b.seed and a.moves == b.moves
    assert a.maps_dirs == b.maps_dirs and a.planner_config == b.planner_config


def test_with_overrides_equals_the_overrides_one_by_one(tmp_path):
    ckpt = tmp_path / "w.pt"
    ckpt.write_bytes(b"weights")
    base = load_suite(SUITE_8)
    chained = (
        base.with_maps_dirs([tmp_path]).with_seed(7).with_moves("octile")
        .with_checkpoints({"dqn": ckpt})
    )  # fmt: skip
    at_once = base.with_overrides(
        maps_dirs=[tmp_path], seed=7, moves="octile", checkpoints={"dqn": ckpt}
    )
    loaded = load_suite(
        SUITE_8, maps_dirs=[tmp_path], seed=7, moves="octile", checkpoints=[f"dqn={ckpt}"]
    )
    for suite in (at_once, loaded):
        _same(suite, chained)
    assert chained.seed == 7 and chained.moves == "octile" and chained.maps_dirs == (tmp_path,)
    assert chained.config_for("dqn") == {"checkpoint": str(ckpt.resolve())}
    assert chained.hash not in {base.hash, base.with_seed(7).hash, base.with_moves("octile").hash}
    first = [(s.id, s.start, s.goal, s.optimal) for s in at_once.scenarios()[:20]]
    assert first == [(s.id, s.start, s.goal, s.optimal) for s in chained.scenarios()[:20]]
    # Nothing given: the suite as it is.
    _same(base.with_overrides(), base)
    _same(load_suite(SUITE_8, seed=None, moves=None, checkpoints=None), base)


def test_a_checkpoint_merges_into_the_suites_planner_section(tmp_path):
    suite = write_suite(
        tmp_path / "s.yaml",
        "count: 3\nmap: {generator: empty, size: 4}\nplanners: {dqn: {hidden: 8}}\n",
    )
    ckpt = tmp_path / "c.pt"
    ckpt.write_bytes(b"x")
    loaded = load_suite(suite)
    merged = loaded.with_checkpoints([f"dqn={ckpt}", "qlearning=" + str(ckpt)])
    assert merged.planner_config == {
        "dqn": {"hidden": 8, "checkpoint": str(ckpt.resolve())},
        "qlearning": {"checkpoint": str(ckpt.resolve())},
    }
    assert loaded.planner_config == {"dqn": {"hidden": 8}}  # the original is left as it was
    assert loaded.with_checkpoints({}) is loaded and loaded.with_checkpoints([]) is loaded


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"seed": -1}, "--seed must be in [0, 2**63 - 1], got -1"),
        ({"seed": 2**63}, f"--seed must be in [0, 2**63 - 1], got {2**63}"),
        ({"seed": "3"}, "--seed must be an integer, got '3'"),
        ({"moves": "hex"}, "--moves"),
        ({"checkpoints": ["dqn"]}, "--checkpoint wants NAME=VALUE, got 'dqn'"),
        ({"checkpoints": ["=x"]}, "--checkpoint wants NAME=VALUE, got '=x'"),
        ({"checkpoints": {"ompl:*": "x"}}, "--checkpoint ompl:*=x: names a family of planners"),
        ({"checkpoints": {"dqm": "x"}}, "--checkpoint dqm=x: no planner 'dqm' is registered"),
        ({"checkpoints": {"dqn": "/nope/w.pt"}}, "--checkpoint dqn=/nope/w.pt: file not found"),
        ({"maps_dirs": ["a\x00b"]}, "--maps-dir"),
    ],
)
def test_bad_overrides_are_one_line_naming_the_flag(overrides, message):
    for apply in (
        lambda: load_suite(SUITE_8, **overrides),
        lambda: load_suite(SUITE_8).with_overrides(**overrides),
    ):
        with pytest.raises(GridbenchError) as info:
            apply()
        text = str(info.value)
        assert message in text and "\n" not in text, text


def test_the_seed_is_checked_before_the_suite_is_read(tmp_path):
    """A bad --seed with a missing suite: the flag is named (as ``gridbench run`` checks it
    before reading anything); a good seed: the missing file."""
    with pytest.raises(GridbenchError, match=r"--seed must be in"):
        load_suite(tmp_path / "missing.yaml", seed=-3)
    with pytest.raises(SuiteError, match="suite file not found"):
        load_suite(tmp_path / "missing.yaml", seed=3)


def test_overrides_are_applied_in_cli_order(tmp_path):
    """``--moves`` is checked on the suite read with its maps folders and seed, then the
    checkpoints: a bad --moves is reported before a bad --checkpoint."""
    with pytest.raises(GridbenchError, match="--moves"):
        load_suite(SUITE_8, seed=1, moves="hex", checkpoints={"dqm": "x"})


@needs_data
def test_maps_dirs_override_finds_the_maps_of_a_shipped_suite(tmp_path):
    with pytest.raises(SuiteError, match="--maps-dir"):
        load_suite(SAMPLE10, seed=3).count  # noqa: B018
    found = load_suite(SAMPLE10, maps_dirs=SHARED_MOVINGAI, seed=3, moves="octile")
    assert found.count == 2630 and found.seed == 3 and found.moves == "octile"
    again = load_suite(SAMPLE10).with_overrides(maps_dirs=[str(SHARED_MOVINGAI)])
    assert again.maps_dirs == (Path(SHARED_MOVINGAI),)
    assert again.with_overrides(seed=3, moves="octile").hash == found.hash
