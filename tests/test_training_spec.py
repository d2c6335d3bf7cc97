"""What a trainer is told (``api.TrainingSpec``, made by ``gridbench.training.spec_for``) and the
skeleton every trainer shares (``gridbench.training``: settings, the loop with Ctrl-C, the
resumable state, the curves)."""

from __future__ import annotations

import json
import os
import signal
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pytest
from conftest import cli_env, one_line_error, run_cli, write_suite

from gridbench import training
from gridbench.api import PlanningDataset, ScenarioSampler, TrainingSpec
from gridbench.errors import GridbenchError
from gridbench.scenarios.scenario import scenario_id
from gridbench.suite import load_suite
from gridbench.training import SettingError, spec_for


def test_a_generator_suites_spec_says_what_the_trainers_read(tmp_path):
    suite = load_suite("random_8x8")
    spec = spec_for(suite)
    assert isinstance(spec, TrainingSpec)
    assert (spec.name, spec.ref, spec.path) == ("random_8x8", "random_8x8", str(suite.path))
    assert spec.distribution == suite.distribution()
    assert spec.distribution_digest == training.distribution_digest(suite.distribution())
    assert len(spec.distribution_digest) == 12
    assert (spec.moves, spec.budget, spec.seed, spec.count) == ("4", suite.budget, 0, 2000)
    assert (spec.maps, spec.height, spec.width) == ("generator", 8, 8)
    assert spec.dataset is None and spec.suite_hash() == suite.hash
    sampler = spec.training_sampler()
    assert isinstance(sampler, ScenarioSampler) and sampler is spec.sampler
    assert (sampler.height, sampler.width, sampler.max_steps, sampler.moves) == (8, 8, 25, "4")
    # A suite file given by its path is named by that path on the command line.
    path = write_suite(tmp_path / "mine.yaml", "map: {generator: random, size: 5}\n")
    assert spec_for(load_suite(path)).ref == str(path)


def test_the_evaluation_scenarios_are_the_suites_own_first_ones(tmp_path):
    suite = load_suite("random_8x8")
    grids, starts, goals, optimal = spec_for(suite).evaluation_scenarios(40)
    own = suite.scenarios()[:40]
    assert len(starts) == 40
    for i, s in enumerate(own):
        assert (grids[i] == s.grid).all() and optimal[i] == s.optimal
        assert divmod(int(starts[i]), 8) == s.start and divmod(int(goals[i]), 8) == s.goal
    # never more than the suite has
    small = write_suite(
        tmp_path / "small.yaml",
        "count: 3\nmap: {generator: random, size: 5, density: [0.1, 0.3]}\n",
    )
    assert len(spec_for(load_suite(small)).evaluation_scenarios(10).starts) == 3


def test_training_draws_never_come_from_the_evaluation_streams():
    """The training generators, for the suite's own seed, draw none of the suite's 2000
    evaluation scenarios in 20 000 draws (8x8 random maps: a coincidence would mean a shared
    stream, not chance)."""
    suite = load_suite("random_8x8")
    spec = spec_for(suite)
    evaluation = {s.id for s in suite.scenarios()}
    rng = training.generators(spec.seed, ("env", "explore", "replay"))["env"]
    batch = spec.training_sampler().draw(20_000, rng)
    drawn = set()
    for i in range(len(batch)):
        grid, start, goal, _ = batch.cells(i)
        drawn.add(scenario_id(grid, start, goal))
    assert len(drawn) > 19_000 and not drawn & evaluation

    # The streams are those of the seed and the names' order: the same draws again.
    def draw(seed: int, names: tuple[str, ...]) -> np.ndarray:
        rng = training.generators(seed, names)["env"]
        return spec.training_sampler().draw(200, rng).grids

    first = draw(spec.seed, ("env", "explore", "replay"))
    assert (draw(spec.seed, ("env", "explore", "replay")) == first).all()
    assert (draw(spec.seed, ("env",)) == first).all()
    assert not (draw(1, ("env",)) == first).all()


def test_a_file_suites_spec_reads_no_file_until_asked(tmp_path):
    suite = write_suite(
        tmp_path / "files.yaml",
        """
        count: 5
        map: {source: movingai, files: [missing.map]}
    """,
    )
    spec = spec_for(load_suite(suite))
    assert spec.sampler is None and spec.dataset is None and spec.maps == "movingai"
    assert (spec.height, spec.width, spec.count) == (None, None, 5)
    with pytest.raises(GridbenchError, match="no map distribution to train on"):
        spec.training_sampler()
    with pytest.raises(GridbenchError, match="missing.map"):
        spec.suite_hash()  # the hash reads the maps


