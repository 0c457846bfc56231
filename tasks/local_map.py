"""The static map A* plans on, as an egocentric observation: the ``local_map`` block.

A* receives the episode's static map (walls, static obstacles, passage walls and, on v2,
the ground the robot cannot drive, folded in as occupied cells) and plans on its
traversability cost. The ``subgoal`` block hands an agent one waypoint on that plan; this
block hands it the map itself, around the robot, so that it can see where the
untraversable ground and the costly slopes lie before it drives onto them.

The block samples the map on a ``LOCAL_MAP_GRID`` x ``LOCAL_MAP_GRID`` grid in the robot's
heading frame (the layout of ``elevation``: row-major, rows from behind to ahead, columns
from right to left). Each entry is the largest, over the map cells within
``LOCAL_MAP_WINDOW`` / 2 of the cell under its point, of the cell's extra traversability
cost per metre, (cost - 1) / ``COST_SCALE``, clipped to [0, 1]: 0 on flat ordinary ground,
1 on an occupied cell (a wall, an obstacle, untraversable ground). The window is wider
than the grid's spacing along the diagonal, so a one-cell ledge or wall between two grid
points still shows, whatever the heading. On tiers without terrain cost (v1) only the
occupied cells show.

Points beyond the arena read the map's edge cells (the arena walls: occupied). Nothing
here is privileged: no mover, no debris rock, nothing that is not in A*'s map.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

LOCAL_MAP_GRID = 11
"""Points per side of the grid (mjnav choice)."""
LOCAL_MAP_SPACING = 0.25
"""Spacing of the grid, m: 11 points span 2.5 m (mjnav choice)."""
LOCAL_MAP_AHEAD = 1.0
"""The grid's centre lies this far ahead of the robot, m: it reaches 2.25 m ahead and
0.25 m behind, 1.25 m to each side, beyond ``elevation``'s 1.6 m (mjnav choice)."""
LOCAL_MAP_WINDOW = 5
"""Map cells per side of the window each entry reads the largest value of (0.5 m at 0.1 m
cells: every map cell lies within the window of some grid point, at any heading; the map's
obstacles grow by a quarter metre, under the robot's footprint radius; mjnav choice)."""
COST_SCALE = 3.0
"""Extra cost per metre that reads 1: a slope at its limit costs 2, friction-free ground
3 (``mjnav.sim.traversability``); mjnav choice."""
LOCAL_MAP_SIZE = LOCAL_MAP_GRID * LOCAL_MAP_GRID
"""Entries of the ``local_map`` block."""


def heading_points(body: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
    """(N, 2) world x, y of points given as (ahead, left) in the heading frame of a robot at
    (x, y, yaw); the ``elevation`` and ``local_map`` grids both go through it."""
    c, s = math.cos(yaw), math.sin(yaw)
    pts = np.empty_like(body)
    pts[:, 0] = x + c * body[:, 0] - s * body[:, 1]
    pts[:, 1] = y + s * body[:, 0] + c * body[:, 1]
    return pts


class LocalMap:
    """One episode's pooled static map, sampled around the robot at every step."""

    def __init__(self):
        offsets = (np.arange(LOCAL_MAP_GRID) - (LOCAL_MAP_GRID - 1) / 2) * LOCAL_MAP_SPACING
        ahead, left = np.meshgrid(offsets + LOCAL_MAP_AHEAD, offsets, indexing="ij")
        self._grid_body = np.stack([ahead.ravel(), left.ravel()], axis=-1)  # (G*G, 2) in the heading frame
        self._map = None
        self._value = None

    @property
    def grid_offsets(self) -> np.ndarray:
        """(G*G, 2) the grid points in the heading frame: (ahead, left), m."""
        return self._grid_body.copy()

    def reset(self, world) -> None:
        """Take the pooled cost of ``world.static_map`` (once per episode)."""
        static_map = world.static_map
        self._map = static_map
        if static_map.cost is None:
            value = np.zeros(static_map.shape, np.float32)
        else:
            extra = (np.asarray(static_map.cost, np.float64) - 1.0) / COST_SCALE
            value = np.clip(np.nan_to_num(extra, nan=1.0, posinf=1.0), 0.0, 1.0).astype(np.float32)
        value[static_map.occupancy] = 1.0
        # Cells beyond the map read its edge (the arena walls: occupied).
        self._value = ndimage.maximum_filter(value, size=LOCAL_MAP_WINDOW, mode="nearest")

    def points(self, x: float, y: float, yaw: float) -> np.ndarray:
        """(G*G, 2) world x, y of the grid points for a robot at (x, y, yaw)."""
        return heading_points(self._grid_body, x, y, yaw)

    def observe(self, x: float, y: float, yaw: float) -> np.ndarray:
        """The block for a robot at (x, y, yaw) (float32, (G*G,))."""
        rows, cols = self._map.world_to_cells(self.points(x, y, yaw))
        return self._value[rows, cols]
