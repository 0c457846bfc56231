"""The paper's DQN, built from TorchRL parts, with checkpoints, resume and validation.

Wiring (nothing of it rewritten by hand): ``MLP`` 12-128-64-32-4 with ReLU inside a
``QValueActor``; ``EGreedyModule`` for exploration, its epsilon set once per
finished episode (1.0, times 0.995 per episode, floored at 0.05: paper Table 1);
a ``Collector`` over :func:`mjnav.make_torchrl_env` (many worlds per call); a
``TensorDictReplayBuffer`` over ``LazyTensorStorage(50_000)``; ``DQNLoss`` with
gamma 0.95; ``HardUpdate`` of the target network every 500 updates; Adam at
1e-3 on mini-batches of 64; a TorchRL logger (CSV, or TensorBoard when asked).

A run directory holds::

    config.json              the DQNConfig of the run
    log/dqn/scalars/*.csv    one row per episode (step = episode number) and per validation
    checkpoint/last.pt       everything needed to resume (atomic writes)
    checkpoint/best.pt       policy weights with the best mean validation SPL
    curve.png                episode returns, moving average, validation SR/SPL per tier

Resuming truncates the log to the last checkpoint's episode counter, so a run
that was killed and resumed logs every episode exactly once.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import math
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from mjnav.errors import MjnavError

CHECKPOINT_FORMAT = "mjnav-dqn-checkpoint-v1"
WEIGHTS_FORMAT = "mjnav-dqn-weights-v1"
OBS_DIM = 12
N_ACTIONS = 4
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
WEIGHTS_MANIFEST = WEIGHTS_DIR / "dqn.json"
# Keys the learner needs; the 360-beam scan and the bookkeeping keys stay out of
# the replay buffer (they would make 50k transitions ~150 MB instead of ~6 MB).
_BUFFER_KEYS = ("observation", "action", ("next", "observation"), ("next", "reward"),
                ("next", "done"), ("next", "terminated"), ("next", "truncated"))
_EPISODE_SCALARS = ("return", "length", "success", "collision", "tipped", "timeout",
                    "spl", "epsilon", "frames")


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

    def validate(self) -> "DQNConfig":
        """Raise MjnavError on values training cannot use."""
        from mjnav.sim.tiers import TIERS

        positive = ("episodes", "max_steps", "batch_size", "buffer_size", "target_update_interval",
                    "num_envs", "frames_per_batch", "checkpoint_every", "eval_every")
        for name in positive:
            if getattr(self, name) <= 0:
                raise MjnavError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("eval_episodes", "learning_starts"):
            if getattr(self, name) < 0:
                raise MjnavError(f"{name} must be >= 0, got {getattr(self, name)}")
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


# ---- modules -------------------------------------------------------------------
def make_q_network(hidden=(128, 64, 32)) -> nn.Module:
    """The Q-network: TorchRL ``MLP`` 12 -> hidden -> 4 with ReLU (paper Table 1)."""
    from torchrl.modules import MLP

    return MLP(in_features=OBS_DIM, out_features=N_ACTIONS, num_cells=list(hidden), activation_class=nn.ReLU)


def make_actor(q_network: nn.Module):
    """Greedy ``QValueActor`` reading ``observation`` and writing an integer ``action``."""
    from torchrl.data import Categorical
    from torchrl.modules import QValueActor

    return QValueActor(q_network, in_keys=["observation"], spec=Categorical(N_ACTIONS, dtype=torch.int64))


def epsilon_after(episodes: int, cfg: DQNConfig) -> float:
    """Exploration rate after ``episodes`` finished episodes (paper Table 1 schedule)."""
    return max(cfg.eps_end, cfg.eps_init * cfg.eps_decay ** episodes)


# ---- checkpoints ---------------------------------------------------------------
def _atomic_torch_save(obj: Any, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def load_checkpoint(path: "str | Path", expected_format: str = CHECKPOINT_FORMAT) -> dict:
    """Read a checkpoint or weights file, turning every failure into an MjnavError."""
    path = Path(path)
    if path.is_dir():
        raise MjnavError(f"{path} is a directory, not a checkpoint file")
    if not path.is_file():
        raise MjnavError(f"no checkpoint at {path}")
    try:
        # weights_only: a checkpoint is tensors and plain containers, never code.
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated zip, bad pickle, not a torch file at all
        detail = (str(e).strip().splitlines() or [""])[0][:120]
        raise MjnavError(f"checkpoint {path} is truncated or corrupt ({type(e).__name__}: {detail})") from None
    if not isinstance(data, dict) or data.get("format") != expected_format:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise MjnavError(f"{path} is not a {expected_format} file (found {found!r})")
    return data


def _random_state_to_list(state) -> list:
    name, keys, pos, has_gauss, cached = state
    return [name, keys.tolist(), int(pos), int(has_gauss), float(cached)]


def _random_state_from_list(state) -> tuple:
    name, keys, pos, has_gauss, cached = state
    return (name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached)


# ---- validation ----------------------------------------------------------------
def validation_world_seeds(tier: str, n: int) -> list[int]:
    """World seeds of the validation set of ``tier`` (evaluation issue's set when present)."""
    try:
        from mjnav.eval.episodes import validation_seeds
    except ImportError:
        validation_seeds = None
    if validation_seeds is not None:
        return [int(s) for s in validation_seeds(tier, n)]
    # Fallback until mjnav.eval.episodes lands: the reserved validation range
    # (disjoint from training and benchmark seeds), skipping seeds whose world
    # the generator cannot build.
    from mjnav.seeds import VALIDATION_SEED_BASE
    from mjnav.sim.tiers import get_tier
    from mjnav.sim.world import generate_world

    spec, seeds, i = get_tier(tier), [], 0
    while len(seeds) < n and i < 50 * max(n, 1):
        try:
            generate_world(spec, VALIDATION_SEED_BASE + i)
            seeds.append(VALIDATION_SEED_BASE + i)
        except MjnavError:
            pass
        i += 1
    return seeds


def success_rate_and_spl(records) -> tuple[float, float]:
    """SR (fraction) and SPL of paper Eq. 3/4 over EpisodeRecords (the evaluation
    issue's metrics when installed)."""
    try:
        from mjnav.eval.metrics import spl, success_rate
    except ImportError:
        success_rate = spl = None
    if not records:
        return 0.0, 0.0
    if success_rate is not None:
        return float(success_rate(records)) / 100.0, float(spl(records))  # metrics gives percent
    sr = sum(r.success for r in records) / len(records)
    spl_value = sum(r.success * r.shortest_path_length / max(r.path_length, r.shortest_path_length, 1e-9)
                    for r in records) / len(records)
    return sr, spl_value


class Validator:
    """Greedy evaluation of a policy on fixed validation worlds of several tiers."""

    def __init__(self, tiers, episodes: int):
        from mjnav.envs.dm import make_env

        self.episodes = episodes
        self._envs = {}
        for tier in tiers:
            seeds = validation_world_seeds(tier, episodes)
            if seeds:
                # world_seeds cycle, so every round replays the same worlds.
                self._envs[tier] = make_env(tier, seed=0, world_seeds=seeds)

    def run(self, actor) -> dict[str, tuple[float, float]]:
        """{tier: (success rate, SPL)} of ``actor`` acting greedily."""
        from mjnav.eval.rollout import run_episode

        results = {}
        for tier, env in self._envs.items():
            records = [run_episode(env, actor, "dqn") for _ in range(self.episodes)]
            results[tier] = success_rate_and_spl(records)
        return results


# ---- the curve -----------------------------------------------------------------
def moving_average(values, window: int = 100) -> np.ndarray:
    """Trailing mean over up to ``window`` values at each index."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return values
    csum = np.concatenate([[0.0], np.cumsum(values)])
    idx = np.arange(1, values.size + 1)
    lo = np.maximum(0, idx - window)
    return (csum[idx] - csum[lo]) / (idx - lo)


def plot_curve(history: dict, path: Path, title: str = "") -> None:
    """Episode returns with their 100-episode moving average (paper Fig. 3), and
    validation SR/SPL per tier underneath."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    returns = history["returns"]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 7), sharex=True,
                                      gridspec_kw={"height_ratios": [2, 1]})
    episodes = np.arange(1, len(returns) + 1)
    top.plot(episodes, returns, lw=0.5, alpha=0.4, color="tab:blue", label="episode return")
    top.plot(episodes, moving_average(returns), lw=2, color="tab:blue", label="moving average (100)")
    top.set_ylabel("return")
    top.legend(loc="lower right")
    top.set_title(title or "DQN training")
    top.grid(alpha=0.3)
    validation = history.get("validation", [])
    colors = {"low": "tab:green", "medium": "tab:orange", "high": "tab:red"}
    tiers = sorted({t for v in validation for t in v["tiers"]})
    for tier in tiers:
        xs = [v["episode"] for v in validation if tier in v["tiers"]]
        sr = [v["tiers"][tier][0] for v in validation if tier in v["tiers"]]
        spl = [v["tiers"][tier][1] for v in validation if tier in v["tiers"]]
        c = colors.get(tier)
        bottom.plot(xs, sr, "-o", ms=3, color=c, label=f"{tier} SR")
        bottom.plot(xs, spl, "--s", ms=3, color=c, label=f"{tier} SPL")
    bottom.set_ylim(-0.05, 1.05)
    bottom.set_xlabel("episode")
    bottom.set_ylabel("validation")
    bottom.grid(alpha=0.3)
    if tiers:
        bottom.legend(loc="upper left", ncol=3, fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, path)


