"""Episode records: what metrics need to know about one finished episode.

Plain data with no torch import, so :mod:`mjnav.eval.metrics` stays pure. The loop
that produces records is :func:`mjnav.eval.rollout.run_episode`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

NOT_MEASURED = math.nan
"""The value of a physics statistic a record's producer did not measure (the training
loop's records, built from TorchRL batches, carry none); metrics skip it."""
PHYSICS_STATS = ("max_roll_deg", "max_pitch_deg", "wheel_slip", "energy_j")
"""The per-episode physics statistics (``Navigate.episode_stats``), as record fields."""


@dataclass(frozen=True)
class EpisodeRecord:
    """What metrics need to know about one finished episode."""

    tier: str
    tier_version: str
    world_seed: int
    agent: str
    # success | collision | tipped | stuck | timeout | diverged (MuJoCo reported an invalid state)
    outcome: str
    steps: int
    time_s: float  # simulated time, steps * control_dt
    path_length: float  # P_i: planar length actually driven, m
    shortest_path_length: float  # L_i: smoothed shortest path on the inflated static map, m
    straight_line: float  # Euclidean start-goal distance, m
    episode_return: float
    # Physics statistics of the episode (``Navigate.episode_stats``); NaN: not measured.
    max_roll_deg: float = NOT_MEASURED  # largest |roll| at a control step, degrees
    max_pitch_deg: float = NOT_MEASURED  # largest |pitch| at a control step, degrees
    wheel_slip: float = NOT_MEASURED  # mean tyre slip speed over control steps and both wheels, m/s
    energy_j: float = NOT_MEASURED  # motors' energy, sum of |torque x wheel speed| dt, J

    @property
    def success(self) -> bool:
        """S_i of paper Eq. 3/4."""
        return self.outcome == "success"

    def to_dict(self) -> dict:
        """Plain-JSON form (an unmeasured statistic is NaN; the bench writes it as null)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "EpisodeRecord":
        """The record of a :meth:`to_dict` dict, or of one read back from the bench's JSON:
        a physics statistic that is null or absent (records written before they
        existed) is NaN, not measured. Unknown keys raise ValueError."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"episode record has unknown field(s) {', '.join(unknown)}")
        values = dict(data)
        for name in PHYSICS_STATS:
            value = values.get(name)
            values[name] = NOT_MEASURED if value is None else float(value)
        return cls(**values)
