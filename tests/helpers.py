"""Shared helpers for the tier battery and the reliability tests."""

from __future__ import annotations

import math
import textwrap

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


def plugin(tmp_path, name: str, body: str, on_load: str = "") -> str:
    """Write a plug-in agent ``make_policy`` (``NAME.py`` in ``tmp_path``) whose step runs
    ``body`` (``td`` in, ``td`` out; ``self.steps`` counts the calls) and whose factory
    runs ``on_load`` first; its ``PATH:make_policy`` name."""
    path = tmp_path / f"{name}.py"
    path.write_text(textwrap.dedent("""\
        import ctypes, os, signal, sys, time
        import torch

        class Policy:
            steps = 0

            def __call__(self, td):
                self.steps += 1
        {body}
                return td

        def make_policy():
        {on_load}
            return Policy()
        """).format(body=textwrap.indent(textwrap.dedent(body), " " * 8),
                    on_load=textwrap.indent(textwrap.dedent(on_load), " " * 4) or "    pass"))
    return f"{path}:make_policy"