# ---- logging -------------------------------------------------------------------
def _truncate_scalar_logs(log_dir: Path, last_step: int) -> None:
    """Keep only CSV rows with step <= last_step (and drop a half-written last line)."""
    scalars = log_dir / "dqn" / "scalars"
    if not scalars.is_dir():
        return
    for csv_path in scalars.rglob("*.csv"):
        kept = []
        for line in csv_path.read_text().splitlines():
            parts = line.split(",")
            try:
                if len(parts) == 2 and int(parts[0]) <= last_step:
                    float(parts[1])
                    kept.append(line)
            except ValueError:
                continue
        _atomic_write_text(csv_path, "".join(f"{line}\n" for line in kept))


def _make_logger(kind: str, log_dir: Path):
    if kind == "tensorboard":
        try:
            from torchrl.record.loggers import TensorboardLogger
            return TensorboardLogger(exp_name="dqn", log_dir=str(log_dir))
        except ImportError:
            raise MjnavError("logger 'tensorboard' needs the tensorboard package; use --logger csv") from None
    from torchrl.record.loggers import CSVLogger
    return CSVLogger(exp_name="dqn", log_dir=str(log_dir))


def read_scalar_log(run_dir: "str | Path", name: str) -> list[tuple[int, float]]:
    """(step, value) rows of one scalar of a run's CSV log."""
    path = Path(run_dir) / "log" / "dqn" / "scalars" / f"{name}.csv"
    rows = []
    for line in path.read_text().splitlines():
        step, value = line.split(",")
        rows.append((int(step), float(value)))
    return rows


