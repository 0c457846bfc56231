"""The paper's A* baseline: plan on the known static map, follow, re-plan when blocked.

At each reset the agent receives the episode's static map (walls, static
obstacles, passage walls; not the movers) and plans with
:func:`mjnav.sim.planning.shortest_path`, the same routine that gives SPL's L_i. It
plans on the map's traversability cost where the tier has one (v2 terrain:
untraversable ground is in the map; slopes, rough and slippery ground cost more
per metre), and tries a generous inflation radius first and falls back towards the robot's
footprint radius, so that the path keeps a margin wherever the map allows one.

It follows the waypoints with the four discrete actions: turn in place while the
heading error to the next waypoint is large, drive forward otherwise. Every step
it projects the LiDAR scan into the world; hits that lie away from any static
obstacle are moving obstacles. When such a hit comes within a corridor around the
next stretch of the path, the agent stamps the hits into a copy of the map and
re-plans around them; a moving obstacle close ahead makes it stop and wait.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from mjnav.agents.contract import DiscretePolicy
from mjnav.sim.geometry import wrap_angle
from mjnav.tasks.spaces import FORWARD, LEFT, RIGHT, STOP
from mjnav.tasks.wait_gate import STATIC_TOLERANCE, WAIT_CONE, WAIT_DISTANCE, mover_ahead, moving_hits
from mjnav.sim.planning import StaticMap, shortest_path


@dataclass(frozen=True)
class AStarConfig:
    """Tuning of the A* follower (mjnav choices; the paper gives none)."""

    plan_radii: tuple[float, ...] = (0.5, 0.4, 0.35)
    """Inflation radii tried before the robot's footprint radius, largest first, m."""
    waypoint_tolerance: float = 0.3
    """A waypoint counts as reached within this distance, m."""
    turn_start: float = 0.2
    """Start turning in place when the heading error exceeds this, rad."""
    turn_stop: float = 0.07
    """Stop turning once the heading error is below this, rad."""
    static_tolerance: float = STATIC_TOLERANCE
    """A LiDAR hit this close to a static obstacle belongs to the static map, m."""
    blocked_lookahead: float = 2.0
    """Length of path ahead checked against moving-obstacle hits, m."""
    blocked_margin: float = 0.45
    """A moving-obstacle hit this close to the path ahead blocks it, m."""
    obstacle_stamp: float = 0.35
    """Radius stamped around each moving-obstacle hit when re-planning, m."""
    replan_interval: int = 5
    """Minimum control steps between re-plans."""
    stop_distance: float = WAIT_DISTANCE
    """Wait while a moving obstacle is closer than this inside the front cone, m."""
    front_cone: float = WAIT_CONE
    """Half-angle of the front cone, rad."""
    evade_distance: float = 0.9
    """A moving obstacle this close beside or behind makes the robot drive on if it can, m."""
    front_clearance: float = 1.0
    """Driving on needs this much free range inside the front cone, m."""


