"""Greedy validation while training, on the validation worlds of several tiers.

The worlds are the first episodes of each tier's published validation set
(``eval/episode_sets/<tier>-<version>.validation.json``, fingerprinted like the
held-out sets, from seeds disjoint from training and from the held-out benchmark
sets, which training never reads); episodes run through
:func:`mjnav.eval.rollout.run_episode` and are scored by :mod:`mjnav.eval.metrics`,
exactly as the benchmark scores them.
"""

from __future__ import annotations

from collections import Counter

from mjnav.envs.dm import make_env
from mjnav.eval.episodes import load_episode_set
from mjnav.eval.metrics import spl, success_rate
from mjnav.eval.rollout import run_episode


class Validator:
    """Greedy evaluation of a policy on fixed validation worlds of several tiers."""

    def __init__(self, tiers, episodes: int, observations=()):
        """One env per tier over its first ``episodes`` validation worlds (fingerprints
        checked), with the optional observation blocks the policy reads."""
        self.episodes = episodes
        self.outcomes: dict[str, dict[str, int]] = {}
        """{tier: {outcome: episodes}} of the last :meth:`run` (success, collision, stuck, ...)."""
        self.sets = {tier: load_episode_set(tier, episodes, split="validation") for tier in tiers}
        # world_seeds cycle, so every round replays the same worlds.
        self._envs = {tier: make_env(tier, seed=0, world_seeds=list(s.seeds), perception=observations)
                      for tier, s in self.sets.items()}

    def run(self, actor) -> dict[str, tuple[float, float]]:
        """{tier: (success rate as a fraction, SPL)} of the policy ``actor``, in eval mode for the run."""
        was_training = actor.training
        actor.eval()
        try:
            results = {}
            for tier, env in self._envs.items():
                records = [run_episode(env, actor, "dqn") for _ in range(self.episodes)]
                # The training log keeps SR as a fraction, on SPL's 0-1 scale; metrics gives percent.
                results[tier] = (success_rate(records) / 100.0, spl(records))
                self.outcomes[tier] = dict(Counter(r.outcome for r in records))
            return results
        finally:
            actor.train(was_training)