# ---- training ------------------------------------------------------------------
def _timed_policy(actor, egreedy):
    """``TensorDictSequential(actor, egreedy)`` that adds its forward time to ``.seconds``
    (the perf report's policy share)."""
    from tensordict.nn import TensorDictSequential

    class TimedPolicy(TensorDictSequential):
        seconds = 0.0

        def forward(self, tensordict, *args, **kwargs):
            start = time.perf_counter()
            out = super().forward(tensordict, *args, **kwargs)
            type(self).seconds += time.perf_counter() - start
            return out

    return TimedPolicy(actor, egreedy)


class _Trainer:
    """Holds the TorchRL modules of one run; ``train`` drives it."""

    def __init__(self, cfg: DQNConfig):
        from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        from torchrl.modules import EGreedyModule
        from torchrl.objectives import DQNLoss, HardUpdate

        from mjnav.envs.torchrl_env import make_torchrl_env

        self.cfg = cfg
        torch.manual_seed(cfg.seed)
        self.env = make_torchrl_env(cfg.tier, seed=cfg.seed, num_envs=cfg.num_envs, max_steps=cfg.max_steps)
        self.actor = make_actor(make_q_network(cfg.hidden))
        self.egreedy = EGreedyModule(self.env.action_spec_unbatched, eps_init=cfg.eps_init, eps_end=cfg.eps_end)
        self.policy = _timed_policy(self.actor, self.egreedy)
        self.loss = DQNLoss(self.actor, loss_function="l2", delay_value=True,
                            action_space=self.env.action_spec_unbatched)
        self.loss.make_value_estimator(gamma=cfg.gamma)
        self.target_updater = HardUpdate(self.loss, value_network_update_interval=cfg.target_update_interval)
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=cfg.lr)
        self.buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(cfg.buffer_size), batch_size=cfg.batch_size)
        self.episodes = 0
        self.frames = 0
        self.updates = 0
        self.update_credit = 0.0
        self.best_spl = -math.inf
        self.wall_s = 0.0
        """Training wall time over all calls (resumes included), up to the last checkpoint."""
        self.history = {"returns": [], "successes": [], "validation": []}
        self.timing = {"collect": 0.0, "learner": 0.0, "validation": 0.0, "other": 0.0}

    # -- state ----------------------------------------------------------------
    def state(self) -> dict:
        return {
            "format": CHECKPOINT_FORMAT,
            "config": self.cfg.to_dict(),
            "counters": {"episodes": self.episodes, "frames": self.frames, "updates": self.updates,
                         "update_credit": self.update_credit, "best_spl": self.best_spl,
                         "wall_s": self.wall_s},
            "loss": self.loss.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "target_updater_counter": int(self.target_updater.counter),
            "buffer": self.buffer.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "world_rng": [_random_state_to_list(w.random_state.get_state()) for w in self.env.worlds],
            "history": self.history,
        }

    def load_state(self, data: dict) -> None:
        try:
            self.loss.load_state_dict(data["loss"])
            self.optimizer.load_state_dict(data["optimizer"])
            self.buffer.load_state_dict(data["buffer"])
            counters = data["counters"]
            self.episodes, self.frames = int(counters["episodes"]), int(counters["frames"])
            self.updates, self.update_credit = int(counters["updates"]), float(counters["update_credit"])
            self.best_spl = float(counters["best_spl"])
            self.wall_s = float(counters.get("wall_s", 0.0))
            if data.get("target_updater_counter") is not None:
                self.target_updater.counter = int(data["target_updater_counter"])
            torch.set_rng_state(data["torch_rng"])
            for world, state in zip(self.env.worlds, data["world_rng"]):
                world.random_state.set_state(_random_state_from_list(state))
            self.history = data["history"]
        except (KeyError, RuntimeError, ValueError, TypeError) as e:
            raise MjnavError(f"checkpoint does not match this DQN ({type(e).__name__}: {e})") from None

    def weights(self) -> dict:
        """Policy-only payload (the shipped-weights format)."""
        return {"format": WEIGHTS_FORMAT, "hidden": list(self.cfg.hidden),
                "q_network": _q_network_from_actor(self.actor).state_dict(),
                "episodes": self.episodes, "frames": self.frames, "tier": self.cfg.tier}

    # -- one learner step ------------------------------------------------------
    def learn(self, n_updates: int) -> float:
        last = 0.0
        for _ in range(n_updates):
            sample = self.buffer.sample()
            loss = self.loss(sample)["loss"]
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            self.target_updater.step()
            self.updates += 1
            last = float(loss.detach())
        return last


