"""DQNConfig: every setting of a DQN run, each field citing the paper's Table 1
or saying that it is not in it (``mjnav train`` turns each into a flag).

Light to import: ``mjnav train --help`` builds its flags from this dataclass, so the
modules that need torch or the simulator (the network's input size, the observation
blocks, the shaping forms) are imported only inside the methods that check a config."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import os
from dataclasses import dataclass

from mjnav.errors import MjnavError
from mjnav.sim.tiers import LATEST_VERSION, TIER_IDS, TIERS, expand_tiers, resolve_tier, tier_names


MAX_UTD_RATIO = 64
"""Most gradient updates per collected frame a run may ask for."""
COLLECTORS = ("async", "ray", "sync")
"""Collection modes: see ``DQNConfig.collector``."""
LOSS_FUNCTIONS = ("l2", "smooth_l1")
"""``DQNConfig.loss_function`` values (TorchRL ``DQNLoss(loss_function=...)``)."""
TARGET_UPDATES = ("hard", "soft")
"""``DQNConfig.target_update`` values (TorchRL ``HardUpdate`` / ``SoftUpdate``)."""
MAX_FRAME_STACK = 16
"""Most states ``frame_stack`` may concatenate."""
MAX_N_STEPS = 32
"""Longest ``n_steps`` return."""
EPS_SCHEDULES = ("episode", "linear")
"""``DQNConfig.eps_schedule`` values."""
TRAIN_TIERS = (*TIERS, *TIER_IDS, "all", *(f"all-{v}" for v in ("v1", "v2")))
"""Training tiers: one tier (a name means its newest version), or ``all`` / ``all-v1``: a
mixture, world i of the batch on tier i mod 3."""


@dataclass
class DQNConfig:
    """Hyperparameters of the DQN run. Numbers from the paper cite its Table 1."""

    tier: str = "medium"
    """Training tier, or all: a mixture, world i of the batch on tier i mod 3 (not in Table 1; the paper
    reports its medium setting, Sec. 3 and Table 2)."""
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
    utd_ratio: float = 0.25
    """Gradient updates per collected frame (not in Table 1; 0.25 = one update every 4 steps, Mnih et al. 2015)."""
    double_dqn: bool = False
    """Double DQN: the online network picks the next action, the target network values it (not in Table 1)."""
    loss_function: str = "l2"
    """TD loss: l2 (squared error) or smooth_l1 (Huber) (not in Table 1; l2 is the plain DQN loss)."""
    grad_clip: float = 0.0
    """Clip the gradient's global L2 norm to this before each Adam step; 0 = no clipping (not in Table 1)."""
    n_steps: int = 1
    """Bootstrap after n rewards (TorchRL MultiStep); 1 = one-step TD target (not in Table 1)."""
    target_update: str = "hard"
    """Target network: hard (copy every target_update_interval updates) or soft (Polyak, tau) (not in Table 1)."""
    tau: float = 0.005
    """Polyak step of a soft target update per gradient update (not in Table 1; used when target_update=soft)."""
    prioritized: bool = False
    """Prioritised replay (TorchRL PrioritizedSampler, priority = squared TD error) (not in Table 1)."""
    per_alpha: float = 0.6
    """Prioritisation exponent of prioritised replay (not in Table 1; Schaul et al. 2016: 0.6)."""
    per_beta: float = 0.4
    """Importance-sampling exponent of prioritised replay (not in Table 1; Schaul et al. 2016: 0.4)."""
    reward_scale: float = 1.0
    """Rewards are multiplied by this before they enter the replay buffer (TorchRL RewardScaling; not in
    Table 1, whose rewards of +100 and -120 are used as they are)."""
    frame_stack: int = 1
    """The policy sees its last k 12-value states concatenated (TorchRL CatFrames); 1 = the paper's
    single state (not in Table 1)."""
    observations: tuple[str, ...] = ()
    """Optional observation blocks the network reads after the 12-value state, e.g. subgoal,scan_pooled,
    prev_action (mjnav.tasks.perception); empty: the paper's 12 values alone (not in Table 1)."""
    dueling: bool = False
    """Dueling Q-network head, Q = V + A - mean(A) (Wang et al. 2016; not in Table 1)."""
    eps_schedule: str = "episode"
    """episode: epsilon times eps_decay after every episode (paper Table 1); linear: from eps_init to
    eps_end over eps_frames collected frames (EGreedyModule's annealing; not in Table 1)."""
    eps_frames: int = 500_000
    """Frames of the linear epsilon schedule (eps_schedule=linear only; not in Table 1)."""
    shaping_scale: float = 0.0
    """Training-only potential-based shaping (Ng et al. 1999): gamma Phi(s') - Phi(s) with Phi = -this x the
    geodesic distance to the goal (m) over the static map, Phi = 0 at a terminal state; 0 = off (not in Table 1)."""
    shaping: str = "ng"
    """Form of the shaping: ng (gamma Phi(s') - Phi(s), Phi = 0 at a terminal state; policy-invariant) or
    progress (Phi(s') - Phi(s) at every step: the geodesic distance gained, Habitat's PointNav reward)
    (not in Table 1)."""
    progress_term: bool = True
    """Keep the task's +2 progress term in the training reward (false: it is taken out; training only;
    not in Table 1)."""
    near_obstacle_penalty: float = 0.0
    """Training-only reward added at every step whose nearest LiDAR sector reads under
    near_obstacle_distance (a negative number; 0 = off; not in Table 1)."""
    near_obstacle_distance: float = 0.5
    """Range (m) below which near_obstacle_penalty applies (not in Table 1)."""
    stuck_penalty: float = 0.0
    """Training-only reward added when an episode ends stuck (v2; a negative number; 0 = off; not in Table 1)."""
    stall_penalty: float = 0.0
    """Training-only reward added at every step once the robot has stayed stall_after control steps within
    the stuck check's disc, i.e. before the episode ends stuck (v2; a negative number; 0 = off; not in Table 1)."""
    stall_after: int = 30
    """Control steps within the stuck check's disc before stall_penalty applies (v2's stuck window is 100; a
    180-degree turn on the spot takes 26; not in Table 1)."""
    demo_episodes: int = 0
    """A* demonstration episodes collected before training into a second replay buffer (DQfD, Hester et al.
    2018); 0 = none (not in Table 1)."""
    demo_fraction: float = 0.25
    """Share of every mini-batch drawn from the demonstrations (demo_episodes > 0; not in Table 1)."""
    demo_pretrain_updates: int = 0
    """Updates on the demonstrations alone before the first collected frame (DQfD's pre-training;
    demo_episodes > 0; not in Table 1)."""
    margin: float = 0.8
    """DQfD large-margin loss: margin of a non-demonstrated action (Hester et al. 2018: 0.8; not in Table 1)."""
    margin_weight: float = 1.0
    """Weight of the large-margin loss on demonstration samples (Hester et al. 2018: 1.0; not in Table 1)."""
    curriculum: bool = False
    """Start on the easiest tier of the mixture and add the next (more movers, rougher terrain) each time
    greedy validation success on the tiers trained so far reaches curriculum_threshold (tier all only;
    not in Table 1)."""
    curriculum_threshold: float = 0.7
    """Mean validation success rate (0-1) over the stage's tiers that moves a curriculum on (not in Table 1)."""
    learning_starts: int = 1000
    """Transitions collected before the first update (not in Table 1; mjnav choice)."""
    num_envs: int = 8
    """Worlds stepped per collector call (not in Table 1; mjnav choice for speed)."""
    frames_per_batch: int = 128
    """Frames per collector batch, a multiple of num_envs: 16 steps of 8 worlds, so n-step windows fit
    (not in Table 1; mjnav choice)."""
    seed: int = 0
    """Seed of torch and of the training worlds' random states (not in Table 1)."""
    checkpoint_every: int = 50
    """Episodes between checkpoints of the full training state (not in Table 1)."""
    eval_every: int = 250
    """Episodes between greedy validation runs; best.pt keeps the best one (not in Table 1)."""
    eval_episodes: int = 50
    """Validation episodes per tier: the first N of the tier's validation set; 0: none (not in Table 1)."""
    eval_tiers: tuple[str, ...] = ()
    """Tiers evaluated during training; empty: every tier at the training tier's version (not in Table 1)."""
    logger: str = "csv"
    """TorchRL logger: csv or tensorboard (not in Table 1)."""
    collector: str = "async"
    """async: a TorchRL AsyncCollector steps the worlds in its own process while the learner trains;
    sync: collect, then learn, in one process, bit-reproducible for a seed; ray: the worlds split over
    several Ray actors (collectors) that collect in parallel (needs mjnav[ray]) (not in Table 1; speed only)."""
    collectors: int = 1
    """Ray actors that share the num_envs worlds, each on its own world seeds (collector=ray only; not in Table 1)."""
    compile: bool = True
    """torch.compile the DQN loss (same maths, about 30 s of compiling on the first update; not in Table 1)."""

    def validate(self) -> "DQNConfig":
        """Raise MjnavError on values training cannot use; returns ``self``."""
        from mjnav.tasks.perception import check_perception  # numpy, mujoco: not at --help time
        from mjnav.training.dqn.shaping import SHAPINGS  # torch, torchrl: not at --help time

        positive = ("episodes", "max_steps", "batch_size", "buffer_size", "target_update_interval",
                    "num_envs", "frames_per_batch", "checkpoint_every", "eval_every", "n_steps", "frame_stack",
                    "stall_after")
        for name in positive:
            if getattr(self, name) <= 0:
                raise MjnavError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("eval_episodes", "learning_starts"):
            if getattr(self, name) < 0:
                raise MjnavError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("lr", "gamma", "eps_init", "eps_end", "eps_decay", "utd_ratio", "grad_clip", "tau",
                     "per_alpha", "per_beta", "reward_scale"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise MjnavError(f"{name} must be a finite number, got {value!r}")
        if self.utd_ratio > MAX_UTD_RATIO:
            raise MjnavError(f"utd_ratio must be at most {MAX_UTD_RATIO} updates per frame, got {self.utd_ratio}")
        if not (self.lr > 0 and 0 < self.gamma <= 1 and 0 < self.eps_decay <= 1):
            raise MjnavError("need lr > 0, 0 < gamma <= 1, 0 < eps_decay <= 1")
        if not self.utd_ratio > 0:  # 0 would collect without ever learning
            raise MjnavError(f"utd_ratio must be > 0 gradient updates per frame, got {self.utd_ratio}")
        if self.batch_size > self.buffer_size:  # learning would wait for a batch the buffer never holds
            raise MjnavError(f"batch_size ({self.batch_size}) must be at most buffer_size ({self.buffer_size})")
        if not 0 <= self.eps_end <= self.eps_init <= 1:
            raise MjnavError("need 0 <= eps_end <= eps_init <= 1")
        if self.frames_per_batch % self.num_envs:
            raise MjnavError(f"frames_per_batch ({self.frames_per_batch}) must be a multiple of "
                             f"num_envs ({self.num_envs})")
        if not self.hidden or any(h <= 0 for h in self.hidden):
            raise MjnavError(f"hidden must be positive layer sizes, got {self.hidden}")
        if not (self.grad_clip >= 0 and 0 < self.tau <= 1 and self.per_alpha >= 0
                and 0 <= self.per_beta <= 1 and self.reward_scale > 0):
            raise MjnavError("need grad_clip >= 0, 0 < tau <= 1, per_alpha >= 0, 0 <= per_beta <= 1, "
                             "reward_scale > 0")
        if self.n_steps > MAX_N_STEPS or self.frame_stack > MAX_FRAME_STACK:
            raise MjnavError(f"need n_steps <= {MAX_N_STEPS} and frame_stack <= {MAX_FRAME_STACK}, "
                             f"got {self.n_steps} and {self.frame_stack}")
        for name, valid in (("loss_function", LOSS_FUNCTIONS), ("target_update", TARGET_UPDATES)):
            if getattr(self, name) not in valid:
                raise MjnavError(f"{name} must be one of {', '.join(valid)}, got {getattr(self, name)!r}")
        for name in ("double_dqn", "prioritized"):
            if not isinstance(getattr(self, name), bool):
                raise MjnavError(f"{name} must be true or false, got {getattr(self, name)!r}")
        self.observations = check_perception(self.observations)
        if self.shaping not in SHAPINGS:
            raise MjnavError(f"shaping must be one of {', '.join(SHAPINGS)}, got {self.shaping!r}")
        if self.eps_schedule not in EPS_SCHEDULES:
            raise MjnavError(f"eps_schedule must be one of {', '.join(EPS_SCHEDULES)}, got {self.eps_schedule!r}")
        for name in ("shaping_scale", "near_obstacle_penalty", "near_obstacle_distance", "stuck_penalty",
                     "stall_penalty", "demo_fraction", "margin", "margin_weight"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise MjnavError(f"{name} must be a finite number, got {value!r}")
        if not (self.shaping_scale >= 0 and self.near_obstacle_penalty <= 0 and self.stuck_penalty <= 0
                and self.stall_penalty <= 0 and self.near_obstacle_distance > 0 and 0 < self.demo_fraction < 1
                and self.margin >= 0 and self.margin_weight >= 0):
            raise MjnavError("need shaping_scale >= 0, near_obstacle_penalty <= 0, stuck_penalty <= 0, "
                             "stall_penalty <= 0, near_obstacle_distance > 0, 0 < demo_fraction < 1, margin >= 0, "
                             "margin_weight >= 0")
        if self.eps_frames <= 0 or self.demo_episodes < 0 or self.demo_pretrain_updates < 0:
            raise MjnavError(f"need eps_frames > 0, demo_episodes >= 0 and demo_pretrain_updates >= 0, got "
                             f"{self.eps_frames}, {self.demo_episodes}, {self.demo_pretrain_updates}")
        if self.demo_episodes and self.prioritized:
            raise MjnavError("demonstrations (demo_episodes > 0) draw uniform mini-batches; drop prioritized")
        if self.curriculum and not (self.tier == "all" or self.tier.startswith("all-")):
            raise MjnavError(f"curriculum needs a tier mixture (all, all-v1, all-v2), got tier {self.tier!r}")
        if not 0 < self.curriculum_threshold <= 1:
            raise MjnavError(f"curriculum_threshold must be in (0, 1], got {self.curriculum_threshold!r}")
        for name in ("dueling", "progress_term", "curriculum"):
            if not isinstance(getattr(self, name), bool):
                raise MjnavError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if self.tier not in TRAIN_TIERS:
            raise MjnavError(f"unknown tier {self.tier!r}; valid training tiers: {', '.join(TRAIN_TIERS)}")
        for tier in self.eval_tiers:
            resolve_tier(tier)
        if self.collector not in COLLECTORS:
            raise MjnavError(f"collector must be one of {', '.join(COLLECTORS)}, got {self.collector!r}")
        if isinstance(self.collectors, bool) or not isinstance(self.collectors, int) or self.collectors < 1:
            raise MjnavError(f"collectors must be an integer >= 1, got {self.collectors!r}")
        if self.collector != "ray" and self.collectors != 1:
            raise MjnavError(f"collectors ({self.collectors}) applies to collector=ray only, "
                             f"not collector={self.collector}")
        if self.collector == "ray":
            if self.num_envs % self.collectors:
                raise MjnavError(f"collector=ray splits the num_envs ({self.num_envs}) worlds over the "
                                 f"collectors ({self.collectors}): num_envs must be a multiple of collectors")
            require_ray()
        if not isinstance(self.compile, bool):
            raise MjnavError(f"compile must be true or false, got {self.compile!r}")
        if self.logger not in ("csv", "tensorboard"):
            raise MjnavError(f"logger must be csv or tensorboard, got {self.logger!r}")
        self._check_memory()
        return self

    def memory_estimate(self) -> tuple[int, int]:
        """(replay buffer bytes, network bytes) this run will allocate, roughly: each
        transition stores the stacked observation twice (float32) plus a few scalars; the
        network, its target copy and Adam's two moments hold four copies of the weights."""
        from mjnav.agents.dqn import input_size  # torch, torchrl: not at --help time
        from mjnav.tasks.spaces import N_ACTIONS  # numpy: not at --help time

        obs = input_size(self.observations) * self.frame_stack
        buffer = self.buffer_size * (2 * obs + 8) * 4
        sizes = [obs, *self.hidden, N_ACTIONS]
        weights = sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:]))
        return buffer, 4 * weights * 4

    def _check_memory(self) -> None:
        # A size that cannot be allocated fails here, in one line, not in the allocator later.
        try:
            total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        except (ValueError, OSError, AttributeError):
            return
        buffer, network = self.memory_estimate()
        if buffer + network > 0.8 * total:
            raise MjnavError(f"buffer_size {self.buffer_size} and hidden {list(self.hidden)} need about "
                             f"{(buffer + network) / 2**30:.1f} GiB (replay {buffer / 2**30:.1f}, network "
                             f"{network / 2**30:.1f}), more than this machine's {total / 2**30:.0f} GiB allows; "
                             f"choose smaller ones")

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