def _dataset_suite(tmp_path: Path, split: str) -> Path:
    from test_planning_dataset import write_dataset

    write_dataset(tmp_path / "tiny.npz", per_split=6, splits=2, moves="moore", seed=4)
    return write_suite(
        tmp_path / f"tiny-{split}.yaml",
        f"""
        name: tiny
        count: 6
        moves: moore
        map: {{source: planning-dataset, file: tiny.npz, split: {split}}}
    """,
    )


def test_a_planning_dataset_suites_spec_gives_its_training_data(tmp_path):
    from gridbench.maps.planning_dataset import DIRECTION_MOVES, read_planning_dataset

    spec = spec_for(load_suite(_dataset_suite(tmp_path, "valid")))
    data = spec.dataset
    assert isinstance(data, PlanningDataset) and spec.sampler is None
    assert (data.name, data.split, data.direction_moves) == ("tiny.npz", "valid", DIRECTION_MOVES)
    split = data.training_split()
    assert (split.grids == read_planning_dataset(tmp_path / "tiny.npz", "train").grids).all()
    assert data.training_directions().shape == split.grids.shape
    # The valid split's scenarios as the suite draws them (one per map, the suite's seed).
    suite = load_suite(_dataset_suite(tmp_path, "valid"))
    own = [(s.start, s.goal) for s in suite.scenarios()]
    assert [(s.start, s.goal) for s in data.scenarios("valid", 0, 1)] == own
    start = data.draw_start(split.distances[0], split.goal(0), np.random.default_rng(0))
    assert start is not None and np.isfinite(split.distances[0][start])


