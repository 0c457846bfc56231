"""World generation: a pure function of (tier spec, world seed).

``generate_world(spec, seed)`` returns everything that differs between episodes:
terrain heights, static obstacles, passage walls, debris rocks, moving-obstacle
trajectories, start and goal, and the static map planners use. It touches no
simulator state; the task writes the result into the compiled model.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from mjnav.errors import MjnavError
from mjnav.sim import portable_math as pmath
from mjnav.sim.planning import StaticMap, build_static_map, distance_field, shortest_path_length
from mjnav.sim.terrain import generate_features, generate_terrain, terrain_height
from mjnav.sim.tiers import TierSpec
from mjnav.sim.traversability import TraversabilityMap, traversability_map

WALL_THICKNESS = 0.15
"""Half-thickness is half this; arena walls and passage walls alike, m."""
OBSTACLE_HALF_HEIGHT = 0.5
"""Static and moving obstacles are 1.0 m tall: above the LiDAR plane."""
ROCK_LIBRARY_SIZE = 8
"""Distinct rock meshes per tier model; rock slots cycle through them."""
SPAWN_CLEARANCE = 0.6
"""Start and goal keep this much clearance from static obstacles, m."""
DETOUR_LIMIT = 1.6
"""v2 tiers: the goal's grid distance around untraversable ground is at most this many
times the straight line, so that a goal 18 m away stays within reach of the 50 s step
limit (about 29 m of path at most; mjnav choice). v1 goals have no such bound."""
MOVER_START_CLEARANCE = 1.5
"""Moving obstacles start at least this far from the start and the goal, m."""


@dataclass(frozen=True)
class MoverPath:
    """One moving obstacle: a closed or back-and-forth polyline traversed at constant speed."""

    kind: str  # "shuttle", "loop" or "tour"
    waypoints: np.ndarray  # (K, 2); for loops a sampled circle
    speed: float
    radius: float
    phase: float  # initial arc-length offset, m

    def positions(self, times: np.ndarray) -> np.ndarray:
        """(len(times), 2) planar positions at the given times (s)."""
        pts, seg = _polyline(self.kind, self.waypoints)
        return _positions_along(self.kind, pts, seg, self.speed, self.phase, times)


def _polyline(kind: str, waypoints: np.ndarray):
    """A mover's traversed polyline (closed unless a shuttle) and its segment lengths."""
    pts = waypoints if kind == "shuttle" else np.concatenate([waypoints, waypoints[:1]])
    d = np.diff(pts, axis=0)
    # np.linalg.norm(d, axis=1) computes exactly sqrt(dx * dx + dy * dy) for 2-vectors
    # (squares, then one add): the same bits without its per-call overhead.
    return pts, np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])


def _positions_along(kind: str, pts: np.ndarray, seg: np.ndarray, speed: float, phase: float, times) -> np.ndarray:
    # Constant-speed traversal of a polyline from _polyline (see MoverPath.positions).
    cum = np.empty(len(seg) + 1)
    cum[0] = 0.0
    np.cumsum(seg, out=cum[1:])
    total = cum[-1]
    s = phase + speed * np.asarray(times)
    if kind == "shuttle":
        s = np.mod(s, 2 * total)
        s = np.where(s > total, 2 * total - s, s)
    else:
        s = np.mod(s, total)
    out = np.empty(s.shape + (2,))
    out[..., 0] = np.interp(s, cum, pts[:, 0])
    out[..., 1] = np.interp(s, cum, pts[:, 1])
    return out


