"""Terrain: the heightfield of a world and heights read off it.

``generate_terrain`` draws a tier's heights from the world's random stream (the
world generator calls it first, so its draws fix the rest of the stream);
``terrain_height`` interpolates a height grid at world points.
"""

from __future__ import annotations

import math

import numpy as np

from mjnav.sim import portable_math as pmath
from mjnav.sim.tiers import TierSpec


def terrain_height(heights: np.ndarray, spec: TierSpec, xy) -> np.ndarray:
    """Bilinear interpolation of a height grid spanning the arena."""
    xy = np.asarray(xy, float)
    n = heights.shape[0] - 1
    u = np.clip((xy[..., 0] + spec.arena_half) / spec.arena_size * n, 0, n - 1e-9)
    v = np.clip((xy[..., 1] + spec.arena_half) / spec.arena_size * n, 0, n - 1e-9)
    # u, v >= 0 after the clip, so truncation is floor.
    j, i = u.astype(int), v.astype(int)
    fu, fv = u - j, v - i
    # The four corners as gathers from the flat grid (the same elements as
    # heights[i, j] etc., cheaper than 2-D fancy indexing).
    flat = heights.reshape(-1)
    ncol = heights.shape[1]
    k = i * ncol + j
    h00, h01 = flat.take(k), flat.take(k + 1)
    h10, h11 = flat.take(k + ncol), flat.take(k + (ncol + 1))
    gu, gv = 1 - fu, 1 - fv  # each used twice, computed once
    return (h00 * gu + h01 * fu) * gv + (h10 * gu + h11 * fu) * fv


def generate_terrain(spec: TierSpec, rng: np.random.Generator) -> np.ndarray:
    """The tier's heightfield (m) on a grid of ``map_cell`` spacing over the arena:
    Gaussian hills and hollows plus a long-wavelength roll, scaled to ``terrain_amplitude``."""
    n = int(round(spec.arena_size / spec.map_cell)) + 1
    # Grid point (i, j) sits at x = coords[j], y = coords[i]. Every term below is
    # evaluated with the same operations as on full meshgrid arrays, but the
    # per-axis parts ((x - cx)^2, sin(kx x + px)) are computed once per axis.
    coords = np.linspace(-spec.arena_half, spec.arena_half, n)
    flat = spec.terrain_amplitude == 0
    z = np.zeros((n, n))
    d2 = np.empty((n, n))
    for _ in range(spec.terrain_bumps):
        cx, cy = rng.uniform(-spec.arena_half, spec.arena_half, 2)
        sigma = rng.uniform(*spec.terrain_bump_scale)
        sign = rng.choice([-1.0, 1.0])
        if flat:
            continue  # flat terrain: only the draws matter (the rest of the world uses the stream)
        np.add((coords - cx)[None, :] ** 2, (coords - cy)[:, None] ** 2, out=d2)
        # -(d2) / q == d2 / -q exactly (IEEE rounding is symmetric in sign).
        np.divide(d2, -(2 * (sigma * sigma)), out=d2)
        # sign is exactly +1.0 or -1.0: adding sign * bump is adding or subtracting it.
        if sign > 0:
            z += pmath.exp(d2)
        else:
            z -= pmath.exp(d2)
    # A long-wavelength roll on top of the hills.
    kx, ky = rng.uniform(0.15, 0.4, 2)
    px, py = rng.uniform(0, 2 * np.pi, 2)
    if flat:
        return np.zeros((n, n))
    z += (0.5 * pmath.sin(kx * coords + px))[None, :] * pmath.sin(ky * coords + py)[:, None]
    low = z.min()
    span = z.max() - low
    if span == 0:
        return np.zeros((n, n))
    # In place: the same three operations as (z - low) / span * amplitude.
    z -= low
    z /= span
    z *= spec.terrain_amplitude
    return z


# ---- v2: heightfield features and ground surfaces ---------------------------------

FEATURE_STREAM = 0x7465727232
"""Key of the features' own random stream (beside the world seed)."""


def _local_frame(coords, centre, yaw):
    """(u, v): grid coordinates in a frame at ``centre`` rotated by ``yaw`` (u along yaw)."""
    x = coords[None, :] - centre[0]
    y = coords[:, None] - centre[1]
    c, s = pmath.cos(yaw), pmath.sin(yaw)
    return c * x + s * y, -s * x + c * y


def _centre(rng, spec, margin):
    return rng.uniform(-spec.arena_half + margin, spec.arena_half - margin, 2)


def _mesa(rng, spec, coords):
    f = spec.features
    centre = _centre(rng, spec, 2.5)
    yaw = rng.uniform(0, 2 * np.pi)
    a, b = rng.uniform(*f.mesa_size, 2)
    height = rng.uniform(*f.mesa_height)
    grade = math.radians(rng.uniform(*f.ramp_grade_deg))
    u, v = _local_frame(coords, centre, yaw)
    run = height / pmath.tan(grade)
    # Plateau |u| <= a, |v| <= b; the +u side descends as a ramp of the drawn grade,
    # the other three sides are cliffs (one heightfield cell wide).
    cell = spec.map_cell
    ramp = np.clip(1.0 - (u - a) / run, 0.0, 1.0)
    cliff_u = np.clip(1.0 - (-u - a) / cell, 0.0, 1.0)
    cliff_v = np.clip(1.0 - (np.abs(v) - b) / cell, 0.0, 1.0)
    return height * np.minimum(np.minimum(ramp, cliff_u), cliff_v)


