"""World generation stays bit for bit what it was: pinned worlds, and each sped-up
helper against the straightforward implementation it replaced (kept here as the
reference)."""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib

import numpy as np
import pytest
from scipy.sparse import csr_matrix

from mjnav.errors import MjnavError
from mjnav.seeds import VALIDATION_SEED_BASE
from mjnav.sim import planning, terrain, world
from mjnav.sim import portable_math as pmath
from mjnav.sim.planning import StaticMap, build_static_map
from mjnav.sim.tiers import TIER_VERSIONS

TIERS = {spec.id: spec for versions in TIER_VERSIONS.values() for spec in versions.values()}
"""Every published tier version by id."""
from mjnav.sim.world import generate_world
from mjnav.sim.world_signature import SIGNATURE_TOLERANCE, compare_signatures

# Pinned worlds (tests/data/pinned_worlds.json): their signatures hold on any machine;
# every published held-out set is checked the same way by `mjnav episodes --check`.
PINNED = json.loads((pathlib.Path(__file__).parent / "data" / "pinned_worlds.json").read_text())["worlds"]


@pytest.mark.parametrize("pin", PINNED, ids=lambda p: f"{p['tier']}:{p['seed']}")
def test_pinned_worlds_regenerate(pin):
    w = generate_world(TIERS[pin["tier"]], pin["seed"])
    deviation, differences = compare_signatures(pin["signature"], w)
    assert differences == [] and deviation <= SIGNATURE_TOLERANCE
    assert abs(w.shortest_path_length - pin["shortest_path_length"]) <= SIGNATURE_TOLERANCE


def test_unplaceable_worlds_still_raise():
    # Seeds 5 and 0 of these crowded specs failed to place obstacles before, too.
    statics = dataclasses.replace(TIERS["high-v1"], n_static=40)
    with pytest.raises(MjnavError, match="could not place 40 static obstacles"):
        generate_world(statics, 5)
    movers = dataclasses.replace(TIERS["high-v1"], n_moving=40, moving_radius=(1.2, 1.6))
    with pytest.raises(MjnavError, match="could not place 40 moving obstacles"):
        generate_world(movers, 0)


@pytest.fixture(scope="module")
def maps():
    """Static maps of real worlds, one per tier."""
    return [generate_world(spec, 11).static_map for spec in TIERS.values()]


# ---- reference implementations (the code before the speed-up) -----------------
def reference_grid_graph(free: np.ndarray, cell_size: float) -> csr_matrix:
    rows, cols = free.shape
    i, j = np.divmod(np.arange(rows * cols), cols)
    src, dst, ca, cb, w = [], [], [], [], []
    for di, dj in planning._NEIGHBOURS:
        ti, tj = i + di, j + dj
        ok = (ti >= 0) & (ti < rows) & (tj >= 0) & (tj < cols)
        src.append(np.where(ok, i * cols + j, -1))
        dst.append(np.where(ok, ti * cols + tj, 0))
        ca.append(np.where(ok, ti * cols + j, 0) if di and dj else dst[-1])
        cb.append(np.where(ok, i * cols + tj, 0) if di and dj else dst[-1])
        w.append(np.full(rows * cols, cell_size * math.hypot(di, dj)))
    src, dst, ca, cb, w = (np.stack(a, axis=1).ravel() for a in (src, dst, ca, cb, w))
    keep = src >= 0
    src, dst, ca, cb, w = src[keep], dst[keep], ca[keep], cb[keep], w[keep]
    flat = free.ravel()
    ok = flat[src] & flat[dst] & flat[ca] & flat[cb]
    indptr = np.zeros(rows * cols + 1, dtype=np.int64)
    np.cumsum(np.bincount(src[ok], minlength=rows * cols), out=indptr[1:])
    return csr_matrix((w[ok], dst[ok], indptr), shape=(rows * cols, rows * cols))


def reference_line_is_free(m: StaticMap, a, b, radius: float) -> bool:
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / (0.5 * m.cell_size))) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    pts = a + t * (b - a)
    cols = np.clip(np.floor((pts[:, 0] - m.origin[0]) / m.cell_size).astype(int), 0, m.shape[1] - 1)
    rows = np.clip(np.floor((pts[:, 1] - m.origin[1]) / m.cell_size).astype(int), 0, m.shape[0] - 1)
    return bool(np.all(m.clearance[rows, cols] > radius))


