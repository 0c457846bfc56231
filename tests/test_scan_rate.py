"""The ``scan_rate`` block: each pooled bin's range rate from the robot's own LiDAR,
with the robot's turn taken out."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mjnav
from mjnav.errors import MjnavError
from mjnav.sim.tiers import get_tier
from mjnav.tasks.perception import POOL_BINS, SCAN_RATE_SCALE, SCAN_RATE_STEPS, Perception
from mjnav.tasks.spaces import LEFT

SPEC = get_tier("low-v1")
BEAMS = SPEC.lidar.beams


def _observe(blocks, scan, yaw=0.0):
    return blocks.observe(None, np.zeros(3), yaw, 0.0, 0.0, (0, 0, 0), (0, 0), scan=scan)["scan_rate"]


def _scan(obstacles):
    """A scan reading max range but at {beam: range}."""
    scan = np.full(BEAMS, SPEC.lidar.max_range, np.float32)
    for beam, r in obstacles.items():
        scan[beam % BEAMS] = r
    return scan


def test_an_approaching_obstacle_reads_its_closing_speed():
    blocks = Perception(SPEC, ("scan_rate",))
    blocks.reset(None)
    assert blocks.shapes["scan_rate"] == (POOL_BINS,) and blocks.bounds["scan_rate"] == (-1.0, 1.0)
    assert not _observe(blocks, _scan({0: 3.0})).any()  # a reset reads 0
    # 0.05 m closer each step (0.5 m/s) in bin 0, a still obstacle in bin 6.
    rates = [_observe(blocks, _scan({0: 3.0 - 0.05 * k, 90: 2.0})) for k in range(1, 6)]
    expected = -0.5 / SCAN_RATE_SCALE
    for rate in rates:
        assert rate[0] == pytest.approx(expected, rel=1e-5)
    # Bin 6 saw its obstacle appear at the first step (6 m -> 2 m) and holds still after.
    assert rates[0][6] < 0 and rates[SCAN_RATE_STEPS][6] == 0.0
    assert not np.delete(rates[-1], [0, 6]).any()
    # A new episode starts from 0 again.
    blocks.reset(None)
    assert not _observe(blocks, _scan({0: 1.0})).any()


def test_turning_on_the_spot_reads_zero_against_still_obstacles():
    blocks = Perception(SPEC, ("scan_rate",))
    blocks.reset(None)
    world = {40: 2.0, 100: 1.2, 200: 3.5, 330: 0.8}  # beam -> range at yaw 0
    for k in range(8):
        turn = k * 7  # degrees CCW: an obstacle at beam b now reads at beam b - turn
        scan = _scan({b - turn: r for b, r in world.items()})
        rate = _observe(blocks, scan, yaw=math.radians(turn) if k % 2 else math.radians(turn) - 2 * math.pi)
        assert not rate.any(), k


def test_the_rate_is_clipped_and_needs_whole_bins():
    blocks = Perception(SPEC, ("scan_rate",))
    blocks.reset(None)
    _observe(blocks, _scan({}))
    assert _observe(blocks, _scan({0: 0.2}))[0] == -1.0  # 5.8 m in 0.1 s
    with pytest.raises(MjnavError, match="scan_rate needs a beam count divisible by 24"):
        Perception(get_tier("low-v1", lidar={"beams": 100}), ("scan_rate",))


def test_turning_in_a_mover_free_world_mostly_reads_zero():
    env = mjnav.make_env("medium-v1", seed=5, perception=("scan_rate",), n_moving=0, max_steps=30)
    ts = env.reset()
    assert not ts.observation["scan_rate"].any()
    for action in [LEFT] * 10:
        ts = env.step(action)
    turning = ts.observation["scan_rate"]
    assert np.all(np.abs(turning) <= 1.0)
    assert np.mean(turning == 0.0) > 0.7  # turning on the spot: still obstacles mostly read 0


def test_the_block_is_the_same_bit_for_bit_from_the_same_seed():
    def run():
        env = mjnav.make_env("high-v1", seed=7, perception=("scan_rate",), max_steps=15)
        out = [env.reset().observation["scan_rate"].copy()]
        for action in [0, 0, LEFT, 0, 0, 2, 0, 0, 0, 0]:
            out.append(env.step(action).observation["scan_rate"].copy())
        out.append(env.reset().observation["scan_rate"].copy())  # the next episode starts at 0
        return np.stack(out)

    first, second = run(), run()
    assert first.tobytes() == second.tobytes()
    assert first[1:-1].any() and not first[-1].any()
