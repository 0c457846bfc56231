"""Greedy validation while training, on the validation worlds of several tiers.

The worlds are :func:`mjnav.eval.episodes.validation_seeds` (disjoint from the
training seeds and from the held-out benchmark sets); episodes run through
:func:`mjnav.eval.rollout.run_episode` and are scored by :mod:`mjnav.eval.metrics`,
exactly as the benchmark scores them.
"""

from __future__ import annotations

from mjnav.envs.dm import make_env
from mjnav.eval.episodes import validation_seeds
from mjnav.eval.metrics import spl, success_rate
from mjnav.eval.rollout import run_episode


class Validator:
    """Greedy evaluation of a policy on fixed validation worlds of several tiers."""

    def __init__(self, tiers, episodes: int):
        """One env per tier over its first ``episodes`` validation worlds."""
        self.episodes = episodes
        # world_seeds cycle, so every round replays the same worlds.
        self._envs = {tier: make_env(tier, seed=0, world_seeds=validation_seeds(tier, episodes))
                      for tier in tiers}

    def run(self, actor) -> dict[str, tuple[float, float]]:
        """{tier: (success rate as a fraction, SPL)} of ``actor``, in eval mode for the run."""
        was_training = actor.training
        actor.eval()
        try:
            results = {}
            for tier, env in self._envs.items():
                records = [run_episode(env, actor, "dqn") for _ in range(self.episodes)]
                # The training log keeps SR as a fraction, on SPL's 0-1 scale; metrics gives percent.
                results[tier] = (success_rate(records) / 100.0, spl(records))
            return results
        finally:
            actor.train(was_training)