@dataclass(frozen=True)
class World:
    """Everything that defines one episode's world."""

    spec: TierSpec
    seed: int
    heights: np.ndarray  # (N+1, N+1) terrain heights in m, row along +y
    boxes: np.ndarray  # (B, 5): x, y, yaw, half_x, half_y of static boxes then passage walls
    n_static_boxes: int
    cylinders: np.ndarray  # (C, 3): x, y, radius
    rocks: np.ndarray  # (R, 7): x, y, z, quaternion (w, x, y, z)
    movers: tuple[MoverPath, ...]
    start: np.ndarray  # (x, y, yaw)
    goal: np.ndarray  # (x, y)
    static_map: StaticMap
    shortest_path_length: float  # L for SPL, m
    friction: np.ndarray  # (N+1, N+1) wheel/ground friction on the heightfield grid (v1: uniform)
    traversability: TraversabilityMap  # slope, step, roughness, friction, traversable, cost per map cell

    def terrain_height(self, xy) -> np.ndarray:
        """Bilinear terrain height (m) at world points (..., 2)."""
        return terrain_height(self.heights, self.spec, xy)

    def surface_friction(self, xy) -> np.ndarray:
        """Bilinear wheel/ground friction at world points (..., 2)."""
        return terrain_height(self.friction, self.spec, xy)

    def mover_trajectories(self, n_samples: int, dt: float) -> np.ndarray:
        """(n_samples, n_movers, 3) mocap positions at t = k * dt."""
        t = np.arange(n_samples) * dt
        out = np.zeros((n_samples, len(self.movers), 3))
        # One mover at a time: its few thousand samples stay in cache (one call over
        # all movers measured slower).
        for i, mover in enumerate(self.movers):
            xy = mover.positions(t)
            out[:, i, :2] = xy
            out[:, i, 2] = self.terrain_height(xy) + OBSTACLE_HALF_HEIGHT
        return out

    def fingerprint(self) -> str:
        """SHA-256 over every array that defines the world (terrain, obstacles, paths, start, goal)."""
        h = hashlib.sha256()
        h.update(self.spec.id.encode())
        arrays = [self.heights, self.boxes, self.cylinders, self.rocks, self.start, self.goal]
        if self.spec.features.any:  # v1 fingerprints predate surfaces; their friction is uniform
            arrays.append(self.friction)
        for arr in arrays:
            h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
        for m in self.movers:
            h.update(m.kind.encode())
            h.update(np.ascontiguousarray(m.waypoints, dtype=np.float64).tobytes())
            h.update(np.array([m.speed, m.radius, m.phase], dtype=np.float64).tobytes())
        return h.hexdigest()


def _rot_free(rng, spec, margin):
    return rng.uniform(-spec.arena_half + margin, spec.arena_half - margin, 2)