def _q_network_from_actor(actor) -> nn.Module:
    # QValueActor = SafeSequential(TensorDictModule(q_network), QValueModule)
    return actor.module[0].module


def train(cfg: DQNConfig | None = None, out_dir: "str | Path | None" = None, resume: "str | Path | None" = None,
          progress: bool = True, episodes: int | None = None, stop_after_frames: int | None = None,
          time_limit_s: float | None = None) -> Path:
    """Train the DQN; returns the run directory.

    Args:
      cfg: the configuration (ignored when resuming: the run's own config is used).
      out_dir: a new run directory (created; refused if it already holds a run).
      resume: an existing run directory to continue from its last checkpoint.
      progress: show a tqdm bar.
      episodes: when resuming, a new total episode count (to extend a run).
      stop_after_frames: stop early after this many frames in this call
        (perf measurements); the run is checkpointed at exit.
      time_limit_s: stop after this much wall time in this call, checkpointed, so
        that ``resume`` can continue it.
    """
    from tqdm import tqdm

    from torchrl.collectors import Collector
    from torchrl.envs.utils import ExplorationType

    if resume is not None:
        run_dir = Path(resume)
        ckpt = load_checkpoint(run_dir / "checkpoint" / "last.pt")
        cfg = DQNConfig.from_dict(ckpt["config"])
        if episodes is not None:
            cfg = dataclasses.replace(cfg, episodes=int(episodes))
        cfg.validate()
    else:
        cfg = (cfg or DQNConfig()).validate()
        if out_dir is None:
            out_dir = Path("runs") / f"dqn-{cfg.tier}-seed{cfg.seed}"
        run_dir = Path(out_dir)
        if (run_dir / "checkpoint" / "last.pt").exists():
            raise MjnavError(f"{run_dir} already holds a run; pass --resume {run_dir} to continue it "
                             "or choose another --out")
        ckpt = None
    torch.set_num_threads(1)  # the machine is small and shared; one thread is fastest here
    (run_dir / "checkpoint").mkdir(parents=True, exist_ok=True)
    _atomic_write_text(run_dir / "config.json", json.dumps(cfg.to_dict(), indent=2) + "\n")

    trainer = _Trainer(cfg)
    if ckpt is not None:
        trainer.load_state(ckpt)
        _truncate_scalar_logs(run_dir / "log", trainer.episodes)
        del ckpt
    logger = _make_logger(cfg.logger, run_dir / "log")
    validator = Validator(cfg.eval_tiers, cfg.eval_episodes) if cfg.eval_episodes > 0 else None

    n = cfg.num_envs
    collector = Collector(trainer.env, trainer.policy, frames_per_batch=cfg.frames_per_batch, total_frames=-1,
                          exploration_type=ExplorationType.RANDOM, auto_register_policy_transforms=False)
    ep_return = np.zeros(n)
    ep_length = np.zeros(n, dtype=np.int64)
    start_frames = trainer.frames
    sim_start = trainer.env.sim_seconds  # the collector's constructor already reset the worlds
    wall_start = time.perf_counter()
    bar = tqdm(total=cfg.episodes, initial=min(trainer.episodes, cfg.episodes), disable=not progress,
               unit="ep", dynamic_ncols=True, desc=f"dqn {cfg.tier}")
    postfix = {}

    wall_base = trainer.wall_s

    def save_checkpoint():
        t0 = time.perf_counter()
        trainer.wall_s = wall_base + (t0 - wall_start)
        _atomic_torch_save(trainer.state(), run_dir / "checkpoint" / "last.pt")
        plot_curve(trainer.history, run_dir / "curve.png", title=f"DQN on {cfg.tier} (seed {cfg.seed})")
        trainer.timing["other"] += time.perf_counter() - t0

    def validate():
        t0 = time.perf_counter()
        trainer.actor.eval()
        results = validator.run(trainer.actor)
        trainer.actor.train()
        mean_spl = float(np.mean([spl for _, spl in results.values()])) if results else 0.0
        trainer.history["validation"].append({"episode": trainer.episodes, "tiers": results})
        for tier, (sr, spl) in results.items():
            logger.log_scalar(f"val_{tier}_sr", sr, step=trainer.episodes)
            logger.log_scalar(f"val_{tier}_spl", spl, step=trainer.episodes)
            postfix[f"{tier[0]}SPL"] = f"{spl:.2f}"
        if results and mean_spl > trainer.best_spl:
            trainer.best_spl = mean_spl
            best = trainer.weights()
            best["validation"] = results
            _atomic_torch_save(best, run_dir / "checkpoint" / "best.pt")
        trainer.timing["validation"] += time.perf_counter() - t0

    try:
        done_training = trainer.episodes >= cfg.episodes
        iterator = iter(collector)
        while not done_training:
            trainer.egreedy.eps.fill_(epsilon_after(trainer.episodes, cfg))
            t0 = time.perf_counter()
            batch = next(iterator)
            trainer.timing["collect"] += time.perf_counter() - t0
            batch = batch.reshape(n, -1)
            frames = batch.numel()
            trainer.frames += frames
            trainer.buffer.extend(batch.select(*_BUFFER_KEYS).reshape(-1))
            nxt = batch["next"]
            rewards = nxt["reward"][..., 0].numpy()
            dones = nxt["done"][..., 0].numpy()
            eval_due = ckpt_due = False
            for t in range(rewards.shape[1]):
                ep_return += rewards[:, t]
                ep_length += 1
                for i in np.flatnonzero(dones[:, t]):
                    if trainer.episodes >= cfg.episodes:
                        continue  # episodes past the target are not counted
                    trainer.episodes += 1
                    k = trainer.episodes
                    success = bool(nxt["success"][i, t, 0])
                    flags = {"success": success, "collision": bool(nxt["collision"][i, t, 0]),
                             "tipped": bool(nxt["tipped"][i, t, 0])}
                    flags["timeout"] = not any(flags.values())
                    shortest = float(nxt["shortest_path_length"][i, t, 0])
                    driven = float(nxt["path_length"][i, t, 0])
                    spl = success * shortest / max(driven, shortest, 1e-9)
                    row = {"return": float(ep_return[i]), "length": int(ep_length[i]), **flags, "spl": spl,
                           "epsilon": float(trainer.egreedy.eps), "frames": trainer.frames}
                    for name in _EPISODE_SCALARS:
                        logger.log_scalar(name, float(row[name]), step=k)
                    trainer.history["returns"].append(float(ep_return[i]))
                    trainer.history["successes"].append(success)
                    ep_return[i] = 0.0
                    ep_length[i] = 0
                    if k % cfg.eval_every == 0 or k == cfg.episodes:
                        eval_due = True
                    if k % cfg.checkpoint_every == 0 or k == cfg.episodes:
                        ckpt_due = True
                    bar.update(1)
            t0 = time.perf_counter()
            if len(trainer.buffer) >= max(cfg.learning_starts, cfg.batch_size):
                trainer.update_credit += cfg.utd_ratio * frames
                n_updates = int(trainer.update_credit)
                trainer.update_credit -= n_updates
                loss_value = trainer.learn(n_updates)
                postfix["loss"] = f"{loss_value:.3g}"
            trainer.timing["learner"] += time.perf_counter() - t0
            recent = trainer.history["returns"][-100:]
            if recent:
                postfix["eps"] = f"{float(trainer.egreedy.eps):.3f}"
                postfix["R100"] = f"{np.mean(recent):.1f}"
                postfix["SR100"] = f"{np.mean(trainer.history['successes'][-100:]):.2f}"
            done_training = trainer.episodes >= cfg.episodes
            if eval_due and validator is not None:
                validate()
            stop = ((stop_after_frames is not None and trainer.frames - start_frames >= stop_after_frames)
                    or (time_limit_s is not None and time.perf_counter() - wall_start >= time_limit_s))
            if ckpt_due or done_training or stop:
                save_checkpoint()
            bar.set_postfix(postfix, refresh=False)
            if stop:
                break
    finally:
        bar.close()
        collector.shutdown()
    wall = time.perf_counter() - wall_start
    summary = {
        "episodes": trainer.episodes, "frames": trainer.frames, "updates": trainer.updates,
        "frames_this_call": trainer.frames - start_frames, "wall_s_this_call": wall,
        "wall_s_total": wall_base + wall,
        "timing_s": dict(trainer.timing), "env_sim_s": trainer.env.sim_seconds - sim_start,
        "policy_s": type(trainer.policy).seconds,
        "best_mean_val_spl": trainer.best_spl if math.isfinite(trainer.best_spl) else None,
        "final_return_mean100": float(np.mean(trainer.history["returns"][-100:]))
        if trainer.history["returns"] else None,
    }
    _atomic_write_text(run_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    if progress:
        print(f"dqn: {trainer.episodes} episodes, {trainer.frames} frames, {wall:.0f} s this call; run in {run_dir}")
    return run_dir


# ---- shipped weights -----------------------------------------------------------
def export_weights(checkpoint: "str | Path", dest: "str | Path", **meta: Any) -> Path:
    """Write the policy weights of ``best.pt`` (or of another weights file) to ``dest``,
    adding ``meta`` (command, seed, wall time, ...) to the payload."""
    data = load_checkpoint(checkpoint, expected_format=WEIGHTS_FORMAT)
    data = {**data, **meta, "format": WEIGHTS_FORMAT}
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    _atomic_torch_save(data, dest)
    return dest


def policy_from_weights(path: "str | Path"):
    """A greedy ``QValueActor`` from a weights file; MjnavError when missing or corrupt."""
    path = Path(path)
    if not path.is_file():
        raise MjnavError(f"DQN weights not found at {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise MjnavError(f"DQN weights {path} are truncated or corrupt ({type(e).__name__})") from None
    if not isinstance(data, dict) or data.get("format") != WEIGHTS_FORMAT:
        raise MjnavError(f"{path} is not a {WEIGHTS_FORMAT} file")
    try:
        q_network = make_q_network(tuple(data["hidden"]))
        q_network.load_state_dict(data["q_network"])
    except (KeyError, RuntimeError, TypeError) as e:
        raise MjnavError(f"DQN weights {path} do not match the network ({type(e).__name__}: {e})") from None
    actor = make_actor(q_network)
    actor.eval()
    return actor


def load_policy(tier: str):
    """The shipped DQN policy for ``tier``: a TorchRL module mapping a TensorDict
    with ``observation`` to one with ``action`` (greedy).

    Which weights serve which tier is recorded in ``agents/weights/dqn.json``.
    Raises MjnavError for an unknown tier or missing/corrupt weights.
    """
    from mjnav.sim.tiers import TIERS

    if tier not in TIERS:
        raise MjnavError(f"unknown tier {tier!r}; valid tiers: {', '.join(TIERS)}")
    if not WEIGHTS_MANIFEST.is_file():
        raise MjnavError(f"no shipped DQN weights: {WEIGHTS_MANIFEST} is missing")
    try:
        manifest = json.loads(WEIGHTS_MANIFEST.read_text())
        name = manifest["tiers"][tier]
    except (ValueError, KeyError, TypeError):
        raise MjnavError(f"{WEIGHTS_MANIFEST} lists no DQN weights for tier {tier!r}") from None
    return policy_from_weights(WEIGHTS_DIR / name)


def write_reference_weights(run_dir: "str | Path", command: str, note: str = "",
                            dest_dir: "str | Path" = WEIGHTS_DIR, which: str = "best") -> Path:
    """Ship a run's policy: ``dest_dir/dqn_<tier>.pt`` plus ``dest_dir/dqn.json`` recording
    the command, seed, wall time, machine and validation results. One policy,
    trained on the run's tier, serves every tier."""
    from mjnav.sim.tiers import TIERS

    run_dir, dest_dir = Path(run_dir), Path(dest_dir)
    last = load_checkpoint(run_dir / "checkpoint" / "last.pt")
    cfg = DQNConfig.from_dict(last["config"])
    counters = last["counters"]
    source = run_dir / "checkpoint" / f"{which}.pt"
    name = f"dqn_{cfg.tier}.pt"
    weights = export_weights(source, dest_dir / name, seed=cfg.seed)
    chosen = load_checkpoint(weights, expected_format=WEIGHTS_FORMAT)
    returns = last["history"]["returns"]
    record = {
        "command": command,
        "seed": cfg.seed,
        "config": cfg.to_dict(),
        "wall_time_s": round(float(counters.get("wall_s", 0.0)), 1),
        "machine": machine_description(),
        "episodes": int(counters["episodes"]),
        "frames": int(counters["frames"]),
        "updates": int(counters["updates"]),
        "weights_from": f"{which}.pt (episode {chosen.get('episodes')})",
        "validation_of_shipped": chosen.get("validation"),
        "final_mean_return_100": float(np.mean(returns[-100:])) if returns else None,
        "validation_history": last["history"]["validation"],
        "tiers": {tier: name for tier in TIERS},
        "note": note,
    }
    _atomic_write_text(dest_dir / "dqn.json", json.dumps(record, indent=2) + "\n")
    return dest_dir / "dqn.json"


def machine_description() -> str:
    """One line describing this machine, for the weights record."""
    return f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, " \
           f"Python {platform.python_version()}, torch {torch.__version__}"


__all__ = ["DQNConfig", "train", "load_policy", "policy_from_weights", "export_weights", "make_q_network",
           "make_actor", "epsilon_after", "config_field_docs", "plot_curve", "moving_average",
           "read_scalar_log", "load_checkpoint", "write_reference_weights"]
