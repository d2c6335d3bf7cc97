"""Settings of the four models, one dataclass each (PAPER.md, Table 2 and "Models compared").

``DQNConfig`` holds every setting with the paper's values as defaults; the other three change
only the Q network and the three policy switches, so P-DQN = DQN + all three switches and every
ablation is one field away (``gridbench train dqn --set depth=true``). The suite and the CLI
fill these same dataclasses (``config_from``).

Speed settings (``num_envs``, ``batch_size``, ``gradient_steps``) default to the paper-exact
loop: one environment, one gradient step of 32 samples per environment step.
``FAST`` is the default of ``gridbench train`` (``--set paper=true`` gives the paper-exact
loop): 32 environments stepped together and one gradient step of 128 samples per vector step,
i.e. 4 replayed samples per environment step instead of the paper's 32, Adam at lr 2.5e-4 and
the gradient clipped to norm 10. Why these values (measured speed and what they do to learning)
is in the Lv et al. 2019 study's findings, research/lv2019/README.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any

from gridbench.errors import GridbenchError

#: The paper's step budgets: (pre_train_step, exploration steps) per map size (§IV).
PAPER_BUDGETS: dict[tuple[int, int], tuple[int, int]] = {
    (5, 5): (50_000, 1_450_000),
    (8, 8): (150_000, 1_850_000),
}

#: What a step-limit transition becomes: ``terminal`` (Algorithm 1: y = r), ``bootstrap``
#: (gymnasium's truncation: stored with terminated = False, y = r + gamma max q) or ``drop``
#: (policy change 3: not stored at all).
TRUNCATION = ("terminal", "bootstrap", "drop")

#: Arithmetic of the Q network's passes while training (``DQNConfig.precision``).
PRECISION = ("float32", "bfloat16")

#: The faster, documented default of ``gridbench train`` (see the module docstring).
FAST: dict[str, Any] = {
    "num_envs": 32,
    "batch_size": 128,
    "gradient_steps": 1,
    "lr": 2.5e-4,
    "max_grad_norm": 10.0,
}


#: The most torch threads a training or a planner may ask for: far more than any machine's
#: cores, far fewer than the 100 000 that make torch's thread pool crash the process.
MAX_THREADS = 1024
#: Steps, counts and sizes at most (beyond them a setting is a typo, or costs more memory or
#: time than any machine has: the replay buffer holds ``buffer_size`` observations).
MAX_STEPS = 10**12

#: The range of every integer setting (inclusive); ``pre_train_steps`` and ``total_steps`` may
#: also be None (the paper's budgets).
INT_RANGES: dict[str, tuple[int, int]] = {
    "buffer_size": (1, 100_000_000),
    "batch_size": (1, 1_000_000),
    "target_every": (1, MAX_STEPS),
    "num_envs": (1, 65_536),
    "gradient_steps": (1, 10_000),
    "pre_train_steps": (0, MAX_STEPS),
    "total_steps": (0, MAX_STEPS),
    "decline_steps": (0, MAX_STEPS),
    "eval_every": (0, MAX_STEPS),
    "eval_count": (0, 10_000_000),
    "log_every": (0, MAX_STEPS),
    "save_every": (0, MAX_STEPS),
    "threads": (1, MAX_THREADS),
}


def check_threads(value: object, key: str = "threads") -> None:
    """ValueError unless ``value`` is an integer in 1..``MAX_THREADS`` (torch threads)."""
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_THREADS:
        raise ValueError(
            f"config key {key!r} must be an integer in 1..{MAX_THREADS}, got {value!r}"[:300]
        )


@dataclass
class DQNConfig:
    """DQN (Algorithm 1): plain Q network, epsilon-greedy on argmax q, no policy changes."""

    model: str = "dqn"
    """Name of the model (checkpoint file names and the planner registry use it)."""
    network: str = "plain"
    """Q network: ``plain`` (Nature-DQN-like convolutions) or ``dense`` (Table 1)."""
    depth: bool = False
    """Policy change 1: train E in pre-training, exploit with argmax q(s, a) e(s, a) (eq. 13)."""
    breadth: bool = False
    """Policy change 2: wandering detection and the parallel greedy-random structure (Fig. 4)."""
    truncation: str = "terminal"
    """Policy change 3 is ``drop``; see ``TRUNCATION``."""

    gamma: float = 0.9
    """Discount factor (Table 2)."""
    buffer_size: int = 150_000
    """Replay capacity N (Table 2)."""
    batch_size: int = 32
    """Mini-batch (Table 2)."""
    target_every: int = 5
    """Copy the Q network to the target network every C gradient steps (Table 2)."""
    pre_train_steps: int | None = None
    """Random steps that fill replay (and train E) before Q learns; None: 50 000 on 5x5,
    150 000 on 8x8 and other sizes (Table 2, §IV)."""
    decline_steps: int = 30_000
    """Steps after pre-training over which epsilon falls from 1 to 0.01 (Table 2)."""
    epsilon_start: float = 1.0
    epsilon_end: float = 0.01
    total_steps: int | None = None
    """Environment steps in all, pre-training included; None: the paper's 1.5 M (5x5) or 2.0 M
    (8x8 and other sizes)."""
    lr: float = 1e-4
    """Adam learning rate (choice)."""
    e_lr: float = 1e-3
    """Adam learning rate of E (choice)."""
    max_grad_norm: float | None = None
    """Clip the Q network's gradient to this norm before each Adam step (None: no clipping, as
    in the paper)."""
    precision: str = "float32"
    """Arithmetic of the Q network's forward and backward passes while training: ``float32``,
    or ``bfloat16`` (CPU autocast: convolutions and linear layers in bfloat16, weights, Adam and
    the TD loss in float32; faster on CPUs with bfloat16 units). Choice for speed; the trained
    weights are float32 either way, and planning and evaluation always run in float32."""
    greedy_random_p: float = 0.3
    """Greedy-random policy of the parallel structure: the probability of a random action
    (choice; otherwise the move towards the goal, ignoring obstacles)."""

    num_envs: int = 1
    """Environments stepped together (speed; 1 is paper-exact)."""
    gradient_steps: int = 1
    """Gradient steps per vector step (after pre-training)."""

    eval_every: int = 50_000
    """Evaluate greedily on held-out scenarios every this many environment steps."""
    eval_count: int = 500
    """Held-out scenarios per evaluation (the first ones of the suite)."""
    log_every: int = 2_000
    """Write a row of training curves every this many environment steps."""
    save_every: int = 100_000
    """Save the resumable training state every this many environment steps."""
    threads: int = 2
    """torch threads while training (both cores)."""

    def __post_init__(self) -> None:
        if self.network not in ("plain", "dense"):
            raise GridbenchError(f"network must be 'plain' or 'dense', got {self.network!r}")
        if self.precision not in PRECISION:
            raise GridbenchError(
                f"precision must be one of {', '.join(PRECISION)}, got {self.precision!r}"
            )
        if self.truncation not in TRUNCATION:
            raise GridbenchError(
                f"truncation must be one of {', '.join(TRUNCATION)}, got {self.truncation!r}"
            )
        for name, (low, high) in INT_RANGES.items():
            value = getattr(self, name)
            if value is None and name in ("pre_train_steps", "total_steps"):
                continue
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise GridbenchError(
                    f"{name} must be an integer in {low}..{high}, got {value!r}"[:300]
                )
        for f in fields(self):
            # nan or inf in a float setting (--set lr=nan) would train on silently: refuse it.
            value = getattr(self, f.name)  # (an int is always finite)
            if "float" in str(f.type) and isinstance(value, float) and not math.isfinite(value):
                raise GridbenchError(f"{f.name} must be a finite number, got {value!r}")

    def budgets(self, height: int, width: int) -> tuple[int, int]:
        """(pre_train_steps, total_steps) for maps of this size."""
        pre, explore = PAPER_BUDGETS.get((height, width), PAPER_BUDGETS[(8, 8)])
        pre = pre if self.pre_train_steps is None else self.pre_train_steps
        total = pre + explore if self.total_steps is None else self.total_steps
        return pre, total


@dataclass
class PDQNConfig(DQNConfig):
    """P-DQN: DQN's plain network with all three policy changes."""

    model: str = "p-dqn"
    depth: bool = True
    breadth: bool = True
    truncation: str = "drop"


