"""Metrics against hand-computed values (paper Eqs. 3-4)."""

import math

import numpy as np
import pytest

from mjnav.eval import metrics
from mjnav.eval.records import EpisodeRecord
from mjnav.sim.planning import build_static_map, shortest_path_length


def record(outcome, path_length, shortest, steps=100, seed=0, **stats):
    return EpisodeRecord(tier="low", tier_version="v1", world_seed=seed, agent="test", outcome=outcome,
                         steps=steps, time_s=steps * 0.1, path_length=path_length,
                         shortest_path_length=shortest, straight_line=shortest, episode_return=0.0, **stats)


RECORDS = [
    record("success", 12.0, 10.0, steps=150),  # SPL term 10/12
    record("success", 8.0, 10.0, steps=90),  # drove less than L (goal radius): term 10/10 = 1
    record("collision", 3.0, 10.0, steps=40),
    record("timeout", 30.0, 10.0, steps=500),
    record("tipped", 5.0, 10.0, steps=60),
]


def test_success_rate_and_counts():
    assert metrics.success_rate(RECORDS) == pytest.approx(40.0)
    assert metrics.collision_count(RECORDS) == 1
    assert metrics.timeout_count(RECORDS) == 1
    assert metrics.tipover_count(RECORDS) == 1
    assert metrics.mean_navigation_time(RECORDS) == pytest.approx((15.0 + 9.0) / 2)
    assert metrics.mean_path_length(RECORDS) == pytest.approx((12 + 8 + 3 + 30 + 5) / 5)


def test_spl_hand_computed():
    # (1/N) sum S_i L_i / max(P_i, L_i) = (10/12 + 1 + 0 + 0 + 0) / 5
    assert metrics.spl(RECORDS) == pytest.approx((10 / 12 + 1.0) / 5)


def test_spl_around_a_wall_uses_the_detour_not_the_straight_line():
    # A wall x in [-0.1, 0.1], y in [-2, 5] (touching the arena's top edge) between
    # start (-2, 2) and goal (2, 2). Straight line: 4 m. The robot (radius 0.3) must
    # go round the wall's lower end: tangents from start and goal to the 0.3 m
    # rounded corners at (+-0.1, -2), two 60.7 degree arcs and the 0.2 m flat end:
    # 2 * 4.418 + 2 * 0.318 + 0.2 = 9.67 m by hand.
    static_map = build_static_map([(0.0, 1.5, 0.0, 0.1, 3.5)], [], 5.0, 0.1)
    shortest = shortest_path_length(static_map, (-2.0, 2.0), (2.0, 2.0), 0.3)
    assert shortest > 4.0 * 2
    assert 9.6 < shortest < 9.67 * 1.03  # string pulling on the grid stays within 3%
    # A robot that drove 11 m succeeds with SPL L/P; one that "drove" the straight
    # line would be capped at 1, never above.
    assert metrics.spl([record("success", 11.0, shortest)]) == pytest.approx(shortest / 11.0)
    assert metrics.spl([record("success", 4.0, shortest)]) == pytest.approx(1.0)
    # With nothing in the way L is the straight line.
    open_map = build_static_map([], [], 5.0, 0.1)
    assert shortest_path_length(open_map, (-2.0, 2.0), (2.0, 2.0), 0.3) == pytest.approx(4.0)


def test_no_success_gives_nan_time_and_zero_spl():
    recs = [record("collision", 3.0, 10.0), record("timeout", 20.0, 10.0)]
    assert metrics.spl(recs) == 0.0
    assert math.isnan(metrics.mean_navigation_time(recs))
    agg = metrics.aggregate(recs)
    assert agg["success_rate"] == 0.0 and agg["success_rate_ci95"] == [0.0, 0.0]


def test_bootstrap_ci_is_seeded_and_brackets_the_estimate():
    recs = [record("success" if i % 3 else "collision", 12.0, 10.0, seed=i) for i in range(60)]
    lo, hi = metrics.success_rate_ci(recs)
    assert (lo, hi) == metrics.success_rate_ci(recs)
    assert lo < metrics.success_rate(recs) < hi
    assert 0.0 <= lo and hi <= 100.0
    slo, shi = metrics.spl_ci(recs)
    assert slo < metrics.spl(recs) < shi


