"""Hostile outputs, round three (issue 40, class 2): output paths that destroy or hang.

`show --png` replaces only a PNG gridbench wrote, atomically, and refuses everything else (a
results database or any SQLite file, a suite, another file, a symlink, a folder, FIFO, device)
without blocking; `--count` is bounded and so is the picture. The leaderboard's rule for folders
from before its marker deletes none of the user's files, `--force` writes through no symlink
inside `--out`, and the folder's mode follows the umask. `run --db`, `train --out` and
`export --out` create nothing through a link. Every refusal is one line, exit 2, and the files
are byte for byte as they were.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import stat
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import ROOT, cli_command, cli_env, one_line_error, run_cli, write_suite
from test_hostile_outputs import _snapshot, _user_project
from test_leaderboard import Spec, write_synthetic_db

from gridbench import leaderboard, render
from gridbench.errors import GridbenchError
from gridbench.leaderboard.output import LEGACY_FILES, MARKER

TINY = """
name: tiny
seed: 1
count: 8
map: {generator: random, size: 5, density: 0.2}
budget: {time_s: 1.0, max_steps: 15}
"""


@pytest.fixture
def suite(tmp_path: Path) -> Path:
    return write_suite(tmp_path / "tiny.yaml", TINY)


def _show(suite: Path, out: Path | str, *extra: str, timeout: float = 120, **kw):
    return run_cli("show", str(suite), "--png", str(out), *extra, timeout=timeout, **kw)


def _results_db(tmp_path: Path, suite: Path) -> Path:
    db = tmp_path / "results.sqlite"
    proc = run_cli("run", str(suite), "--planners", "astar", "--db", str(db), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    return db


def _others(folder: Path, *names: str) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name not in names)


# --- show --png ----------------------------------------------------------------------------------


def _foreign_png(path: Path) -> None:
    ok, data = cv2.imencode(".png", np.zeros((4, 4, 3), np.uint8))
    assert ok
    path.write_bytes(data.tobytes())


@pytest.mark.parametrize(
    "kind, needle",
    [
        ("results-db", "SQLite database"),
        ("other-sqlite", "SQLite database"),
        ("suite", "not a PNG gridbench wrote"),
        ("text", "not a PNG gridbench wrote"),
        ("foreign-png", "a PNG gridbench did not write"),
    ],
)
def test_show_png_refuses_a_file_it_did_not_write(tmp_path, suite, kind, needle):
    if kind == "results-db":
        out = _results_db(tmp_path, suite)
    elif kind == "other-sqlite":
        out = tmp_path / "photos.db"
        with sqlite3.connect(out) as conn:
            conn.execute("CREATE TABLE photos (path TEXT)")
        conn.close()
    elif kind == "suite":
        out = suite
    elif kind == "foreign-png":
        out = tmp_path / "holiday.png"
        _foreign_png(out)
    else:
        out = tmp_path / "notes.png"
        out.write_text("my notes\n")
    before = _snapshot(tmp_path)
    proc = _show(suite, out)
    one_line_error(proc, str(out), needle, "not replaced")
    assert _snapshot(tmp_path) == before  # the file and nothing beside it (no temp file)


def test_show_png_refuses_links_folders_fifos_and_devices(tmp_path, suite):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    own = elsewhere / "own.png"
    assert _show(suite, own).returncode == 0  # a PNG gridbench wrote...
    (tmp_path / "link.png").symlink_to(own)  # ...behind a link: the link is refused all the same
    (tmp_path / "dangling.png").symlink_to(elsewhere / "missing.png")
    (tmp_path / "folder.png").mkdir()
    os.mkfifo(tmp_path / "fifo.png")
    before = _snapshot(tmp_path)
    cases = {
        "link.png": "symlink",
        "dangling.png": "symlink",
        "folder.png": "a folder",
        "fifo.png": "FIFO",
    }
    for name, needle in cases.items():
        t0 = time.monotonic()
        proc = _show(suite, tmp_path / name, timeout=60)  # a FIFO must not block
        one_line_error(proc, name, needle)
        assert time.monotonic() - t0 < 50
    one_line_error(_show(suite, "/dev/null"), "/dev/null", "a device")
    assert _snapshot(tmp_path) == before
    assert (tmp_path / "link.png").is_symlink() and not (elsewhere / "missing.png").exists()
    assert stat.S_ISFIFO(os.lstat(tmp_path / "fifo.png").st_mode)


def test_show_png_replaces_its_own_png_atomically_with_the_umask_mode(tmp_path, suite):
    out = tmp_path / "maps.png"
    argv = cli_command("show", str(suite), "--png", str(out), "--count", "2")
    proc = subprocess.run(
        argv, capture_output=True, text=True, env=cli_env(), cwd=ROOT, umask=0o027
    )
    assert proc.returncode == 0, proc.stderr
    first = out.read_bytes()
    assert render.is_gridbench_png(first)
    assert stat.S_IMODE(out.stat().st_mode) == 0o640  # the umask's, not mkstemp's 0600
    inode = out.stat().st_ino
    proc = _show(suite, out, "--count", "5")  # its own PNG: replaced by a new file
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes() != first and render.is_gridbench_png(out.read_bytes())
    assert out.stat().st_ino != inode  # renamed into place, not written over
    assert _others(tmp_path) == ["maps.png", "tiny.yaml"]  # no temporary file left
    empty = tmp_path / "empty.png"  # an empty file (mktemp's) holds nothing to lose: replaced
    empty.touch()
    assert _show(suite, empty).returncode == 0 and render.is_gridbench_png(empty.read_bytes())
    image = cv2.imread(str(out), cv2.IMREAD_COLOR)
    assert image is not None and image.shape[0] > 100


def test_a_failed_write_leaves_the_old_png_and_no_temporary_file(tmp_path, monkeypatch):
    out = tmp_path / "maps.png"
    render.write_png(out, np.zeros((8, 8, 3), np.uint8))
    before = out.read_bytes()

    def full(fd, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "write", full)
    with pytest.raises(GridbenchError, match="No space left"):
        render.write_png(out, np.full((8, 8, 3), 255, np.uint8))
    assert out.read_bytes() == before
    assert _others(tmp_path) == ["maps.png"]


@pytest.mark.parametrize("count", ["0", "-3", "101", "2000"])
def test_show_count_is_bounded(tmp_path, suite, count):
    out = tmp_path / "maps.png"
    t0 = time.monotonic()
    proc = _show(suite, out, "--count", count)
    one_line_error(proc, "--count must be 1 to 100", count)
    assert time.monotonic() - t0 < 60 and not out.exists()


def test_show_help_states_the_bounds():
    proc = run_cli("show", "--help")
    assert proc.returncode == 0
    text = " ".join(proc.stdout.split())
    assert "1 to 100" in text and "million pixels" in text and "refused" in text


def test_show_refuses_a_picture_over_the_pixel_bound_before_drawing(tmp_path):
    big = write_suite(
        tmp_path / "big.yaml",
        """
        name: big
        seed: 1
        count: 100
        map: {generator: random, size: 399, density: 0.05}
        budget: {time_s: 1.0, max_steps: 2000}
        """,
    )
    out = tmp_path / "big.png"
    proc = _show(big, out, "--count", "100", timeout=300)
    one_line_error(proc, "million pixels", "--count")
    assert not out.exists()


@pytest.mark.slow
def test_show_draws_the_most_maps_allowed(tmp_path, suite):
    many = write_suite(tmp_path / "many.yaml", TINY.replace("count: 8", "count: 100"))
    out = tmp_path / "many.png"
    proc = _show(many, out, "--count", "100", "--planner", "astar")
    assert proc.returncode == 0, proc.stderr
    image = cv2.imread(str(out), cv2.IMREAD_COLOR)
    assert image is not None and image.shape[0] > 34 * 600  # 34 rows of about 600 px panels


# --- the leaderboard folder ----------------------------------------------------------------------


@pytest.fixture
def dbs(tmp_path: Path) -> tuple[Path, Path]:
    one = write_synthetic_db(tmp_path / "one.sqlite", {"astar": Spec(), "bfs": Spec(success=0.5)})
    two = write_synthetic_db(
        tmp_path / "two.sqlite", {"rrt": Spec(success=0.7)}, suite="other", suite_hash="ab12"
    )
    return one, two


def _legacy_board(out: Path, db: Path) -> None:
    """A leaderboard as a gridbench from before the marker left it: no marker."""
    leaderboard.generate(db, out, n_boot=50)
    (out / MARKER).unlink()
    for path in out.rglob("*"):
        if path.is_file() and not LEGACY_FILES.fullmatch(path.relative_to(out).as_posix()):
            path.unlink()


@pytest.mark.slow
def test_a_folder_from_before_the_marker_loses_none_of_the_users_files(tmp_path, dbs):
    out = tmp_path / "board"
    _legacy_board(out, dbs[0])
    # The user's own files, with names an old gridbench wrote too.
    (out / "results" / "mine.csv").write_text("a,b\n1,2\n")
    (out / "plots" / "figure-intervals.svg").write_text("<svg>mine</svg>")
    before = _snapshot(out)
    proc = run_cli("leaderboard", "--db", str(dbs[1]), "--out", str(out), timeout=120)
    assert proc.returncode == 0, proc.stderr
    after = _snapshot(out)
    assert after["results/mine.csv"] == b"a,b\n1,2\n"
    assert after["plots/figure-intervals.svg"] == b"<svg>mine</svg>"
    assert set(before) <= set(after)  # the old board's files it did not replace stay too
    assert after["results/synthetic.csv"] == before["results/synthetic.csv"]
    assert "results/other.csv" in after and (out / MARKER).is_file()
    # What it left now counts as the user's: a plain write is refused, not a deletion.
    proc = run_cli("leaderboard", "--db", str(dbs[0]), "--out", str(out), timeout=120)
    one_line_error(proc, "did not write", "--force")
    assert _snapshot(out) == after
    # And --force still deletes nothing it did not write.
    proc = run_cli("leaderboard", "--db", str(dbs[0]), "--out", str(out), "--force", timeout=120)
    assert proc.returncode == 0, proc.stderr
    again = _snapshot(out)
    assert again["results/mine.csv"] == b"a,b\n1,2\n"
    assert again["plots/figure-intervals.svg"] == b"<svg>mine</svg>"


@pytest.mark.parametrize("linked", ["plots", "results"])
def test_force_writes_through_no_symlinked_subfolder(tmp_path, dbs, linked):
    proj = tmp_path / "proj"
    _user_project(proj)
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "synthetic-intervals.svg").write_text("outside, keep")
    (outside / "synthetic.csv").write_text("outside, keep")
    shutil.rmtree(proj / linked)
    (proj / linked).symlink_to(outside, target_is_directory=True)
    before_proj, before_out = _snapshot(proj), _snapshot(outside)
    proc = run_cli("leaderboard", "--db", str(dbs[0]), "--out", str(proj), "--force", timeout=120)
    one_line_error(proc, str(proj), linked, "symlink", "through a link")
    assert _snapshot(outside) == before_out and _snapshot(proj) == before_proj
    assert (proj / linked).is_symlink()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".proj")] == []


def test_force_replaces_a_link_in_a_files_place_never_its_target(tmp_path, dbs):
    proj = tmp_path / "proj"
    _user_project(proj)
    secret = tmp_path / "secret.md"
    secret.write_text("outside, keep\n")
    (proj / "README.md").unlink()
    (proj / "README.md").symlink_to(secret)
    (proj / f"{MARKER}.tmp").symlink_to(tmp_path / "planted")  # an old temporary name, planted
    proc = run_cli("leaderboard", "--db", str(dbs[0]), "--out", str(proj), "--force", timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert secret.read_text() == "outside, keep\n" and not (tmp_path / "planted").exists()
    assert not (proj / "README.md").is_symlink()
    assert (proj / "README.md").read_text().startswith("# gridbench leaderboard")


@pytest.mark.parametrize("umask, mode", [(0o022, 0o755), (0o027, 0o750), (0o002, 0o775)])
def test_the_output_folder_follows_the_umask(tmp_path, dbs, umask, mode):
    out = tmp_path / "board"
    argv = cli_command("leaderboard", "--db", str(dbs[0]), "--out", str(out))
    proc = subprocess.run(
        argv, capture_output=True, text=True, env=cli_env(), cwd=ROOT, umask=umask
    )
    assert proc.returncode == 0, proc.stderr
    assert stat.S_IMODE(out.stat().st_mode) == mode
    assert stat.S_IMODE((out / "plots").stat().st_mode) == mode
    assert stat.S_IMODE((out / MARKER).stat().st_mode) == mode & 0o666


# --- the other commands that write files ---------------------------------------------------------


def test_run_db_creates_no_database_through_a_link_and_refuses_other_files(tmp_path, suite):
    base = ["run", str(suite), "--planners", "astar", "--no-progress", "--db"]
    (tmp_path / "dangling.sqlite").symlink_to(tmp_path / "elsewhere.sqlite")
    png = tmp_path / "maps.png"
    render.write_png(png, np.zeros((4, 4, 3), np.uint8))
    os.mkfifo(tmp_path / "fifo.sqlite")
    before = _snapshot(tmp_path)
    cases = {
        "dangling.sqlite": "symlink",
        "tiny.yaml": "not a usable gridbench database",
        "maps.png": "not a usable gridbench database",
        "fifo.sqlite": "FIFO",
    }
    for name, needle in cases.items():
        proc = run_cli(*base, str(tmp_path / name), timeout=60)
        one_line_error(proc, name, needle)
    assert _snapshot(tmp_path) == before
    assert not (tmp_path / "elsewhere.sqlite").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(cases)  # no WAL or journal


def test_run_db_refuses_a_planted_wal_link(tmp_path, suite):
    db = tmp_path / "new.sqlite"
    (tmp_path / "new.sqlite-wal").symlink_to(tmp_path / "victim")
    proc = run_cli("run", str(suite), "--planners", "astar", "--no-progress", "--db", str(db))
    one_line_error(proc, "new.sqlite-wal", "symlink")
    assert not db.exists() and not (tmp_path / "victim").exists()


def test_train_out_refuses_a_symlink(tmp_path, suite):
    real = tmp_path / "real.pt"
    real.write_text("mine")
    link = tmp_path / "model.pt"
    link.symlink_to(real)
    args = ["train", "dqn", "--suite", str(suite), "--steps", "100", "--no-progress"]
    proc = run_cli(*args, "--out", str(link), timeout=120)
    one_line_error(proc, str(link), "symlink")
    assert real.read_text() == "mine" and link.is_symlink()


@pytest.mark.parametrize("kind", ["suite", "database", "fifo"])
def test_export_out_refuses_what_it_would_destroy(tmp_path, suite, kind):
    db = _results_db(tmp_path, suite)
    out = {"suite": suite, "database": db, "fifo": tmp_path / "fifo"}[kind]
    if kind == "fifo":
        os.mkfifo(out)
    before = _snapshot(tmp_path)
    proc = run_cli("export", "--format", "ompl", "--db", str(db), "--out", str(out), timeout=60)
    one_line_error(proc, str(out), "not a folder")
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("kind", ["suite", "database"])
def test_leaderboard_out_refuses_a_file(tmp_path, suite, kind):
    db = _results_db(tmp_path, suite)
    out = suite if kind == "suite" else db
    before = _snapshot(tmp_path)
    proc = run_cli("leaderboard", "--db", str(db), "--out", str(out), timeout=120)
    one_line_error(proc, str(out), "not a folder")
    assert _snapshot(tmp_path) == before
