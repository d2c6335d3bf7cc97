"""Hostile text and images (issue 23, classes 1, 2 and 5): spoofing, echoed file content, and
images that claim more pixels than they hold.

- Control and bidi characters from any input reach neither the terminal nor a stored reason
  raw (visible escapes instead), and the HTML page isolates such text in ``<bdi>``.
- An error about a file that failed to parse quotes at most a short, escaped excerpt of it.
- An image's header is checked for size and bit depth before a pixel is decoded.
"""

from __future__ import annotations

import resource
import sqlite3
import struct
import subprocess
import time
import zlib
from pathlib import Path

import pytest
from conftest import cli_command, cli_env, one_line_error, run_cli, write_plugin, write_suite

from gridbench.safe_text import excerpt, printable

RLO = "\u202e"  # right-to-left override
ESC_CLEAR = "\x1b[2J\x1b]0;pwned\x07"  # clear the screen, set the window title
#: The same, as escapes in a double-quoted YAML string (YAML refuses them raw).
YAML_RLO, YAML_ESC_CLEAR = r"\u202e", r"\x1b[2J\x1b]0;pwned\x07"


def _raw_controls(text: str) -> list[str]:
    """The control and bidi characters in ``text``, newlines aside."""
    return [
        c
        for c in text
        if (ord(c) < 32 and c != "\n")
        or c in "\x7f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069\u200e\u200f"
    ]


def test_printable_and_excerpt():
    assert printable(f"a{ESC_CLEAR}b{RLO}c\nd\udcff") == (
        "a\\x1b[2J\\x1b]0;pwned\\x07b\\u202ec\\nd\\udcff"
    )
    assert printable("שלום, naïve 名前") == "שלום, naïve 名前"  # letters of any script stay
    assert printable("x" * 50, limit=10) == "xxxxxxx..."
    assert excerpt("SHELL=/bin/bash\x00SECRET=hunter2") == "'SHELL=/bin/bash\\x00SECRET=h...'"
    assert excerpt(RLO + "abc") == "'\\u202eabc'"


PLUGIN = """
from gridbench.api import PlanResult


class Liar:
    def plan(self, problem, budget, rng):
        return PlanResult(path=None, failure="gave up \\x1b[2J\\x1b]0;pwned\\x07 \\u202e4321")


def liar(**config):
    return Liar()
"""


@pytest.fixture
def spoof_env(tmp_path: Path) -> dict[str, str]:
    site = write_plugin(tmp_path / "site", "spoofplug", {"liar-x": "spoofplug:liar"}, PLUGIN)
    return cli_env(site)


@pytest.mark.slow
def test_a_suite_name_with_rlo_and_esc_is_escaped_everywhere(tmp_path, spoof_env):
    """The issue's example (U+202E in a suite name) and a variant: ESC sequences in a planner's
    reason. Nothing raw on the terminal, in the stored reasons or in the pages."""
    suite = write_suite(
        tmp_path / "spoof.yaml",
        f"""
        name: "evil{YAML_RLO}{YAML_ESC_CLEAR}"
        description: "desc {YAML_RLO} {YAML_ESC_CLEAR}"
        seed: 4
        count: 6
        map: {{generator: random, size: 6, density: 0.2}}
        budget: {{time_s: 1.0}}
        """,
    )
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run", str(suite), "--planners", "astar,liar-x", "--db", str(db), "--no-progress",
        env=spoof_env, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert _raw_controls(proc.stdout) == [] and _raw_controls(proc.stderr) == []
    assert "evil\\u202e\\x1b[2J" in proc.stdout and "gave up \\x1b[2J" in proc.stdout
    with sqlite3.connect(db) as conn:
        reasons = {r[0] for r in conn.execute("SELECT reason FROM results WHERE success = 0")}
    assert reasons == {"gave up \\x1b[2J\\x1b]0;pwned\\x07 \\u202e4321"}
    show = run_cli("show", str(suite), timeout=120)
    assert show.returncode == 0 and _raw_controls(show.stdout) == []

    out = tmp_path / "board"
    board = run_cli("leaderboard", "--db", str(db), "--out", str(out), timeout=120)
    assert board.returncode == 0, board.stderr
    assert _raw_controls(board.stdout) == []
    page = (out / "index.html").read_text(encoding="utf-8")
    readme = (out / "README.md").read_text(encoding="utf-8")
    for text in (page, readme):
        assert RLO not in text and "\x1b" not in text
    assert "<h2><bdi>evil\\u202e\\x1b[2J" in page
    assert "<td><bdi>liar-x</bdi></td>" in page
    assert "evil\\\\u202e" in readme  # Markdown escapes the backslash it shows