def reference_string_pull(m: StaticMap, pts: np.ndarray, radius: float) -> np.ndarray:
    out = [pts[0]]
    i, n = 0, len(pts)
    while i < n - 1:
        j = i + 1
        while j + 1 < n and reference_line_is_free(m, pts[i], pts[j + 1], radius):
            j += 1
        out.append(pts[j])
        i = j
    return np.array(out)


def reference_static_map(boxes, cylinders, arena_half, cell_size):
    n = int(round(2 * arena_half / cell_size))
    centres = -arena_half + (np.arange(n) + 0.5) * cell_size
    gx, gy = np.meshgrid(centres, centres)
    occ = np.zeros((n, n), dtype=bool)
    for x, y, yaw, hx, hy in boxes:  # whole grid, no windows
        c, s = pmath.cos(yaw), pmath.sin(yaw)
        dx, dy = gx - x, gy - y
        occ |= (np.abs(c * dx + s * dy) <= hx) & (np.abs(-s * dx + c * dy) <= hy)
    for x, y, r in cylinders:
        occ |= (gx - x) ** 2 + (gy - y) ** 2 <= r * r
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return occ


def reference_terrain(spec, rng):
    n = int(round(spec.arena_size / spec.map_cell)) + 1
    coords = np.linspace(-spec.arena_half, spec.arena_half, n)
    gx, gy = np.meshgrid(coords, coords)
    z = np.zeros((n, n))
    for _ in range(spec.terrain_bumps):
        cx, cy = rng.uniform(-spec.arena_half, spec.arena_half, 2)
        sigma = rng.uniform(*spec.terrain_bump_scale)
        sign = rng.choice([-1.0, 1.0])
        z += sign * pmath.exp(-((gx - cx) ** 2 + (gy - cy) ** 2) / (2 * (sigma * sigma)))
    kx, ky = rng.uniform(0.15, 0.4, 2)
    px, py = rng.uniform(0, 2 * np.pi, 2)
    z += 0.5 * pmath.sin(kx * gx + px) * pmath.sin(ky * gy + py)
    span = z.max() - z.min()
    if spec.terrain_amplitude == 0 or span == 0:
        return np.zeros((n, n))
    return (z - z.min()) / span * spec.terrain_amplitude


def reference_terrain_height(heights, spec, xy):
    xy = np.asarray(xy, float)
    n = heights.shape[0] - 1
    u = np.clip((xy[..., 0] + spec.arena_half) / spec.arena_size * n, 0, n - 1e-9)
    v = np.clip((xy[..., 1] + spec.arena_half) / spec.arena_size * n, 0, n - 1e-9)
    j, i = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = u - j, v - i
    h00, h01 = heights[i, j], heights[i, j + 1]
    h10, h11 = heights[i + 1, j], heights[i + 1, j + 1]
    return (h00 * (1 - fu) + h01 * fu) * (1 - fv) + (h10 * (1 - fu) + h11 * fu) * fv


def same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


# ---- helpers against their references -----------------------------------------
@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (6, 1), (5, 9), (40, 31)])
def test_grid_graph_matches_reference_on_random_grids(shape):
    rng = np.random.default_rng(shape[0] * 100 + shape[1])
    for density in (0.0, 0.3, 0.8, 1.0):
        free = rng.random(shape) < density
        for cell in (0.1, 0.25):
            got, want = planning._grid_graph(free, cell), reference_grid_graph(free, cell)
            for part in ("data", "indices", "indptr"):
                assert same_bits(getattr(got, part), getattr(want, part)), (shape, density, part)


def test_grid_graph_matches_reference_on_world_maps(maps):
    for m in maps:
        for radius in (0.0, 0.3, 0.9):
            got = planning._grid_graph(m.free(radius), m.cell_size)
            want = reference_grid_graph(m.free(radius), m.cell_size)
            for part in ("data", "indices", "indptr"):
                assert same_bits(getattr(got, part), getattr(want, part))


def test_line_checks_match_reference(maps):
    rng = np.random.default_rng(0)
    for m in maps:
        a = rng.uniform(-10.5, 10.5, 2)
        ends = rng.uniform(-10.5, 10.5, (300, 2))
        ends[:3] = [a, a + 1e-12, a + [0.05, 0.0]]  # degenerate and one-step segments
        want = [reference_line_is_free(m, a, b, 0.3) for b in ends]
        assert m.lines_are_free(a, ends, 0.3).tolist() == want
        assert [m.line_is_free(a, b, 0.3) for b in ends] == want


