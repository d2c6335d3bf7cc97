"""Hostile outputs (issue 23, class 3): files gridbench writes never cost a file it did not write.

The leaderboard folder is written whole or not at all and refuses a folder holding other files
(unless --force, which still deletes none of them); `train --out` refuses a file that is not a
checkpoint and an unwritable place before training (a foreign or newer database refused before
anything is written to it: test_store.py). Every refusal is one line, exit 2, and the files are
byte for byte as they were.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from conftest import ROOT, cli_env, one_line_error, run_cli, write_suite
from test_leaderboard import Spec, write_synthetic_db

from gridbench import leaderboard
from gridbench.errors import GridbenchError
from gridbench.leaderboard.output import LEGACY_FILES, MARKER


def _snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative path -> bytes), and its empty folders as None."""
    out: dict[str, bytes | None] = {}
    for path in sorted(folder.rglob("*")):
        rel = path.relative_to(folder).as_posix()
        if path.is_file():
            out[rel] = path.read_bytes()
        elif path.is_dir() and not any(path.iterdir()):
            out[rel] = None
    return out


@pytest.fixture
def dbs(tmp_path: Path) -> tuple[Path, Path]:
    """Two databases whose leaderboards differ in every file (other suites, planners)."""
    one = write_synthetic_db(tmp_path / "one.sqlite", {"astar": Spec(), "bfs": Spec(success=0.5)})
    two = write_synthetic_db(
        tmp_path / "two.sqlite", {"rrt": Spec(success=0.7)}, suite="other", suite_hash="ab12"
    )
    return one, two


def _user_project(folder: Path) -> dict[str, bytes]:
    """The issue's example: a project folder with the user's own README, results and plots."""
    (folder / "results").mkdir(parents=True)
    (folder / "plots").mkdir()
    (folder / "README.md").write_text("# My project\n\nDo not lose this.\n")
    (folder / "results" / "mine.csv").write_text("a,b\n1,2\n")
    (folder / "plots" / "figure-intervals.svg").write_text("<svg>mine</svg>")
    (folder / "notes.txt").write_text("notes\n")
    return _snapshot(folder)


# --- the leaderboard folder ------------------------------------------------------------------


def test_leaderboard_refuses_a_folder_with_the_users_files(tmp_path, dbs):
    proj = tmp_path / "proj"
    before = _user_project(proj)
    t0 = time.monotonic()
    proc = run_cli("leaderboard", "--db", str(dbs[0]), "--out", str(proj), timeout=120)
    line = one_line_error(proc, str(proj), "did not write", "--force")
    assert "README.md" in line
    assert time.monotonic() - t0 < 60
    assert _snapshot(proj) == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".proj")] == []


def test_leaderboard_refuses_a_single_stray_file_or_link(tmp_path, dbs):
    out = tmp_path / "board"
    leaderboard.generate(dbs[0], out, n_boot=100)
    (out / "plots" / "keep.txt").write_text("mine")
    os.symlink("/etc/hostname", out / "link")
    before = _snapshot(out)
    with pytest.raises(GridbenchError, match=r"holds 2 file\(s\) gridbench did not write"):
        leaderboard.generate(dbs[1], out, n_boot=100)
    assert _snapshot(out) == before and (out / "link").is_symlink()


def test_force_writes_beside_the_users_files_and_deletes_none(tmp_path, dbs):
    proj = tmp_path / "proj"
    before = _user_project(proj)
    proc = run_cli("leaderboard", "--db", str(dbs[0]), "--out", str(proj), "--force", timeout=120)
    assert proc.returncode == 0, proc.stderr
    after = _snapshot(proj)
    for kept in ("results/mine.csv", "plots/figure-intervals.svg", "notes.txt"):
        assert after[kept] == before[kept]
    assert after["README.md"].startswith(b"# gridbench leaderboard")  # forced: replaced
    assert (proj / "index.html").is_file() and (proj / MARKER).is_file()
    first = set(after)
    # Again with another database: gridbench's files of the first board go, the user's stay.
    proc = run_cli("leaderboard", "--db", str(dbs[1]), "--out", str(proj), "--force", timeout=120)
    assert proc.returncode == 0, proc.stderr
    again = _snapshot(proj)
    for kept in ("results/mine.csv", "plots/figure-intervals.svg", "notes.txt"):
        assert again[kept] == before[kept]
    assert "results/synthetic.csv" in first and "results/synthetic.csv" not in again
    assert "results/other.csv" in again
    # Without --force the folder is still refused: the user's files are still there.
    proc = run_cli("leaderboard", "--db", str(dbs[0]), "--out", str(proj), timeout=120)
    one_line_error(proc, "3 file(s) gridbench did not write")


