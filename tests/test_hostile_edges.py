"""Names, paths and values at the edges (issue 40, class 6), through the CLI: file names too
long for the file system or not UTF-8, a folder entry vanishing while ``suites --dir`` walks
it, a typo in a suite's ``planners:`` section or in ``--checkpoint``, integers no planner or
generator can use, a huge count of tiny maps, and a ``.scen`` file swapped for ``/dev/zero``
before its content is hashed. Each ends with one line naming the file, field or value, exit 2,
no traceback, and nothing stored lost."""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import (
    ROOT,
    SHARED_MOVINGAI,
    cli_command,
    cli_env,
    one_line_error,
    run_cli,
    write_suite,
)

LONG = "a" * 300  # one path component past NAME_MAX (255 bytes): ENAMETOOLONG
NOT_UTF8 = os.fsdecode(b"r\xff")  # a byte that is not UTF-8, as Python decodes it: r\udcff

TINY = """
name: tiny
seed: 1
count: 12
map: {generator: random, size: 6, density: 0.2}
budget: {time_s: 1.0}
"""


def _results(db: Path) -> int:
    with sqlite3.connect(db) as conn:
        return conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]


@pytest.fixture(scope="module")
def stored(tmp_path_factory) -> tuple[Path, Path]:
    """A suite and a database holding one run of astar on it."""
    folder = tmp_path_factory.mktemp("stored")
    suite = write_suite(folder / "tiny.yaml", TINY)
    db = folder / "r.sqlite"
    proc = run_cli("run", str(suite), "--planners", "astar", "--db", str(db), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    return suite, db


@pytest.mark.parametrize("bad", [LONG, NOT_UTF8], ids=["too-long", "not-utf8"])
@pytest.mark.parametrize(
    "args, flag",
    [
        (["leaderboard", "--db", "BAD.sqlite", "--out", "OUT"], "--db"),
        (["leaderboard", "--db", "DB", "--out", "BAD"], "--out"),
        (["export", "--format", "ompl", "--db", "BAD.sqlite", "--out", "OUT"], "--db"),
        (["export", "--format", "ompl", "--db", "DB", "--out", "BAD"], "--out"),
        (["run", "BAD.yaml", "--planners", "astar", "--db", "DB", "--no-progress"], "suite"),
        (["run", "SUITE", "--planners", "astar", "--db", "BAD.sqlite", "--no-progress"], "--db"),
        (["run", "SUITE", "--planners", "astar", "--db", "DB", "--maps-dir", "BAD"], "--maps-dir"),
        (["forget", "--db", "BAD.sqlite", "--planner", "astar", "--yes"], "--db"),
        (["suites", "--dir", "BAD"], "--dir"),
        (["show", "SUITE", "--png", "BAD.png"], "--png"),
    ],
)
def test_file_names_too_long_or_not_utf8_end_with_one_line(tmp_path, stored, bad, args, flag):
    suite, db = stored
    before = _results(db)
    # The file exists where a command reads it (a suite, a database, a folder to list), so
    # that only its name is at fault.
    if bad == NOT_UTF8:
        shutil.copy(suite, tmp_path / f"{bad}.yaml")
        shutil.copy(db, tmp_path / f"{bad}.sqlite")
        (tmp_path / bad).mkdir()
        shutil.copy(suite, tmp_path / bad / "tiny.yaml")
    out = tmp_path / "out"

    def arg(a: str) -> str:
        for key, value in (("BAD", str(tmp_path / bad)), ("OUT", str(out))):
            if a.startswith(key):
                return value + a[len(key) :]
        return {"DB": str(db), "SUITE": str(suite)}.get(a, a)

    proc = run_cli(*map(arg, args), timeout=120)
    line = one_line_error(proc, flag)
    assert ("too long" in line) if bad == LONG else ("not UTF-8" in line and "\\udcff" in line)
    assert _results(db) == before
    assert not out.exists()


def test_a_folder_vanishing_while_suites_dir_walks_it(tmp_path):
    """A subfolder removed between its parent's listing and its own (os.scandir patched to
    remove it first): skipped, the other suites listed, exit 0."""
    top = tmp_path / "suites"
    (top / "gone").mkdir(parents=True)
    write_suite(top / "tiny.yaml", TINY)
    write_suite(top / "gone" / "other.yaml", TINY)
    (top / "dangling.yaml").symlink_to(tmp_path / "nothing.yaml")  # a link to nothing
    script = textwrap.dedent(
        f"""
        import os, shutil, sys
        real = os.scandir
        def scandir(path="."):
            if not isinstance(path, int) and os.fspath(path).endswith("gone"):
                shutil.rmtree(path)
            return real(path)
        os.scandir = scandir
        from gridbench.cli import main
        sys.exit(main(["suites", "--dir", {str(top)!r}]))
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=cli_env(), cwd=ROOT,
        timeout=60,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "tiny.yaml" in proc.stdout
    assert "dangling.yaml  invalid" in proc.stdout
    assert not (top / "gone").exists()


def test_a_typo_in_the_planners_section_is_refused_with_did_you_mean(tmp_path):
    suite = write_suite(tmp_path / "s.yaml", TINY + "planners:\n  astr: {max_expansions: 5}\n")
    db = tmp_path / "r.sqlite"
    proc = run_cli("run", str(suite), "--planners", "astar", "--db", str(db), "--no-progress")
    one_line_error(proc, "planners.astr", "'astr'", "did you mean 'astar'", str(suite))
    assert not db.exists()


def test_sections_of_registered_planners_not_run_now_still_work(tmp_path):
    suite = write_suite(
        tmp_path / "s.yaml",
        TINY + "planners:\n  bfs: {max_expansions: 5}\n  'ompl:*': {}\n  'ompl:RRT': {}\n",
    )
    db = tmp_path / "r.sqlite"
    proc = run_cli("run", str(suite), "--planners", "astar", "--db", str(db), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert _results(db) == 12


def test_checkpoint_for_an_unknown_planner_is_refused(tmp_path, stored):
    suite, db = stored
    before = _results(db)
    weights = tmp_path / "w.pt"
    weights.write_bytes(b"not used")
    proc = run_cli(
        "run", str(suite), "--planners", "dqn", "--db", str(db), "--no-progress",
        "--checkpoint", f"dqnn={weights}",
    )  # fmt: skip
    one_line_error(proc, "--checkpoint dqnn=", "'dqnn'", "did you mean 'dqn'")
    assert _results(db) == before


INT64_PAST = 2**63


@pytest.mark.parametrize(
    "planner, key, value",
    [
        ("astar", "max_expansions", 10**23),
        ("astar", "max_expansions", "1.0e23"),
        ("bfs", "max_expansions", INT64_PAST),
        ("jps-plus", "max_expansions", 10**23),
        ("subgoal-graph", "max_expansions", 10**23),
        ("path-database", "max_cells", 10**23),
    ],
)
def test_planner_integers_beyond_int64_are_refused_with_key_and_value(
    tmp_path, planner, key, value
):
    suite = write_suite(
        tmp_path / "s.yaml",
        TINY + f"moves: octile\nplanners:\n  {planner}: {{{key}: {value}}}\n",
    )
    db = tmp_path / "r.sqlite"
    proc = run_cli("run", str(suite), "--planners", planner, "--db", str(db), "--no-progress")
    one_line_error(proc, key, str(value), planner)
    assert not db.exists() or _results(db) == 0  # the run checks configs with the store open


@pytest.mark.parametrize("setting", ["threads=100000", "buffer_size=100000000000"])
def test_dqn_training_settings_beyond_what_a_machine_can_run_are_refused(tmp_path, setting):
    pytest.importorskip("torch")
    suite = write_suite(tmp_path / "s.yaml", TINY)
    out = tmp_path / "w.pt"
    proc = run_cli(
        "train", "dqn", "--suite", str(suite), "--steps", "10", "--out", str(out),
        "--set", setting, "--no-progress", timeout=120,
    )  # fmt: skip
    key, value = setting.split("=")
    one_line_error(proc, key, value)
    assert not out.exists()


@pytest.mark.parametrize(
    "param, value",
    [("room_size", 10**20), ("room_size", INT64_PAST), ("doors", 10**30), ("room_size", 5000)],
)
def test_generator_parameters_at_absurd_values_are_refused(tmp_path, param, value):
    suite = write_suite(
        tmp_path / "s.yaml",
        f"count: 3\nmap: {{generator: rooms, size: 16, {param}: {value}}}\n",
    )
    proc = run_cli("show", str(suite), timeout=60)
    one_line_error(proc, param, str(value), "4096", str(suite))


def test_a_huge_count_of_tiny_maps_is_refused_before_any_is_drawn(tmp_path):
    """2 million 2x2 maps are 8 MB of cells but about 4 GB of scenarios: refused at once, under
    a 3 GB address-space limit."""
    suite = write_suite(tmp_path / "big.yaml", "count: 2000000\nmap: {generator: empty, size: 2}\n")
    db = tmp_path / "r.sqlite"
    proc = subprocess.run(
        ["bash", "-c", 'ulimit -v 3000000 && exec "$@"', "_",
         *cli_command("run", str(suite), "--planners", "astar", "--db", str(db))],
        capture_output=True, text=True, env=cli_env(), cwd=ROOT, timeout=60,
    )  # fmt: skip
    one_line_error(proc, "count 2000000", "GiB", "bytes each", str(suite))
    assert not db.exists()


@pytest.mark.skipif(not SHARED_MOVINGAI.is_dir(), reason="no MovingAI sample data")
def test_a_scen_swapped_for_dev_zero_before_the_hash_is_refused(tmp_path):
    """The maps and .scen files are checked and read; then, before the suite's content hash
    reads them again, the .scen becomes a link to /dev/zero: one line, nothing read from it
    (the test runs under a 3 GB address-space limit, which reading it whole would pass)."""
    for name in ("empty-8-8.map", "empty-8-8-even-10.scen"):
        shutil.copy(SHARED_MOVINGAI / name, tmp_path / name)
    suite = write_suite(
        tmp_path / "m.yaml",
        """
        name: swapped
        map: {source: movingai, files: [empty-8-8.map], scen: "{stem}-even-10.scen"}
        """,
    )
    scen = tmp_path / "empty-8-8-even-10.scen"
    db = tmp_path / "r.sqlite"
    script = textwrap.dedent(
        f"""
        import os, sys
        import gridbench.maps.files as files
        real = files.load_maps
        def load_maps(*args, **kwargs):
            maps = real(*args, **kwargs)
            os.remove({str(scen)!r})
            os.symlink("/dev/zero", {str(scen)!r})
            return maps
        files.load_maps = load_maps
        from gridbench.cli import main
        sys.exit(main(["run", {str(suite)!r}, "--planners", "astar", "--db", {str(db)!r},
                       "--no-progress"]))
        """
    )
    proc = subprocess.run(
        ["bash", "-c", 'ulimit -v 3000000 && exec "$@"', "_", sys.executable, "-c", script],
        capture_output=True, text=True, env=cli_env(), cwd=ROOT, timeout=60,
    )  # fmt: skip
    one_line_error(proc, str(scen), "a device", "not a regular file")
    assert not db.exists() or _results(db) == 0


def test_dqn_planner_threads_beyond_the_bound_are_one_line(tmp_path):
    suite = write_suite(
        tmp_path / "threads.yaml",
        """
        name: threads
        count: 4
        map: {generator: random, size: 8, density: 0.2}
        budget: {max_steps: 25}
        planners:
          dqn: {threads: 100000}
        """,
    )
    proc = run_cli("run", str(suite), "--planners", "dqn", "--db", str(tmp_path / "r.sqlite"))
    one_line_error(proc, "threads", "100000")
