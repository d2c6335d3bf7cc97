"""MovingAI .map/.scen files: exact reading on the real benchmark files, writing, bad input."""

from __future__ import annotations

import heapq
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_MOVINGAI, run_cli, write_suite
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gridbench.errors import GridbenchError
from gridbench.maps.movingai import (
    MovingAIError,
    format_map,
    octile_distance,
    parse_map,
    parse_scen,
    read_map,
    read_scen,
    read_terrain,
    write_map,
)

needs_data = pytest.mark.skipif(
    not SHARED_MOVINGAI.is_dir(), reason=f"MovingAI test maps not found at {SHARED_MOVINGAI}"
)


def shared_maps() -> list[Path]:
    return sorted(SHARED_MOVINGAI.glob("*.map")) if SHARED_MOVINGAI.is_dir() else []


def shared_scens() -> list[Path]:
    return sorted(SHARED_MOVINGAI.glob("*.scen")) if SHARED_MOVINGAI.is_dir() else []


def reference_octile(grid: np.ndarray, start, goal) -> float | None:
    """Plain heap Dijkstra, 8-connected, diagonals sqrt 2, no corner cutting."""
    height, width = grid.shape
    dist = {start: 0.0}
    heap = [(0.0, start)]
    done = set()
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) in done:
            continue
        if (r, c) == goal:
            return d
        done.add((r, c))
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nr, nc = r + dr, c + dc
                if (dr, dc) == (0, 0) or not (0 <= nr < height and 0 <= nc < width):
                    continue
                if grid[nr, nc] or (dr and dc and (grid[r, nc] or grid[nr, c])):
                    continue
                nd = d + (math.sqrt(2) if dr and dc else 1.0)
                if nd < dist.get((nr, nc), math.inf):
                    dist[(nr, nc)] = nd
                    heapq.heappush(heap, (nd, (nr, nc)))
    return None


# --- the real benchmark files ------------------------------------------------------------------


@needs_data
def test_the_shared_data_is_what_the_tests_expect():
    assert len(shared_maps()) == 10
    assert len(shared_scens()) == 10


@needs_data
def test_every_scen_line_matches_our_octile_search():
    """Reading maps and coordinates exactly as the authors meant reproduces every optimum."""
    lines = matched = 0
    for scen in shared_scens():
        entries = read_scen(scen)
        grid = read_map(scen.with_name(entries[0].map))
        assert scen.read_bytes().count(b"\n") - 1 == len(entries)
        for e in entries:
            lines += 1
            assert (e.height, e.width) == grid.shape
            d = octile_distance(grid, e.start, e.goal)
            assert d is not None, f"{scen.name}:{e.line}"
            assert abs(d - e.optimal) <= 1e-4, f"{scen.name}:{e.line}: {d} != {e.optimal}"
            assert e.bucket == math.floor(e.optimal / 4)
            matched += 1
    assert lines == matched == 2630


@needs_data
@pytest.mark.parametrize("path", shared_maps(), ids=lambda p: p.stem)
def test_map_write_read_round_trips_byte_identical(tmp_path, path):
    original = path.read_bytes()
    m = read_terrain(path)
    out = tmp_path / path.name
    write_map(out, m)
    assert out.read_bytes() == original
    assert format_map(read_terrain(out)) == original


@needs_data
def test_berlin_has_no_final_newline_and_reads_all_rows():
    path = SHARED_MOVINGAI / "Berlin_1_256.map"
    assert not path.read_bytes().endswith(b"\n")
    m = read_terrain(path)
    assert m.shape == (256, 256) and m.trailing_newlines == 0
    grid = read_map(path)
    assert grid.shape == (256, 256) and grid.dtype == np.bool_


@needs_data
def test_scen_coordinates_are_x_column_y_row():
    # den312d is 65 wide and 81 high: only (row=y, col=x) fits every line.
    entries = read_scen(SHARED_MOVINGAI / "den312d-even-10.scen")
    grid = read_map(SHARED_MOVINGAI / "den312d.map")
    assert grid.shape == (81, 65)
    assert all(e.width == 65 and e.height == 81 for e in entries)
    assert all(not grid[e.start] and not grid[e.goal] for e in entries)
    assert max(e.start[0] for e in entries) > 64  # a row no column index could reach


