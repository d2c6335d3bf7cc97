"""Hostile values (issue 23): non-finite DQN settings from any source, a suite whose scenarios
would not fit in memory and a planning dataset that unpacks to gigabytes all end with one line,
never a traceback. (The hostile flags themselves, integers beyond what SQLite or numpy take,
--workers beyond what the machine can run, empty trainer lists and a double Ctrl-C, are in
test_cli.py.)"""

from __future__ import annotations

import subprocess

import pytest
from conftest import (
    ROOT,
    cli_command,
    cli_env,
    one_line_error,
    run_cli,
    write_suite,
)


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
    proc = run_cli(
        "run", str(suite), "--planners", "astar", "--db", str(tmp_path / "r.sqlite"), timeout=60
    )
    one_line_error(proc, "bomb.npz", "GiB unpacked")
