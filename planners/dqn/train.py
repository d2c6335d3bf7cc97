"""Training: Algorithms 1 (DQN) and 2 (PN-DQN) of the paper, for all four models.

Read top to bottom: ``q_loss`` (eq. 14) and ``e_loss`` (eq. 11), then ``train``, whose loop is
Algorithm 2 with each policy change behind its switch of the config (``depth``, ``breadth``,
``truncation``); with all three off it is Algorithm 1.

One pass of the loop is one *vector step*: each of the ``num_envs`` environments moves once.

1. Actions. During pre-training every action is random. Afterwards: epsilon-greedy, the greedy
   action being argmax q (argmax q*e with ``depth``, eq. 13); environments inside the parallel
   structure (``breadth``) follow the greedy-random policy instead.
2. Store ex_t = (s_t, a_t, r_t, s_{t+1}) (cell-resolution states). A step-limit transition is
   terminal (y = r, Algorithm 1), bootstrapped, or not stored (``truncation="drop"``, policy
   change 3).
3. Breadth: environments inside the structure add their two wandering experiences again;
   greedy A B A B wandering starts the structure.
4. Learning. Pre-training trains E (``depth``) on replay samples; afterwards ``gradient_steps``
   gradient steps of Q, and the target network copies Q every ``target_every`` of them.
5. terminal_w: the structure ends where the updated weights choose another action at a
   wandering state, or where the episode ended. Finished episodes restart on a fresh scenario.

Seeding happens in one place (``_generators``): the environments, the exploration and the
replay sampling each get their own ``numpy.random.Generator`` spawned from the run's seed and a
fixed training key, so the training scenarios never coincide with the suite's evaluation
streams. Interrupting (Ctrl-C, SIGTERM) saves the full training state at the end of the current
vector step; the same command resumes exactly where it stopped.
"""

from __future__ import annotations

import csv
import json
import signal
import sys
import threading
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from gridbench.errors import GridbenchError
from planners.dqn import checkpoint
from planners.dqn.batch_env import BatchEnv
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
TRAIN_KEY = 0x7D9

#: Settings that may change between an interrupted run and its resumption.
RESUMABLE_CHANGES = {
    "total_steps",
    "eval_every",
    "eval_count",
    "select",
    "log_every",
    "save_every",
    "threads",
}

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
    "validation_success",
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
    target_bn: str = "running",
    precision: str = "float32",
) -> torch.Tensor:
    """eq. 14: y = r if terminal else r + gamma max_a q_t(s', a); loss = mean (q(s, a) - y)^2.
    ``target_bn="batch"`` normalises q_t with the s' batch's statistics; ``precision`` is the
    networks' arithmetic (``DQNConfig``); the loss itself is float32."""
    s = q_input(batch.grids, batch.agents, batch.goals, observation)
    actions = torch.from_numpy(batch.actions.astype(np.int64))[:, None]
    with autocast(precision):
        q_sa = q_net(s).float().gather(1, actions)[:, 0]
    with torch.no_grad():
        s_next = q_input(batch.grids, batch.next_agents, batch.goals, observation)
        set_mode(target_net, target_bn == "batch")
        with autocast(precision):
            best_next = target_net(s_next).float().max(dim=1).values
        set_mode(target_net, False)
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


def learning_rate(cfg: DQNConfig, step: int, pre: int, total: int) -> float:
    """The Q network's learning rate at environment step ``step`` (``DQNConfig.lr_decay``)."""
    if cfg.lr_decay == "none":
        return cfg.lr
    return cfg.lr * max(0.0, (total - step) / max(1, total - pre))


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
    names = ("env", "explore", "replay")
    seqs = np.random.SeedSequence(seed, spawn_key=(TRAIN_KEY,)).spawn(len(names))
    return {n: np.random.default_rng(s) for n, s in zip(names, seqs, strict=True)}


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