def _static_obstacles(spec: TierSpec, rng: np.random.Generator):
    """Static boxes/cylinders and passage walls, rejection-sampled apart."""
    # Everything placed so far, as skeleton points with a radius: a disc is one
    # point, a wall a row of points along its axis (so long thin walls pack closely).
    # Kept as one array of points and one of their owners' radii, so a test is a
    # single pairwise-distance pass.
    placed_pts = np.empty((0, 2))
    placed_r = np.empty(0)
    boxes, cylinders = [], []

    def place(points, r):
        nonlocal placed_pts, placed_r
        placed_pts = np.concatenate([placed_pts, points])
        placed_r = np.concatenate([placed_r, np.full(len(points), r)])

    def clear(points, r, gap):
        # The same test as "for every placed item: min distance >= r + its radius +
        # gap", pair by pair: an item's minimum is below its threshold exactly when
        # one of its points is. Distances as np.linalg.norm computes them
        # (sqrt(dx * dx + dy * dy)), thresholds summed in the same order.
        points = np.atleast_2d(points)
        dx = points[:, 0, None] - placed_pts[None, :, 0]
        dy = points[:, 1, None] - placed_pts[None, :, 1]
        d = np.sqrt(dx * dx + dy * dy)
        return not np.any(d < (r + placed_r) + gap)

    # Passage walls first: they are long and hardest to fit.
    walls = []
    for kind, count in (("passage", spec.n_passages), ("chicane", spec.n_chicanes)):
        for _ in range(count):
            for _attempt in range(2000):
                length = rng.uniform(3.5, 6.0)
                yaw = rng.choice([0.0, np.pi / 2]) + rng.uniform(-0.3, 0.3)
                cx, cy = _rot_free(rng, spec, length / 2 + 1.0)
                span = 1.6 if kind == "chicane" else 0.0
                c, s = pmath.cos(yaw), pmath.sin(yaw)
                normal = np.array([-s, c])
                axis = np.array([c, s])
                skeleton = np.array([cx, cy]) + np.linspace(-length / 2, length / 2, 25)[:, None] * axis
                if not clear(skeleton, span / 2 + WALL_THICKNESS, 1.2):
                    continue
                offsets = [0.0] if kind == "passage" else [-span / 2, span / 2]
                gap_at = rng.uniform(-length / 2 + 0.8, length / 2 - 0.8)
                for k, off in enumerate(offsets):
                    # Chicane walls put their gaps at opposite ends: an S-bend.
                    g = gap_at if k == 0 else -gap_at
                    if kind == "chicane":
                        g = (length / 2 - 0.8) * (1 if k == 0 else -1)
                    centre = np.array([cx, cy]) + off * normal
                    lo, hi = -length / 2, length / 2
                    left = (lo, g - spec.passage_gap / 2)
                    right = (g + spec.passage_gap / 2, hi)
                    for a, b in (left, right):
                        if b - a < 0.05:
                            continue
                        mid = centre + axis * (a + b) / 2
                        walls.append((mid[0], mid[1], yaw, (b - a) / 2, WALL_THICKNESS / 2))
                place(skeleton, span / 2 + WALL_THICKNESS)
                break
            else:
                raise MjnavError(f"could not place {kind} walls for tier {spec.name!r}; reduce their count")

    lo_size, hi_size = spec.static_size
    for i in range(spec.n_static):
        for _attempt in range(500):
            x, y = _rot_free(rng, spec, 0.8)
            size = rng.uniform(lo_size, hi_size)
            if i % 2 == 0:
                hx, hy = size, rng.uniform(lo_size, hi_size)
                r = pmath.hypot(hx, hy)
            else:
                hx = hy = r = size
            if clear(np.array([x, y]), r, 1.1):
                break
        else:
            raise MjnavError(f"could not place {spec.n_static} static obstacles for tier {spec.name!r}")
        place(np.array([[x, y]]), r)
        if i % 2 == 0:
            boxes.append((x, y, rng.uniform(0, np.pi), hx, hy))
        else:
            cylinders.append((x, y, r))
    return boxes, walls, cylinders


def _arena_walls(spec: TierSpec):
    h = spec.arena_half
    t = WALL_THICKNESS / 2
    return [(0.0, h - t, 0.0, h, t), (0.0, -h + t, 0.0, h, t),
            (h - t, 0.0, 0.0, t, h), (-h + t, 0.0, 0.0, t, h)]


def _distances(pts: np.ndarray, centre) -> np.ndarray:
    # np.linalg.norm(pts - centre, axis=1), bit for bit (squares, one add, sqrt),
    # without the generic reduction over a length-2 axis.
    dx = pts[:, 0] - centre[0]
    dy = pts[:, 1] - centre[1]
    return np.sqrt(dx * dx + dy * dy)