def test_aggregate_keys_and_empty_input():
    agg = metrics.aggregate(RECORDS)
    assert agg["episodes"] == 5
    assert set(agg) >= {"success_rate", "spl", "collisions", "timeouts", "tipovers", "stuck", "navigation_time_s",
                        "mean_path_length_m", "success_rate_ci95", "spl_ci95", "mean_max_roll_deg",
                        "mean_max_pitch_deg", "mean_wheel_slip_m_s", "mean_energy_j"}
    assert (agg["collisions"], agg["timeouts"], agg["tipovers"], agg["stuck"]) == (1, 1, 1, 0)
    with pytest.raises(ValueError):
        metrics.aggregate([])
    assert np.isfinite(agg["spl"])


def test_stuck_is_a_failure_counted_on_its_own():
    recs = [*RECORDS, record("stuck", 0.4, 10.0, steps=101)]
    assert metrics.stuck_count(recs) == 1 and metrics.stuck_count(RECORDS) == 0
    assert metrics.success_rate(recs) == pytest.approx(200 / 6)
    assert metrics.spl(recs) == pytest.approx((10 / 12 + 1.0) / 6)  # a stuck episode scores 0
    agg = metrics.aggregate(recs)
    assert (agg["collisions"], agg["tipovers"], agg["stuck"], agg["timeouts"]) == (1, 1, 1, 1)


def test_physics_means_skip_unmeasured_episodes():
    measured = [record("success", 12.0, 10.0, max_roll_deg=2.0, max_pitch_deg=4.0, wheel_slip=0.02, energy_j=300.0),
                record("stuck", 1.0, 10.0, max_roll_deg=6.0, max_pitch_deg=8.0, wheel_slip=0.30, energy_j=500.0)]
    unmeasured = record("collision", 3.0, 10.0)  # the training loop's records: NaN, not measured
    assert math.isnan(unmeasured.energy_j) and math.isnan(unmeasured.max_roll_deg)
    agg = metrics.aggregate([*measured, unmeasured])
    assert agg["mean_max_roll_deg"] == pytest.approx(4.0)
    assert agg["mean_max_pitch_deg"] == pytest.approx(6.0)
    assert agg["mean_wheel_slip_m_s"] == pytest.approx(0.16)
    assert agg["mean_energy_j"] == pytest.approx(400.0)
    none = metrics.aggregate([unmeasured])
    assert all(math.isnan(none[k]) for k in ("mean_max_roll_deg", "mean_max_pitch_deg", "mean_wheel_slip_m_s",
                                             "mean_energy_j"))
    assert none["collisions"] == 1 and none["spl"] == 0.0  # the other metrics are unaffected
    with pytest.raises(ValueError):
        metrics.mean_stat(measured, "speed")


def test_bootstrap_matches_a_hand_written_percentile_bootstrap():
    """scipy's percentile bootstrap resamples exactly as the hand-written one it replaced
    (same generator, same draws): the intervals agree to rounding."""
    values = np.array([1.0 if i % 3 else 0.0 for i in range(50)]) * np.linspace(0.5, 1.0, 50)
    rng = np.random.default_rng(metrics.BOOTSTRAP_SEED)
    idx = rng.integers(0, values.size, size=(metrics.BOOTSTRAP_SAMPLES, values.size))
    expected = np.quantile(values[idx].mean(axis=1), [0.025, 0.975])
    assert np.allclose(metrics.bootstrap_ci(values), expected, rtol=0, atol=1e-12)


def test_bootstrap_of_one_episode_is_that_episode():
    assert metrics.bootstrap_ci(np.array([0.7])) == (0.7, 0.7)


def test_across_seeds_is_the_t_interval_of_the_seed_means():
    from mjnav.eval.metrics import across_seeds

    mean, low, high = across_seeds([80.0, 85.0, 90.0])
    assert mean == 85.0
    # t(0.975, 2) = 4.3027; sem = 5 / sqrt(3)
    assert (high - mean) == pytest.approx(4.302653 * 5 / 3 ** 0.5, rel=1e-5)
    assert low == pytest.approx(2 * mean - high)
    assert across_seeds([0.5, 0.5]) == (0.5, 0.5, 0.5)
    with pytest.raises(ValueError):
        across_seeds([1.0])
