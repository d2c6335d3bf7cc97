"""Training: Algorithms 1 (DQN) and 2 (PN-DQN) of the paper, for all four models.

Read top to bottom: ``q_loss`` (eq. 14) and ``e_loss`` (eq. 11), then ``train``, whose loop is
Algorithm 2 with each policy change behind its switch of the config (``depth``, ``breadth``,
``truncation``); with all three off it is Algorithm 1. ``train`` is a few named steps of a
``_Training`` (setup, then per vector step ``collect``, ``learn``, ``end_episodes``,
``evaluate_and_save``, and ``finish``), described here in the order they run.

What it trains for is an ``api.TrainingSpec``: the episodes draw their scenarios from its
``sampler`` (the suite's map distribution), and the held-out evaluation is on the suite's own
first scenarios. The loop, its resumable state, curves, Ctrl-C and progress bar are the
skeleton every trainer shares (``gridbench.training``).

One pass of the loop is one *vector step*: each of the ``num_envs`` environments moves once
(``gridbench.rl.mdp.Episodes``: the MDP step that ``gridbench.rl.env`` wraps, on
cell-resolution states, reset apart from the step so that the final state can be looked at
first).

1. Actions (``collect``). During pre-training every action is random. Afterwards:
   epsilon-greedy, the greedy action being argmax q (argmax q*e with ``depth``, eq. 13);
   environments inside the parallel structure (``breadth``) follow the greedy-random policy.
2. Store ex_t = (s_t, a_t, r_t, s_{t+1}) (cell-resolution states). A step-limit transition is
   terminal (y = r, Algorithm 1), bootstrapped, or not stored (``truncation="drop"``, policy
   change 3).
3. Breadth: environments inside the structure add their two wandering experiences again;
   greedy A B A B wandering starts the structure.
4. Learning (``learn``). Pre-training trains E (``depth``) on replay samples; afterwards
   ``gradient_steps`` gradient steps of Q, and the target network copies Q every
   ``target_every`` of them.
5. terminal_w (``end_episodes``): the structure ends where the updated weights choose another
   action at a wandering state, or where the episode ended. Finished episodes restart on a fresh
   scenario.

Seeding happens in one place (``_generators``): the environments, the exploration and the
replay sampling each get their own ``numpy.random.Generator`` spawned from the run's seed and
the training key (``gridbench.training.generators``), so the training scenarios never come
from the suite's evaluation streams. Interrupting (Ctrl-C, SIGTERM) saves the full training
state at the end of the current vector step; the same command resumes exactly where it
stopped. A checkpoint already at the target path from the same settings and budget is not
trained again.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from gridbench import training
from gridbench.api import ScenarioArrays, TrainingSpec
from gridbench.errors import GridbenchError
from gridbench.rl.mdp import Episodes, Transition
from gridbench.rl.observations import check_observation
from planners.dqn import checkpoint
from planners.dqn.config import DQNConfig, as_dict
from planners.dqn.networks import ENetwork, e_input, q_input, q_network
from planners.dqn.policy import (
    ParallelStructure,
    WanderTracker,
    epsilon,
    greedy,
    greedy_rollout,
    structure_ends,
    towards_goal,
)
from planners.dqn.replay import Batch, ReplayBuffer

#: Spawn key of the training streams (the suite's evaluation scenarios use spawn_key=(i,)).
TRAIN_KEY = training.TRAIN_KEY

#: Settings that may change between an interrupted run and its resumption.
RESUMABLE_CHANGES = {
    "total_steps",
    "eval_every",
    "eval_count",
    "log_every",
    "save_every",
    "threads",
}

#: Settings that earlier versions had, at the value that behaves as this version does: a state
#: or checkpoint saved with them still resumes (or counts as trained); any other value does not.
REMOVED_SETTINGS = {"target_bn": "running", "lr_decay": "none", "select": "last"}

CURVE_FIELDS = [
    "step",
    "phase",
    "epsilon",
    "loss",
    "e_loss",
    "episodes",
    "success",
    "accuracy",
    "structures",
    "eval_success",
    "eval_accuracy",
    "wall_s",
    "steps_per_s",
    "updates",
]


def e_target(rewards: torch.Tensor) -> torch.Tensor:
    """What E learns to predict for the action taken: 1 + |r| (eq. 11, 12)."""
    return 1.0 + rewards.abs()


def e_loss(e_net: torch.nn.Module, batch: Batch) -> torch.Tensor:
    """eq. 11: mean of ((1 + |r|) - e(s, a))^2 over the mini-batch."""
    actions = torch.from_numpy(batch.actions.astype(np.int64))[:, None]
    e_sa = e_net(e_input(batch.grids, batch.agents, batch.goals)).gather(1, actions)[:, 0]
    return F.mse_loss(e_sa, e_target(torch.from_numpy(batch.rewards)))


def q_loss(
    q_net: torch.nn.Module,
    target_net: torch.nn.Module,
    batch: Batch,
    gamma: float,
    observation: str,
    precision: str = "float32",
) -> torch.Tensor:
    """eq. 14: y = r if terminal else r + gamma max_a q_t(s', a); loss = mean (q(s, a) - y)^2.
    The target network is in evaluation mode (its batch norm layers use their running
    statistics); ``precision`` is the networks' arithmetic (``DQNConfig``); the loss itself is
    float32."""
    s = q_input(batch.grids, batch.agents, batch.goals, observation)
    actions = torch.from_numpy(batch.actions.astype(np.int64))[:, None]
    with autocast(precision):
        q_sa = q_net(s).float().gather(1, actions)[:, 0]
    with torch.no_grad():
        s_next = q_input(batch.grids, batch.next_agents, batch.goals, observation)
        with autocast(precision):
            best_next = target_net(s_next).float().max(dim=1).values
        not_terminal = torch.from_numpy((~batch.terminals).astype(np.float32))
        y = torch.from_numpy(batch.rewards) + gamma * not_terminal * best_next
    return F.mse_loss(q_sa, y)


def autocast(precision: str) -> torch.autocast:
    """The context of the Q network's passes while training (``DQNConfig.precision``)."""
    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bfloat16")


def set_mode(net: torch.nn.Module | None, training: bool) -> None:
    """``net.train(training)``, skipped when already so: the call walks every submodule, which
    cost ~6% of a training step when made a few times per step."""
    if net is not None and net.training != training:
        net.train(training)


def stored_transitions(
    terminated: np.ndarray, truncated: np.ndarray, truncation: str
) -> tuple[np.ndarray, np.ndarray]:
    """(which transitions to store, their terminal flags). A step-limit transition (truncated,
    not terminated) is terminal under ``terminal`` (Algorithm 1), bootstrapped under
    ``bootstrap``, and not stored at all under ``drop`` (policy change 3)."""
    limit_only = truncated & ~terminated
    terminals = terminated | limit_only if truncation == "terminal" else terminated.copy()
    keep = ~limit_only if truncation == "drop" else np.ones_like(terminated)
    return keep, terminals


@dataclass
class TrainResult:
    """What ``train`` did."""

    path: Path
    steps: int
    metrics: dict[str, Any]
    interrupted: bool = False
    resumed_from: int = 0
    curves: Path | None = None
    already: bool = False
    """The checkpoint at ``path`` was already trained with these settings; nothing ran."""


@dataclass
class _Counters:
    """Sums since the last row of the training curves."""

    loss: float = 0.0
    loss_n: int = 0
    e_loss: float = 0.0
    e_loss_n: int = 0
    episodes: int = 0
    successes: int = 0
    accuracy: float = 0.0
    updates: int = 0
    since_s: float = field(default_factory=time.perf_counter)
    since_step: int = 0


def _generators(seed: int) -> dict[str, np.random.Generator]:
    return training.generators(seed, ("env", "explore", "replay"))


def _to_torch(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.array(obj, copy=True))
    if isinstance(obj, dict):
        return {k: _to_torch(v) for k, v in obj.items()}
    return obj


def _to_numpy(obj: Any) -> Any:
    if isinstance(obj, torch.Tensor):
        return obj.numpy()
    if isinstance(obj, dict):
        return {k: _to_numpy(v) for k, v in obj.items()}
    return obj


def scenario_arrays(spec: TrainingSpec, seed: int, count: int) -> ScenarioArrays:
    """(grids, starts as flat cells, goals, BFS optima) of ``count`` scenarios of ``spec``'s
    distribution drawn with ``seed`` (the suite's own seed gives its held-out scenarios).
    A ``Suite`` is taken for ``spec`` too."""
    return spec.training_sampler().scenarios(count, seed)


def _eval_scenarios(spec: TrainingSpec, count: int) -> ScenarioArrays:
    """The first ``count`` held-out scenarios of the suite (periodic evaluation)."""
    return spec.evaluation_scenarios(count)


def evaluate(q_net, e_net, observation, scenarios, max_steps) -> dict[str, float]:
    """Greedy success rate and accuracy (optimum / steps over successes) on scenarios."""
    grids, starts, goals, optimal = scenarios
    q_net.eval()
    if e_net is not None:
        e_net.eval()
    reached, crashed, steps, _ = greedy_rollout(
        q_net, e_net, observation, grids, starts, goals, max_steps
    )
    success = float(reached.mean())
    accuracy = float((optimal[reached] / steps[reached]).mean()) if reached.any() else 0.0
    return {"success": success, "accuracy": accuracy, "crash": float(crashed.mean())}


def train(
    config: DQNConfig,
    spec: TrainingSpec,
    observation: str = "grid",
    seed: int = 0,
    device: str = "cpu",
    out: str | Path | None = None,
    restart: bool = False,
    progress: bool | None = None,
    stop_at: int | None = None,
) -> TrainResult:
    """Train ``config``'s model on the distribution of ``spec``'s suite (a ``TrainingSpec``; a
    ``Suite`` is taken too); write checkpoint, curves, state.

    ``out`` defaults to ``checkpoint.default_path`` (where ``gridbench run`` looks). Unless
    ``restart``: a checkpoint there from the same settings and budget is kept as it is
    (``TrainResult.already``), and a training state next to it from the same settings is
    resumed. ``stop_at`` stops (as an interruption does) once that many environment steps are
    done.
    """
    run = _Training(config, spec, observation, seed, device, out)
    run.check_target()
    if not restart:
        done = run.finished_checkpoint()
        if done is not None:
            return done
        run.resume()
    return training.run(run, progress, stop_at)


class _Training:
    """The state of one training and its named steps (see ``train`` and the module docstring):
    a ``gridbench.training.Loop`` whose ``advance`` is one vector step.

    Setup (``__init__``) builds the networks, optimisers, replay memory and environments from the
    config and seed; ``resume`` reloads a saved training state over them."""

    def __init__(
        self,
        cfg: DQNConfig,
        spec: TrainingSpec,
        observation: str,
        seed: int,
        device: str,
        out: str | Path | None,
    ) -> None:
        check_observation(observation)
        if device != "cpu" and not device.startswith("cuda"):
            raise GridbenchError(f"device must be cpu or cuda[:N], got {device!r}")
        if device != "cpu":
            raise GridbenchError("training runs on the CPU in this version; use device=cpu")
        self.cfg, self.spec, self.observation, self.seed = cfg, spec, observation, seed
        source = spec.training_sampler()
        self.height, self.width = source.height, source.width
        self.max_steps = source.max_steps
        self.distribution = dict(spec.distribution)
        self.pre, self.total = cfg.budgets(self.height, self.width)
        self.path = (
            Path(out)
            if out
            else checkpoint.default_path(cfg.model, observation, self.distribution, seed)
        )
        self.state = training.StateFile(self.path)
        self.state_file = self.state.path
        torch.set_num_threads(max(1, cfg.threads))

        # Networks, optimisers, replay, environments.
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.q_net = q_network(cfg.network, observation, self.height, self.width)
            self.target_net = q_network(cfg.network, observation, self.height, self.width)
            self.e_net = ENetwork() if cfg.depth else None
        self.target_net.load_state_dict(self.q_net.state_dict())
        self.target_net.eval()
        self.opt = torch.optim.Adam(self.q_net.parameters(), lr=cfg.lr)
        self.e_opt = (
            torch.optim.Adam(self.e_net.parameters(), lr=cfg.e_lr)
            if self.e_net is not None
            else None
        )
        self.buffer = ReplayBuffer(cfg.buffer_size, self.height, self.width)
        self.rngs = _generators(seed)
        self.k = k = cfg.num_envs
        self.env = Episodes(source, k, self.rngs["env"], max_steps=self.max_steps)
        self.env.reset()
        self.tracker = WanderTracker(k)
        self.tracker.start(np.ones(k, bool), self.env.agents)
        self.structure = ParallelStructure(k)
        #: ex_{t-1} of every environment (breadth: the first of two wandering experiences).
        self.previous = {
            "agents": np.zeros(k, np.int64),
            "actions": np.zeros(k, np.int64),
            "rewards": np.zeros(k, np.float32),
            "next_agents": np.zeros(k, np.int64),
            "terminals": np.zeros(k, bool),
        }
        self.step, self.grad_steps, self.wall_before = 0, 0, 0.0
        self.rows: list[dict[str, Any]] = []
        self.resumed_from = 0
        self.identity = {
            "config": {k: v for k, v in as_dict(cfg).items() if k not in RESUMABLE_CHANGES},
            "observation": observation,
            "seed": seed,
            "distribution": spec.distribution_digest,
        }
        self.eval_set = spec.evaluation_scenarios(cfg.eval_count)
        self.last_eval: dict[str, float] = {}
        # The target network copies Q (parameters and batch-norm buffers) in place: the same
        # values load_state_dict would give, without rebuilding a state dict every few steps.
        self.target_tensors = list(self.target_net.state_dict().values())
        self.q_tensors = list(self.q_net.state_dict().values())
        self.counters = _Counters()
        self.t_start = time.perf_counter()
        self.bar: Any = None

    # -- setup: an earlier run of the same settings ---------------------------------------------

    def check_target(self) -> None:
        """Refuse (``GridbenchError``) a file at the target path that is not a checkpoint of
        these models, before any training: a results database or a file of the user's given as
        ``--out`` is never replaced."""
        if not self.path.exists():
            return
        try:
            checkpoint.load(self.path)
        except GridbenchError:
            raise GridbenchError(
                f"{self.path}: exists and is not a gridbench DQN checkpoint, so it is not "
                "replaced: remove it, or choose another --out"
            ) from None

    def finished_checkpoint(self) -> TrainResult | None:
        """The checkpoint at the target path if it was trained with these settings to this
        budget (the loop would end at the step it records), else None."""
        if not self.path.is_file():
            return None
        try:
            _, meta = checkpoint.load(self.path)
            saved = {
                "config": {k: v for k, v in meta["config"].items() if k not in RESUMABLE_CHANGES},
                "observation": meta["observation"],
                "seed": meta["seed"],
                "distribution": meta["distribution_hash"],
            }
            steps = int(meta["steps"])
        except (GridbenchError, KeyError, TypeError, ValueError):
            return None  # not one of ours, or damaged: train (and overwrite it)
        final_step = -(-self.total // self.k) * self.k
        if steps != final_step or not self._same_identity(saved):
            return None
        curves = checkpoint.curves_path(self.path)
        return TrainResult(
            self.path,
            steps,
            dict(meta.get("metrics") or {}),
            curves=curves if curves.is_file() else None,
            already=True,
        )

    def _same_identity(self, saved: dict[str, Any]) -> bool:
        """Whether a saved identity is this run's, after ``_with_new_defaults``."""
        return _with_new_defaults(saved, self.cfg) == json.loads(json.dumps(self.identity))

    def resume(self) -> None:
        """Load the saved training state next to the checkpoint, if there is one; one that is
        damaged (or not a training state) is a ``GridbenchError`` that says to ``--restart``."""
        loaded = self.state.load(self._same_identity)
        if loaded is None:
            return
        try:
            self._restore(*loaded)
        except Exception as exc:  # parts missing or of the wrong shape
            raise self.state.damaged(exc) from None

    def _restore(self, saved: dict[str, Any], meta: dict[str, Any]) -> None:
        """Every part of the training from a loaded state (``resume``)."""
        self.q_net.load_state_dict(saved["q"])
        self.target_net.load_state_dict(saved["target"])
        self.opt.load_state_dict(saved["opt"])
        if self.e_net is not None:
            self.e_net.load_state_dict(saved["e"])
            self.e_opt.load_state_dict(saved["e_opt"])
        self.buffer.restore(_to_numpy(saved["buffer"]))
        self.env.restore(_to_numpy(saved["env"]))
        tracker = self.tracker
        tracker.history, tracker.length, tracker.greedy = (
            saved["tracker"][k].numpy().copy() for k in ("history", "length", "greedy")
        )
        self.structure.restore(_to_numpy(saved["structure"]))
        self.previous = {k: v.numpy().copy() for k, v in saved["previous"].items()}
        for name, gen in self.rngs.items():
            gen.bit_generator.state = meta["rngs"][name]
        self.step, self.grad_steps = meta["step"], meta["grad_steps"]
        self.wall_before = meta["wall_s"]
        # Rows saved by an earlier version may have columns since removed.
        self.rows = [{k: v for k, v in row.items() if k in CURVE_FIELDS} for row in meta["rows"]]
        self.resumed_from = self.step
        self.counters = _Counters(**meta["counters"])

    def start(self, progress: bool | None) -> None:
        """Start timing (wall_s, steps/s) and the progress bar."""
        self.t_start = time.perf_counter()
        self.counters.since_s = self.t_start
        self.bar = training.progress_bar(
            self.total,
            min(self.step, self.total),
            "step",
            self.cfg.model,
            progress,
            smoothing=0.05,
        )

    # -- one vector step --------------------------------------------------------------------------

    def advance(self) -> None:
        """One vector step: ``collect``, ``learn``, ``end_episodes``, count it, then
        ``evaluate_and_save``."""
        learning = self.step >= self.pre
        transition = self.collect(learning)
        self.learn(learning)
        self.end_episodes(transition)
        step_before = self.step
        self.count_step()
        self.evaluate_and_save(step_before, learning)

    def collect(self, learning: bool) -> Transition:
        """Steps 1-3: choose the actions, move every environment, store ex_t (and, with
        breadth, the wandering experiences; greedy wandering starts the structure)."""
        cfg, env, k, structure = self.cfg, self.env, self.k, self.structure
        eps = epsilon(self.step, self.pre, cfg.decline_steps, cfg.epsilon_start, cfg.epsilon_end)
        explore_rng = self.rngs["explore"]
        random_actions = explore_rng.integers(4, size=k)
        # 1. actions
        if not learning:
            actions = random_actions
            was_greedy = np.zeros(k, dtype=bool)
        else:
            set_mode(self.q_net, False)
            with torch.no_grad():
                with autocast(cfg.precision):
                    q_in = q_input(env.grids, env.agents, env.goals, self.observation)
                    q = self.q_net(q_in).float()
                e = None
                if self.e_net is not None:
                    set_mode(self.e_net, False)
                    e = self.e_net(e_input(env.grids, env.agents, env.goals))
            explore = explore_rng.random(k) < eps
            actions = np.where(explore, random_actions, greedy(q, e))
            was_greedy = ~explore
            if cfg.breadth and structure.active.any():
                gr = towards_goal(
                    env.agents, env.goals, self.width, cfg.greedy_random_p, explore_rng
                )
                actions = np.where(structure.active, gr, actions)
                was_greedy &= ~structure.active
        grids_now = env.grids.copy()
        res = env.step(actions)
        rewards = res.rewards.astype(np.float32)

        # 2. store ex_t; step-limit transitions per the truncation switch
        keep, terminals = stored_transitions(res.terminated, res.truncated, cfg.truncation)
        self.buffer.add(
            grids_now[keep],
            res.agents[keep],
            actions[keep],
            rewards[keep],
            res.next_agents[keep],
            env.goals[keep],
            terminals[keep],
        )

        # 3. breadth: wandering experiences again; greedy A B A B starts the structure
        if cfg.breadth:
            current = {
                "agents": res.agents,
                "actions": actions,
                "rewards": rewards,
                "next_agents": res.next_agents,
                "terminals": terminals,
            }
            inside = np.flatnonzero(structure.active)
            if inside.size:
                self.buffer.add(
                    np.repeat(grids_now[inside], 2, axis=0),
                    structure.agents[inside].ravel(),
                    structure.actions[inside].ravel(),
                    structure.rewards[inside].ravel(),
                    structure.next_agents[inside].ravel(),
                    np.repeat(env.goals[inside], 2),
                    structure.terminals[inside].ravel(),
                )
            wandering = self.tracker.push(res.next_agents, was_greedy)
            structure.start(wandering & ~res.done & ~structure.active, self.previous, current)
            self.previous = {name: np.array(v, copy=True) for name, v in current.items()}
        return res

    def learn(self, learning: bool) -> None:
        """Step 4: gradient steps of Q (after pre-training) or of E (during it, with depth)."""
        cfg, counters = self.cfg, self.counters
        if learning:
            set_mode(self.q_net, True)
            for _ in range(cfg.gradient_steps):
                loss = q_loss(
                    self.q_net,
                    self.target_net,
                    self.buffer.sample(cfg.batch_size, self.rngs["replay"]),
                    cfg.gamma,
                    self.observation,
                    cfg.precision,
                )
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.max_grad_norm is not None:
                    torch.nn.utils.clip_grad_norm_(self.q_net.parameters(), cfg.max_grad_norm)
                self.opt.step()
                self.grad_steps += 1
                counters.loss += float(loss.detach())
                counters.loss_n += 1
                counters.updates += 1
                if self.grad_steps % cfg.target_every == 0:
                    torch._foreach_copy_(self.target_tensors, self.q_tensors)
        elif self.e_net is not None and len(self.buffer) > cfg.batch_size:
            set_mode(self.e_net, True)
            for _ in range(cfg.gradient_steps):
                loss = e_loss(self.e_net, self.buffer.sample(cfg.batch_size, self.rngs["replay"]))
                self.e_opt.zero_grad(set_to_none=True)
                loss.backward()
                self.e_opt.step()
                counters.e_loss += float(loss.detach())
                counters.e_loss_n += 1
                counters.updates += 1

    def end_episodes(self, res: Transition) -> None:
        """Step 5: terminal_w judged by the updated weights at both wandering states; finished
        episodes are counted and restart on fresh scenarios."""
        cfg, env, structure = self.cfg, self.env, self.structure
        if cfg.breadth and structure.active.any():
            inside = np.flatnonzero(structure.active)
            set_mode(self.q_net, False)
            with torch.no_grad():
                g2 = np.repeat(env.grids[inside], 2, axis=0)
                a2 = structure.agents[inside].ravel()
                goal2 = np.repeat(env.goals[inside], 2)
                with autocast(cfg.precision):
                    q2 = self.q_net(q_input(g2, a2, goal2, self.observation)).float()
                e2 = self.e_net(e_input(g2, a2, goal2)) if self.e_net is not None else None
            now = np.zeros((self.k, 2), dtype=np.int64)
            now[inside] = greedy(q2, e2).reshape(-1, 2)
            structure.active &= ~structure_ends(structure.active, now, structure.actions, res.done)
        done = res.done
        if done.any():
            counters = self.counters
            counters.episodes += int(done.sum())
            hit = done & res.reached
            counters.successes += int(hit.sum())
            counters.accuracy += float((env.optimal[hit] / env.steps[hit]).sum())
            structure.active &= ~done
            env.reset(done)
            self.tracker.start(done, env.agents)

    def count_step(self) -> None:
        """Count the vector step: every environment moved once."""
        before = self.step
        self.step += self.k
        self.bar.update(min(self.step, self.total) - min(before, self.total))

    def evaluate_and_save(self, step_before: int, learning: bool) -> None:
        """Every ``eval_every`` steps (once learning): a greedy evaluation on held-out scenarios
        and a row of curves; every ``log_every`` a row; every ``save_every`` the state."""
        cfg, step = self.cfg, self.step

        def crossed(every: int) -> bool:
            return every > 0 and step // every > step_before // every

        if crossed(cfg.eval_every) and learning:
            self.last_eval = self.evaluate()
            self.log_row(self.last_eval)
            self.write_curves()  # so a long run can be watched
        elif crossed(cfg.log_every):
            self.log_row(None)
        if crossed(cfg.save_every) and step < self.total:
            self.save_state()

    # -- evaluation, curves, saving -------------------------------------------------------------

    def evaluate(self) -> dict[str, float]:
        return evaluate(self.q_net, self.e_net, self.observation, self.eval_set, self.max_steps)

    def log_row(self, eval_metrics: dict[str, float] | None) -> None:
        """A row of the training curves from the counters since the last one."""
        cfg, c, step = self.cfg, self.counters, self.step
        now = time.perf_counter()
        row = {
            "step": step,
            "phase": "pre-train" if step <= self.pre else "train",
            "epsilon": round(
                epsilon(step, self.pre, cfg.decline_steps, cfg.epsilon_start, cfg.epsilon_end), 5
            ),
            "loss": c.loss / c.loss_n if c.loss_n else "",
            "e_loss": c.e_loss / c.e_loss_n if c.e_loss_n else "",
            "episodes": c.episodes,
            "success": c.successes / c.episodes if c.episodes else "",
            "accuracy": c.accuracy / c.successes if c.successes else "",
            "structures": self.structure.started,
            "eval_success": eval_metrics["success"] if eval_metrics else "",
            "eval_accuracy": eval_metrics["accuracy"] if eval_metrics else "",
            "wall_s": round(self.wall_before + now - self.t_start, 2),
            "steps_per_s": round((step - c.since_step) / max(now - c.since_s, 1e-9), 1),
            "updates": c.updates,
        }
        self.rows.append(row)
        short = {"succ": row["success"], "acc": row["accuracy"], "loss": row["loss"]}
        self.bar.set_postfix(
            {key: f"{v:.3g}" if isinstance(v, float) else "-" for key, v in short.items()}
            | ({"eval": f"{eval_metrics['success']:.3f}"} if eval_metrics else {}),
            refresh=False,
        )
        self.counters = _Counters(since_step=step)

    def write_curves(self) -> Path:
        return training.write_curves(checkpoint.curves_path(self.path), CURVE_FIELDS, self.rows)

    def save_state(self) -> None:
        """The resumable training state, next to the checkpoint (written atomically)."""
        meta = {
            "identity": self.identity,
            "step": self.step,
            "grad_steps": self.grad_steps,
            "wall_s": self.wall_before + time.perf_counter() - self.t_start,
            "rows": self.rows,
            "rngs": {n: g.bit_generator.state for n, g in self.rngs.items()},
            "counters": {k: v for k, v in vars(self.counters).items() if k != "since_s"},
        }
        tracker = self.tracker
        blob = {
            "q": self.q_net.state_dict(),
            "target": self.target_net.state_dict(),
            "opt": self.opt.state_dict(),
            "buffer": _to_torch(self.buffer.state()),
            "env": _to_torch(self.env.state()),
            "tracker": _to_torch(
                {"history": tracker.history, "length": tracker.length, "greedy": tracker.greedy}
            ),
            "structure": _to_torch(self.structure.state()),
            "previous": _to_torch(self.previous),
        }
        if self.e_net is not None:
            blob.update(e=self.e_net.state_dict(), e_opt=self.e_opt.state_dict())
        self.state.save(blob, meta)

    # -- the end: an interruption or the checkpoint ----------------------------------------------

    def pause(self) -> TrainResult:
        """Stopped early: save the state and the curves so far, no checkpoint."""
        self.bar.close()
        self.save_state()
        curves = self.write_curves()
        return TrainResult(self.path, self.step, {}, True, self.resumed_from, curves)

    def finish(self) -> TrainResult:
        """The budget is spent: last row, final evaluation, state, curves and the checkpoint."""
        if self.counters.episodes or self.counters.loss_n:
            self.log_row(None)
        self.last_eval = self.evaluate()
        self.rows[-1]["eval_success"] = self.last_eval["success"]
        self.rows[-1]["eval_accuracy"] = self.last_eval["accuracy"]
        final = _final_metrics(self.rows, self.last_eval, self.total, self.k)
        self.bar.close()
        self.save_state()
        curves = self.write_curves()
        wall = self.wall_before + time.perf_counter() - self.t_start
        spec = self.spec
        meta = {
            "model": self.cfg.model,
            "config": as_dict(self.cfg),
            "observation": self.observation,
            "height": self.height,
            "width": self.width,
            "max_steps": self.max_steps,
            "distribution": self.distribution,
            "distribution_hash": spec.distribution_digest,
            "suite": {"name": spec.name, "path": spec.path, "hash": spec.suite_hash()},
            "steps": self.step,
            "gradient_steps": self.grad_steps,
            "pre_train_steps": self.pre,
            "seed": self.seed,
            "wall_s": round(wall, 1),
            "versions": training.versions(),
            "metrics": final,
        }
        tensors = {"q": self.q_net.state_dict()}
        if self.e_net is not None:
            tensors["e"] = self.e_net.state_dict()
        checkpoint.save(self.path, tensors, meta)
        return TrainResult(self.path, self.step, final, False, self.resumed_from, curves)


def _with_new_defaults(saved: dict[str, Any], cfg: DQNConfig) -> dict[str, Any]:
    """A saved identity in this version's terms: a setting it predates gets its default, and a
    removed one at the value that behaves as this version does (``REMOVED_SETTINGS``) is
    dropped, so that states saved before still resume when they agree with this version."""
    defaults = {f.name: f.default for f in fields(cfg)}
    config = {
        key: value
        for key, value in saved["config"].items()
        if not (key in REMOVED_SETTINGS and value == REMOVED_SETTINGS[key])
    }
    for key, value in defaults.items():
        if key not in config and key not in RESUMABLE_CHANGES:
            config[key] = value
    return {**saved, "config": config}


def _final_metrics(rows: list[dict], last_eval: dict[str, float], total: int, k: int) -> dict:
    """Training success, accuracy and loss over the last 50 000 steps (Table 3's window, or the
    last quarter of a shorter run), and the final held-out evaluation."""
    window = min(50_000, max(1, total // 4))
    recent = [r for r in rows if r["step"] > total - window]
    episodes = sum(r["episodes"] for r in recent)

    def weighted(key: str, weight: str) -> float | None:
        pairs = [(r[key], r[weight]) for r in recent if r[key] != "" and r[weight]]
        wsum = sum(w for _, w in pairs)
        return sum(v * w for v, w in pairs) / wsum if wsum else None

    for r in recent:
        r["_succ_n"] = (r["success"] * r["episodes"]) if r["success"] != "" else 0
    accuracy = weighted("accuracy", "_succ_n")
    for r in recent:
        r.pop("_succ_n")
    losses = [r["loss"] for r in recent if r["loss"] != ""]
    return {
        "train_window_steps": window,
        "train_success": weighted("success", "episodes"),
        "train_accuracy": accuracy,
        "train_loss": float(np.mean(losses)) if losses else None,
        "train_episodes": episodes,
        "eval_success": last_eval["success"],
        "eval_accuracy": last_eval["accuracy"],
        "eval_scenarios_crash": last_eval["crash"],
        "note": "eval_* are greedy rollouts on the first eval_count scenarios of the suite",
    }
