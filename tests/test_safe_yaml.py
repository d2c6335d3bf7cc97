"""Hostile YAML and map inputs (issue 23, classes 1, 2 and 4): alias bombs, duplicate keys,
FIFOs and devices as input files, deep nesting, numbers beyond Python's digit limit. Each gives
exit 2 with one line naming the file, no traceback, within a few seconds."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from conftest import run_cli, write_suite

from gridbench.errors import GridbenchError
from gridbench.safe_yaml import MAX_BYTES, load_yaml

#: A billion-laughs document: 7 levels of 9 aliases, about 5 million values expanded.
BOMB_ANCHORS = (
    '&a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]',
    *(f"&{n} [{', '.join(['*' + p] * 9)}]" for p, n in zip("abcdef", "bcdefg", strict=True)),
)

MAP = "type octile\nheight 4\nwidth 6\nmap\n......\n.@@...\n......\n......\n"


def _bomb_lines(indent: str) -> str:
    return "".join(f"{indent}{chr(97 + i)}: {anchor}\n" for i, anchor in enumerate(BOMB_ANCHORS))


def _one_line_error(proc, *names: object, budget_s: float, elapsed: float) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    assert elapsed < budget_s, elapsed
    return lines[0]


def _cli(*args: str, budget_s: float = 20.0):
    start = time.monotonic()
    proc = run_cli(*args, timeout=60)
    return proc, time.monotonic() - start


def _ros(folder: Path, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "m.pgm").write_bytes(b"P5\n2 2\n255\n" + bytes([254, 0, 254, 254]))
    path = folder / "m.yaml"
    path.write_text(text)
    return path


# --- the reader itself ---------------------------------------------------------------------


def test_aliases_within_budget_and_merge_keys_still_work(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("a: &x {p: 1, q: [1, 2]}\nb: *x\nc: {<<: *x, p: 2}\n")
    assert load_yaml(path) == {
        "a": {"p": 1, "q": [1, 2]},
        "b": {"p": 1, "q": [1, 2]},
        "c": {"p": 2, "q": [1, 2]},
    }


@pytest.mark.parametrize(
    "text,needle",
    [
        ("x:\n" + _bomb_lines("  "), "alias bomb"),
        ("a: 1\nb: 2\na: 3\n", "duplicate key 'a'"),
        ("x: " + "[" * 3000 + "]" * 3000 + "\n", "nested more than 64"),
        ("x: " + "{a: " * 200 + "1" + "}" * 200 + "\n", "nested more than 64"),
        ("a: &a [1, *a]\n", "refers to a value that contains it"),
        ("a: [\n", "YAML syntax error"),
        ("a: b\x1fc\n", "unacceptable character #x001f"),
    ],
    ids=["bomb", "duplicate", "deep-lists", "deep-maps", "recursive", "syntax", "control"],
)
def test_load_yaml_refuses_in_one_line(tmp_path, text, needle):
    path = tmp_path / "in.yaml"
    path.write_text(text)
    start = time.monotonic()
    with pytest.raises(GridbenchError) as info:
        load_yaml(path)
    message = str(info.value)
    assert message.startswith(str(path)) and needle in message and "\n" not in message
    assert time.monotonic() - start < 5


def test_load_yaml_size_encoding_and_kinds(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_bytes(b"# " + b"x" * MAX_BYTES + b"\n")
    with pytest.raises(GridbenchError, match=r"big.yaml: suite file is larger than 1 MiB"):
        load_yaml(big)
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(b"name: ok\nx: caf\xe9\n")
    with pytest.raises(GridbenchError, match=r"latin.yaml:2: suite file is not UTF-8 text"):
        load_yaml(latin)
    with pytest.raises(GridbenchError, match="is a folder, not a regular file"):
        load_yaml(tmp_path)
    with pytest.raises(GridbenchError, match="/dev/zero: map YAML file is a device"):
        load_yaml("/dev/zero", "map YAML")


# --- through the CLI -----------------------------------------------------------------------


def test_alias_bomb_in_planner_config(tmp_path):
    suite = write_suite(
        tmp_path / "bomb.yaml",
        "name: bomb\ncount: 4\nmap: {generator: random, size: 8}\n"
        "planners:\n  astar:\n" + _bomb_lines("    "),
    )
    proc, elapsed = _cli("show", str(suite))
    line = _one_line_error(proc, suite, budget_s=20, elapsed=elapsed)
    assert "alias bomb" in line


def test_alias_bomb_variant_with_merge_keys(tmp_path):
    # Variant: the expansion hidden behind merge keys (<<) rather than lists.
    levels = ["a0: &a0 {x: [lol, lol, lol, lol, lol, lol, lol, lol, lol, lol]}"]
    for i in range(1, 7):
        refs = ", ".join(f"k{j}: *a{i - 1}" for j in range(10))
        levels.append(f"a{i}: &a{i} {{{refs}}}")
    text = "name: m\ncount: 4\nmap: {generator: random, size: 8}\nplanners:\n  astar:\n"
    suite = write_suite(tmp_path / "m.yaml", text + "".join(f"    {x}\n" for x in levels))
    proc, elapsed = _cli("show", str(suite))
    assert "alias bomb" in _one_line_error(proc, suite, budget_s=20, elapsed=elapsed)


def test_alias_bomb_in_ros_origin(tmp_path):
    # origin's items carry the anchors, so the whole bomb is origin itself.
    ros = _ros(
        tmp_path / "maps",
        "image: m.pgm\nresolution: 0.05\norigin:\n" + "".join(f"  - {a}\n" for a in BOMB_ANCHORS),
    )
    suite = write_suite(
        tmp_path / "s.yaml", f"name: r\ncount: 2\nmap: {{source: ros, files: [{ros}]}}\n"
    )
    proc, elapsed = _cli("show", str(suite))
    line = _one_line_error(proc, ros, budget_s=20, elapsed=elapsed)
    assert "alias bomb" in line


def test_duplicate_keys_in_a_suite(tmp_path):
    suite = write_suite(
        tmp_path / "dup.yaml",
        "name: dup\ncount: 4\nmap: {generator: random, size: 8}\ncount: 400\n",
    )
    proc, elapsed = _cli("show", str(suite))
    line = _one_line_error(proc, suite, budget_s=20, elapsed=elapsed)
    assert "duplicate key 'count'" in line and ":4:" in line and "line 2" in line


def test_duplicate_keys_nested_in_a_planner_config(tmp_path):
    suite = write_suite(
        tmp_path / "dup.yaml",
        "name: dup\ncount: 4\nmap: {generator: random, size: 8}\n"
        "planners:\n  astar: {w: 1, w: 2}\n",
    )
    proc, elapsed = _cli("show", str(suite))
    assert "duplicate key 'w'" in _one_line_error(proc, suite, budget_s=20, elapsed=elapsed)


def test_fifo_as_suite_file(tmp_path):
    fifo = tmp_path / "suite.yaml"
    os.mkfifo(fifo)
    proc, elapsed = _cli("show", str(fifo))
    assert "FIFO" in _one_line_error(proc, fifo, budget_s=20, elapsed=elapsed)


@pytest.mark.parametrize("kind,name", [("movingai", "m.map"), ("ros", "m.yaml")])
def test_fifo_as_map_file(tmp_path, kind, name):
    fifo = tmp_path / name
    os.mkfifo(fifo)
    suite = write_suite(
        tmp_path / "s.yaml", f"name: f\ncount: 2\nmap: {{source: {kind}, files: [{name}]}}\n"
    )
    proc, elapsed = _cli("show", str(suite))
    assert "FIFO" in _one_line_error(proc, fifo, budget_s=20, elapsed=elapsed)


@pytest.mark.parametrize("kind", ["movingai", "images", "ros"])
def test_dev_zero_as_map_file(tmp_path, kind):
    suite = write_suite(
        tmp_path / "s.yaml", f"name: z\ncount: 2\nmap: {{source: {kind}, files: [/dev/zero]}}\n"
    )
    proc, elapsed = _cli("show", str(suite))
    line = _one_line_error(proc, "/dev/zero", suite, budget_s=20, elapsed=elapsed)
    assert "not a regular file" in line


def test_fifo_as_scen_file(tmp_path):
    (tmp_path / "m.map").write_text(MAP)
    os.mkfifo(tmp_path / "m.scen")
    suite = write_suite(
        tmp_path / "s.yaml",
        "name: f\nmap: {source: movingai, files: [m.map], scen: '{stem}.scen'}\n",
    )
    proc, elapsed = _cli("show", str(suite))
    assert "FIFO" in _one_line_error(proc, tmp_path / "m.scen", budget_s=20, elapsed=elapsed)


def test_ros_yaml_nested_3000_deep(tmp_path):
    ros = _ros(tmp_path, "image: m.pgm\nresolution: 0.05\norigin: " + "[" * 3000 + "]" * 3000)
    suite = write_suite(
        tmp_path / "s.yaml", "name: d\ncount: 2\nmap: {source: ros, files: [m.yaml]}\n"
    )
    proc, elapsed = _cli("show", str(suite))
    assert "nested more than" in _one_line_error(proc, ros, budget_s=20, elapsed=elapsed)


def test_suite_nested_deep_as_mappings(tmp_path):
    suite = write_suite(
        tmp_path / "s.yaml", "name: d\nplanners: " + "{a: " * 3000 + "1" + "}" * 3000 + "\n"
    )
    proc, elapsed = _cli("show", str(suite))
    assert "nested more than" in _one_line_error(proc, suite, budget_s=20, elapsed=elapsed)


@pytest.mark.parametrize("field", ["height", "width"])
def test_5000_digit_number_in_map_header(tmp_path, field):
    text = MAP.replace(f"{field} {4 if field == 'height' else 6}", f"{field} {'9' * 5000}")
    (tmp_path / "m.map").write_text(text)
    suite = write_suite(
        tmp_path / "s.yaml", "name: n\ncount: 2\nmap: {source: movingai, files: [m.map]}\n"
    )
    proc, elapsed = _cli("show", str(suite))
    line = _one_line_error(proc, "m.map", budget_s=20, elapsed=elapsed)
    assert f"{field} must be an integer" in line and "at most 9 digits" in line
    assert len(line) < 400


@pytest.mark.parametrize("column", [0, 2, 4, 7])
def test_5000_digit_number_in_scen_line(tmp_path, column):
    (tmp_path / "m.map").write_text(MAP)
    fields = ["0", "m.map", "6", "4", "0", "0", "2", "3", "5"]
    fields[column] = "1" * 5000
    (tmp_path / "m.scen").write_text("version 1\n" + "\t".join(fields) + "\n")
    suite = write_suite(
        tmp_path / "s.yaml",
        "name: n\nmap: {source: movingai, files: [m.map], scen: '{stem}.scen'}\n",
    )
    proc, elapsed = _cli("show", str(suite))
    line = _one_line_error(proc, "m.scen", budget_s=20, elapsed=elapsed)
    assert "m.scen:2:" in line and "at most 9 digits" in line and len(line) < 400
