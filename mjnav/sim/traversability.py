"""Ground truth for planners and SPL: where the robot can drive, and at what cost.

The generator knows the terrain exactly (heights and surface friction on the
heightfield grid), so the traversability map is computed from them, cell by cell
on the static map's grid, against the robot's analytic limits
(:mod:`mjnav.sim.limits`):

* ``slope``: the ground's inclination at the robot's scale (heights averaged over
  a 0.5 m window, about the chassis' length), rad;
* ``step``: the largest height jump between neighbouring heightfield points of the
  cell, m (what a wheel meets);
* ``roughness``: how jagged the ground is at the wheel's scale: the median, over a
  0.5 m window, of each heightfield point's height above or below the mean of its
  four neighbours, m. Planar ground, ramps and their edges read 0 (a kink is one
  line of points, never the window's median); bumpy ground reads its bumps' size;
* ``friction``: the lowest surface friction at the cell's corners.

A cell is untraversable when its slope exceeds the steepest slope the robot can
drive at its friction (climbing or across), its step exceeds the step a wheel
climbs there (both with the margin :data:`LIMIT_MARGIN`), or its roughness exceeds
:data:`ROUGHNESS_LIMIT` (calibrated against the simulator: A* driving the v2 validation
worlds high-centred, wheels hanging between its frictionless casters, on jagged ground
reading 0.011-0.016 m). World generation
folds untraversable cells into the static map, so SPL's shortest path and the
start-goal reachability never cross them; A* also plans on ``cost``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from mjnav.sim import limits
from mjnav.sim import portable_math as pmath
from mjnav.sim.tiers import TierSpec

SMOOTHING_POINTS = 5
"""Heightfield points per side of the averaging window (0.5 m at 0.1 m spacing)."""
ROUGHNESS_LIMIT = 0.005
"""Roughness (m) above which the ground counts as untraversable: the casters ride 2 mm
above flat ground, so jagged bumps of a few millimetres to centimetres lift the wheels
off (mjnav choice, calibrated in simulation; see the module docstring)."""
LIMIT_MARGIN = 0.85
"""Ground truth keeps a margin: a cell is traversable up to this fraction of the
analytic slope and step limits. The limits are quasi-static and measured from square
approaches (tests/test_terrain_physics.py); driving across them at an angle, or onto
them from a turn, A* was stuck on ground within a few percent of them (mjnav choice)."""
SLOPE_COST = 2.0
"""Extra cost per metre, at the slope limit, growing with (slope / limit)^2 (mjnav choice)."""
ROUGHNESS_COST = 2.0
"""Extra cost per metre at the roughness limit, linear in roughness (mjnav choice)."""
SLIP_COST = 3.0
"""Extra cost per metre on friction-free ground, linear in the friction lost (mjnav choice)."""


@dataclass(frozen=True)
class TraversabilityMap:
    """Per-cell terrain properties on the static map's grid (row along +y)."""

    slope: np.ndarray
    step: np.ndarray
    roughness: np.ndarray
    friction: np.ndarray
    traversable: np.ndarray
    cost: np.ndarray
    """Planning cost per metre: 1 on flat ordinary ground, more on slopes, rough or
    slippery ground; inf where untraversable."""


def _cells(points: np.ndarray, reduce) -> np.ndarray:
    # A cell's value from its four corner points of the heightfield grid.
    return reduce(reduce(points[:-1, :-1], points[:-1, 1:]), reduce(points[1:, :-1], points[1:, 1:]))


def _jaggedness(heights: np.ndarray) -> np.ndarray:
    # Each point's height above or below the mean of its four neighbours, as a median
    # over the smoothing window (see ``roughness`` in the module docstring).
    padded = np.pad(heights, 1, mode="edge")
    dip = np.abs(heights - 0.25 * (padded[:-2, 1:-1] + padded[2:, 1:-1] + padded[1:-1, :-2] + padded[1:-1, 2:]))
    return ndimage.median_filter(dip, SMOOTHING_POINTS, mode="nearest")


def traversability_map(heights: np.ndarray, friction: np.ndarray, spec: TierSpec) -> TraversabilityMap:
    """The traversability map of a world's terrain (``heights`` and ``friction`` on the
    heightfield grid, ``map_cell`` apart)."""
    cell = spec.map_cell
    smooth = ndimage.uniform_filter(heights, SMOOTHING_POINTS, mode="nearest")
    gy, gx = np.gradient(smooth, cell)
    slope_points = pmath.arctan(pmath.hypot(gx, gy))
    rough_points = _jaggedness(heights)
    slope = _cells(slope_points, np.maximum)
    roughness = _cells(rough_points, np.maximum)
    mu = _cells(friction, np.minimum)
    jumps = [np.abs(heights[:-1, 1:] - heights[:-1, :-1]), np.abs(heights[1:, 1:] - heights[1:, :-1]),
             np.abs(heights[1:, :-1] - heights[:-1, :-1]), np.abs(heights[1:, 1:] - heights[:-1, 1:]),
             np.abs(heights[1:, 1:] - heights[:-1, :-1]), np.abs(heights[1:, :-1] - heights[:-1, 1:])]
    step = np.maximum.reduce(jumps)
    slope_limit = LIMIT_MARGIN * limits.traversable_slope(mu, spec.robot)
    step_limit = LIMIT_MARGIN * limits.step_limit(mu, cell, spec.robot)
    traversable = (slope <= slope_limit) & (step <= step_limit) & (roughness <= ROUGHNESS_LIMIT)
    ground = spec.features.ground_friction
    cost = (1.0 + SLOPE_COST * (slope / slope_limit) ** 2 + ROUGHNESS_COST * roughness / ROUGHNESS_LIMIT
            + SLIP_COST * np.clip(1.0 - mu / ground, 0.0, 1.0))
    cost = np.where(traversable, cost, np.inf)
    return TraversabilityMap(slope=slope.astype(np.float32), step=step.astype(np.float32),
                             roughness=roughness.astype(np.float32), friction=mu.astype(np.float32),
                             traversable=traversable, cost=cost.astype(np.float32))