# --- the format on small hand-written files ------------------------------------------------------

SMALL = b"type octile\nheight 2\nwidth 4\nmap\n.GS@\nOTW.\n"


def test_terrain_characters_and_water_swamp_policies():
    m = parse_map(SMALL, "small.map")
    assert m.shape == (2, 4)
    expected = np.array([[0, 0, 0, 1], [1, 1, 1, 0]], dtype=bool)
    np.testing.assert_array_equal(m.grid(), expected)
    wet = m.grid(water="free")
    assert not wet[1, 2] and wet[1, 1]
    dry = m.grid(swamp="blocked")
    assert dry[0, 2]
    with pytest.raises(GridbenchError, match="water"):
        m.grid(water="wet")


def test_read_map_policies_from_a_file(tmp_path):
    path = tmp_path / "s.map"
    path.write_bytes(SMALL)
    assert read_map(path)[1, 2]
    assert not read_map(path, water="free")[1, 2]
    assert read_map(path, swamp="blocked")[0, 2]


def test_crlf_and_missing_final_newline_are_read_and_kept():
    crlf = SMALL.replace(b"\n", b"\r\n")
    m = parse_map(crlf, "crlf.map")
    np.testing.assert_array_equal(m.grid(), parse_map(SMALL).grid())
    assert format_map(m) == crlf
    bare = SMALL[:-1]
    assert format_map(parse_map(bare)) == bare


def test_write_map_of_a_bool_grid(tmp_path):
    grid = np.random.default_rng(1).random((7, 13)) < 0.3
    path = tmp_path / "g.map"
    write_map(path, grid)
    text = path.read_text()
    assert text.startswith("type octile\nheight 7\nwidth 13\nmap\n") and text.endswith("\n")
    assert set(text.splitlines()[4]) <= {"@", "."}
    np.testing.assert_array_equal(read_map(path), grid)
    with pytest.raises(GridbenchError, match="bool"):
        write_map(path, grid.astype(np.uint8))


def test_scen_fields_bare_and_relative_map_names():
    text = (
        "version 1\n"
        "0\tmaps/dao/arena.map\t4\t2\t3\t0\t0\t1\t3.41421356\n"
        "1\tarena.map\t4\t2\t0\t1\t3\t1\t3\n"
    )
    entries = parse_scen(text.encode(), "a.scen")
    assert [e.map for e in entries] == ["maps/dao/arena.map", "arena.map"]
    first = entries[0]
    assert (first.start, first.goal, first.width, first.height) == ((0, 3), (1, 0), 4, 2)
    assert first.optimal == pytest.approx(3.41421356) and first.line == 2
    assert entries[1].line == 3


def test_scen_accepts_version_1_0_spaces_and_missing_final_newline():
    entries = parse_scen(b"version 1.0\n0 a.map 4 2 0 0 1 1 1.41421356", "s.scen")
    assert len(entries) == 1 and entries[0].goal == (1, 1)


def test_octile_distance_matches_the_reference_on_random_grids():
    rng = np.random.default_rng(7)
    for _ in range(60):
        h, w = rng.integers(1, 12, size=2)
        grid = rng.random((h, w)) < 0.3
        free = np.argwhere(~grid)
        if len(free) < 1:
            continue
        s, g = (tuple(int(v) for v in free[rng.integers(len(free))]) for _ in range(2))
        ours, ref = octile_distance(grid, s, g), reference_octile(grid, s, g)
        assert (ours is None) == (ref is None)
        if ref is not None:
            assert ours == pytest.approx(ref, abs=1e-9)


def test_octile_distance_does_not_cut_corners():
    open_grid = np.zeros((2, 2), dtype=bool)
    assert octile_distance(open_grid, (0, 0), (1, 1)) == pytest.approx(math.sqrt(2))
    corner = np.array([[0, 1], [0, 0]], dtype=bool)
    assert octile_distance(corner, (0, 0), (1, 1)) == 2.0  # the diagonal would cut (0, 1)
    assert octile_distance(corner, (1, 0), (0, 1)) is None  # (0, 1) is blocked
    wall = np.array([[0, 1], [1, 0]], dtype=bool)
    assert octile_distance(wall, (0, 0), (1, 1)) is None  # squeezing between two corners