PRESETS: dict[str, dict] = {
    "paper": {},
    # The pieces whose one-piece ablation (paper preset + that piece, seed 0, 500 episodes)
    # beat the paper preset's best validation check: frame stacking (mean validation SPL
    # 0.650 vs 0.568) and soft target updates (0.572); README, "DQN ablation".
    "best": {"frame_stack": 4, "target_update": "soft", "tau": 0.005},
    # Issue 21's starting point: the best preset with the planner's knowledge (a sub-goal on
    # the static map's shortest path), a pooled scan and the previous action, a long horizon,
    # a lower learning rate (both leads of the last round), shaping on the geodesic distance,
    # a linear epsilon over frames.
    # Shaping: the geodesic progress (10 per metre gained), with the task's +2 straight-line
    # progress term taken out; Ng's form made the greedy policy stop (shaping.py).
    "planner": {"frame_stack": 4, "target_update": "soft", "tau": 0.005, "gamma": 0.99, "lr": 3e-4,
                "observations": ("subgoal", "scan_pooled", "prev_action"), "shaping_scale": 10.0,
                "shaping": "progress", "progress_term": False,
                "eps_schedule": "linear", "eps_frames": 300_000, "buffer_size": 200_000},
}
"""Named starting points of ``mjnav train --preset``: DQNConfig fields that differ
from the defaults. ``paper`` is the defaults: Table 1, plus the choices it leaves
open (each field's docstring says which). ``best`` is the combination measured
best on the validation sets (README, "DQN ablation")."""


