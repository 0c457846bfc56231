"""The arena entity: terrain heightfield, walls and fixed slots for a tier's obstacles.

One compiled model serves every episode of a tier. The arena declares a fixed
number of slots (static boxes and cylinders, passage walls, debris rocks, mocap
movers) sized from the tier spec; each episode writes its world into them
(``apply_world``) together with the terrain heights, so no episode recompiles.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

from mjnav.resources import mjcf_path
from mjnav.sim.dm_control_quiet import composer, mjcf
from mjnav.sim.tiers import TierSpec
from mjnav.sim.world import OBSTACLE_HALF_HEIGHT, ROCK_LIBRARY_SIZE, WALL_THICKNESS, World

TERRAIN_BASE = 0.1
"""Thickness of the heightfield's base below z = 0, m."""
TERRAIN_RGBA = (0.42, 0.38, 0.3)
ROCK_RGBA = (0.5, 0.45, 0.4)


def rock_meshes(spec: TierSpec) -> list[np.ndarray]:
    """The tier's rock library: irregular convex rocks built with trimesh.

    A fixed seed per tier keeps the compiled model identical across runs; sizes
    span ``spec.rock_size``. Returns one (V, 3) vertex array per rock (MuJoCo takes
    their convex hull).
    """
    rng = np.random.default_rng(7)
    lo, hi = spec.rock_size
    meshes = []
    for k in range(ROCK_LIBRARY_SIZE):
        sphere = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
        jitter = rng.uniform(0.7, 1.15, size=(len(sphere.vertices), 1))
        axes = rng.uniform(0.6, 1.0, size=3) * np.array([1.0, 1.0, 0.7])
        size = lo + (hi - lo) * k / max(1, ROCK_LIBRARY_SIZE - 1)
        hull = trimesh.Trimesh(sphere.vertices * jitter * axes * size).convex_hull
        meshes.append(np.asarray(hull.vertices))
    return meshes


def _box_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