# --- bad input: one line naming file and line, exit code 2 ---------------------------------------

BAD_MAPS = [
    ("truncated", SMALL[: SMALL.index(b"OTW")], 6, "truncated map"),
    ("truncated header", b"type octile\nheight 2\n", 3, "truncated header"),
    ("wrong header", SMALL.replace(b"height 2", b"heigth 2"), 2, "expected 'height'"),
    ("bad height", SMALL.replace(b"height 2", b"height two"), 2, "height must be an integer"),
    ("no map line", SMALL.replace(b"map\n", b"mop\n"), 4, "expected 'map'"),
    ("row too short", SMALL.replace(b"OTW.", b"OTW"), 6, "row 1 has 3 characters"),
    ("row too long", SMALL.replace(b".GS@", b".GS@."), 5, "row 0 has 5 characters"),
    ("unknown terrain", SMALL.replace(b"OTW.", b"OTx."), 6, "unknown terrain character 'x'"),
    ("extra row", SMALL + b"....\n", 7, "extra line"),
    ("empty", b"", 1, "expected 'type'"),
]

BAD_SCENS = [
    ("8 fields", b"version 1\n0\ta.map\t4\t2\t0\t0\t1\t1\n", 2, "8 fields, expected 9"),
    ("outside", b"version 1\n0\ta.map\t4\t2\t4\t0\t1\t1\t3\n", 2, "start (x=4, y=0) is outside"),
    ("goal outside", b"version 1\n0\ta.map\t4\t2\t0\t0\t1\t2\t3\n", 2, "goal (x=1, y=2)"),
    ("no version", b"0\ta.map\t4\t2\t0\t0\t1\t1\t3\n", 1, "expected 'version 1'"),
    ("version 2", b"version 2\n", 1, "unsupported version"),
    ("not a number", b"version 1\n\n0\ta.map\t4\t2\tx\t0\t1\t1\t3\n", 3, "start_x must be"),
    ("bad length", b"version 1\n0\ta.map\t4\t2\t0\t0\t1\t1\tnan\n", 2, "optimal_length"),
]


@pytest.mark.parametrize("label,data,line,needle", BAD_MAPS, ids=[b[0] for b in BAD_MAPS])
def test_bad_map_names_file_and_line(tmp_path, label, data, line, needle):
    path = tmp_path / "bad.map"
    path.write_bytes(data)
    with pytest.raises(MovingAIError) as info:
        read_map(path)
    message = str(info.value)
    assert message.startswith(f"{path}:{line}: "), message
    assert needle in message and "\n" not in message


@pytest.mark.parametrize("label,data,line,needle", BAD_SCENS, ids=[b[0] for b in BAD_SCENS])
def test_bad_scen_names_file_and_line(tmp_path, label, data, line, needle):
    path = tmp_path / "bad.scen"
    path.write_bytes(data)
    with pytest.raises(MovingAIError) as info:
        read_scen(path)
    message = str(info.value)
    assert message.startswith(f"{path}:{line}: "), message
    assert needle in message and "\n" not in message


def test_missing_files_are_one_line_errors(tmp_path):
    with pytest.raises(MovingAIError, match="map file not found"):
        read_map(tmp_path / "none.map")
    with pytest.raises(MovingAIError, match="scenario file not found"):
        read_scen(tmp_path / "none.scen")


CLI_CASES = [BAD_MAPS[0], BAD_MAPS[2], BAD_MAPS[5], BAD_MAPS[7]]


@pytest.mark.parametrize("label,data,line,needle", CLI_CASES, ids=[b[0] for b in CLI_CASES])
def test_bad_map_on_the_command_line_is_one_line_exit_2(tmp_path, label, data, line, needle):
    (tmp_path / "bad.map").write_bytes(data)
    suite = write_suite(
        tmp_path / "s.yaml", "count: 2\nmap: {source: movingai, files: [bad.map]}\n"
    )
    proc = run_cli("show", str(suite))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert f"bad.map:{line}: " in lines[0] and needle in lines[0]


