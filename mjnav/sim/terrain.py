"""Terrain: the heightfield of a world and heights read off it.

``generate_terrain`` draws a tier's heights from the world's random stream (the
world generator calls it first, so its draws fix the rest of the stream);
``terrain_height`` interpolates a height grid at world points.
"""

from __future__ import annotations

import numpy as np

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
        np.divide(d2, -(2 * sigma ** 2), out=d2)
        # sign is exactly +1.0 or -1.0: adding sign * bump is adding or subtracting it.
        if sign > 0:
            z += np.exp(d2)
        else:
            z -= np.exp(d2)
    # A long-wavelength roll on top of the hills.
    kx, ky = rng.uniform(0.15, 0.4, 2)
    px, py = rng.uniform(0, 2 * np.pi, 2)
    if flat:
        return np.zeros((n, n))
    z += (0.5 * np.sin(kx * coords + px))[None, :] * np.sin(ky * coords + py)[:, None]
    low = z.min()
    span = z.max() - low
    if span == 0:
        return np.zeros((n, n))
    # In place: the same three operations as (z - low) / span * amplitude.
    z -= low
    z /= span
    z *= spec.terrain_amplitude
    return z
