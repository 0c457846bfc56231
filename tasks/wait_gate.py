"""A*'s wait test, held once: the A* agent and the ``action_mask`` block both call it.

The A* agent (``mjnav.agents.astar``) projects the LiDAR scan into the world with the
pose it is given and keeps the hits that lie more than ``STATIC_TOLERANCE`` from every
static obstacle of the episode's static map: those are moving obstacles
(:func:`moving_hits`). It waits (``stop``) exactly when one of them lies closer than
``WAIT_DISTANCE`` inside the front cone of half-angle ``WAIT_CONE``
(:func:`mover_ahead`); it never stops anywhere else.

The ``action_mask`` perception block (:func:`action_mask`) is that test as an action
mask: forward, left and right are always allowed, ``stop`` only where A* would wait.
An agent that declares it may stop only where the planner would. Nothing privileged:
it reads the robot's scan, its pose and the static map A* receives.
"""

from __future__ import annotations

import math

import numpy as np

from mjnav.sim.geometry import lidar_points, wrap_angle
from mjnav.tasks.spaces import N_ACTIONS, STOP

STATIC_TOLERANCE = 0.2
"""A LiDAR hit this close (m) to a static obstacle belongs to the static map (mjnav choice)."""
WAIT_DISTANCE = 0.7
"""Wait while a moving obstacle is closer than this (m) inside the front cone (mjnav choice)."""
WAIT_CONE = math.radians(35)
"""Half-angle (rad) of the front cone (mjnav choice)."""


def moving_hits(lidar: np.ndarray, pose: np.ndarray, static_map, max_range: float,
                tolerance: float = STATIC_TOLERANCE) -> np.ndarray:
    """(K, 2) world points of the scan's hits that lie more than ``tolerance`` from the
    static map's obstacles."""
    pts = lidar_points(lidar, pose, max_range)
    if len(pts) == 0:
        return pts
    rows, cols = static_map.world_to_cells(pts)
    return pts[static_map.clearance[rows, cols] > tolerance]


def mover_ahead(moving: np.ndarray, pose: np.ndarray, distance: float = WAIT_DISTANCE,
                cone: float = WAIT_CONE) -> bool:
    """Whether any of the ``moving`` points lies closer than ``distance`` to the robot at
    ``pose`` within ``cone`` of its heading: A*'s reason to wait."""
    if len(moving) == 0:
        return False
    rel = moving - pose[:2]
    dist = np.linalg.norm(rel, axis=1)
    bearing = np.abs(wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - pose[2]))
    return bool(np.any((dist < distance) & (bearing < cone)))


def action_mask(lidar: np.ndarray, pose: np.ndarray, static_map, max_range: float) -> np.ndarray:
    """float32 (4,): 1 for each allowed action; ``stop`` only where A*'s wait test holds.

    ``lidar`` and ``pose`` are taken at float32, as every agent receives them, so the
    mask agrees with the shipped A* agent's own decisions bit for bit."""
    lidar = np.asarray(lidar, np.float32).astype(np.float64)
    pose = np.asarray(pose, np.float32).astype(np.float64)
    mask = np.ones(N_ACTIONS, np.float32)
    mask[STOP] = float(mover_ahead(moving_hits(lidar, pose, static_map, max_range), pose))
    return mask