def test_string_pull_and_paths_match_reference(maps):
    rng = np.random.default_rng(1)
    for m in maps:
        free = np.argwhere(m.clearance > 0.3)
        for _ in range(4):
            start = m.cell_to_world(*free[rng.integers(len(free))])
            goal = m.cell_to_world(*free[rng.integers(len(free))])
            dist, pred = planning.distance_field(m, start, 0.3)
            gr, gc = m.world_to_cell(goal)
            if not np.isfinite(dist[gr, gc]):
                continue
            cells, node = [], gr * m.shape[1] + gc
            while node >= 0:
                cells.append(node)
                node = pred[node]
            cells = np.array(cells[::-1])
            pts = m.cell_to_world(cells // m.shape[1], cells % m.shape[1])
            pts = np.concatenate([start[None], pts[1:-1], goal[None]])
            assert same_bits(planning._string_pull(m, pts, 0.3), reference_string_pull(m, pts, 0.3))
            assert same_bits(planning.shortest_path(m, start, goal, 0.3), reference_string_pull(m, pts, 0.3))


def test_world_to_cells_matches_per_column_form(maps):
    rng = np.random.default_rng(2)
    for m in maps:
        for dtype in (np.float64, np.float32):
            pts = rng.uniform(-12, 12, (500, 2)).astype(dtype)
            rows, cols = m.world_to_cells(pts)
            want_c = np.clip(np.floor((pts[:, 0] - m.origin[0]) / m.cell_size).astype(int), 0, m.shape[1] - 1)
            want_r = np.clip(np.floor((pts[:, 1] - m.origin[1]) / m.cell_size).astype(int), 0, m.shape[0] - 1)
            assert np.array_equal(rows, want_r) and np.array_equal(cols, want_c)


def test_static_map_windows_match_whole_grid_rasterising():
    rng = np.random.default_rng(3)
    for _ in range(20):
        boxes = [tuple(rng.uniform([-10, -10, -7, 0.01, 0.01], [10, 10, 7, 6, 6])) for _ in range(8)]
        cylinders = [tuple(rng.uniform([-11, -11, 0.01], [11, 11, 3])) for _ in range(4)]
        for half, cell in ((10.0, 0.1), (6.0, 0.25)):
            m = build_static_map(boxes, cylinders, half, cell)
            assert np.array_equal(m.occupancy, reference_static_map(boxes, cylinders, half, cell))


@pytest.mark.parametrize("overrides", [{}, {"terrain_amplitude": 0.0}, {"terrain_bumps": 0},
                                       {"map_cell": 0.25, "arena_size": 12.0}])
def test_terrain_matches_reference(overrides):
    for name, spec in TIERS.items():
        spec = dataclasses.replace(spec, **overrides)
        for seed in range(3):
            rng_a, rng_b = np.random.default_rng(seed), np.random.default_rng(seed)
            assert same_bits(terrain.generate_terrain(spec, rng_a), reference_terrain(spec, rng_b)), (name, seed)
            assert rng_a.random() == rng_b.random()  # the stream is left where it was


def test_terrain_height_and_mover_samples_match_reference():
    w = generate_world(TIERS["medium-v1"], 4)
    rng = np.random.default_rng(4)
    xy = rng.uniform(-12, 12, (2000, 2))
    xy[:4] = [[-10, -10], [10, 10], [-0.0, 0.0], [9.999999999, -10.0000001]]
    for pts in (xy, xy[0], xy[:30].reshape(3, 10, 2)):
        assert same_bits(w.terrain_height(pts), reference_terrain_height(w.heights, w.spec, pts))
    t = np.arange(3000) * 0.01
    traj = w.mover_trajectories(3000, 0.01)
    for i, mover in enumerate(w.movers):
        pts = mover.waypoints if mover.kind == "shuttle" else np.concatenate([mover.waypoints, mover.waypoints[:1]])
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        s = mover.phase + mover.speed * t
        if mover.kind == "shuttle":
            s = np.mod(s, 2 * cum[-1])
            s = np.where(s > cum[-1], 2 * cum[-1] - s, s)
        else:
            s = np.mod(s, cum[-1])
        want = np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])], axis=-1)
        assert same_bits(mover.positions(t), want)
        assert same_bits(traj[:, i, :2], want)
        assert same_bits(traj[:, i, 2], reference_terrain_height(w.heights, w.spec, want) + world.OBSTACLE_HALF_HEIGHT)
