"""The ``local_map`` block: the static map A* plans on, sampled around the robot.

Checked against hand-made maps (a wall, a one-cell ledge, a patch of costly and of
untraversable ground) and against the world's own map: where each grid point lies, what
it reads, that no map cell inside the grid falls between its points, and that the block
is bit for bit the same for the same seed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

import mjnav
from mjnav.sim.planning import build_static_map
from mjnav.sim.tiers import get_tier
from mjnav.tasks.local_map import (COST_SCALE, LOCAL_MAP_AHEAD, LOCAL_MAP_GRID, LOCAL_MAP_SIZE, LOCAL_MAP_SPACING,
                                   LOCAL_MAP_WINDOW, LocalMap)
from mjnav.tasks.perception import Perception
from mjnav.tasks.spaces import FORWARD, LEFT

G = LOCAL_MAP_GRID


class _World:
    def __init__(self, static_map):
        self.static_map = static_map


def _map(cost=None, blocked=None, walls=((2.0, 0.0, 0.0, 0.1, 1.0),)):
    # A 10 x 10 m arena of 0.1 m cells; by default a wall along x = 2 (0.2 m thick, y from -1 to 1).
    return build_static_map(list(walls), [], 5.0, 0.1, blocked, cost)


def _entry(ahead: float, left: float) -> int:
    i = round((ahead - LOCAL_MAP_AHEAD) / LOCAL_MAP_SPACING + (G - 1) / 2)
    j = round(left / LOCAL_MAP_SPACING + (G - 1) / 2)
    return i * G + j


def _reset(static_map) -> LocalMap:
    lm = LocalMap()
    lm.reset(_World(static_map))
    return lm


def test_grid_layout_rows_ahead_columns_left():
    lm = LocalMap()
    off = lm.grid_offsets
    assert off.shape == (G * G, 2) and LOCAL_MAP_SIZE == G * G
    assert off[0].tolist() == pytest.approx([LOCAL_MAP_AHEAD - (G - 1) / 2 * LOCAL_MAP_SPACING,
                                             -(G - 1) / 2 * LOCAL_MAP_SPACING])
    assert off[G - 1, 1] > off[0, 1] and off[G, 0] > off[0, 0]  # columns to the left, rows ahead
    # A robot at (1, 2) facing +y: "ahead" is +y and "left" is -x.
    np.testing.assert_allclose(lm.points(1.0, 2.0, math.pi / 2)[_entry(1.0, 0.5)], [0.5, 3.0], atol=1e-12)


def test_wall_ahead_reads_one_and_open_ground_zero():
    lm = _reset(_map())
    out = lm.observe(0.5, 0.0, 0.0)  # facing the wall, 1.4-1.6 m ahead
    assert out.shape == (LOCAL_MAP_SIZE,) and out.dtype == np.float32
    assert out[_entry(1.5, 0.0)] == 1.0 and out[_entry(1.25, 0.0)] == 1.0  # 0.25 m short of it: inside the window
    assert out[_entry(0.75, 0.0)] == 0.0 and out[_entry(0.0, 1.25)] == 0.0
    assert lm.observe(0.5, 0.0, math.pi).max() == 0.0  # turned away, the wall is behind the grid


def test_a_one_cell_ledge_shows_at_every_heading():
    # A line of untraversable cells one cell (0.1 m) wide across the robot's way.
    blocked = np.zeros((100, 100), bool)
    blocked[:, 61] = True  # x from 1.1 to 1.2
    cost = np.where(blocked, np.inf, 1.0)
    lm = _reset(_map(cost, blocked, walls=()))
    for yaw in np.linspace(-0.7, 0.7, 29):
        assert lm.observe(0.0, 0.0, float(yaw)).max() == 1.0, yaw


def test_cost_reads_extra_cost_and_untraversable_ground():
    cost = np.ones((100, 100))
    blocked = np.zeros((100, 100), bool)
    cost[50:60, 20:30] = 1.0 + 1.5  # a costly patch: x from -3 to -2, y from 0 to 1
    blocked[50:60, 40:50] = True    # untraversable: x from -1 to 0, y from 0 to 1
    cost[blocked] = np.inf
    lm = _reset(_map(cost, blocked))
    out = lm.observe(-2.5, -0.5, math.pi / 2)  # facing +y, the costly patch 0.5-1.5 m ahead
    assert out[_entry(1.0, 0.0)] == pytest.approx(1.5 / COST_SCALE) and out[_entry(0.0, 0.0)] == 0.0
    out = lm.observe(-0.5, -0.5, math.pi / 2)  # the untraversable patch
    assert out[_entry(1.0, 0.0)] == 1.0


def test_beyond_the_arena_reads_occupied():
    out = _reset(_map()).observe(4.6, 0.0, 0.0)  # 0.4 m from the east wall, facing it
    assert out[_entry(2.25, 0.0)] == 1.0 and out[_entry(2.25, 1.25)] == 1.0


def test_block_in_the_env_is_the_worlds_pooled_static_map():
    env = mjnav.make_env("high-v2", seed=5, perception=("local_map",), max_steps=30)
    ts = env.reset()
    sm = env.task.world.static_map
    value = np.clip((np.where(sm.occupancy, np.inf, sm.cost) - 1.0) / COST_SCALE, 0.0, 1.0)
    pooled = ndimage.maximum_filter(value, size=LOCAL_MAP_WINDOW, mode="nearest")
    lm = LocalMap()
    for step in range(30):
        x, y, yaw = (float(v) for v in env.task._obs["pose"][:3])
        rows, cols = sm.world_to_cells(lm.points(x, y, yaw))
        np.testing.assert_allclose(ts.observation["local_map"], pooled[rows, cols], rtol=1e-6)
        if ts.last():
            break
        ts = env.step(FORWARD if step % 3 else LEFT)
    assert Perception(get_tier("high-v2"), ("local_map",)).bounds["local_map"] == (0.0, 1.0)


def test_v1_shows_only_occupied_cells_and_bits_repeat():
    def run():
        env = mjnav.make_env("medium-v1", seed=2, perception=("local_map",), max_steps=20)
        out = [env.reset().observation["local_map"].copy()]
        for _ in range(20):
            out.append(env.step(FORWARD).observation["local_map"].copy())
        return np.stack(out)

    a, b = run(), run()
    assert a.tobytes() == b.tobytes()
    assert set(np.unique(a)) <= {0.0, 1.0}  # no terrain cost on v1