class NavArena(composer.Entity):
    """The 20 x 20 m world of a tier, with slots filled per episode."""

    def _build(self, spec: TierSpec, name: str = "arena"):
        self._spec = spec
        root = mjcf.from_path(str(mjcf_path("arena.xml")))
        root.model = name
        root.option.timestep = spec.physics_dt
        self._mjcf_root = root
        half = spec.arena_half
        n = int(round(spec.arena_size / spec.map_cell)) + 1
        # Obstacles and terrain collide with the robot only (contype 0, conaffinity 1).
        obstacle = dict(contype=0, conaffinity=1)
        floor, ceiling = spec.terrain_range
        self._hfield = root.asset.add("hfield", name="terrain", nrow=n, ncol=n,
                                      size=[half, half, ceiling - floor, TERRAIN_BASE])
        alpha = 1.0 if spec.lidar.sees_terrain else 0.0
        # v2 surfaces: the terrain carries the lowest surface friction and each tyre the
        # local one (MuJoCo's max rule; see Navigate._apply_surface_friction).
        f = spec.features
        ground_mu = min(f.ground_friction, f.mud_friction, f.ice_friction) if f.any else 1.0
        terrain_pos = {"pos": [0, 0, floor]} if floor else {}
        self._terrain = root.worldbody.add("geom", name="terrain", type="hfield", hfield="terrain",
                                           rgba=[*TERRAIN_RGBA, alpha], friction=[ground_mu, 0.01, 0.001],
                                           **terrain_pos, **obstacle)
        t = WALL_THICKNESS / 2
        inner = half - 2 * t
        # Boundary walls: for contact and the LiDAR, four inward-facing planes on the
        # walls' inner faces (a ray/plane test is a dot product; the 10 m boxes'
        # bounding spheres meet every beam, which cost ~20 us per 360-beam scan). For the
        # eye, the boxes themselves, hidden from rays like the ground (alpha 0).
        self._walls, self._wall_looks = [], []
        for i, ((x, y, hx, hy), axes) in enumerate(zip(
                [(0, half - t, half, t), (0, -half + t, half, t), (half - t, 0, t, half), (-half + t, 0, t, half)],
                [(1, 0, 0, 0, 0, 1), (-1, 0, 0, 0, 0, 1), (0, -1, 0, 0, 0, 1), (0, 1, 0, 0, 0, 1)])):
            face = [x - np.sign(x) * t, y - np.sign(y) * t, OBSTACLE_HALF_HEIGHT]
            self._walls.append(root.worldbody.add(
                "geom", name=f"wall_{i}", type="plane", pos=face, xyaxes=list(axes),
                size=[inner, OBSTACLE_HALF_HEIGHT, 0.1], rgba=[0.55, 0.55, 0.6, 0.02], **obstacle))
            self._wall_looks.append(root.worldbody.add(
                "geom", name=f"wall_look_{i}", type="box", pos=[x, y, OBSTACLE_HALF_HEIGHT],
                size=[hx, hy, OBSTACLE_HALF_HEIGHT], rgba=[0.55, 0.55, 0.6, 0.0], contype=0, conaffinity=0))
        n_boxes = (spec.n_static + 1) // 2 + 2 * spec.n_passages + 4 * spec.n_chicanes
        n_static_boxes = (spec.n_static + 1) // 2
        self._boxes = [root.worldbody.add(
            "geom", name=f"box_{i}", type="box", size=[0.3, 0.3, OBSTACLE_HALF_HEIGHT],
            material="obstacle" if i < n_static_boxes else "wall", **obstacle) for i in range(n_boxes)]
        self._cylinders = [root.worldbody.add(
            "geom", name=f"cylinder_{i}", type="cylinder", size=[0.3, OBSTACLE_HALF_HEIGHT],
            material="obstacle", **obstacle) for i in range(spec.n_static // 2)]
        for k, verts in enumerate(rock_meshes(spec)):
            root.asset.add("mesh", name=f"rock_{k}", vertex=verts.ravel().tolist())
        # Rocks are ground clutter like the terrain: hidden from the LiDAR the same way
        # (alpha 0, no material), shown by the renderer (see ``ray_hidden_geoms``).
        self._rocks = [root.worldbody.add(
            "geom", name=f"rock_{i}", type="mesh", mesh=f"rock_{i % ROCK_LIBRARY_SIZE}",
            rgba=[*ROCK_RGBA, alpha], friction=[1.0, 0.01, 0.001], **obstacle)
            for i in range(spec.n_debris_patches * spec.rocks_per_patch)]
        self._movers = []
        for i in range(spec.n_moving):
            body = root.worldbody.add("body", name=f"mover_{i}", mocap=True, pos=[0, 0, -5])
            self._movers.append(body.add("geom", name=f"mover_{i}", type="cylinder",
                                         size=[0.25, OBSTACLE_HALF_HEIGHT], material="mover", **obstacle))
        self._mover_bodies = [g.parent for g in self._movers]
        goal = root.worldbody.add("body", name="goal", mocap=True, pos=[0, 0, 0])
        goal.add("site", name="goal", type="cylinder", size=[spec.goal_radius, 0.01], material="goal")
        self._goal_body = goal

    @property
    def mjcf_model(self):
        """The arena's MJCF root."""
        return self._mjcf_root

    def attach_robot(self, robot: composer.Entity):
        """Attach the robot on a free joint."""
        frame = self.attach(robot)
        frame.add("freejoint")
        return frame

    def obstacle_geoms(self) -> list:
        """Every geom whose contact with the robot is a collision."""
        return self._walls + self._boxes + self._cylinders + self._movers

    def ray_hidden_geoms(self) -> list:
        """Geoms the LiDAR does not see (alpha 0) but a viewer should: the ground
        (terrain and debris, unless the tier sets ``lidar.sees_terrain``) and the
        boundary walls' boxes (the LiDAR sees their planes). Renderers make them
        opaque around their own scene update."""
        ground = [] if self._spec.lidar.sees_terrain else self.traversable_geoms()
        return ground + self._wall_looks

    def traversable_geoms(self) -> list:
        """Geoms the robot may touch freely: terrain and debris."""
        return [self._terrain] + self._rocks

    def apply_world(self, physics, world: World) -> None:
        """Write an episode's world into the compiled model's slots."""
        model = physics.model
        spec = self._spec
        floor, ceiling = spec.terrain_range
        hid = physics.bind(self._hfield).element_id
        adr, nr, nc = model.hfield_adr[hid], model.hfield_nrow[hid], model.hfield_ncol[hid]
        if floor:
            model.hfield_data[adr:adr + nr * nc] = ((world.heights - floor) / (ceiling - floor)).ravel()
        else:
            model.hfield_data[adr:adr + nr * nc] = (world.heights / ceiling).ravel()
        self._place(physics, self._boxes, world.boxes, kind="box")
        self._place(physics, self._cylinders, world.cylinders, kind="cylinder")
        if len(self._rocks):
            ids = physics.bind(self._rocks).element_id
            model.geom_pos[ids] = world.rocks[:, :3]
            model.geom_quat[ids] = world.rocks[:, 3:]
            model.geom_sameframe[ids] = 0  # see _place
        if len(self._movers):
            ids = physics.bind(self._movers).element_id
            radius = np.array([m.radius for m in world.movers])
            model.geom_size[ids, 0] = radius
            model.geom_rbound[ids] = np.hypot(radius, OBSTACLE_HALF_HEIGHT)
            model.geom_aabb[ids, 3:5] = radius[:, None]
        goal_z = float(world.terrain_height(world.goal)) + 0.01
        physics.bind(self._goal_body).mocap_pos = [world.goal[0], world.goal[1], goal_z]

    def _place(self, physics, geoms, rows, kind):
        if not len(geoms):
            return
        model = physics.model
        ids = physics.bind(geoms).element_id
        # The slots compile at the world origin, so MuJoCo marks them as sharing
        # their body's frame (geom_sameframe) and kinematics would ignore the
        # pos/quat written here: physics and LiDAR would see every slot at (0, 0).
        model.geom_sameframe[ids] = 0
        xy = rows[:, :2]
        world_z = OBSTACLE_HALF_HEIGHT
        model.geom_pos[ids] = np.column_stack([xy, np.full(len(ids), world_z)])
        if kind == "box":
            half = np.column_stack([rows[:, 3], rows[:, 4], np.full(len(ids), OBSTACLE_HALF_HEIGHT)])
            model.geom_size[ids] = half
            model.geom_quat[ids] = np.array([_box_quat(y) for y in rows[:, 2]])
            model.geom_rbound[ids] = np.linalg.norm(half, axis=1)
            model.geom_aabb[ids, 3:] = half
        else:
            r = rows[:, 2]
            model.geom_size[ids, 0] = r
            model.geom_size[ids, 1] = OBSTACLE_HALF_HEIGHT
            model.geom_rbound[ids] = np.hypot(r, OBSTACLE_HALF_HEIGHT)
            model.geom_aabb[ids, 3:] = np.column_stack([r, r, np.full(len(ids), OBSTACLE_HALF_HEIGHT)])

    @property
    def mover_bodies(self):
        """Mocap bodies of the moving obstacles, in world order."""
        return self._mover_bodies

    @property
    def hfield(self):
        """The terrain heightfield asset (renderers re-upload it per episode)."""
        return self._hfield

    @property
    def terrain(self):
        """The terrain geom."""
        return self._terrain
