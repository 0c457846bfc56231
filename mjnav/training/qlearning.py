"""Training of the tabular Q-learning baseline (the policy is :mod:`mjnav.agents.qlearning`).

One-step Q-learning with an epsilon-greedy behaviour policy on the environment's
own reward (paper Eq. 1) and discount (0 on goal, collision or tip-over; 1 on
timeout), on training world seeds only. Tier ``all`` trains one table over all
three tiers, cycling through them episode by episode (how the shipped
``qlearning_all`` table was made).

Command line: ``mjnav train --agent qlearning --tier all --episodes 800 --seed 0 --out agents/weights``.
"""

from __future__ import annotations

import io
import json
import pathlib
import sys
import time
from dataclasses import asdict

import numpy as np
from tqdm import tqdm

from mjnav.agents.qlearning import QLearningConfig, discretise, n_states
from mjnav.envs.dm import make_env
from mjnav.errors import MjnavError
from mjnav.io import write_bytes_atomic
from mjnav.sim.tiers import expand_tiers
from mjnav.tasks.spaces import N_ACTIONS


def save_table(path, table: np.ndarray, config: QLearningConfig, meta: dict) -> pathlib.Path:
    """Write the table and its discretisation to an ``.npz`` file, atomically."""
    buffer = io.BytesIO()
    np.savez(buffer, table=table, config=json.dumps(asdict(config)), meta=json.dumps(meta))
    return write_bytes_atomic(path, buffer.getvalue())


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
      config: the discretisation and learning hyperparameters.

    Returns the path of the table file.
    """
    tiers = tuple(expand_tiers(tier))
    if not isinstance(episodes, int) or episodes <= 0:
        raise MjnavError(f"episodes must be a positive integer, got {episodes!r}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x51]))
    envs = [make_env(t, seed=seed + k) for k, t in enumerate(tiers)]
    table = np.zeros((n_states(config), N_ACTIONS))
    epsilon = config.epsilon_start
    started = time.time()
    outcomes: dict[str, int] = {}
    returns = []
    bar = tqdm(total=episodes, desc=f"qlearning {tier}", unit="ep", file=sys.stderr, disable=not progress)
    for episode in range(episodes):
        env = envs[episode % len(envs)]
        timestep = env.reset()
        s = discretise(timestep.observation["state"], config)
        total = 0.0
        while not timestep.last():
            a = int(rng.integers(N_ACTIONS)) if rng.random() < epsilon else int(np.argmax(table[s]))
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
        bar.update(1)
        bar.set_postfix(eps=f"{epsilon:.2f}", ret=f"{np.mean(returns[-50:]):.0f}")
    bar.close()
    wall = time.time() - started
    meta = {"tier": tier, "episodes": episodes, "seed": seed, "wall_time_s": round(wall, 1),
            "final_epsilon": epsilon, "outcomes": outcomes,
            "mean_return_last_100": float(np.mean(returns[-100:]))}
    path = save_table(pathlib.Path(out_dir) / f"qlearning_{tier}.npz", table, config, meta)
    note = dict(meta, command=f"mjnav train --agent qlearning --tier {tier} --episodes {episodes} "
                              f"--seed {seed} --out {out_dir}",
                states_visited=int(np.count_nonzero(np.abs(table).sum(axis=1))), n_states=n_states(config))
    # Key order as written, like the shipped note (write_json_atomic would sort the keys).
    write_bytes_atomic(path.parent / f"qlearning_{tier}.json", (json.dumps(note, indent=2) + "\n").encode())
    return path