def preset_config(name: str, **overrides) -> DQNConfig:
    """The DQNConfig of preset ``name`` with ``overrides`` on top (not yet validated)."""
    if name not in PRESETS:
        raise MjnavError(f"unknown preset {name!r}; valid presets: {', '.join(PRESETS)}")
    return DQNConfig(**{**PRESETS[name], **overrides})


def validation_tiers(cfg: DQNConfig) -> list[str]:
    """The tiers validated during training: ``cfg.eval_tiers``, or by default every tier
    at the version of the training tier (bare names for the newest)."""
    if cfg.eval_tiers:
        return list(cfg.eval_tiers)
    version = resolve_tier(world_tiers(cfg)[0]).version
    return tier_names(None if version == LATEST_VERSION else version)


def world_tiers(cfg: DQNConfig, stage: "int | None" = None) -> list[str]:
    """The tier of each of the ``cfg.num_envs`` training worlds (``all``: tier i mod 3).
    Under a curriculum, stage k (0, 1, 2) trains on the first k + 1 tiers of the
    mixture (low; low and medium; all three), world i on tier i mod (k + 1)."""
    if cfg.tier == "all" or cfg.tier.startswith("all-"):
        names = expand_tiers(cfg.tier)
        if cfg.curriculum and stage is not None:
            names = names[:min(stage, len(names) - 1) + 1]
        return [names[i % len(names)] for i in range(cfg.num_envs)]
    return [cfg.tier] * cfg.num_envs