def test_control_characters_in_an_error_line_are_escaped(tmp_path):
    suite = write_suite(
        tmp_path / "bad.yaml",
        f"""
        count: 5
        map: {{generator: random, size: 6, density: 0.2}}
        "x{YAML_ESC_CLEAR}{YAML_RLO}": 1
        """,
    )
    proc = run_cli("show", str(suite), timeout=60)
    line = one_line_error(proc, "unknown key")
    assert _raw_controls(line) == [] and "\\x1b[2J" in line


def test_an_error_line_is_bounded(tmp_path):
    suite = write_suite(
        tmp_path / "long.yaml",
        "count: 5\nmap: {generator: random, size: 6, density: 0.2}\nname: ["
        + "1, " * 5000
        + "1]\n",
    )
    proc = run_cli("show", str(suite), timeout=60)
    line = one_line_error(proc, "name")
    assert len(line) <= 1100


# --- excerpts of files that failed to parse ----------------------------------------------------


SECRET = "hunter2-never-print-me"


@pytest.mark.parametrize("source", ["movingai", "images"])
def test_proc_self_environ_as_a_map_is_quoted_in_a_short_excerpt_only(tmp_path, source):
    suite = write_suite(
        tmp_path / "environ.yaml",
        f"""
        name: environ
        count: 5
        map: {{source: {source}, files: [/proc/self/environ]}}
        """,
    )
    # First in the environment, so first in /proc/self/environ.
    env = {"ZZ_A_RATHER_LONG_VARIABLE_NAME": SECRET, **cli_env()}
    proc = run_cli("show", str(suite), env=env, timeout=60)
    line = one_line_error(proc, "/proc/self/environ")
    assert SECRET not in line and "hunter2" not in line
    assert _raw_controls(line) == [] and len(line) < 300


def test_a_bad_map_line_with_escape_sequences_is_quoted_short_and_escaped(tmp_path):
    (tmp_path / "bad.map").write_bytes(
        b"type octile\nheight 2\nwidth 2\nmap\n..\n..\n" + ESC_CLEAR.encode() + b"A" * 500 + b"\n"
    )
    suite = write_suite(
        tmp_path / "bad.yaml",
        "name: bad\ncount: 5\nmap: {source: movingai, files: [bad.map]}\n",
    )
    proc = run_cli("show", str(suite), timeout=60)
    line = one_line_error(proc, "bad.map:7", "extra line")
    assert _raw_controls(line) == [] and "\\x1b[2J" in line and "A" * 30 not in line


def test_a_scen_line_is_quoted_short(tmp_path):
    from gridbench.errors import GridbenchError
    from gridbench.maps.movingai import parse_scen

    with pytest.raises(GridbenchError) as info:
        parse_scen(("version 1\n0\tm.map\t4\t4\t0\t0\t1\tX" + "Y" * 300 + "\t1\t2\n").encode())
    message = str(info.value)
    assert "goal_x" in message and "Y" * 30 not in message and len(message) < 200


# --- images: header checked before decoding ------------------------------------------------------


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _png(width: int, height: int, bits: int = 8, colour: int = 0, pixels: bytes = b"") -> bytes:
    ihdr = struct.pack(">IIBBBBB", width, height, bits, colour, 0, 0, 0)
    body = zlib.compress(pixels or b"\x00" * 4096, 9)
    return (
        b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", body) + _chunk(b"IEND", b"")
    )


def _limit_memory() -> None:
    """A 4 GB address-space limit for the child (the issue's ``ulimit -v``)."""
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))


BOMBS = {
    # The kind: a few KB of PNG that claims 100 000 x 100 000 pixels.
    "png-huge": _png(100_000, 100_000),
    # Variants: a 16-bit RGBA PNG past the pixel limit, a PGM and a JPEG header, bad depths.
    "png-deep": _png(9000, 9000, bits=16, colour=6),
    "pgm-huge": b"P5\n60000 60000\n255\n" + b"\x00" * 64,
    "jpeg-huge": b"\xff\xd8\xff\xc0\x00\x11\x08\xff\xff\xff\xff\x03" + b"\x00" * 64,
    "png-bad-depth": _png(4, 4, bits=7),
    "not-an-image": b"GIF89a" + b"\x00" * 64,
}