class AStarAgent(DiscretePolicy):
    """Global planner on the static map with LiDAR-triggered re-planning."""

    def __init__(self, config: AStarConfig = AStarConfig()):
        super().__init__()
        self.config = config
        self._static_map: StaticMap | None = None
        self._footprint = 0.3
        self._max_range = 6.0
        self._path: np.ndarray | None = None
        self._turning = False
        self._since_replan = 0

    def reset_episode(self, info: dict) -> None:
        """Keep the episode's static map; the first observation triggers planning."""
        spec = info["spec"]
        self._static_map = info["static_map"]
        self._footprint = spec.robot.footprint_radius
        self._max_range = spec.lidar.max_range
        self._path = None
        self._turning = False
        self._since_replan = 0

    # ---- planning ------------------------------------------------------------
    def _radii(self) -> list[float]:
        return [r for r in self.config.plan_radii if r > self._footprint] + [self._footprint]

    def _plan(self, static_map: StaticMap, xy: np.ndarray, goal: np.ndarray):
        """Path from ``xy`` to ``goal`` with the largest radius that admits one."""
        for radius in self._radii():
            start = xy
            prefix = None
            r, c = static_map.world_to_cell(xy)
            if static_map.clearance[r, c] <= radius:
                # The robot sits closer to an obstacle than this radius: plan from
                # the nearest cell that has the clearance, within half a metre.
                start = _nearest_free(static_map, xy, radius, 0.5)
                if start is None:
                    continue
                prefix = xy
            path = shortest_path(static_map, start, goal, radius, use_cost=True)
            if path is not None:
                if prefix is not None:
                    path = np.concatenate([prefix[None], path])
                return path[1:]
        return None

    def _map_with_hits(self, hits: np.ndarray) -> StaticMap:
        return map_with_discs(self._static_map, hits, self.config.obstacle_stamp)

    # ---- acting ----------------------------------------------------------------
    def act(self, state, lidar, pose, goal) -> int:
        """One step: plan if needed, check the scan, follow the path."""
        cfg = self.config
        if self._static_map is None:
            raise RuntimeError("the A* agent needs reset_episode() with the static map before acting")
        xy = pose[:2]
        if self._path is None:
            self._path = self._plan(self._static_map, xy, goal)
            if self._path is None:
                self._path = np.asarray(goal, float)[None]
        self._since_replan += 1

        moving = moving_hits(lidar, pose, self._static_map, self._max_range, cfg.static_tolerance)
        if len(moving):
            if self._path_blocked(xy, moving) and self._since_replan >= cfg.replan_interval:
                self._since_replan = 0
                path = self._plan(self._map_with_hits(moving), xy, goal)
                if path is not None:
                    self._path = path
            if mover_ahead(moving, pose, cfg.stop_distance, cfg.front_cone):  # the wait test (tasks/wait_gate.py)
                self._turning = False
                return STOP
            if np.any(np.linalg.norm(moving - xy, axis=1) < cfg.evade_distance) and self._front_clear(lidar):
                # A mover closing in from the side or behind: turning in place
                # would leave the robot where it is, so drive on out of its way.
                self._turning = False
                return FORWARD

        return self._follow_path(xy, pose)

    def _follow_path(self, xy, pose) -> int:
        """Drop the waypoints already reached; turn towards the next one or drive on."""
        cfg = self.config
        while len(self._path) > 1 and np.linalg.norm(self._path[0] - xy) < cfg.waypoint_tolerance:
            self._path = self._path[1:]
        target = self._path[0]
        error = wrap_angle(math.atan2(target[1] - xy[1], target[0] - xy[0]) - pose[2])
        if abs(error) > cfg.turn_start or (self._turning and abs(error) > cfg.turn_stop):
            self._turning = True
            return LEFT if error > 0 else RIGHT
        self._turning = False
        return FORWARD

    def _front_clear(self, lidar) -> bool:
        n = len(lidar)
        half = int(round(self.config.front_cone / (2 * math.pi) * n))
        front = np.concatenate([lidar[:half + 1], lidar[n - half:]])
        return bool(front.min() > self.config.front_clearance)

    def _path_blocked(self, xy, hits) -> bool:
        """Whether any hit lies within the margin of the next stretch of path."""
        cfg = self.config
        pts = np.concatenate([xy[None], self._path])
        remaining = cfg.blocked_lookahead
        for a, b in zip(pts[:-1], pts[1:]):
            seg = b - a
            length = float(np.linalg.norm(seg))
            if length < 1e-9:
                continue
            if length > remaining:
                b = a + seg * (remaining / length)
                seg = b - a
                length = remaining
            t = np.clip(((hits - a) @ seg) / (length * length), 0.0, 1.0)
            closest = a + t[:, None] * seg
            if np.any(np.linalg.norm(hits - closest, axis=1) < cfg.blocked_margin):
                return True
            remaining -= length
            if remaining <= 0:
                break
        return False


def _nearest_free(static_map: StaticMap, xy, radius: float, within: float):
    """Centre of the nearest cell with clearance above ``radius``, or None."""
    r, c = static_map.world_to_cell(xy)
    k = int(math.ceil(within / static_map.cell_size))
    r0, r1 = max(0, r - k), min(static_map.shape[0], r + k + 1)
    c0, c1 = max(0, c - k), min(static_map.shape[1], c + k + 1)
    window = static_map.clearance[r0:r1, c0:c1] > radius
    if not window.any():
        return None
    rows, cols = np.nonzero(window)
    centres = static_map.cell_to_world(rows + r0, cols + c0)
    d = np.linalg.norm(centres - np.asarray(xy, float), axis=1)
    best = int(np.argmin(d))
    return centres[best] if d[best] <= within else None


def map_with_discs(static_map: StaticMap, centres, radius: float) -> StaticMap:
    """A copy of ``static_map`` with a disc of ``radius`` (m) stamped occupied around each
    of ``centres`` ``(N, 2)``, its clearance recomputed."""
    m = static_map
    occ = m.occupancy.copy()
    cells = int(math.ceil(radius / m.cell_size))
    offs = np.arange(-cells, cells + 1)
    di, dj = np.meshgrid(offs, offs, indexing="ij")
    disc = (di ** 2 + dj ** 2) * m.cell_size ** 2 <= radius ** 2
    di, dj = di[disc], dj[disc]
    for x, y in centres:
        r, c = m.world_to_cell((x, y))
        rr = np.clip(r + di, 0, m.shape[0] - 1)
        cc = np.clip(c + dj, 0, m.shape[1] - 1)
        occ[rr, cc] = True
    clearance = (ndimage.distance_transform_edt(~occ) * m.cell_size).astype(np.float32)
    return StaticMap(occupancy=occ, clearance=clearance, cell_size=m.cell_size, origin=m.origin, cost=m.cost)


def make_policy(tier: str | None = None) -> AStarAgent:
    """The A* baseline with its default configuration (the same for every tier)."""
    return AStarAgent()