def curriculum_stages(cfg: DQNConfig) -> int:
    """How many curriculum stages a run has (1 without a curriculum)."""
    return len(expand_tiers(cfg.tier)) if cfg.curriculum else 1


def config_field_docs() -> dict[str, str]:
    """Field name -> its one-line docstring, for ``--help``."""
    tree = ast.parse(inspect.getsource(DQNConfig))
    docs, body = {}, tree.body[0].body
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            docs[node.target.id] = nxt.value.value.strip()
    return docs


def require_ray():
    """The ``ray`` module, or MjnavError (one line) naming the extra that installs it."""
    try:
        import ray
    except ImportError:
        raise MjnavError('collector=ray needs Ray, which is not installed here: pip install "mjnav[ray]"') from None
    return ray


def epsilon_after(episodes: int, cfg: DQNConfig, frames: int = 0) -> float:
    """Exploration rate after ``episodes`` finished episodes (paper Table 1 schedule), or
    after ``frames`` collected frames under ``eps_schedule="linear"``: TorchRL
    ``EGreedyModule``'s linear annealing from eps_init to eps_end over eps_frames, in
    closed form (a test checks it against ``EGreedyModule.step``)."""
    if cfg.eps_schedule == "linear":
        fraction = min(frames / cfg.eps_frames, 1.0)
        return max(cfg.eps_end, cfg.eps_init - (cfg.eps_init - cfg.eps_end) * fraction)
    return max(cfg.eps_end, cfg.eps_init * cfg.eps_decay ** episodes)