@dataclass
class NDQNConfig(DQNConfig):
    """N-DQN: the dense Q network of Table 1, no policy changes."""

    model: str = "n-dqn"
    network: str = "dense"


@dataclass
class PNDQNConfig(DQNConfig):
    """PN-DQN: the dense Q network and all three policy changes (the paper's model)."""

    model: str = "pn-dqn"
    network: str = "dense"
    depth: bool = True
    breadth: bool = True
    truncation: str = "drop"


MODELS: dict[str, type[DQNConfig]] = {
    "dqn": DQNConfig,
    "p-dqn": PDQNConfig,
    "n-dqn": NDQNConfig,
    "pn-dqn": PNDQNConfig,
}


def parse_value(value: str, kind: Any) -> Any:
    """``value`` (a string from the command line) as the type named by ``kind`` (a field type
    annotation, e.g. ``"int | None"``, ``"bool"``); ValueError when it is not one."""
    text = value.strip()
    kind = str(kind)
    if text.lower() in ("none", "null") and "None" in kind:
        return None
    if kind == "bool":
        if text.lower() in ("1", "true", "yes", "on"):
            return True
        if text.lower() in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"not a boolean: {value!r}")
    if "int" in kind:
        return int(text.replace("_", ""))
    if "float" in kind:
        number = float(text)
        if not math.isfinite(number):
            raise ValueError(f"not a finite number: {value!r}")
        return number
    return text


def config_from(model: str, overrides: dict[str, Any] | None = None) -> DQNConfig:
    """The config of ``model`` with ``overrides`` (values or strings from the command line)."""
    if model not in MODELS:
        import difflib

        close = difflib.get_close_matches(model, MODELS, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise GridbenchError(f"unknown model {model!r}{hint}; known: {', '.join(MODELS)}")
    cls = MODELS[model]
    known = {f.name: f for f in fields(cls)}
    values: dict[str, Any] = {}
    for key, value in (overrides or {}).items():
        if key not in known or key == "model":
            raise GridbenchError(
                f"unknown {model} setting {key!r}; known: "
                + ", ".join(k for k in known if k != "model")
            )
        if isinstance(value, str):
            try:
                value = parse_value(value, known[key].type)
            except ValueError as exc:
                raise GridbenchError(f"{model} setting {key}: {exc}") from None
        values[key] = value
    return cls(**values)


def as_dict(config: DQNConfig) -> dict[str, Any]:
    return dataclasses.asdict(config)


def from_dict(data: dict[str, Any]) -> DQNConfig:
    """Rebuild a config saved with ``as_dict`` (checkpoints)."""
    data = dict(data)
    cls = MODELS[data.pop("model")]
    known = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in data.items() if k in known})


__all__ = [
    "DQNConfig",
    "PDQNConfig",
    "NDQNConfig",
    "PNDQNConfig",
    "MODELS",
    "FAST",
    "PAPER_BUDGETS",
    "TRUNCATION",
    "PRECISION",
    "MAX_THREADS",
    "INT_RANGES",
    "check_threads",
    "config_from",
    "as_dict",
    "from_dict",
]
