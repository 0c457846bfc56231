"""Shared helpers for the tier battery."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjnav.sim.tiers import TIER_IDS

TIER_NAMES = tuple(TIER_IDS)
"""Every published tier version: the battery runs on all of them."""
EMPTY = dict(n_static=0, n_moving=0, n_debris_patches=0, n_passages=0, n_chicanes=0)
FLAT = dict(terrain_amplitude=0.0, flat_terrain=True)
"""Flat ground on any tier version (v2 features flattened as well)."""


def place_robot(env, x: float, y: float, yaw: float, settle_steps: int = 5):
    """Put the robot at (x, y, yaw) resting on the terrain, then let it settle."""
    task = env.task
    data = env.physics.data.ptr
    model = env.physics.model.ptr
    adr = task._qpos_adr
    z = float(task.world.terrain_height(np.array([x, y]))) + 0.2
    data.qpos[adr:adr + 7] = [x, y, z, math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
    data.qvel[:] = 0
    mujoco.mj_forward(model, data)
    ts = None
    for _ in range(settle_steps):
        ts = env.step(3)
    return ts


def place_box(env, slot: int, x: float, y: float, half: float):
    """Move static box slot ``slot`` to (x, y) with square half-size ``half``."""
    model = env.physics.model.ptr
    gid = env.physics.bind(env.task.arena._boxes[slot]).element_id
    model.geom_pos[gid, :2] = [x, y]
    model.geom_size[gid, :2] = [half, half]
    model.geom_quat[gid] = [1, 0, 0, 0]
    model.geom_rbound[gid] = float(np.linalg.norm(model.geom_size[gid]))
    model.geom_aabb[gid, 3:] = model.geom_size[gid]