def _pick_start_goal(spec, static_map, rng, debris_centres):
    radius = spec.robot.footprint_radius
    spawn_ok = static_map.clearance > SPAWN_CLEARANCE
    # Spawn cells within 1.3 m of a debris patch are out. Only cells in a window
    # around the patch can be that close (two cells of margin beyond 1.3 m), so
    # distances are computed there only, with the same arithmetic as over every cell.
    reach = math.ceil(1.3 / static_map.cell_size) + 2
    n_rows, n_cols = static_map.shape
    for c in debris_centres:
        cr, cc = static_map.world_to_cell(c)
        r0, c0 = max(cr - reach, 0), max(cc - reach, 0)
        wr, wc = np.nonzero(spawn_ok[r0:min(cr + reach + 1, n_rows), c0:min(cc + reach + 1, n_cols)])
        wr += r0
        wc += c0
        near = ~(_distances(static_map.cell_to_world(wr, wc), c) > 1.3)
        spawn_ok[wr[near], wc[near]] = False
    rows, cols = np.nonzero(spawn_ok)
    pts = static_map.cell_to_world(rows, cols)
    if len(pts) == 0:
        raise MjnavError(f"tier {spec.name!r} leaves no free space for the start")
    for _attempt in range(100):
        start = pts[rng.integers(len(pts))]
        field = distance_field(static_map, start, radius)
        dist = field[0][rows, cols]
        euclid = _distances(pts, start)
        ok = np.isfinite(dist) & (euclid >= spec.goal_distance[0]) & (euclid <= spec.goal_distance[1])
        if spec.features.any:
            ok &= dist <= DETOUR_LIMIT * euclid
        if ok.any():
            goal = pts[np.flatnonzero(ok)[rng.integers(ok.sum())]]
            return start, goal, field
    raise MjnavError(f"no reachable goal {spec.goal_distance} m from any start in tier {spec.name!r}")


def _unit_circle(n: int) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, n + 1)[:-1]
    out = np.stack([pmath.cos(a), pmath.sin(a)], axis=-1)
    out.flags.writeable = False
    return out


_LOOP_CIRCLE = _unit_circle(32)
"""Unit circle a loop mover's waypoints scale (32 points): the same for every loop."""


def _movers(spec, static_map, rng, start, goal):
    movers = []
    for _ in range(spec.n_moving):
        for _attempt in range(500):
            radius = rng.uniform(*spec.moving_radius)
            speed = rng.uniform(*spec.moving_speed)
            kind = ("shuttle", "loop", "tour")[rng.integers(3)]
            centre = _rot_free(rng, spec, 1.0)
            if kind == "shuttle":
                ang = rng.uniform(0, np.pi)
                half = rng.uniform(1.0, 2.5)
                d = half * np.array([pmath.cos(ang), pmath.sin(ang)])
                waypoints = np.stack([centre - d, centre + d])
            elif kind == "loop":
                r = rng.uniform(0.8, 2.0)
                waypoints = centre + r * _LOOP_CIRCLE
            else:
                k = int(rng.integers(3, 5))
                a = np.sort(rng.uniform(0, 2 * np.pi, k))
                r = rng.uniform(1.0, 2.5, k)
                waypoints = centre + r[:, None] * np.stack([pmath.cos(a), pmath.sin(a)], axis=-1)
            # One polyline serves the perimeter and the samples (MoverPath.positions
            # would rebuild it): the same segment lengths either way.
            pts, seg = _polyline(kind, waypoints)
            perimeter = float(np.sum(seg))
            phase = float(rng.uniform(0, perimeter))
            # The whole path must stay clear of walls and static obstacles.
            samples = _positions_along(kind, pts, seg, float(speed), phase, np.linspace(0, 2 * perimeter / speed, 400))
            r_, c_ = static_map.world_to_cells(samples)
            if (static_map.clearance[r_, c_] <= radius + 0.1).any():
                continue
            # Distances without a BLAS dot product (its kernel depends on the CPU).
            to_start, to_goal = samples[0] - start, samples[0] - goal
            if min(pmath.hypot(*to_start.tolist()), pmath.hypot(*to_goal.tolist())) < MOVER_START_CLEARANCE + radius:
                continue
            movers.append(MoverPath(kind, waypoints, float(speed), float(radius), phase))
            break
        else:
            raise MjnavError(f"could not place {spec.n_moving} moving obstacles for tier {spec.name!r}")
    return tuple(movers)


