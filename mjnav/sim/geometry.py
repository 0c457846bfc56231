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