def test_rewriting_its_own_folder_replaces_it_whole(tmp_path, dbs):
    out = tmp_path / "board"
    leaderboard.generate(dbs[0], out, n_boot=100)
    first = _snapshot(out)
    leaderboard.generate(dbs[1], out, n_boot=100)
    second = _snapshot(out)
    assert "plots/synthetic-intervals.svg" in first and "plots/other-intervals.svg" in second
    assert not any("synthetic" in name for name in second)  # nothing of the old board is left
    listed = set(__import__("json").loads(second[MARKER])["files"])
    assert listed == set(second) - {MARKER}
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".board")] == []


def test_a_folder_written_before_the_marker_is_still_gridbenchs(tmp_path, dbs):
    out = tmp_path / "board"
    leaderboard.generate(dbs[0], out, n_boot=100)
    # As an older gridbench left it (the reference leaderboard/): no marker, its files only.
    (out / MARKER).unlink()
    for path in out.rglob("*"):
        if path.is_file() and not LEGACY_FILES.fullmatch(path.relative_to(out).as_posix()):
            path.unlink()
    leaderboard.generate(dbs[1], out, n_boot=100)
    assert (out / MARKER).is_file()
    # The same file names with a README that is not a leaderboard's: not ours.
    (out / MARKER).unlink()
    (out / "README.md").write_text("# Someone's notes\n")
    with pytest.raises(GridbenchError, match="did not write"):
        leaderboard.generate(dbs[0], out, n_boot=100)


def test_an_out_that_is_a_file_is_one_line(tmp_path, dbs):
    out = tmp_path / "board.txt"
    out.write_text("not a folder")
    proc = run_cli("leaderboard", "--db", str(dbs[0]), "--out", str(out), timeout=120)
    one_line_error(proc, "not a folder")
    assert out.read_text() == "not a folder"


def test_an_error_while_writing_leaves_the_old_board(tmp_path, dbs, monkeypatch):
    out = tmp_path / "board"
    leaderboard.generate(dbs[0], out, n_boot=100)
    before = _snapshot(out)

    def broken(board):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(leaderboard, "render_html", broken)
    with pytest.raises(OSError):
        leaderboard.generate(dbs[1], out, n_boot=100)
    assert _snapshot(out) == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".board")] == []


#: Writes the leaderboard of argv[2] into argv[3] and SIGKILLs itself after the n-th file
#: (argv[1]) written into the staging folder: a kill at a known moment mid-write.
KILL_MIDWAY = """
import os, signal, sys
from pathlib import Path

from gridbench import leaderboard

count = {"n": 0}
original = Path.write_text, Path.write_bytes


def counting(index):
    def write(self, *args, **kwargs):
        result = original[index](self, *args, **kwargs)
        count["n"] += 1
        if count["n"] == int(sys.argv[1]):
            os.kill(os.getpid(), signal.SIGKILL)
        return result

    return write


Path.write_text, Path.write_bytes = counting(0), counting(1)
leaderboard.generate(sys.argv[2], sys.argv[3], n_boot=50)
"""


