"""The paper's "traditional navigation" baseline: a vector-field-histogram navigator.

It sees only what a reactive robot sees: the LiDAR scan and the goal bearing
(``observation[9]``, the heading error to the goal). No map, no memory beyond a
turn direction. Each step it marks every direction blocked in which an obstacle
closer than the look-ahead range, widened by the robot's radius, would be hit;
among the free directions it picks the one closest to the goal bearing. It drives
forward when that direction is (nearly) straight ahead and turns in place
otherwise. Like any purely reactive method it can be trapped by a wall lying
across the way to the goal; the benchmark is meant to show that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from mjnav.agents.contract import DiscretePolicy
from mjnav.sim.geometry import beam_angles, wrap_angle
from mjnav.tasks.spaces import FORWARD, LEFT, RIGHT, STATE_HEADING_ERROR, STOP


@dataclass(frozen=True)
class ReactiveConfig:
    """Tuning of the histogram navigator (mjnav choices; the paper gives none)."""

    lookahead: float = 1.2
    """Obstacles closer than this block directions, m."""
    robot_radius: float = 0.38
    """Half-width used to widen each obstacle hit, m (footprint plus margin)."""
    heading_tolerance: float = 0.15
    """Drive forward when the chosen direction is within this of ahead, rad."""
    stop_distance: float = 0.45
    """Stop when anything in the front cone is closer than this, m."""
    front_cone: float = math.radians(30)
    """Half-angle of the cone checked by ``stop_distance``, rad."""
    switch_margin: float = 0.3
    """Cost advantage (rad) the other side needs before the turn direction flips."""
    turn_weight: float = 0.2
    """Cost per radian of turning away from the current heading, against the goal term."""


class ReactiveAgent(DiscretePolicy):
    """Vector-field histogram on the LiDAR scan, steering to the goal bearing."""

    def __init__(self, config: ReactiveConfig = ReactiveConfig()):
        super().__init__()
        self.config = config
        self._turn = 0  # +1 left, -1 right, 0 none: kept so the robot does not dither

    def reset_episode(self, info: dict) -> None:
        """Forget the turn direction."""
        self._turn = 0

    def free_directions(self, lidar: np.ndarray) -> np.ndarray:
        """Boolean per beam: True where driving that way stays clear for the look-ahead."""
        cfg = self.config
        n = len(lidar)
        angles = beam_angles(n)
        close = lidar < cfg.lookahead
        if not close.any():
            return np.ones(n, bool)
        r = np.maximum(lidar[close], 1e-3)
        half_width = np.arcsin(np.minimum(1.0, cfg.robot_radius / r))
        diff = np.abs(wrap_angle(angles[:, None] - angles[close][None, :]))
        return ~np.any(diff <= half_width[None, :], axis=1)

    def act(self, state, lidar, pose, goal) -> int:
        """Pick the free direction nearest the goal bearing and steer to it."""
        cfg = self.config
        n = len(lidar)
        angles = beam_angles(n)
        signed = wrap_angle(angles)
        goal_bearing = float(state[STATE_HEADING_ERROR]) * math.pi
        # Erode the free set by the heading tolerance: once the robot points within
        # the tolerance of a chosen direction, straight ahead is free too.
        k = int(math.ceil(cfg.heading_tolerance / (2 * math.pi) * n)) + 1
        free = ndimage.minimum_filter1d(self.free_directions(lidar).astype(np.uint8), 2 * k + 1, mode="wrap") > 0
        half = int(round(cfg.front_cone / (2 * math.pi) * n))
        front_min = float(np.concatenate([lidar[:half + 1], lidar[n - half:]]).min())
        if not free.any():
            # Boxed in: keep turning one way until an opening appears.
            self._turn = self._turn or 1
            return LEFT if self._turn > 0 else RIGHT
        to_goal = np.abs(wrap_angle(signed - goal_bearing))
        cost = to_goal + cfg.turn_weight * np.abs(signed)
        cost = np.where(free, cost, np.inf)
        choice = float(signed[int(np.argmin(cost))])
        if abs(choice) <= cfg.heading_tolerance:
            self._turn = 0
            return FORWARD if front_min > cfg.stop_distance else STOP
        direction = 1 if choice > 0 else -1
        if self._turn and direction != self._turn:
            # Keep the current turn unless the other side is clearly better: avoids
            # left-right dithering between two openings (and the turn-reversal penalty).
            same_side = np.sign(signed) == self._turn
            if np.min(cost[same_side]) <= np.min(cost) + cfg.switch_margin:
                direction = self._turn
        self._turn = direction
        return LEFT if direction > 0 else RIGHT


def make_policy(tier: str | None = None) -> ReactiveAgent:
    """The reactive baseline with its default configuration (the same for every tier)."""
    return ReactiveAgent()