def _versions() -> dict[str, str]:
    from gridbench.runner import provenance

    return provenance()["versions"]


def scenario_arrays(suite: Any, seed: int, count: int) -> tuple[np.ndarray, ...]:
    """(grids, starts as flat cells, goals, BFS optima) of ``count`` scenarios of ``suite``'s
    distribution drawn with ``seed`` (the suite's own seed gives its held-out scenarios)."""
    from gridbench.scenarios import generate_scenarios

    scen = generate_scenarios(
        suite.generator,
        suite.params,
        suite.height,
        suite.width,
        count,
        seed,
        min_distance=suite.min_distance,
        max_distance=suite.max_distance,
    )
    w = suite.width
    grids = np.stack([s.grid for s in scen])
    starts = np.array([s.start[0] * w + s.start[1] for s in scen])
    goals = np.array([s.goal[0] * w + s.goal[1] for s in scen])
    optimal = np.array([s.optimal for s in scen])
    return grids, starts, goals, optimal


def _eval_scenarios(suite: Any, count: int):
    """The first ``count`` held-out scenarios of the suite (periodic evaluation)."""
    return scenario_arrays(suite, suite.seed, min(count, suite.count))


#: Validation scenarios (``select=best``) are drawn with the suite's seed plus this; the
#: report's second evaluation set uses + 1 000.
VALIDATION_SEED_OFFSET = 2_000


def _validation_scenarios(suite: Any, count: int):
    """``count`` scenarios of the suite's distribution that neither of its evaluation sets
    holds (``select=best`` chooses the kept weights on them)."""
    return scenario_arrays(suite, suite.seed + VALIDATION_SEED_OFFSET, count)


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


class _StopFlag:
    """Ctrl-C / SIGTERM during training: finish the vector step, save, then stop."""

    def __init__(self) -> None:
        self.requested = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _StopFlag:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.requested = True

    def __exit__(self, *exc: Any) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)


