"""Frames of an mjnav episode: MuJoCo's own scene plus the overlays it lacks.

:class:`EpisodeRenderer` draws a chase view, a top-down view or both side by side.
``mujoco.Renderer`` owns the offscreen GL context, the scene and the pixel
read-back (see :mod:`mjnav.tools.gl`); this module adds what MuJoCo does not
draw: the goal beacon, the LiDAR scan the agent saw (beams to their hit points),
the trail driven so far, a heading arrow and a map of the ground in the top
view, and a caption with the step and the outcome.

The top view's ground map depends on the tier. The v1 tiers' rolling hills are a
40 x 40 grid of height-coloured tiles. Tiers with terrain features (v2) are shaded
from the world's own data at the traversability map's 0.1 m cells: height colour
darkened by slope, mud brown, ice pale blue, and untraversable ground tinted red;
cells of one quantised colour are merged into rectangles, so the map costs a few
thousand geoms at most (:data:`mjnav.tools.terrain_map.TERRAIN_GEOM_BUDGET`).

Two details of the simulation shape the renderer:

* The terrain geom has alpha 0 when the LiDAR must not see the ground (MuJoCo's
  rangefinders skip alpha-0 geoms, and so does its scene builder). The renderer
  sets alpha 1 only while it builds the scene and restores it at once, so the
  physics and the LiDAR never see the change.
* Every episode writes new heights into ``model.hfield_data``. The render context
  keeps its own copy of the heightfield, so the renderer re-uploads it whenever the
  episode's world changes.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjnav.errors import MjnavError
from mjnav.sim.geometry import beam_angles
from mjnav.tools.gl import open_renderer, render_with_caption, upload_hfield
from mjnav.tools import terrain_map
from mjnav.tools.terrain_map import LEGEND as _LEGEND, terrain_map_boxes
from mjnav.tools.views import DEFAULT_HEIGHT, DEFAULT_WIDTH, VIEWS  # noqa: F401  (re-exported)

VIEW_CAMERAS = {"chase": "robot/chase", "top": "top"}
"""The MJCF camera behind each single view."""

_MIN_SIZE = 32
_TRAIL_RGBA = np.array([1.0, 0.85, 0.1, 1.0], np.float32)
_BEAM_RGBA = np.array([1.0, 0.15, 0.15, 0.35], np.float32)
_HIT_RGBA = np.array([1.0, 0.1, 0.1, 1.0], np.float32)
_GOAL_RGBA = np.array([0.1, 0.95, 0.25, 0.55], np.float32)
_HEADING_RGBA = np.array([1.0, 0.45, 0.0, 1.0], np.float32)
_HEIGHT_TILES = 40
"""The top view draws the terrain as a 40 x 40 height-coloured map (0.5 m tiles on
the 20 m arena). The relief is a few cm over metres, too gentle for shading to show
from 27 m up, so height is shown as colour instead."""
_LOW_RGB, _HIGH_RGB = terrain_map.LOW_RGB, terrain_map.HIGH_RGB
_MAX_BEAM_LINES = 90
"""Beams drawn as lines per frame (every k-th beam); every hit point is drawn."""
_SUN_DIR = np.array([-0.8, -0.4, -0.48]) / np.linalg.norm([-0.8, -0.4, -0.48])
"""A low sun (about 28 degrees up), for the render only: the model's light points
straight down and the headlight along the top camera, which leaves the gentle
terrain relief (a few cm) flat. Both are changed in the scene, not the model."""
_SUN_DIFFUSE = 1.0
_HEADLIGHT_DIFFUSE = 0.2
_HEADLIGHT_AMBIENT = 0.25
_IDENTITY = np.eye(3).ravel()


def check_view(view) -> str:
    """Return ``view`` if it is one of :data:`VIEWS`, else raise MjnavError."""
    if view not in VIEWS:
        raise MjnavError(f"unknown view {view!r}; valid views: {', '.join(VIEWS)}")
    return view


def check_frame_size(width, height, model=None) -> tuple[int, int]:
    """Validate the size of one view in pixels (even, at least 32, within the offscreen buffer)."""
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise MjnavError(f"video {name} must be an integer number of pixels, got {value!r}")
        if value < _MIN_SIZE or value % 2:
            # H.264 with 4:2:0 chroma needs even sizes.
            raise MjnavError(f"video {name} must be an even number >= {_MIN_SIZE}, got {value}")
    if model is not None:
        # mujoco.Renderer checks this too, in a multi-line ValueError; this names our file.
        limit_w, limit_h = model.vis.global_.offwidth, model.vis.global_.offheight
        if width > limit_w or height > limit_h:
            raise MjnavError(f"a view of {width}x{height} exceeds the model's offscreen buffer "
                             f"{limit_w}x{limit_h} (assets/mjcf/arena.xml, <visual><global>)")
    return int(width), int(height)


class EpisodeRenderer:
    """Renders frames of one mjnav environment (any tier) offscreen.

    Call :meth:`frame` with each timestep of an episode (``run_episode``'s
    ``on_step`` hook does this); it returns an ``(height, W, 3)`` uint8 RGB image,
    where ``W`` is ``width`` for one view and ``2 * width`` for ``both``. The
    renderer only reads the simulation: rendering leaves physics and LiDAR as
    they were. Close it (or use it as a context manager) to free the GL context.
    Raises MjnavError for a bad view or size, or when no offscreen GL backend works.
    """

    def __init__(self, env, view: str = "both", width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT):
        self.view = check_view(view)
        self.width, self.height = check_frame_size(width, height, env.physics.model.ptr)
        self._env = env
        self._spec = env.task.spec
        beams = self._spec.lidar.beams
        angles = beam_angles(beams)
        self._beam_dirs = np.stack([np.cos(angles), np.sin(angles), np.zeros(beams)])  # body frame
        self._beam_stride = max(1, math.ceil(beams / _MAX_BEAM_LINES))
        # Room for the decorations: beams and hit points, the trail, the ground map.
        self._featured = bool(self._spec.features.any)
        map_geoms = terrain_map.TERRAIN_GEOM_BUDGET if self._featured else _HEIGHT_TILES ** 2
        self._extra_geoms = 2 * beams + self._spec.max_steps + map_geoms + 16
        self._trail: list[np.ndarray] = []
        self._world = None
        self._height_tiles: list = []
        self._option = mujoco.MjvOption()
        # The LiDAR is drawn from the agent's scan, not from raw sensordata.
        self._option.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = 0
        self._pixels = np.empty((self.height, self.width, 3), np.uint8)
        self._renderer = None
        self._model = None
        # Opened now, so that a missing GL backend fails before an episode runs.
        self._bind(env.physics)

    # ---- public ----------------------------------------------------------------
    @property
    def frame_size(self) -> tuple[int, int]:
        """(width, height) of the frames :meth:`frame` returns."""
        return self.width * len(self._views), self.height

    def track(self, timestep) -> None:
        """Follow the episode to ``timestep`` without drawing (the trail grows as with
        :meth:`frame`), so that a caller may render only some steps, e.g. the last."""
        physics = self._env.physics
        if physics.model.ptr is not self._model:
            self._bind(physics)
        task = self._env.task
        if task.world is not self._world:
            self._new_episode(task.world)
        elif timestep.first():
            self._trail = []
        pose = np.asarray(timestep.observation["pose"], np.float64)
        self._trail.append(np.array([pose[0], pose[1],
                                     float(task.world.terrain_height(pose[:2])) + 0.03]))

    def frame(self, timestep, agent_name: str = "") -> np.ndarray:
        """Render the environment's current state; ``timestep`` is the latest one."""
        self.track(timestep)
        task = self._env.task
        scan = np.asarray(timestep.observation["lidar"], np.float64)
        images = []
        for i, (name, cam_id) in enumerate(self._views):
            self._build_scene(name, cam_id, scan)
            # The caption goes on the first view only.
            images.append(render_with_caption(self._renderer, self._caption(task, agent_name), self._pixels)
                          if i == 0 else self._renderer.render())
        return np.concatenate(images, axis=1)

    @property
    def map_geoms(self) -> int:
        """Geoms the top view's ground map uses for the current world."""
        return len(self._height_tiles)

    def upload_terrain(self) -> None:
        """Copy the model's current heightfield to the GL context and rebuild the top
        view's ground map (done automatically whenever the episode's world changes;
        call it after editing ``hfield_data``)."""
        upload_hfield(self._renderer, self._hfield_id)
        world = self._world if self._world is not None else self._env.task.world
        if self._featured and world is not None:
            self._height_tiles = self._terrain_map(world)
        else:
            self._height_tiles = self._height_map()

    def close(self) -> None:
        """Free the GL context (safe to call twice)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ---- frames ----------------------------------------------------------------
    def _bind(self, physics) -> None:
        # dm_control's composer compiles a new model at an environment's first reset, so
        # a renderer made before it must move to that model: a renderer (and its GL
        # assets) belongs to one model, and the alpha trick must act on the live one.
        model = physics.model.ptr
        check_frame_size(self.width, self.height, model)
        task = self._env.task
        self._terrain_id = int(physics.bind(task.arena.terrain).element_id)
        # Geoms hidden from the LiDAR by alpha 0 that the viewer must see (ground, rocks, walls).
        self._hidden_ids = np.array(physics.bind(task.arena.ray_hidden_geoms()).element_id, dtype=int).reshape(-1)
        self._hfield_id = int(physics.bind(task.arena.hfield).element_id)
        self._chassis_id = int(physics.bind(task.robot.chassis).element_id)
        names = ("chase", "top") if self.view == "both" else (self.view,)
        views = []
        for name in names:
            cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, VIEW_CAMERAS[name])
            if cam_id < 0:
                raise MjnavError(f"the model has no camera {VIEW_CAMERAS[name]!r} for view {name!r}")
            views.append((name, cam_id))
        self._views = views
        self.close()
        self.backend, self._renderer = open_renderer(model, self.width, self.height,
                                                     model.ngeom + model.nsite + self._extra_geoms)
        self._model = model
        self._world = None  # the next frame uploads the heightfield and rebuilds the height map

    def _new_episode(self, world) -> None:
        self._world = world
        self._trail = []
        self.upload_terrain()

    def _caption(self, task, agent_name: str) -> tuple[str, str]:
        spec = self._spec
        who = f"{agent_name} on {spec.name}" if agent_name else spec.name
        labels = ("step", "outcome", "seed")
        values = (f"{task.step_count}/{spec.max_steps}  {who}",
                  task.outcome.upper() if task.outcome else "running", str(task.world.seed))
        if self._featured and any(name == "top" for name, _ in self._views):
            # The v2 map's legend (v1 captions stay as they were).
            labels += ("map",)
            values += (_LEGEND,)
        return "\n".join(labels), "\n".join(values)

    def _height_map(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The v1 height map: 40 x 40 boxes (half-size, centre, rgba) from the heightfield."""
        model, hid = self._model, self._hfield_id
        nrow, ncol = int(model.hfield_nrow[hid]), int(model.hfield_ncol[hid])
        adr = int(model.hfield_adr[hid])
        heights = model.hfield_data[adr:adr + nrow * ncol].reshape(nrow, ncol)  # in [0, 1], rows along +y
        rows = np.linspace(0, nrow, _HEIGHT_TILES + 1).astype(int)
        cols = np.linspace(0, ncol, _HEIGHT_TILES + 1).astype(int)
        sums = np.add.reduceat(np.add.reduceat(heights, rows[:-1], axis=0), cols[:-1], axis=1)
        means = sums / np.outer(np.diff(rows), np.diff(cols))
        span = np.ptp(means)
        level = (means - means.min()) / span if span > 1e-9 else np.full_like(means, 0.5)
        half_x, half_y = model.hfield_size[hid, 0], model.hfield_size[hid, 1]
        centre = model.geom_pos[self._terrain_id]
        xs = centre[0] - half_x + (cols[:-1] + cols[1:] - 1) / (ncol - 1) * half_x
        ys = centre[1] - half_y + (rows[:-1] + rows[1:] - 1) / (nrow - 1) * half_y
        size = np.array([half_x / _HEIGHT_TILES, half_y / _HEIGHT_TILES, 0.01])
        tiles = []
        for i, y in enumerate(ys):
            for j, x in enumerate(xs):
                rgb = _LOW_RGB + (_HIGH_RGB - _LOW_RGB) * np.float32(level[i, j])
                tiles.append((size, np.array([x, y, -0.02]), np.append(rgb, np.float32(1.0)).astype(np.float32)))
        return tiles

    def _hfield_heights(self) -> np.ndarray:
        """The model's heightfield in metres, (nrow, ncol), rows along +y."""
        model, hid = self._model, self._hfield_id
        nrow, ncol = int(model.hfield_nrow[hid]), int(model.hfield_ncol[hid])
        adr = int(model.hfield_adr[hid])
        data = model.hfield_data[adr:adr + nrow * ncol].reshape(nrow, ncol).astype(np.float64)
        # The geom sits at the tier's floor and spans size[2] above it.
        return float(model.geom_pos[self._terrain_id, 2]) + data * float(model.hfield_size[hid, 2])

    def _terrain_map(self, world) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The v2 ground map: boxes (half-size, centre, rgba) covering the arena."""
        model, hid = self._model, self._hfield_id
        return terrain_map_boxes(world, self._hfield_heights(), model.hfield_size[hid, :2],
                                 model.geom_pos[self._terrain_id], terrain_map.TERRAIN_GEOM_BUDGET)

    # ---- scene -------------------------------------------------------------
    def _build_scene(self, view: str, cam_id: int, scan: np.ndarray) -> None:
        model, scene = self._model, self._renderer.scene
        data = self._env.physics.data.ptr
        top = view == "top"
        ids = self._hidden_ids
        alphas = model.geom_rgba[ids, 3].copy()
        terrain_alpha = float(model.geom_rgba[self._terrain_id, 3])
        model.geom_rgba[ids, 3] = 1.0
        # The chase view shows the real heightfield; the top view a height map below it.
        model.geom_rgba[self._terrain_id, 3] = 0.0 if top else 1.0
        try:
            self._renderer.update_scene(data, cam_id, self._option)
        finally:
            model.geom_rgba[ids, 3] = alphas
            model.geom_rgba[self._terrain_id, 3] = terrain_alpha
        for k in range(scene.nlight):
            light = scene.lights[k]
            if light.headlight:
                light.diffuse[:] = _HEADLIGHT_DIFFUSE
                light.ambient[:] = _HEADLIGHT_AMBIENT
            else:
                light.dir[:] = _SUN_DIR
                light.diffuse[:] = _SUN_DIFFUSE
        # Around the arena the top camera sees only sky; a plain background is cheaper.
        scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = not top
        if top:
            self._add_height_map()
        self._add_goal(top)
        self._add_trail(3.0)  # pixels
        self._add_lidar(data, scan, top)
        if top:
            self._add_heading(data)

    def _add_geom(self, geom_type, size, pos, mat, rgba):
        scene = self._renderer.scene
        if scene.ngeom >= scene.maxgeom:
            return None
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, geom_type, np.asarray(size, np.float64), np.asarray(pos, np.float64), mat, rgba)
        geom.category = mujoco.mjtCatBit.mjCAT_DECOR
        scene.ngeom += 1
        return geom

    def _add_connector(self, geom_type, width, start, end, rgba):
        geom = self._add_geom(geom_type, np.zeros(3), np.zeros(3), _IDENTITY, rgba)
        if geom is not None:
            mujoco.mjv_connector(geom, geom_type, width, start, end)
        return geom

    def _add_height_map(self) -> None:
        for size, pos, rgba in self._height_tiles:
            self._add_geom(mujoco.mjtGeom.mjGEOM_BOX, size, pos, _IDENTITY, rgba)

    def _add_goal(self, top: bool) -> None:
        world = self._world
        gx, gy = world.goal
        gz = float(world.terrain_height(world.goal))
        # A beacon: tall enough to see from the chase camera across the arena.
        height = 0.8
        self._add_geom(mujoco.mjtGeom.mjGEOM_CYLINDER, [0.06 if not top else 0.12, height / 2, 0],
                       [gx, gy, gz + height / 2], _IDENTITY, _GOAL_RGBA)
        if top:
            self._add_geom(mujoco.mjtGeom.mjGEOM_CYLINDER, [self._spec.goal_radius, 0.02, 0],
                           [gx, gy, gz + 0.6], _IDENTITY, _GOAL_RGBA)

    def _add_trail(self, width: float) -> None:
        points = self._trail
        for a, b in zip(points[:-1], points[1:]):
            if np.allclose(a, b):
                continue
            self._add_connector(mujoco.mjtGeom.mjGEOM_LINE, width, a, b, _TRAIL_RGBA)

    def _add_lidar(self, data, scan: np.ndarray, top: bool) -> None:
        lidar = self._spec.lidar
        rot = data.xmat[self._chassis_id].reshape(3, 3)
        origin = data.xpos[self._chassis_id] + rot[:, 2] * lidar.mount_height
        ends = origin + (rot @ self._beam_dirs * scan).T
        hit = scan < lidar.max_range - 0.5 * lidar.quantum
        line_width = 1.5 if top else 1.0
        for i in range(0, len(scan), self._beam_stride):
            if hit[i]:
                self._add_connector(mujoco.mjtGeom.mjGEOM_LINE, line_width, origin, ends[i], _BEAM_RGBA)
        # Hit points are small cubes: 12 triangles each, where a sphere has hundreds,
        # which matters for a software rasteriser drawing up to 360 of them per view.
        half = 0.07 if top else 0.025
        for i in np.flatnonzero(hit):
            self._add_geom(mujoco.mjtGeom.mjGEOM_BOX, [half, half, half], ends[i], _IDENTITY, _HIT_RGBA)

    def _add_heading(self, data) -> None:
        # From 27 m up the 0.44 m robot is a few pixels: an arrow shows where it is and faces.
        rot = data.xmat[self._chassis_id].reshape(3, 3)
        start = data.xpos[self._chassis_id] + np.array([0, 0, 0.5])
        self._add_connector(mujoco.mjtGeom.mjGEOM_ARROW, 0.12, start, start + 0.9 * rot[:, 0], _HEADING_RGBA)


# ---- the v2 ground map -----------------------------------------------------------
