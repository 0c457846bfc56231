"""Planar geometry shared by the simulation, the task and the agents."""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(angle):
    """Angle(s) wrapped to [-pi, pi); works on floats and numpy arrays."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def beam_angles(beams: int) -> np.ndarray:
    """Body-frame direction (rad) of each LiDAR beam: beam i at 2 pi i / beams,
    counter-clockwise from straight ahead."""
    return np.arange(beams) * (2.0 * math.pi / beams)


def lidar_points(lidar: np.ndarray, pose: np.ndarray, max_range: float) -> np.ndarray:
    """World-frame (x, y) of every beam that hit something short of ``max_range``."""
    angles = beam_angles(len(lidar))
    hit = lidar < max_range - 1e-6
    a = angles[hit] + pose[2]
    r = lidar[hit]
    return np.stack([pose[0] + r * np.cos(a), pose[1] + r * np.sin(a)], axis=-1)
