"""The paper's tabular Q-learning baseline on a discretised 12-value state.

The table is indexed by a coarse discretisation of the observation (paper Sec. 3
state): the front, front-left and front-right LiDAR sectors in three range bins,
the left and right sectors in two, and the heading error to the goal in seven
bins that are finer near zero; speed and goal distance are left out to keep the
table small enough to fill on a laptop budget. Training is one-step Q-learning
with an epsilon-greedy behaviour policy on the environment's own reward (paper
Eq. 1) and discount (0 on goal, collision or tip-over; 1 on timeout), on
training world seeds only. Evaluation is epsilon-greedy with a small epsilon
whose generator is seeded from the episode's first observation, so an episode's
result does not depend on the process or order that runs it.

Train and ship a table with::

    python -m mjnav.agents.qlearning --tier all --episodes 1200 --seed 0 --out agents/weights
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import pathlib
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

from mjnav.agents.contract import DiscretePolicy
from mjnav.errors import MjnavError

WEIGHTS_DIR = pathlib.Path(__file__).resolve().parent / "weights"
"""Where the shipped tables live."""
TRAIN_TIERS = ("low", "medium", "high")


@dataclass(frozen=True)
class QLearningConfig:
    """Hyperparameters of tabular Q-learning."""

    alpha: float = 0.1
    """Learning rate of the tabular update (mjnav choice)."""
    gamma: float = 0.95
    """Discount factor; the paper's value for its DQN (Sec. 3)."""
    epsilon_start: float = 1.0
    """Initial exploration rate (paper Sec. 3)."""
    epsilon_end: float = 0.05
    """Final exploration rate (paper Sec. 3)."""
    epsilon_decay: float = 0.995
    """Per-episode multiplicative decay of epsilon (paper Sec. 3)."""
    eval_epsilon: float = 0.05
    """Random-action rate when evaluating, as in Mnih et al. (2015): a greedy table
    policy otherwise loops forever in the states it never learned to leave."""
    near: float = 0.5
    """LiDAR sector bin edge: an obstacle nearer than this is 'near', m."""
    mid: float = 1.2
    """LiDAR sector bin edge between 'mid' and 'far' (front sectors only), m."""
    heading_edges: tuple[float, ...] = (-1.2, -0.5, -0.15, 0.15, 0.5, 1.2)
    """Heading-error bin edges, rad (7 bins, finer near zero)."""


FRONT_SECTORS = (0, 1, 7)  # ahead, front-left, front-right: three range bins each
SIDE_SECTORS = (2, 6)  # left, right: two range bins each


def n_states(config: QLearningConfig = QLearningConfig()) -> int:
    """Size of the discrete state space."""
    return 3 ** len(FRONT_SECTORS) * 2 ** len(SIDE_SECTORS) * (len(config.heading_edges) + 1)


def discretise(state: np.ndarray, config: QLearningConfig = QLearningConfig(), max_range: float = 6.0) -> int:
    """Index of the 12-value observation in the Q-table."""
    index = 0
    for s in FRONT_SECTORS:
        d = float(state[s]) * max_range
        index = index * 3 + (0 if d < config.near else 1 if d < config.mid else 2)
    for s in SIDE_SECTORS:
        index = index * 2 + (0 if float(state[s]) * max_range < config.near else 1)
    heading = float(state[9]) * math.pi
    return index * (len(config.heading_edges) + 1) + int(np.searchsorted(config.heading_edges, heading))


class QLearningAgent(DiscretePolicy):
    """Greedy policy of a trained Q-table."""

    def __init__(self, table: np.ndarray, config: QLearningConfig = QLearningConfig()):
        super().__init__()
        if table.shape != (n_states(config), 4):
            raise MjnavError(f"Q-table has shape {table.shape}, expected {(n_states(config), 4)}")
        self.table = table
        self.config = config
        self._rng = None

    def reset_episode(self, info: dict) -> None:
        """Start a new episode: the exploration generator is re-seeded at its first step."""
        self._rng = None

    def act(self, state, lidar, pose, goal) -> int:
        """Epsilon-greedy on the state's row (greedy ties go to the lowest index)."""
        if self._rng is None:
            # Seeded from the episode's first observation: the same episode always
            # gets the same random actions, whichever process or order runs it.
            digest = hashlib.sha256(np.asarray(state, np.float64).tobytes()).digest()
            self._rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
        if self.config.eval_epsilon > 0 and self._rng.random() < self.config.eval_epsilon:
            return int(self._rng.integers(4))
        return int(np.argmax(self.table[discretise(state, self.config)]))