@pytest.mark.parametrize("label,data,line,needle", BAD_SCENS[:2], ids=["8 fields", "outside"])
def test_bad_scen_on_the_command_line_is_one_line_exit_2(tmp_path, label, data, line, needle):
    (tmp_path / "a.map").write_bytes(SMALL.replace(b"W", b"."))
    (tmp_path / "a.scen").write_bytes(data)
    suite = write_suite(
        tmp_path / "s.yaml", "map: {source: movingai, files: [a.map], scen: '{stem}.scen'}\n"
    )
    proc = run_cli("run", str(suite), "--db", str(tmp_path / "r.sqlite"), "--planners", "astar")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert f"a.scen:{line}: " in lines[0] and needle in lines[0]


# --- fuzzing: nothing but GridbenchError comes out ----------------------------------------------

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
terrain_bytes = st.binary(max_size=40) | st.text(alphabet=".@GTSWO x\r\t", max_size=40).map(
    str.encode
)


@FUZZ
@given(
    header=st.lists(st.text(alphabet="typeoctilhgwdma 0123456789-", max_size=14), max_size=5),
    rows=st.lists(terrain_bytes, max_size=6),
    tail=st.sampled_from([b"", b"\n", b"\n\n", b"\r\n"]),
)
def test_fuzz_parse_map_raises_only_gridbench_errors(header, rows, tail):
    data = "\n".join(header).encode() + b"\n" + b"\n".join(rows) + tail
    try:
        m = parse_map(data, "fuzz.map")
    except GridbenchError as exc:
        assert str(exc).startswith("fuzz.map:") and "\n" not in str(exc)
        return
    assert m.grid().shape == m.shape
    assert parse_map(format_map(m)).grid().tolist() == m.grid().tolist()


@FUZZ
@given(
    height=st.integers(1, 5),
    width=st.integers(1, 5),
    rows=st.lists(terrain_bytes, max_size=6),
)
def test_fuzz_map_bodies(height, width, rows):
    data = b"type octile\nheight %d\nwidth %d\nmap\n" % (height, width) + b"\n".join(rows)
    try:
        m = parse_map(data, "fuzz.map")
    except GridbenchError:
        return
    assert m.shape == (height, width)


@FUZZ
@given(st.binary(max_size=200))
def test_fuzz_parse_map_on_raw_bytes(data):
    # Any bytes either parse into a 2-D bool grid or give the one error type, nothing else.
    try:
        grid = parse_map(data, "raw.map")
    except GridbenchError as exc:
        assert "raw.map" in str(exc) and "\n" not in str(exc)
        return
    assert grid.ndim == 2 and grid.dtype == bool


scen_field = st.text(alphabet="0123456789.-ae x", max_size=6)


@FUZZ
@given(
    first=st.sampled_from(["version 1", "version 1.0", "version", "versio 1", ""]),
    lines=st.lists(st.lists(scen_field, min_size=7, max_size=10), max_size=4),
    raw=st.binary(max_size=30),
)
def test_fuzz_parse_scen_raises_only_gridbench_errors(first, lines, raw):
    data = (first + "\n" + "\n".join("\t".join(f) for f in lines)).encode() + raw
    try:
        entries = parse_scen(data, "fuzz.scen")
    except GridbenchError as exc:
        assert str(exc).startswith("fuzz.scen:") and "\n" not in str(exc)
        return
    for e in entries:
        assert 0 <= e.start[0] < e.height and 0 <= e.start[1] < e.width
        assert 0 <= e.goal[0] < e.height and 0 <= e.goal[1] < e.width


# --- MovingAI in its own terms: moves: octile --------------------------------------------------


@needs_data
@pytest.mark.slow
def test_octile_oracle_equals_the_published_length_on_every_scen_line():
    from gridbench.oracle import distances

    lines = 0
    for scen in shared_scens():
        entries = read_scen(scen)
        grid = read_map(scen.with_name(entries[0].map))
        for e in entries:
            d = distances(grid, e.goal, "octile")[e.start]
            assert abs(d - e.optimal) <= 1e-4, f"{scen.name}:{e.line}: {d} != {e.optimal}"
            lines += 1
    assert lines == 2630