def _slab(u, v, half_length: float, half_width: float, cell: float) -> np.ndarray:
    """1 inside the rectangle |u| <= half_length, |v| <= half_width, 0 outside; its
    edges change over one heightfield cell (a ledge's step, a ditch's wall)."""
    return np.minimum(np.clip(1.0 - (np.abs(u) - half_length) / cell, 0.0, 1.0),
                      np.clip(1.0 - (np.abs(v) - half_width) / cell, 0.0, 1.0))


def _ridge(rng, spec, coords):
    f = spec.features
    centre = _centre(rng, spec, 2.0)
    yaw = rng.uniform(0, np.pi)
    length = rng.uniform(3.0, 7.0)
    height = rng.uniform(*f.ridge_height)
    slope = pmath.tan(math.radians(rng.uniform(*f.ridge_slope_deg)))
    u, v = _local_frame(coords, centre, yaw)
    top = 0.15  # half-width of the crest, m
    across = height - slope * np.maximum(np.abs(v) - top, 0.0)
    along = height - slope * np.maximum(np.abs(u) - length / 2, 0.0)
    return np.clip(np.minimum(across, along), 0.0, None)


def _step(rng, spec, coords):
    f = spec.features
    centre = _centre(rng, spec, 2.0)
    yaw = rng.uniform(0, 2 * np.pi)
    length = rng.uniform(3.0, 6.0)
    width = rng.uniform(1.0, 2.5)
    height = rng.uniform(*f.step_height)
    u, v = _local_frame(coords, centre, yaw)
    return height * _slab(u, v, length / 2, width / 2, spec.map_cell)


def _ditch(rng, spec, coords):
    f = spec.features
    centre = _centre(rng, spec, 2.0)
    yaw = rng.uniform(0, np.pi)
    length = rng.uniform(3.0, 8.0)
    depth = rng.uniform(*f.ditch_depth)
    width = rng.uniform(*f.ditch_width)
    u, v = _local_frame(coords, centre, yaw)
    return -depth * _slab(u, v, length / 2, width / 2, spec.map_cell)


def _crater(rng, spec, coords):
    f = spec.features
    centre = _centre(rng, spec, 2.5)
    radius = rng.uniform(*f.crater_radius)
    depth = rng.uniform(*f.crater_depth)
    x = coords[None, :] - centre[0]
    y = coords[:, None] - centre[1]
    rho = np.sqrt(x * x + y * y) / radius
    bowl = -depth * np.clip(1.0 - rho * rho, 0.0, None)
    rim = 0.3 * depth * pmath.exp(-((rho - 1.0) * radius / 0.3) ** 2)
    return bowl + rim


def _patch_disc(rng, spec, coords):
    centre = _centre(rng, spec, 1.5)
    radius = rng.uniform(*spec.features.patch_radius)
    x = coords[None, :] - centre[0]
    y = coords[:, None] - centre[1]
    return centre, radius, np.sqrt(x * x + y * y)


def _rough(rng, spec, coords):
    amplitude = rng.uniform(*spec.features.rough_amplitude)
    _centre_xy, radius, dist = _patch_disc(rng, spec, coords)
    noise = rng.uniform(0.0, amplitude, (len(coords), len(coords)))
    return np.where(dist <= radius, noise, 0.0)


def _boulders(rng, spec, coords):
    f = spec.features
    centre, radius, _dist = _patch_disc(rng, spec, coords)
    out = np.zeros((len(coords), len(coords)))
    for _ in range(f.boulders_per_field):
        r = radius * math.sqrt(rng.uniform())
        a = rng.uniform(0, 2 * np.pi)
        bx, by = centre[0] + r * pmath.cos(a), centre[1] + r * pmath.sin(a)
        size = rng.uniform(*f.boulder_radius)
        height = rng.uniform(*f.boulder_height)
        x = coords[None, :] - bx
        y = coords[:, None] - by
        cap = height * np.sqrt(np.clip(1.0 - (x * x + y * y) / (size * size), 0.0, None))
        np.maximum(out, cap, out=out)
    return out


def generate_features(spec: TierSpec, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(height offsets, surface friction) of a v2 world on the heightfield grid.

    Drawn from the features' own stream of ``seed``, so they leave the world's main
    stream (obstacles, movers, start and goal) as it is. Raised features (mesas,
    ridges, ledges, boulders, rough ground) combine by their maximum, so overlapping
    ones do not stack above the tier's ceiling; ditches and craters cut below.
    """
    f = spec.features
    n = int(round(spec.arena_size / spec.map_cell)) + 1
    coords = np.linspace(-spec.arena_half, spec.arena_half, n)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), FEATURE_STREAM]))
    raised = np.zeros((n, n))
    cut = np.zeros((n, n))
    for count, make in ((f.mesas, _mesa), (f.ridges, _ridge), (f.steps, _step), (f.rough_patches, _rough),
                        (f.boulder_fields, _boulders)):
        for _ in range(count):
            np.maximum(raised, make(rng, spec, coords), out=raised)
    for count, make in ((f.ditches, _ditch), (f.craters, _crater)):
        for _ in range(count):
            cut += make(rng, spec, coords)
    friction = np.full((n, n), f.ground_friction)
    for count, mu in ((f.mud_patches, f.mud_friction), (f.ice_patches, f.ice_friction)):
        for _ in range(count):
            _c, radius, dist = _patch_disc(rng, spec, coords)
            friction[dist <= radius] = mu
    return raised + cut, friction
