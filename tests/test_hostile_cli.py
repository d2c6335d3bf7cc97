"""Hostile flags (issue 23): integers beyond what SQLite or numpy take, --workers beyond what the
machine can run, empty trainer lists, non-finite settings and a double Ctrl-C all end with one
line on stderr and a known exit code, never a traceback."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import (
    ROOT,
    cli_command,
    cli_env,
    one_line_error,
    run_cli,
    wait_for_results,
    write_plugin,
    write_suite,
)

SLOW = """
import time


class Slow:
    def __init__(self):
        from planners.astar import make

        self.inner = make()

    def plan(self, problem, budget, rng):
        time.sleep(0.25)
        return self.inner.plan(problem, budget, rng)


def slow(**config):
    return Slow()
"""

INT64_PAST = str(2**63)


@pytest.fixture
def suite(tmp_path: Path) -> Path:
    return write_suite(
        tmp_path / "tiny.yaml",
        """
        name: tiny
        seed: 1
        count: 200
        map: {generator: random, size: 6, density: 0.2}
        budget: {time_s: 1.0}
        """,
    )


@pytest.mark.parametrize(
    "args, needles",
    [
        # Past SQLite's signed 64-bit integers (the seed is stored with every run).
        (["run", "SUITE", "--seed", INT64_PAST], ["--seed", "2**63 - 1", INT64_PAST]),
        (["run", "SUITE", "--seed", str(10**30)], ["--seed", "2**63 - 1"]),
        (["run", "SUITE", "--seed", "-1"], ["--seed", "-1"]),
        (["leaderboard", "--db", "DB", "--seed", "-1"], ["--seed", "-1"]),
        (["leaderboard", "--db", "DB", "--seed", INT64_PAST], ["--seed", "2**63 - 1"]),
        (["train", "astar-x", "--suite", "SUITE", "--seed", INT64_PAST], ["--seed"]),
        (["train", "dqn", "--suite", "SUITE", "--seeds", f"0,{INT64_PAST}"], ["--seeds"]),
        (["train", "dqn", "--suite", "SUITE", "--steps", INT64_PAST], ["--steps"]),
        # Thousands of worker processes from one flag: refused before any starts.
        (["run", "SUITE", "--workers", "10000"], ["--workers", "10000", "per CPU"]),
        (["run", "SUITE", "--workers", str(2**40), "--in-process"], ["--workers", "per CPU"]),
        (["train", "dqn,pn-dqn", "--suite", "SUITE", "--jobs", "100000"], ["--jobs", "per CPU"]),
        # No trainer in the list.
        (["train", ","], ["no trainer", "','"]),
        (["train", " , ,", "--suite", "SUITE"], ["no trainer"]),
        # nan and inf in a float setting of the DQN trainers.
        (["train", "dqn", "--suite", "SUITE", "--set", "lr=nan"], ["lr", "nan"]),
        (["train", "dqn", "--suite", "SUITE", "--set", "lr=inf"], ["lr", "inf"]),
        (["train", "dqn", "--suite", "SUITE", "--set", "lr=-inf"], ["lr", "-inf"]),
        (["train", "pn-dqn", "--suite", "SUITE", "--set", "gamma=NaN"], ["gamma"]),
        (["train", "dqn", "--suite", "SUITE", "--set", "max_grad_norm=1e999"], ["max_grad_norm"]),
    ],
)
def test_hostile_flags_end_with_one_line_naming_the_flag(tmp_path, suite, args, needles):
    db = tmp_path / "r.sqlite"
    argv = [str(suite) if a == "SUITE" else str(db) if a == "DB" else a for a in args]
    extra = ["--out", str(tmp_path / "board")] if args[0] == "leaderboard" else ["--no-progress"]
    proc = run_cli(*argv, *extra, timeout=60)
    one_line_error(proc, *needles)
    assert not db.exists()  # refused before anything was stored
    assert not (tmp_path / "board").exists()


def test_workers_within_the_limit_still_run(tmp_path, suite):
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run", str(suite), "--planners", "astar", "--workers", "2", "--seed", str(2**63 - 1),
        "--db", str(db), "--no-progress", timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert f"seed {2**63 - 1}" in proc.stdout


def test_dqn_settings_refuse_non_finite_values_from_any_source():
    pytest.importorskip("numpy")
    from gridbench.errors import GridbenchError
    from planners.dqn.config import config_from, parse_value

    for text in ("nan", "inf", "-inf", "1e999", "-Infinity"):
        with pytest.raises(ValueError, match="finite"):
            parse_value(text, "float")
        with pytest.raises(GridbenchError, match="e_lr"):
            config_from("dqn", {"e_lr": text})
    for value in (float("nan"), float("inf")):  # from a suite's YAML: numbers, not text
        with pytest.raises(GridbenchError, match="epsilon_end"):
            config_from("dqn", {"epsilon_end": value})
    assert config_from("dqn", {"lr": "3e-4", "max_grad_norm": "none"}).max_grad_norm is None


@pytest.mark.parametrize("presses", [(0.2,), (0.0, 0.0, 0.05)], ids=["twice", "three-quickly"])
def test_repeated_ctrl_c_exits_130_with_one_line(tmp_path, suite, presses):
    site = write_plugin(tmp_path / "site", "slowplug", {"slow-x": "slowplug:slow"}, SLOW)
    db = tmp_path / "r.sqlite"
    args = cli_command("run", str(suite), "--planners", "slow-x", "--db", str(db), "--no-progress")
    # As in test_hostile.py: Ctrl-C with its default meaning, as under a terminal.
    child = subprocess.Popen(
        args,
        env=cli_env(site),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        wait_for_results(db, at_least=2)
        child.send_signal(signal.SIGINT)
        for delay in presses:  # while the worker is closed (it is inside a slow plan())
            time.sleep(delay)
            child.send_signal(signal.SIGINT)
        out, err = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == 130, err
    assert "Traceback" not in err
    assert err.splitlines() == [
        "gridbench: interrupted; results so far are saved, rerun to resume"
    ], err


@pytest.mark.parametrize(
    "count, size", [(10_000_000, 4096), (3_000, [4_000, 1_000]), (200_000, 4_000)]
)
def test_a_suite_whose_scenarios_would_not_fit_in_memory_is_refused_first(tmp_path, count, size):
    """A few bytes of YAML that would make terabytes of maps: one line before any is drawn,
    quickly, under a 4 GB address-space limit."""
    suite = write_suite(
        tmp_path / "big.yaml",
        f"count: {count}\nmap: {{generator: random, size: {size}, density: 0.2}}\n",
    )
    db = tmp_path / "r.sqlite"
    proc = subprocess.run(
        ["bash", "-c", 'ulimit -v 4000000 && exec "$@"', "_",
         *cli_command("run", str(suite), "--planners", "astar", "--db", str(db))],
        capture_output=True, text=True, env=cli_env(), cwd=ROOT, timeout=60,
    )  # fmt: skip
    one_line_error(proc, "count", "map.size", "GiB", str(suite.name))
    assert not db.exists()


def test_a_planning_dataset_that_unpacks_to_gigabytes_is_refused_unread(tmp_path):
    """A zip bomb as a .npz: its members' declared sizes are checked before any is inflated
    (here a small member whose central-directory entry claims ~4 GiB)."""
    import struct
    import zipfile

    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("arr_0.npy", bytes(1000))
    blob = bytearray(bomb.read_bytes())
    central = blob.rindex(b"PK\x01\x02")
    blob[central + 24 : central + 28] = struct.pack("<I", 0xFFFFFFF0)  # uncompressed size
    bomb.write_bytes(bytes(blob))
    suite = write_suite(
        tmp_path / "s.yaml",
        "count: 4\nmoves: moore\nmap: {source: planning-dataset, file: bomb.npz, split: train}\n",
    )
    proc = run_cli("run", str(suite), "--planners", "astar", "--db", str(tmp_path / "r.sqlite"),
                   timeout=60)
    one_line_error(proc, "bomb.npz", "GiB unpacked")
