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

Only the policy side lives here; the trainer is :mod:`mjnav.training.qlearning`.
Train a table over all three tiers (cycling episode by episode) and ship it with::

    mjnav train --agent qlearning --tier all --episodes 800 --seed 0 --out agents/weights

which writes ``agents/weights/qlearning_all.npz`` and the note
``qlearning_all.json`` (command, seed, wall time, outcomes). :func:`table_path`
prefers a tier-specific ``qlearning_<tier>.npz`` when one is shipped.
"""

from __future__ import annotations

import hashlib
import json
import math
import pathlib
from dataclasses import dataclass

import numpy as np

from mjnav.agents.contract import DiscretePolicy
from mjnav.errors import MjnavError
from mjnav.tasks.spaces import N_ACTIONS, STATE_HEADING_ERROR

WEIGHTS_DIR = pathlib.Path(__file__).resolve().parent / "weights"
"""Where the shipped tables live."""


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
    heading = float(state[STATE_HEADING_ERROR]) * math.pi
    return index * (len(config.heading_edges) + 1) + int(np.searchsorted(config.heading_edges, heading))


class QLearningAgent(DiscretePolicy):
    """Greedy policy of a trained Q-table."""

    def __init__(self, table: np.ndarray, config: QLearningConfig = QLearningConfig()):
        super().__init__()
        if table.shape != (n_states(config), N_ACTIONS):
            raise MjnavError(f"Q-table has shape {table.shape}, expected {(n_states(config), N_ACTIONS)}")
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
            return int(self._rng.integers(N_ACTIONS))
        return int(np.argmax(self.table[discretise(state, self.config)]))


def load_table(path) -> QLearningAgent:
    """Load a table written by :func:`mjnav.training.qlearning.save_table` as a policy."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise MjnavError(f"Q-learning table {path} does not exist; train one with "
                         f"`mjnav train --agent qlearning --tier all`")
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
