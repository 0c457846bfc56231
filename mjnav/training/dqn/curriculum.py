"""The curriculum of a DQN run on a tier mixture (``DQNConfig.curriculum``).

Stage k trains on the first k + 1 tiers of the mixture, easiest first: low; low and
medium; low, medium and high (more static obstacles, more and faster movers,
rougher terrain at each step). After each greedy validation, the run moves to the
next stage when the mean validation success rate over the tiers of its current stage
reaches ``curriculum_threshold``. Validation always covers every tier, and ``best.pt``
keeps the best mean SPL over all of them, so the curriculum never changes what a
run is selected on. The stage is part of the checkpoint; moving on rebuilds the
collector on the new stage's worlds (the episodes in flight are dropped from the
log, as at a resume).
"""

from __future__ import annotations

import numpy as np

from mjnav.sim.tiers import resolve_tier
from mjnav.training.dqn.config import DQNConfig, curriculum_stages, world_tiers


def stage_tiers(cfg: DQNConfig, stage: int) -> list[str]:
    """The tier names (``low``, ``medium``, ``high``) a stage trains on."""
    return list(dict.fromkeys(resolve_tier(t).name for t in world_tiers(cfg, stage)))


def next_stage(cfg: DQNConfig, stage: int, validation: dict) -> int:
    """The stage after a validation ``{tier: (SR as a fraction, SPL)}``: ``stage + 1`` when the
    mean success over the stage's tiers reaches the threshold (and a later stage exists)."""
    if not cfg.curriculum or stage >= curriculum_stages(cfg) - 1:
        return stage
    names = set(stage_tiers(cfg, stage))
    rates = [sr for tier, (sr, _spl) in validation.items() if resolve_tier(tier).name in names]
    if rates and float(np.mean(rates)) >= cfg.curriculum_threshold:
        return stage + 1
    return stage
