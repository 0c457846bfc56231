"""Headless episode video: a chase view and a top-down view of an mjnav episode.

Each frame shows the goal, the LiDAR scan the agent saw (beams to their hit points),
the trail driven so far and a caption with the step and the outcome. Frames come
from MuJoCo's own OpenGL renderer in an offscreen context: EGL by default (Mesa on
a CPU, the NVIDIA driver on a GPU), or whatever ``MUJOCO_GL`` names. The backend is
picked when a renderer is created, never when this module is imported; the
``mjnav`` CLI sets ``MUJOCO_GL=egl`` before anything imports mujoco.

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
import os
import tempfile
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from mjnav.errors import MjnavError

VIEWS = ("chase", "top", "both")
"""``chase``: behind the robot; ``top``: the whole arena from above; ``both``: side by side."""
VIEW_CAMERAS = {"chase": "robot/chase", "top": "top"}
"""The MJCF camera behind each single view."""
DEFAULT_WIDTH = 320
"""Default width of one view in pixels; ``both`` puts two views side by side."""
DEFAULT_HEIGHT = 240
"""Default height of a view in pixels."""
EGL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libgles2"
"""Debian packages that give headless EGL through Mesa (FACTS.md, Rendering)."""
HOLD_LAST_S = 1.0
"""The last frame is held this long so the outcome can be read."""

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
_LOW_RGB = np.array([0.24, 0.30, 0.20], np.float32)
_HIGH_RGB = np.array([0.86, 0.76, 0.52], np.float32)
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
        limit_w, limit_h = model.vis.global_.offwidth, model.vis.global_.offheight
        if width > limit_w or height > limit_h:
            raise MjnavError(f"a view of {width}x{height} exceeds the model's offscreen buffer "
                             f"{limit_w}x{limit_h} (assets/mjcf/arena.xml, <visual><global>)")
    return int(width), int(height)


def check_video_path(out_path) -> Path:
    """Return ``out_path`` as a Path if an MP4 can be written there, else raise MjnavError."""
    if not isinstance(out_path, (str, os.PathLike)) or not str(out_path):
        raise MjnavError(f"video output path must be a file name ending in .mp4, got {out_path!r}")
    path = Path(out_path).expanduser()
    if path.suffix.lower() != ".mp4":
        raise MjnavError(f"video output must be an .mp4 file, got {str(path)!r}")
    if path.is_dir():
        raise MjnavError(f"video output {str(path)!r} is a directory; give a file name ending in .mp4")
    parent = path.parent
    if not parent.exists():
        raise MjnavError(f"cannot write {str(path)!r}: directory {str(parent)!r} does not exist")
    if not parent.is_dir():
        raise MjnavError(f"cannot write {str(path)!r}: {str(parent)!r} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise MjnavError(f"cannot write {str(path)!r}: directory {str(parent)!r} is not writable")
    return path


def _gl_context_class():
    """The offscreen GL context class named by ``MUJOCO_GL`` (EGL when unset)."""
    backend = os.environ.get("MUJOCO_GL", "").strip().lower() or "egl"
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        elif backend == "glfw":
            from mujoco.glfw import GLContext
        else:
            raise MjnavError(f"MUJOCO_GL={backend!r} cannot render offscreen; use MUJOCO_GL=egl "
                             "(or osmesa, or glfw with a display)")
    except ImportError as e:
        raise MjnavError(_backend_message(backend, e)) from e
    return backend, GLContext


def _backend_message(backend: str, error: BaseException) -> str:
    reason = " ".join(str(error).split()) or type(error).__name__
    if backend == "egl":
        return (f"headless rendering through EGL is not available ({reason}); "
                f"install the Mesa EGL packages: apt-get install {EGL_PACKAGES} "
                "(or, on an NVIDIA machine, the driver's libEGL)")
    if backend == "osmesa":
        return f"OSMesa rendering is not available ({reason}); install libosmesa6, or use MUJOCO_GL=egl"
    return f"MUJOCO_GL={backend} rendering is not available ({reason}); use MUJOCO_GL=egl on a headless machine"


def _font_scale(height: int):
    import mujoco
    if height <= 160:
        return mujoco.mjtFontScale.mjFONTSCALE_50
    if height <= 300:
        return mujoco.mjtFontScale.mjFONTSCALE_100
    if height <= 600:
        return mujoco.mjtFontScale.mjFONTSCALE_150
    return mujoco.mjtFontScale.mjFONTSCALE_200


class EpisodeRenderer:
    """Renders frames of one mjnav environment (any tier) in an offscreen GL context.

    Call :meth:`frame` with each timestep of an episode (``run_episode``'s
    ``on_step`` hook does this); it returns an ``(height, W, 3)`` uint8 RGB image,
    where ``W`` is ``width`` for one view and ``2 * width`` for ``both``. The
    renderer only reads the simulation: rendering leaves physics and LiDAR as
    they were. Close it (or use it as a context manager) to free the GL context.
    """

    def __init__(self, env, view: str = "both", width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT):
        import mujoco

        self.view = check_view(view)
        physics = env.physics
        model = physics.model.ptr
        self.width, self.height = check_frame_size(width, height, model)
        task = env.task
        self._env = env
        self._mujoco = mujoco
        self._model = model
        self._spec = task.spec
        self._terrain_id = int(physics.bind(task.arena.terrain).element_id)
        # Geoms hidden from the LiDAR by alpha 0 that the viewer must see (ground, rocks, walls).
        self._hidden_ids = np.array(physics.bind(task.arena.ray_hidden_geoms()).element_id, dtype=int).reshape(-1)
        self._hfield_id = int(physics.bind(task.arena.hfield).element_id)
        self._chassis_id = int(physics.bind(task.robot.chassis).element_id)
        names = ("chase", "top") if self.view == "both" else (self.view,)
        self._views = []
        for name in names:
            cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, VIEW_CAMERAS[name])
            if cam_id < 0:
                raise MjnavError(f"the model has no camera {VIEW_CAMERAS[name]!r} for view {name!r}")
            self._views.append((name, cam_id))
        beams = self._spec.lidar.beams
        self._beam_angles = np.arange(beams) * (2.0 * math.pi / beams)
        self._beam_stride = max(1, math.ceil(beams / _MAX_BEAM_LINES))
        self._trail: list[np.ndarray] = []
        self._world = None
        self._height_tiles: list = []
        self._gl = None
        self._context = None
        backend, context_class = _gl_context_class()
        try:
            self._gl = context_class(self.width, self.height)
            self._gl.make_current()
            self._context = mujoco.MjrContext(model, _font_scale(self.height).value)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        except MjnavError:
            self.close()
            raise
        except Exception as e:  # the GL stack reports missing drivers in many ways
            self.close()
            raise MjnavError(_backend_message(backend, e)) from e
        self.backend = backend
        extra = 2 * beams + self._spec.max_steps + _HEIGHT_TILES ** 2 + 16
        self._scene = mujoco.MjvScene(model, maxgeom=model.ngeom + model.nsite + extra)
        self._option = mujoco.MjvOption()
        # The LiDAR is drawn from the agent's scan below, not from raw sensordata.
        self._option.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = 0
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._pixels = np.empty((self.height, self.width, 3), np.uint8)

    # ---- public ----------------------------------------------------------------
    @property
    def frame_size(self) -> tuple[int, int]:
        """(width, height) of the frames :meth:`frame` returns."""
        return self.width * len(self._views), self.height

    def frame(self, timestep, agent_name: str = "") -> np.ndarray:
        """Render the environment's current state; ``timestep`` is the latest one."""
        mujoco = self._mujoco
        task = self._env.task
        if task.world is not self._world:
            self._new_episode(task.world)
        elif timestep.first():
            self._trail = []
        observation = timestep.observation
        pose = np.asarray(observation["pose"], np.float64)
        self._trail.append(np.array([pose[0], pose[1],
                                     float(task.world.terrain_height(pose[:2])) + 0.03]))
        caption = self._caption(task, agent_name)
        images = []
        self._gl.make_current()
        for i, (name, cam_id) in enumerate(self._views):
            self._build_scene(name, cam_id, np.asarray(observation["lidar"], np.float64))
            mujoco.mjr_render(self._rect, self._scene, self._context)
            if i == 0:
                mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT,
                                   self._rect, caption[0], caption[1], self._context)
            mujoco.mjr_readPixels(self._pixels, None, self._rect, self._context)
            images.append(self._pixels[::-1].copy())  # GL rows run bottom-up
        return np.ascontiguousarray(np.concatenate(images, axis=1))

    def upload_terrain(self) -> None:
        """Copy the model's current heightfield to the GL context and rebuild the top
        view's height map (done automatically whenever the episode's world changes;
        call it after editing ``hfield_data``)."""
        self._gl.make_current()
        self._mujoco.mjr_uploadHField(self._model, self._context, self._hfield_id)
        self._height_tiles = self._height_map()

    def _height_map(self) -> list[tuple[np.ndarray, np.ndarray]]:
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
        centre = self._model.geom_pos[self._terrain_id]
        xs = centre[0] - half_x + (cols[:-1] + cols[1:] - 1) / (ncol - 1) * half_x
        ys = centre[1] - half_y + (rows[:-1] + rows[1:] - 1) / (nrow - 1) * half_y
        tiles = []
        for i, y in enumerate(ys):
            for j, x in enumerate(xs):
                rgb = _LOW_RGB + (_HIGH_RGB - _LOW_RGB) * np.float32(level[i, j])
                tiles.append((np.array([x, y, -0.02]), np.append(rgb, np.float32(1.0)).astype(np.float32)))
        self._tile_half = (half_x / _HEIGHT_TILES, half_y / _HEIGHT_TILES)
        return tiles

    def close(self) -> None:
        """Free the GL context (safe to call twice)."""
        if self._context is not None:
            if self._gl is not None:
                self._gl.make_current()
            self._context.free()
            self._context = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    # ---- scene -------------------------------------------------------------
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
        return "\n".join(labels), "\n".join(values)

    def _build_scene(self, view: str, cam_id: int, scan: np.ndarray) -> None:
        mujoco, model, scene = self._mujoco, self._model, self._scene
        data = self._env.physics.data.ptr
        self._camera.fixedcamid = cam_id
        top = view == "top"
        ids = self._hidden_ids
        alphas = model.geom_rgba[ids, 3].copy()
        terrain_alpha = float(model.geom_rgba[self._terrain_id, 3])
        model.geom_rgba[ids, 3] = 1.0
        # The chase view shows the real heightfield; the top view a height map below it.
        model.geom_rgba[self._terrain_id, 3] = 0.0 if top else 1.0
        try:
            mujoco.mjv_updateScene(model, data, self._option, None, self._camera,
                                   mujoco.mjtCatBit.mjCAT_ALL.value, scene)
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
        scene = self._scene
        if scene.ngeom >= scene.maxgeom:
            return None
        geom = scene.geoms[scene.ngeom]
        self._mujoco.mjv_initGeom(geom, geom_type, np.asarray(size, np.float64), np.asarray(pos, np.float64),
                                  mat, rgba)
        geom.category = self._mujoco.mjtCatBit.mjCAT_DECOR
        scene.ngeom += 1
        return geom

    def _add_connector(self, geom_type, width, start, end, rgba):
        geom = self._add_geom(geom_type, np.zeros(3), np.zeros(3), _IDENTITY, rgba)
        if geom is not None:
            self._mujoco.mjv_connector(geom, geom_type, width, start, end)
        return geom

    def _add_height_map(self) -> None:
        box = self._mujoco.mjtGeom.mjGEOM_BOX
        size = [self._tile_half[0], self._tile_half[1], 0.01]
        for pos, rgba in self._height_tiles:
            self._add_geom(box, size, pos, _IDENTITY, rgba)

    def _add_goal(self, top: bool) -> None:
        mujoco, world = self._mujoco, self._world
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
        line = self._mujoco.mjtGeom.mjGEOM_LINE
        points = self._trail
        for a, b in zip(points[:-1], points[1:]):
            if np.allclose(a, b):
                continue
            self._add_connector(line, width, a, b, _TRAIL_RGBA)

    def _add_lidar(self, data, scan: np.ndarray, top: bool) -> None:
        mujoco, spec = self._mujoco, self._spec
        rot = data.xmat[self._chassis_id].reshape(3, 3)
        origin = data.xpos[self._chassis_id] + rot[:, 2] * spec.lidar.mount_height
        local = np.stack([np.cos(self._beam_angles), np.sin(self._beam_angles), np.zeros_like(self._beam_angles)])
        ends = origin + (rot @ local * scan).T
        hit = scan < spec.lidar.max_range - 0.5 * spec.lidar.quantum
        line_width = 1.5 if top else 1.0
        for i in range(0, len(scan), self._beam_stride):
            if hit[i]:
                self._add_connector(mujoco.mjtGeom.mjGEOM_LINE, line_width, origin, ends[i], _BEAM_RGBA)
        # Hit points are small cubes: 12 triangles each, where a sphere has hundreds,
        # which matters for a software rasteriser drawing up to 360 of them per view.
        half = 0.07 if top else 0.025
        box = mujoco.mjtGeom.mjGEOM_BOX
        for i in np.flatnonzero(hit):
            self._add_geom(box, [half, half, half], ends[i], _IDENTITY, _HIT_RGBA)

    def _add_heading(self, data) -> None:
        # From 27 m up the 0.44 m robot is a few pixels: an arrow shows where it is and faces.
        rot = data.xmat[self._chassis_id].reshape(3, 3)
        start = data.xpos[self._chassis_id] + np.array([0, 0, 0.5])
        self._add_connector(self._mujoco.mjtGeom.mjGEOM_ARROW, 0.12, start, start + 0.9 * rot[:, 0], _HEADING_RGBA)


