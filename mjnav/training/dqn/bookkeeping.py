"""Per-episode bookkeeping of the training loop: which episodes a collector batch
ends, and the row of scalars each one logs."""

from __future__ import annotations

import math

import numpy as np

from mjnav.eval.metrics import spl
from mjnav.eval.records import EpisodeRecord
from mjnav.sim.tiers import TierSpec
from mjnav.tasks.spaces import OUTCOME_FLAGS
from mjnav.training.dqn.checkpoint import Progress
from mjnav.training.dqn.config import DQNConfig
from mjnav.training.dqn.shaping import TASK_REWARD_KEY

EPISODE_SCALARS = ("return", "length", "success", "collision", "tipped", "stuck", "timeout", "spl", "epsilon",
                   "frames")
"""Scalars logged once per finished episode."""


def episode_row(nxt, i: int, t: int, spec: TierSpec, episode_return: float, length: int) -> dict:
    """Return, length, outcome flags and SPL of the episode that world ``i`` ends at time ``t``
    of the batch's ``next`` TensorDict.

    The outcome is the first flag of :data:`OUTCOME_FLAGS` that is set (``stuck``
    included), else ``timeout``; a flag the batch lacks counts as unset. The record's
    physics statistics are not measured here (the batch carries none): NaN."""
    keys = nxt.keys()
    flags = {name: name in keys and bool(nxt[name][i, t, 0]) for name in OUTCOME_FLAGS}
    record = EpisodeRecord(
        tier=spec.name, tier_version=spec.version, world_seed=-1,  # the batch does not say; SPL does not need it
        agent="dqn", outcome=next((name for name in OUTCOME_FLAGS if flags[name]), "timeout"), steps=length,
        time_s=length * spec.control_dt, path_length=float(nxt["path_length"][i, t, 0]),
        shortest_path_length=float(nxt["shortest_path_length"][i, t, 0]), straight_line=math.nan,
        episode_return=episode_return)
    return {"return": episode_return, "length": length, **flags, "timeout": not any(flags.values()),
            "spl": spl([record])}


class EpisodeCounter:
    """Return and length of the episode in progress in each world; logs each one that ends."""

    def __init__(self, cfg: DQNConfig, specs: list[TierSpec]):
        """Counters for ``cfg.num_envs`` worlds, world i of tier ``specs[i]``, all at the start of an episode."""
        self.cfg, self.specs = cfg, specs
        self.returns = np.zeros(cfg.num_envs)
        self.lengths = np.zeros(cfg.num_envs, dtype=np.int64)

    def count(self, nxt, state: Progress, epsilon: float, logger, bar) -> tuple[bool, bool]:
        """Log every episode that ends in the batch ``nxt`` (world, time), in time order,
        up to ``cfg.episodes``; returns whether a validation and a checkpoint are due."""
        cfg = self.cfg
        # The task's reward (a training reward, if any, keeps it under task_reward).
        rewards = nxt[TASK_REWARD_KEY if TASK_REWARD_KEY in nxt.keys() else "reward"][..., 0].numpy()
        dones = nxt["done"][..., 0].numpy()
        eval_due = ckpt_due = False
        for t in range(rewards.shape[1]):
            self.returns += rewards[:, t]
            self.lengths += 1
            for i in np.flatnonzero(dones[:, t]):
                if state.episodes >= cfg.episodes:
                    continue  # episodes past the target are not counted
                state.episodes += 1
                k = state.episodes
                row = episode_row(nxt, i, t, self.specs[i], float(self.returns[i]), int(self.lengths[i]))
                row.update(epsilon=epsilon, frames=state.frames)
                for name in EPISODE_SCALARS:
                    logger.log_scalar(name, float(row[name]), step=k)
                state.history["returns"].append(row["return"])
                state.history["successes"].append(row["success"])
                self.returns[i] = 0.0
                self.lengths[i] = 0
                eval_due |= k % cfg.eval_every == 0 or k == cfg.episodes
                # The first episode is checkpointed too: a run killed early can still resume.
                ckpt_due |= k % cfg.checkpoint_every == 0 or k == cfg.episodes or k == 1
                bar.update(1)
        return eval_due, ckpt_due
