"""DQNConfig: every setting of a DQN run, each field citing the paper's Table 1
or saying that it is not in it (``mjnav train`` turns each into a flag)."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
from dataclasses import dataclass

from mjnav.errors import MjnavError
from mjnav.sim.tiers import TIERS


MAX_UTD_RATIO = 64
"""Most gradient updates per collected frame a run may ask for."""
COLLECTORS = ("async", "sync")
"""Collection modes: see ``DQNConfig.collector``."""


@dataclass
class DQNConfig:
    """Hyperparameters of the DQN run. Numbers from the paper cite its Table 1."""

    tier: str = "medium"
    """Training tier (not in Table 1; the paper reports its medium setting, Sec. 3 and Table 2)."""
    episodes: int = 2000
    """Training episodes (paper Table 1: 2000)."""
    max_steps: int = 500
    """Maximum steps per episode (paper Table 1: 500)."""
    lr: float = 1e-3
    """Adam learning rate (paper Table 1: 0.001, optimizer Adam)."""
    gamma: float = 0.95
    """Discount factor (paper Table 1: 0.95)."""
    batch_size: int = 64
    """Mini-batch size of each update (paper Table 1: 64)."""
    buffer_size: int = 50_000
    """Replay buffer capacity in transitions (paper Table 1: 50,000)."""
    hidden: tuple[int, ...] = (128, 64, 32)
    """Hidden layer sizes of the Q-network MLP (paper Table 1: 128-64-32)."""
    eps_init: float = 1.0
    """Initial exploration rate (paper Table 1: 1.0)."""
    eps_end: float = 0.05
    """Minimum exploration rate (paper Table 1: 0.05)."""
    eps_decay: float = 0.995
    """Epsilon is multiplied by this after every episode (paper Table 1: 0.995)."""
    target_update_interval: int = 500
    """Updates between hard target-network copies (not in Table 1; issue 4 fixes 500)."""
    utd_ratio: float = 1.0
    """Gradient updates per collected frame (not in Table 1; 1 = one update per step, standard DQN)."""
    learning_starts: int = 1000
    """Transitions collected before the first update (not in Table 1; mjnav choice)."""
    num_envs: int = 8
    """Worlds stepped per collector call (not in Table 1; mjnav choice for speed)."""
    frames_per_batch: int = 32
    """Frames per collector batch, a multiple of num_envs (not in Table 1; mjnav choice)."""
    seed: int = 0
    """Seed of torch and of the training worlds' random states (not in Table 1)."""
    checkpoint_every: int = 50
    """Episodes between checkpoints of the full training state (not in Table 1)."""
    eval_every: int = 100
    """Episodes between greedy validation runs (not in Table 1; issue 4 default 100)."""
    eval_episodes: int = 5
    """Validation episodes per tier, on validation world seeds (not in Table 1)."""
    eval_tiers: tuple[str, ...] = ("low", "medium", "high")
    """Tiers evaluated during training (not in Table 1)."""
    logger: str = "csv"
    """TorchRL logger: csv or tensorboard (not in Table 1)."""
    collector: str = "async"
    """async: a TorchRL AsyncCollector steps the worlds in its own process while the learner trains;
    sync: collect, then learn, in one process, bit-reproducible for a seed (not in Table 1; speed only)."""
    compile: bool = True
    """torch.compile the DQN loss (same maths, about 30 s of compiling on the first update; not in Table 1)."""

    def validate(self) -> "DQNConfig":
        """Raise MjnavError on values training cannot use; returns ``self``."""
        positive = ("episodes", "max_steps", "batch_size", "buffer_size", "target_update_interval",
                    "num_envs", "frames_per_batch", "checkpoint_every", "eval_every")
        for name in positive:
            if getattr(self, name) <= 0:
                raise MjnavError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("eval_episodes", "learning_starts"):
            if getattr(self, name) < 0:
                raise MjnavError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("lr", "gamma", "eps_init", "eps_end", "eps_decay", "utd_ratio"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise MjnavError(f"{name} must be a finite number, got {value!r}")
        if self.utd_ratio > MAX_UTD_RATIO:
            raise MjnavError(f"utd_ratio must be at most {MAX_UTD_RATIO} updates per frame, got {self.utd_ratio}")
        if not (self.lr > 0 and 0 < self.gamma <= 1 and 0 < self.eps_decay <= 1 and self.utd_ratio >= 0):
            raise MjnavError("need lr > 0, 0 < gamma <= 1, 0 < eps_decay <= 1, utd_ratio >= 0")
        if not 0 <= self.eps_end <= self.eps_init <= 1:
            raise MjnavError("need 0 <= eps_end <= eps_init <= 1")
        if self.frames_per_batch % self.num_envs:
            raise MjnavError(f"frames_per_batch ({self.frames_per_batch}) must be a multiple of "
                             f"num_envs ({self.num_envs})")
        if not self.hidden or any(h <= 0 for h in self.hidden):
            raise MjnavError(f"hidden must be positive layer sizes, got {self.hidden}")
        for tier in (self.tier, *self.eval_tiers):
            if tier not in TIERS:
                raise MjnavError(f"unknown tier {tier!r}; valid tiers: {', '.join(TIERS)}")
        if self.collector not in COLLECTORS:
            raise MjnavError(f"collector must be one of {', '.join(COLLECTORS)}, got {self.collector!r}")
        if not isinstance(self.compile, bool):
            raise MjnavError(f"compile must be true or false, got {self.compile!r}")
        if self.logger not in ("csv", "tensorboard"):
            raise MjnavError(f"logger must be csv or tensorboard, got {self.logger!r}")
        return self

    def to_dict(self) -> dict:
        """Plain-JSON form (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> "DQNConfig":
        """Inverse of :meth:`to_dict`; unknown keys raise MjnavError."""
        names = {f.name: f for f in dataclasses.fields(cls)}
        unknown = set(data) - set(names)
        if unknown:
            raise MjnavError(f"unknown DQN config fields: {', '.join(sorted(unknown))}")
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        return cls(**values)


def config_field_docs() -> dict[str, str]:
    """Field name -> its one-line docstring, for ``--help``."""
    tree = ast.parse(inspect.getsource(DQNConfig))
    docs, body = {}, tree.body[0].body
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            docs[node.target.id] = nxt.value.value.strip()
    return docs


def epsilon_after(episodes: int, cfg: DQNConfig) -> float:
    """Exploration rate after ``episodes`` finished episodes (paper Table 1 schedule)."""
    return max(cfg.eps_end, cfg.eps_init * cfg.eps_decay ** episodes)
