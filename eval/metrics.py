"""Benchmark metrics: pure functions of a list of :class:`EpisodeRecord`.

Definitions (paper Sec. 4, Eqs. 3-4):

* Success Rate (%) = 100 * successes / episodes (Eq. 3). An episode succeeds when
  the robot reaches the goal before colliding, tipping over or timing out.
* SPL = (1/N) * sum_i S_i * L_i / max(P_i, L_i) (Eq. 4), where

  - L_i (``record.shortest_path_length``) is the shortest collision-free path on
    the episode's static map with obstacles inflated by the robot's footprint
    radius: an 8-connected Dijkstra on the inflated grid, then string pulling to
    an any-angle path so that grid zig-zag does not lengthen it, and never shorter
    than the straight start-goal line (:func:`mjnav.sim.planning.shortest_path_length`,
    computed once when the world is generated);
  - P_i (``record.path_length``) is the planar length the robot actually drove,
    summed from its pose every control step.

* Collision count: episodes that ended in a collision (paper Table 2). Tip-overs,
  stuck episodes (no progress for the tier's ``stuck_time_s``; v2 tiers) and
  timeouts are counted the same way.
* Navigation time (s): mean simulated time of the successful episodes (Table 2);
  NaN when no episode succeeded.
* Physics statistics (mjnav additions): the mean over episodes of each episode's
  maximum |roll| and |pitch| (degrees), mean wheel slip (m/s) and motor energy (J),
  over every episode whatever its outcome. Episodes whose statistic was not
  measured (NaN, e.g. records built by the training loop) are left out; NaN when
  no episode measured it.

Confidence intervals are percentile bootstraps over episodes with a fixed seed, so
the same records always give the same interval.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy import stats

from mjnav.eval.records import PHYSICS_STATS, EpisodeRecord

BOOTSTRAP_SAMPLES = 2000
"""Resamples for the bootstrap confidence intervals (mjnav choice)."""
BOOTSTRAP_SEED = 0
"""Seed of the bootstrap resampling, fixed so that intervals are reproducible."""


def _check(records: Sequence[EpisodeRecord]) -> Sequence[EpisodeRecord]:
    if len(records) == 0:
        raise ValueError("metrics need at least one episode record")
    return records


def success_indicators(records: Sequence[EpisodeRecord]) -> np.ndarray:
    """S_i per episode as 0/1 floats."""
    return np.array([1.0 if r.success else 0.0 for r in _check(records)])


def spl_terms(records: Sequence[EpisodeRecord]) -> np.ndarray:
    """Per-episode SPL terms S_i * L_i / max(P_i, L_i)."""
    terms = []
    for r in _check(records):
        if not r.success:
            terms.append(0.0)
            continue
        shortest = float(r.shortest_path_length)
        if not math.isfinite(shortest) or shortest <= 0:
            raise ValueError(f"episode with world seed {r.world_seed} succeeded but has L_i = {shortest}")
        terms.append(shortest / max(float(r.path_length), shortest))
    return np.array(terms)


def success_rate(records: Sequence[EpisodeRecord]) -> float:
    """Success Rate in percent (paper Eq. 3)."""
    return float(100.0 * success_indicators(records).mean())


def spl(records: Sequence[EpisodeRecord]) -> float:
    """Success weighted by Path Length (paper Eq. 4), in [0, 1]."""
    return float(spl_terms(records).mean())


def count_outcome(records: Sequence[EpisodeRecord], outcome: str) -> int:
    """Number of episodes that ended with ``outcome``."""
    return sum(1 for r in _check(records) if r.outcome == outcome)


def collision_count(records: Sequence[EpisodeRecord]) -> int:
    """Episodes that ended in a collision (paper Table 2, 'Collision Count')."""
    return count_outcome(records, "collision")


def timeout_count(records: Sequence[EpisodeRecord]) -> int:
    """Episodes that hit the step limit."""
    return count_outcome(records, "timeout")


def tipover_count(records: Sequence[EpisodeRecord]) -> int:
    """Episodes that ended with the robot tipped over."""
    return count_outcome(records, "tipped")


def stuck_count(records: Sequence[EpisodeRecord]) -> int:
    """Episodes that ended stuck: no progress for the tier's ``stuck_time_s`` (v2 tiers)."""
    return count_outcome(records, "stuck")