def save_table(path, table: np.ndarray, config: QLearningConfig, meta: dict) -> pathlib.Path:
    """Write the table and its discretisation to an ``.npz`` file."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.npz")
    np.savez(tmp, table=table, config=json.dumps(asdict(config)), meta=json.dumps(meta))
    os.replace(tmp, path)
    return path


def load_table(path) -> QLearningAgent:
    """Load a table written by :func:`save_table` as a policy."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise MjnavError(f"Q-learning table {path} does not exist; train one with "
                         f"`python -m mjnav.agents.qlearning --tier all`")
    with np.load(path) as data:
        config_dict = json.loads(str(data["config"]))
        config_dict["heading_edges"] = tuple(config_dict["heading_edges"])
        return QLearningAgent(np.array(data["table"]), QLearningConfig(**config_dict))


def table_path(tier: str, directory=WEIGHTS_DIR) -> pathlib.Path:
    """The shipped table for ``tier``: a tier-specific one if present, else the all-tier one."""
    directory = pathlib.Path(directory)
    specific = directory / f"qlearning_{tier}.npz"
    return specific if specific.is_file() else directory / "qlearning_all.npz"


def make_policy(tier: str = "medium") -> QLearningAgent:
    """The shipped Q-learning policy for ``tier``."""
    return load_table(table_path(tier))


def train(tier: str, episodes: int, seed: int, out_dir, progress: bool = True,
          config: QLearningConfig = QLearningConfig()) -> pathlib.Path:
    """Train a Q-table and write ``qlearning_<tier>.npz`` (plus a JSON note) into ``out_dir``.

    Args:
      tier: "low", "medium", "high", or "all" to cycle through the three tiers
        episode by episode.
      episodes: training episodes in total.
      seed: seeds the environments' world-seed draws (training range only) and
        the exploration.
      out_dir: folder for the table.
      progress: show a tqdm progress bar.

    Returns the path of the table file.
    """
    import mjnav
    from mjnav.sim.tiers import TIERS

    tiers = TRAIN_TIERS if tier == "all" else (tier,)
    if tier != "all" and tier not in TIERS:
        raise MjnavError(f"unknown tier {tier!r}; valid: {', '.join(TIERS)}, all")
    if not isinstance(episodes, int) or episodes <= 0:
        raise MjnavError(f"episodes must be a positive integer, got {episodes!r}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x51]))
    envs = [mjnav.make_env(t, seed=seed + k) for k, t in enumerate(tiers)]
    table = np.zeros((n_states(config), 4))
    epsilon = config.epsilon_start
    started = time.time()
    outcomes: dict[str, int] = {}
    returns = []
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=episodes, desc=f"qlearning {tier}", unit="ep", file=sys.stderr)
    for episode in range(episodes):
        env = envs[episode % len(envs)]
        timestep = env.reset()
        s = discretise(timestep.observation["state"], config)
        total = 0.0
        while not timestep.last():
            a = int(rng.integers(4)) if rng.random() < epsilon else int(np.argmax(table[s]))
            timestep = env.step(a)
            s_next = discretise(timestep.observation["state"], config)
            target = timestep.reward + config.gamma * timestep.discount * table[s_next].max()
            table[s, a] += config.alpha * (target - table[s, a])
            s = s_next
            total += timestep.reward
        epsilon = max(config.epsilon_end, epsilon * config.epsilon_decay)
        outcome = env.task.outcome
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        returns.append(total)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(eps=f"{epsilon:.2f}", ret=f"{np.mean(returns[-50:]):.0f}")
    if bar is not None:
        bar.close()
    wall = time.time() - started
    meta = {"tier": tier, "episodes": episodes, "seed": seed, "wall_time_s": round(wall, 1),
            "final_epsilon": epsilon, "outcomes": outcomes,
            "mean_return_last_100": float(np.mean(returns[-100:]))}
    path = save_table(pathlib.Path(out_dir) / f"qlearning_{tier}.npz", table, config, meta)
    note = dict(meta, command=f"python -m mjnav.agents.qlearning --tier {tier} --episodes {episodes} "
                              f"--seed {seed} --out {out_dir}",
                states_visited=int(np.count_nonzero(np.abs(table).sum(axis=1))), n_states=n_states(config))
    (path.parent / f"qlearning_{tier}.json").write_text(json.dumps(note, indent=2) + "\n")
    return path


def main(argv=None) -> int:
    """``python -m mjnav.agents.qlearning``: train and write a table."""
    parser = argparse.ArgumentParser(prog="python -m mjnav.agents.qlearning", description=train.__doc__.split("\n")[0])
    parser.add_argument("--tier", default="all", help="low, medium, high or all (default)")
    parser.add_argument("--episodes", type=int, default=1200, help="training episodes in total")
    parser.add_argument("--seed", type=int, default=0, help="seed of world draws and exploration")
    parser.add_argument("--out", default=str(WEIGHTS_DIR), help="output folder")
    args = parser.parse_args(argv)
    try:
        path = train(args.tier, args.episodes, args.seed, args.out)
    except MjnavError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