def train(
    config: DQNConfig,
    suite: Any,
    observation: str = "grid",
    seed: int = 0,
    device: str = "cpu",
    out: str | Path | None = None,
    restart: bool = False,
    progress: bool | None = None,
    stop_at: int | None = None,
) -> TrainResult:
    """Train ``config``'s model on ``suite``'s distribution; write checkpoint, curves, state.

    ``out`` defaults to ``checkpoint.default_path`` (where ``gridbench run`` looks). A training
    state next to it from the same settings is resumed unless ``restart``. ``stop_at`` stops
    (as an interruption does) once that many environment steps are done.
    """
    from tqdm import tqdm

    from gridbench.env import check_observation
    from gridbench.scenario_source import DistributionSource

    cfg = config
    check_observation(observation)
    if device != "cpu" and not device.startswith("cuda"):
        raise GridbenchError(f"--device must be cpu or cuda[:N], got {device!r}")
    if device != "cpu":
        raise GridbenchError("training runs on the CPU in this version; use --device cpu")
    height, width = suite.height, suite.width
    source = DistributionSource.from_suite(suite)
    max_steps = source.max_steps
    distribution = suite.distribution()
    pre, total = cfg.budgets(height, width)
    path = Path(out) if out else checkpoint.default_path(cfg.model, observation, distribution, seed)
    state_file = checkpoint.state_path(path)
    torch.set_num_threads(max(1, cfg.threads))

    # -- networks, optimisers, replay, environments --------------------------------------------
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        q_net = q_network(cfg.network, observation, height, width)
        target_net = q_network(cfg.network, observation, height, width)
        e_net = ENetwork() if cfg.depth else None
    target_net.load_state_dict(q_net.state_dict())
    target_net.eval()
    opt = torch.optim.Adam(q_net.parameters(), lr=cfg.lr)
    e_opt = torch.optim.Adam(e_net.parameters(), lr=cfg.e_lr) if e_net is not None else None
    buffer = ReplayBuffer(cfg.buffer_size, height, width)
    rngs = _generators(seed)
    env = BatchEnv(source, cfg.num_envs, rngs["env"], max_steps)
    tracker = WanderTracker(cfg.num_envs)
    tracker.start(np.ones(cfg.num_envs, bool), env.agents)
    structure = ParallelStructure(cfg.num_envs)
    empty = {
        "agents": np.zeros(cfg.num_envs, np.int64),
        "actions": np.zeros(cfg.num_envs, np.int64),
        "rewards": np.zeros(cfg.num_envs, np.float32),
        "next_agents": np.zeros(cfg.num_envs, np.int64),
        "terminals": np.zeros(cfg.num_envs, bool),
    }
    previous = {k: v.copy() for k, v in empty.items()}
    step, grad_steps, wall_before, rows = 0, 0, 0.0, []
    comparable = {k: v for k, v in as_dict(cfg).items() if k not in RESUMABLE_CHANGES}
    identity = {
        "config": comparable,
        "observation": observation,
        "seed": seed,
        "distribution": checkpoint.distribution_hash(distribution),
    }

    # select=best: the best validation score so far (step, success, accuracy) and its weights.
    best: dict[str, Any] = {}
    resumed_from = 0
    if state_file.is_file() and not restart:
        saved = torch.load(state_file, map_location="cpu", weights_only=True)
        meta = json.loads(saved["meta"])
        if _with_new_defaults(meta["identity"], cfg) != json.loads(json.dumps(identity)):
            raise GridbenchError(
                f"{state_file}: a training state with other settings is there; rerun with "
                f"--restart to start over, or --out to train elsewhere"
            )
        q_net.load_state_dict(saved["q"])
        target_net.load_state_dict(saved["target"])
        opt.load_state_dict(saved["opt"])
        if e_net is not None:
            e_net.load_state_dict(saved["e"])
            e_opt.load_state_dict(saved["e_opt"])
        buffer.restore(_to_numpy(saved["buffer"]))
        env.restore(_to_numpy(saved["env"]))
        tracker.history, tracker.length, tracker.greedy = (
            saved["tracker"][k].numpy().copy() for k in ("history", "length", "greedy")
        )
        structure.restore(_to_numpy(saved["structure"]))
        previous = {k: v.numpy().copy() for k, v in saved["previous"].items()}
        for name, gen in rngs.items():
            gen.bit_generator.state = meta["rngs"][name]
        step, grad_steps, wall_before, rows = (
            meta["step"],
            meta["grad_steps"],
            meta["wall_s"],
            meta["rows"],
        )
        resumed_from = step
        if "best" in meta and cfg.select == "best":
            best.update(meta["best"], q=saved["best_q"], e=saved.get("best_e"))

    def save_state() -> None:
        meta = {
            "identity": identity,
            "step": step,
            "grad_steps": grad_steps,
            "wall_s": wall_before + time.perf_counter() - t_start,
            "rows": rows,
            "rngs": {n: g.bit_generator.state for n, g in rngs.items()},
            "counters": {k: v for k, v in vars(counters).items() if k != "since_s"},
        }
        if best:
            meta["best"] = {k: best[k] for k in ("step", "success", "accuracy")}
        blob = {
            "meta": json.dumps(meta, default=int),
            "q": q_net.state_dict(),
            "target": target_net.state_dict(),
            "opt": opt.state_dict(),
            "buffer": _to_torch(buffer.state()),
            "env": _to_torch(env.state()),
            "tracker": _to_torch(
                {"history": tracker.history, "length": tracker.length, "greedy": tracker.greedy}
            ),
            "structure": _to_torch(structure.state()),
            "previous": _to_torch(previous),
        }
        if e_net is not None:
            blob.update(e=e_net.state_dict(), e_opt=e_opt.state_dict())
        if best:
            blob["best_q"] = best["q"]
            if best["e"] is not None:
                blob["best_e"] = best["e"]
        state_file.parent.mkdir(parents=True, exist_ok=True)
        tmp = state_file.with_name(state_file.name + ".tmp")
        torch.save(blob, tmp)
        tmp.replace(state_file)

    def write_curves() -> Path:
        curves = checkpoint.curves_path(path)
        curves.parent.mkdir(parents=True, exist_ok=True)
        with open(curves, "w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=CURVE_FIELDS)
            writer.writeheader()
            writer.writerows(rows)
        return curves

    eval_set = _eval_scenarios(suite, cfg.eval_count)
    validation = _validation_scenarios(suite, cfg.eval_count) if cfg.select == "best" else None

    def score_for_selection() -> dict[str, float] | None:
        """select=best: score the current weights on the validation scenarios, keep a copy if
        they are the best so far."""
        if validation is None:
            return None
        scored = evaluate(q_net, e_net, observation, validation, max_steps)
        if not best or scored["success"] >= best["success"]:
            best.update(
                step=step,
                success=scored["success"],
                accuracy=scored["accuracy"],
                q=_copy_state(q_net),
                e=_copy_state(e_net),
            )
        return scored

    # The target network copies Q (parameters and batch-norm buffers) in place: the same values
    # load_state_dict would give, without rebuilding a state dict every few gradient steps.
    target_tensors = list(target_net.state_dict().values())
    q_tensors = list(q_net.state_dict().values())
    counters = _Counters(since_step=step)
    if resumed_from:
        for key, value in meta["counters"].items():
            setattr(counters, key, value)
    k = cfg.num_envs
    last_eval: dict[str, float] = {}
    t_start = time.perf_counter()
    bar = tqdm(
        total=total,
        initial=min(step, total),
        unit="step",
        desc=cfg.model,
        disable=(not progress) if progress is not None else None,
        file=sys.stderr,
        dynamic_ncols=True,
        smoothing=0.05,
    )

    def log_row(
        eval_metrics: dict[str, float] | None, validated: dict[str, float] | None = None
    ) -> None:
        now = time.perf_counter()
        c = counters
        row = {
            "step": step,
            "phase": "pre-train" if step <= pre else "train",
            "epsilon": round(
                epsilon(step, pre, cfg.decline_steps, cfg.epsilon_start, cfg.epsilon_end), 5
            ),
            "loss": c.loss / c.loss_n if c.loss_n else "",
            "e_loss": c.e_loss / c.e_loss_n if c.e_loss_n else "",
            "episodes": c.episodes,
            "success": c.successes / c.episodes if c.episodes else "",
            "accuracy": c.accuracy / c.successes if c.successes else "",
            "structures": structure.started,
            "eval_success": eval_metrics["success"] if eval_metrics else "",
            "eval_accuracy": eval_metrics["accuracy"] if eval_metrics else "",
            "validation_success": validated["success"] if validated else "",
            "wall_s": round(wall_before + now - t_start, 2),
            "steps_per_s": round((step - c.since_step) / max(now - c.since_s, 1e-9), 1),
            "updates": c.updates,
        }
        rows.append(row)
        short = {"succ": row["success"], "acc": row["accuracy"], "loss": row["loss"]}
        bar.set_postfix(
            {key: f"{v:.3g}" if isinstance(v, float) else "-" for key, v in short.items()}
            | ({"eval": f"{eval_metrics['success']:.3f}"} if eval_metrics else {}),
            refresh=False,
        )
        counters.__init__(since_step=step)

    interrupted = False
    with _StopFlag() as stop:
        while step < total:
            eps = epsilon(step, pre, cfg.decline_steps, cfg.epsilon_start, cfg.epsilon_end)
            explore_rng = rngs["explore"]
            random_actions = explore_rng.integers(4, size=k)
            learning = step >= pre
            # 1. actions
            if not learning:
                actions = random_actions
                was_greedy = np.zeros(k, dtype=bool)
            else:
                set_mode(q_net, False)
                with torch.no_grad():
                    with autocast(cfg.precision):
                        q = q_net(q_input(env.grids, env.agents, env.goals, observation)).float()
                    e = None
                    if e_net is not None:
                        set_mode(e_net, False)
                        e = e_net(e_input(env.grids, env.agents, env.goals))
                explore = explore_rng.random(k) < eps
                actions = np.where(explore, random_actions, greedy(q, e))
                was_greedy = ~explore
                if cfg.breadth and structure.active.any():
                    gr = towards_goal(
                        env.agents, env.goals, width, cfg.greedy_random_p, explore_rng
                    )
                    actions = np.where(structure.active, gr, actions)
                    was_greedy &= ~structure.active
            grids_now = env.grids.copy()
            res = env.step(actions)

            # 2. store ex_t; step-limit transitions per the truncation switch
            keep, terminals = stored_transitions(res.terminated, res.truncated, cfg.truncation)
            buffer.add(
                grids_now[keep],
                res.agents[keep],
                actions[keep],
                res.rewards[keep],
                res.next_agents[keep],
                env.goals[keep],
                terminals[keep],
            )

            # 3. breadth: wandering experiences again; greedy A B A B starts the structure
            current = {
                "agents": res.agents,
                "actions": actions,
                "rewards": res.rewards,
                "next_agents": res.next_agents,
                "terminals": terminals,
            }
            if cfg.breadth:
                inside = np.flatnonzero(structure.active)
                if inside.size:
                    buffer.add(
                        np.repeat(grids_now[inside], 2, axis=0),
                        structure.agents[inside].ravel(),
                        structure.actions[inside].ravel(),
                        structure.rewards[inside].ravel(),
                        structure.next_agents[inside].ravel(),
                        np.repeat(env.goals[inside], 2),
                        structure.terminals[inside].ravel(),
                    )
                wandering = tracker.push(res.next_agents, was_greedy)
                structure.start(wandering & ~res.done & ~structure.active, previous, current)
                previous = {name: np.array(v, copy=True) for name, v in current.items()}

            # 4. learning
            if learning:
                set_mode(q_net, True)
                for group in opt.param_groups:
                    group["lr"] = learning_rate(cfg, step, pre, total)
                for _ in range(cfg.gradient_steps):
                    loss = q_loss(
                        q_net,
                        target_net,
                        buffer.sample(cfg.batch_size, rngs["replay"]),
                        cfg.gamma,
                        observation,
                        cfg.target_bn,
                        cfg.precision,
                    )
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    if cfg.max_grad_norm is not None:
                        torch.nn.utils.clip_grad_norm_(q_net.parameters(), cfg.max_grad_norm)
                    opt.step()
                    grad_steps += 1
                    counters.loss += float(loss.detach())
                    counters.loss_n += 1
                    counters.updates += 1
                    if grad_steps % cfg.target_every == 0:
                        torch._foreach_copy_(target_tensors, q_tensors)
            elif e_net is not None and len(buffer) > cfg.batch_size:
                set_mode(e_net, True)
                for _ in range(cfg.gradient_steps):
                    loss = e_loss(e_net, buffer.sample(cfg.batch_size, rngs["replay"]))
                    e_opt.zero_grad(set_to_none=True)
                    loss.backward()
                    e_opt.step()
                    counters.e_loss += float(loss.detach())
                    counters.e_loss_n += 1
                    counters.updates += 1

            # 5. terminal_w, and episodes that ended
            if cfg.breadth and structure.active.any():
                inside = np.flatnonzero(structure.active)
                set_mode(q_net, False)
                with torch.no_grad():
                    g2 = np.repeat(env.grids[inside], 2, axis=0)
                    a2 = structure.agents[inside].ravel()
                    goal2 = np.repeat(env.goals[inside], 2)
                    with autocast(cfg.precision):
                        q2 = q_net(q_input(g2, a2, goal2, observation)).float()
                    e2 = e_net(e_input(g2, a2, goal2)) if e_net is not None else None
                now = np.zeros((k, 2), dtype=np.int64)
                now[inside] = greedy(q2, e2).reshape(-1, 2)
                structure.active &= ~structure_ends(
                    structure.active, now, structure.actions, res.done
                )
            done = res.done
            if done.any():
                counters.episodes += int(done.sum())
                hit = done & res.reached
                counters.successes += int(hit.sum())
                counters.accuracy += float((env.optimal[hit] / env.steps[hit]).sum())
                structure.active &= ~done
                env.reset(done)
                tracker.start(done, env.agents)
            step_before = step
            step += k
            bar.update(min(step, total) - min(step_before, total))

            def crossed(every: int, now: int = step, before: int = step_before) -> bool:
                return every > 0 and now // every > before // every

            if crossed(cfg.eval_every) and learning:
                last_eval = evaluate(q_net, e_net, observation, eval_set, max_steps)
                log_row(last_eval, score_for_selection())
                write_curves()  # so a long run can be watched
            elif crossed(cfg.log_every):
                log_row(None)
            if crossed(cfg.save_every) and step < total:
                save_state()
            if stop.requested or (stop_at is not None and step >= stop_at and step < total):
                interrupted = True
                break

    final: dict[str, Any] = {}
    if not interrupted:
        if counters.episodes or counters.loss_n:
            log_row(None)
        last_eval = evaluate(q_net, e_net, observation, eval_set, max_steps)
        rows[-1]["eval_success"], rows[-1]["eval_accuracy"] = (
            last_eval["success"],
            last_eval["accuracy"],
        )
        validated = score_for_selection()
        if validated is not None:
            rows[-1]["validation_success"] = validated["success"]
        final = _final_metrics(rows, last_eval, total, k)
    bar.close()
    save_state()
    curves = write_curves()
    wall = wall_before + time.perf_counter() - t_start
    if interrupted:
        if stop.requested:
            raise KeyboardInterrupt
        return TrainResult(path, step, {}, True, resumed_from, curves)
    meta = {
        "model": cfg.model,
        "config": as_dict(cfg),
        "observation": observation,
        "height": height,
        "width": width,
        "max_steps": max_steps,
        "distribution": distribution,
        "distribution_hash": checkpoint.distribution_hash(distribution),
        "suite": {"name": suite.name, "path": str(suite.path), "hash": suite.hash},
        "steps": step,
        "gradient_steps": grad_steps,
        "pre_train_steps": pre,
        "seed": seed,
        "wall_s": round(wall, 1),
        "versions": _versions(),
        "metrics": final,
    }
    tensors = {"q": q_net.state_dict()}
    if e_net is not None:
        tensors["e"] = e_net.state_dict()
    if best:
        tensors = {"q": best["q"]} | ({"e": best["e"]} if best["e"] is not None else {})
        meta["selected"] = {
            "step": best["step"],
            "validation_success": best["success"],
            "validation_accuracy": best["accuracy"],
            "validation_seed": suite.seed + VALIDATION_SEED_OFFSET,
            "validation_scenarios": len(validation[0]),
            "note": "the weights are those of this step, the best on the validation scenarios",
        }
    checkpoint.save(path, tensors, meta)
    return TrainResult(path, step, final, False, resumed_from, curves)


def _copy_state(net: torch.nn.Module | None) -> dict[str, torch.Tensor] | None:
    """A detached copy of ``net``'s state dict (None without a network)."""
    if net is None:
        return None
    return {name: t.detach().clone() for name, t in net.state_dict().items()}


def _with_new_defaults(saved: dict[str, Any], cfg: DQNConfig) -> dict[str, Any]:
    """A saved identity whose config predates a setting gets that setting's default, so that
    states saved before it existed still resume when it is left at its default."""
    defaults = {f.name: f.default for f in fields(cfg)}
    config = dict(saved["config"])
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