class EpisodeVideo:
    """Streams one episode to an MP4 file, frame by frame.

    Pass :meth:`on_step` as ``run_episode``'s ``on_step`` hook, then call
    :meth:`close` for the summary; on an error call :meth:`abort` (the context
    manager form does both). The video goes to a temporary file beside
    ``out_path`` and replaces ``out_path`` only when complete. The output path is
    checked here, before anything runs; the GL context opens on the first frame.

    Args:
      out_path: the ``.mp4`` to write; its directory must exist.
      view: ``chase``, ``top`` or ``both`` (side by side).
      width, height: size of one view in pixels (even).
      fps: frames per second; by default one frame per control step (1 / control_dt).
      agent_name: shown in the caption.
      progress: show a tqdm progress bar.
    """

    def __init__(self, out_path, view: str = "both", width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT,
                 fps: Optional[float] = None, agent_name: str = "", progress: bool = True):
        self.path = check_video_path(out_path)
        self.view = check_view(view)
        self.width, self.height = check_frame_size(width, height)
        if fps is not None:
            if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
                raise MjnavError(f"fps must be a positive number, got {fps!r}")
        self.fps = fps
        self.agent_name = agent_name
        self.progress = progress
        self.frames = 0
        self._renderer: Optional[EpisodeRenderer] = None
        self._writer = None
        self._tmp: Optional[Path] = None
        self._bar = None
        self._last = None
        self._started = None
        self._outcome = None
        self._steps = 0
        self._summary: Optional[dict] = None

    def on_step(self, env, timestep) -> None:
        """Render and encode one frame (``run_episode``'s ``on_step`` hook)."""
        if self._renderer is None:
            self._open(env)
        frame = self._renderer.frame(timestep, self.agent_name)
        self._writer.send(frame)
        self._last = frame
        self.frames += 1
        self._outcome, self._steps = env.task.outcome, env.task.step_count
        if self._bar is not None:
            self._bar.update(1)

    def close(self) -> dict:
        """Finish the file and return a summary: ``path``; ``frames`` rendered (one per
        control step plus the reset) and ``video_frames`` in the file (the last frame is
        held for :data:`HOLD_LAST_S`); ``fps``; frame ``width`` and ``height``; ``view``;
        ``outcome`` and ``steps``; ``seconds`` of wall clock from the first frame and
        ``render_fps``, frames rendered per wall-clock second (simulation, rendering and
        encoding together); the GL ``backend``."""
        if self._summary is not None:
            return self._summary
        if self._renderer is None or self._writer is None:
            raise MjnavError(f"no video to finish for {str(self.path)!r}: no frames were rendered, "
                             "or the recording was aborted")
        try:
            held = int(round(HOLD_LAST_S * self.fps))
            for _ in range(held):
                self._writer.send(self._last)
            self._writer.close()
            self._writer = None
            os.replace(self._tmp, self.path)
            self._tmp = None
        finally:
            self._cleanup()
        elapsed = time.perf_counter() - self._started
        width, height = self._frame_size
        self._summary = {
            "path": str(self.path), "frames": self.frames, "video_frames": self.frames + held,
            "fps": self.fps, "width": width, "height": height, "view": self.view,
            "outcome": self._outcome, "steps": self._steps, "seconds": elapsed,
            "render_fps": self.frames / elapsed if elapsed > 0 else float("nan"), "backend": self._backend}
        return self._summary

    def abort(self) -> None:
        """Drop the partial file and free the renderer."""
        self._cleanup()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.abort()

    def _open(self, env) -> None:
        import imageio_ffmpeg

        spec = env.task.spec
        if self.fps is None:
            self.fps = 1.0 / spec.control_dt
        self._started = time.perf_counter()
        self._renderer = EpisodeRenderer(env, self.view, self.width, self.height)
        self._backend = self._renderer.backend
        self._frame_size = self._renderer.frame_size
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{self.path.stem}.", suffix=".partial.mp4", dir=self.path.parent)
            os.close(fd)
        except OSError as e:
            self._cleanup()
            raise MjnavError(f"cannot write in {str(self.path.parent)!r}: {e.strerror or e}") from e
        self._tmp = Path(tmp)
        self._writer = imageio_ffmpeg.write_frames(
            str(self._tmp), self._frame_size, fps=float(self.fps), codec="libx264", quality=7,
            macro_block_size=2, ffmpeg_log_level="error", output_params=["-preset", "veryfast"])
        self._writer.send(None)
        if self.progress:
            from tqdm import tqdm
            self._bar = tqdm(total=spec.max_steps + 1, unit="frame", desc=self.path.name, leave=False)

    def _cleanup(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self._writer is not None:
            try:
                self._writer.close()
            except Exception:
                pass
            self._writer = None
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
            self._tmp = None
        if self._renderer is not None:
            self._renderer.close()


def record_episode_video(env, policy: Callable, out_path, view: str = "both", width: int = DEFAULT_WIDTH,
                         height: int = DEFAULT_HEIGHT, fps: Optional[float] = None, agent_name: str = "policy",
                         progress: bool = True) -> dict:
    """Run one episode of ``policy`` in ``env`` (through ``run_episode``) and write it as an MP4.

    ``width`` and ``height`` are the size of one view; ``view="both"`` gives frames
    ``2 * width`` wide. Returns :meth:`EpisodeVideo.close`'s summary plus ``record``,
    the episode's ``EpisodeRecord`` as a dict. Raises MjnavError for a bad output
    path, view or size, or when no offscreen GL backend is available.
    """
    from mjnav.eval.rollout import run_episode

    video = EpisodeVideo(out_path, view, width, height, fps, agent_name, progress)
    with video:
        record = run_episode(env, policy, agent_name, on_step=video.on_step)
    summary = video.close()
    summary["record"] = record.to_dict()
    return summary


# ---- bench integration ---------------------------------------------------------

def add_video_arguments(parser) -> None:
    """Add ``--video-dir DIR``, ``--videos K`` and ``--video-view`` to an argparse parser."""
    group = parser.add_argument_group("videos")
    group.add_argument("--video-dir", type=Path, default=None,
                       help="write MP4s of the first episodes of each agent into DIR (created if missing)")
    group.add_argument("--videos", type=int, default=None, metavar="K",
                       help="how many episodes per agent and tier to record (default 1 with --video-dir)")
    group.add_argument("--video-view", default="both", choices=VIEWS, help="camera view of the videos")


def videos_requested(args) -> int:
    """How many episodes per agent the parsed ``args`` ask to record (0: none).

    Validates the video options and creates ``--video-dir``; raises MjnavError
    for ``--videos`` without ``--video-dir`` or a negative count.
    """
    video_dir, count = getattr(args, "video_dir", None), getattr(args, "videos", None)
    if video_dir is None:
        if count:
            raise MjnavError("--videos needs --video-dir DIR")
        return 0
    count = 1 if count is None else count
    if count < 0:
        raise MjnavError(f"--videos must be >= 0, got {count}")
    video_dir = Path(video_dir).expanduser()
    if video_dir.exists() and not video_dir.is_dir():
        raise MjnavError(f"--video-dir {str(video_dir)!r} is not a directory")
    try:
        video_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise MjnavError(f"cannot create --video-dir {str(video_dir)!r}: {e.strerror or e}") from e
    return count


def bench_video_path(video_dir, tier: str, agent_name: str, episode: int) -> Path:
    """``DIR/<tier>_<agent>_ep<NNN>.mp4``, with the agent name made file-safe."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in Path(str(agent_name)).stem) or "agent"
    return Path(video_dir).expanduser() / f"{tier}_{safe}_ep{episode:03d}.mp4"


def bench_episode_video(args, tier: str, agent_name: str, episode: int) -> Optional[EpisodeVideo]:
    """An :class:`EpisodeVideo` for held-out ``episode`` if the bench ``args`` ask for
    one (``episode < --videos``), else None. Use its ``on_step`` in ``run_episode``,
    so the video shows exactly the episode the bench scored::

        video = bench_episode_video(args, tier, name, i)
        with video or contextlib.nullcontext():
            record = run_episode(env, policy, name, on_step=video.on_step if video else None)
        if video:
            video.close()
    """
    if episode >= videos_requested(args):
        return None
    return EpisodeVideo(bench_video_path(args.video_dir, tier, agent_name, episode), view=args.video_view,
                        agent_name=agent_name, progress=False)


def held_out_world_seeds(tier: str, n: int) -> list[int]:
    """World seeds of held-out episodes 0..n-1 of ``tier``, exactly as ``mjnav bench``
    runs them (the tier's published set in ``eval/episodes``). Raises MjnavError when
    the set is missing or has fewer than ``n`` episodes."""
    from mjnav.eval.episodes import load_episode_set

    return list(load_episode_set(tier, n, verify=False).seeds)


def record_videos_for_bench(args, tier: str, agent_name: str, policy: Callable, **env_overrides) -> list[dict]:
    """Record the first ``--videos`` held-out episodes of one agent on one tier.

    Runs each episode afresh (the world seeds of :func:`held_out_world_seeds`, as the
    bench does) in its own environment, so the bench loop needs no changes; for a policy
    that acts deterministically these are the episodes the bench scored. Returns one
    summary per video (see :func:`record_episode_video`); an empty list when the
    args ask for none.
    """
    count = videos_requested(args)
    if not count:
        return []
    from mjnav.envs.dm import make_env

    summaries = []
    for i, seed in enumerate(held_out_world_seeds(tier, count)):
        env = make_env(tier, world_seeds=[seed], **env_overrides)
        summaries.append(record_episode_video(
            env, policy, bench_video_path(args.video_dir, tier, agent_name, i), view=args.video_view,
            agent_name=agent_name, progress=False))
    return summaries