@needs_data
@pytest.mark.slow
def test_astar_octile_returns_a_valid_path_of_the_published_cost_on_every_scen_line():
    from gridbench import registry
    from gridbench.api import Budget, Problem
    from gridbench.moves import illegal_step, path_cost

    planner = registry.make("astar")
    budget = Budget(time_s=60.0)
    rng = np.random.default_rng(0)
    lines = 0
    for scen in shared_scens():
        entries = read_scen(scen)
        grid = read_map(scen.with_name(entries[0].map))
        for e in entries:
            where = f"{scen.name}:{e.line}"
            result = planner.plan(Problem(grid, e.start, e.goal, moves="octile"), budget, rng)
            path = [(int(r), int(c)) for r, c in result.path or []]
            assert path and path[0] == e.start and path[-1] == e.goal, where
            assert not any(grid[cell] for cell in path), where
            for a, b in zip(path, path[1:], strict=False):
                assert not illegal_step(grid, a, b, "octile"), f"{where}: {a} -> {b}"
            assert abs(path_cost(path, "octile") - e.optimal) <= 1e-4, where
            lines += 1
    assert lines == 2630


@needs_data
def test_the_octile_suite_takes_every_published_length_as_the_optimum(tmp_path, monkeypatch):
    from gridbench.suite import load_suite

    monkeypatch.chdir(tmp_path)
    octile = load_suite("movingai/sample10-octile", maps_dirs=[SHARED_MOVINGAI])
    plain = load_suite("movingai/sample10", maps_dirs=[SHARED_MOVINGAI])
    assert octile.moves == "octile" and octile.count == plain.count == 2630
    report = octile.scenario_report()
    assert report.used == report.lines == 2630 and not report.skipped
    scenarios = octile.scenarios()
    assert all(s.optimal == s.octile_optimal for s in scenarios)
    assert any(s.optimal != int(s.optimal) for s in scenarios)
    # The shipped file and `--moves octile` on the 4-connected suite are the same benchmark.
    overridden = plain.with_moves("octile")
    assert [(s.id, s.optimal) for s in overridden.scenarios()] == [
        (s.id, s.optimal) for s in scenarios
    ]
    assert overridden.hash == octile.hash != plain.hash
    # 4-connected optima stay BFS step counts, never below the octile length.
    for four, eight in zip(plain.scenarios(), scenarios, strict=True):
        assert type(four.optimal) is int and four.optimal >= eight.optimal - 1e-9


MAP_6x4 = b"type octile\nheight 4\nwidth 6\nmap\n......\n......\n......\n......\n"


def octile_scen_suite(tmp_path, map_bytes: bytes, lines: list[str], moves: str = "octile"):
    from conftest import write_suite

    tmp_path.mkdir(exist_ok=True)
    (tmp_path / "m.map").write_bytes(map_bytes)
    (tmp_path / "m.scen").write_text("version 1\n" + "".join(f"{line}\n" for line in lines))
    text = f"moves: {moves}\nmap: {{source: movingai, files: [m.map], scen: '{{stem}}.scen'}}\n"
    return write_suite(tmp_path / "s.yaml", text)


def scen_line(start, goal, length, width=6, height=4) -> str:
    (sx, sy), (gx, gy) = start, goal
    return f"0\tm.map\t{width}\t{height}\t{sx}\t{sy}\t{gx}\t{gy}\t{length}"