@pytest.mark.parametrize("after", [1, 3, 5])
def test_sigkill_mid_write_leaves_the_old_board_intact(tmp_path, dbs, after):
    out = tmp_path / "board"
    leaderboard.generate(dbs[0], out, n_boot=50)
    before = _snapshot(out)
    script = tmp_path / "kill_midway.py"
    script.write_text(textwrap.dedent(KILL_MIDWAY))
    proc = subprocess.run(
        [sys.executable, str(script), str(after), str(dbs[1]), str(out)],
        capture_output=True,
        text=True,
        env=cli_env(),
        cwd=ROOT,
        timeout=120,
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert _snapshot(out) == before
    # The next write succeeds (what the kill left beside it is not in its way).
    leaderboard.generate(dbs[1], out, n_boot=50)
    assert "plots/other-intervals.svg" in _snapshot(out)


@pytest.mark.slow
def test_sigkill_at_random_moments_gives_the_old_or_the_new_board(tmp_path, dbs):
    out = tmp_path / "board"
    leaderboard.generate(dbs[0], out, n_boot=50)
    old = _snapshot(out)
    new_dir = tmp_path / "reference"
    assert run_cli("leaderboard", "--db", str(dbs[1]), "--out", str(new_dir)).returncode == 0
    new = _snapshot(new_dir)
    argv = [sys.executable, "-m", "gridbench.cli", "leaderboard", "--db", str(dbs[1])]
    for delay in (0.5, 1.0, 1.5, 2.0, 3.0):
        child = subprocess.Popen(
            [*argv, "--out", str(out)], env=cli_env(), cwd=ROOT, stdout=subprocess.DEVNULL
        )
        time.sleep(delay)
        child.kill()
        child.wait(timeout=30)
        state = _snapshot(out)
        assert state in (old, new), sorted(state)
        if state == new:  # the write won the race: back to the old board for the next try
            leaderboard.generate(dbs[0], out, n_boot=50)


# --- train --out -------------------------------------------------------------------------------


@pytest.fixture
def suite(tmp_path: Path) -> Path:
    return write_suite(
        tmp_path / "tiny.yaml",
        """
        name: tiny
        seed: 1
        count: 20
        map: {generator: random, size: 5, density: 0.2}
        budget: {time_s: 1.0, max_steps: 15}
        """,
    )


def test_train_out_refuses_a_results_database(tmp_path, suite):
    db = tmp_path / "results.sqlite"
    run_cli("run", str(suite), "--planners", "astar", "--db", str(db), "--no-progress")
    before = db.read_bytes()
    args = ["train", "dqn", "--suite", str(suite), "--steps", "100", "--no-progress"]
    t0 = time.monotonic()
    proc = run_cli(*args, "--out", str(db), timeout=120)
    one_line_error(proc, str(db), "SQLite database", "not a checkpoint")
    assert time.monotonic() - t0 < 60
    assert db.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.sqlite", "tiny.yaml"]


@pytest.mark.parametrize(
    "where, needle",
    [
        ("FILE/inside.pt", "is not a folder"),  # a file where the folder would be
        ("/proc/gridbench-no-such/x.pt", "cannot write"),  # a place nobody can write
        ("DIR", "folder"),  # a folder, not a file
    ],
)
def test_train_out_checks_the_place_before_training(tmp_path, suite, where, needle):
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir").mkdir()
    out = where.replace("FILE", str(tmp_path / "file")).replace("DIR", str(tmp_path / "dir"))
    args = ["train", "dqn", "--suite", str(suite), "--steps", "100", "--no-progress"]
    proc = run_cli(*args, "--out", out, timeout=120)
    one_line_error(proc, needle)
    assert (tmp_path / "file").read_text() == "x" and not any((tmp_path / "dir").iterdir())


def test_train_out_refuses_a_file_that_is_not_a_checkpoint(tmp_path, suite):
    pytest.importorskip("torch")
    notes = tmp_path / "notes.pt"
    notes.write_text("my notes, not a checkpoint\n")
    args = ["train", "dqn", "--suite", str(suite), "--steps", "100", "--no-progress"]
    proc = run_cli(*args, "--out", str(notes), timeout=180)
    one_line_error(proc, str(notes), "not a gridbench DQN checkpoint")
    assert notes.read_text() == "my notes, not a checkpoint\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.pt", "tiny.yaml"]


@pytest.mark.slow
def test_a_damaged_training_state_beside_out_is_one_line(tmp_path, suite):
    pytest.importorskip("torch")
    out = tmp_path / "model.pt"
    state = tmp_path / "model.state"
    state.write_bytes(b"PK\x03\x04 truncated zip")
    args = ["train", "dqn", "--suite", str(suite), "--steps", "100", "--no-progress"]
    proc = run_cli(*args, "--out", str(out), timeout=180)
    one_line_error(proc, str(state), "damaged training state", "--restart")
    assert state.read_bytes() == b"PK\x03\x04 truncated zip" and not out.exists()