def mean_stat(records: Sequence[EpisodeRecord], name: str) -> float:
    """Mean over episodes of the physics statistic ``name`` (one of
    :data:`~mjnav.eval.records.PHYSICS_STATS`), skipping episodes that did not measure
    it (NaN); NaN when none did."""
    if name not in PHYSICS_STATS:
        raise ValueError(f"unknown physics statistic {name!r}; valid: {', '.join(PHYSICS_STATS)}")
    values = np.array([getattr(r, name) for r in _check(records)], float)
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else math.nan


def mean_navigation_time(records: Sequence[EpisodeRecord]) -> float:
    """Mean simulated time (s) of the successful episodes; NaN if none succeeded."""
    times = [r.time_s for r in _check(records) if r.success]
    return float(np.mean(times)) if times else math.nan


def mean_path_length(records: Sequence[EpisodeRecord]) -> float:
    """Mean driven path length P_i (m) over all episodes."""
    return float(np.mean([r.path_length for r in _check(records)]))


def bootstrap_ci(values: np.ndarray, level: float = 0.95, samples: int = BOOTSTRAP_SAMPLES,
                 seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of per-episode ``values``
    (``scipy.stats.bootstrap``).

    Episodes are resampled with replacement ``samples`` times using a generator
    seeded with ``seed``; returns the (lower, upper) percentiles for ``level``.
    """
    values = np.asarray(values, float)
    if values.size == 0:
        raise ValueError("bootstrap needs at least one value")
    if values.size == 1:
        # Every resample of a single episode is that episode (scipy needs two).
        return float(values[0]), float(values[0])
    result = stats.bootstrap((values,), np.mean, n_resamples=samples, confidence_level=level,
                             method="percentile", vectorized=True, rng=np.random.default_rng(seed))
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def success_rate_ci(records: Sequence[EpisodeRecord], level: float = 0.95) -> tuple[float, float]:
    """Bootstrap confidence interval of the Success Rate, in percent."""
    lo, hi = bootstrap_ci(success_indicators(records), level=level)
    return 100.0 * lo, 100.0 * hi


def spl_ci(records: Sequence[EpisodeRecord], level: float = 0.95) -> tuple[float, float]:
    """Bootstrap confidence interval of SPL."""
    return bootstrap_ci(spl_terms(records), level=level)


def aggregate(records: Sequence[EpisodeRecord]) -> dict:
    """Every metric of one agent on one episode set, as a plain-JSON dict."""
    _check(records)
    return {
        "episodes": len(records),
        "success_rate": success_rate(records),
        "success_rate_ci95": list(success_rate_ci(records)),
        "spl": spl(records),
        "spl_ci95": list(spl_ci(records)),
        "collisions": collision_count(records),
        "timeouts": timeout_count(records),
        "tipovers": tipover_count(records),
        "stuck": stuck_count(records),
        "navigation_time_s": mean_navigation_time(records),
        "mean_path_length_m": mean_path_length(records),
        # Means of per-episode physics statistics (NaN: no episode measured them).
        "mean_max_roll_deg": mean_stat(records, "max_roll_deg"),
        "mean_max_pitch_deg": mean_stat(records, "max_pitch_deg"),
        "mean_wheel_slip_m_s": mean_stat(records, "wheel_slip"),
        "mean_energy_j": mean_stat(records, "energy_j"),
    }


def across_seeds(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high) of one score measured once per training seed: Student's t
    interval of the mean over seeds (``scipy.stats.t``), the spread a reader would
    see retraining with another seed. Needs at least two seeds."""
    x = np.asarray(values, dtype=float)
    if x.ndim != 1 or x.size < 2 or not np.isfinite(x).all():
        raise ValueError(f"need at least two finite per-seed values, got {values!r}")
    mean = float(x.mean())
    sem = float(x.std(ddof=1) / math.sqrt(x.size))
    if sem == 0.0:
        return mean, mean, mean
    low, high = stats.t.interval(level, df=x.size - 1, loc=mean, scale=sem)
    return mean, float(low), float(high)
