"""`gridbench train NAME`: trainers are plugins (entry-point group gridbench.trainers), and a
sweep over trainers and seeds runs on the execution layer, as `gridbench run` does."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest
from conftest import cli_env, run_cli

TRAINER = """
import json, os, time
from pathlib import Path

from gridbench.api import ConfigError


class Counter:
    '''A trainer that writes what it was asked to do, and fails on request.'''

    def __init__(self, name):
        self.name = name

    def threads(self, settings=None):
        return 1

    def train(self, spec, *, seed=0, steps=None, settings=None, out=None, restart=False,
              progress=None):
        settings = dict(settings or {})
        if set(settings) - {"fail", "rate"}:
            raise ConfigError(f"unknown setting {sorted(set(settings) - {'fail', 'rate'})[0]!r}")
        if settings.get("fail") == "yes" and seed == 1:
            raise RuntimeError("seed 1 refuses")
        folder = Path(os.environ["COUNTER_OUT"])
        record = {"trainer": self.name, "suite": spec.name, "seed": seed, "steps": steps,
                  "settings": settings, "pid": os.getpid()}
        (folder / f"{self.name}-{seed}.json").write_text(json.dumps(record))
        return f"{self.name} seed {seed}: trained {steps} steps on {spec.name}"


ONE = Counter("one")
TWO = Counter("two")
"""


def _site(tmp_path: Path) -> Path:
    site = tmp_path / "site"
    site.mkdir()
    (site / "counterplug.py").write_text(textwrap.dedent(TRAINER))
    info = site / "counterplug-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: counterplug\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[gridbench.trainers]\none = counterplug:ONE\ntwo = counterplug:TWO\n"
    )
    return site


def _env(tmp_path: Path) -> dict[str, str]:
    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    env = cli_env(_site(tmp_path))
    env["COUNTER_OUT"] = str(out)
    return env


def test_train_resolves_a_plugin_trainer(tmp_path, small_suite):
    env = _env(tmp_path)
    listed = run_cli("train", "--list", env=env)
    assert listed.returncode == 0 and {"one", "two"} <= set(listed.stdout.split())
    proc = run_cli(
        "train", "one", "--suite", str(small_suite), "--steps", "7", "--set", "rate=3", env=env
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "one seed 0: trained 7 steps on small"
    record = json.loads((tmp_path / "out" / "one-0.json").read_text())
    assert record["settings"] == {"rate": "3"} and record["steps"] == 7


def test_unknown_trainer_and_bad_setting_are_one_line_errors(tmp_path, small_suite):
    env = _env(tmp_path)
    typo = run_cli("train", "onee", "--suite", str(small_suite), env=env)
    assert typo.returncode == 2 and "unknown trainer 'onee'; did you mean one" in typo.stderr
    bad = run_cli("train", "one", "--suite", str(small_suite), "--set", "sped=2", env=env)
    assert bad.returncode == 2 and "unknown setting 'sped'" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_a_sweep_runs_each_trainer_and_seed_in_worker_processes(tmp_path, small_suite):
    env = _env(tmp_path)
    proc = run_cli(
        "train",
        "one,two",
        "--seeds",
        "0,1",
        "--suite",
        str(small_suite),
        "--jobs",
        "2",
        "--set",
        "fail=yes",
        env=env,
    )
    # One of four fails (seed 1 refuses); the others finish and the command says so.
    assert proc.returncode == 1, proc.stderr
    assert "2 of 4 trainings finished" in proc.stdout
    assert proc.stdout.count("FAILED") == 2 and "seed 1 refuses" in proc.stdout
    records = [json.loads(p.read_text()) for p in sorted((tmp_path / "out").glob("*.json"))]
    assert {(r["trainer"], r["seed"]) for r in records} == {("one", 0), ("two", 0)}
    assert all(r["pid"] for r in records)


@pytest.mark.slow
@pytest.mark.alone
def test_a_sweep_runs_on_ray(tmp_path, small_suite):
    pytest.importorskip("ray")
    env = _env(tmp_path)
    proc = run_cli(
        "train",
        "one",
        "--seeds",
        "0,1",
        "--suite",
        str(small_suite),
        "--executor",
        "ray",
        env=env,
    )
    assert proc.returncode == 0, proc.stderr + proc.stdout
    assert "2 of 2 trainings finished" in proc.stdout
    assert sorted(p.name for p in (tmp_path / "out").glob("*.json")) == ["one-0.json", "one-1.json"]