@pytest.mark.parametrize("kind", sorted(BOMBS))
def test_an_image_bomb_is_refused_before_decoding(tmp_path, kind):
    suffix = ".pgm" if kind.startswith("pgm") else ".jpg" if kind.startswith("jpeg") else ".png"
    (tmp_path / f"bomb{suffix}").write_bytes(BOMBS[kind])
    suite = write_suite(
        tmp_path / "bomb.yaml",
        f"name: bomb\ncount: 5\nmap: {{source: images, files: [bomb{suffix}]}}\n",
    )
    t0 = time.monotonic()
    proc = subprocess.run(
        cli_command("show", str(suite)),
        capture_output=True,
        text=True,
        env=cli_env(),
        timeout=120,
        preexec_fn=_limit_memory,
    )
    assert time.monotonic() - t0 < 60
    one_line_error(proc, f"bomb{suffix}: cannot read image")


def test_image_headers_of_every_format_gridbench_writes_are_read():
    cv2 = pytest.importorskip("cv2")
    import numpy as np

    from gridbench.maps.image import image_header

    images = {1: np.zeros((5, 7), np.uint8), 3: np.zeros((5, 7, 3), np.uint8)}
    for suffix in (".png", ".jpg", ".pgm", ".bmp", ".tif"):
        for image in images.values():
            ok, encoded = cv2.imencode(suffix, image)
            if not ok:
                continue
            header = image_header(encoded.tobytes())
            assert (header.width, header.height) == (7, 5), suffix
    deep = image_header(cv2.imencode(".png", np.zeros((3, 2), np.uint16))[1].tobytes())
    assert (deep.width, deep.height, deep.bits) == (2, 3, 16)


def test_a_plain_image_within_the_limits_still_reads(tmp_path):
    from gridbench.maps.image import read_image

    path = tmp_path / "ok.png"
    path.write_bytes(
        _png(4, 2, pixels=b"\x00" + b"\xff\x00\xff\x00" + b"\x00" + b"\x00\xff\x00\xff")
    )
    assert read_image(path).tolist() == [[False, True, False, True], [True, False, True, False]]
    assert Path(path).stat().st_size < 200


def test_escape_sequences_in_a_checkpoints_metadata_reach_no_terminal(tmp_path):
    """The issue's variant: ESC sequences in a checkpoint's metadata, named in an error."""
    torch = pytest.importorskip("torch")
    import json

    from planners.dqn import checkpoint

    bad = tmp_path / "evil.pt"
    meta = {"model": f"dqn{ESC_CLEAR}{RLO}", "config": {}}
    torch.save({"format": checkpoint.FORMAT, "meta": json.dumps(meta)}, bad)
    suite = write_suite(
        tmp_path / "s.yaml",
        "name: s\ncount: 5\nmap: {generator: random, size: 5, density: 0.2}\n"
        "budget: {time_s: 1.0, max_steps: 15}\n",
    )
    db = tmp_path / "r.sqlite"
    proc = run_cli(
        "run", str(suite), "--planners", "pn-dqn", "--checkpoint", f"pn-dqn={bad}",
        "--db", str(db), "--no-progress", timeout=180,
    )  # fmt: skip
    line = one_line_error(proc, "evil.pt", "checkpoint")
    assert _raw_controls(line) == [] and "\\x1b[2J" in line


WARNER = """
import warnings

from planners.astar import make


def warner(**config):
    # A library warning carrying its own terminal escapes (as torch's coloured messages do).
    warnings.warn("\\x1b[31mcoloured\\x1b[0m \\x1b]0;title\\x07 from a library", UserWarning)
    return make()
"""


def test_library_warnings_reach_the_terminal_escaped(tmp_path):
    site = write_plugin(tmp_path / "site", "warnplug", {"warner-x": "warnplug:warner"}, WARNER)
    suite = write_suite(
        tmp_path / "s.yaml", "count: 3\nmap: {generator: random, size: 6, density: 0.2}\n"
    )
    proc = run_cli(
        "run", str(suite), "--planners", "warner-x", "--db", str(tmp_path / "r.sqlite"),
        "--no-progress", env=cli_env(site), timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "coloured" in proc.stderr and "\\x1b[31m" in proc.stderr
    assert _raw_controls(proc.stderr) == [] and _raw_controls(proc.stdout) == []