def test_training_on_the_split_a_suite_evaluates_on_is_refused(tmp_path):
    spec = spec_for(load_suite(_dataset_suite(tmp_path, "train")))
    for read in (spec.dataset.training_split, spec.dataset.training_directions):
        with pytest.raises(GridbenchError, match="evaluates on the train split of tiny.npz"):
            read()
    pytest.importorskip("torch")
    proc = run_cli(
        "train", "neural-astar", "--suite", str(tmp_path / "tiny-train.yaml"), "--set",
        "epochs=1", "--out", str(tmp_path / "w.pt"), "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    one_line_error(proc, "evaluates on the train split")
    assert not (tmp_path / "w.pt").exists()


# -- the skeleton -------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Config:
    epochs: int = 2
    lr: float = 0.1
    mode: Literal["a", "b"] = "a"

    def __post_init__(self) -> None:
        if self.epochs < 1:
            raise ValueError(f"setting epochs must be at least 1, got {self.epochs}")


def test_settings_are_parsed_with_one_line_errors():
    cfg = training.parse_settings(_Config, {"epochs": "3", "lr": "0.5", "mode": "b"}, "toy")
    assert cfg == _Config(3, 0.5, "b")
    assert training.parse_settings(_Config, None, "toy") == _Config()
    for settings, message in [
        ({"epoch": "3"}, "toy: unknown setting 'epoch'; did you mean epochs? (settings: epochs, "
                         "lr, mode)"),
        ({"epochs": "x"}, "toy: setting epochs='x': must be int"),
        ({"mode": "c"}, "toy: setting mode='c': must be one of a, b"),
        ({"epochs": "0"}, "toy: setting epochs must be at least 1, got 0"),
    ]:  # fmt: skip
        with pytest.raises(SettingError) as info:
            training.parse_settings(_Config, settings, "toy")
        assert str(info.value) == message
        assert isinstance(info.value, GridbenchError)
    assert training.check_steps("toy", None) is None and training.check_steps("toy", 5) == 5
    for bad in (0, True, 2.5):
        with pytest.raises(SettingError, match="toy: steps must be an integer >= 1"):
            training.check_steps("toy", bad)


class _Toy:
    """A loop of ``total`` steps that sends itself SIGINT at step ``interrupt_at``."""

    def __init__(self, total: int, interrupt_at: int | None = None) -> None:
        self.step, self.total, self.interrupt_at = 0, total, interrupt_at
        self.events: list[str] = []

    def start(self, progress):
        self.events.append(f"start {progress}")

    def advance(self):
        if self.step == self.interrupt_at:
            os.kill(os.getpid(), signal.SIGINT)  # the step in hand still finishes
        self.step += 1

    def pause(self):
        self.events.append(f"pause {self.step}")
        return "paused"

    def finish(self):
        self.events.append(f"finish {self.step}")
        return "finished"


def test_the_loop_finishes_pauses_at_stop_at_and_stops_after_the_step_on_ctrl_c():
    before = signal.getsignal(signal.SIGINT)  # the default, or SIG_IGN under nohup
    done = _Toy(5)
    assert training.run(done, False) == "finished" and done.events == ["start False", "finish 5"]
    part = _Toy(5)
    assert training.run(part, None, stop_at=3) == "paused" and part.events[-1] == "pause 3"
    # Resumed at 3 with stop_at 3: nothing more runs.
    again = _Toy(5)
    again.step = 3
    assert training.run(again, None, stop_at=3) == "paused" and again.step == 3
    # stop_at at or past the total: the budget decides.
    assert training.run(_Toy(5), None, stop_at=5) == "finished"
    cut = _Toy(5, interrupt_at=1)
    with pytest.raises(KeyboardInterrupt):
        training.run(cut, None)
    assert cut.step == 2 and cut.events[-1] == "pause 2"
    assert signal.getsignal(signal.SIGINT) is before  # handler restored


def test_the_state_file_round_trips_and_refuses_other_or_damaged_states(tmp_path):
    torch = pytest.importorskip("torch")
    state = training.StateFile(tmp_path / "w.pt")
    assert state.path == tmp_path / "w.state" and state.load(lambda i: True) is None
    state.save({"weights": torch.arange(3)}, {"identity": {"seed": 1}, "step": 7})
    saved, meta = state.load(lambda identity: identity == {"seed": 1})
    assert torch.equal(saved["weights"], torch.arange(3)) and meta["step"] == 7
    assert not list(tmp_path.glob("*.tmp"))
    with pytest.raises(GridbenchError, match="with other settings is there; rerun with --restart"):
        state.load(lambda identity: identity == {"seed": 2})
    state.path.write_bytes(b"not a state")
    with pytest.raises(GridbenchError, match=r"damaged training state \(.*--restart") as info:
        state.load(lambda identity: True)
    assert "\n" not in str(info.value) and str(state.path) in str(info.value)
    state.remove()
    assert not state.path.exists()


def test_curves_are_written_with_their_fields_in_order(tmp_path):
    path = training.write_curves(
        tmp_path / "sub" / "w.csv", ["step", "loss", "eval"], [{"step": 1, "loss": 0.5},
                                                               {"step": 2, "eval": ""}]
    )  # fmt: skip
    assert path.read_text() == "step,loss,eval\n1,0.5,\n2,,\n"


# -- the train command hands the spec over, in a sweep too ---------------------------------------

TRAINER = """
import json, os
from pathlib import Path


class Recorder:
    def threads(self, settings=None):
        return 1

    def train(self, spec, *, seed=0, steps=None, settings=None, out=None, restart=False,
              progress=None):
        record = {"name": spec.name, "ref": spec.ref, "digest": spec.distribution_digest,
                  "hash": spec.suite_hash(), "maps": spec.maps, "type": type(spec).__name__}
        Path(os.environ["RECORD_OUT"], f"{seed}.json").write_text(json.dumps(record))
        return f"recorded seed {seed}"


RECORDER = Recorder()
"""


def test_train_hands_the_spec_to_the_trainer_and_a_sweep_finds_maps_dirs(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    (site / "recorderplug.py").write_text(textwrap.dedent(TRAINER))
    info = site / "recorderplug-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: recorderplug\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[gridbench.trainers]\nrecorder = recorderplug:RECORDER\n"
    )
    env = cli_env(site)
    env["RECORD_OUT"] = str(tmp_path)
    env.pop("GRIDBENCH_MAPS", None)
    maps = tmp_path / "maps"
    maps.mkdir()
    (maps / "one.map").write_text("type octile\nheight 2\nwidth 3\nmap\n...\n.@.\n")
    suite = write_suite(
        tmp_path / "files.yaml",
        "name: files\ncount: 4\nmap: {source: movingai, files: [one.map]}\n",
    )
    expected = spec_for(load_suite(suite, [maps]))
    # One training, then a sweep in worker processes: each finds the map in --maps-dir.
    for seeds in (["--seed", "0"], ["--seeds", "1,2", "--jobs", "2"]):
        proc = run_cli(
            "train", "recorder", "--suite", str(suite), "--maps-dir", str(maps), *seeds, env=env
        )
        assert proc.returncode == 0, proc.stderr + proc.stdout
    for seed in (0, 1, 2):
        record = json.loads((tmp_path / f"{seed}.json").read_text())
        assert record == {
            "name": "files",
            "ref": str(suite),
            "digest": expected.distribution_digest,
            "hash": expected.suite_hash(),
            "maps": "movingai",
            "type": "TrainingSpec",
        }