def _debris(spec, static_map, heights, rng):
    centres, rocks = [], []
    free = np.argwhere(static_map.clearance > 1.0)
    for _ in range(spec.n_debris_patches):
        if len(free) == 0:
            break
        i, j = free[rng.integers(len(free))]
        centre = static_map.cell_to_world(i, j)
        centres.append(centre)
        cx, cy = centre.tolist()
        radius = rng.uniform(0.6, 1.0)
        for _k in range(spec.rocks_per_patch):
            r = radius * math.sqrt(rng.uniform())
            a = rng.uniform(0, 2 * np.pi)
            # Python floats: the same float64 products and sums as centre + r * [cos, sin].
            q = rng.normal(size=4)
            q /= math.sqrt(pmath.sum_of_squares(q))  # not q.dot(q): BLAS kernels differ by CPU
            rocks.append([cx + r * pmath.cos(a), cy + r * pmath.sin(a), 0.0, *q])
    rocks = np.array(rocks, dtype=float).reshape(-1, 7)
    if len(rocks):
        rocks[:, 2] = terrain_height(heights, spec, rocks[:, :2])
    return centres, rocks


def generate_world(spec: TierSpec, seed: int) -> World:
    """Build the world for ``seed``: the same (spec, seed) gives the same world, bit for bit."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise MjnavError(f"world seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x6D6A6E6176]))
    heights = generate_terrain(spec, rng)
    features = spec.features.any
    friction = np.full(heights.shape, spec.features.ground_friction)
    if features:
        # Features come from their own stream: the main stream's draws below (obstacles,
        # debris, start, goal, movers) follow the same sequence as without them.
        offsets, friction = generate_features(spec, seed)
        heights = np.clip(heights + offsets, *spec.terrain_range)
    traversability = traversability_map(heights, friction, spec)
    static_boxes, walls, cylinders = _static_obstacles(spec, rng)
    all_boxes = static_boxes + walls
    footprints = all_boxes + _arena_walls(spec)
    # v2: untraversable ground is occupied for SPL, reachability and spawns. The movers
    # keep v1's rule (clear of walls and static obstacles only), so they are as dense
    # as in v1 rather than crowded into the ground the robot can drive.
    blocked, cost = (~traversability.traversable, traversability.cost) if features else (None, None)
    static_map = build_static_map(footprints, cylinders, spec.arena_half, spec.map_cell, blocked, cost)
    mover_map = build_static_map(footprints, cylinders, spec.arena_half, spec.map_cell) if features else static_map
    debris_centres, rocks = _debris(spec, static_map, heights, rng)
    start, goal, field = _pick_start_goal(spec, static_map, rng, debris_centres)
    movers = _movers(spec, mover_map, rng, start, goal)
    yaw = rng.uniform(-np.pi, np.pi)
    if spec.flat_terrain:
        # The same world with its terrain flattened: start, goal, obstacles and movers
        # as drawn on the real terrain; heights, surfaces and their blocking removed.
        heights = np.zeros_like(heights)
        friction = np.full(heights.shape, spec.features.ground_friction)
        traversability = traversability_map(heights, friction, spec)
        static_map = build_static_map(footprints, cylinders, spec.arena_half, spec.map_cell)
        field = None
        if len(rocks):
            rocks = rocks.copy()
            rocks[:, 2] = 0.0
    spl_length = shortest_path_length(static_map, start, goal, spec.robot.footprint_radius, field)
    return World(
        spec=spec, seed=int(seed), heights=heights,
        boxes=np.array(all_boxes, dtype=float).reshape(-1, 5), n_static_boxes=len(static_boxes),
        cylinders=np.array(cylinders, dtype=float).reshape(-1, 3), rocks=rocks, movers=movers,
        start=np.array([start[0], start[1], yaw]), goal=np.asarray(goal, float),
        static_map=static_map, shortest_path_length=spl_length,
        friction=friction, traversability=traversability,
    )
