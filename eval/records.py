"""Episode records: what metrics need to know about one finished episode.

Plain data with no torch import, so :mod:`mjnav.eval.metrics` stays pure. The loop
that produces records is :func:`mjnav.eval.rollout.run_episode`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class EpisodeRecord:
    """What metrics need to know about one finished episode."""

    tier: str
    tier_version: str
    world_seed: int
    agent: str
    outcome: str  # success | collision | tipped | timeout | diverged (MuJoCo reported an invalid state)
    steps: int
    time_s: float  # simulated time, steps * control_dt
    path_length: float  # P_i: planar length actually driven, m
    shortest_path_length: float  # L_i: smoothed shortest path on the inflated static map, m
    straight_line: float  # Euclidean start-goal distance, m
    episode_return: float

    @property
    def success(self) -> bool:
        """S_i of paper Eq. 3/4."""
        return self.outcome == "success"

    def to_dict(self) -> dict:
        """Plain-JSON form."""
        return asdict(self)
