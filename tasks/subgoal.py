"""The planner's knowledge as an observation: a sub-goal on the shortest path, and
the geodesic distance to the goal.

Once per episode, :class:`SubgoalGuide` runs one Dijkstra *from the goal* over the
episode's static map (walls, static obstacles, passage walls; on v2 the
untraversable ground is in the map and each metre counts its traversability cost),
the same map and the same :func:`mjnav.sim.planning.distance_field` that the A*
agent plans on. Nothing else: no mover, no future position. Dijkstra's predecessor
of a cell is then the next cell towards the goal, so at every step the guide
walks that chain from the robot's cell until ``SUBGOAL_LOOKAHEAD`` metres of path
are covered: that cell's centre is the sub-goal.

The field is computed at the first of ``SUBGOAL_RADII`` (then the robot's footprint
radius) from which the episode's start reaches the goal, so the path keeps a
margin from walls where the map allows one, as A*'s does. A robot on a cell the
field does not reach (inside the inflation, against a wall) reads the nearest cell
it does reach.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from mjnav.sim.planning import distance_field

SUBGOAL_LOOKAHEAD = 2.0
"""Path length (m) from the robot's cell to the sub-goal along the shortest path
(mjnav choice: about five robot lengths, 17 control steps at full speed)."""
SUBGOAL_RADII = (0.4,)
"""Inflation radii tried before the robot's footprint radius, m (mjnav choice, inside A*'s 0.5-0.35)."""
SUBGOAL_SIZE = 4
"""Entries of the ``subgoal`` block."""
GEODESIC_LIMIT = 4.0
"""Bound on the ``geodesic`` block and on ``subgoal[3]`` (in arena diagonals): v2's
traversability cost can make a cost-weighted distance exceed the diagonal."""


class SubgoalGuide:
    """Per-episode distance field from the goal, queried at every step."""

    def __init__(self, spec):
        self.spec = spec
        self.diagonal = spec.arena_size * math.sqrt(2)
        self._dist = None

    def reset(self, world) -> None:
        """Compute the episode's field from ``world.static_map`` and ``world.goal``."""
        static_map = world.static_map
        start = world.start[:2]
        radii = [r for r in SUBGOAL_RADII if r > self.spec.robot.footprint_radius]
        radii.append(self.spec.robot.footprint_radius)
        for radius in radii:
            dist, pred = distance_field(static_map, world.goal, radius, use_cost=True)
            r, c = static_map.world_to_cell(start)
            if np.isfinite(dist[r, c]):
                break
        finite = np.isfinite(dist)
        if not finite.any():  # a goal cell the map blocks: no field, the goal itself is the sub-goal
            finite[static_map.world_to_cell(world.goal)] = True
            dist = np.where(finite, 0.0, np.inf)
            pred = np.full(dist.size, -9999)
        # For every cell, the nearest cell the field reaches (itself where it does).
        _, (near_r, near_c) = ndimage.distance_transform_edt(~finite, return_indices=True)
        self._map = static_map
        self._dist, self._pred = dist, pred
        self._cols = dist.shape[1]
        self._near = near_r * self._cols + near_c
        self._goal = np.asarray(world.goal, float)
        self._steps = max(1, int(round(SUBGOAL_LOOKAHEAD / static_map.cell_size)))

    def _node(self, x: float, y: float) -> int:
        r, c = self._map.world_to_cell((x, y))
        return int(self._near[r, c])

    def geodesic(self, x: float, y: float) -> float:
        """Cost-weighted shortest-path distance (m) from (x, y) to the goal over the static map."""
        node = self._node(x, y)
        return float(self._dist.flat[node])

    def waypoint(self, x: float, y: float) -> np.ndarray:
        """World (x, y) of the sub-goal for a robot at (x, y)."""
        node, pred = self._node(x, y), self._pred
        cell = self._map.cell_size
        walked = 0.0
        cols = self._cols
        while walked < SUBGOAL_LOOKAHEAD:
            nxt = int(pred[node])
            if nxt < 0:  # the goal's cell
                return self._goal.copy()
            diagonal = (nxt // cols != node // cols) and (nxt % cols != node % cols)
            walked += cell * (1.4142135623730951 if diagonal else 1.0)
            node = nxt
        return self._map.cell_to_world(node // cols, node % cols)

    def observe(self, x: float, y: float, yaw: float) -> np.ndarray:
        """The ``subgoal`` block: [0] distance to the sub-goal / lookahead (clipped to 1),
        [1] sin and [2] cos of its bearing from the heading (+ sin = to the left),
        [3] geodesic distance to the goal / arena diagonal (clipped to ``GEODESIC_LIMIT``)."""
        wx, wy = (float(v) for v in self.waypoint(x, y))
        dx, dy = wx - x, wy - y
        distance = math.hypot(dx, dy)
        bearing = math.atan2(dy, dx) - yaw
        geodesic = min(self.geodesic(x, y) / self.diagonal, GEODESIC_LIMIT)
        return np.array([min(distance / SUBGOAL_LOOKAHEAD, 1.0), math.sin(bearing), math.cos(bearing), geodesic],
                        np.float32)
