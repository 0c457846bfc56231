"""The top view of featured (v2) terrain: shaded from the world's data, geoms bounded.

``tests/conftest.py`` sets ``MUJOCO_GL=egl`` before mujoco is imported. Frames are
small (160x120, or 240x240 where pixels are sampled) to stay cheap through Mesa.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import mjnav
from mjnav.seeds import BENCHMARK_SEED_BASE
from mjnav.tools import scene, terrain_map
from mjnav.tools.scene import EpisodeRenderer
from mjnav.tools.terrain_map import TERRAIN_GEOM_BUDGET

EMPTY = {"n_static": 0, "n_moving": 0, "n_debris_patches": 0, "n_passages": 0, "n_chicanes": 0}
SEED = BENCHMARK_SEED_BASE


def _decor(renderer, geom_type) -> int:
    sc = renderer._renderer.scene
    return sum(1 for k in range(sc.ngeom) if sc.geoms[k].category == mujoco.mjtCatBit.mjCAT_DECOR
               and sc.geoms[k].type == geom_type)


def test_v2_top_view_renders_with_its_map_robot_obstacles_and_trail():
    env = mjnav.make_env("high-v2", world_seeds=[SEED], max_steps=30)
    timestep = env.reset()
    with EpisodeRenderer(env, "top", 160, 120) as renderer:
        for _ in range(4):
            renderer.frame(timestep)
            timestep = env.step(0)
        frame = renderer.frame(timestep)
        sc = renderer._renderer.scene
        assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
        assert frame.std() > 10
        # The map is bounded and every other decoration still fits in the scene.
        assert 0 < renderer.map_geoms <= TERRAIN_GEOM_BUDGET
        assert sc.ngeom < sc.maxgeom
        chassis = renderer._chassis_id
        assert any(sc.geoms[k].objtype == mujoco.mjtObj.mjOBJ_GEOM and sc.geoms[k].objid == chassis
                   for k in range(sc.ngeom))
        n_model_geoms = sum(1 for k in range(sc.ngeom) if sc.geoms[k].objtype == mujoco.mjtObj.mjOBJ_GEOM)
        assert n_model_geoms >= len(env.task.world.boxes) + len(env.task.world.cylinders)
        assert _decor(renderer, mujoco.mjtGeom.mjGEOM_ARROW) == 1  # the heading
        assert _decor(renderer, mujoco.mjtGeom.mjGEOM_LINE) >= 1  # trail and beams
        # The map's boxes tile the whole arena once.
        tiles = renderer._height_tiles
        area = sum(4 * size[0] * size[1] for size, _, _ in tiles)
        assert area == pytest.approx(env.task.spec.arena_size ** 2)
        # Drawn below the lowest ground the tier can have, at the traversability cells.
        assert all(pos[2] < env.task.spec.terrain_range[0] for _, pos, _ in tiles)
        assert min(min(size[0], size[1]) for size, _, _ in tiles) == pytest.approx(env.task.spec.map_cell / 2)


def _pixels(env, renderer, points_xy, z, width, height):
    """(row, col) pixels of world points seen by the top camera."""
    data = env.physics.data.ptr
    cam = dict(renderer._views)["top"]
    pos, rot = data.cam_xpos[cam], data.cam_xmat[cam].reshape(3, 3)
    f = 0.5 * height / math.tan(math.radians(env.physics.model.ptr.cam_fovy[cam]) / 2)
    pts = np.column_stack([points_xy, np.full(len(points_xy), z)])
    local = (pts - pos) @ rot  # camera frame: x right, y up, looking along -z
    cols = width / 2 + f * local[:, 0] / -local[:, 2]
    rows = height / 2 - f * local[:, 1] / -local[:, 2]
    return np.round(rows).astype(int), np.round(cols).astype(int)


def _interior(mask: np.ndarray, radius: int) -> np.ndarray:
    """Cells whose (2 radius + 1)^2 neighbourhood lies in ``mask``."""
    out = mask.copy()
    for di in range(-radius, radius + 1):
        for dj in range(-radius, radius + 1):
            out &= np.roll(np.roll(mask, di, axis=0), dj, axis=1)
    out[:radius] = out[-radius:] = False
    out[:, :radius] = out[:, -radius:] = False
    return out


def _sample(env, renderer, frame, cells, rng, n=60):
    world = env.task.world
    rows, cols = np.nonzero(cells)
    xy = world.static_map.cell_to_world(rows, cols)
    # Away from the robot and the goal.
    far = (np.linalg.norm(xy - world.start[:2], axis=1) > 2.0) & (np.linalg.norm(xy - world.goal, axis=1) > 1.5)
    xy = xy[far]
    h, w = frame.shape[:2]
    pr, pc = _pixels(env, renderer, xy, env.task.spec.terrain_range[0] - 0.01, w, h)
    assert len(pr) >= 10, "too few cells of this kind to sample"
    pick = rng.choice(len(pr), size=min(n, len(pr)), replace=False)
    return pr[pick], pc[pick]


def test_untraversable_ice_and_mud_cells_show_their_colours():
    """Pixels over cells of known kinds, in the v2 render and in the same world flattened.
    Both views are drawn so that the caption lies on the chase view, not the map."""
    size = 240
    frames = {}
    for flat in (False, True):
        env = mjnav.make_env("high-v2", world_seeds=[SEED], flat_terrain=flat, **EMPTY)
        timestep = env.reset()
        with EpisodeRenderer(env, "both", size, size) as renderer:
            frames[flat] = renderer.frame(timestep)[:, size:].astype(int)
            if not flat:
                real_env, real_renderer = env, renderer
    world = real_env.task.world
    trav = world.traversability
    features = world.spec.features
    rng = np.random.default_rng(0)
    image, flat_image = frames[False], frames[True]

    def crimson(px):
        r, g, b = px[..., 0], px[..., 1], px[..., 2]
        return (r > 2 * g) & (r > 1.4 * b) & (r > 90)

    blocked = _interior(~trav.traversable, 3)
    rows, cols = _sample(real_env, real_renderer, image, blocked, rng)
    assert crimson(image[rows, cols]).mean() > 0.9
    assert crimson(flat_image[rows, cols]).mean() < 0.1  # flattened, the same ground is drivable

    ground = np.isclose(trav.friction, features.ground_friction)
    plain = _interior(trav.traversable & ground & (np.degrees(trav.slope) < 6), 3)
    rows, cols = _sample(real_env, real_renderer, image, plain, rng)
    assert crimson(image[rows, cols]).mean() < 0.1

    ice = _interior(trav.traversable & np.isclose(trav.friction, features.ice_friction), 2)
    rows, cols = _sample(real_env, real_renderer, image, ice, rng)
    px = image[rows, cols]
    assert ((px[:, 2] > px[:, 0] + 20) & (px[:, 2] > 150)).mean() > 0.9  # pale blue

    mud = _interior(trav.traversable & np.isclose(trav.friction, features.mud_friction), 2)
    rows, cols = _sample(real_env, real_renderer, image, mud, rng)
    px = image[rows, cols]
    assert ((px[:, 0] > px[:, 1] + 15) & (px[:, 1] > px[:, 2] + 15)).mean() > 0.9  # brown


def test_v1_top_view_keeps_its_height_tiles():
    env = mjnav.make_env("high-v1", world_seeds=[SEED], max_steps=4)
    timestep = env.reset()
    with EpisodeRenderer(env, "top", 160, 120) as renderer:
        renderer.frame(timestep)
        assert renderer.map_geoms == scene._HEIGHT_TILES ** 2
        sizes = {tuple(np.round(size, 6)) for size, _, _ in renderer._height_tiles}
        assert sizes == {(0.25, 0.25, 0.01)}


def test_map_falls_back_to_coarser_cells_within_the_budget(monkeypatch):
    monkeypatch.setattr(terrain_map, "TERRAIN_GEOM_BUDGET", 1200)
    env = mjnav.make_env("high-v2", world_seeds=[SEED], max_steps=4)
    timestep = env.reset()
    with EpisodeRenderer(env, "top", 160, 120) as renderer:
        frame = renderer.frame(timestep)
        assert frame.std() > 10
        assert renderer.map_geoms <= 1200
        assert min(min(size[0], size[1]) for size, _, _ in renderer._height_tiles) >= 0.1 - 1e-9


def test_merged_rectangles_cover_the_grid_once_in_one_colour():
    rng = np.random.default_rng(3)
    codes = np.kron(rng.integers(0, 3, (12, 9)), np.ones((3, 4), int))[:31, :35]
    codes[rng.random(codes.shape) < 0.05] = 7
    rects = terrain_map._merge_rectangles(codes)
    cover = np.zeros(codes.shape, int)
    for r0, r1, c0, c1, code in rects:
        assert (codes[r0:r1, c0:c1] == code).all()
        cover[r0:r1, c0:c1] += 1
    assert (cover == 1).all()
    runs = sum(1 + np.count_nonzero(np.diff(row)) for row in codes)
    assert len(rects) < runs  # merging across rows saves geoms