def test_a_disagreeing_length_is_skipped_and_reported(tmp_path):
    from gridbench.scenarios import SKIP_DISAGREES
    from gridbench.suite import load_suite

    right = 3 * math.sqrt(2) + 2
    path = octile_scen_suite(
        tmp_path,
        MAP_6x4,
        [
            scen_line((0, 0), (5, 3), f"{right:.8f}"),
            scen_line((0, 0), (5, 2), "7"),
            scen_line((0, 0), (5, 0), "5"),
        ],
    )
    suite = load_suite(path)
    report = suite.scenario_report()
    assert report.skipped == {SKIP_DISAGREES: 1} and report.used == 2
    assert report.first[SKIP_DISAGREES] == "m.scen:3: 7 in the file, 5.82843 by gridbench"
    assert [s.origin for s in suite.scenarios()] == ["m.scen:2", "m.scen:4"]
    assert suite.scenarios()[0].optimal == pytest.approx(right, abs=1e-8)
    # Under 4-connected moves the same lines are all kept, with their BFS optima.
    four = load_suite(path).with_moves("4")
    assert [s.optimal for s in four.scenarios()] == [8, 7, 5] and not four.scenario_report().skipped
    proc = run_cli("show", str(path))
    assert proc.returncode == 0, proc.stderr
    assert "1 optimal_length disagrees with gridbench's octile optimum, first m.scen:3" in (
        proc.stdout
    )


@pytest.mark.slow
def test_a_pair_unreachable_on_the_map_is_one_line_exit_2_and_loses_nothing(tmp_path):
    import sqlite3

    db = tmp_path / "r.sqlite"
    good = octile_scen_suite(tmp_path / "good", MAP_6x4, [scen_line((0, 0), (5, 3), "6.24264069")])
    proc = run_cli("run", str(good), "--db", str(db), "--planners", "bfs", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    with sqlite3.connect(db) as conn:
        before = conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
    assert before == 1
    walled = MAP_6x4.replace(b"......", b"..@...")
    path = octile_scen_suite(
        tmp_path, walled, [scen_line((0, 0), (1, 1), "1.41421356"), scen_line((0, 0), (5, 0), "5")]
    )
    for command in ("show", str(path)), ("run", str(path), "--db", str(db), "--planners", "bfs"):
        proc = run_cli(*command)
        assert proc.returncode == 2
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert "m.scen:3: goal (x=5, y=0) cannot be reached from start (x=0, y=0)" in lines[0]
        assert "octile moves" in lines[0]
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT COUNT(*) FROM results").fetchone()[0] == before


def test_a_start_on_a_blocked_cell_is_an_error(tmp_path):
    from gridbench.suite import SuiteError, load_suite

    blocked = MAP_6x4.replace(b"......\n......\n", b"@.....\n......\n", 1)
    for moves in ("4", "octile", "moore"):
        path = octile_scen_suite(tmp_path, blocked, [scen_line((0, 0), (1, 1), "1")], moves)
        with pytest.raises(SuiteError, match=r"m.scen:2: start \(x=0, y=0\) is a blocked cell"):
            load_suite(path).scenarios()


def test_pairs_the_water_rule_cuts_apart_are_skipped_under_every_model(tmp_path):
    from gridbench.scenarios import SKIP_BLOCKED, skip_unreachable
    from gridbench.suite import load_suite

    wet = MAP_6x4.replace(b"......", b"..W...")
    lines = [
        scen_line((0, 0), (5, 0), "5"),
        scen_line((0, 0), (2, 0), "2"),
        scen_line((0, 0), (1, 1), "1.41421356"),
    ]
    for moves in ("4", "octile", "moore"):
        suite = load_suite(octile_scen_suite(tmp_path, wet, lines, moves))
        report = suite.scenario_report()
        assert report.skipped == {skip_unreachable(moves): 1, SKIP_BLOCKED: 1}, moves
        assert report.first == {skip_unreachable(moves): "m.scen:2", SKIP_BLOCKED: "m.scen:3"}
        assert [s.origin for s in suite.scenarios()] == ["m.scen:4"]
    assert skip_unreachable("4") == "not 4-connected reachable"


def test_moore_pairs_may_cut_corners(tmp_path):
    from gridbench.suite import SuiteError, load_suite

    corners = b"type octile\nheight 2\nwidth 2\nmap\n.@\n@.\n"
    line = scen_line((0, 0), (1, 1), "1.41421356", width=2, height=2)
    moore = load_suite(octile_scen_suite(tmp_path, corners, [line], "moore"))
    assert [s.optimal for s in moore.scenarios()] == [1.0]
    with pytest.raises(SuiteError, match=r"m.scen:2: goal .* cannot be reached .* with 4 moves"):
        load_suite(octile_scen_suite(tmp_path, corners, [line], "4")).scenarios()
